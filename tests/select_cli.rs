//! `vlamotor select` and `vlamotor bench select`, run as a user would, on npy
//! and safetensors files written by the test itself (no numpy needed).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;
use vlamotor::select::{npy, synth};

fn vlamotor(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vlamotor"))
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .expect("the binary runs")
}

fn write_npy<T: npy::Element>(dir: &Path, name: &str, shape: &[usize], data: &[T]) -> String {
    let path = dir.join(name);
    let file = std::fs::File::create(&path).unwrap();
    npy::write(std::io::BufWriter::new(file), shape, data).unwrap();
    path.display().to_string()
}

/// Training and candidate files: 60 × 16 latents, 30 candidates.
struct Files {
    dir: tempfile::TempDir,
    train: String,
    cand: String,
    actions: String,
    predictions: String,
    classes: String,
    predicted_classes: String,
}

fn files() -> Files {
    let dir = tempfile::tempdir().unwrap();
    let one = std::num::NonZeroUsize::MIN;
    let d = dir.path();
    let train = write_npy(d, "train.npy", &[60, 16], &synth::features(60, 16, 1, one));
    let cand = write_npy(d, "cand.npy", &[30, 16], &synth::features(30, 16, 2, one));
    let actions = write_npy(d, "actions.npy", &[60, 7], &synth::vectors(60, 7, 3));
    let predictions = write_npy(d, "pred.npy", &[30, 7], &synth::vectors(30, 7, 4));
    let classes: Vec<i32> = synth::classes(60, 3, 5).iter().map(|&c| c as i32).collect();
    let classes = write_npy(d, "classes.npy", &[60], &classes);
    let predicted: Vec<i32> = synth::classes(30, 3, 6).iter().map(|&c| c as i32).collect();
    let predicted_classes = write_npy(d, "pred_classes.npy", &[30], &predicted);
    Files {
        dir,
        train,
        cand,
        actions,
        predictions,
        classes,
        predicted_classes,
    }
}

