//! Examples per fix kind and per extraction path, realistic model answers, and properties.

use super::*;
use serde_json::{Value, json};

/// The kinds of the fixes, in order, as their stable names.
fn kinds(ex: &Extracted) -> Vec<&'static str> {
    ex.fixes.iter().map(|f| f.kind.as_str()).collect()
}

fn ok(raw: &str) -> Extracted {
    match extract(raw) {
        Ok(ex) => ex,
        Err(e) => panic!("extract failed: {e}\ninput:\n{raw}"),
    }
}

fn value(ex: &Extracted) -> Value {
    assert_eq!(ex.form, Form::Json, "expected JSON, got {:?}", ex.text);
    match serde_json::from_str(&ex.text) {
        Ok(v) => v,
        Err(e) => panic!("extracted text does not parse: {e}\n{}", ex.text),
    }
}

fn json_of(raw: &str) -> (Value, Vec<&'static str>) {
    let ex = ok(raw);
    let v = value(&ex);
    (v, kinds(&ex))
}

fn no_program(raw: &str) -> String {
    match extract(raw) {
        Err(ExtractError::NoProgram { reason }) => reason,
        other => panic!("expected NoProgram, got {other:?}"),
    }
}

const PROGRAM: &str = r#"{"task": {"kind": "put_on", "object": "coke_can", "target": "blue_plate"},
 "steps": [{"step": 1, "skill": "relocalize_object", "arguments": {"object": "coke_can"}},
           {"step": 2, "skill": "change_gripper_width", "arguments": {"width": 0.06}}]}"#;

fn program_value() -> Value {
    json!({"task": {"kind": "put_on", "object": "coke_can", "target": "blue_plate"},
        "steps": [{"step": 1, "skill": "relocalize_object", "arguments": {"object": "coke_can"}},
                  {"step": 2, "skill": "change_gripper_width", "arguments": {"width": 0.06}}]})
}

const DSL: &str = "task put_on(coke_can, blue_plate)\n\
relocalize_object(coke_can)\n\
change_gripper_width(6 cm)\n\
place_with_offset(blue_plate, dy: -1 cm)\n\
release_object()";

// ---------------------------------------------------------------- strict and limits

#[test]
fn strict_object_is_returned_untouched() {
    let raw = format!("  \n{PROGRAM}\n\n");
    let ex = ok(&raw);
    assert_eq!(ex.form, Form::Json);
    assert!(ex.fixes.is_empty());
    assert_eq!(ex.text, PROGRAM);
    assert_eq!(ex.offset, 3);
    assert_eq!(value(&ex), program_value());
}

#[test]
fn strict_bare_array_is_json() {
    let raw = r#"[{"step": 1, "skill": "release_object", "arguments": {}}]"#;
    let (v, k) = json_of(raw);
    assert_eq!(
        v,
        json!([{"step": 1, "skill": "release_object", "arguments": {}}])
    );
    assert!(k.is_empty());
}

#[test]
fn strict_scalar_is_json_for_the_checker_to_reject() {
    let (v, k) = json_of("42");
    assert_eq!(v, json!(42));
    assert!(k.is_empty());
}

#[test]
fn empty_and_whitespace_are_empty() {
    assert_eq!(extract(""), Err(ExtractError::Empty));
    assert_eq!(extract(" \n\t\r\n \u{feff}"), Err(ExtractError::Empty));
}

#[test]
fn too_large_is_rejected_before_any_work() {
    let raw = "a".repeat(MAX_INPUT_BYTES + 1);
    assert_eq!(
        extract(&raw),
        Err(ExtractError::TooLarge {
            bytes: MAX_INPUT_BYTES + 1,
            max: MAX_INPUT_BYTES
        })
    );
    let msg = ExtractError::TooLarge { bytes: 5, max: 4 }.to_string();
    assert!(msg.contains("pass only the model's answer"), "{msg}");
}

#[test]
fn too_deep_is_rejected_before_serde() {
    let deep = format!("{}{}", "[".repeat(65), "]".repeat(65));
    assert_eq!(
        extract(&deep),
        Err(ExtractError::TooDeep {
            depth: 65,
            max: MAX_NESTING
        })
    );
    // At the limit it is fine.
    let ok64 = format!("{}{}", "[".repeat(64), "]".repeat(64));
    assert_eq!(ok(&ok64).form, Form::Json);
    // In prose, and far deeper than serde_json's own limit.
    let prose = format!("Here you go: {} done", "{\"a\":".repeat(100_000));
    assert!(matches!(
        extract(&prose),
        Err(ExtractError::TooDeep { depth: 65, .. })
    ));
    // Brackets inside strings do not count.
    let in_string = format!("{{\"skill\": \"{}\"}}", "[".repeat(200));
    assert_eq!(ok(&in_string).form, Form::Json);
}

// ---------------------------------------------------------------- fences

#[test]
fn fenced_json() {
    let raw = format!("```json\n{PROGRAM}\n```");
    let ex = ok(&raw);
    assert_eq!(value(&ex), program_value());
    assert_eq!(kinds(&ex), ["code-fence"]);
    assert_eq!(ex.fixes[0].offset, 0);
    assert_eq!(ex.offset, 8);
    assert_eq!(ex.text, PROGRAM);
}

#[test]
fn fenced_repair_dsl_is_kept_verbatim() {
    let raw = format!("Here is the program:\n\n```repair\n{DSL}\n```\n");
    let ex = ok(&raw);
    assert_eq!(ex.form, Form::Dsl);
    assert_eq!(ex.text, DSL);
    assert_eq!(&raw[ex.offset..ex.offset + ex.text.len()], DSL);
    assert_eq!(kinds(&ex), ["code-fence"]);
    assert!(ex.fixes[0].message.contains("ignored the text outside"));
}

#[test]
fn tilde_fence_and_untagged_fence() {
    let (v, k) = json_of(&format!("~~~\n{PROGRAM}\n~~~"));
    assert_eq!(v, program_value());
    assert_eq!(k, ["code-fence"]);
    let (v, k) = json_of(&format!("````JSON\n{PROGRAM}\n````"));
    assert_eq!(v, program_value());
    assert_eq!(k, ["code-fence"]);
}

#[test]
fn two_fences_prefer_the_tagged_program_block() {
    let raw = format!(
        "The scene:\n```json\n{{\"objects\": [\"coke_can\"]}}\n```\nThe plan:\n```json\n{PROGRAM}\n```\nAnd as Python:\n```python\nprint(1)\n```"
    );
    let ex = ok(&raw);
    assert_eq!(value(&ex), program_value());
    assert_eq!(kinds(&ex), ["code-fence"]);
    assert!(
        ex.fixes[0].message.contains("block 2 of 3"),
        "{}",
        ex.fixes[0].message
    );
}

#[test]
fn two_equal_fences_take_the_last() {
    let first =
        r#"{"steps": [{"step": 1, "skill": "retry_grasp", "arguments": {"object": "coke_can"}}]}"#;
    let raw = format!("Original:\n```json\n{first}\n```\nCorrected:\n```json\n{PROGRAM}\n```");
    assert_eq!(json_of(&raw).0, program_value());
}

#[test]
fn untagged_block_that_looks_like_a_program_beats_other_untagged() {
    let raw = format!("```\n{DSL}\n```\nthen\n```\nsome notes\n```");
    let ex = ok(&raw);
    assert_eq!(ex.form, Form::Dsl);
    assert_eq!(ex.text, DSL);
}

#[test]
fn unclosed_fence_runs_to_the_end() {
    let raw =
        "```json\n{\"steps\": [{\"step\": 1, \"skill\": \"release_object\", \"arguments\": {}}]}\n";
    let ex = ok(raw);
    assert_eq!(kinds(&ex), ["code-fence"]);
    assert!(ex.fixes[0].message.contains("closing fence was missing"));
    assert_eq!(value(&ex)["steps"][0]["skill"], "release_object");
}

