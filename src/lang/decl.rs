//! Skill declarations (`*.skill`): their syntax tree and parser.
//!
//! This is syntax only; `skills` validates declarations (types, ranges, bodies) and
//! builds the registry from them.

use pest::Parser as _;
use pest::iterators::Pair;

use super::ast::{Ident, Value};
use super::parser::{RepairParser, Rule, enable_error_detail, lower_value, syntax_diagnostic};
use crate::diag::{Diagnostic, Location, Span};

/// One `skill name(params) clauses { body }` declaration.
#[derive(Debug, Clone, PartialEq)]
pub struct SkillDecl {
    /// The `///` doc lines, without the slashes.
    pub doc: Vec<String>,
    /// The skill's name.
    pub name: Ident,
    /// Declared parameters, in order.
    pub params: Vec<ParamDecl>,
    /// `category perception|motion|interaction`.
    pub category: Option<Ident>,
    /// `covers ...` task names (or `all`).
    pub covers: Vec<Ident>,
    /// `requires ...` state atoms.
    pub requires: Vec<AtomDecl>,
    /// `ensures ...` state atoms.
    pub ensures: Vec<AtomDecl>,
    /// The body's calls, in order.
    pub body: Vec<CallExpr>,
    /// The whole declaration.
    pub location: Option<Location>,
}

/// `clearance: length = 8 cm in 2 cm..30 cm`.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamDecl {
    /// The parameter's name.
    pub name: Ident,
    /// Its type.
    pub ty: TypeDecl,
    /// `?` after the type: the parameter may be left out and has no value then.
    pub optional: bool,
    /// `= value`.
    pub default: Option<Value>,
    /// `in lo..hi`.
    pub range: Option<(Value, Value)>,
    /// The whole parameter.
    pub location: Option<Location>,
}

/// A parameter type as written.
#[derive(Debug, Clone, PartialEq)]
pub enum TypeDecl {
    /// `object`, `length`, `angle`, …
    Named(Ident),
    /// `one_of(a, b, c)`.
    OneOf(Vec<Ident>),
}

/// A typestate atom: `hand_empty`, `holding(object)`, `holding(any)`.
#[derive(Debug, Clone, PartialEq)]
pub struct AtomDecl {
    /// The predicate.
    pub predicate: Ident,
    /// Its argument: a parameter name or `any`.
    pub argument: Option<Ident>,
    /// Where.
    pub location: Option<Location>,
}

/// A call in a body: a core operation, a pose function or another skill.
#[derive(Debug, Clone, PartialEq)]
pub struct CallExpr {
    /// What is called.
    pub name: Ident,
    /// Its arguments.
    pub args: Vec<CallArgExpr>,
    /// The whole call.
    pub location: Option<Location>,
}

/// One argument of a body call.
#[derive(Debug, Clone, PartialEq)]
pub struct CallArgExpr {
    /// Name for named arguments.
    pub name: Option<Ident>,
    /// The expression.
    pub expr: Expr,
}

/// An expression in a body.
#[derive(Debug, Clone, PartialEq)]
pub enum Expr {
    /// A nested call (`grasp_pose(object)`).
    Call(CallExpr),
    /// A literal or a bare name (a parameter of the skill, an enum member).
    Value(Value),
}

impl Expr {
    /// Where the expression is.
    pub fn location(&self) -> Option<&Location> {
        match self {
            Expr::Call(c) => c.location.as_ref(),
            Expr::Value(v) => v.location.as_ref(),
        }
    }
}

/// Deepest nesting of calls a declaration body may have.
pub const MAX_CALL_NESTING: usize = 32;

