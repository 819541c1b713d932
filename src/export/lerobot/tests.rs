use super::*;
use crate::export::dataset::{CameraSpec, DatasetEpisode, DatasetStep, KeyMap, Provenance};
use crate::render::image::RgbImage;

fn spec(env_dim: usize) -> DatasetSpec {
    DatasetSpec {
        name: "test".into(),
        fps: 20.0,
        robot_type: "panda".into(),
        state_names: vec!["a".into(), "b".into(), "c".into()],
        environment_names: (0..env_dim).map(|i| format!("e{i}")).collect(),
        action_names: vec!["x".into(), "y".into()],
        cameras: vec![
            CameraSpec {
                name: "front".into(),
                width: 8,
                height: 6,
            },
            CameraSpec {
                name: "wrist".into(),
                width: 4,
                height: 4,
            },
        ],
        keys: KeyMap::lerobot(),
    }
}

fn episode(spec: &DatasetSpec, n: usize, task: &str, seed: u8, repaired: bool) -> DatasetEpisode {
    let steps = (0..n)
        .map(|k| {
            let v = seed as f32 + k as f32 * 0.5;
            DatasetStep {
                state: vec![v, -v, 1.0],
                environment_state: (0..spec.environment_names.len())
                    .map(|i| v * i as f32)
                    .collect(),
                action: vec![0.25 * v, 2.0],
                images: spec
                    .cameras
                    .iter()
                    .map(|c| {
                        let shade = seed.wrapping_mul(40).wrapping_add(k as u8);
                        RgbImage::filled(c.width, c.height, [shade, 255 - shade, 7])
                            .to_png()
                            .unwrap()
                    })
                    .collect(),
            }
        })
        .collect();
    DatasetEpisode {
        task: task.into(),
        provenance: Provenance {
            kind: if repaired { "repaired" } else { "original" }.into(),
            case_id: format!("case-{seed}"),
            scene_digest: format!("digest-{seed}"),
            policy: (!repaired).then(|| "expert".into()),
            planner: repaired.then(|| "local".into()),
            attempt: repaired.then_some(2),
            origin: repaired.then(|| "from-failure".into()),
        },
        steps,
    }
}

fn episodes(spec: &DatasetSpec) -> Vec<DatasetEpisode> {
    vec![
        episode(spec, 3, "put the can on the plate", 1, false),
        episode(spec, 5, "open the drawer", 2, true),
        episode(spec, 1, "put the can on the plate", 3, true),
        episode(spec, 4, "open the drawer", 4, false),
    ]
}

fn write(
    dir: &Path,
    spec: &DatasetSpec,
    eps: &[DatasetEpisode],
    options: &LerobotOptions,
) -> DatasetSummary {
    let mut sink = create(dir, spec, options).unwrap();
    for e in eps {
        sink.push(e).unwrap();
    }
    sink.finish().unwrap()
}

