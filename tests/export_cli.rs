//! `vlamotor demos`, `export` and `train-policy --data/--init` as a user runs them: the
//! expert's demonstrations and the built-in planner's repairs of a small wide campaign,
//! exported, merged, read back, and learned from.

mod cli_support;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use cli_support::{json, json_ok, stderr, vlamotor};
use vlamotor::export::dataset::DatasetEpisode;
use vlamotor::export::{jsonl, training_episodes};
use vlamotor::render::RgbImage;

/// (scratch root, demos, runs, repairs), made once for the whole file.
fn campaign() -> &'static (PathBuf, PathBuf, PathBuf, PathBuf) {
    static CAMPAIGN: OnceLock<(PathBuf, PathBuf, PathBuf, PathBuf)> = OnceLock::new();
    CAMPAIGN.get_or_init(|| {
        let root = cli_support::temp_dir("export", "campaign");
        let [pool, demos, runs, repairs] =
            ["pool", "demos", "runs", "repairs"].map(|n| root.join(n));
        let s = |p: &Path| p.to_str().unwrap().to_string();
        cli_support::generate_pool(&pool, "all", 3, 5, "wide");
        let d = json_ok(&["demos", &s(&pool), "-o", &s(&demos), "--format", "json"]);
        assert!(d["success_final"].as_u64().unwrap() >= 6, "{d}");
        let out = vlamotor(&[
            "test",
            &s(&pool),
            "--policy",
            "learned",
            "-o",
            &s(&runs),
            "--format",
            "json",
        ]);
        assert_eq!(
            out.status.code(),
            Some(1),
            "some cases fail: {}",
            stderr(&out)
        );
        let out = vlamotor(&[
            "repair",
            &s(&runs),
            "--planner",
            "builtin",
            "-o",
            &s(&repairs),
            "--demos",
            "both",
            "--format",
            "json",
        ]);
        assert!(matches!(out.status.code(), Some(0 | 1)), "{}", stderr(&out));
        (root, demos, runs, repairs)
    })
}

fn read_jsonl(dir: &Path) -> Vec<DatasetEpisode> {
    let mut out = Vec::new();
    jsonl::read(dir, &mut |e| {
        out.push(e);
        Ok(())
    })
    .unwrap();
    out
}

#[test]
fn demos_resume_and_keep_one_trace_per_case() {
    let (root, demos, _, _) = campaign();
    let pool = root.join("pool");
    let again = json_ok(&[
        "demos",
        pool.to_str().unwrap(),
        "-o",
        demos.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert_eq!(again["resumed"], again["cases"], "{again}");
    let traces = std::fs::read_dir(demos)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".episode.json"))
        .count();
    assert_eq!(traces as u64, again["cases"].as_u64().unwrap());
}