/// Parse a declaration file. On a syntax error the file yields no declarations.
pub fn parse_skill_file(text: &str) -> Result<Vec<SkillDecl>, Diagnostic> {
    enable_error_detail();
    // Bodies nest calls; refuse absurd nesting before the recursive parser sees it.
    let mut depth = 0usize;
    for (i, c) in text.char_indices() {
        match c {
            '(' => depth += 1,
            ')' => depth = depth.saturating_sub(1),
            _ => {}
        }
        if depth > MAX_CALL_NESTING {
            return Err(Diagnostic::new(
                crate::diag::Code::InputLimit,
                format!("calls are nested more than {MAX_CALL_NESTING} deep"),
            )
            .at(Location::Span(Span::new(i, i + 1))));
        }
    }
    let mut pairs =
        RepairParser::parse(Rule::skill_file, text).map_err(|e| syntax_diagnostic(&e, text, 0))?;
    let Some(file) = pairs.next() else {
        return Ok(Vec::new());
    };
    Ok(file
        .into_inner()
        .filter(|p| p.as_rule() == Rule::skill_decl)
        .map(lower_decl)
        .collect())
}

fn loc(pair: &Pair<'_, Rule>) -> Option<Location> {
    let s = pair.as_span();
    Some(Location::Span(Span::new(s.start(), s.end())))
}

fn ident(pair: Pair<'_, Rule>) -> Ident {
    Ident {
        location: loc(&pair),
        name: pair.as_str().to_string(),
    }
}

fn lower_decl(pair: Pair<'_, Rule>) -> SkillDecl {
    let mut decl = SkillDecl {
        doc: Vec::new(),
        name: Ident::synthetic(""),
        params: Vec::new(),
        category: None,
        covers: Vec::new(),
        requires: Vec::new(),
        ensures: Vec::new(),
        body: Vec::new(),
        location: loc(&pair),
    };
    for part in pair.into_inner() {
        match part.as_rule() {
            Rule::doc => {
                let text = part.as_str().strip_prefix("///").unwrap_or(part.as_str());
                decl.doc.push(
                    text.strip_prefix(' ')
                        .unwrap_or(text)
                        .trim_end()
                        .to_string(),
                );
            }
            Rule::ident => decl.name = ident(part),
            Rule::params => {
                decl.params = part
                    .into_inner()
                    .filter(|p| p.as_rule() == Rule::param)
                    .map(lower_param)
                    .collect()
            }
            Rule::clause => {
                let Some(clause) = part.into_inner().next() else {
                    continue;
                };
                let rule = clause.as_rule();
                let mut inner = clause.into_inner().skip(1); // the keyword
                match rule {
                    Rule::category_clause => decl.category = inner.next().map(ident),
                    Rule::covers_clause => decl.covers.extend(inner.map(ident)),
                    Rule::requires_clause => decl.requires.extend(inner.map(lower_atom)),
                    Rule::ensures_clause => decl.ensures.extend(inner.map(lower_atom)),
                    _ => {}
                }
            }
            Rule::body => {
                decl.body = part
                    .into_inner()
                    .filter(|p| p.as_rule() == Rule::statement)
                    .filter_map(|s| s.into_inner().find(|p| p.as_rule() == Rule::call))
                    .map(lower_call)
                    .collect();
            }
            _ => {}
        }
    }
    decl
}

fn lower_param(pair: Pair<'_, Rule>) -> ParamDecl {
    let location = loc(&pair);
    let mut param = ParamDecl {
        name: Ident::synthetic(""),
        ty: TypeDecl::Named(Ident::synthetic("")),
        optional: false,
        default: None,
        range: None,
        location,
    };
    for part in pair.into_inner() {
        match part.as_rule() {
            Rule::ident => param.name = ident(part),
            Rule::param_type => {
                if let Some(t) = part.into_inner().next() {
                    param.ty = match t.as_rule() {
                        Rule::one_of => TypeDecl::OneOf(
                            t.into_inner()
                                .filter(|p| p.as_rule() == Rule::ident)
                                .map(ident)
                                .collect(),
                        ),
                        _ => TypeDecl::Named(ident(t)),
                    };
                }
            }
            Rule::optional => param.optional = true,
            Rule::default => param.default = part.into_inner().next().map(|v| lower_value(v, 0)),
            Rule::range => {
                let mut values = part.into_inner().filter(|p| p.as_rule() == Rule::value);
                if let (Some(lo), Some(hi)) = (values.next(), values.next()) {
                    param.range = Some((lower_value(lo, 0), lower_value(hi, 0)));
                }
            }
            _ => {}
        }
    }
    param
}