fn read_all(dir: &Path) -> Result<(DatasetSpec, Vec<DatasetEpisode>), ExportError> {
    let mut out = Vec::new();
    let spec = read(dir, &mut |e| {
        out.push(e);
        Ok(())
    })?;
    Ok((spec, out))
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

use crate::export::dataset::DatasetSummary;

#[test]
fn episodes_read_back_as_written() {
    for env_dim in [0, 1, 4] {
        let dir = tempfile::tempdir().unwrap();
        let spec = spec(env_dim);
        let eps = episodes(&spec);
        let summary = write(dir.path(), &spec, &eps, &LerobotOptions::default());
        assert_eq!(
            summary,
            DatasetSummary {
                episodes: 4,
                frames: 13,
                tasks: 2,
                files: 1
            }
        );
        assert_eq!(read_spec(dir.path()).unwrap(), spec);
        let (back, got) = read_all(dir.path()).unwrap();
        assert_eq!(back, spec);
        assert_eq!(got, eps, "env dim {env_dim}");
    }
}

#[test]
fn the_metadata_is_lerobots() {
    let dir = tempfile::tempdir().unwrap();
    let spec = spec(2);
    write(
        dir.path(),
        &spec,
        &episodes(&spec),
        &LerobotOptions::default(),
    );
    let info = json(&dir.path().join("meta/info.json"));
    assert_eq!(info["codebase_version"], "v3.0");
    assert_eq!(info["fps"], 20);
    assert_eq!(info["total_episodes"], 4);
    assert_eq!(info["total_frames"], 13);
    assert_eq!(info["total_tasks"], 2);
    assert_eq!(info["splits"]["train"], "0:4");
    assert_eq!(info["data_files_size_in_mb"], 100);
    assert!(info["video_path"].is_null());
    let features = info["features"].as_object().unwrap();
    let keys: Vec<&str> = features.keys().map(String::as_str).collect();
    assert_eq!(
        keys,
        [
            "observation.state",
            "observation.environment_state",
            "action",
            "observation.images.front",
            "observation.images.wrist",
            "timestamp",
            "frame_index",
            "episode_index",
            "index",
            "task_index"
        ]
    );
    assert_eq!(
        features["observation.images.front"]["shape"],
        serde_json::json!([6, 8, 3])
    );
    assert_eq!(
        features["observation.state"]["names"],
        serde_json::json!(["a", "b", "c"])
    );
    assert!(features["index"]["names"].is_null());

    let stats = json(&dir.path().join("meta/stats.json"));
    for key in keys {
        for name in STAT_NAMES {
            assert!(stats[key][name].is_array(), "{key} {name}");
        }
    }
    assert_eq!(stats["index"]["max"], serde_json::json!([12.0]));
    assert_eq!(stats["index"]["count"], serde_json::json!([13]));
    assert_eq!(stats["action"]["max"][1], 2.0);
    let front = &stats["observation.images.front"];
    assert_eq!(
        front["count"],
        serde_json::json!([13]),
        "short episodes: every frame"
    );
    assert_eq!(front["mean"].as_array().unwrap().len(), 3);
    assert!((front["max"][2][0][0].as_f64().unwrap() - 7.0 / 255.0).abs() < 1e-12);
}

#[test]
fn files_roll_and_indices_run_on() {
    let dir = tempfile::tempdir().unwrap();
    let spec = spec(2);
    let eps = episodes(&spec);
    let options = LerobotOptions {
        file_size_limit: 1,
        chunks_size: 2,
    };
    let summary = write(dir.path(), &spec, &eps, &options);
    assert_eq!(summary.files, 4, "one episode a file");
    for (chunk, file) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
        assert!(chunk_path(dir.path(), "data", chunk, file).is_file());
    }
    let info = json(&dir.path().join("meta/info.json"));
    assert_eq!(info["chunks_size"], 2);
    assert_eq!(info["data_files_size_in_mb"], 1);
    let (_, got) = read_all(dir.path()).unwrap();
    assert_eq!(got, eps);

    // The data files' own index columns, file by file.
    let mut all = Vec::new();
    for (chunk, file) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
        let path = chunk_path(dir.path(), "data", chunk, file);
        let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(
            std::fs::File::open(path).unwrap(),
        )
        .unwrap()
        .build()
        .unwrap();
        for batch in reader {
            let batch = batch.unwrap();
            let index = batch.column_by_name("index").unwrap();
            let index = arrow_array::cast::AsArray::as_primitive::<arrow_array::types::Int64Type>(
                index.as_ref(),
            );
            all.extend(index.values().iter().copied());
        }
    }
    assert_eq!(all, (0..13).collect::<Vec<i64>>());

    // The episode metadata points at those files.
    let path = chunk_path(dir.path(), "meta/episodes", 0, 0);
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(
        std::fs::File::open(path).unwrap(),
    )
    .unwrap()
    .build()
    .unwrap();
    let mut pointers = Vec::new();
    for batch in reader {
        let batch = batch.unwrap();
        let col = |name: &str| {
            arrow_array::cast::AsArray::as_primitive::<arrow_array::types::Int64Type>(
                batch.column_by_name(name).unwrap().as_ref(),
            )
            .values()
            .to_vec()
        };
        let (c, f, from, to) = (
            col("data/chunk_index"),
            col("data/file_index"),
            col("dataset_from_index"),
            col("dataset_to_index"),
        );
        for i in 0..c.len() {
            pointers.push((c[i], f[i], from[i], to[i]));
        }
    }
    assert_eq!(
        pointers,
        [(0, 0, 0, 3), (0, 1, 3, 8), (1, 0, 8, 9), (1, 1, 9, 13)]
    );
}

#[test]
fn a_bad_episode_is_refused_and_the_writer_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let spec = spec(2);
    let mut sink = create(dir.path(), &spec, &LerobotOptions::default()).unwrap();
    let mut bad = episode(&spec, 2, "t", 1, false);
    bad.steps[1].images[0] = RgbImage::filled(3, 3, [0, 0, 0]).to_png().unwrap();
    let err = sink.push(&bad).unwrap_err();
    assert!(err.to_string().contains("3x3"), "{err}");
    bad.steps[1].images[0] = b"\x89PNG\r\n\x1a\n garbage".to_vec();
    assert!(matches!(
        sink.push(&bad),
        Err(ExportError::BadEpisode { .. })
    ));
    let good = episode(&spec, 2, "t", 1, false);
    sink.push(&good).unwrap();
    assert_eq!(sink.finish().unwrap().episodes, 1);
    let (_, got) = read_all(dir.path()).unwrap();
    assert_eq!(got, vec![good]);
}