#[test]
fn a_jsonl_export_holds_every_success_with_its_provenance_and_frames() {
    let (root, _, _, repairs) = campaign();
    let out = root.join("ds-frames");
    let report = json_ok(&[
        "export",
        repairs.to_str().unwrap(),
        "--format",
        "jsonl",
        "--cameras",
        "front,wrist",
        "--image-size",
        "16x12",
        "-o",
        out.to_str().unwrap(),
        "--print",
        "json",
    ]);
    let episodes = read_jsonl(&out);
    assert_eq!(
        episodes.len() as u64,
        report["summary"]["episodes"].as_u64().unwrap()
    );
    let repaired: Vec<&DatasetEpisode> = episodes
        .iter()
        .filter(|e| e.provenance.kind == "repaired")
        .collect();
    assert!(!repaired.is_empty(), "{report}");
    assert_eq!(
        repaired.len(),
        episodes.len(),
        "a repairs folder holds repairs only"
    );
    assert_eq!(report["by_kind"]["repaired"], repaired.len());
    for e in &repaired {
        assert_eq!(e.provenance.planner.as_deref(), Some("builtin"));
        assert!(e.provenance.attempt.is_some_and(|a| (1..=3).contains(&a)));
        let origin = e.provenance.origin.as_deref().unwrap();
        let demo = repairs.join(format!("{}.{origin}.episode.json", e.provenance.case_id));
        let trace = vlamotor::campaign::trace::EpisodeTrace::read(&demo).unwrap();
        let expected = if origin == "from-failure" {
            // The failed episode first, then its repair.
            let failure = repairs.join(format!("{}.failure.episode.json", e.provenance.case_id));
            vlamotor::campaign::trace::EpisodeTrace::read(&failure)
                .unwrap()
                .actions
                .len()
                + trace.actions.len()
        } else {
            trace.actions.len()
        };
        assert_eq!(e.steps.len(), expected, "{}", e.provenance.case_id);
    }
    let image = RgbImage::from_png(&episodes[0].steps[0].images[1]).unwrap();
    assert_eq!((image.width, image.height), (16, 12));
    // Every frame is rendered from its own moment: the front view changes as the arm moves.
    let first = RgbImage::from_png(&episodes[0].steps[0].images[0]).unwrap();
    let last_step = episodes[0].steps.last().unwrap();
    let last = RgbImage::from_png(&last_step.images[0]).unwrap();
    assert!(vlamotor::render::differing_fraction(&first, &last, 10) > 0.001);

    // Merged with more episodes: one dataset, the same spec; a different one is refused
    // before anything is written.
    let merged = root.join("ds-merged");
    let report2 = json_ok(&[
        "export",
        out.to_str().unwrap(),
        repairs.to_str().unwrap(),
        "--format",
        "jsonl",
        "--cameras",
        "front,wrist",
        "--image-size",
        "16x12",
        "-o",
        merged.to_str().unwrap(),
        "--print",
        "json",
    ]);
    assert_eq!(
        report2["summary"]["episodes"].as_u64().unwrap(),
        2 * episodes.len() as u64
    );
    let back = read_jsonl(&merged);
    assert_eq!(&back[..episodes.len()], &episodes[..]);
    let refused = root.join("ds-refused");
    let o = vlamotor(&[
        "export",
        out.to_str().unwrap(),
        "--format",
        "jsonl",
        "--image-size",
        "64x64",
        "-o",
        refused.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("cannot merge"), "{}", stderr(&o));
    assert!(!refused.exists());
}

#[test]
fn training_reads_an_export_back_as_the_episodes_it_came_from() {
    let (root, demos, _, repairs) = campaign();
    let (from_folders, counts) = training_episodes(&[repairs.clone(), demos.clone()]).unwrap();
    assert_eq!(counts[0].kind, "repairs");
    assert_eq!(counts[1].kind, "runs");
    // Pictures are not learned from; one format carries them anyway, to show they are
    // read past.
    for (format, cameras) in [("jsonl", "none"), ("rlds", "front")] {
        let out = root.join(format!("ds-plain-{format}"));
        json_ok(&[
            "export",
            repairs.to_str().unwrap(),
            demos.to_str().unwrap(),
            "--format",
            format,
            "--cameras",
            cameras,
            "--image-size",
            "8x8",
            "--repair-segment-only",
            "-o",
            out.to_str().unwrap(),
            "--print",
            "json",
        ]);
        let (from_dataset, counts) = training_episodes(std::slice::from_ref(&out)).unwrap();
        assert_eq!(counts[0].kind, format);
        assert!(
            from_dataset == from_folders,
            "{format}: other samples than the folders'"
        );
    }
    let out = root.join("ds-plain-jsonl");

    let train = |data: &[&Path], name: &str, extra: &[&str]| {
        let weights = root.join(name);
        let mut args = vec!["train-policy"];
        for d in data {
            args.push("--data");
            args.push(d.to_str().unwrap());
        }
        let w = weights.to_str().unwrap().to_string();
        args.extend(["--epochs", "3", "-o", &w, "--format", "json"]);
        args.extend_from_slice(extra);
        let o = vlamotor(&args);
        assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
        (json(&o), weights)
    };
    let (a, _) = train(&[&out], "a.json", &[]);
    let (b, _) = train(&[repairs, demos], "b.json", &[]);
    assert_eq!(
        a["version"], b["version"],
        "the same samples, the same weights"
    );
    assert!(a["validation_episodes"].as_u64().unwrap() >= 1);

    // Fine-tuning starts from the embedded weights and keeps the losses per epoch.
    let (c, weights) = train(
        &[&out],
        "c.json",
        &["--init", "builtin", "--learning-rate", "5e-4"],
    );
    assert_eq!(c["fine_tuned"], true);
    assert_ne!(c["version"], a["version"]);
    let log: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(weights.with_file_name("c.training.json")).unwrap(),
    )
    .unwrap();
    let epochs = log["report"]["epochs"].as_array().unwrap();
    assert_eq!(epochs.len(), 3);
    assert!(epochs.iter().all(|e| e["validation"].as_f64().is_some()));
    assert!(log["report"]["baseline_validation"].as_f64().is_some());
    // The fine-tuned weights drive `test`.
    let pool = root.join("pool");
    let o = vlamotor(&[
        "test",
        pool.to_str().unwrap(),
        "--policy",
        "learned",
        "--weights",
        weights.to_str().unwrap(),
        "-o",
        root.join("runs-tuned").to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
}

#[test]
fn a_lower_rate_composes_the_actions_it_spans() {
    let (root, demos, _, _) = campaign();
    let export = |fps: &str, name: &str| {
        let out = root.join(name);
        json_ok(&[
            "export",
            demos.to_str().unwrap(),
            "--format",
            "jsonl",
            "--cameras",
            "none",
            "--fps",
            fps,
            "-o",
            out.to_str().unwrap(),
            "--print",
            "json",
        ]);
        read_jsonl(&out)
    };
    let full = export("10", "ds-10");
    let half = export("5", "ds-5");
    assert_eq!(full.len(), half.len());
    for (f, h) in full.iter().zip(&half) {
        assert_eq!(h.steps.len(), f.steps.len().div_ceil(2));
        let moved = |e: &DatasetEpisode| e.steps.iter().map(|s| s.action[0]).sum::<f32>();
        assert!((moved(f) - moved(h)).abs() < 1e-4, "translations add up");
        assert_eq!(h.steps[1].state, f.steps[2].state);
    }
    let o = vlamotor(&[
        "export",
        demos.to_str().unwrap(),
        "--format",
        "jsonl",
        "--fps",
        "3",
        "-o",
        root.join("ds-3").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("integer fraction"), "{}", stderr(&o));
}

#[test]
fn outputs_are_never_half_written_or_silently_replaced() {
    let (root, demos, _, _) = campaign();
    let out = root.join("ds-killed");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_vlamotor"))
        .args(["export", demos.to_str().unwrap(), "--format", "jsonl"])
        .args(["--image-size", "512x512", "-o", out.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !out.exists(),
        "a killed export leaves nothing at the output"
    );
    let args = [
        "export",
        demos.to_str().unwrap(),
        "--format",
        "jsonl",
        "--cameras",
        "none",
        "-o",
        out.to_str().unwrap(),
        "--print",
        "json",
    ];
    json_ok(&args);
    assert!(read_jsonl(&out).len() > 1);
    let o = vlamotor(&args);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("already exists"), "{}", stderr(&o));
    let mut forced = args.to_vec();
    forced.push("--force");
    json_ok(&forced);
    // The killed export's temporary folder is cleared by the next export to that output.
    let stray: Vec<String> = std::fs::read_dir(root)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".ds-killed."))
        .collect();
    assert!(stray.is_empty(), "{stray:?}");
}

#[test]
fn bad_export_arguments_are_usage_errors() {
    let (root, demos, _, _) = campaign();
    let d = demos.to_str().unwrap();
    let o = root.join("ds-bad");
    let o = o.to_str().unwrap();
    let keys = root.join("keys.json");
    std::fs::write(
        &keys,
        r#"{"state": "a", "environment_state": "a", "action": "b", "cameras": {}}"#,
    )
    .unwrap();
    for (args, needle) in [
        (vec!["--cameras", "top"], "no camera `top`"),
        (vec!["--image-size", "0x3"], "is not a size"),
        (vec!["--keys", keys.to_str().unwrap()], "used twice"),
        (vec!["--keys", "nowhere.json"], "nowhere.json"),
    ] {
        let mut all = vec!["export", d, "--format", "jsonl", "-o", o];
        all.extend(args);
        let out = vlamotor(&all);
        assert_eq!(out.status.code(), Some(2), "{all:?}");
        assert!(stderr(&out).contains(needle), "{all:?}: {}", stderr(&out));
    }
    let out = vlamotor(&["export", "Cargo.toml", "--format", "jsonl", "-o", o]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("not a folder"), "{}", stderr(&out));
    let empty = root.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let out = vlamotor(&[
        "export",
        empty.to_str().unwrap(),
        "--format",
        "jsonl",
        "-o",
        o,
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("no run records"), "{}", stderr(&out));
    assert!(!Path::new(o).exists());
}
