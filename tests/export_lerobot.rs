//! A LeRobot v3.0 dataset written by the library reads back in Rust and checks out in
//! Python (pyarrow, and pandas where installed): schema types, pandas task index, index
//! continuity, embedded PNGs, statistics, totals.

use std::path::Path;
use std::process::Command;

use serde_json::{Value, json};
use vlamotor::export::dataset::{
    CameraSpec, DatasetEpisode, DatasetSpec, DatasetStep, KeyMap, Provenance,
};
use vlamotor::export::lerobot::{self, LerobotOptions};
use vlamotor::render::image::RgbImage;

const TASKS: [&str; 2] = ["put the can on the plate", "open the drawer"];

fn spec() -> DatasetSpec {
    DatasetSpec {
        name: "vlamotor/test".into(),
        fps: 20.0,
        robot_type: "panda".into(),
        state_names: (0..9).map(|i| format!("q{i}")).collect(),
        environment_names: (0..7).map(|i| format!("can.{i}")).collect(),
        action_names: ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]
            .map(String::from)
            .to_vec(),
        cameras: vec![
            CameraSpec {
                name: "front".into(),
                width: 32,
                height: 24,
            },
            CameraSpec {
                name: "wrist".into(),
                width: 16,
                height: 16,
            },
        ],
        keys: KeyMap::lerobot(),
    }
}

fn episode(spec: &DatasetSpec, e: usize, len: usize) -> DatasetEpisode {
    let repaired = e % 2 == 1;
    let steps = (0..len)
        .map(|k| {
            let t = k as f32 / len as f32;
            let mut front = RgbImage::filled(32, 24, [(e * 50) as u8, 120, 200]);
            front.put(k as i64 % 32, 3, [255, 255, 255]);
            DatasetStep {
                state: (0..9).map(|i| t + i as f32).collect(),
                environment_state: (0..7).map(|i| e as f32 - i as f32 * t).collect(),
                action: (0..7).map(|i| (t * i as f32).sin()).collect(),
                images: vec![
                    front.to_png().unwrap(),
                    RgbImage::filled(16, 16, [10, (k * 9) as u8, 90])
                        .to_png()
                        .unwrap(),
                ],
            }
        })
        .collect::<Vec<_>>();
    assert_eq!(steps[0].images.len(), spec.cameras.len());
    DatasetEpisode {
        task: TASKS[e % 3 % 2].into(),
        provenance: Provenance {
            kind: if repaired { "repaired" } else { "original" }.into(),
            case_id: format!("case-{e}"),
            scene_digest: format!("{e:016x}"),
            policy: (!repaired).then(|| "expert".into()),
            planner: repaired.then(|| "local".into()),
            attempt: repaired.then_some(e as u32),
            origin: repaired.then(|| "from-failure".into()),
        },
        steps,
    }
}

/// Run the Python check; `None` when Python or pyarrow is missing (and not required).
fn python_check(dir: &Path) -> Option<Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_lerobot.py");
    let required = std::env::var_os("VLAMOTOR_REQUIRE_PYTHON").is_some();
    let out = match Command::new("python3").arg(&script).arg(dir).output() {
        Ok(out) => out,
        Err(e) => {
            assert!(!required, "python3 is required here: {e}");
            eprintln!("skipping the Python LeRobot check: no python3 ({e})");
            return None;
        }
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(3) {
        assert!(!required, "pyarrow is required here: {stderr}");
        eprintln!("skipping the Python LeRobot check: {stderr}");
        return None;
    }
    assert!(
        out.status.success(),
        "the Python LeRobot check failed:\n{stderr}"
    );
    Some(serde_json::from_slice(&out.stdout).unwrap())
}

#[test]
fn a_dataset_reads_back_and_checks_out_in_python() {
    let spec = spec();
    let episodes: Vec<_> = (0..5).map(|e| episode(&spec, e, 3 + 4 * e)).collect();
    for options in [
        LerobotOptions::default(),
        // Small enough that the episodes spread over files and chunk folders.
        LerobotOptions {
            file_size_limit: 4096,
            chunks_size: 2,
        },
    ] {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = lerobot::create(dir.path(), &spec, &options).unwrap();
        for e in &episodes {
            sink.push(e).unwrap();
        }
        let summary = sink.finish().unwrap();
        let frames: usize = episodes.iter().map(|e| e.steps.len()).sum();
        assert_eq!(
            (summary.episodes, summary.frames, summary.tasks),
            (5, frames, 2)
        );

        let mut back = Vec::new();
        let read_spec = lerobot::read(dir.path(), &mut |e| {
            back.push(e);
            Ok(())
        })
        .unwrap();
        assert_eq!(read_spec, spec);
        assert_eq!(back, episodes);
        assert_eq!(lerobot::read_spec(dir.path()).unwrap(), spec);

        let Some(report) = python_check(dir.path()) else {
            return;
        };
        let expected = json!({
            "episodes": 5,
            "frames": frames,
            "tasks": TASKS,
            "files": summary.files,
            "lengths": episodes.iter().map(|e| e.steps.len()).collect::<Vec<_>>(),
            "episode_tasks": episodes.iter().map(|e| e.task.as_str()).collect::<Vec<_>>(),
            "kinds": episodes.iter().map(|e| e.provenance.kind.as_str()).collect::<Vec<_>>(),
            "attempts": episodes.iter().map(|e| e.provenance.attempt).collect::<Vec<_>>(),
            "image_sizes": {
                "observation.images.front": [24, 32],
                "observation.images.wrist": [16, 16],
            },
            "pandas": report["pandas"],
        });
        assert_eq!(report, expected);
        if options.chunks_size == 2 {
            assert!(
                summary.files >= 3,
                "{} files: the limit did not roll",
                summary.files
            );
        }
    }
}