#[test]
fn fence_closed_at_the_end_of_a_code_line() {
    let raw = "```json\n{\"steps\": []}```\nDone.";
    let (v, k) = json_of(raw);
    assert_eq!(v, json!({"steps": []}));
    assert_eq!(k, ["code-fence"]);
}

#[test]
fn empty_fence_is_no_program() {
    assert!(no_program("```json\n\n```").contains("code block is empty"));
}

#[test]
fn prose_inside_a_fence_is_stripped_too() {
    let raw = format!("```\nHere you go:\n{PROGRAM}\n```");
    let (v, k) = json_of(&raw);
    assert_eq!(v, program_value());
    assert_eq!(k, ["code-fence", "prose"]);
}

// ---------------------------------------------------------------- prose

#[test]
fn prose_around_a_json_object() {
    let raw = format!("Here is the corrected plan: {PROGRAM} Let me know if it works!");
    let ex = ok(&raw);
    assert_eq!(value(&ex), program_value());
    assert_eq!(kinds(&ex), ["prose"]);
    assert!(ex.fixes[0].message.contains("before and after"));
    assert_eq!(ex.fixes[0].offset, 0);
    assert_eq!(ex.offset, raw.find('{').unwrap_or(0));
}

#[test]
fn prose_around_a_bare_array() {
    let raw = "The steps are [{\"step\": 1, \"skill\": \"release_object\", \"arguments\": {}}].";
    let (v, k) = json_of(raw);
    assert_eq!(
        v,
        json!([{"step": 1, "skill": "release_object", "arguments": {}}])
    );
    assert_eq!(k, ["prose"]);
}

#[test]
fn prose_brackets_without_a_program_are_skipped() {
    let raw = format!("I checked [the image] and {{nothing}} else.\n{PROGRAM}\nDon't [worry].");
    let (v, k) = json_of(&raw);
    assert_eq!(v, program_value());
    assert_eq!(k, ["prose"]);
}

#[test]
fn an_unclosed_prose_bracket_does_not_swallow_the_program() {
    let raw = format!("Plan [see below:\n{PROGRAM}\nThat's it.");
    let (v, k) = json_of(&raw);
    assert_eq!(v, program_value());
    assert_eq!(k, ["prose"]);
}

#[test]
fn text_starting_with_the_program_wins_over_a_later_fragment() {
    let raw = format!("{PROGRAM}\n\nNote: the step {{\"skill\": \"retry_grasp\"}} is not needed.");
    let (v, k) = json_of(&raw);
    assert_eq!(v, program_value());
    assert_eq!(k, ["prose"]);
}

#[test]
fn prose_with_apostrophes_before_single_quoted_json() {
    let raw = "Here's what I'd do: {'steps': [{'step': 1, 'skill': 'release_object', 'arguments': {}}]} - that's all";
    let (v, k) = json_of(raw);
    assert_eq!(
        v,
        json!({"steps": [{"step": 1, "skill": "release_object", "arguments": {}}]})
    );
    assert_eq!(k[0], "prose");
    assert!(k[1..].iter().all(|k| *k == "single-quotes"), "{k:?}");
}

#[test]
fn json_without_markers_is_still_taken_for_the_checker() {
    let raw = "Result: {\"plan\": [\"relocalize\"]}";
    let (v, k) = json_of(raw);
    assert_eq!(v, json!({"plan": ["relocalize"]}));
    assert_eq!(k, ["prose"]);
}

#[test]
fn json_looking_text_with_no_program() {
    let reason = no_program("{ this is not json at all }");
    assert!(reason.contains("could not be repaired"), "{reason}");
    assert!(reason.contains("line 1, column 27"), "{reason}");
    let reason = no_program("{\"steps\": [{\"skill\": }]}");
    assert!(reason.contains("line 1, column 22"), "{reason}");
}

#[test]
fn plain_prose_is_no_program() {
    let reason = no_program("I'm sorry, but I can't see the robot in the image.");
    assert!(reason.contains("neither a JSON program nor Repair skill calls"));
}

// ---------------------------------------------------------------- DSL

#[test]
fn dsl_alone_is_verbatim() {
    let ex = ok(DSL);
    assert_eq!(ex.form, Form::Dsl);
    assert_eq!(ex.text, DSL);
    assert!(ex.fixes.is_empty());
    assert_eq!(ex.offset, 0);
}

#[test]
fn dsl_in_prose_without_fences() {
    let raw = format!(
        "Sure. The can slipped, so:\n\n# grasp lower\n{DSL}\n\n\n// done\n\nThis should work because the gripper is narrower."
    );
    let ex = ok(&raw);
    assert_eq!(ex.form, Form::Dsl);
    let expected = format!("# grasp lower\n{DSL}\n\n\n// done");
    assert_eq!(ex.text, expected);
    assert_eq!(&raw[ex.offset..ex.offset + ex.text.len()], expected);
    assert_eq!(kinds(&ex), ["prose"]);
}

#[test]
fn dsl_keeps_the_block_with_the_most_calls() {
    let raw = "First try retry_grasp(coke_can)\nNo wait.\nrelocalize_object(coke_can)\nretry_grasp(coke_can)\nEnd.\nrelease_object()\n";
    let ex = ok(raw);
    assert_eq!(
        ex.text,
        "relocalize_object(coke_can)\nretry_grasp(coke_can)"
    );
    // The call line after the prose is a step the program lacks: a lossy fix, quoted.
    assert_eq!(kinds(&ex), ["prose", "dropped-call"]);
    assert!(ex.fixes[1].message.contains("`release_object()`"));
    assert_eq!(ex.fixes[1].lost.as_deref(), Some("release_object()"));
    assert!(FixKind::DroppedCall.is_lossy());
}

#[test]
fn dsl_keeps_tabs_crlf_and_listed_calls() {
    let raw = "Plan:\r\n1. relocalize_object(coke_can)\r\n\tretry_grasp(coke_can)  # again\r\nrelease_object();\r\nThanks";
    let ex = ok(raw);
    assert_eq!(
        ex.text,
        "1. relocalize_object(coke_can)\r\n\tretry_grasp(coke_can)  # again\r\nrelease_object();"
    );
    assert_eq!(kinds(&ex), ["prose"]);
}

#[test]
fn dsl_smart_quotes_become_ascii_outside_comments() {
    let raw = "relocalize_object(“coke_can”) # the can’s “label”\nverify_success(coke_can, blue_plate, ‘put_on’)";
    let ex = ok(raw);
    assert_eq!(
        ex.text,
        "relocalize_object(\"coke_can\") # the can’s “label”\nverify_success(coke_can, blue_plate, 'put_on')"
    );
    assert_eq!(kinds(&ex), ["smart-quotes"; 4]);
    // Offsets map back through the replaced quotes.
    let in_text = ex.text.find("coke_can").unwrap_or(0);
    assert_eq!(ex.raw_offset(in_text), raw.find("coke_can").unwrap_or(0));
    let v = ex.text.find("verify").unwrap_or(0);
    assert_eq!(ex.raw_offset(v), raw.find("verify").unwrap_or(0));
}

#[test]
fn json_wins_over_dsl_lines_when_both_appear() {
    let raw = format!("I'll call relocalize_object(coke_can) first.\n{PROGRAM}");
    let (v, k) = json_of(&raw);
    assert_eq!(v, program_value());
    assert_eq!(k, ["prose"]);
}

// ---------------------------------------------------------------- character fixes

