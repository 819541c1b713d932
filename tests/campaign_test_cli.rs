//! `vlamotor test` as a user runs it: a generated pool, the scripted expert, one record per
//! case, resumable, sharded.

mod cli_support;

use std::path::{Path, PathBuf};
use std::process::Output;

use cli_support::{json_ok, vlamotor};

use vlamotor::campaign::record::RunRecord;

fn temp_dir(name: &str) -> PathBuf {
    cli_support::temp_dir("test-cli", name)
}

fn records(dir: &Path) -> Vec<RunRecord> {
    let mut out: Vec<RunRecord> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".run.json"))
        .map(|e| RunRecord::from_json_str(&std::fs::read_to_string(e.path()).unwrap()).unwrap())
        .collect();
    out.sort_by(|a, b| a.id.cmp(&b.id));
    out
}

/// The JSON summary; the exit code is 1 exactly when some case failed.
fn summary(out: &Output) -> serde_json::Value {
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!("{e}: {}", String::from_utf8_lossy(&out.stderr));
    });
    let failed = v["success_final"] != v["cases"];
    assert_eq!(out.status.code(), Some(i32::from(failed)), "{v}");
    v
}

/// `vlamotor test POOL --policy expert -o RUNS --horizon H EXTRA… --format json`, summarised.
fn test_expert(pool: &str, runs: &str, horizon: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "test",
        pool,
        "--policy",
        "expert",
        "-o",
        runs,
        "--horizon",
        horizon,
        "--format",
        "json",
    ];
    args.extend_from_slice(extra);
    summary(&vlamotor(&args))
}

