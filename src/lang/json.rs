//! The JSON form of programs: reading a `serde_json::Value` into the shared syntax tree.
//!
//! Locations are JSON Pointers. Numbers are SI; strings with units (`"6 cm"`) become
//! quantities, identifier-like strings become names. Writing JSON needs parameter names
//! for positional DSL arguments, so it lives in [`super::printer`].

use serde_json::Value as Json;

use super::ast::{
    Arg, Form, Ident, Program, Quantity, Step, StepNumber, TaskHeader, Value, ValueKind,
};
use super::parser::MAX_STEPS;
use crate::diag::{Code, Diagnostic, Location, Severity, pointer_token};

/// Read a JSON program. Never fails: shape problems come back as `schema` diagnostics
/// and the program holds every step that could be read.
pub fn read_json_program(root: &Json) -> (Program, Vec<Diagnostic>) {
    let mut diagnostics = Vec::new();
    let mut program = Program {
        form: Form::Json,
        task: None,
        steps: Vec::new(),
        leading_comments: Vec::new(),
        trailing_comments: Vec::new(),
    };
    let steps = match root {
        Json::Array(steps) => {
            diagnostics.push(
                Diagnostic::new(Code::Schema, "the program is a bare array of steps")
                    .with_severity(Severity::Warning)
                    .at(Location::Pointer(String::new()))
                    .expected("an object {\"steps\": [...]}")
                    .found("an array")
                    .help("wrap the steps: {\"steps\": [...]}; add \"task\" to name the task"),
            );
            Some((steps, "/".to_string()))
        }
        Json::Object(map) => {
            for (key, value) in map {
                match key.as_str() {
                    "task" => program.task = read_task(value, &mut diagnostics),
                    "steps" | "comments" | "trailing_comments" => {}
                    other => diagnostics.push(
                        Diagnostic::new(
                            Code::Schema,
                            format!("unknown field `{other}` is ignored"),
                        )
                        .with_severity(Severity::Warning)
                        .at(Location::Pointer(format!("/{}", pointer_token(other))))
                        .expected("task, steps")
                        .suggest(crate::diag::did_you_mean(other, ["task", "steps"])),
                    ),
                }
            }
            program.leading_comments =
                read_comments(map.get("comments"), "/comments", &mut diagnostics);
            program.trailing_comments = read_comments(
                map.get("trailing_comments"),
                "/trailing_comments",
                &mut diagnostics,
            );
            match map.get("steps") {
                Some(Json::Array(steps)) => Some((steps, "/steps/".to_string())),
                Some(other) => {
                    diagnostics.push(
                        Diagnostic::new(Code::Schema, "`steps` must be an array of step objects")
                            .at(Location::Pointer("/steps".to_string()))
                            .expected("an array")
                            .found(json_noun(other)),
                    );
                    None
                }
                None => {
                    diagnostics.push(
                        Diagnostic::new(Code::Schema, "the program has no `steps`")
                            .at(Location::Pointer(String::new()))
                            .expected("{\"steps\": [{\"step\": 1, \"skill\": ..., \"arguments\": {...}}]}")
                            .help("add a `steps` array"),
                    );
                    None
                }
            }
        }
        other => {
            diagnostics.push(
                Diagnostic::new(
                    Code::Schema,
                    "a JSON program must be an object with `steps`",
                )
                .at(Location::Pointer(String::new()))
                .expected("an object")
                .found(json_noun(other)),
            );
            None
        }
    };
    if let Some((steps, prefix)) = steps {
        if steps.len() > MAX_STEPS {
            diagnostics.push(
                Diagnostic::new(
                    Code::InputLimit,
                    format!(
                        "the program has {} steps, more than {MAX_STEPS}",
                        steps.len()
                    ),
                )
                .at(Location::Pointer(prefix.trim_end_matches('/').to_string())),
            );
        }
        for (i, step) in steps.iter().take(MAX_STEPS).enumerate() {
            let at = if prefix == "/" {
                format!("/{i}")
            } else {
                format!("{prefix}{i}")
            };
            if let Some(step) = read_step(step, &at, &mut diagnostics) {
                program.steps.push(step);
            }
        }
    }
    (program, diagnostics)
}

