//! Printing programs: canonical DSL text and the JSON form.
//!
//! Both need to know each skill's parameters (names of positional arguments, which
//! parameters are required, which dimension a bare JSON number has), which `lang` does
//! not know: callers pass a [`Signatures`] (the skill registry implements it).
//!
//! Canonical DSL: leading comments, the task header, a blank line, then one step per
//! line; a blank line before every comment block that follows a step; the longest prefix
//! of given parameters that are required or names (objects, tasks, enum members) written
//! positionally, the others by name; quantities as written,
//! and SI numbers from JSON in cm / deg / s (mm under 1 cm, m from 1 m).

use std::fmt::Write as _;

use serde_json::{Map, Value as Json, json};

use super::ast::{Arg, Form, Program, Step, Value, ValueKind};
use super::parser::escape;
use super::units::{Dimension, Unit, format_number, format_si, is_plain_decimal};

/// What the printer needs to know about one parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamSig {
    /// Its name.
    pub name: String,
    /// Printed positionally when it and every parameter before it are given: required
    /// parameters and names (objects, task kinds, enum members) read well without a label.
    pub positional: bool,
    /// The dimension of a length/angle/duration parameter.
    pub dimension: Option<Dimension>,
}

/// Parameter lists by skill name.
pub trait Signatures {
    /// The parameters of `skill` in declared order, or `None` for an unknown skill.
    fn params(&self, skill: &str) -> Option<Vec<ParamSig>>;
}

/// No skill is known: steps print exactly as written.
pub struct NoSignatures;

impl Signatures for NoSignatures {
    fn params(&self, _skill: &str) -> Option<Vec<ParamSig>> {
        None
    }
}

/// Why a program cannot be written as JSON.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ToJsonError {
    /// A positional argument of a skill the registry does not know.
    #[error("step {step}: positional arguments of unknown skill `{skill}` have no names")]
    UnknownSkill {
        /// 1-based step.
        step: usize,
        /// The skill.
        skill: String,
    },
    /// More positional arguments than parameters.
    #[error(
        "step {step}: `{skill}` takes {max} parameters, {given} positional arguments were given"
    )]
    TooManyArguments {
        /// 1-based step.
        step: usize,
        /// The skill.
        skill: String,
        /// Declared.
        max: usize,
        /// Given.
        given: usize,
    },
    /// The same parameter given twice: a JSON object has one value per name.
    #[error("step {step}: `{skill}` is given `{name}` twice")]
    DuplicateArgument {
        /// 1-based step.
        step: usize,
        /// The skill.
        skill: String,
        /// The parameter.
        name: String,
    },
    /// A unit the language does not know.
    #[error("step {step}: `{text}` has an unknown unit")]
    UnknownUnit {
        /// 1-based step.
        step: usize,
        /// The quantity as written.
        text: String,
    },
}

/// Print canonical DSL text.
pub fn to_dsl(program: &Program, sigs: &dyn Signatures) -> String {
    let mut out = String::new();
    for c in &program.leading_comments {
        push_comment(&mut out, c);
    }
    if let Some(task) = &program.task {
        let _ = write!(out, "task {}({}", task.kind.name, task.object.name);
        if let Some(t) = &task.target {
            let _ = write!(out, ", {}", t.name);
        }
        out.push(')');
        if let Some(c) = &task.trailing_comment {
            let _ = write!(out, "  {}", comment_line(c));
        }
        out.push('\n');
        if !program.steps.is_empty() {
            out.push('\n');
        }
    } else if !program.leading_comments.is_empty() && !program.steps.is_empty() {
        out.push('\n');
    }
    for (i, step) in program.steps.iter().enumerate() {
        if i > 0 && !step.comments.is_empty() {
            out.push('\n');
        }
        for c in &step.comments {
            push_comment(&mut out, c);
        }
        out.push_str(&step_to_dsl(step, program.form, sigs));
        if let Some(c) = &step.trailing_comment {
            let _ = write!(out, "  {}", comment_line(c));
        }
        out.push('\n');
    }
    if !program.trailing_comments.is_empty()
        && (!program.steps.is_empty() || program.task.is_some())
    {
        out.push('\n');
    }
    for c in &program.trailing_comments {
        push_comment(&mut out, c);
    }
    out
}

fn comment_line(c: &str) -> String {
    if c.is_empty() {
        "#".to_string()
    } else {
        format!("# {c}")
    }
}

fn push_comment(out: &mut String, c: &str) {
    out.push_str(&comment_line(c));
    out.push('\n');
}