#[test]
fn trailing_commas() {
    let (v, k) = json_of(r#"{"steps": [{"step": 1, "skill": "x", "arguments": {"a": 1,},},],}"#);
    assert_eq!(
        v,
        json!({"steps": [{"step": 1, "skill": "x", "arguments": {"a": 1}}]})
    );
    assert_eq!(k, ["trailing-comma"; 4]);
    let ex = ok("[1, 2,\n]");
    assert_eq!(ex.text, "[1, 2\n]");
    assert_eq!(ex.fixes[0].message, "removed a trailing comma before `]`");
    assert_eq!(ex.fixes[0].offset, 5);
}

#[test]
fn extra_commas() {
    let (v, k) = json_of("[,1,,2]");
    assert_eq!(v, json!([1, 2]));
    assert_eq!(k, ["extra-comma", "extra-comma"]);
}

#[test]
fn missing_commas() {
    let (v, k) = json_of("[{\"a\": 1}\n {\"b\": 2}]");
    assert_eq!(v, json!([{"a": 1}, {"b": 2}]));
    assert_eq!(k, ["missing-comma"]);
    let (v, _) = json_of("[[1] [2]]");
    assert_eq!(v, json!([[1], [2]]));
    let (v, _) = json_of("[\"a\" \"b\"]");
    assert_eq!(v, json!(["a", "b"]));
    let ex = ok("{\"skill\": \"x\"\n \"arguments\": {}}");
    assert_eq!(value(&ex), json!({"skill": "x", "arguments": {}}));
    assert_eq!(ex.text, "{\"skill\": \"x\",\n \"arguments\": {}}");
    assert_eq!(kinds(&ex), ["missing-comma"]);
}

#[test]
fn missing_colon() {
    let (v, k) = json_of("{\"skill\" \"release_object\"}");
    assert_eq!(v, json!({"skill": "release_object"}));
    assert_eq!(k, ["missing-colon"]);
}

#[test]
fn comments_of_three_styles() {
    let raw = "{\n  // the skill\n  \"skill\": \"x\", /* why */ \"n\": 1 # count\n}";
    let (v, k) = json_of(raw);
    assert_eq!(v, json!({"skill": "x", "n": 1}));
    assert_eq!(k, ["comment"; 3]);
    let ex = ok(raw);
    assert!(ex.fixes[0].message.contains("`//`"));
    assert_eq!(ex.fixes[0].offset, 4);
    // Comment markers inside strings are text.
    let (v, k) = json_of(r#"{"url": "http://x/#a", "c": "/* no */"}"#);
    assert_eq!(v, json!({"url": "http://x/#a", "c": "/* no */"}));
    assert!(k.is_empty());
}

#[test]
fn single_quotes() {
    let (v, k) = json_of(r#"{'skill': 'say', 'text': 'he said "hi" and it\'s ok'}"#);
    assert_eq!(
        v,
        json!({"skill": "say", "text": "he said \"hi\" and it's ok"})
    );
    assert_eq!(k, ["single-quotes"; 4]);
}

#[test]
fn smart_quotes_in_json() {
    let (v, k) = json_of("{“skill”: “retry_grasp”, ‘object’: ‘coke_can’}");
    assert_eq!(v, json!({"skill": "retry_grasp", "object": "coke_can"}));
    assert_eq!(k, ["smart-quotes"; 4]);
    // Inside an ASCII string they are text.
    let (v, k) = json_of("{\"skill\": \"the can’s “top”\"}");
    assert_eq!(v, json!({"skill": "the can’s “top”"}));
    assert!(k.is_empty());
}

#[test]
fn unquoted_keys_and_values() {
    let (v, k) = json_of("{skill: retry_grasp, arguments: {width: 6 cm, object: coke_can}}");
    assert_eq!(
        v,
        json!({"skill": "retry_grasp", "arguments": {"width": "6 cm", "object": "coke_can"}})
    );
    assert_eq!(
        k,
        [
            "unquoted-key",
            "unquoted-string",
            "unquoted-key",
            "unquoted-key",
            "unquoted-string",
            "unquoted-key",
            "unquoted-string"
        ]
    );
}

#[test]
fn python_literals() {
    let (v, k) = json_of("{\"a\": True, \"b\": False, \"c\": None, \"d\": true}");
    assert_eq!(v, json!({"a": true, "b": false, "c": null, "d": true}));
    assert_eq!(k, ["python-literal"; 3]);
}

#[test]
fn invalid_escapes_and_control_characters() {
    let (v, k) = json_of("{\"skill\": \"a\\d\", \"t\": \"line\nbreak\\'s\"}");
    assert_eq!(v, json!({"skill": "a\\d", "t": "line\nbreak's"}));
    assert_eq!(k, ["invalid-escape", "control-character", "invalid-escape"]);
}

#[test]
fn unbalanced_brackets() {
    let (v, k) = json_of("[{\"skill\": \"x\"]");
    assert_eq!(v, json!([{"skill": "x"}]));
    assert_eq!(k, ["unbalanced-bracket"]);
    let (v, k) = json_of("{\"skill\": \"x\"]}");
    assert_eq!(v, json!({"skill": "x"}));
    assert_eq!(k, ["unbalanced-bracket"]);
}

#[test]
fn non_ascii_spaces() {
    let (v, k) = json_of("{\u{a0}\"skill\":\u{2009}\"x\"}");
    assert_eq!(v, json!({"skill": "x"}));
    assert_eq!(k, ["whitespace", "whitespace"]);
}

#[test]
fn every_char_fix_at_once() {
    let raw = "{\n  // plan\n  task: {'kind': “put_on”, object: coke_can, target: 'blue_plate',},\n  \"steps\": [\n    {\"step\": 1, \"skill\": \"relocalize_object\", \"arguments\": {\"object\": \"coke_can\"}}\n    {\"step\": 2 \"skill\": \"change_gripper_width\", \"arguments\": {\"width\": 6 cm, \"fast\": True}},\n  ],\n}";
    let (v, k) = json_of(raw);
    assert_eq!(
        v,
        json!({"task": {"kind": "put_on", "object": "coke_can", "target": "blue_plate"},
            "steps": [
                {"step": 1, "skill": "relocalize_object", "arguments": {"object": "coke_can"}},
                {"step": 2, "skill": "change_gripper_width", "arguments": {"width": "6 cm", "fast": true}}]})
    );
    let mut sorted = k.clone();
    sorted.sort_unstable();
    sorted.dedup();
    assert_eq!(
        sorted,
        [
            "comment",
            "missing-comma",
            "python-literal",
            "single-quotes",
            "smart-quotes",
            "trailing-comma",
            "unquoted-key",
            "unquoted-string"
        ]
    );
    let ex = ok(raw);
    for f in &ex.fixes {
        assert!(
            f.offset <= raw.len() && raw.is_char_boundary(f.offset),
            "{f:?}"
        );
    }
}

#[test]
fn fix_offsets_point_at_the_original_text() {
    let raw = "Plan:\n```json\n{'skill': 'x',}\n```";
    let ex = ok(raw);
    let at: Vec<(&str, usize)> = ex
        .fixes
        .iter()
        .map(|f| (f.kind.as_str(), f.offset))
        .collect();
    let q = raw.find('\'').unwrap_or(0);
    assert_eq!(
        at,
        [
            ("code-fence", 6),
            ("single-quotes", q),
            ("single-quotes", q + 9),
            ("trailing-comma", q + 12)
        ]
    );
}

#[test]
fn many_fixes_of_one_kind_are_summarised() {
    let raw = format!("[{}]", "[1,],".repeat(100));
    let ex = ok(&raw);
    let trailing = ex
        .fixes
        .iter()
        .filter(|f| f.kind == FixKind::TrailingComma)
        .count();
    assert_eq!(trailing, MAX_FIXES_PER_KIND + 1);
    assert!(ex.fixes.iter().any(|f| f.message.starts_with("85 more")));
}

// ---------------------------------------------------------------- truncation

const CUT_BASE: &str = "{\"steps\": [{\"step\": 1, \"skill\": \"relocalize_object\", \"arguments\": {\"object\": \"coke_can\"}}, {\"step\": 2, \"skill\": \"retry_grasp\", \"arguments\": {\"object\": \"coke_can\"}}]}";

#[test]
fn truncated_inside_a_step_drops_the_step() {
    let one = json!({"steps": [{"step": 1, "skill": "relocalize_object", "arguments": {"object": "coke_can"}}]});
    let second = CUT_BASE.find("{\"step\": 2").unwrap_or(0);
    // Every cut inside the second step (before its closing brace) drops it whole.
    for cut in second + 1..CUT_BASE.len() - 2 {
        let raw = &CUT_BASE[..cut];
        let ex = ok(raw);
        assert_eq!(value(&ex), one, "cut at {cut}: {raw}");
        assert_eq!(kinds(&ex), ["truncated"], "cut at {cut}: {raw}");
        assert!(
            ex.fixes[0]
                .message
                .contains("dropped the unfinished last step")
        );
    }
}

#[test]
fn truncated_between_steps_keeps_the_complete_ones() {
    let cut = CUT_BASE.find(", {\"step\": 2").unwrap_or(0);
    for raw in [&CUT_BASE[..cut], &CUT_BASE[..cut + 1], &CUT_BASE[..cut + 2]] {
        let ex = ok(raw);
        assert_eq!(
            value(&ex)["steps"].as_array().map(Vec::len),
            Some(1),
            "{raw}"
        );
        assert_eq!(kinds(&ex), ["truncated"]);
        assert!(
            ex.fixes[0].message.contains("closed `]}`"),
            "{}",
            ex.fixes[0].message
        );
    }
    // Only the last brace missing.
    let ex = ok(&CUT_BASE[..CUT_BASE.len() - 1]);
    assert_eq!(value(&ex)["steps"].as_array().map(Vec::len), Some(2));
}

#[test]
fn truncated_in_the_first_step_leaves_no_steps() {
    let (v, k) = json_of("{\"steps\": [{\"step\": 1, \"sk");
    assert_eq!(v, json!({"steps": []}));
    assert_eq!(k, ["truncated"]);
    let (v, _) = json_of("[{\"step\": 1, \"skill\": \"retry_gr");
    assert_eq!(v, json!([]));
}

#[test]
fn truncated_outside_arrays_drops_the_unfinished_member() {
    let (v, k) = json_of("{\"task\": {\"kind\": \"put_on\", \"object\": \"coke_c");
    assert_eq!(v, json!({"task": {"kind": "put_on"}}));
    assert_eq!(k, ["truncated"]);
    let (v, _) = json_of("{\"task\": {\"kind\": \"put_on\"}, \"steps\":");
    assert_eq!(v, json!({"task": {"kind": "put_on"}}));
    let (v, _) = json_of("{\"task\": {\"kind\": \"put_on\"}, \"done\": true");
    assert_eq!(v, json!({"task": {"kind": "put_on"}, "done": true}));
}

#[test]
fn truncated_in_prose_and_in_a_fence() {
    let raw = format!("Here is the plan:\n{}", &CUT_BASE[..CUT_BASE.len() - 20]);
    let (v, k) = json_of(&raw);
    assert_eq!(v["steps"].as_array().map(Vec::len), Some(1));
    assert_eq!(k, ["prose", "truncated"]);
    let raw = format!("```json\n{}", &CUT_BASE[..CUT_BASE.len() - 20]);
    let (_, k) = json_of(&raw);
    assert_eq!(k, ["code-fence", "truncated"]);
}

#[test]
fn truncated_fixes_inside_the_dropped_step_are_forgotten() {
    let (v, k) = json_of("[{'skill': 'a'}, {'skill': 'b', 'x': True, ");
    assert_eq!(v, json!([{"skill": "a"}]));
    assert_eq!(k, ["single-quotes", "single-quotes", "truncated"]);
}

// ---------------------------------------------------------------- maps and errors

#[test]
fn offset_map_follows_inserted_and_removed_text() {
    let raw = "{'a': 1,}";
    let ex = ok(raw);
    assert_eq!(ex.text, "{\"a\": 1}");
    assert_eq!(ex.raw_offset(0), 0);
    assert_eq!(ex.raw_offset(2), 2);
    assert_eq!(ex.raw_offset(6), 6);
    assert_eq!(ex.raw_offset(7), 8);
    assert!(ex.raw_offset(1000) <= raw.len());
}

#[test]
fn messages_say_what_to_do() {
    assert!(
        ExtractError::Empty
            .to_string()
            .contains("ask the model again")
    );
    let deep = ExtractError::TooDeep { depth: 65, max: 64 }.to_string();
    assert!(deep.contains("65") && deep.contains("64"));
    assert!(no_program("nothing here").contains("ask the model"));
}

#[test]
fn kind_names_are_stable_and_unique() {
    let names: Vec<&str> = FixKind::ALL.iter().map(|k| k.as_str()).collect();
    let mut dedup = names.clone();
    dedup.sort_unstable();
    dedup.dedup();
    assert_eq!(dedup.len(), names.len());
    for k in FixKind::ALL {
        let via_serde = serde_json::to_value(k).ok();
        assert_eq!(via_serde, Some(Value::String(k.as_str().to_string())));
    }
    assert_eq!(Form::Json.to_string(), "json");
}

// ---------------------------------------------------------------- realistic answers

/// A realistic answer and what extracting it must give.
struct Case {
    name: &'static str,
    raw: &'static str,
    form: Form,
    kinds: &'static [&'static str],
    /// For JSON: the number of steps expected; for DSL: the number of lines.
    count: usize,
}

fn step_count(v: &Value) -> usize {
    match v {
        Value::Array(a) => a.len(),
        Value::Object(o) => o.get("steps").and_then(Value::as_array).map_or(0, Vec::len),
        _ => 0,
    }
}

const CASES: &[Case] = &[
    Case {
        name: "gpt-4o fenced json with explanation",
        raw: "Sure! Here's the repair program:\n\n```json\n{\n  \"task\": {\"kind\": \"put_on\", \"object\": \"coke_can\", \"target\": \"blue_plate\"},\n  \"steps\": [\n    {\"step\": 1, \"skill\": \"relocalize_object\", \"arguments\": {\"object\": \"coke_can\"}},\n    {\"step\": 2, \"skill\": \"recenter_grasp_point\", \"arguments\": {\"object\": \"coke_can\"}},\n    {\"step\": 3, \"skill\": \"change_gripper_width\", \"arguments\": {\"width\": 0.06}},\n    {\"step\": 4, \"skill\": \"retry_grasp\", \"arguments\": {\"object\": \"coke_can\"}}\n  ]\n}\n```\n\nThis program first relocalizes the can, since the failure shows the gripper closed 2 cm off its center, then narrows the gripper to 6 cm before retrying the grasp.",
        form: Form::Json,
        kinds: &["code-fence"],
        count: 4,
    },
    Case {
        name: "claude analysis then fenced json then notes",
        raw: "Looking at the failure: the can slipped out of the gripper during transport (causal relation: grasp too high → torque → slip).\n\nHere's a repair program that addresses this:\n\n```json\n{\n  \"steps\": [\n    {\"step\": 1, \"skill\": \"relocalize_object\", \"arguments\": {\"object\": \"coke_can\"}},\n    {\"step\": 2, \"skill\": \"move_to_pregrasp\", \"arguments\": {\"object\": \"coke_can\", \"clearance\": 0.05}},\n    {\"step\": 3, \"skill\": \"retry_grasp\", \"arguments\": {\"object\": \"coke_can\"}},\n    {\"step\": 4, \"skill\": \"stabilize_grasp\", \"arguments\": {\"object\": \"coke_can\"}},\n    {\"step\": 5, \"skill\": \"move_to_preplace\", \"arguments\": {\"target\": \"blue_plate\"}},\n    {\"step\": 6, \"skill\": \"release_object\", \"arguments\": {}}\n  ]\n}\n```\n\nA few notes:\n- `stabilize_grasp` re-tightens the grip before the transport move.\n- If the plate is also mislocalized, add `relocalize_target` before step 5.",
        form: Form::Json,
        kinds: &["code-fence"],
        count: 6,
    },
    Case {
        name: "qwen-vl bare json with trailing commas",
        raw: "{\n  \"steps\": [\n    {\"step\": 1, \"skill\": \"relocalize_object\", \"arguments\": {\"object\": \"apple\",},},\n    {\"step\": 2, \"skill\": \"retry_grasp\", \"arguments\": {\"object\": \"apple\"}},\n  ]\n}",
        form: Form::Json,
        kinds: &["trailing-comma", "trailing-comma", "trailing-comma"],
        count: 2,
    },
    Case {
        name: "llava python dict",
        raw: "The robot should do the following:\n[{'step': 1, 'skill': 'verify_success', 'arguments': {'object': 'sponge', 'target': None, 'strict': True}}]",
        form: Form::Json,
        kinds: &[
            "prose",
            "single-quotes",
            "single-quotes",
            "single-quotes",
            "single-quotes",
            "single-quotes",
            "single-quotes",
            "single-quotes",
            "python-literal",
            "single-quotes",
            "python-literal",
        ],
        count: 1,
    },
    Case {
        name: "gpt-4o-mini fenced json with comments",
        raw: "```json\n{\n  \"steps\": [\n    // perception first\n    {\"step\": 1, \"skill\": \"relocalize_target\", \"arguments\": {\"target\": \"bowl\"}},\n    {\"step\": 2, \"skill\": \"estimate_target_region\", \"arguments\": {\"target\": \"bowl\"}}, // inside the rim\n    {\"step\": 3, \"skill\": \"place_with_offset\", \"arguments\": {\"target\": \"bowl\", \"dz\": 0.02}}\n  ]\n}\n```",
        form: Form::Json,
        kinds: &["code-fence", "comment", "comment"],
        count: 3,
    },
    Case {
        name: "answer cut off by max_tokens inside a fence",
        raw: "```json\n{\n  \"task\": {\"kind\": \"put_into\", \"object\": \"carrot\", \"target\": \"pot\"},\n  \"steps\": [\n    {\"step\": 1, \"skill\": \"relocalize_object\", \"arguments\": {\"object\": \"carrot\"}},\n    {\"step\": 2, \"skill\": \"align_with_object_axis\", \"arguments\": {\"object\": \"carrot\"}},\n    {\"step\": 3, \"skill\": \"retry_grasp\", \"argume",
        form: Form::Json,
        kinds: &["code-fence", "truncated"],
        count: 2,
    },
    Case {
        name: "repair dsl fenced with explanation",
        raw: "Based on the failure abstraction (the approach collided with the bowl rim), here is the corrected program:\n\n```repair\n# approach from the side, then place with a small offset\ntask put_into(carrot, pot)\n\nrelocalize_object(carrot)\nchange_approach_direction(carrot, side)\nmove_to_pregrasp(carrot)\nretry_grasp(carrot)\nmove_to_preplace(pot)\nplace_with_offset(pot, dy: -1 cm)\nrelease_object()\n```\n\nLet me know if you'd like the JSON form instead.",
        form: Form::Dsl,
        kinds: &["code-fence"],
        count: 10,
    },
    Case {
        name: "dsl in prose without fences",
        raw: "Here is the repaired program:\n\nrelocalize_object(coke_can)\nrecenter_grasp_point(coke_can)\nchange_gripper_width(5 cm)\nretry_grasp(coke_can)\n\nThis narrows the gripper so the fingers close on the can's body.",
        form: Form::Dsl,
        kinds: &["prose"],
        count: 4,
    },
    Case {
        name: "paper-style bare array after prose",
        raw: "Repair plan (JSON):\n[\n {\"step\": 1, \"skill\": \"relocalize_object\", \"arguments\": {\"object\": \"eggplant\"}},\n {\"step\": 2, \"skill\": \"retry_grasp\", \"arguments\": {\"object\": \"eggplant\"}}\n]",
        form: Form::Json,
        kinds: &["prose"],
        count: 2,
    },
    Case {
        name: "original and corrected program in two fences",
        raw: "Your previous program:\n```json\n{\"steps\": [{\"step\": 1, \"skill\": \"retry_grasp\", \"arguments\": {\"object\": \"coke_can\"}}]}\n```\nfailed because the width was too narrow. Corrected:\n```json\n{\"steps\": [{\"step\": 1, \"skill\": \"change_gripper_width\", \"arguments\": {\"width\": 0.07}}, {\"step\": 2, \"skill\": \"retry_grasp\", \"arguments\": {\"object\": \"coke_can\"}}]}\n```",
        form: Form::Json,
        kinds: &["code-fence"],
        count: 2,
    },
    Case {
        name: "chat ui smart quotes",
        raw: "{“steps”: [{“step”: 1, “skill”: “release_object”, “arguments”: {}}]}",
        form: Form::Json,
        kinds: &["smart-quotes"; 5],
        count: 1,
    },
    Case {
        name: "javascript-style unquoted keys with units",
        raw: "```javascript\n{\n  steps: [\n    {step: 1, skill: \"change_gripper_width\", arguments: {width: 6 cm}},\n  ]\n}\n```",
        form: Form::Json,
        kinds: &[
            "code-fence",
            "unquoted-key",
            "unquoted-key",
            "unquoted-key",
            "unquoted-key",
            "unquoted-key",
            "unquoted-string",
            "trailing-comma",
        ],
        count: 1,
    },
    Case {
        name: "llama missing commas between steps",
        raw: "```\n[\n  {\"step\": 1, \"skill\": \"relocalize_object\", \"arguments\": {\"object\": \"spoon\"}}\n  {\"step\": 2, \"skill\": \"align_with_object_axis\", \"arguments\": {\"object\": \"spoon\"}}\n  {\"step\": 3, \"skill\": \"retry_grasp\", \"arguments\": {\"object\": \"spoon\"}}\n]\n```",
        form: Form::Json,
        kinds: &["code-fence", "missing-comma", "missing-comma"],
        count: 3,
    },
    Case {
        name: "reasoning model with think block",
        raw: "<think>\nThe can slipped. I should relocalize first, then retry the grasp with a narrower width. The user wants JSON.\n</think>\n\n{\"steps\": [{\"step\": 1, \"skill\": \"relocalize_object\", \"arguments\": {\"object\": \"coke_can\"}}, {\"step\": 2, \"skill\": \"retry_grasp\", \"arguments\": {\"object\": \"coke_can\"}}]}",
        form: Form::Json,
        kinds: &["prose"],
        count: 2,
    },
    Case {
        name: "gemini fenced json with step numbers as strings and explanation inside",
        raw: "**Repair program**\n\n```json\n{\n  \"steps\": [\n    {\"step\": 1, \"skill\": \"relocalize_object\", \"arguments\": {\"object\": \"coke_can\"}},\n    {\"step\": 2, \"skill\": \"verify_success\", \"arguments\": {\"object\": \"coke_can\", \"target\": \"blue_plate\", \"type\": \"put_on\"}}\n  ]\n}\n```\n\n**Why:** the plate was never reached.",
        form: Form::Json,
        kinds: &["code-fence"],
        count: 2,
    },
];

#[test]
fn realistic_model_answers() {
    assert!(CASES.len() >= 12);
    for case in CASES {
        let ex = match extract(case.raw) {
            Ok(ex) => ex,
            Err(e) => panic!("{}: {e}", case.name),
        };
        assert_eq!(ex.form, case.form, "{}: {}", case.name, ex.text);
        assert_eq!(kinds(&ex), case.kinds, "{}: {:#?}", case.name, ex.fixes);
        match case.form {
            Form::Json => {
                let v: Value = match serde_json::from_str(&ex.text) {
                    Ok(v) => v,
                    Err(e) => panic!("{}: {e}\n{}", case.name, ex.text),
                };
                assert_eq!(step_count(&v), case.count, "{}: {}", case.name, ex.text);
            }
            Form::Dsl => {
                assert_eq!(
                    ex.text.lines().count(),
                    case.count,
                    "{}: {}",
                    case.name,
                    ex.text
                );
                assert_eq!(
                    case.raw.get(ex.offset..ex.offset + ex.text.len()),
                    Some(ex.text.as_str()),
                    "{}",
                    case.name
                );
            }
        }
        for f in &ex.fixes {
            assert!(f.offset <= case.raw.len(), "{}: {f:?}", case.name);
        }
    }
}

// ---------------------------------------------------------------- properties

mod props {
    use super::*;
    use proptest::prelude::*;

    /// Checks the invariants every successful extraction must keep.
    fn invariants(raw: &str) {
        if let Ok(ex) = extract(raw) {
            for f in &ex.fixes {
                assert!(f.offset <= raw.len(), "{f:?}");
                assert!(raw.is_char_boundary(f.offset), "{f:?}");
            }
            assert!(ex.offset <= raw.len());
            assert!(ex.raw_offset(ex.text.len()) <= raw.len());
            assert!(ex.raw_offset(usize::MAX / 2) <= raw.len());
            if ex.form == Form::Json {
                assert!(
                    serde_json::from_str::<Value>(&ex.text).is_ok(),
                    "not JSON: {}",
                    ex.text
                );
            }
            if ex.form == Form::Dsl && !ex.fixes.iter().any(|f| f.kind == FixKind::SmartQuotes) {
                assert_eq!(
                    raw.get(ex.offset..ex.offset + ex.text.len()),
                    Some(ex.text.as_str())
                );
            }
        }
    }

    fn soup() -> impl Strategy<Value = String> {
        let pieces = prop::sample::select(vec![
            "{",
            "}",
            "[",
            "]",
            "\"",
            "'",
            "“",
            "”",
            "‘",
            "’",
            ",",
            ":",
            "#",
            "//",
            "/*",
            "*/",
            "\\",
            "\n",
            " ",
            "a",
            "1",
            "-",
            ".",
            "e",
            "```",
            "~~~",
            "json\n",
            "True",
            "skill",
            "steps",
            "retry_grasp(x)",
            "task t(a)",
            "\u{a0}",
            "é",
            "\r\n",
            "\t",
            "null",
        ]);
        prop::collection::vec(pieces, 0..800).prop_map(|v| v.concat())
    }

    fn json_value() -> impl Strategy<Value = Value> {
        let leaf = prop_oneof![
            Just(Value::Null),
            any::<bool>().prop_map(Value::Bool),
            any::<i64>().prop_map(Value::from),
            (-1e6f64..1e6).prop_map(Value::from),
            any::<String>().prop_map(Value::String),
        ];
        leaf.prop_recursive(6, 64, 6, |inner| {
            prop_oneof![
                prop::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
                prop::collection::vec(("[a-z\"'\\\\ ]{0,8}", inner), 0..6)
                    .prop_map(|kv| Value::Object(kv.into_iter().collect())),
            ]
        })
    }

    /// A random program: optional task, steps with identifier skills and simple arguments.
    fn program() -> impl Strategy<Value = Value> {
        let arg = prop_oneof![
            "[a-z_]{1,10}".prop_map(Value::String),
            "[ -~]{0,12}".prop_map(Value::String),
            (-1.0f64..1.0).prop_map(Value::from),
            any::<bool>().prop_map(Value::Bool),
            any::<i32>().prop_map(Value::from),
        ];
        let step = (
            "[a-z_]{3,20}",
            prop::collection::vec(("[a-z_]{1,8}", arg), 0..4),
        );
        (any::<bool>(), prop::collection::vec(step, 0..8)).prop_map(|(with_task, steps)| {
            let steps: Vec<Value> = steps
                .into_iter()
                .enumerate()
                .map(|(i, (skill, args))| {
                    let args: serde_json::Map<String, Value> = args.into_iter().collect();
                    json!({"step": i + 1, "skill": skill, "arguments": args})
                })
                .collect();
            if with_task {
                json!({"task": {"kind": "put_on", "object": "a", "target": "b"}, "steps": steps})
            } else {
                json!({ "steps": steps })
            }
        })
    }

    /// Writes `v` as lenient JSON, with choices drawn from `noise` (cycled): trailing commas,
    /// comments between tokens, single-quoted strings.
    struct Noisy<'a> {
        noise: &'a [u8],
        i: usize,
        out: String,
    }

    impl Noisy<'_> {
        fn pick(&mut self) -> u8 {
            let n = self
                .noise
                .get(self.i % self.noise.len().max(1))
                .copied()
                .unwrap_or(0);
            self.i += 1;
            n
        }

        fn gap(&mut self) {
            match self.pick() % 8 {
                0 => self
                    .out
                    .push_str(" // note, with 'quotes' and [brackets]\n"),
                1 => self.out.push_str(" /* block } ] */ "),
                2 => self.out.push_str("\n# hash comment {\n"),
                _ => self.out.push(' '),
            }
        }

        fn string(&mut self, s: &str) {
            if self.pick().is_multiple_of(2) {
                self.out.push('\'');
                for c in s.chars() {
                    match c {
                        '\'' => self.out.push_str("\\'"),
                        '\\' => self.out.push_str("\\\\"),
                        '\n' => self.out.push_str("\\n"),
                        c if (c as u32) < 0x20 => {
                            self.out.push_str(&format!("\\u{:04x}", c as u32))
                        }
                        c => self.out.push(c),
                    }
                }
                self.out.push('\'');
            } else {
                self.out.push_str(&Value::String(s.to_string()).to_string());
            }
        }

        fn value(&mut self, v: &Value) {
            match v {
                Value::Array(items) => {
                    self.out.push('[');
                    for (k, item) in items.iter().enumerate() {
                        if k > 0 {
                            self.out.push(',');
                        }
                        self.gap();
                        self.value(item);
                    }
                    if !items.is_empty() && self.pick().is_multiple_of(2) {
                        self.out.push(',');
                    }
                    self.gap();
                    self.out.push(']');
                }
                Value::Object(map) => {
                    self.out.push('{');
                    for (k, (key, item)) in map.iter().enumerate() {
                        if k > 0 {
                            self.out.push(',');
                        }
                        self.gap();
                        self.string(key);
                        self.out.push(':');
                        self.gap();
                        self.value(item);
                    }
                    if !map.is_empty() && self.pick().is_multiple_of(2) {
                        self.out.push(',');
                    }
                    self.gap();
                    self.out.push('}');
                }
                Value::String(s) => self.string(s),
                other => self.out.push_str(&other.to_string()),
            }
        }
    }

    proptest! {
        // 256 cases by default; PROPTEST_CASES=10000 for a longer soak.
        #![proptest_config(ProptestConfig::default())]

        #[test]
        fn swar_search_matches_the_naive_one(
            hay in prop::collection::vec(prop::sample::select(vec![0u8, 1, b'"', b'\\', 0x80, 0xE2, 0xFF, b'a']), 0..100),
            a in any::<u8>(),
            b in prop::sample::select(vec![b'"', b'\\', 0xE2, 0]),
        ) {
            let naive = hay.iter().position(|&x| x == a || x == b);
            prop_assert_eq!(super::super::lex::find_any(&hay, [a, b]), naive);
        }

        #[test]
        fn never_panics_on_strings(raw in any::<String>()) {
            invariants(&raw);
        }

        #[test]
        fn never_panics_on_bracket_soup(raw in soup()) {
            invariants(&raw);
        }

        #[test]
        fn never_panics_on_bytes(bytes in prop::collection::vec(any::<u8>(), 0..4096)) {
            let raw = String::from_utf8_lossy(&bytes);
            invariants(&raw);
        }

        #[test]
        fn soup_around_a_program_never_panics(before in soup(), after in soup()) {
            invariants(&format!("{before}\n```json\n{PROGRAM}\n```\n{after}"));
            invariants(&format!("{before}{PROGRAM}{after}"));
        }

        #[test]
        fn mutated_realistic_answers_keep_the_invariants(
            case in 0..CASES.len(),
            edits in prop::collection::vec((0.0f64..1.0, 0usize..12, soup()), 1..6),
        ) {
            let mut raw = CASES.get(case).map_or("", |c| c.raw).to_string();
            for (at, cut, insert) in edits {
                let mut a = ((raw.len() as f64) * at) as usize;
                while !raw.is_char_boundary(a) {
                    a -= 1;
                }
                let mut b = (a + cut).min(raw.len());
                while !raw.is_char_boundary(b) {
                    b += 1;
                }
                let tail = insert.get(..insert.len().min(40)).unwrap_or("");
                raw.replace_range(a..b, tail);
            }
            invariants(&raw);
        }

        #[test]
        fn strict_json_comes_back_unchanged(v in json_value(), pretty in any::<bool>()) {
            let text = if pretty {
                serde_json::to_string_pretty(&v).unwrap_or_default()
            } else {
                v.to_string()
            };
            let ex = extract(&text);
            prop_assert!(ex.is_ok(), "{:?} for {}", ex, text);
            let ex = ex.unwrap_or_else(|_| unreachable!());
            prop_assert_eq!(ex.form, Form::Json);
            prop_assert!(ex.fixes.is_empty(), "{:?}", ex.fixes);
            prop_assert_eq!(ex.text.as_str(), text.trim());
            // Compared through the same parser: serde_json's float parsing is not exact.
            let expected: Value = serde_json::from_str(&text).unwrap_or(Value::Null);
            let back: Value = serde_json::from_str(&ex.text).unwrap_or(Value::Null);
            prop_assert_eq!(back, expected);
        }

        #[test]
        fn noisy_programs_give_the_same_value(
            v in program(),
            noise in prop::collection::vec(any::<u8>(), 1..64),
        ) {
            let mut w = Noisy { noise: &noise, i: 0, out: String::new() };
            w.value(&v);
            let raw = w.out;
            // Compared through the same parser: serde_json's float parsing is not exact.
            let v: Value = serde_json::from_str(&v.to_string()).unwrap_or(Value::Null);
            let ex = extract(&raw);
            prop_assert!(ex.is_ok(), "{:?} for {}", ex, raw);
            let ex = ex.unwrap_or_else(|_| unreachable!());
            prop_assert_eq!(ex.form, Form::Json);
            let back: Value = serde_json::from_str(&ex.text).unwrap_or(Value::Null);
            prop_assert_eq!(&back, &v, "{}", raw);
            for f in &ex.fixes {
                prop_assert!(
                    matches!(f.kind, FixKind::TrailingComma | FixKind::Comment | FixKind::SingleQuotes),
                    "{:?} in {}", f, raw
                );
            }
            // And the same inside a fence with prose around.
            let fenced = format!("Here you go:\n```json\n{raw}\n```\nThat's the plan.");
            let ex2 = extract(&fenced);
            prop_assert!(ex2.is_ok(), "{:?}", ex2);
            let back2: Value = ex2
                .ok()
                .and_then(|e| serde_json::from_str(&e.text).ok())
                .unwrap_or(Value::Null);
            prop_assert_eq!(&back2, &v);
        }

        #[test]
        fn truncated_programs_always_give_json(v in program(), cut in 0.0f64..1.0) {
            let text = v.to_string();
            let mut at = ((text.len() as f64) * cut) as usize;
            while !text.is_char_boundary(at) {
                at -= 1;
            }
            let raw = &text[..at];
            if let Ok(ex) = extract(raw) {
                prop_assert_eq!(ex.form, Form::Json, "{}", raw);
                prop_assert!(serde_json::from_str::<Value>(&ex.text).is_ok());
            }
        }
    }
}

