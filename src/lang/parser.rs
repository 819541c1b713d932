//! The pest parser for programs, and the syntax errors it reports.
//!
//! Programs are parsed line by line with the grammar's `program_line` rule (the grammar's
//! `program` rule is the same language as a whole file; a test keeps the two in step), so
//! every bad line gets its own `syntax` diagnostic and the good lines are still checked.
//! Error positions come from pest's parse attempts (the farthest position any rule
//! reached), not from the point where it gave up backtracking.

use std::sync::Once;

use pest::Parser as _;
use pest::iterators::Pair;

use super::ast::{Arg, Form, Ident, Program, Quantity, Step, TaskHeader, Value, ValueKind};
use crate::diag::{Code, Diagnostic, Location, Span};

/// The generated pest parser for `grammar/repair.pest`.
#[derive(pest_derive::Parser)]
#[grammar = "grammar/repair.pest"]
pub(crate) struct RepairParser;

/// Most steps a program may have; longer input is almost surely a model looping.
pub const MAX_STEPS: usize = 1000;

static ERROR_DETAIL: Once = Once::new();

/// Turn on pest's parse-attempt tracking (needed for real error positions) once per process.
pub(crate) fn enable_error_detail() {
    ERROR_DETAIL.call_once(|| pest::set_error_detail(true));
}

/// Result of parsing: the program made of every line that parsed, and the diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub struct Parsed {
    /// The program; lines with syntax errors are left out.
    pub program: Program,
    /// Syntax diagnostics, in line order.
    pub diagnostics: Vec<Diagnostic>,
}

/// Parse DSL program text. Never fails: problems come back as diagnostics.
pub fn parse_program(text: &str) -> Parsed {
    parse_program_at(text, 0)
}

/// Parse DSL text that starts at byte `base` of a larger document (a program found inside a
/// model's answer), so spans point into that document.
pub fn parse_program_at(text: &str, base: usize) -> Parsed {
    enable_error_detail();
    let mut program = Program {
        form: Form::Dsl,
        task: None,
        steps: Vec::new(),
        leading_comments: Vec::new(),
        trailing_comments: Vec::new(),
    };
    let mut diagnostics = Vec::new();
    let mut pending_comments: Vec<String> = Vec::new();
    let mut offset = base;
    for raw_line in text.split('\n') {
        let line_start = offset;
        offset += raw_line.len() + 1;
        let line = raw_line.strip_suffix('\r').unwrap_or(raw_line);
        match RepairParser::parse(Rule::program_line, line) {
            Err(error) => diagnostics.push(syntax_diagnostic(&error, line, line_start)),
            Ok(mut pairs) => {
                let Some(line_pair) = pairs.next().and_then(|p| p.into_inner().next()) else {
                    continue;
                };
                let mut item = None;
                let mut comment = None;
                for part in line_pair.into_inner() {
                    match part.as_rule() {
                        Rule::task_header => {
                            item = Some(LineItem::Task(lower_task(part, line_start)))
                        }
                        Rule::step => item = Some(LineItem::Step(lower_step(part, line_start))),
                        Rule::comment => comment = Some(comment_text(part)),
                        _ => {}
                    }
                }
                match item {
                    None => {
                        if let Some(c) = comment {
                            pending_comments.push(c);
                        }
                    }
                    Some(LineItem::Task(mut header)) => {
                        header.trailing_comment = comment;
                        if program.task.is_some() {
                            diagnostics.push(
                                Diagnostic::new(
                                    Code::Syntax,
                                    "a program has at most one task header",
                                )
                                .at_opt(header.location.clone())
                                .help("keep the first `task` line and delete this one"),
                            );
                        } else if !program.steps.is_empty() {
                            diagnostics.push(
                                Diagnostic::new(
                                    Code::Syntax,
                                    "the task header must come before the first step",
                                )
                                .at_opt(header.location.clone())
                                .help("move this line to the top of the program"),
                            );
                        } else {
                            program.leading_comments.append(&mut pending_comments);
                            program.task = Some(header);
                        }
                    }
                    Some(LineItem::Step(mut step)) => {
                        step.comments = std::mem::take(&mut pending_comments);
                        step.trailing_comment = comment;
                        if program.steps.len() == MAX_STEPS {
                            diagnostics.push(
                                Diagnostic::new(
                                    Code::InputLimit,
                                    format!("the program has more than {MAX_STEPS} steps"),
                                )
                                .at_opt(step.location.clone())
                                .help("a repair program is a handful of steps; split the work"),
                            );
                        } else if program.steps.len() < MAX_STEPS {
                            program.steps.push(step);
                        }
                    }
                }
            }
        }
    }
    program.trailing_comments = pending_comments;
    Parsed {
        program,
        diagnostics,
    }
}