impl Files {
    fn out(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    fn args<'a>(&'a self, extra: &[&'a str]) -> Vec<&'a str> {
        let mut v = vec![
            "select",
            "--train-features",
            &self.train,
            "--train-actions",
            &self.actions,
            "--candidates",
            &self.cand,
            "--predictions",
            &self.predictions,
        ];
        // The default K_T (100) exceeds these 60 training samples.
        if !extra.contains(&"--k-train") {
            v.extend_from_slice(&["--k-train", "8"]);
        }
        v.extend_from_slice(extra);
        v
    }
}

/// stderr with miette's line wrapping undone (words joined by single spaces,
/// continuation bars dropped), so messages can be matched whole.
fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr)
        .split_whitespace()
        .filter(|w| *w != "|")
        .collect::<Vec<_>>()
        .join(" ")
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn indices(doc: &Value) -> Vec<u64> {
    doc["selected"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["index"].as_u64().unwrap())
        .collect()
}

#[test]
fn selects_continuous_and_writes_json_atomically() {
    let f = files();
    let out = f.out("selected.json");
    let out_s = out.display().to_string();
    let o = vlamotor(&f.args(&["--budget", "10", "-o", &out_s]));
    assert!(o.status.success(), "{}", stderr(&o));
    let doc = json(&out);
    assert_eq!(doc["strategy"], "vlamotor");
    assert_eq!(doc["budget"], 10);
    assert_eq!(doc["pool"], 30);
    assert_eq!(doc["params"]["k_train"], 8);
    assert_eq!(doc["params"]["actions"], "continuous");
    assert_eq!(doc["params"]["refine_strength"], "auto");
    let selected = doc["selected"].as_array().unwrap();
    assert_eq!(selected.len(), 10);
    for s in selected {
        // With feature files, the id is the row index as a string.
        assert_eq!(
            s["id"].as_str().unwrap(),
            s["index"].as_u64().unwrap().to_string()
        );
        assert!(s["uncertainty"].is_number());
        assert!(s["redundancy"].is_number() || s["redundancy"].is_null());
    }
    for key in ["load", "check", "knn", "uncertainty", "strategy", "total"] {
        assert!(doc["timings_ms"][key].is_number(), "{key}");
    }
    // No temporary file is left behind.
    let names: Vec<String> = std::fs::read_dir(f.dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("selected 10 of 30 candidates"), "{stdout}");
}

#[test]
fn discrete_json_on_stdout_with_a_percentage_budget() {
    let f = files();
    let args = vec![
        "select",
        "--train-features",
        &f.train,
        "--train-actions",
        &f.classes,
        "--candidates",
        &f.cand,
        "--predictions",
        &f.predicted_classes,
        "--discrete",
        "--budget",
        "20%",
        "--format",
        "json",
        "--k-train",
        "8",
    ];
    let o = vlamotor(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(doc["budget"], 6);
    assert_eq!(doc["params"]["actions"], "discrete");
    assert_eq!(doc["params"]["budget"], "20%");
}

#[test]
fn same_inputs_same_selection_for_every_strategy() {
    let f = files();
    for strategy in ["vlamotor", "uncertainty", "datis", "diversity", "random"] {
        let a = f.out(&format!("{strategy}-a.json"));
        let b = f.out(&format!("{strategy}-b.json"));
        let (a_s, b_s) = (a.display().to_string(), b.display().to_string());
        let run = |out: &str, threads: &str| {
            let o = vlamotor(&f.args(&[
                "--budget",
                "7",
                "--strategy",
                strategy,
                "--seed",
                "3",
                "--threads",
                threads,
                "-o",
                out,
            ]));
            assert!(o.status.success(), "{strategy}: {}", stderr(&o));
        };
        run(&a_s, "1");
        run(&b_s, "2");
        let (da, db) = (json(&a), json(&b));
        assert_eq!(da["selected"], db["selected"], "{strategy}");
        let mut idx = indices(&da);
        assert_eq!(idx.len(), 7);
        idx.sort_unstable();
        idx.dedup();
        assert_eq!(idx.len(), 7, "{strategy}: duplicates");
        assert_eq!(da["strategy"], strategy);
    }
}

#[test]
fn half_precision_features_give_the_same_kind_of_answer() {
    let f = files();
    let one = std::num::NonZeroUsize::MIN;
    let d = f.dir.path();
    let train16 = write_npy(
        d,
        "train16.npy",
        &[60, 16],
        &synth::features_f16(60, 16, 1, one),
    );
    let cand16 = write_npy(
        d,
        "cand16.npy",
        &[30, 16],
        &synth::features_f16(30, 16, 2, one),
    );
    let args = vec![
        "select",
        "--train-features",
        &train16,
        "--train-actions",
        &f.actions,
        "--candidates",
        &cand16,
        "--predictions",
        &f.predictions,
        "--budget",
        "5",
        "--format",
        "json",
        "--strategy",
        "uncertainty",
        "--k-train",
        "8",
    ];
    let o = vlamotor(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(doc["selected"].as_array().unwrap().len(), 5);
}

#[test]
fn safetensors_inputs_with_tensor_roles() {
    use safetensors::tensor::TensorView;
    let f = files();
    let one = std::num::NonZeroUsize::MIN;
    let bytes = |v: &[f32]| -> Vec<u8> { v.iter().flat_map(|x| x.to_le_bytes()).collect() };
    let feats = bytes(&synth::features(60, 16, 1, one));
    let acts = bytes(&synth::vectors(60, 7, 3));
    let path = f.out("train.safetensors");
    let views = vec![
        (
            "latents",
            TensorView::new(safetensors::Dtype::F32, vec![60, 16], &feats).unwrap(),
        ),
        (
            "actions",
            TensorView::new(safetensors::Dtype::F32, vec![60, 7], &acts).unwrap(),
        ),
    ];
    safetensors::serialize_to_file(views, None, &path).unwrap();
    let p = path.display().to_string();
    let base = |extra: &[&str]| -> Output {
        let mut args = vec![
            "select",
            "--train-features",
            &p,
            "--train-actions",
            &p,
            "--candidates",
            &f.cand,
            "--predictions",
            &f.predictions,
            "--budget",
            "4",
            "--k-train",
            "8",
        ];
        args.extend_from_slice(extra);
        vlamotor(&args)
    };
    let o = base(&[]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("train.safetensors") && err.contains("actions, latents"),
        "{err}"
    );
    let o = base(&[
        "--tensor",
        "train-features=latents",
        "--tensor",
        "train-actions=actions",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Run with one input replaced and expect exit 2 with every `needle` on stderr.
fn expect_error(f: &Files, args: &[&str], needles: &[&str]) {
    let o = vlamotor(args);
    assert_eq!(
        o.status.code(),
        Some(2),
        "stdout: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    let err = stderr(&o);
    for n in needles {
        assert!(err.contains(n), "expected `{n}` in:\n{err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    let _ = f;
}

#[test]
fn bad_inputs_are_named_errors_with_exit_code_2() {
    let f = files();
    let d = f.dir.path();

    // Row counts that do not match.
    let short = write_npy(d, "short.npy", &[59, 7], &synth::vectors(59, 7, 3));
    let mut a = f.args(&["--budget", "3"]);
    a[4] = &short;
    expect_error(&f, &a, &["short.npy", "has 59", "60 rows"]);

    // Wrong feature dimension.
    let narrow = write_npy(
        d,
        "narrow.npy",
        &[30, 8],
        &synth::features(30, 8, 2, std::num::NonZeroUsize::MIN),
    );
    let mut a = f.args(&["--budget", "3"]);
    a[6] = &narrow;
    expect_error(&f, &a, &["narrow.npy", "feature dimension"]);

    // A truncated file.
    let bytes = std::fs::read(&f.train).unwrap();
    let cut = d.join("cut.npy");
    std::fs::write(&cut, &bytes[..bytes.len() - 10]).unwrap();
    let cut = cut.display().to_string();
    let mut a = f.args(&["--budget", "3"]);
    a[2] = &cut;
    expect_error(&f, &a, &["cut.npy", "truncated"]);

    // A header that declares far more than the file holds.
    let mut huge = npy::header_bytes("<f4", &[1 << 40, 4096]);
    huge.extend_from_slice(&[0; 64]);
    let huge_path = d.join("huge.npy");
    std::fs::write(&huge_path, &huge).unwrap();
    let huge_path = huge_path.display().to_string();
    let mut a = f.args(&["--budget", "3"]);
    a[2] = &huge_path;
    expect_error(&f, &a, &["huge.npy", "truncated"]);

    // NaN and all-zero rows are named by row.
    let mut data = synth::features(30, 16, 2, std::num::NonZeroUsize::MIN);
    data[4 * 16 + 3] = f32::NAN;
    let nan = write_npy(d, "nan.npy", &[30, 16], &data);
    let mut a = f.args(&["--budget", "3"]);
    a[6] = &nan;
    expect_error(&f, &a, &["nan.npy, row 4", "column 3"]);
    data[4 * 16 + 3] = 0.0;
    data[9 * 16..10 * 16].fill(0.0);
    let zero = write_npy(d, "zero.npy", &[30, 16], &data);
    let mut a = f.args(&["--budget", "3"]);
    a[6] = &zero;
    expect_error(&f, &a, &["zero.npy, row 9", "cosine"]);

    // Float classes with --discrete, integer actions without it.
    expect_error(
        &f,
        &f.args(&["--budget", "3", "--discrete"]),
        &["actions.npy", "one class per row"],
    );
    let float_classes = write_npy(d, "float_classes.npy", &[60], &[1.0f32; 60]);
    let mut a = f.args(&["--budget", "3", "--discrete"]);
    a[4] = &float_classes;
    expect_error(&f, &a, &["float_classes.npy", "integer class ids"]);
    let mut a = f.args(&["--budget", "3"]);
    a[4] = &f.classes;
    expect_error(&f, &a, &["classes.npy", "--discrete"]);

    // Budgets and parameters.
    expect_error(
        &f,
        &f.args(&["--budget", "31"]),
        &["budget 31", "pool of 30"],
    );
    expect_error(&f, &f.args(&["--budget", "3", "--tau", "0"]), &["--tau"]);
    expect_error(
        &f,
        &f.args(&["--budget", "3", "--k-train", "61"]),
        &["--k-train 61", "train.npy"],
    );
    let o = vlamotor(&f.args(&["--budget", "0.05"]));
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("5%"), "{}", stderr(&o));

    // A missing file and a file that is no array at all.
    let mut a = f.args(&["--budget", "3"]);
    a[2] = "/nonexistent/train.npy";
    expect_error(&f, &a, &["/nonexistent/train.npy"]);
    let junk = d.join("junk.npy");
    std::fs::write(&junk, b"this is not an array, it is a sentence").unwrap();
    let junk = junk.display().to_string();
    let mut a = f.args(&["--budget", "3"]);
    a[2] = &junk;
    expect_error(&f, &a, &["junk.npy", "not a valid"]);
}

#[test]
fn bench_select_reports_knn_and_the_rest() {
    let o = vlamotor(&[
        "bench",
        "select",
        "--n-train",
        "500",
        "--n-cand",
        "40",
        "--dim",
        "32",
        "--format",
        "json",
        "--k-train",
        "10",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(doc["n_train"], 500);
    assert_eq!(doc["budget"], 2);
    for key in ["knn", "check", "uncertainty", "strategy", "select_total"] {
        assert!(doc["timings_ms"][key].is_number(), "{key}");
    }
    let o = vlamotor(&[
        "bench",
        "select",
        "--n-train",
        "300",
        "--n-cand",
        "20",
        "--dim",
        "8",
        "--dtype",
        "f16",
        "--discrete",
        "4",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("knn"));
    // A size past what a benchmark allocates is refused up front, not aborted on.
    let o = vlamotor(&["bench", "select", "--n-train", "100000000", "--dim", "1000"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("GB of features"), "{}", stderr(&o));
}