fn read_comments(value: Option<&Json>, at: &str, diagnostics: &mut Vec<Diagnostic>) -> Vec<String> {
    match value {
        None | Some(Json::Null) => Vec::new(),
        Some(Json::String(s)) => s.lines().map(str::to_string).collect(),
        Some(Json::Array(items)) if items.iter().all(Json::is_string) => items
            .iter()
            .filter_map(|c| c.as_str().map(str::to_string))
            .collect(),
        Some(other) => {
            diagnostics.push(
                Diagnostic::new(Code::Schema, "comments must be an array of strings")
                    .with_severity(Severity::Warning)
                    .at(Location::Pointer(at.to_string()))
                    .found(json_noun(other)),
            );
            Vec::new()
        }
    }
}

fn read_task(value: &Json, diagnostics: &mut Vec<Diagnostic>) -> Option<TaskHeader> {
    let Json::Object(map) = value else {
        if value.is_null() {
            return None;
        }
        diagnostics.push(
            Diagnostic::new(Code::Schema, "`task` must be an object")
                .at(Location::Pointer("/task".to_string()))
                .expected("{\"kind\": ..., \"object\": ..., \"target\": ...}")
                .found(json_noun(value)),
        );
        return None;
    };
    let mut field = |name: &str, required: bool| -> Option<Ident> {
        let at = format!("/task/{name}");
        match map.get(name) {
            Some(Json::String(s)) => {
                check_name(s, "a name", &at, diagnostics);
                Some(Ident {
                    name: s.clone(),
                    location: Some(Location::Pointer(at)),
                })
            }
            None | Some(Json::Null) if !required => None,
            None => {
                diagnostics.push(
                    Diagnostic::new(Code::Schema, format!("`task` has no `{name}`"))
                        .at(Location::Pointer("/task".to_string()))
                        .expected(format!("a string `{name}`")),
                );
                None
            }
            Some(other) => {
                diagnostics.push(
                    Diagnostic::new(Code::Schema, format!("`task.{name}` must be a string"))
                        .at(Location::Pointer(at))
                        .expected("a string")
                        .found(json_noun(other)),
                );
                None
            }
        }
    };
    let kind = field("kind", true);
    let object = field("object", true);
    let target = field("target", false);
    for key in map.keys() {
        if !matches!(key.as_str(), "kind" | "object" | "target" | "instruction") {
            diagnostics.push(
                Diagnostic::new(
                    Code::Schema,
                    format!("unknown field `task.{key}` is ignored"),
                )
                .with_severity(Severity::Warning)
                .at(Location::Pointer(format!("/task/{}", pointer_token(key))))
                .expected("kind, object, target")
                .suggest(crate::diag::did_you_mean(key, ["kind", "object", "target"])),
            );
        }
    }
    Some(TaskHeader {
        kind: kind?,
        object: object?,
        target,
        location: Some(Location::Pointer("/task".to_string())),
        trailing_comment: None,
    })
}