fn lower_atom(pair: Pair<'_, Rule>) -> AtomDecl {
    let location = loc(&pair);
    let mut idents = pair.into_inner().map(ident);
    AtomDecl {
        predicate: idents.next().unwrap_or_else(|| Ident::synthetic("")),
        argument: idents.next(),
        location,
    }
}

fn lower_call(pair: Pair<'_, Rule>) -> CallExpr {
    let location = loc(&pair);
    let mut inner = pair.into_inner();
    let name = inner
        .next()
        .map(ident)
        .unwrap_or_else(|| Ident::synthetic(""));
    let args = inner
        .filter(|p| p.as_rule() == Rule::call_arg)
        .map(|arg| {
            let parts: Vec<_> = arg.into_inner().collect();
            match parts.as_slice() {
                [n, e] => CallArgExpr {
                    name: Some(ident(n.clone())),
                    expr: lower_expr(e.clone()),
                },
                [e] => CallArgExpr {
                    name: None,
                    expr: lower_expr(e.clone()),
                },
                _ => CallArgExpr {
                    name: None,
                    expr: Expr::Value(Value {
                        kind: super::ast::ValueKind::Null,
                        location: None,
                    }),
                },
            }
        })
        .collect();
    CallExpr {
        name,
        args,
        location,
    }
}

fn lower_expr(pair: Pair<'_, Rule>) -> Expr {
    let Some(inner) = pair.clone().into_inner().next() else {
        return Expr::Value(lower_value(pair, 0));
    };
    match inner.as_rule() {
        Rule::call => Expr::Call(lower_call(inner)),
        _ => Expr::Value(lower_value(inner, 0)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lang::ast::ValueKind;

    const DECL: &str = "/// Move the end effector to the pre-grasp pose above object A.\n/// Second line.\nskill move_to_pregrasp(object: object, clearance: length = 8 cm in 2 cm..30 cm)\n    category motion\n    covers pick_up\n    requires hand_empty\n{\n    set_gripper(opening(object))   # open first\n    move_to(above(grasp_pose(object), clearance))\n}\n";

    #[test]
    fn parses_a_declaration() {
        let decls = parse_skill_file(DECL).unwrap();
        assert_eq!(decls.len(), 1);
        let d = &decls[0];
        assert_eq!(d.doc.len(), 2);
        assert_eq!(d.name.name, "move_to_pregrasp");
        assert_eq!(d.params.len(), 2);
        assert!(
            matches!(&d.params[1].default, Some(Value { kind: ValueKind::Quantity(q), .. }) if q.value == 8.0)
        );
        assert!(d.params[1].range.is_some());
        assert_eq!(d.category.as_ref().unwrap().name, "motion");
        assert_eq!(d.requires[0].predicate.name, "hand_empty");
        assert_eq!(d.body.len(), 2);
        let Expr::Call(above) = &d.body[1].args[0].expr else {
            panic!()
        };
        assert_eq!(above.name.name, "above");
        assert_eq!(above.args.len(), 2);
    }

    #[test]
    fn multi_line_params_one_of_and_optional() {
        let text = "skill s(\n  a: one_of(top, side),\n  b: object?,\n)\n  category motion\n  covers all\n{ }\n";
        let decls = parse_skill_file(text).unwrap();
        assert_eq!(decls[0].params.len(), 2);
        assert!(matches!(&decls[0].params[0].ty, TypeDecl::OneOf(v) if v.len() == 2));
        assert!(decls[0].params[1].optional);
    }

    #[test]
    fn deep_nesting_is_refused() {
        let text = format!(
            "skill s() category motion {{ move_to({}current(){}) }}",
            "above(".repeat(40),
            ", 1 cm)".repeat(40)
        );
        let err = parse_skill_file(&text).unwrap_err();
        assert_eq!(err.code, crate::diag::Code::InputLimit);
    }

    #[test]
    fn syntax_error_has_position() {
        let err = parse_skill_file("skill s(a: object\n{ }\n").unwrap_err();
        assert_eq!(err.code, crate::diag::Code::Syntax);
        assert!(err.location.is_some());
    }
}