/// One step of a program read from `form` as DSL: `skill(pos, name: value)`. A bare number
/// of a JSON program is SI and gets its unit; one of a DSL program is a missing unit, and
/// printing must not supply it.
pub fn step_to_dsl(step: &Step, form: Form, sigs: &dyn Signatures) -> String {
    let si = |param: &ParamSig| match form {
        Form::Json => param.dimension,
        Form::Dsl => None,
    };
    let params = sigs.params(&step.skill.name);
    let args: Vec<String> = match params.as_deref().and_then(|p| order_args(step, p)) {
        Some(ordered) => ordered
            .into_iter()
            .map(|(param, arg, positional)| {
                let value = value_to_dsl(&arg.value, si(param));
                if positional {
                    value
                } else {
                    format!("{}: {value}", param.name)
                }
            })
            .collect(),
        None => step
            .args
            .iter()
            .map(|arg| {
                let value = value_to_dsl(&arg.value, None);
                match &arg.name {
                    Some(n) => format!("{}: {value}", n.name),
                    None => value,
                }
            })
            .collect(),
    };
    format!("{}({})", step.skill.name, args.join(", "))
}

/// Match arguments to parameters in declared order; `None` if they do not fit cleanly
/// (unknown names, duplicates, too many, a positional argument after a named one), in
/// which case the step prints as written.
fn order_args<'a>(
    step: &'a Step,
    params: &'a [ParamSig],
) -> Option<Vec<(&'a ParamSig, &'a Arg, bool)>> {
    let mut slots: Vec<Option<&Arg>> = vec![None; params.len()];
    let mut next_positional = 0;
    let mut named_seen = false;
    for arg in &step.args {
        named_seen |= arg.name.is_some();
        let index = match &arg.name {
            // Which parameter it was meant for is the checker's question; naming one here
            // would answer it.
            None if named_seen => return None,
            None => {
                let i = next_positional;
                next_positional += 1;
                i
            }
            Some(n) => params.iter().position(|p| p.name == n.name)?,
        };
        let slot = slots.get_mut(index)?;
        if slot.is_some() {
            return None;
        }
        *slot = Some(arg);
    }
    let mut out = Vec::new();
    let mut positional_run = true;
    for (param, slot) in params.iter().zip(slots) {
        match slot {
            Some(arg) if !matches!(arg.value.kind, ValueKind::Null) => {
                positional_run &= param.positional;
                out.push((param, arg, positional_run));
            }
            _ => positional_run = false,
        }
    }
    Some(out)
}

/// A literal as DSL; `dimension` is the SI dimension a bare number has (JSON programs only).
fn value_to_dsl(value: &Value, dimension: Option<Dimension>) -> String {
    match &value.kind {
        ValueKind::Quantity(q) => format!("{} {}", q.number_text, q.unit),
        ValueKind::Number(n) => match dimension {
            Some(d) => format_si(*n, d),
            None => number_literal(*n),
        },
        ValueKind::Ident(s) => s.clone(),
        ValueKind::Str(s) => escape(s),
        ValueKind::Bool(b) => b.to_string(),
        ValueKind::Null => "null".to_string(),
    }
}

/// A bare DSL number, written so that it reads back as the same value: the shortest decimal
/// that does, in exponent form when it is very large or very small, and an overflowing
/// literal for infinity (what an overflowing literal was read as).
fn number_literal(n: f64) -> String {
    if n.is_infinite() {
        return if n > 0.0 { "1e999" } else { "-1e999" }.to_string();
    }
    let a = n.abs();
    if a != 0.0 && !(1e-6..1e16).contains(&a) {
        format!("{n:e}")
    } else {
        format!("{n}")
    }
}

