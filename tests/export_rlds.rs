//! RLDS export, checked from outside: synthetic episodes are written, read back by
//! vlamotor, and read by Python's `tfrecord` package (`tests/python/check_rlds.py`), which
//! verifies the checksums, decodes every feature as `features.json` declares it and checks the
//! metadata. CI installs the Python readers (`.ci/requirements.txt`) and sets
//! `VLAMOTOR_REQUIRE_PYTHON`, so there a missing reader fails the test instead of skipping it.

use std::path::Path;
use std::process::Command;

use vlamotor::export::dataset::{
    CameraSpec, DatasetEpisode, DatasetSpec, DatasetStep, KeyMap, Provenance,
};
use vlamotor::export::rlds::{RldsOptions, create, read};
use vlamotor::render::image::RgbImage;

fn spec() -> DatasetSpec {
    DatasetSpec {
        name: "vlamotor/rlds_check".into(),
        fps: 10.0,
        robot_type: "panda".into(),
        state_names: (0..8).map(|i| format!("q{i}")).collect(),
        environment_names: (0..6).map(|i| format!("obj{i}")).collect(),
        action_names: ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]
            .map(String::from)
            .to_vec(),
        cameras: vec![
            CameraSpec {
                name: "front".into(),
                width: 16,
                height: 12,
            },
            CameraSpec {
                name: "wrist".into(),
                width: 8,
                height: 8,
            },
        ],
        keys: KeyMap::lerobot(),
    }
}

fn episode(spec: &DatasetSpec, case: &str, task: &str, steps: usize, seed: f32) -> DatasetEpisode {
    DatasetEpisode {
        task: task.into(),
        provenance: Provenance {
            kind: if seed > 0.0 { "repaired" } else { "original" }.into(),
            case_id: case.into(),
            scene_digest: format!("digest-{case}"),
            policy: (seed <= 0.0).then(|| "expert".to_string()),
            planner: (seed > 0.0).then(|| "mock".to_string()),
            attempt: (seed > 0.0).then_some(1),
            origin: (seed > 0.0).then(|| "from-failure".to_string()),
        },
        steps: (0..steps)
            .map(|k| DatasetStep {
                state: (0..8).map(|i| seed + 0.125 * (k * 8 + i) as f32).collect(),
                environment_state: (0..6).map(|i| seed - i as f32).collect(),
                action: (0..7).map(|i| seed * 0.5 + (k + i) as f32 / 8.0).collect(),
                images: spec
                    .cameras
                    .iter()
                    .map(|c| {
                        RgbImage::filled(c.width, c.height, [k as u8 * 20, 90, seed as u8])
                            .to_png()
                            .unwrap()
                    })
                    .collect(),
            })
            .collect(),
    }
}

#[test]
fn rlds_export_reads_back_in_rust_and_python() {
    let dir = tempfile::tempdir().unwrap();
    let spec = spec();
    let episodes = [
        episode(&spec, "pick-1", "pick up the red cube", 4, 0.0),
        episode(&spec, "place-2", "put the cube on the plate", 3, 2.0),
        episode(&spec, "pick-3", "pick up the red cube", 5, 3.0),
    ];
    // Shards exactly as large as the first two episodes: they share one, the third begins
    // the next.
    let limit = {
        let probe = tempfile::tempdir().unwrap();
        let mut sink = create(probe.path(), &spec, &RldsOptions::default()).unwrap();
        sink.push(&episodes[0]).unwrap();
        sink.push(&episodes[1]).unwrap();
        sink.finish().unwrap();
        let shard = probe
            .path()
            .join("rlds_check-train.tfrecord-00000-of-00001");
        std::fs::metadata(shard).unwrap().len()
    };
    let mut sink = create(
        dir.path(),
        &spec,
        &RldsOptions {
            shard_size_limit: limit,
        },
    )
    .unwrap();
    for e in &episodes {
        sink.push(e).unwrap();
    }
    let summary = sink.finish().unwrap();
    assert_eq!(
        (summary.episodes, summary.frames, summary.tasks),
        (3, 12, 2)
    );
    assert_eq!(summary.files, 2);

    let mut back = Vec::new();
    let read_spec = read(dir.path(), |e| {
        back.push(e);
        Ok(())
    })
    .unwrap();
    assert_eq!(read_spec, spec);
    assert_eq!(back, episodes);

    let Some(summary_py) = python_check(dir.path()) else {
        return;
    };
    if summary_py["tfds"] != true {
        eprintln!("tensorflow_datasets is not installed: TFDS's own loading was not checked");
    }
    assert_eq!(summary_py["name"], "rlds_check");
    assert_eq!(summary_py["shards"], 2);
    assert_eq!(summary_py["shard_lengths"], serde_json::json!([2, 1]));
    assert_eq!(
        summary_py["image_keys"],
        serde_json::json!(["steps/observation/image", "steps/observation/wrist_image"])
    );
    assert_eq!(
        summary_py["mask"],
        serde_json::json!([true, true, true, true, true, true, false])
    );
    assert_eq!(summary_py["num_transitions"], 12);
    let py = summary_py["episodes"].as_array().unwrap();
    assert_eq!(py.len(), episodes.len());
    for (p, e) in py.iter().zip(&episodes) {
        assert_eq!(p["steps"], e.steps.len());
        assert_eq!(p["task"], e.task.as_str());
        assert_eq!(p["case_id"], e.provenance.case_id.as_str());
        assert_eq!(p["file_path"], e.provenance.case_id.as_str());
        assert_eq!(p["kind"], e.provenance.kind.as_str());
        let floats = |v: &serde_json::Value| -> Vec<f32> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap() as f32)
                .collect()
        };
        assert_eq!(floats(&p["first_action"]), e.steps[0].action);
        assert_eq!(floats(&p["last_state"]), e.steps[e.steps.len() - 1].state);
    }
}

/// Run the Python check; `None` when Python or its modules are missing and not required.
fn python_check(dir: &Path) -> Option<serde_json::Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_rlds.py");
    let required = std::env::var_os("VLAMOTOR_REQUIRE_PYTHON").is_some();
    let out = match Command::new("python3").arg(&script).arg(dir).output() {
        Ok(out) => out,
        Err(e) => {
            assert!(!required, "python3 is required here: {e}");
            eprintln!("skipping the Python RLDS check: no python3 ({e})");
            return None;
        }
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    match out.status.code() {
        Some(0) => Some(serde_json::from_slice(&out.stdout).unwrap()),
        Some(3) => {
            assert!(
                !required,
                "the Python RLDS readers are required here: {stderr}"
            );
            eprintln!("skipping the Python RLDS check: {stderr}");
            None
        }
        _ => panic!("the Python RLDS check failed ({}):\n{stderr}", out.status),
    }
}