#[test]
fn a_leading_unclosed_bracket_does_not_swallow_the_program() {
    let raw = format!("[Note: the plan follows\n{PROGRAM}");
    let (v, k) = json_of(&raw);
    assert_eq!(v, program_value());
    assert_eq!(k, ["prose"]);
}

#[test]
fn step_objects_one_per_line_are_wrapped_in_an_array() {
    let raw = "{\"step\": 1, \"skill\": \"relocalize_object\", \"arguments\": {\"object\": \"coke_can\"}}\n{\"step\": 2, \"skill\": \"retry_grasp\", \"arguments\": {\"object\": \"coke_can\"}}\n";
    let ex = ok(raw);
    assert_eq!(
        value(&ex),
        json!([
            {"step": 1, "skill": "relocalize_object", "arguments": {"object": "coke_can"}},
            {"step": 2, "skill": "retry_grasp", "arguments": {"object": "coke_can"}}
        ])
    );
    assert_eq!(kinds(&ex), ["unbalanced-bracket", "missing-comma"]);
    assert!(ex.fixes[0].message.contains("wrapped the 2 step objects"));
    // In prose, with commas, and the last one cut off.
    let raw = "Steps:\n{'skill': 'a'},\n{'skill': 'b'},\n{'skill': 'c', 'arg";
    let (v, k) = json_of(raw);
    assert_eq!(v, json!([{"skill": "a"}, {"skill": "b"}]));
    assert_eq!(k[0], "prose");
    assert!(
        k.contains(&"unbalanced-bracket") && k.contains(&"truncated"),
        "{k:?}"
    );
    // A whole program followed by a lone step is not a run: the program wins, and the
    // step left out is a lossy fix that quotes it (the same rule as for Repair lines).
    let raw = format!("{PROGRAM}\n{{\"step\": 3, \"skill\": \"x\"}}");
    let (v, k) = json_of(&raw);
    assert_eq!(v, program_value());
    assert_eq!(k, ["prose", "dropped-call"]);
}

