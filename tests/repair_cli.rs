//! `vlamotor repair`, `abstract` and `report` as a user runs them: a generated wide pool run
//! with the embedded learned policy, its failures repaired by the built-in planner (each
//! repaired trajectory replayed in the policy's action space) and by a VLM behind a mock
//! OpenAI-compatible server that replays scripted answers.

mod cli_support;
mod mock_openai;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

use cli_support::{json, json_ok, stderr, vlamotor};
use mock_openai::{MockServer, Scripted};
use vlamotor::agent::repair::{RepairRecord, RepairStatus};
use vlamotor::agent::trajectory::replay;
use vlamotor::campaign::record::RunRecord;
use vlamotor::campaign::trace::EpisodeTrace;
use vlamotor::skills::Registry;

/// A pool run once for the whole file: (scratch root, runs folder, builtin repairs folder).
fn campaign() -> &'static (PathBuf, PathBuf, PathBuf) {
    static CAMPAIGN: OnceLock<(PathBuf, PathBuf, PathBuf)> = OnceLock::new();
    CAMPAIGN.get_or_init(|| {
        let root = cli_support::temp_dir("repair", "campaign");
        let pool = root.join("pool");
        let runs = root.join("runs");
        let repairs = root.join("repairs");
        let p = pool.to_str().unwrap();
        cli_support::generate_pool(&pool, "all", 4, 5, "wide");
        let out = vlamotor(&[
            "test",
            p,
            "--policy",
            "learned",
            "-o",
            runs.to_str().unwrap(),
            "--format",
            "json",
        ]);
        assert!(
            out.status.code() == Some(1),
            "some cases fail: {}",
            stderr(&out)
        );
        let out = vlamotor(&[
            "repair",
            runs.to_str().unwrap(),
            "--planner",
            "builtin",
            "-o",
            repairs.to_str().unwrap(),
            "--demos",
            "both",
            "--format",
            "json",
        ]);
        assert!(matches!(out.status.code(), Some(0 | 1)), "{}", stderr(&out));
        (root, runs, repairs)
    })
}

fn repair_records(dir: &Path) -> Vec<RepairRecord> {
    let mut out: Vec<RepairRecord> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".repair.json"))
        .map(|e| RepairRecord::from_json_str(&std::fs::read_to_string(e.path()).unwrap()).unwrap())
        .collect();
    out.sort_by(|a, b| a.id.cmp(&b.id));
    out
}

/// A failed case the built-in planner repaired at its first attempt.
fn first_time_repair() -> RepairRecord {
    let (_, _, repairs) = campaign();
    repair_records(repairs)
        .into_iter()
        .find(|r| r.status == RepairStatus::Repaired && r.attempts.len() == 1)
        .expect("a case repaired at the first attempt")
}