#[test]
fn a_pool_is_tested_case_by_case_resumably_and_in_shards() {
    let dir = temp_dir("pool");
    let pool = cli_support::generate_pool(&dir.join("pool"), "all", 2, 5, "narrow");

    let runs = dir.join("runs");
    let runs_arg = runs.display().to_string();
    let first = test_expert(&pool, &runs_arg, "60", &[]);
    assert_eq!(first["cases"], 8);
    assert_eq!(first["resumed"], 0);
    let done = records(&runs);
    assert_eq!(done.len(), 8);
    for r in &done {
        assert_eq!(r.policy, "expert");
        assert_eq!(r.steps, 60);
        assert!(r.first_action.is_some());
        assert_eq!(r.failure.is_none(), r.success_final, "{r:?}");
        assert!(!r.predicates.is_empty());
        assert!(dir.join("pool").join(&r.scene).exists());
    }
    let successes = done.iter().filter(|r| r.success_final).count();
    assert_eq!(first["success_final"], successes);
    assert!(successes > 0, "the expert solves some cases");

    // Run again: every case is resumed from its record, nothing reruns.
    let again = test_expert(&pool, &runs_arg, "60", &[]);
    assert_eq!(again["resumed"], 8);
    assert_eq!(again["success_final"], first["success_final"]);

    // Another horizon is another test: nothing is resumed.
    let other = test_expert(&pool, &runs_arg, "5", &["--shard", "1/4"]);
    assert_eq!(other["resumed"], 0);
    assert_eq!(other["cases"], 2);
    let _ = test_expert(&pool, &runs_arg, "60", &[]);

    // Two shards cover the pool exactly once, with the same verdicts.
    let sharded = dir.join("sharded");
    let sharded_arg = sharded.display().to_string();
    let mut cases = 0;
    for shard in ["1/2", "2/2"] {
        let s = test_expert(&pool, &sharded_arg, "60", &["--shard", shard]);
        assert_eq!(s["resumed"], 0, "{shard}");
        cases += s["cases"].as_u64().unwrap();
    }
    assert_eq!(cases, 8);
    assert_eq!(records(&sharded), done, "deterministic, whatever the shard");

    // A shard with no cases is a usage error, not an empty success.
    let out = vlamotor(&[
        "test", &pool, "--policy", "expert", "-o", &runs_arg, "--shard", "9/9",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("has no cases"));

    // An index whose ids or files leave the folders, repeats an id, or disagrees with its
    // scenes is refused before anything runs.
    let index_path = dir.join("pool/index.json");
    let original = std::fs::read(&index_path).unwrap();
    let evil = dir.join("evil").display().to_string();
    for (field, value, needle) in [
        (
            "id",
            serde_json::json!("../escaped"),
            "not a plain file name",
        ),
        (
            "file",
            serde_json::json!("../outside.scene.json"),
            "not a plain file name",
        ),
        ("id", serde_json::json!("pick_up_00001"), "appears twice"),
        ("object", serde_json::json!("nothing"), "not the one"),
    ] {
        let mut index: serde_json::Value = serde_json::from_slice(&original).unwrap();
        index["cases"][0][field] = value;
        std::fs::write(&index_path, serde_json::to_vec(&index).unwrap()).unwrap();
        let out = vlamotor(&["test", &pool, "--policy", "expert", "-o", &evil]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{field}: {stderr}");
        assert!(stderr.contains(needle), "{field}: {stderr}");
    }
    assert!(!dir.join("escaped.run.json").exists());
    assert!(
        std::fs::read_dir(dir.join("evil")).map_or(true, |d| d.count() == 0),
        "nothing was run"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_arguments_are_usage_errors() {
    let dir = temp_dir("bad");
    let out_arg = dir.join("runs").display().to_string();
    let empty = dir.display().to_string();
    for (args, needle) in [
        (
            vec!["test", empty.as_str(), "--policy", "expert", "-o", &out_arg],
            "not a pool",
        ),
        (
            vec![
                "test",
                empty.as_str(),
                "--policy",
                "expert",
                "-o",
                &out_arg,
                "--shard",
                "3/2",
            ],
            "not a shard",
        ),
        (
            vec![
                "test",
                empty.as_str(),
                "--policy",
                "expert",
                "-o",
                &out_arg,
                "--shard",
                "0/2",
            ],
            "not a shard",
        ),
        (
            vec!["test", empty.as_str(), "--policy", "nobody", "-o", &out_arg],
            "nobody",
        ),
    ] {
        let out = vlamotor(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_learned_policy_is_trained_from_the_expert_and_records_latents() {
    let dir = temp_dir("learned");
    let pool = cli_support::generate_pool(&dir.join("pool"), "pick_up", 3, 11, "narrow");
    // Training: the expert's successful episodes on the pool, a few epochs.
    let weights = dir.join("w.json").display().to_string();
    let dataset = dir.join("ds").display().to_string();
    let trained = json_ok(&[
        "train-policy",
        &pool,
        "-o",
        &weights,
        "--epochs",
        "2",
        "--dataset",
        &dataset,
        "--format",
        "json",
    ]);
    assert!(
        trained["demonstrations"].as_u64().unwrap() >= 1,
        "{trained}"
    );
    assert!(trained["samples"].as_u64().unwrap() >= 80);
    assert!(trained["final_loss"].as_f64().unwrap().is_finite());

    // Testing with those weights, and with the embedded ones: every record has the 64-D
    // latent of the first observation and says which weights made it.
    for (name, extra) in [
        ("trained", vec!["--weights", weights.as_str()]),
        ("embedded", vec![]),
    ] {
        let runs = dir.join(name);
        let runs_arg = runs.display().to_string();
        let mut args = vec![
            "test",
            pool.as_str(),
            "--policy",
            "learned",
            "-o",
            &runs_arg,
            "--horizon",
            "10",
            "--format",
            "json",
        ];
        args.extend(extra);
        let s = summary(&vlamotor(&args));
        assert_eq!(s["cases"], 3, "{name}");
        for r in records(&runs) {
            assert_eq!(r.policy, "learned");
            assert_eq!(r.first_latent.as_ref().map(Vec::len), Some(64), "{name}");
            assert!(
                r.first_latent
                    .unwrap()
                    .iter()
                    .all(|v| v.is_finite() && v.abs() <= 1.0)
            );
            if name == "trained" {
                assert_eq!(r.policy_version, trained["version"].as_str().unwrap());
            }
        }
    }
    // Selection on the records, against the training set the policy was trained on: the
    // picks are record ids, as many as the budget, each once.
    let runs = dir.join("trained").display().to_string();
    let selection = json_ok(&[
        "select",
        &runs,
        "--train",
        &dataset,
        "--budget",
        "2",
        "--k-train",
        "5",
        "--k-redundancy",
        "1",
        "--format",
        "json",
    ]);
    let picked: Vec<&str> = selection["selected"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["id"].as_str().unwrap())
        .collect();
    assert_eq!(picked.len(), 2);
    assert_ne!(picked[0], picked[1]);
    let ids: Vec<String> = records(&dir.join("trained"))
        .into_iter()
        .map(|r| r.id)
        .collect();
    assert!(
        picked.iter().all(|p| ids.iter().any(|i| i == p)),
        "{picked:?}"
    );
    // Every strategy compared on the same records: rates and coverage are shares, the
    // deterministic strategies agree with themselves over repeats.
    let eval = json_ok(&[
        "select-eval",
        &runs,
        "--train",
        &dataset,
        "--budget",
        "2",
        "--repeats",
        "3",
        "--k-train",
        "5",
        "--k-redundancy",
        "1",
        "--format",
        "json",
    ]);
    assert_eq!(eval["pool"], 3);
    assert_eq!(eval["budget"], 2);
    let rows = eval["strategies"].as_array().unwrap();
    assert_eq!(rows.len(), 5);
    for row in rows {
        for metric in ["failure_rate", "coverage"] {
            let m = row[metric]["mean"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&m), "{row}");
        }
        assert!(row["coverage"]["mean"].as_f64().unwrap() > 0.0, "{row}");
        if row["strategy"] != "random" {
            assert_eq!(row["failure_rate"]["std"], 0.0, "{row}");
        }
    }
    let out = vlamotor(&[
        "select-eval",
        &runs,
        "--train",
        &dataset,
        "--budget",
        "2",
        "--strategies",
        "nope",
    ]);
    assert_eq!(out.status.code(), Some(2));

    // Records of other weights than the dataset's are refused: their latents are another
    // network's.
    let embedded = dir.join("embedded").display().to_string();
    let out = vlamotor(&["select", &embedded, "--train", &dataset, "--budget", "2"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("policy version"));
    // Two records of one case are refused.
    let copy = dir.join("trained").join("copy.run.json");
    let first = std::fs::read_dir(dir.join("trained"))
        .unwrap()
        .flatten()
        .find(|e| e.file_name().to_string_lossy().ends_with(".run.json"))
        .unwrap()
        .path();
    std::fs::copy(&first, &copy).unwrap();
    let out = vlamotor(&["select", &runs, "--train", &dataset, "--budget", "2"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("two records"));
    std::fs::remove_file(&copy).unwrap();
    // Records of two policies in one folder are refused: their latents are not comparable.
    let text = std::fs::read_to_string(&first).unwrap();
    let mut other: serde_json::Value = serde_json::from_str(&text).unwrap();
    other["policy_version"] = serde_json::json!("0123456789abcdef");
    other["id"] = serde_json::json!("zz_other");
    let mixed = dir.join("trained").join("zz_other.run.json");
    std::fs::write(&mixed, other.to_string()).unwrap();
    let out = vlamotor(&["select", &runs, "--train", &dataset, "--budget", "2"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("mixes the records"));
    std::fs::remove_file(&mixed).unwrap();

    // Records without latents (the expert's) cannot be selected from.
    let expert_runs = dir.join("expert").display().to_string();
    let s = test_expert(&pool, &expert_runs, "10", &[]);
    assert_eq!(s["cases"], 3);
    let out = vlamotor(&["select", &expert_runs, "--train", &dataset, "--budget", "2"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no latent"));

    // Weights that are not weights are a usage error.
    std::fs::write(dir.join("bad.json"), b"{\"format\": 1}").unwrap();
    let out = vlamotor(&[
        "test",
        &pool,
        "--policy",
        "learned",
        "--weights",
        &dir.join("bad.json").display().to_string(),
        "-o",
        &dir.join("x").display().to_string(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not policy weights"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_vision_policy_is_trained_tested_and_selected_against_its_training_set() {
    let dir = temp_dir("vision");
    let pool = cli_support::generate_pool(&dir.join("pool"), "pick_up", 2, 11, "narrow");
    let weights = dir.join("v.safetensors");
    let weights_arg = weights.display().to_string();
    let dataset = dir.join("ds").display().to_string();
    // A configuration file says only what differs from the standard architecture.
    let config = dir.join("kp.json");
    std::fs::write(&config, r#"{"crop": 0.5, "keypoint_weight": 1}"#).unwrap();
    let out = vlamotor(&[
        "train-policy",
        &pool,
        "--model",
        "vision",
        "--vision-config",
        &config.display().to_string(),
        "-o",
        &weights_arg,
        "--epochs",
        "1",
        "--validation",
        "0.5",
        "--demo-noise",
        "0.05",
        "--dataset",
        &dataset,
        "--dataset-stride",
        "3",
        "--format",
        "json",
    ]);
    // One epoch on one episode may end no better than the mean action: exit code 1 then.
    let trained = cli_support::json(&out);
    let worse = trained["worse_than_baseline"].as_bool().unwrap();
    assert_eq!(out.status.code(), Some(i32::from(worse)), "{trained}");
    assert_eq!(trained["model"], "vision", "{trained}");
    assert_eq!(trained["demonstrations"], 2, "{trained}");
    assert_eq!(trained["validation_episodes"], 1, "{trained}");
    assert!(trained["frames_per_second"].as_f64().unwrap() > 0.0);
    let error = trained["validation_localisation_error_m"].as_f64().unwrap();
    assert!(error.is_finite() && error > 0.0, "{trained}");
    let found = &trained["validation_localisation"];
    for key in [
        "object_first_frame_m",
        "keypoint_object_px",
        "keypoint_object_first_frame_px",
        "keypoint_hand_px",
    ] {
        let v = found[key].as_f64().unwrap_or(f64::NAN);
        assert!(v.is_finite() && v >= 0.0, "{key}: {trained}");
    }
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("v.json")).unwrap()).unwrap();
    assert_eq!(saved["crop"], 0.5, "{saved}");
    assert_eq!(saved["image_side"], 64, "{saved}");
    for file in [
        "v.json",
        "v.training.json",
        "ds/latents.npy",
        "ds/meta.json",
    ] {
        assert!(dir.join(file).exists(), "{file}");
    }
    // Every third frame of the trained episode.
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("ds/meta.json")).unwrap()).unwrap();
    let samples = meta["samples"].as_u64().unwrap();
    let train_samples = trained["samples"].as_u64().unwrap();
    assert!(
        samples > 0 && samples * 3 < train_samples + 3,
        "{meta} {trained}"
    );

    // Its records carry its version and its 64-D latent; selection takes its dataset.
    let runs = dir.join("trained").display().to_string();
    let test = |runs: &str, extra: &[&str]| {
        let mut args = vec![
            "test",
            pool.as_str(),
            "--policy",
            "learned-vision",
            "-o",
            runs,
            "--horizon",
            "6",
            "--format",
            "json",
        ];
        args.extend_from_slice(extra);
        summary(&vlamotor(&args))
    };
    assert_eq!(test(&runs, &["--weights", &weights_arg])["cases"], 2);
    for r in records(Path::new(&runs)) {
        assert_eq!(r.policy, "learned-vision");
        assert_eq!(r.policy_version, trained["version"].as_str().unwrap());
        assert_eq!(r.first_latent.as_ref().map(Vec::len), Some(64));
    }
    let select = |runs: &str, train: &str| {
        vlamotor(&[
            "select",
            runs,
            "--train",
            train,
            "--budget",
            "1",
            "--k-train",
            "2",
            "--format",
            "json",
        ])
    };
    assert_eq!(select(&runs, &dataset).status.code(), Some(0));
    // The embedded weights come with their training set: `--train builtin`.
    let embedded = dir.join("embedded").display().to_string();
    test(&embedded, &[]);
    let out = select(&embedded, "builtin");
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let eval = json_ok(&[
        "select-eval",
        &embedded,
        "--train",
        "builtin",
        "--budget",
        "1",
        "--repeats",
        "2",
        "--k-train",
        "2",
        "--format",
        "json",
    ]);
    assert_eq!(eval["pool"], 2, "{eval}");
    // Other weights' records are not the built-in set's.
    let out = select(&runs, "builtin");
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("built-in training set"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // What `--model vision` does not take.
    for (args, message) in [
        (vec!["--model", "vision", "-o", "w.json"], "safetensors"),
        (
            vec![
                "--model",
                "vision",
                "--init",
                "builtin",
                "-o",
                "w.safetensors",
            ],
            "does not take",
        ),
        (
            vec!["--demo-noise", "2", "-o", "w.safetensors"],
            "share of a step",
        ),
    ] {
        let w = dir.join("bad");
        let _ = std::fs::create_dir_all(&w);
        let mut all = vec!["train-policy", pool.as_str()];
        let rewritten: Vec<String> = args
            .iter()
            .map(|a| {
                if a.starts_with("w.") {
                    w.join(a).display().to_string()
                } else {
                    a.to_string()
                }
            })
            .collect();
        all.extend(rewritten.iter().map(String::as_str));
        let out = vlamotor(&all);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(message),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_runs_folder_belongs_to_one_pool_and_one_policy() {
    let dir = temp_dir("owner");
    let p = |n: &str| dir.join(n).display().to_string();
    for (name, seed) in [("a", "3"), ("b", "4")] {
        json_ok(&[
            "generate",
            "--task",
            "pick_up",
            "--count",
            "1",
            "--seed",
            seed,
            "-o",
            &p(name),
            "--format",
            "json",
        ]);
    }
    let runs = p("runs");
    let test = |pool: &str, policy: &str, extra: &[&str]| {
        let mut args = vec![
            "test",
            pool,
            "--policy",
            policy,
            "-o",
            &runs,
            "--horizon",
            "3",
            "--format",
            "json",
        ];
        args.extend_from_slice(extra);
        vlamotor(&args)
    };
    assert!(matches!(
        test(&p("a"), "expert", &[]).status.code(),
        Some(0 | 1)
    ));
    // The same pool and policy resume; another policy or pool is refused, and nothing is
    // written.
    assert!(matches!(
        test(&p("a"), "expert", &[]).status.code(),
        Some(0 | 1)
    ));
    let before = records(Path::new(&runs));
    for (pool, policy) in [(p("a"), "learned"), (p("b"), "expert")] {
        let out = test(&pool, policy, &[]);
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(
            err.contains("holds the records of") && err.contains("--force"),
            "{err}"
        );
        assert_eq!(records(Path::new(&runs)), before);
    }
    let out = test(&p("a"), "learned", &["--force"]);
    assert!(matches!(out.status.code(), Some(0 | 1)));
    assert!(
        records(Path::new(&runs))
            .iter()
            .all(|r| r.policy == "learned")
    );
}

/// The files of a runs folder, by name, with their bytes.
fn folder_bytes(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect()
}

#[test]
fn parallel_workers_write_the_same_records_as_one() {
    let dir = temp_dir("jobs");
    let pool = dir.join("pool").display().to_string();
    let out = vlamotor(&[
        "generate", "--task", "all", "--count", "2", "--seed", "21", "-o", &pool,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut folders = Vec::new();
    for jobs in ["1", "2", "3"] {
        let runs = dir.join(format!("runs-{jobs}")).display().to_string();
        let v = test_expert(&pool, &runs, "25", &["--jobs", jobs]);
        assert_eq!(v["cases"], 8);
        folders.push(folder_bytes(Path::new(&runs)));
    }
    assert_eq!(
        folders[0].len(),
        1 + 2 * 8,
        "campaign.json, then a record and trace per case"
    );
    assert!(
        folders[0] == folders[1],
        "--jobs 2 wrote other records than --jobs 1"
    );
    assert!(
        folders[0] == folders[2],
        "--jobs 3 wrote other records than --jobs 1"
    );
}

#[test]
fn shard_auto_reads_the_job_array_from_the_environment() {
    let dir = temp_dir("shard-auto");
    let pool = dir.join("pool").display().to_string();
    let out = vlamotor(&[
        "generate", "--task", "pick_up", "--count", "4", "--seed", "3", "-o", &pool,
    ]);
    assert!(out.status.success());
    let run = |env: &[(&str, &str)], extra: &[&str]| {
        let runs = dir.join("runs").display().to_string();
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_vlamotor"));
        cmd.args(["test", &pool, "--policy", "expert", "-o", &runs])
            .args(["--horizon", "2", "--shard", "auto", "--format", "json"])
            .args(extra)
            .env_remove("SLURM_ARRAY_TASK_ID")
            .env_remove("SLURM_ARRAY_TASK_COUNT")
            .env_remove("SLURM_ARRAY_TASK_MIN")
            .env_remove("JOB_COMPLETION_INDEX")
            .env("NO_COLOR", "1");
        for (k, v) in env {
            cmd.env(k, v);
        }
        cmd.output().unwrap()
    };
    let slurm = run(
        &[
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
        ],
        &[],
    );
    let v: serde_json::Value = serde_json::from_slice(&slurm.stdout).unwrap();
    assert_eq!(
        (v["shard"].clone(), v["cases"].clone()),
        ("2/2".into(), 2.into())
    );
    let k8s = run(&[("JOB_COMPLETION_INDEX", "3")], &["--shard-count", "4"]);
    let v: serde_json::Value = serde_json::from_slice(&k8s.stdout).unwrap();
    assert_eq!(
        (v["shard"].clone(), v["cases"].clone()),
        ("4/4".into(), 1.into())
    );
    let missing = run(&[("JOB_COMPLETION_INDEX", "0")], &[]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("completions"));
    let none = run(&[], &[]);
    assert_eq!(none.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&none.stderr).contains("SLURM_ARRAY_TASK_ID"));
}