/// Write the JSON form: quantities of their parameter's dimension as SI numbers (others as
/// strings, see `value_to_json`), every argument by name, steps numbered 1..n.
pub fn to_json(program: &Program, sigs: &dyn Signatures) -> Result<Json, ToJsonError> {
    let mut root = Map::new();
    if !program.leading_comments.is_empty() {
        root.insert("comments".into(), json!(program.leading_comments));
    }
    if let Some(task) = &program.task {
        let mut t = Map::new();
        t.insert("kind".into(), json!(task.kind.name));
        t.insert("object".into(), json!(task.object.name));
        if let Some(target) = &task.target {
            t.insert("target".into(), json!(target.name));
        }
        root.insert("task".into(), Json::Object(t));
    }
    let mut steps = Vec::new();
    for (i, step) in program.steps.iter().enumerate() {
        let params = sigs.params(&step.skill.name);
        let mut arguments = Map::new();
        let mut positional = 0;
        for arg in &step.args {
            let name = match (&arg.name, &params) {
                (Some(n), _) => n.name.clone(),
                (None, Some(p)) => {
                    let name = p.get(positional).map(|p| p.name.clone()).ok_or_else(|| {
                        ToJsonError::TooManyArguments {
                            step: i + 1,
                            skill: step.skill.name.clone(),
                            max: p.len(),
                            given: step.args.iter().filter(|a| a.name.is_none()).count(),
                        }
                    })?;
                    positional += 1;
                    name
                }
                (None, None) => {
                    return Err(ToJsonError::UnknownSkill {
                        step: i + 1,
                        skill: step.skill.name.clone(),
                    });
                }
            };
            let dimension = params
                .as_ref()
                .and_then(|p| p.iter().find(|p| p.name == name))
                .and_then(|p| p.dimension);
            let value = value_to_json(&arg.value, dimension, i + 1)?;
            if arguments.insert(name.clone(), value).is_some() {
                return Err(ToJsonError::DuplicateArgument {
                    step: i + 1,
                    skill: step.skill.name.clone(),
                    name,
                });
            }
        }
        let mut s = Map::new();
        s.insert("step".into(), json!(i + 1));
        s.insert("skill".into(), json!(step.skill.name));
        s.insert("arguments".into(), Json::Object(arguments));
        if !step.comments.is_empty() {
            s.insert("comments".into(), json!(step.comments));
        }
        if let Some(c) = &step.trailing_comment {
            s.insert("comment".into(), json!(c));
        }
        steps.push(Json::Object(s));
    }
    root.insert("steps".into(), Json::Array(steps));
    if !program.trailing_comments.is_empty() {
        root.insert("trailing_comments".into(), json!(program.trailing_comments));
    }
    Ok(Json::Object(root))
}

/// A literal in the JSON form. A quantity of the parameter's own dimension becomes a bare SI
/// number, which is how the JSON form writes it; any other quantity (an angle given for a
/// width, a quantity for a parameter the skill does not have) stays a `"20 deg"` string,
/// because a bare number would silently change its meaning and the checker could no longer
/// report the mistake.
fn value_to_json(
    value: &Value,
    dimension: Option<Dimension>,
    step: usize,
) -> Result<Json, ToJsonError> {
    Ok(match &value.kind {
        ValueKind::Quantity(q) => match Unit::from_symbol(&q.unit) {
            Some(u) if Some(u.dimension()) == dimension => json_number(u.to_si(q.value)),
            Some(u) => {
                let number = if is_plain_decimal(&q.number_text) {
                    q.number_text.clone()
                } else {
                    format_number(q.value)
                };
                json!(format!("{number} {}", u.symbol()))
            }
            None => {
                return Err(ToJsonError::UnknownUnit {
                    step,
                    text: format!("{} {}", q.number_text, q.unit),
                });
            }
        },
        ValueKind::Number(n) => json_number(*n),
        ValueKind::Ident(s) | ValueKind::Str(s) => json!(s),
        ValueKind::Bool(b) => json!(b),
        ValueKind::Null => Json::Null,
    })
}

