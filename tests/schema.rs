//! The program schemas: `strict` obeys OpenAI's strict structured-output rules (checked by
//! a rule checker written here, not just "it parses"), and the schemas accept the
//! programs the checker accepts and reject malformed ones.

use serde_json::{Value as Json, json};

use vlamotor::check::input::{detect_form, read_program};
use vlamotor::check::schema::{Profile, program_schema};
use vlamotor::check::{CheckOptions, check_program};
use vlamotor::skills::Registry;

const ALLOWED: &[&str] = &[
    "type",
    "properties",
    "required",
    "additionalProperties",
    "items",
    "enum",
    "anyOf",
    "description",
    "$defs",
    "$ref",
    "pattern",
    "minimum",
    "maximum",
    "minItems",
    "maxItems",
    "exclusiveMinimum",
    "exclusiveMaximum",
    "format",
];

/// OpenAI strict mode: every rule of OpenAI's structured outputs, plus its size limits.
fn strict_violations(schema: &Json) -> Vec<String> {
    let mut out = Vec::new();
    let root = schema.as_object().expect("schema is an object");
    if root.get("type") != Some(&json!("object")) {
        out.push("root must be type object".into());
    }
    if root.contains_key("anyOf") {
        out.push("root must not be anyOf".into());
    }
    let mut properties = 0;
    let mut enum_values = 0;
    walk(schema, "", 0, &mut out, &mut properties, &mut enum_values);
    if properties > 5000 {
        out.push(format!("{properties} properties, more than 5000"));
    }
    if enum_values > 1000 {
        out.push(format!("{enum_values} enum values, more than 1000"));
    }
    out
}

fn walk(
    s: &Json,
    at: &str,
    depth: usize,
    out: &mut Vec<String>,
    properties: &mut usize,
    enums: &mut usize,
) {
    let Some(map) = s.as_object() else {
        out.push(format!("{at}: subschema is not an object"));
        return;
    };
    for key in map.keys() {
        if !ALLOWED.contains(&key.as_str()) {
            out.push(format!(
                "{at}: keyword `{key}` is not allowed in strict mode"
            ));
        }
    }
    let is_object = match map.get("type") {
        Some(Json::String(t)) => t == "object",
        Some(Json::Array(ts)) => ts.iter().any(|t| t == "object"),
        _ => false,
    };
    if map.contains_key("properties") && !is_object {
        out.push(format!("{at}: properties without type object"));
    }
    if is_object {
        if depth > 10 {
            out.push(format!("{at}: nesting deeper than 10 objects"));
        }
        if map.get("additionalProperties") != Some(&json!(false)) {
            out.push(format!("{at}: object without additionalProperties: false"));
        }
        let props = map.get("properties").and_then(Json::as_object);
        let required: Vec<&str> = map
            .get("required")
            .and_then(Json::as_array)
            .map(|r| r.iter().filter_map(Json::as_str).collect())
            .unwrap_or_default();
        match props {
            None => out.push(format!("{at}: object without properties")),
            Some(p) => {
                *properties += p.len();
                for k in p.keys() {
                    if !required.contains(&k.as_str()) {
                        out.push(format!("{at}: property `{k}` is not required (strict mode requires all; use a null type)"));
                    }
                }
            }
        }
    }
    if let Some(Json::Array(e)) = map.get("enum") {
        *enums += e.len();
    }
    if let Some(Json::Object(p)) = map.get("properties") {
        for (k, v) in p {
            walk(
                v,
                &format!("{at}/properties/{k}"),
                depth + usize::from(is_object),
                out,
                properties,
                enums,
            );
        }
    }
    if let Some(items) = map.get("items") {
        walk(items, &format!("{at}/items"), depth, out, properties, enums);
    }
    if let Some(Json::Array(a)) = map.get("anyOf") {
        for (i, v) in a.iter().enumerate() {
            walk(v, &format!("{at}/anyOf/{i}"), depth, out, properties, enums);
        }
    }
    if let Some(Json::Object(d)) = map.get("$defs") {
        for (k, v) in d {
            walk(v, &format!("{at}/$defs/{k}"), depth, out, properties, enums);
        }
    }
}