#[test]
fn a_repair_fence_is_read_as_repair_text() {
    let raw = "```repair\nsay(\"{\\\"skill\\\": 1}\")\nrelease_object()\n```";
    let ex = ok(raw);
    assert_eq!(ex.form, Form::Dsl);
    assert_eq!(ex.text, "say(\"{\\\"skill\\\": 1}\")\nrelease_object()");
}

#[test]
fn number_formats_json_does_not_accept() {
    let (v, k) =
        json_of("{\"a\": .06, \"b\": 5., \"c\": +2, \"d\": -007.50, \"e\": 1.e3, \"f\": 0x1F}");
    assert_eq!(
        v,
        json!({"a": 0.06, "b": 5, "c": 2, "d": -7.5, "e": 1e3, "f": "0x1F"})
    );
    assert_eq!(
        k,
        [
            "number-format",
            "number-format",
            "number-format",
            "number-format",
            "number-format",
            "unquoted-string"
        ]
    );
}

#[test]
fn a_comment_before_the_json_is_a_comment_not_prose() {
    let raw = format!("```json\n// the corrected plan\n{PROGRAM}\n```");
    let ex = ok(&raw);
    assert_eq!(ex.text, PROGRAM);
    assert_eq!(ex.offset, raw.find('{').unwrap_or(0));
    assert_eq!(kinds(&ex), ["code-fence", "comment"]);
    let raw = format!("# Repair program\n{PROGRAM}");
    let (_, k) = json_of(&raw);
    assert_eq!(k, ["comment"]);
}