fn json_number(n: f64) -> Json {
    // Whole numbers print without a fraction so `2` stays `2`, not `2.0`.
    if n.fract() == 0.0 && n.abs() < 1e15 {
        json!(n as i64)
    } else {
        serde_json::Number::from_f64(n).map_or(Json::Null, Json::Number)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lang::json::read_json_program;
    use crate::lang::parse_program;

    struct Sigs;
    impl Signatures for Sigs {
        fn params(&self, skill: &str) -> Option<Vec<ParamSig>> {
            let p = |name: &str, positional, dimension| ParamSig {
                name: name.into(),
                positional,
                dimension,
            };
            match skill {
                "place_with_offset" => Some(vec![
                    p("target", true, None),
                    p("dx", false, Some(Dimension::Length)),
                    p("dy", false, Some(Dimension::Length)),
                ]),
                "change_gripper_width" => Some(vec![p("width", true, Some(Dimension::Length))]),
                "release_object" => Some(vec![]),
                _ => None,
            }
        }
    }

    const CANONICAL: &str = "# header\ntask put_on(can, plate)\n\nchange_gripper_width(6 cm)  # narrower\n\n# then place\nplace_with_offset(plate, dy: -1 cm)\nrelease_object()\n";

    #[test]
    fn canonical_text_is_a_fixpoint() {
        let p = parse_program(CANONICAL).program;
        assert_eq!(to_dsl(&p, &Sigs), CANONICAL);
    }

    #[test]
    fn dsl_json_dsl_round_trip() {
        let p = parse_program(CANONICAL).program;
        let json = to_json(&p, &Sigs).unwrap();
        assert_eq!(json["steps"][0]["arguments"]["width"], json!(0.06));
        assert_eq!(json["steps"][1]["arguments"]["dy"], json!(-0.01));
        let (back, d) = read_json_program(&json);
        assert!(d.is_empty(), "{d:?}");
        assert_eq!(to_dsl(&back, &Sigs), CANONICAL);
    }

    #[test]
    fn named_required_arguments_become_positional() {
        let p = parse_program("place_with_offset(dy: 2 cm, target: plate)\n").program;
        assert_eq!(to_dsl(&p, &Sigs), "place_with_offset(plate, dy: 2 cm)\n");
        let p = parse_program("mystery(a, b: 1)\n").program;
        assert_eq!(to_dsl(&p, &Sigs), "mystery(a, b: 1)\n");
        assert!(matches!(
            to_json(&p, &Sigs),
            Err(ToJsonError::UnknownSkill { step: 1, .. })
        ));
    }

    #[test]
    fn a_bare_number_of_a_dsl_program_stays_bare() {
        // In DSL a unit-less width is a mistake for the checker to report, not metres.
        let p = parse_program("change_gripper_width(0.06)\n").program;
        assert_eq!(to_dsl(&p, &Sigs), "change_gripper_width(0.06)\n");
        let (back, _) = read_json_program(&json!({"steps": [
            {"step": 1, "skill": "change_gripper_width", "arguments": {"width": 0.06}}
        ]}));
        assert_eq!(to_dsl(&back, &Sigs), "change_gripper_width(6 cm)\n");
    }

    #[test]
    fn a_quantity_of_the_wrong_dimension_keeps_its_unit_in_json() {
        let p = parse_program("change_gripper_width(20 deg)\nplace_with_offset(plate, dz: 1 cm)\n")
            .program;
        let json = to_json(&p, &Sigs).unwrap();
        assert_eq!(json["steps"][0]["arguments"]["width"], json!("20 deg"));
        assert_eq!(json["steps"][1]["arguments"]["dz"], json!("1 cm"));
        let (back, d) = read_json_program(&json);
        assert!(d.is_empty(), "{d:?}");
        assert_eq!(to_json(&back, &Sigs).unwrap(), json);
    }

    #[test]
    fn a_bare_number_prints_as_the_same_value() {
        for (written, printed) in [
            ("0.06", "0.06"),
            ("1.23456789012", "1.23456789012"),
            ("1e-12", "1e-12"),
            ("1e300", "1e300"),
            ("-2.5E3", "-2500"),
            ("2e2222222", "1e999"),
            ("-2e2222222", "-1e999"),
        ] {
            let p = parse_program(&format!("mystery(x: {written})\n")).program;
            let dsl = to_dsl(&p, &Sigs);
            assert_eq!(dsl, format!("mystery(x: {printed})\n"));
            let again = parse_program(&dsl).program;
            let value = |p: &Program| match p.steps[0].args[0].value.kind {
                ValueKind::Number(n) => n,
                _ => panic!("not a number"),
            };
            assert_eq!(value(&again).to_bits(), value(&p).to_bits(), "{written}");
        }
    }

    #[test]
    fn a_quoted_boolean_stays_text_in_both_forms() {
        let json = json!({"steps": [
            {"step": 1, "skill": "mystery", "arguments": {"on": "true", "off": false}}
        ]});
        let (p, d) = read_json_program(&json);
        assert!(d.is_empty(), "{d:?}");
        let dsl = to_dsl(&p, &Sigs);
        assert_eq!(dsl, "mystery(on: \"true\", off: false)\n");
        let again = parse_program(&dsl).program;
        assert_eq!(to_dsl(&again, &Sigs), dsl);
    }

    #[test]
    fn a_parameter_given_twice_has_no_json_form() {
        let p = parse_program("change_gripper_width(6 cm, width: 5 cm)\n").program;
        assert_eq!(
            to_json(&p, &Sigs),
            Err(ToJsonError::DuplicateArgument {
                step: 1,
                skill: "change_gripper_width".into(),
                name: "width".into()
            })
        );
    }

    #[test]
    fn a_positional_argument_after_a_named_one_prints_as_written() {
        let p = parse_program("place_with_offset(plate, dy: -1, cm)\n").program;
        assert_eq!(to_dsl(&p, &Sigs), "place_with_offset(plate, dy: -1, cm)\n");
    }
}