#[test]
fn the_builtin_planner_repairs_failures_and_the_trajectories_replay() {
    let (_, runs, repairs) = campaign();
    let records = repair_records(repairs);
    let failed_runs = std::fs::read_dir(runs)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".run.json"))
        .map(|e| RunRecord::from_json_str(&std::fs::read_to_string(e.path()).unwrap()).unwrap())
        .filter(|r| !r.success_final)
        .count();
    assert_eq!(records.len(), failed_runs, "one repair record per failure");
    let repaired: Vec<&RepairRecord> = records
        .iter()
        .filter(|r| r.status == RepairStatus::Repaired)
        .collect();
    assert!(!repaired.is_empty(), "{records:#?}");
    let mut replayed = 0;
    for r in &repaired {
        let program = std::fs::read_to_string(repairs.join(format!("{}.repair", r.id))).unwrap();
        assert_eq!(Some(&program), r.program.as_ref());
        let path = repairs.join(format!("{}.repair", r.id));
        let mut args = vec![
            "check",
            path.to_str().unwrap(),
            "--task",
            r.task.kind.as_str(),
        ];
        if let Some(held) = &r.holding {
            args.extend(["--holding", held.as_str()]);
        }
        let out = vlamotor(&args);
        assert!(
            out.status.success(),
            "the kept program checks: {}",
            stderr(&out)
        );
        // A failed replay is said, and keeps no demonstration from the failure.
        let Some(demo) = r.demos.iter().find(|d| d.file.contains("from-failure")) else {
            assert_eq!(r.replay_success, Some(false), "{r:#?}");
            assert!(
                r.reason.as_deref().unwrap().contains("replay"),
                "{:?}",
                r.reason
            );
            continue;
        };
        assert_eq!(r.replay_success, Some(true));
        replayed += 1;
        // The demonstration is in the policy's action space: its actions, fed through the
        // closed-loop episode from its own start state, succeed again.
        let trace = EpisodeTrace::from_json_str(
            &std::fs::read_to_string(repairs.join(&demo.file)).unwrap(),
        )
        .unwrap();
        assert_eq!(trace.actions.len(), demo.steps);
        for a in &trace.actions {
            let t = (a.delta[0].powi(2) + a.delta[1].powi(2) + a.delta[2].powi(2)).sqrt();
            assert!(t <= 0.05 + 1e-9 && a.delta[3..].iter().all(|v| v.abs() <= 0.25 + 1e-9));
        }
        let again = replay(&trace.scene, &trace.actions, Some(&trace.start_state)).unwrap();
        assert!(again.report.success_final, "{}: replay of the demo", r.id);
    }
    assert!(
        replayed >= 3,
        "{replayed} of {} repairs replayed",
        repaired.len()
    );
    for r in records
        .iter()
        .filter(|r| r.status == RepairStatus::Unrecoverable)
    {
        assert!(r.reason.is_some() && r.attempts.is_empty(), "{r:#?}");
    }
}

#[test]
fn report_and_abstract_summarise_the_folders() {
    let (root, runs, repairs) = campaign();
    let runs_report = json_ok(&["report", runs.to_str().unwrap(), "--format", "json"]);
    for key in ["cases", "done", "passed", "failed", "errored", "by_task"] {
        assert!(runs_report.get(key).is_some(), "{key}: {runs_report}");
    }
    assert_eq!(runs_report["cases"], 16);
    assert_eq!(runs_report["done"], 16);
    let rep = json_ok(&["report", repairs.to_str().unwrap(), "--format", "json"]);
    for key in [
        "cases",
        "repaired",
        "failed",
        "unrecoverable",
        "errored",
        "attempts",
        "by_task",
        "by_error_signal",
    ] {
        assert!(rep.get(key).is_some(), "{key}: {rep}");
    }
    assert_eq!(rep["cases"], runs_report["failed"]);
    let r = first_time_repair();
    let record = runs.join(format!("{}.run.json", r.id));
    let a = json_ok_or_findings(&["abstract", record.to_str().unwrap(), "--format", "json"]);
    assert_eq!(a["failure"], serde_json::json!(r.abstraction.failure));
    let human = vlamotor(&["abstract", record.to_str().unwrap()]);
    assert_eq!(human.status.code(), Some(1), "a failure is a finding");
    let text = String::from_utf8_lossy(&human.stdout);
    assert!(
        text.contains("Causal relations:") && text.contains("Subgoals:"),
        "{text}"
    );
    // A rerun resumes every case.
    let again = json_ok_or_findings(&[
        "repair",
        runs.to_str().unwrap(),
        "-o",
        repairs.to_str().unwrap(),
        "--demos",
        "both",
        "--format",
        "json",
    ]);
    assert_eq!(again["resumed"], rep["cases"]);
    let _ = root;
}

fn json_ok_or_findings(args: &[&str]) -> serde_json::Value {
    let out = vlamotor(args);
    assert!(matches!(out.status.code(), Some(0 | 1)), "{}", stderr(&out));
    json(&out)
}