#[test]
fn bulleted_and_numbered_step_objects_are_wrapped() {
    let raw = "Steps:\n- {\"skill\": \"relocalize_object\", \"arguments\": {\"object\": \"coke_can\"}}\n- {\"skill\": \"retry_grasp\", \"arguments\": {\"object\": \"coke_can\"}}";
    let (v, k) = json_of(raw);
    assert_eq!(
        v,
        json!([{"skill": "relocalize_object", "arguments": {"object": "coke_can"}},
               {"skill": "retry_grasp", "arguments": {"object": "coke_can"}}])
    );
    assert_eq!(k, ["prose", "unbalanced-bracket", "missing-comma"]);
    let raw = "1. {\"skill\": \"a\"}\n2. {\"skill\": \"b\"}\n3. {\"skill\": \"c\"}";
    let (v, _) = json_of(raw);
    assert_eq!(v, json!([{"skill": "a"}, {"skill": "b"}, {"skill": "c"}]));
}

#[test]
fn a_bracketed_title_before_skill_calls_is_not_json() {
    let raw = "[Repaired plan]\nrelocalize_object(coke_can)\nretry_grasp(coke_can)";
    let ex = ok(raw);
    assert_eq!(ex.form, Form::Dsl);
    assert_eq!(
        ex.text,
        "relocalize_object(coke_can)\nretry_grasp(coke_can)"
    );
    assert_eq!(kinds(&ex), ["prose"]);
}

