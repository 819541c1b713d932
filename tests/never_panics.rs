//! Property tests: `vlm-check`, the parser and the checker never panic on arbitrary input,
//! and refuse oversized input with a clear diagnostic.

use proptest::prelude::*;

use vlamotor::check::vlm::{VlmOptions, vlm_check};
use vlamotor::diag::render::{Source, render_human, render_prompt};
use vlamotor::skills::Registry;

fn soup() -> impl Strategy<Value = String> {
    let pieces = prop::sample::select(vec![
        "{",
        "}",
        "[",
        "]",
        "\"",
        "'",
        ",",
        ":",
        "(",
        ")",
        "\n",
        " ",
        "```",
        "```json\n",
        "step",
        "skill",
        "arguments",
        "retry_grasp",
        "release_object()",
        "6 cm",
        "-1",
        "1e999",
        "null",
        "true",
        "//",
        "#",
        "task put_on(a, b)",
        "“",
        "”",
        "é",
        "\\",
        "NaN",
        "0.08",
        "object",
        "move_to_pregrasp(x, clearance: 3)",
    ]);
    prop::collection::vec(pieces, 0..60).prop_map(|v| v.concat())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn vlm_check_never_panics_on_token_soup(text in soup()) {
        let registry = Registry::builtin();
        let v = vlm_check(&text, &registry, &VlmOptions::default());
        let source = Source { name: "x", text: &v.source_text };
        let _ = render_human(&v.report.diagnostics, Some(source), Default::default());
        let _ = render_prompt(&v.report.diagnostics, Some(source));
        let _ = v.report.to_json(Some(source));
    }

    #[test]
    fn vlm_check_never_panics_on_bytes(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let registry = Registry::builtin();
        let text = String::from_utf8_lossy(&bytes);
        let v = vlm_check(&text, &registry, &VlmOptions::default());
        let _ = v.report.to_json(Some(Source { name: "x", text: &v.source_text }));
    }
}

#[test]
fn oversized_and_deep_input_is_refused_clearly() {
    let registry = Registry::builtin();
    let huge = "retry_grasp(a)\n".repeat(80_000);
    let v = vlm_check(&huge, &registry, &VlmOptions::default());
    assert_eq!(
        v.report.diagnostics.len(),
        1,
        "{:?}",
        v.report.diagnostics.first()
    );
    assert_eq!(v.report.diagnostics[0].code.as_str(), "input-limit");
    let deep = format!("{}{}", "[".repeat(10_000), "]".repeat(10_000));
    let v = vlm_check(&deep, &registry, &VlmOptions::default());
    assert_eq!(v.report.diagnostics[0].code.as_str(), "input-limit");
}