fn expect_malformed(dir: &Path, what: &str) {
    match read_all(dir) {
        Err(ExportError::Malformed { problem, .. }) => {
            assert!(problem.contains(what), "{what:?} not in {problem:?}")
        }
        Err(other) => panic!("expected Malformed ({what}), got {other}"),
        Ok(_) => panic!("expected Malformed ({what}), it read"),
    }
}

#[test]
fn malformed_datasets_are_errors_not_panics() {
    let spec = spec(2);
    let eps = episodes(&spec);
    let options = LerobotOptions {
        file_size_limit: 1,
        chunks_size: 1000,
    };
    let fresh = || {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), &spec, &eps, &options);
        dir
    };

    let dir = fresh();
    std::fs::remove_file(dir.path().join(SPEC_FILE)).unwrap();
    expect_malformed(dir.path(), "vlamotor");

    let dir = fresh();
    std::fs::write(dir.path().join(SPEC_FILE), b"{\"name\": 3}").unwrap();
    expect_malformed(dir.path(), "invalid type");

    let dir = fresh();
    let info_path = dir.path().join("meta/info.json");
    let mut info = json(&info_path);
    info["total_frames"] = 14.into();
    std::fs::write(&info_path, info.to_string()).unwrap();
    expect_malformed(dir.path(), "14 frames");
    info["total_frames"] = 13.into();
    info["total_tasks"] = 1_000_000_000_000u64.into();
    std::fs::write(&info_path, info.to_string()).unwrap();
    expect_malformed(dir.path(), "tasks for 4 episodes");
    info["total_tasks"] = 2.into();
    info["features"]["action"]["shape"] = serde_json::json!([3]);
    std::fs::write(&info_path, info.to_string()).unwrap();
    expect_malformed(dir.path(), "feature `action`");

    let dir = fresh();
    std::fs::write(dir.path().join("meta/tasks.parquet"), b"PAR1 not really").unwrap();
    expect_malformed(dir.path(), "parquet");

    // A data file cut short, and two swapped: the rows no longer match the metadata.
    let dir = fresh();
    let second = chunk_path(dir.path(), "data", 0, 1);
    let bytes = std::fs::read(&second).unwrap();
    for cut in [0, 4, bytes.len() / 2, bytes.len() - 9, bytes.len() - 1] {
        std::fs::write(&second, &bytes[..cut]).unwrap();
        assert!(matches!(
            read_all(dir.path()),
            Err(ExportError::Malformed { .. })
        ));
    }
    let dir = fresh();
    let first = chunk_path(dir.path(), "data", 0, 0);
    let a = std::fs::read(&first).unwrap();
    std::fs::write(&first, &bytes).unwrap();
    std::fs::write(&second, &a).unwrap();
    expect_malformed(dir.path(), "episode_index");

    let dir = fresh();
    std::fs::remove_file(chunk_path(dir.path(), "meta/episodes", 0, 0)).unwrap();
    expect_malformed(dir.path(), "missing");

    // The whole file, bit-flipped a byte at a time, never panics.
    let dir = fresh();
    let path = chunk_path(dir.path(), "data", 0, 0);
    let original = std::fs::read(&path).unwrap();
    for i in (0..original.len()).step_by(7) {
        let mut b = original.clone();
        b[i] ^= 0x5a;
        std::fs::write(&path, &b).unwrap();
        let _ = read_all(dir.path());
    }
}

#[test]
fn a_visitor_error_stops_the_reading() {
    let dir = tempfile::tempdir().unwrap();
    let spec = spec(2);
    write(
        dir.path(),
        &spec,
        &episodes(&spec),
        &LerobotOptions::default(),
    );
    let mut seen = 0;
    let err = read(dir.path(), &mut |_| {
        seen += 1;
        Err(ExportError::Mismatch {
            path: "x".into(),
            problem: "stop".into(),
        })
    })
    .unwrap_err();
    assert!(matches!(err, ExportError::Mismatch { .. }));
    assert_eq!(seen, 1);
}

#[test]
fn an_empty_dataset_reads_back_empty() {
    let dir = tempfile::tempdir().unwrap();
    let spec = spec(2);
    let summary = write(dir.path(), &spec, &[], &LerobotOptions::default());
    assert_eq!((summary.episodes, summary.files), (0, 0));
    let (back, got) = read_all(dir.path()).unwrap();
    assert_eq!((back, got.len()), (spec, 0));
}

#[test]
fn a_spec_that_cannot_be_a_dataset_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut bad = spec(2);
    bad.cameras[1].name = "front".into();
    assert!(create(dir.path(), &bad, &LerobotOptions::default()).is_err());
    let mut bad = spec(2);
    bad.fps = 0.0;
    assert!(create(dir.path(), &bad, &LerobotOptions::default()).is_err());
    let mut bad = spec(2);
    bad.cameras[0].name = "side".into();
    let err = create(dir.path(), &bad, &LerobotOptions::default())
        .err()
        .unwrap();
    assert!(err.to_string().contains("`side` has no key"), "{err}");
}
