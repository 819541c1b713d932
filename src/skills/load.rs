//! Turning declaration files into validated [`SkillDef`]s, with diagnostics like a program's.

use std::collections::{BTreeMap, BTreeSet};

use super::args::{ArgShape, ParamShape, match_arguments};
use super::coerce::coerce;
use super::core::{CoreSig, core};
use super::def::{Atom, AtomArg, Category, Covers, Param, Predicate, SkillDef, SkillName};
use super::types::{Range, Type};
use crate::diag::{Code, Diagnostic, did_you_mean};
use crate::lang::Form;
use crate::lang::ast::{Value, ValueKind};
use crate::lang::decl::{CallExpr, Expr, ParamDecl, SkillDecl, TypeDecl, parse_skill_file};
use crate::task::TaskKind;

/// One declaration file's text and the problems found in it.
#[derive(Debug, Clone, PartialEq)]
pub struct FileReport {
    /// The name shown to users (`skills/retry_grasp.skill` or a path).
    pub origin: String,
    /// The file's text (diagnostic spans point into it).
    pub text: String,
    /// Problems, in order.
    pub diagnostics: Vec<Diagnostic>,
}

/// A declaration file to load.
#[derive(Debug, Clone)]
pub struct SkillSource {
    /// Name shown to users.
    pub origin: String,
    /// The text.
    pub text: String,
}

/// Load every file; later files override earlier declarations of the same skill
/// (that is how `--skills DIR` overrides a built-in). Returns the valid skills and a
/// report per file that had problems.
pub fn load_sources(
    sources: &[SkillSource],
    overridable: usize,
) -> (BTreeMap<SkillName, SkillDef>, Vec<FileReport>) {
    // Phase 1: parse and validate headers (params, clauses).
    let mut reports: Vec<FileReport> = Vec::new();
    let mut staged: BTreeMap<String, (SkillDef, usize)> = BTreeMap::new();
    let mut raw_bodies: BTreeMap<String, SkillDecl> = BTreeMap::new();
    for (file_index, source) in sources.iter().enumerate() {
        let mut diagnostics = Vec::new();
        match parse_skill_file(&source.text) {
            Err(d) => diagnostics.push(d),
            Ok(decls) => {
                let mut in_this_file = BTreeSet::new();
                for decl in decls {
                    let name = decl.name.name.clone();
                    if !in_this_file.insert(name.clone()) {
                        diagnostics.push(
                            Diagnostic::new(
                                Code::InvalidDeclaration,
                                format!("skill `{name}` is declared twice in this file"),
                            )
                            .at_opt(decl.name.location.clone())
                            .help("rename one of the declarations or delete it"),
                        );
                        continue;
                    }
                    if let Some((_, earlier)) = staged.get(&name)
                        && *earlier >= overridable
                        && *earlier != file_index
                    {
                        diagnostics.push(
                            Diagnostic::new(
                                Code::InvalidDeclaration,
                                format!("skill `{name}` is also declared in {}", sources[*earlier].origin),
                            )
                            .at_opt(decl.name.location.clone())
                            .help("user declarations may override a built-in skill, but not each other"),
                        );
                        continue;
                    }
                    if let Some(def) = validate_header(&decl, &source.origin, &mut diagnostics) {
                        staged.insert(name.clone(), (def, file_index));
                        raw_bodies.insert(name, decl);
                    }
                }
            }
        }
        reports.push(FileReport {
            origin: source.origin.clone(),
            text: source.text.clone(),
            diagnostics,
        });
    }
    // Phase 2: bodies, now that every skill's parameters are known.
    let signatures: BTreeMap<String, Vec<Param>> = staged
        .iter()
        .map(|(n, (d, _))| (n.clone(), d.params.clone()))
        .collect();
    let mut skills = BTreeMap::new();
    for (name, (mut def, file_index)) in staged {
        let Some(decl) = raw_bodies.get(&name) else {
            continue;
        };
        let before = reports[file_index].diagnostics.len();
        check_body(
            decl,
            &def,
            &signatures,
            &mut reports[file_index].diagnostics,
        );
        if reports[file_index].diagnostics[before..]
            .iter()
            .any(Diagnostic::is_error)
        {
            continue;
        }
        def.body = decl.body.clone();
        skills.insert(def.name.clone(), def);
    }
    // Phase 3: recursion (a body that calls itself, directly or not, never finishes).
    for name in recursive_skills(&skills) {
        if let Some(def) = skills.remove(&name)
            && let Some(index) = reports.iter().position(|r| r.origin == def.origin)
        {
            let location = raw_bodies
                .get(name.as_str())
                .and_then(|d| d.name.location.clone());
            reports[index].diagnostics.push(
                Diagnostic::new(
                    Code::InvalidDeclaration,
                    format!("skill `{name}` calls itself through its body"),
                )
                .at_opt(location)
                .help("bodies may call other skills, but not in a cycle"),
            );
        }
    }
    reports.retain(|r| !r.diagnostics.is_empty());
    (skills, reports)
}

