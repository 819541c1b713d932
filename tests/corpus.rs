//! The program corpus: every `ok` case checks clean and round-trips DSL ⇄ JSON; every
//! `err` and `vlm` case is snapshot-tested for its human diagnostics and its JSON verdict.

use std::path::Path;

use serde_json::Value as Json;

use vlamotor::check::input::{detect_form, read_program};
use vlamotor::check::vlm::{VlmOptions, vlm_check};
use vlamotor::check::{CheckOptions, CheckReport};
use vlamotor::diag::render::{HumanOptions, Source, render_human, render_prompt};
use vlamotor::lang::Form;
use vlamotor::lang::json::read_json_program;
use vlamotor::lang::printer::{to_dsl, to_json};
use vlamotor::scene::Scene;
use vlamotor::skills::Registry;

fn scene() -> Scene {
    Scene::from_path(Path::new("tests/corpus/scene.json")).expect("corpus scene")
}

fn check_text(text: &str, name: &str, registry: &Registry, scene: &Scene) -> CheckReport {
    let options = CheckOptions {
        scene: Some(scene),
        ..CheckOptions::default()
    };
    vlamotor::check::check_text(text, detect_form(name, text), registry, &options)
}

/// JSON values equal up to 1e-12 relative on numbers (degrees ⇄ radians).
fn approx_eq(a: &Json, b: &Json) -> bool {
    match (a, b) {
        (Json::Number(x), Json::Number(y)) => {
            let (x, y) = (
                x.as_f64().unwrap_or(f64::NAN),
                y.as_f64().unwrap_or(f64::NAN),
            );
            (x - y).abs() <= 1e-12 * (1.0 + x.abs().max(y.abs()))
        }
        (Json::Array(x), Json::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(a, b)| approx_eq(a, b))
        }
        (Json::Object(x), Json::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| approx_eq(v, w)))
        }
        _ => a == b,
    }
}

#[test]
fn ok_cases_check_and_round_trip() {
    let registry = Registry::builtin();
    let scene = scene();
    insta::glob!("corpus/ok/*", |path| {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).unwrap();
        let report = check_text(&text, &name, &registry, &scene);
        assert!(report.ok(), "{name}: {:#?}", report.diagnostics);
        assert!(
            report.diagnostics.is_empty(),
            "{name}: ok cases have no warnings: {:#?}",
            report.diagnostics
        );
        let normalized = report.program.as_ref().unwrap().to_json();
        let read = read_program(&text, detect_form(&name, &text));
        let program = read.program.unwrap();
        match program.form {
            Form::Dsl => {
                // The file is canonical, and DSL → JSON → DSL gives it back unchanged.
                assert_eq!(
                    to_dsl(&program, &registry),
                    text,
                    "{name} is not canonical (run vlamotor fmt)"
                );
                let json = to_json(&program, &registry).unwrap();
                let (back, d) = read_json_program(&json);
                assert!(d.is_empty(), "{d:#?}");
                assert_eq!(
                    to_dsl(&back, &registry),
                    text,
                    "{name}: DSL → JSON → DSL changed it"
                );
            }
            Form::Json => {
                // JSON → DSL → JSON keeps every value.
                let dsl = to_dsl(&program, &registry);
                let again = check_text(&dsl, "x.repair", &registry, &scene);
                assert!(
                    again.ok(),
                    "{name} as DSL:\n{dsl}\n{:#?}",
                    again.diagnostics
                );
                let normalized_again = again.program.unwrap().to_json();
                assert!(
                    approx_eq(&normalized, &normalized_again),
                    "{name}:\n{normalized:#}\n{normalized_again:#}"
                );
            }
        }
    });
}

/// The re-prompt goes to a model, which writes programs and cannot pass command-line
/// flags: advice in flags (`--holding`, `--strict`) belongs to `operator_help`.
fn assert_no_flags(prompt: &str) {
    let flag = prompt.match_indices("--").find(|(at, _)| {
        prompt[at + 2..]
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_lowercase())
    });
    assert!(flag.is_none(), "the re-prompt mentions a flag:\n{prompt}");
}

fn render(report: &CheckReport, source: Source<'_>) -> String {
    let human = render_human(
        &report.diagnostics,
        Some(source),
        HumanOptions {
            color: false,
            width: 100,
        },
    );
    let json = serde_json::to_string_pretty(&report.to_json(Some(source))).unwrap();
    let prompt = render_prompt(&report.diagnostics, Some(source));
    assert_no_flags(&prompt);
    format!("{human}\n--- json\n{json}\n--- prompt\n{prompt}")
}

#[test]
fn err_cases_snapshot() {
    let registry = Registry::builtin();
    let scene = scene();
    insta::glob!("corpus/err/*", |path| {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let text = std::fs::read_to_string(path).unwrap();
        let report = check_text(&text, &name, &registry, &scene);
        assert!(
            !report.diagnostics.is_empty(),
            "{name} should have diagnostics"
        );
        insta::assert_snapshot!(render(
            &report,
            Source {
                name: &name,
                text: &text
            }
        ));
    });
}

#[test]
fn vlm_cases_snapshot() {
    let registry = Registry::builtin();
    let scene = scene();
    insta::glob!("corpus/vlm/*.txt", |path| {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let raw = std::fs::read_to_string(path).unwrap();
        let options = VlmOptions {
            check: CheckOptions {
                scene: Some(&scene),
                ..CheckOptions::default()
            },
            strict: false,
        };
        let verdict = vlm_check(&raw, &registry, &options);
        // Under `--strict` the lenient repairs become errors, whose help reaches the model.
        let strict = vlm_check(
            &raw,
            &registry,
            &VlmOptions {
                strict: true,
                ..options
            },
        );
        assert_no_flags(&render_prompt(&strict.report.diagnostics, None));
        let form = format!("form: {:?}\n", verdict.form);
        insta::assert_snapshot!(
            form + &render(
                &verdict.report,
                Source {
                    name: &name,
                    text: &verdict.source_text
                }
            )
        );
    });
}

