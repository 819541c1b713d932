//! `vlamotor pipeline` end to end on small pools: every stage's folder, a report whose
//! sections come from the runs, a rerun that skips every stage, a changed parameter that
//! re-runs its stage and those after it (and says so), and the real report opened in
//! headless Chromium.

mod cli_support;

use std::path::Path;

use cli_support::chromium::{self, Chromium};
use cli_support::vlamotor;

const STAGES: [&str; 12] = [
    "train-pool",
    "demos",
    "policy",
    "pool",
    "runs",
    "selection",
    "repairs",
    "export",
    "tuned",
    "unseen-pool",
    "before",
    "after",
];

/// A small pipeline run into `work` with `extra` flags: its JSON summary.
fn pipeline(work: &Path, extra: &[&str]) -> (serde_json::Value, String) {
    let work = work.to_str().unwrap();
    let mut args = vec![
        "pipeline",
        "-o",
        work,
        "--quick",
        "--tasks",
        "pick_up,put_on",
        "--train-count",
        "3",
        "--pool-count",
        "8",
        "--unseen-count",
        "4",
        "--repeats",
        "2",
        "--budget",
        "50%",
        "--jobs",
        "2",
        "--examples",
        "2",
        "--format",
        "json",
    ];
    args.extend_from_slice(extra);
    let out = vlamotor(&args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "pipeline failed: {stderr}");
    (cli_support::json(&out), stderr)
}

fn ran(summary: &serde_json::Value) -> Vec<String> {
    summary["stages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["ran"] == true)
        .map(|s| s["stage"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn the_pipeline_runs_every_stage_resumes_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("work");
    let (first, _) = pipeline(&work, &[]);
    assert_eq!(ran(&first), STAGES, "a first run runs every stage");
    for stage in STAGES {
        let record: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(work.join(stage).join("stage.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(record["done"], true, "{stage}");
    }
    // The folders are what the commands would have written.
    assert!(work.join("pool/index.json").is_file());
    assert!(work.join("policy/dataset/meta.json").is_file());
    assert!(work.join("export/dataset/meta/info.json").is_file());
    assert!(work.join("tuned/weights.json").is_file());
    assert_eq!(
        cli_support::count_files(&work.join("runs"), ".run.json"),
        16
    );

    // The report is filled from those folders.
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(work.join("report.json")).unwrap()).unwrap();
    let selection = &report["selection"];
    assert_eq!(selection["pool"], 16);
    assert_eq!(selection["budget"], 8, "half of each task's eight cases");
    let failures_in_runs = cli_support::json(&vlamotor(&[
        "report",
        work.join("runs").to_str().unwrap(),
        "--format",
        "json",
    ]))["failed"]
        .clone();
    assert_eq!(selection["pool_failures"], failures_in_runs);
    let strategies: Vec<&str> = selection["strategies"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["strategy"].as_str().unwrap())
        .collect();
    assert_eq!(strategies, ["vlamotor", "uncertainty", "random"]);
    // Training samples and the 16 candidates are all drawn.
    let points = selection["projection"].as_array().unwrap();
    assert_eq!(points.iter().filter(|p| p["training"] == false).count(), 16);
    assert!(points.iter().any(|p| p["training"] == true));
    let repair = &report["repair"];
    assert_eq!(
        repair["cases"],
        cli_support::count_files(&work.join("repairs"), ".repair.json")
    );
    let tuning = &report["fine_tuning"];
    assert_eq!(tuning["unseen_cases"], 8);
    assert_ne!(tuning["policy_before"], tuning["policy_after"]);
    assert!(work.join("report.html").is_file());

    // Nothing changed: every stage is skipped.
    let (second, stderr) = pipeline(&work, &[]);
    assert_eq!(ran(&second), Vec::<String>::new(), "{stderr}");
    assert!(stderr.contains("runs: kept ("), "{stderr}");

    // A new candidate-pool seed re-runs the pool and what depends on it, not the demos.
    let (third, stderr) = pipeline(&work, &["--seed", "5"]);
    let again = ran(&third);
    for stage in ["pool", "runs", "selection", "repairs", "export", "tuned"] {
        assert!(again.contains(&stage.to_string()), "{stage}: {again:?}");
    }
    for stage in ["train-pool", "demos", "policy"] {
        assert!(!again.contains(&stage.to_string()), "{stage}: {again:?}");
    }
    assert!(
        stderr.contains("pool: made with other parameters or inputs; emptied and run again"),
        "{stderr}"
    );

    // The real report, in a browser.
    let Some(chromium) = Chromium::require("the_pipeline_runs_every_stage_resumes_and_reports")
    else {
        return;
    };
    let html = std::fs::read_to_string(work.join("report.html")).unwrap();
    let probed = dir.path().join("probed.html");
    std::fs::write(&probed, chromium::with_image_probe(&html)).unwrap();
    let run = chromium.dump_dom(&probed, dir.path());
    assert!(run.console.is_empty(), "console: {:#?}", run.console);
    for id in ["overview", "selection", "repair", "fine-tuning", "examples"] {
        let text =
            chromium::section_text(&run.stdout, id).unwrap_or_else(|| panic!("no section `{id}`"));
        assert!(text.len() > 100, "section `{id}` is nearly empty: {text}");
    }
    let (loaded, total) = chromium::loaded_images(&run.stdout).expect("the image probe ran");
    assert_eq!(loaded, total, "every contact sheet decodes");
    let shot = dir.path().join("shot.png");
    let run = chromium.screenshot(&work.join("report.html"), &shot, 1280, 2000, dir.path());
    assert!(run.console.is_empty(), "console: {:#?}", run.console);
    let picture = chromium::inspect_png(&shot);
    assert_eq!((picture.width, picture.height), (1280, 2000));
    assert!(picture.colours > 50, "{picture:?}");
}

#[test]
fn a_policy_server_without_a_training_set_is_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("work");
    let out = vlamotor(&[
        "pipeline",
        "-o",
        work.to_str().unwrap(),
        "--quick",
        "--policy",
        "openpi://127.0.0.1:9",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--train-set"), "{stderr}");
    assert!(!work.join("train-pool").exists(), "no stage ran");
}

#[test]
fn the_test_stage_can_run_elsewhere_and_the_pipeline_resumes_it() {
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("work");
    let (stopped, _) = pipeline(&work, &["--stop-after", "pool"]);
    assert_eq!(ran(&stopped), ["train-pool", "demos", "policy", "pool"]);
    assert!(stopped["report"].is_null(), "no report before the end");
    assert!(!work.join("runs").exists());
    // Two shards run by hand, as the tasks of a Slurm array would.
    let (pool, runs) = (work.join("pool"), work.join("runs"));
    let weights = work.join("policy/weights.json");
    for shard in ["1/2", "2/2"] {
        let out = vlamotor(&[
            "test",
            pool.to_str().unwrap(),
            "--policy",
            "learned",
            "--weights",
            weights.to_str().unwrap(),
            "--shard",
            shard,
            "-o",
            runs.to_str().unwrap(),
        ]);
        assert!(
            matches!(out.status.code(), Some(0 | 1)),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let (rest, stderr) = pipeline(&work, &[]);
    assert!(
        stderr.contains("runs: continuing an interrupted run"),
        "{stderr}"
    );
    assert!(stderr.contains("cases succeeded (16 resumed)"), "{stderr}");
    assert!(ran(&rest).contains(&"runs".to_string()));
    assert!(rest["report"].is_string());
}