fn read_step(value: &Json, at: &str, diagnostics: &mut Vec<Diagnostic>) -> Option<Step> {
    let Json::Object(map) = value else {
        diagnostics.push(
            Diagnostic::new(Code::Schema, "a step must be an object")
                .at(Location::Pointer(at.to_string()))
                .expected("{\"step\": n, \"skill\": \"...\", \"arguments\": {...}}")
                .found(json_noun(value)),
        );
        return None;
    };
    let skill = match map.get("skill") {
        Some(Json::String(s)) => {
            let pointer = format!("{at}/skill");
            check_name(s, "a skill", &pointer, diagnostics);
            Ident {
                name: s.clone(),
                location: Some(Location::Pointer(pointer)),
            }
        }
        Some(other) => {
            diagnostics.push(
                Diagnostic::new(Code::Schema, "`skill` must be a string")
                    .at(Location::Pointer(format!("{at}/skill")))
                    .expected("a skill name")
                    .found(json_noun(other)),
            );
            return None;
        }
        None => {
            diagnostics.push(
                Diagnostic::new(Code::Schema, "the step has no `skill`")
                    .at(Location::Pointer(at.to_string()))
                    .expected("a string field `skill`")
                    .suggest(
                        map.keys()
                            .filter(|k| crate::diag::edit_distance(k, "skill") <= 2)
                            .cloned()
                            .collect(),
                    )
                    .help("every step names its skill: {\"skill\": \"retry_grasp\", ...}"),
            );
            return None;
        }
    };
    let number = map.get("step").map(|v| StepNumber {
        value: v.as_i64(),
        location: Some(Location::Pointer(format!("{at}/step"))),
    });
    let mut args = Vec::new();
    match map.get("arguments") {
        None | Some(Json::Null) => {}
        Some(Json::Object(arguments)) => {
            for (name, value) in arguments {
                let pointer = format!("{at}/arguments/{}", pointer_token(name));
                check_name(name, "a parameter", &pointer, diagnostics);
                match read_value(value) {
                    Some(kind) => args.push(Arg {
                        name: Some(Ident {
                            name: name.clone(),
                            location: Some(Location::Pointer(pointer.clone())),
                        }),
                        value: Value {
                            kind,
                            location: Some(Location::Pointer(pointer.clone())),
                        },
                        location: Some(Location::Pointer(pointer)),
                    }),
                    None => diagnostics.push(
                        Diagnostic::new(
                            Code::Schema,
                            format!("argument `{name}` must be a number, a string or a boolean"),
                        )
                        .at(Location::Pointer(pointer))
                        .found(json_noun(value)),
                    ),
                }
            }
        }
        Some(other) => diagnostics.push(
            Diagnostic::new(Code::Schema, "`arguments` must be an object of name: value")
                .at(Location::Pointer(format!("{at}/arguments")))
                .expected("an object")
                .found(json_noun(other)),
        ),
    }
    for key in map.keys() {
        if !matches!(
            key.as_str(),
            "step" | "skill" | "arguments" | "comments" | "comment"
        ) {
            diagnostics.push(
                Diagnostic::new(
                    Code::Schema,
                    format!("unknown step field `{key}` is ignored"),
                )
                .with_severity(Severity::Warning)
                .at(Location::Pointer(format!("{at}/{}", pointer_token(key))))
                .expected("step, skill, arguments")
                .suggest(crate::diag::did_you_mean(
                    key,
                    ["step", "skill", "arguments"],
                )),
            );
        }
    }
    let comments = read_comments(map.get("comments"), &format!("{at}/comments"), diagnostics);
    let trailing_comment = map
        .get("comment")
        .and_then(Json::as_str)
        .map(str::to_string);
    Some(Step {
        skill,
        args,
        location: Some(Location::Pointer(at.to_string())),
        comments,
        trailing_comment,
        number,
    })
}

/// Names of skills, parameters, task kinds and objects are identifiers in both forms: one
/// that is not (`"0uccess"`, `"red cube"`) could not be written as DSL, so it is an error
/// here, while the checker still says which skill or object was probably meant.
fn check_name(name: &str, what: &str, pointer: &str, diagnostics: &mut Vec<Diagnostic>) {
    if !crate::scene::is_identifier(name) {
        diagnostics.push(
            Diagnostic::new(
                Code::Schema,
                format!("`{name}` is not {what} name: names are letters, digits and `_`, not starting with a digit"),
            )
            .at(Location::Pointer(pointer.to_string()))
            .expected("a name such as `coke_can`"),
        );
    }
}

/// A JSON scalar as a literal; `None` for arrays and objects.
fn read_value(value: &Json) -> Option<ValueKind> {
    Some(match value {
        Json::Null => ValueKind::Null,
        Json::Bool(b) => ValueKind::Bool(*b),
        Json::Number(n) => ValueKind::Number(n.as_f64().unwrap_or(f64::NAN)),
        Json::String(s) => parse_string_value(s),
        Json::Array(_) | Json::Object(_) => return None,
    })
}