enum LineItem {
    Task(TaskHeader),
    Step(Step),
}

fn span_of(pair: &Pair<'_, Rule>, base: usize) -> Option<Location> {
    let s = pair.as_span();
    Some(Location::Span(Span::new(base + s.start(), base + s.end())))
}

fn ident(pair: Pair<'_, Rule>, base: usize) -> Ident {
    Ident {
        location: span_of(&pair, base),
        name: pair.as_str().to_string(),
    }
}

pub(crate) fn comment_text(pair: Pair<'_, Rule>) -> String {
    let text = pair.as_str().strip_prefix('#').unwrap_or(pair.as_str());
    text.strip_prefix(' ')
        .unwrap_or(text)
        .trim_end()
        .to_string()
}

fn lower_task(pair: Pair<'_, Rule>, base: usize) -> TaskHeader {
    let location = span_of(&pair, base);
    let mut idents = pair.into_inner().filter(|p| p.as_rule() == Rule::ident);
    let kind = idents.next().map(|p| ident(p, base));
    let object = idents.next().map(|p| ident(p, base));
    let target = idents.next().map(|p| ident(p, base));
    // The grammar guarantees kind and object; fall back to empty names rather than panic.
    TaskHeader {
        kind: kind.unwrap_or_else(|| Ident::synthetic("")),
        object: object.unwrap_or_else(|| Ident::synthetic("")),
        target,
        location,
        trailing_comment: None,
    }
}

fn lower_step(pair: Pair<'_, Rule>, base: usize) -> Step {
    let location = span_of(&pair, base);
    let mut inner = pair.into_inner();
    let skill = inner
        .next()
        .map(|p| ident(p, base))
        .unwrap_or_else(|| Ident::synthetic(""));
    let mut args = Vec::new();
    if let Some(list) = inner.next() {
        for arg in list.into_inner() {
            let arg_location = span_of(&arg, base);
            let Some(first) = arg.into_inner().next() else {
                continue;
            };
            match first.as_rule() {
                Rule::named_arg => {
                    let mut parts = first.into_inner();
                    let (Some(name), Some(value)) = (parts.next(), parts.next()) else {
                        continue;
                    };
                    args.push(Arg {
                        name: Some(ident(name, base)),
                        value: lower_value(value, base),
                        location: arg_location,
                    });
                }
                _ => args.push(Arg {
                    name: None,
                    value: lower_value(first, base),
                    location: arg_location,
                }),
            }
        }
    }
    Step {
        skill,
        args,
        location,
        comments: Vec::new(),
        trailing_comment: None,
        number: None,
    }
}

/// Lower a `value` (or one of its alternatives) to a [`Value`].
pub(crate) fn lower_value(pair: Pair<'_, Rule>, base: usize) -> Value {
    let location = span_of(&pair, base);
    let pair = if pair.as_rule() == Rule::value {
        match pair.into_inner().next() {
            Some(p) => p,
            None => {
                return Value {
                    kind: ValueKind::Null,
                    location,
                };
            }
        }
    } else {
        pair
    };
    let kind = match pair.as_rule() {
        Rule::quantity => {
            let mut parts = pair.into_inner();
            let number_text = parts
                .next()
                .map(|p| p.as_str().to_string())
                .unwrap_or_default();
            let unit = parts
                .next()
                .map(|p| p.as_str().to_string())
                .unwrap_or_default();
            ValueKind::Quantity(Quantity {
                value: number_text.parse().unwrap_or(f64::NAN),
                number_text,
                unit,
            })
        }
        Rule::number => ValueKind::Number(pair.as_str().parse().unwrap_or(f64::NAN)),
        Rule::string => ValueKind::Str(unescape(pair.as_str())),
        Rule::boolean => ValueKind::Bool(pair.as_str() == "true"),
        _ => ValueKind::Ident(pair.as_str().to_string()),
    };
    Value { kind, location }
}