fn validate_header(
    decl: &SkillDecl,
    origin: &str,
    diagnostics: &mut Vec<Diagnostic>,
) -> Option<SkillDef> {
    let start = diagnostics.len();
    if core(&decl.name.name).is_some() {
        diagnostics.push(
            Diagnostic::new(
                Code::InvalidDeclaration,
                format!(
                    "`{}` is a core operation and cannot be redeclared as a skill",
                    decl.name.name
                ),
            )
            .at_opt(decl.name.location.clone())
            .help("choose another name"),
        );
    }
    let mut params: Vec<Param> = Vec::new();
    for p in &decl.params {
        if params.iter().any(|q| q.name == p.name.name) {
            diagnostics.push(
                Diagnostic::new(
                    Code::InvalidDeclaration,
                    format!("parameter `{}` is declared twice", p.name.name),
                )
                .at_opt(p.name.location.clone()),
            );
            continue;
        }
        if let Some(param) = validate_param(p, &decl.name.name, diagnostics) {
            params.push(param);
        }
    }
    let category = match &decl.category {
        None => {
            diagnostics.push(
                Diagnostic::new(
                    Code::InvalidDeclaration,
                    format!("skill `{}` has no category", decl.name.name),
                )
                .at_opt(decl.name.location.clone())
                .help("add `category perception`, `category motion` or `category interaction`"),
            );
            None
        }
        Some(c) => {
            let cat = Category::from_name(&c.name);
            if cat.is_none() {
                diagnostics.push(
                    Diagnostic::new(
                        Code::InvalidDeclaration,
                        format!("`{}` is not a category", c.name),
                    )
                    .at_opt(c.location.clone())
                    .expected("perception | motion | interaction")
                    .found(c.name.clone())
                    .suggest(did_you_mean(
                        &c.name,
                        ["perception", "motion", "interaction"],
                    )),
                );
            }
            cat
        }
    };
    let covers = if decl.covers.is_empty() || decl.covers.iter().any(|c| c.name == "all") {
        Covers::All
    } else {
        let mut tasks = BTreeSet::new();
        for c in &decl.covers {
            match c.name.parse::<TaskKind>() {
                Ok(t) => {
                    tasks.insert(t);
                }
                Err(_) => diagnostics.push(
                    Diagnostic::new(
                        Code::InvalidDeclaration,
                        format!("`{}` is not a task primitive", c.name),
                    )
                    .at_opt(c.location.clone())
                    .expected("all, pick_up, move_to, put_on or put_into")
                    .found(c.name.clone())
                    .suggest(did_you_mean(
                        &c.name,
                        ["all", "pick_up", "move_to", "put_on", "put_into"],
                    )),
                ),
            }
        }
        Covers::Tasks(tasks)
    };
    let requires = atoms(&decl.requires, &params, true, diagnostics);
    let ensures = atoms(&decl.ensures, &params, false, diagnostics);
    if diagnostics[start..].iter().any(Diagnostic::is_error) {
        return None;
    }
    Some(SkillDef {
        name: SkillName::new(decl.name.name.clone()),
        doc: decl.doc.join("\n"),
        category: category?,
        covers,
        params,
        requires,
        ensures,
        body: Vec::new(),
        origin: origin.to_string(),
    })
}