/// Interpret a JSON string: `"6 cm"` is a quantity, `"coke_can"` a name, anything else text.
/// `"true"` and `"false"` are text: in the DSL they are booleans, not names, so reading them
/// as names would print a program whose meaning changed.
pub fn parse_string_value(s: &str) -> ValueKind {
    let t = s.trim();
    if let Some(q) = parse_quantity(t) {
        return ValueKind::Quantity(q);
    }
    if crate::scene::is_identifier(t) && !matches!(t, "true" | "false") {
        return ValueKind::Ident(t.to_string());
    }
    ValueKind::Str(s.to_string())
}

fn parse_quantity(t: &str) -> Option<Quantity> {
    let split = t.find(|c: char| c.is_ascii_alphabetic())?;
    let (number, unit) = t.split_at(split);
    let number = number.trim();
    let unit = unit.trim();
    if number.is_empty() || !unit.chars().all(|c| c.is_ascii_alphabetic()) {
        return None;
    }
    if !super::units::is_plain_decimal(number) {
        return None;
    }
    let value: f64 = number.parse().ok()?;
    Some(Quantity {
        value,
        number_text: number.to_string(),
        unit: unit.to_string(),
    })
}

/// "an object", "an array"… for messages.
pub fn json_noun(value: &Json) -> String {
    match value {
        Json::Null => "null",
        Json::Bool(_) => "a boolean",
        Json::Number(_) => "a number",
        Json::String(_) => "a string",
        Json::Array(_) => "an array",
        Json::Object(_) => "an object",
    }
    .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_design_example() {
        let json: Json = serde_json::from_str(
            r#"{"task": {"kind": "put_on", "object": "coke_can", "target": "blue_plate"},
                "steps": [{"step": 1, "skill": "relocalize_object", "arguments": {"object": "coke_can"}},
                          {"step": 2, "skill": "change_gripper_width", "arguments": {"width": 0.06}},
                          {"step": 3, "skill": "place_with_offset", "arguments": {"target": "blue_plate", "dy": "-1 cm"}}]}"#,
        )
        .unwrap();
        let (p, d) = read_json_program(&json);
        assert!(d.is_empty(), "{d:?}");
        assert_eq!(p.form, Form::Json);
        assert_eq!(p.steps.len(), 3);
        assert_eq!(p.steps[1].args[0].value.kind, ValueKind::Number(0.06));
        assert!(
            matches!(&p.steps[2].args[1].value.kind, ValueKind::Quantity(q) if q.unit == "cm" && q.value == -1.0)
        );
        assert_eq!(
            p.steps[2].args[1].location,
            Some(Location::Pointer("/steps/2/arguments/dy".into()))
        );
    }

    #[test]
    fn bare_array_warns_and_bad_steps_are_schema_errors() {
        let json: Json = serde_json::from_str(
            r#"[{"skill": "release_object"}, {"skil": "x"}, {"skill": 3}, {"skill": "a", "arguments": [1]}, 7]"#,
        )
        .unwrap();
        let (p, d) = read_json_program(&json);
        assert_eq!(p.steps.len(), 2);
        let codes: Vec<_> = d.iter().map(|d| (d.code, d.severity)).collect();
        assert_eq!(codes[0], (Code::Schema, Severity::Warning));
        assert_eq!(d.iter().filter(|d| d.is_error()).count(), 4);
        assert_eq!(d[1].suggestions, ["skil"]);
        assert_eq!(d[1].location, Some(Location::Pointer("/1".into())));
    }

    #[test]
    fn string_values() {
        assert!(matches!(parse_string_value("6 cm"), ValueKind::Quantity(q) if q.value == 6.0));
        assert!(matches!(parse_string_value("6cm"), ValueKind::Quantity(_)));
        assert_eq!(
            parse_string_value("coke_can"),
            ValueKind::Ident("coke_can".into())
        );
        assert_eq!(
            parse_string_value("the can"),
            ValueKind::Str("the can".into())
        );
        assert_eq!(parse_string_value("1e5"), ValueKind::Str("1e5".into()));
        // Booleans in the DSL, so not names: a quoted one stays text in both forms.
        assert_eq!(parse_string_value("true"), ValueKind::Str("true".into()));
        assert_eq!(
            parse_string_value(" false"),
            ValueKind::Str(" false".into())
        );
        assert_eq!(
            parse_string_value("truely"),
            ValueKind::Ident("truely".into())
        );
    }
}