#[test]
fn prompts_speak_the_models_terms_and_people_still_get_the_flag() {
    let registry = Registry::builtin();
    let scene = scene();
    let text = "release_object()\n";
    for holding in [None, Some("ghost_can")] {
        let options = CheckOptions {
            scene: Some(&scene),
            holding,
            ..CheckOptions::default()
        };
        let report = vlamotor::check::check_text(text, Form::Dsl, &registry, &options);
        let source = Source {
            name: "p.repair",
            text,
        };
        let prompt = render_prompt(&report.diagnostics, Some(source));
        assert_no_flags(&prompt);
        let human = render_human(&report.diagnostics, Some(source), HumanOptions::default());
        assert!(human.contains("--holding"), "{human}");
        let json = serde_json::to_value(report.to_json(Some(source))).unwrap();
        assert!(
            json["diagnostics"]
                .as_array()
                .unwrap()
                .iter()
                .any(|d| d["operator_help"]
                    .as_str()
                    .is_some_and(|h| h.contains("--holding"))),
            "{json:#}"
        );
    }
}

/// A lenient repair that loses what the model wrote never ends in `ok`, in either form,
/// strict or not, and the error quotes what was lost; one that loses nothing stays a warning.
#[test]
fn lossy_repairs_never_end_in_ok() {
    let registry = Registry::builtin();
    let scene = scene();
    // (answer, text the diagnostics must quote)
    let lossy = [
        // JSON cut off in the middle of a step.
        (
            "{\"steps\": [{\"skill\": \"relocalize_object\", \"arguments\": {\"object\": \"coke_can\"}},\n {\"skill\": \"retry_grasp\", \"arguments\": {\"obj",
            "\"retry_grasp\"",
        ),
        // JSON cut off between two steps.
        (
            "{\"steps\": [{\"skill\": \"relocalize_object\", \"arguments\": {\"object\": \"coke_can\"}},",
            "cut off",
        ),
        // A step object beside the program.
        (
            "{\"steps\": [{\"skill\": \"retry_grasp\", \"arguments\": {\"object\": \"coke_can\"}}]}\nand also\n{\"skill\": \"release_object\", \"arguments\": {}}",
            "release_object",
        ),
        // Repair text cut off in the last call.
        (
            "relocalize_object(coke_can)\nretry_grasp(coke_ca",
            "retry_grasp(coke_ca",
        ),
        // A line that looks like a call but does not parse, inside the program.
        (
            // (kept in the program, so the syntax error points at it)
            "Plan:\nrelocalize_object(coke_can)\nretry_grasp(coke_can, lift: 10 cm\nrelease_object()\n",
            "[syntax] unexpected end of line (line 3",
        ),
        // Call lines separated from the program by prose.
        (
            "relocalize_object(coke_can)\nmove_to_pregrasp(coke_can)\nthen:\nretry_grasp(coke_can)\n",
            "`retry_grasp(coke_can)`",
        ),
        (
            "move_to_pregrasp(coke_can)\nretry_grasp(coke_can)\nand finally\nrelease_object(",
            "release_object(",
        ),
        // Empty programs, both forms.
        ("{\"steps\": []}", "no steps"),
        ("```json\n{\"steps\": [],}\n```", "no steps"),
        ("task pick_up(red_cube)\n", "no steps"),
        ("", "empty"),
    ];
    for (raw, quoted) in lossy {
        for strict in [false, true] {
            let options = VlmOptions {
                check: CheckOptions {
                    scene: Some(&scene),
                    ..CheckOptions::default()
                },
                strict,
            };
            let verdict = vlm_check(raw, &registry, &options);
            assert!(!verdict.report.ok(), "ok for:\n{raw}");
            let source = Source {
                name: "answer.txt",
                text: &verdict.source_text,
            };
            let prompt = render_prompt(&verdict.report.diagnostics, Some(source));
            let human = render_human(
                &verdict.report.diagnostics,
                Some(source),
                HumanOptions::default(),
            );
            assert!(prompt.contains(quoted), "{raw}\n---\n{prompt}");
            assert!(
                human.contains(quoted) || human.contains("not parse") || human.contains("expected"),
                "{raw}\n---\n{human}"
            );
        }
    }
    // Lossless repairs (fences, trailing commas, quotes, prose around) stay warnings.
    let lossless = [
        "```json\n{\"steps\": [{\"skill\": \"retry_grasp\", \"arguments\": {\"object\": \"coke_can\"},},]}\n```",
        "Here: {'steps': [{'skill': 'retry_grasp', 'arguments': {'object': 'coke_can'}}]} Bye.",
        "The plan:\n\nretry_grasp(coke_can)\nrelease_object()\n\nThat is all.",
    ];
    for raw in lossless {
        let options = VlmOptions {
            check: CheckOptions {
                scene: Some(&scene),
                ..CheckOptions::default()
            },
            strict: false,
        };
        let verdict = vlm_check(raw, &registry, &options);
        assert!(
            verdict.report.ok(),
            "{raw}\n{:#?}",
            verdict.report.diagnostics
        );
        assert!(!verdict.report.diagnostics.is_empty());
    }
}