fn validate_param(p: &ParamDecl, skill: &str, diagnostics: &mut Vec<Diagnostic>) -> Option<Param> {
    let ty = match &p.ty {
        TypeDecl::OneOf(members) => {
            let mut names: Vec<String> = Vec::new();
            for m in members {
                if names.contains(&m.name) {
                    diagnostics.push(
                        Diagnostic::new(
                            Code::InvalidDeclaration,
                            format!("`{}` is listed twice in one_of", m.name),
                        )
                        .at_opt(m.location.clone()),
                    );
                } else {
                    names.push(m.name.clone());
                }
            }
            Type::OneOf(names)
        }
        TypeDecl::Named(name) => match Type::from_name(&name.name).filter(|t| *t != Type::Pose) {
            Some(t) => t,
            None => {
                diagnostics.push(
                    Diagnostic::new(
                        Code::InvalidDeclaration,
                        format!("`{}` is not a parameter type", name.name),
                    )
                    .at_opt(name.location.clone())
                    .expected(format!(
                        "{} or one_of(...)",
                        Type::PARAM_TYPE_NAMES.join(", ")
                    ))
                    .found(name.name.clone())
                    .suggest(did_you_mean(&name.name, Type::PARAM_TYPE_NAMES)),
                );
                return None;
            }
        },
    };
    let what = format!("default of `{}` in `{skill}`", p.name.name);
    let mut default = None;
    if let Some(v) = &p.default {
        if p.optional {
            diagnostics.push(
                Diagnostic::new(
                    Code::InvalidDeclaration,
                    format!("parameter `{}` is optional and has a default", p.name.name),
                )
                .at_opt(v.location.clone())
                .help("an optional parameter has no value when left out; drop `?` or the default"),
            );
        }
        match coerce(v, &ty, Form::Dsl, &what) {
            Ok(t) => default = Some(t),
            Err(d) => diagnostics.push(d),
        }
    }
    let mut range = None;
    if let Some((lo, hi)) = &p.range {
        if !matches!(
            ty,
            Type::Length | Type::Angle | Type::Duration | Type::Number
        ) {
            diagnostics.push(
                Diagnostic::new(
                    Code::InvalidDeclaration,
                    format!("a {ty} parameter cannot have a range"),
                )
                .at_opt(lo.location.clone()),
            );
        } else {
            let bound = |v: &Value| {
                coerce(
                    v,
                    &ty,
                    Form::Dsl,
                    &format!("range bound of `{}`", p.name.name),
                )
            };
            match (bound(lo), bound(hi)) {
                (Ok(a), Ok(b)) => {
                    let (min, max) = (a.as_f64().unwrap_or(0.0), b.as_f64().unwrap_or(0.0));
                    if min > max {
                        diagnostics.push(
                            Diagnostic::new(
                                Code::InvalidDeclaration,
                                "the range's lower bound is above its upper bound",
                            )
                            .at_opt(lo.location.clone()),
                        );
                    } else {
                        range = Some(Range { min, max });
                    }
                }
                (a, b) => diagnostics.extend(a.err().into_iter().chain(b.err())),
            }
        }
    }
    if let (Some(r), Some(d)) = (range, default.as_ref().and_then(|d| d.as_f64()))
        && !r.contains(d)
    {
        diagnostics.push(
            Diagnostic::new(
                Code::OutOfRange,
                format!("the default of `{}` is outside its range", p.name.name),
            )
            .at_opt(p.default.as_ref().and_then(|v| v.location.clone()))
            .expected(r.describe_si(ty.dimension()))
            .found(default.as_ref().map(|d| d.to_string()).unwrap_or_default()),
        );
    }
    Some(Param {
        name: p.name.name.clone(),
        ty,
        optional: p.optional,
        default,
        range,
    })
}