// ---------------------------------------------------------------- lossy repairs

#[test]
fn only_truncation_and_dropped_calls_are_lossy() {
    for kind in FixKind::ALL {
        assert_eq!(
            kind.is_lossy(),
            matches!(kind, FixKind::Truncated | FixKind::DroppedCall),
            "{kind}"
        );
    }
}

#[test]
fn a_step_cut_off_is_quoted_as_lost() {
    let raw = "{\"steps\": [{\"skill\": \"relocalize_object\", \"arguments\": {}},\n  {\"skill\": \"retry_grasp\", \"arguments\": {\"obj";
    let ex = ok(raw);
    let cut = ex
        .fixes
        .iter()
        .find(|f| f.kind == FixKind::Truncated)
        .unwrap();
    assert_eq!(
        cut.lost.as_deref(),
        Some("{\"skill\": \"retry_grasp\", \"arguments\": {\"obj")
    );
    assert!(
        cut.message.contains("`{\"skill\": \"retry_grasp\""),
        "{}",
        cut.message
    );
    // Cut between two steps: nothing half-written to quote, but still lossy.
    let ex = ok("{\"steps\": [{\"skill\": \"relocalize_object\", \"arguments\": {}},");
    let cut = ex
        .fixes
        .iter()
        .find(|f| f.kind == FixKind::Truncated)
        .unwrap();
    assert_eq!(cut.lost.as_deref(), Some(""));
    assert!(cut.message.contains("missing"), "{}", cut.message);
    // Lossless repairs carry no lost text.
    let ex = ok("```json\n{\"steps\": [{\"skill\": 'a', \"arguments\": {},}]}\n```");
    assert!(ex.fixes.iter().all(|f| f.lost.is_none()), "{:?}", ex.fixes);
}