fn unescape(quoted: &str) -> String {
    let inner = quoted
        .strip_prefix('"')
        .and_then(|s| s.strip_suffix('"'))
        .unwrap_or(quoted);
    let mut out = String::with_capacity(inner.len());
    let mut chars = inner.chars();
    while let Some(c) = chars.next() {
        if c == '\\' {
            match chars.next() {
                Some('n') => out.push('\n'),
                Some('t') => out.push('\t'),
                Some(other) => out.push(other),
                None => {}
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// Escape a string for a DSL string literal.
pub(crate) fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Build a `syntax` diagnostic at the farthest position pest reached in `text`
/// (which starts at byte `base` of the whole source).
pub(crate) fn syntax_diagnostic(
    error: &pest::error::Error<Rule>,
    text: &str,
    base: usize,
) -> Diagnostic {
    let (position, mut expected) = match error.parse_attempts() {
        Some(attempts) => {
            let mut names: Vec<String> = attempts
                .expected_tokens()
                .into_iter()
                .filter_map(|t| {
                    // ParsingToken is not exported by pest; its Display is the token text.
                    // Only punctuation is worth naming; words and single characters are
                    // covered by the rule names ("a value", "a name").
                    let t = t.to_string();
                    PUNCTUATION.contains(&t.as_str()).then(|| format!("`{t}`"))
                })
                .collect();
            for stack in attempts.call_stacks() {
                if let Some(rule) = stack.deepest.get_rule().or(stack.parent.as_ref())
                    && let Some(name) = rule_name(*rule)
                {
                    names.push(name.to_string());
                }
            }
            (attempts.max_position, names)
        }
        None => {
            let position = match error.location {
                pest::error::InputLocation::Pos(p) => p,
                pest::error::InputLocation::Span((s, _)) => s,
            };
            let names = match &error.variant {
                pest::error::ErrorVariant::ParsingError { positives, .. } => positives
                    .iter()
                    .filter_map(|r| rule_name(*r).map(str::to_string))
                    .collect(),
                pest::error::ErrorVariant::CustomError { .. } => Vec::new(),
            };
            (position, names)
        }
    };
    expected.sort();
    expected.dedup();
    if expected.iter().all(|e| e == "a comment") {
        expected.push("end of line".to_string());
    }
    let position = position.min(text.len());
    let found = found_at(text, position);
    let expected_text = join_alternatives(&expected);
    let mut d = Diagnostic::new(Code::Syntax, format!("unexpected {found}"))
        .at(Location::Span(Span::new(
            base + position,
            base + position + next_char_len(text, position),
        )))
        .found(found.clone());
    if let Some(e) = expected_text {
        d = d.expected(e);
    }
    d.help(syntax_help(text, position))
}

/// Literal tokens worth listing in an "expected" message.
const PUNCTUATION: [&str; 8] = ["(", ")", ",", ":", "{", "}", "..", "="];

fn next_char_len(text: &str, position: usize) -> usize {
    text.get(position..)
        .and_then(|s| s.chars().next())
        .map_or(0, char::len_utf8)
}

fn found_at(text: &str, position: usize) -> String {
    match text.get(position..).and_then(|s| s.chars().next()) {
        None => "end of line".to_string(),
        Some(c) => format!("`{c}`"),
    }
}

fn join_alternatives(items: &[String]) -> Option<String> {
    match items {
        [] => None,
        [one] => Some(one.clone()),
        [init @ .., last] => Some(format!("{} or {last}", init.join(", "))),
    }
}

fn syntax_help(text: &str, position: usize) -> String {
    let rest = text.get(position..).unwrap_or("");
    if rest.starts_with('{') || rest.starts_with('[') || text.trim_start().starts_with('{') {
        "this looks like JSON; `vlamotor check` reads JSON programs from `.json` files, and `vlm-check` detects the form".to_string()
    } else if rest.starts_with("in") {
        "`in` is not a unit: write lengths in m, cm or mm".to_string()
    } else if rest.starts_with('=') {
        "named arguments use a colon: `dy: -1 cm`".to_string()
    } else if rest.starts_with(';') {
        "write one skill call per line, without `;`".to_string()
    } else if text.matches('"').count() % 2 == 1 {
        "close the string with `\"`".to_string()
    } else if text.contains('(') && !text.contains(')') {
        "close the call with `)`".to_string()
    } else {
        "write one skill call per line: `skill(arg, name: value)`, e.g. `place_with_offset(plate, dy: -1 cm)`".to_string()
    }
}

/// A readable name for grammar rules that can appear in "expected" lists.
pub(crate) fn rule_name(rule: Rule) -> Option<&'static str> {
    Some(match rule {
        Rule::ident => "a name",
        Rule::value | Rule::arg | Rule::expr | Rule::call_arg => "a value",
        Rule::number => "a number",
        Rule::unit => "a unit",
        Rule::quantity => "a quantity",
        Rule::string => "a string",
        Rule::comment => "a comment",
        Rule::step | Rule::call | Rule::statement => "a skill call",
        Rule::task_header => "a task header",
        Rule::named_arg => "a named argument",
        Rule::param => "a parameter",
        Rule::param_type => "a type",
        Rule::clause => "a clause (category, covers, requires, ensures)",
        Rule::body => "a body `{ ... }`",
        Rule::skill_decl => "a skill declaration",
        Rule::EOI => "end of input",
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = "# The can slipped out.\ntask put_on(coke_can, blue_plate)\n\nrelocalize_object(coke_can)\nchange_gripper_width(6 cm)  # narrower\nplace_with_offset(blue_plate, dy: -1 cm)\nverify_success(coke_can, blue_plate, put_on)\n";

    #[test]
    fn parses_the_design_example() {
        let parsed = parse_program(EXAMPLE);
        assert!(parsed.diagnostics.is_empty(), "{:?}", parsed.diagnostics);
        let p = parsed.program;
        assert_eq!(p.leading_comments, ["The can slipped out."]);
        let task = p.task.unwrap();
        assert_eq!(
            (task.kind.name.as_str(), task.object.name.as_str()),
            ("put_on", "coke_can")
        );
        assert_eq!(p.steps.len(), 4);
        assert_eq!(p.steps[1].trailing_comment.as_deref(), Some("narrower"));
        match &p.steps[1].args[0].value.kind {
            ValueKind::Quantity(q) => assert_eq!((q.value, q.unit.as_str()), (6.0, "cm")),
            other => panic!("{other:?}"),
        }
        assert_eq!(p.steps[2].args[1].name.as_ref().unwrap().name, "dy");
        // Spans are byte offsets into the whole text.
        let Some(Location::Span(s)) = &p.steps[2].skill.location else {
            panic!()
        };
        assert_eq!(&EXAMPLE[s.start..s.end], "place_with_offset");
    }

    #[test]
    fn whole_program_rule_agrees_with_line_parsing() {
        let good = [
            EXAMPLE,
            "",
            "\n\n",
            "a()\r\nb(1, x: \"s\")\n",
            "task pick_up(x)",
        ];
        let bad = ["a(", "a(1 cm,,)", "task", "foo bar", "a(b: )", "a()\nb(\n"];
        for text in good {
            assert!(RepairParser::parse(Rule::program, text).is_ok(), "{text:?}");
            assert!(parse_program(text).diagnostics.is_empty(), "{text:?}");
        }
        for text in bad {
            assert!(
                RepairParser::parse(Rule::program, text).is_err(),
                "{text:?}"
            );
            assert!(!parse_program(text).diagnostics.is_empty(), "{text:?}");
        }
    }

    #[test]
    fn syntax_errors_point_at_the_real_position() {
        let text = "relocalize_object(can)\nchange_gripper_width(6 cm\nretry_grasp(can))\n";
        let parsed = parse_program(text);
        assert_eq!(parsed.diagnostics.len(), 2, "{:?}", parsed.diagnostics);
        let Some(Location::Span(s)) = &parsed.diagnostics[0].location else {
            panic!()
        };
        assert_eq!(s.line_column(text), (2, 26));
        let expected = parsed.diagnostics[0].expected.as_deref().unwrap_or("");
        assert!(expected.contains("`)`"), "{expected}");
        let Some(Location::Span(s)) = &parsed.diagnostics[1].location else {
            panic!()
        };
        assert_eq!(s.line_column(text), (3, 17));
        // The good line is still there.
        assert_eq!(parsed.program.steps.len(), 1);
    }

    #[test]
    fn task_header_only_first() {
        let parsed = parse_program("a()\ntask pick_up(x)\n");
        assert_eq!(parsed.diagnostics.len(), 1);
        assert!(
            parsed.diagnostics[0]
                .message
                .contains("before the first step")
        );
        // `task_x(...)` is a step, not a header.
        let parsed = parse_program("task_x(a)\n");
        assert!(parsed.diagnostics.is_empty());
        assert_eq!(parsed.program.steps[0].skill.name, "task_x");
    }

    #[test]
    fn strings_round_trip_through_escape() {
        for s in ["plain", "with \"quotes\"", "back\\slash", "tab\tnew\nline"] {
            assert_eq!(unescape(&escape(s)), s);
        }
    }
}