fn atoms(
    decls: &[crate::lang::decl::AtomDecl],
    params: &[Param],
    requires: bool,
    diagnostics: &mut Vec<Diagnostic>,
) -> Vec<Atom> {
    let mut out = Vec::new();
    for a in decls {
        let Some(predicate) = Predicate::from_name(&a.predicate.name) else {
            diagnostics.push(
                Diagnostic::new(
                    Code::InvalidDeclaration,
                    format!("`{}` is not a state predicate", a.predicate.name),
                )
                .at_opt(a.predicate.location.clone())
                .expected("hand_empty, holding(x), located(x)")
                .found(a.predicate.name.clone())
                .suggest(did_you_mean(
                    &a.predicate.name,
                    ["hand_empty", "holding", "located"],
                )),
            );
            continue;
        };
        let arg = match (&a.argument, predicate.takes_object()) {
            (None, false) => AtomArg::None,
            (Some(arg), true) if arg.name == "any" => {
                if !requires {
                    diagnostics.push(
                        Diagnostic::new(
                            Code::InvalidDeclaration,
                            "`any` can only be required, not ensured",
                        )
                        .at_opt(arg.location.clone())
                        .help("name the object parameter the skill acts on"),
                    );
                    continue;
                }
                AtomArg::Any
            }
            (Some(arg), true) => match params.iter().find(|p| p.name == arg.name) {
                Some(p) if p.ty == Type::Object => AtomArg::Param(arg.name.clone()),
                Some(_) => {
                    diagnostics.push(
                        Diagnostic::new(
                            Code::InvalidDeclaration,
                            format!("`{}` is not an object parameter", arg.name),
                        )
                        .at_opt(arg.location.clone()),
                    );
                    continue;
                }
                None => {
                    diagnostics.push(
                        Diagnostic::new(
                            Code::InvalidDeclaration,
                            format!("`{}` is not a parameter of this skill", arg.name),
                        )
                        .at_opt(arg.location.clone())
                        .suggest(did_you_mean(
                            &arg.name,
                            params.iter().map(|p| p.name.as_str()),
                        )),
                    );
                    continue;
                }
            },
            (None, true) => {
                diagnostics.push(
                    Diagnostic::new(
                        Code::InvalidDeclaration,
                        format!(
                            "`{}` needs an object: `{}(x)`",
                            predicate.as_str(),
                            predicate.as_str()
                        ),
                    )
                    .at_opt(a.location.clone()),
                );
                continue;
            }
            (Some(arg), false) => {
                diagnostics.push(
                    Diagnostic::new(
                        Code::InvalidDeclaration,
                        format!("`{}` takes no argument", predicate.as_str()),
                    )
                    .at_opt(arg.location.clone()),
                );
                continue;
            }
        };
        out.push(Atom { predicate, arg });
    }
    out
}

/// Type-check a body: statements are operations or skill calls, arguments are
/// parameters, literals or pose functions of the right type.
fn check_body(
    decl: &SkillDecl,
    def: &SkillDef,
    skills: &BTreeMap<String, Vec<Param>>,
    diagnostics: &mut Vec<Diagnostic>,
) {
    let ctx = BodyCtx { def, skills };
    for call in &decl.body {
        match (core(&call.name.name), skills.get(&call.name.name)) {
            (Some(sig), _) if sig.returns.is_some() => diagnostics.push(
                Diagnostic::new(
                    Code::TypeMismatch,
                    format!(
                        "`{}` computes a value; a statement must be an operation or a skill",
                        call.name.name
                    ),
                )
                .at_opt(call.location.clone())
                .help("use it as an argument, e.g. `move_to(grasp_pose(object))`"),
            ),
            (Some(sig), _) => ctx.check_core_args(call, sig, diagnostics),
            (None, Some(params)) => ctx.check_skill_args(call, params, diagnostics),
            (None, None) => diagnostics.push(ctx.unknown(call, true)),
        }
    }
}

struct BodyCtx<'a> {
    def: &'a SkillDef,
    skills: &'a BTreeMap<String, Vec<Param>>,
}