#[test]
fn a_broken_call_line_stays_in_the_program() {
    // Mid-program: kept, so that the parser reports it where it is.
    let raw = "Plan:\nrelocalize_object(coke_can)\nretry_grasp(coke_can, lift: 10 cm\nrelease_object()\nDone.";
    let ex = ok(raw);
    assert_eq!(
        ex.text,
        "relocalize_object(coke_can)\nretry_grasp(coke_can, lift: 10 cm\nrelease_object()"
    );
    assert_eq!(kinds(&ex), ["prose"]);
    // Cut off in the last call, at the end of the answer: dropped whole, as a JSON step
    // cut off is, and quoted.
    let ex = ok("relocalize_object(coke_can)\nretry_grasp(coke_ca");
    assert_eq!(ex.text, "relocalize_object(coke_can)");
    let cut = ex
        .fixes
        .iter()
        .find(|f| f.kind == FixKind::Truncated)
        .unwrap();
    assert_eq!(cut.lost.as_deref(), Some("retry_grasp(coke_ca"));
    // In a fence that was closed, the answer was not cut off: the parser reports the line.
    let ex = ok("```repair\nrelocalize_object(coke_can)\nretry_grasp(coke_ca\n```");
    assert!(ex.text.ends_with("retry_grasp(coke_ca"), "{}", ex.text);
    assert_eq!(kinds(&ex), ["code-fence"]);
    // A call with text after it is not cut off either.
    let ex = ok("relocalize_object(coke_can)\nretry_grasp(coke_can) now");
    assert!(
        ex.text.ends_with("retry_grasp(coke_can) now"),
        "{}",
        ex.text
    );
    // Separated from the program by prose: left out, and quoted.
    let raw = "relocalize_object(coke_can)\nretry_grasp(coke_can)\nand then\nrelease_object(";
    let ex = ok(raw);
    assert_eq!(
        ex.text,
        "relocalize_object(coke_can)\nretry_grasp(coke_can)"
    );
    let dropped = ex
        .fixes
        .iter()
        .find(|f| f.kind == FixKind::DroppedCall)
        .unwrap();
    assert_eq!(dropped.lost.as_deref(), Some("release_object("));
    assert!(dropped.message.contains("line 4"), "{}", dropped.message);
}

#[test]
fn a_json_step_beside_the_program_is_lost_unless_quoted_in_a_sentence() {
    let raw = format!("{PROGRAM}\nAlso:\n- {{\"skill\": \"release_object\", \"arguments\": {{}}}}");
    let ex = ok(&raw);
    assert_eq!(value(&ex), program_value());
    let dropped = ex
        .fixes
        .iter()
        .find(|f| f.kind == FixKind::DroppedCall)
        .unwrap();
    assert!(
        dropped
            .lost
            .as_deref()
            .is_some_and(|l| l.contains("release_object")),
        "{dropped:?}"
    );
    // In the middle of a sentence it is prose, as a call in a sentence is for Repair text.
    let raw = format!("{PROGRAM}\nNote: {{\"skill\": \"retry_grasp\"}} is not needed.");
    assert_eq!(kinds(&ok(&raw)), ["prose"]);
}

#[test]
fn many_dropped_lines_are_capped_and_still_lossy() {
    let mut raw = String::from("relocalize_object(a)\nretry_grasp(a)\nrelease_object()\n");
    for i in 0..40 {
        raw.push_str(&format!("prose {i}\nwait_for(a{i})\n"));
    }
    let ex = ok(&raw);
    let dropped: Vec<&LenientFix> = ex
        .fixes
        .iter()
        .filter(|f| f.kind == FixKind::DroppedCall)
        .collect();
    assert_eq!(dropped.len(), MAX_FIXES_PER_KIND + 1);
    assert!(dropped.iter().all(|f| f.lost.is_some()));
    assert!(
        dropped.last().unwrap().message.contains("24 more"),
        "{:?}",
        dropped.last()
    );
}

#[test]
fn extraction_errors_advise_the_model_in_its_own_terms() {
    let errors = [
        extract("").unwrap_err(),
        extract("nothing here at all").unwrap_err(),
        extract("```json\n```").unwrap_err(),
        extract("{ this is not json at all }").unwrap_err(),
        extract(&"[".repeat(MAX_NESTING + 5)).unwrap_err(),
        extract(&"x".repeat(MAX_INPUT_BYTES + 1)).unwrap_err(),
    ];
    for e in errors {
        let (problem, help, _) = e.advice();
        assert!(!problem.is_empty() && !help.is_empty(), "{e:?}");
        assert!(!problem.contains("ask the model"), "{problem}");
        assert!(
            !help.contains("ask the model") && !help.contains("--"),
            "{help}"
        );
    }
}