#[test]
fn strict_schema_obeys_openai_rules() {
    let registry = Registry::builtin();
    let schema = program_schema(&registry, Profile::Strict, None);
    let violations = strict_violations(&schema);
    assert!(violations.is_empty(), "{violations:#?}");
    // The rule checker itself catches what it should.
    let bad = json!({"type": "object", "properties": {"a": {"type": "string", "default": "x"}}, "required": []});
    let v = strict_violations(&bad);
    assert!(
        v.iter().any(|m| m.contains("additionalProperties")),
        "{v:?}"
    );
    assert!(v.iter().any(|m| m.contains("not required")), "{v:?}");
    assert!(v.iter().any(|m| m.contains("`default`")), "{v:?}");
    assert!(!strict_violations(&program_schema(&registry, Profile::Portable, None)).is_empty());
}

/// The normalized program filled up to the strict shape: every parameter present (null when
/// not given), the task present.
fn strict_instance(program: &Json, registry: &Registry) -> Json {
    let mut p = program.clone();
    if p.get("task").is_none() {
        p["task"] = Json::Null;
    } else if p["task"].get("target").is_none() {
        p["task"]["target"] = Json::Null;
    }
    for step in p["steps"].as_array_mut().unwrap() {
        let def = registry.get(step["skill"].as_str().unwrap()).unwrap();
        for param in &def.params {
            if step["arguments"].get(&param.name).is_none() {
                step["arguments"][&param.name] = Json::Null;
            }
        }
    }
    p
}

#[test]
fn schemas_accept_checked_programs_and_reject_malformed_ones() {
    let registry = Registry::builtin();
    let validators: Vec<(Profile, jsonschema::Validator)> =
        [Profile::Strict, Profile::Portable, Profile::Validation]
            .into_iter()
            .map(|p| {
                (
                    p,
                    jsonschema::validator_for(&program_schema(&registry, p, None))
                        .expect("schema compiles"),
                )
            })
            .collect();
    let mut checked = 0;
    for entry in std::fs::read_dir("tests/corpus/ok").unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let name = path.display().to_string();
        let program = read_program(&text, detect_form(&name, &text))
            .program
            .unwrap();
        let report = check_program(&program, &registry, &CheckOptions::default(), Vec::new());
        let normalized = report.program.expect("ok corpus checks").to_json();
        for (profile, v) in &validators {
            let instance = if *profile == Profile::Strict {
                strict_instance(&normalized, &registry)
            } else {
                normalized.clone()
            };
            let errors: Vec<String> = v.iter_errors(&instance).map(|e| e.to_string()).collect();
            assert!(
                errors.is_empty(),
                "{name} under {profile:?}: {errors:#?}\n{instance:#}"
            );
        }
        checked += 1;
    }
    assert!(checked >= 5);
    let malformed = [
        json!({"steps": [{"skill": "change_gripper_width", "arguments": {"width": 0.12}}]}),
        json!({"steps": [{"skill": "retry_grasp", "arguments": {"object": "x", "speed": 2}}]}),
        json!({"steps": [{"skill": "fly", "arguments": {}}]}),
        json!({"steps": [{"skill": "change_approach_direction", "arguments": {"object": "x", "direction": "sideways"}}]}),
        json!({"steps": []}),
        json!([{"skill": "release_object", "arguments": {}}]),
    ];
    for (profile, v) in &validators {
        for m in &malformed {
            assert!(!v.is_valid(m), "{profile:?} accepted {m}");
        }
    }
    // The validation profile dispatches on `skill`, so the error names the one argument.
    let (_, v) = &validators[2];
    let errors: Vec<String> = v
        .iter_errors(&malformed[0])
        .map(|e| e.instance_path().to_string())
        .collect();
    assert!(
        errors.iter().any(|p| p.ends_with("/arguments/width")),
        "{errors:?}"
    );
}

#[test]
fn the_schema_and_the_parser_agree_on_the_longest_program() {
    let registry = Registry::builtin();
    for p in [Profile::Strict, Profile::Portable, Profile::Validation] {
        let schema = program_schema(&registry, p, None);
        let max = schema["properties"]["steps"]["maxItems"].as_u64();
        assert_eq!(
            max,
            Some(vlamotor::lang::parser::MAX_STEPS as u64),
            "{p:?}: {schema}"
        );
    }
}