#[test]
fn records_without_traces_are_refused_with_what_to_do() {
    let (root, runs, _) = campaign();
    let old = root.join("old-runs");
    std::fs::create_dir_all(&old).unwrap();
    let r = first_time_repair();
    let text = std::fs::read_to_string(runs.join(format!("{}.run.json", r.id))).unwrap();
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    value.as_object_mut().unwrap().remove("episode");
    std::fs::write(old.join(format!("{}.run.json", r.id)), value.to_string()).unwrap();
    let out = vlamotor(&[
        "repair",
        old.to_str().unwrap(),
        "-o",
        root.join("old-repairs").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(
        err.contains("vlamotor test") && err.contains("trace"),
        "{err}"
    );
}

/// The program the built-in planner wrote for case `r`, as the JSON a model would send.
fn program_json(r: &RepairRecord) -> serde_json::Value {
    let text = r.program.as_deref().unwrap();
    let read = vlamotor::check::input::read_program(text, vlamotor::lang::Form::Dsl);
    vlamotor::lang::printer::to_json(&read.program.unwrap(), &Registry::builtin()).unwrap()
}

struct VlmRun {
    server: MockServer,
    out: std::process::Output,
    dir: PathBuf,
}

/// `repair --ids [case] --planner openai:mock` against a mock serving `script`.
fn vlm_repair(name: &str, case: &str, script: Vec<Scripted>, extra: &[&str]) -> VlmRun {
    let (root, runs, _) = campaign();
    let server = MockServer::start(script);
    let ids = root.join(format!("{name}-ids.json"));
    std::fs::write(&ids, serde_json::json!([case]).to_string()).unwrap();
    let dir = root.join(format!("vlm-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    let url = server.base_url();
    let mut args = vec![
        "repair",
        runs.to_str().unwrap(),
        "--ids",
        ids.to_str().unwrap(),
        "--planner",
        "openai:mock-vlm",
        "--base-url",
        &url,
        "--api-key-env",
        "VLAMOTOR_TEST_KEY",
        "-o",
        dir.to_str().unwrap(),
        "--format",
        "json",
    ];
    args.extend_from_slice(extra);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_vlamotor"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(&args)
        .env("NO_COLOR", "1")
        .env("VLAMOTOR_TEST_KEY", "sk-test-SECRET-0123456789")
        .output()
        .unwrap();
    VlmRun { server, out, dir }
}

fn only_record(dir: &Path) -> RepairRecord {
    let mut records = repair_records(dir);
    assert_eq!(records.len(), 1);
    records.remove(0)
}

/// No file the tool wrote holds the API key.
fn assert_no_key(dir: &Path) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let bytes = std::fs::read(e.path()).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        assert!(
            !text.contains("SECRET"),
            "{} holds the key",
            e.path().display()
        );
    }
}

#[test]
fn a_model_answer_in_fences_with_a_trailing_comma_repairs_the_case() {
    let r = first_time_repair();
    let program = serde_json::to_string_pretty(&program_json(&r)).unwrap();
    // A trailing comma before the closing brace, inside a markdown fence.
    let messy = format!(
        "Here is the repair:\n```json\n{},\n}}\n```",
        program.trim_end().trim_end_matches('}')
    );
    let run = vlm_repair("fenced", &r.id, vec![Scripted::answer(&messy)], &[]);
    assert!(run.out.status.success(), "{}", stderr(&run.out));
    let record = only_record(&run.dir);
    assert_eq!(record.status, RepairStatus::Repaired, "{record:#?}");
    assert_eq!(record.planner, "openai:mock-vlm");
    let requests = run.server.requests();
    assert_eq!(requests.len(), 1);
    let body = requests[0].json();
    assert_eq!(body["model"], "mock-vlm");
    assert_eq!(body["response_format"]["type"], "json_schema");
    assert_eq!(body["response_format"]["json_schema"]["strict"], true);
    assert!(body["response_format"]["json_schema"]["schema"].is_object());
    let user = &body["messages"][1]["content"];
    let image = user
        .as_array()
        .and_then(|parts| parts.iter().find(|p| p["type"] == "image_url"))
        .expect("an image part");
    assert!(
        image["image_url"]["url"]
            .as_str()
            .unwrap()
            .starts_with("data:image/png;base64,")
    );
    let text = user[0]["text"].as_str().unwrap();
    assert!(
        text.contains("Causal relations:") && text.contains(&r.task.object),
        "{text}"
    );
    assert_eq!(
        requests[0].header("authorization"),
        Some("Bearer sk-test-SECRET-0123456789")
    );
    let exchange = &record.attempts[0].exchanges[0];
    assert!(exchange.ok);
    assert!(
        exchange
            .diagnostics
            .iter()
            .any(|d| d["code"] == "lenient-fix")
    );
    assert_eq!(exchange.tokens.map(|t| t.prompt), Some(12));
    let recorded = serde_json::to_string(&exchange.messages).unwrap();
    assert!(
        !recorded.contains("base64,"),
        "no image bytes in the record"
    );
    assert!(
        recorded.contains("png"),
        "the image's digest is: {recorded}"
    );
    assert_no_key(&run.dir);
}

#[test]
fn diagnostics_go_back_until_the_answer_checks() {
    let r = first_time_repair();
    let good = serde_json::to_string(&program_json(&r)).unwrap();
    let misspelled = good.replacen("relocalize_object", "relocalise_object", 1);
    // Centimetres written as metres: a width of 6 m.
    let mut metres = program_json(&r);
    metres["steps"].as_array_mut().unwrap().push(
        serde_json::json!({"step": 99, "skill": "change_gripper_width", "arguments": {"width": 6}}),
    );
    let run = vlm_repair(
        "fixes",
        &r.id,
        vec![
            Scripted::answer(&misspelled),
            Scripted::answer(&metres.to_string()),
            Scripted::answer(&good),
        ],
        &[],
    );
    assert!(run.out.status.success(), "{}", stderr(&run.out));
    let record = only_record(&run.dir);
    assert_eq!(record.status, RepairStatus::Repaired);
    let exchanges = &record.attempts[0].exchanges;
    assert_eq!(exchanges.len(), 3);
    assert!(
        exchanges[0]
            .diagnostics
            .iter()
            .any(|d| d["code"] == "unknown-skill")
    );
    assert!(
        exchanges[1]
            .diagnostics
            .iter()
            .any(|d| d["code"] == "out-of-range")
    );
    let requests = run.server.requests();
    assert_eq!(requests.len(), 3);
    // The second request continues the conversation with the diagnostics, verbatim.
    let messages = requests[1].json()["messages"].as_array().unwrap().clone();
    assert_eq!(messages[2]["role"], "assistant");
    let fix = messages[3]["content"].as_str().unwrap();
    assert!(
        fix.contains("unknown-skill") && fix.contains("relocalize_object"),
        "{fix}"
    );
    let fix = requests[2].json()["messages"][5]["content"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(fix.contains("out-of-range"), "{fix}");
    assert_no_key(&run.dir);
}

#[test]
fn rate_limits_are_retried_and_server_failures_are_errors_not_repairs() {
    let r = first_time_repair();
    let good = serde_json::to_string(&program_json(&r)).unwrap();
    // 429 with Retry-After, then the answer.
    let run = vlm_repair(
        "429",
        &r.id,
        vec![
            Scripted::error(429, "slow down").with_header("Retry-After", "0"),
            Scripted::answer(&good),
        ],
        &[],
    );
    assert!(run.out.status.success(), "{}", stderr(&run.out));
    assert_eq!(only_record(&run.dir).status, RepairStatus::Repaired);
    assert_eq!(run.server.requests().len(), 2);
    assert_eq!(only_record(&run.dir).attempts[0].exchanges[0].requests, 2);

    // 500s until the budget is spent: errored, with the reason.
    let run = vlm_repair(
        "budget",
        &r.id,
        vec![Scripted::error(500, "boom"); 10],
        &["--max-requests", "3", "--retries", "5"],
    );
    assert_eq!(run.out.status.code(), Some(1), "{}", stderr(&run.out));
    let record = only_record(&run.dir);
    assert_eq!(record.status, RepairStatus::Errored);
    assert!(
        record.reason.as_deref().unwrap().contains("budget"),
        "{:?}",
        record.reason
    );
    assert_eq!(run.server.requests().len(), 3);
    assert_no_key(&run.dir);

    // A timeout: errored too, and the next run tries the case again.
    let run = vlm_repair(
        "timeout",
        &r.id,
        vec![Scripted::answer(&good).delayed(Duration::from_secs(3))],
        &["--timeout", "0.3", "--retries", "0"],
    );
    assert_eq!(run.out.status.code(), Some(1), "{}", stderr(&run.out));
    let record = only_record(&run.dir);
    assert_eq!(record.status, RepairStatus::Errored, "{record:#?}");
    let server = MockServer::start(vec![Scripted::answer(&good)]);
    let url = server.base_url();
    let (_, runs, _) = campaign();
    let ids = run.dir.parent().unwrap().join("timeout-ids.json");
    let again = json_ok(&[
        "repair",
        runs.to_str().unwrap(),
        "--ids",
        ids.to_str().unwrap(),
        "--planner",
        "openai:mock-vlm",
        "--base-url",
        &url,
        "-o",
        run.dir.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert_eq!(again["resumed"], 0, "an errored case is run again");
    assert_eq!(only_record(&run.dir).status, RepairStatus::Repaired);
}

#[test]
fn garbage_answers_fail_the_attempts_after_the_fixes() {
    let r = first_time_repair();
    let run = vlm_repair(
        "garbage",
        &r.id,
        vec![
            Scripted::answer("I am sorry, I cannot see the robot."),
            Scripted::answer("{{{{ not json"),
        ],
        &["--max-attempts", "1", "--max-fixes", "1"],
    );
    assert_eq!(run.out.status.code(), Some(1), "{}", stderr(&run.out));
    let record = only_record(&run.dir);
    assert_eq!(record.status, RepairStatus::Failed);
    assert_eq!(record.attempts[0].exchanges.len(), 2);
    assert!(record.attempts[0].exchanges.iter().all(|e| !e.ok));
    assert!(record.program.is_none());
    let summary = json(&run.out);
    assert_eq!(summary["summary"]["by_error_signal"]["check-failed"], 1);
}

#[test]
fn a_model_writes_the_abstraction_when_asked_and_programs_come_as_dsl() {
    let r = first_time_repair();
    let (_, runs, _) = campaign();
    let record = runs.join(format!("{}.run.json", r.id));
    let truth = json_ok_or_findings(&["abstract", record.to_str().unwrap(), "--format", "json"]);
    let parts = serde_json::json!({
        "causal_relations": truth["causal_relations"],
        "state_changes": truth["state_changes"],
        "subgoals": truth["subgoals"],
        "state": truth["state"],
    });
    let program = r.program.clone().unwrap();
    let run = vlm_repair(
        "vlm-abstraction",
        &r.id,
        vec![
            Scripted::answer(&parts.to_string()),
            Scripted::answer(&format!("```\n{program}```")),
        ],
        &["--abstraction", "vlm", "--answer", "dsl"],
    );
    assert!(run.out.status.success(), "{}", stderr(&run.out));
    let rec = only_record(&run.dir);
    assert_eq!(
        rec.abstraction_source, "model",
        "{:?}",
        rec.abstraction_note
    );
    assert_eq!(rec.status, RepairStatus::Repaired);
    let requests = run.server.requests();
    let first = requests[0].json();
    assert_eq!(
        first["response_format"]["json_schema"]["name"],
        "failure_abstraction"
    );
    assert!(
        first["messages"][1]["content"][0]["text"]
            .as_str()
            .unwrap()
            .contains("What the simulator measured")
    );
    assert!(
        requests[1].json().get("response_format").is_none(),
        "DSL answers are free text"
    );

    // An abstraction that does not validate: the ground truth is used, and said so.
    let run = vlm_repair(
        "vlm-abstraction-bad",
        &r.id,
        vec![
            Scripted::answer("{\"causal_relations\": [{\"kind\": \"gremlins\"}]}"),
            Scripted::answer(&program),
        ],
        &["--abstraction", "vlm", "--answer", "dsl"],
    );
    assert!(run.out.status.success(), "{}", stderr(&run.out));
    let rec = only_record(&run.dir);
    assert_eq!(rec.abstraction_source, "ground-truth");
    assert!(rec.abstraction_note.unwrap().contains("does not validate"));
    assert_eq!(rec.status, RepairStatus::Repaired);
}