impl BodyCtx<'_> {
    fn unknown(&self, call: &CallExpr, statement: bool) -> Diagnostic {
        let candidates: Vec<&str> = super::core::CORE
            .iter()
            .filter(|c| c.returns.is_none() == statement)
            .map(|c| c.name)
            .chain(self.skills.keys().map(String::as_str).filter(|_| statement))
            .collect();
        Diagnostic::new(
            Code::UnknownSkill,
            format!(
                "`{}` is neither a core operation nor a skill",
                call.name.name
            ),
        )
        .at_opt(call.name.location.clone())
        .found(call.name.name.clone())
        .suggest(did_you_mean(&call.name.name, candidates))
    }

    fn check_core_args(&self, call: &CallExpr, sig: &CoreSig, diagnostics: &mut Vec<Diagnostic>) {
        let shapes: Vec<ParamShape<'_>> = sig
            .params
            .iter()
            .map(|p| ParamShape {
                name: p.name,
                required: !p.optional,
            })
            .collect();
        let types: Vec<(Type, bool)> = sig
            .params
            .iter()
            .map(|p| (p.ty.to_type(), p.optional))
            .collect();
        self.check_args(call, &shapes, &types, diagnostics);
    }

    fn check_skill_args(
        &self,
        call: &CallExpr,
        params: &[Param],
        diagnostics: &mut Vec<Diagnostic>,
    ) {
        let shapes: Vec<ParamShape<'_>> = params.iter().map(Param::shape).collect();
        let types: Vec<(Type, bool)> = params
            .iter()
            .map(|p| (p.ty.clone(), !p.required()))
            .collect();
        self.check_args(call, &shapes, &types, diagnostics);
    }

    fn check_args(
        &self,
        call: &CallExpr,
        shapes: &[ParamShape<'_>],
        types: &[(Type, bool)],
        diagnostics: &mut Vec<Diagnostic>,
    ) {
        let args: Vec<ArgShape<'_>> = call
            .args
            .iter()
            .map(|a| ArgShape {
                name: a.name.as_ref(),
                location: a.expr.location(),
            })
            .collect();
        let (slots, problems) =
            match_arguments(&call.name.name, shapes, &args, call.location.as_ref());
        diagnostics.extend(problems);
        for ((expected, may_be_absent), slot) in types.iter().zip(slots) {
            let Some(index) = slot else { continue };
            let expr = &call.args[index].expr;
            if let Some((found, optional)) = self.type_of(expr, expected, diagnostics)
                && (!found.fits(expected) || (optional && !may_be_absent))
            {
                let what = if found.fits(expected) {
                    format!("optional {found} may be absent here")
                } else {
                    format!(
                        "expected {}, found {}",
                        expected.describe(),
                        found.describe()
                    )
                };
                diagnostics.push(
                    Diagnostic::new(
                        Code::TypeMismatch,
                        format!("argument of `{}`: {what}", call.name.name),
                    )
                    .at_opt(expr.location().cloned())
                    .expected(expected.describe())
                    .found(found.describe()),
                );
            }
        }
    }

    /// The type of an expression (and whether it may be absent), reporting problems inside it.
    fn type_of(
        &self,
        expr: &Expr,
        expected: &Type,
        diagnostics: &mut Vec<Diagnostic>,
    ) -> Option<(Type, bool)> {
        match expr {
            Expr::Call(call) => match core(&call.name.name) {
                Some(sig) => match sig.returns {
                    Some(t) => {
                        self.check_core_args(call, sig, diagnostics);
                        Some((t.to_type(), false))
                    }
                    None => {
                        diagnostics.push(
                            Diagnostic::new(
                                Code::TypeMismatch,
                                format!("`{}` is an operation and has no value", call.name.name),
                            )
                            .at_opt(call.location.clone()),
                        );
                        None
                    }
                },
                None => {
                    diagnostics.push(self.unknown(call, false));
                    None
                }
            },
            Expr::Value(v) => match &v.kind {
                ValueKind::Ident(name) => {
                    if let Some(p) = self.def.param(name) {
                        return Some((p.ty.clone(), !p.required() && p.default.is_none()));
                    }
                    if matches!(expected, Type::OneOf(m) if m.contains(name)) {
                        return Some((Type::OneOf(vec![name.clone()]), false));
                    }
                    if *expected == Type::Task && name.parse::<TaskKind>().is_ok() {
                        return Some((Type::Task, false));
                    }
                    diagnostics.push(
                        Diagnostic::new(
                            Code::InvalidDeclaration,
                            format!("`{name}` is not a parameter of `{}`", self.def.name),
                        )
                        .at_opt(v.location.clone())
                        .suggest(did_you_mean(
                            name,
                            self.def.params.iter().map(|p| p.name.as_str()),
                        )),
                    );
                    None
                }
                _ => match coerce(v, expected, Form::Dsl, "literal") {
                    Ok(_) => Some((expected.clone(), false)),
                    Err(d) => {
                        diagnostics.push(d);
                        None
                    }
                },
            },
        }
    }
}

fn recursive_skills(skills: &BTreeMap<SkillName, SkillDef>) -> Vec<SkillName> {
    fn calls(def: &SkillDef) -> Vec<String> {
        def.body.iter().map(|c| c.name.name.clone()).collect()
    }
    let mut out = Vec::new();
    for start in skills.keys() {
        let mut stack: Vec<String> = skills.get(start).map(calls).unwrap_or_default();
        let mut seen = BTreeSet::new();
        while let Some(name) = stack.pop() {
            if name == start.as_str() {
                out.push(start.clone());
                break;
            }
            if seen.insert(name.clone())
                && let Some(def) = skills.get(&SkillName::new(name))
            {
                stack.extend(calls(def));
            }
        }
    }
    out
}
