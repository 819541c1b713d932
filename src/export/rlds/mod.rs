//! RLDS datasets: TensorFlow Datasets' TFRecord layout, as OpenVLA, Octo and other
//! Open X-Embodiment trainers read it.
//!
//! A dataset folder holds:
//!
//! * `<name>-train.tfrecord-00000-of-0000N`: the shards, one `tf.train.Example` per episode
//!   with its steps flattened (the `steps/...` features hold one value, or one vector, per
//!   step), a new shard begun past [`RldsOptions::shard_size_limit`] bytes;
//! * `dataset_info.json` and `features.json`: what `tfds.builder_from_directory` reads (the
//!   split's shard lengths; the feature tree: a `steps` Dataset of images, tensors and
//!   scalars, and `episode_metadata`);
//! * `dataset_statistics.json`: action and proprioception statistics in OpenVLA's layout;
//! * `vlamotor.json`: the [`DatasetSpec`], so [`read`] rebuilds every episode exactly.
//!
//! For OpenVLA or `tfds.builder(name, data_dir=…)`, place the folder at
//! `<data_dir>/<name>/1.0.0/`.
//!
//! # Feature names
//!
//! The [`KeyMap`](crate::export::dataset::KeyMap) holds LeRobot-style dotted names; each
//! becomes an RLDS feature path by one rule ([`feature_paths`]), which the reader applies
//! again to find them:
//!
//! * state, environment state and camera keys live under `steps/observation/`, without a
//!   leading `observation.`;
//! * a LeRobot camera key `observation.images.<view>` becomes `<view>_image`, except the scene
//!   view `front`, which is the primary `image` — so LeRobot's default keys give
//!   `observation/image`, `observation/wrist_image` and `observation/state`, as OpenVLA's
//!   LIBERO and Bridge builders write them, and openpi's keys (`image`, `wrist_image`,
//!   `state`) give the same;
//! * the action key is a step feature of its own (`steps/action`);
//! * in what remains, any character other than an ASCII letter, digit or `_` becomes `_`.
//!
//! Every step also has `is_first`, `is_last`, `is_terminal` (true on the last step: every
//! exported episode ends in success), `reward` (1 on the last step, else 0), `discount` (1)
//! and `language_instruction` (the task). `episode_metadata` holds `file_path` (the case id)
//! and the provenance (`kind`, `case_id`, `scene_digest`, `policy`, `planner`, `origin` as
//! text, empty when absent; `attempt`, 0 when absent).

mod proto;
mod read;
mod write;

pub use read::{read, read_spec};
pub use write::{RldsWriter, create};

use crate::export::dataset::{DatasetSpec, ExportError};

/// The split every exported episode is in.
pub const SPLIT: &str = "train";
/// The TFDS version written in `dataset_info.json` (and the folder name TFDS expects).
pub const VERSION: &str = "1.0.0";
/// The file `read` rebuilds the [`DatasetSpec`] from.
pub const SPEC_FILE: &str = "vlamotor.json";

/// How an RLDS dataset is written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RldsOptions {
    /// A shard is closed and the next begun once an episode would take it past this many
    /// bytes (a shard always holds at least one episode, so one large episode may exceed it).
    pub shard_size_limit: u64,
}

impl Default for RldsOptions {
    /// 200 MB shards, about what TFDS writes.
    fn default() -> RldsOptions {
        RldsOptions {
            shard_size_limit: 200_000_000,
        }
    }
}

/// The RLDS feature paths of a dataset's parts (see the module documentation for the rule).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FeaturePaths {
    /// E.g. `steps/observation/state`.
    pub state: String,
    /// E.g. `steps/observation/environment_state`.
    pub environment_state: String,
    /// E.g. `steps/action`.
    pub action: String,
    /// One per camera of the spec, in its order, e.g. `steps/observation/image`.
    pub cameras: Vec<String>,
}

/// Step features every dataset has, so no key may become one of them.
const RESERVED_STEP_FEATURES: [&str; 7] = [
    "observation",
    "is_first",
    "is_last",
    "is_terminal",
    "reward",
    "discount",
    "language_instruction",
];

fn sanitize(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The name under `steps/observation/` of a state, environment-state or camera key.
fn observation_name(key: &str) -> String {
    let rest = key.strip_prefix("observation.").unwrap_or(key);
    match rest.strip_prefix("images.") {
        Some("front") => "image".into(),
        Some(view) => sanitize(&format!("{view}_image")),
        None => sanitize(rest),
    }
}

/// The RLDS feature paths of `spec`'s keys, or why its keys cannot be written as RLDS (two
/// keys that become the same feature, a key that becomes a reserved one, a camera without a
/// key).
pub fn feature_paths(spec: &DatasetSpec) -> Result<FeaturePaths, ExportError> {
    let bad = |message: String| ExportError::Encode {
        what: "the RLDS feature names".into(),
        message: format!("{message}; choose other --keys"),
    };
    spec.keys.validate().map_err(bad)?;
    let mut observed = vec![
        (spec.keys.state.as_str(), observation_name(&spec.keys.state)),
        (
            spec.keys.environment_state.as_str(),
            observation_name(&spec.keys.environment_state),
        ),
    ];
    for camera in &spec.cameras {
        let key = spec.keys.camera(&camera.name).ok_or_else(|| {
            bad(format!(
                "the key map names no image key for camera `{}`",
                camera.name
            ))
        })?;
        observed.push((key, observation_name(key)));
    }
    for (i, (key, name)) in observed.iter().enumerate() {
        if name.is_empty() {
            return Err(bad(format!(
                "key `{key}` leaves an empty RLDS feature name"
            )));
        }
        if let Some((other, _)) = observed[..i].iter().find(|(_, n)| n == name) {
            return Err(bad(format!(
                "keys `{other}` and `{key}` both become `steps/observation/{name}`"
            )));
        }
    }
    let action = sanitize(&spec.keys.action);
    if RESERVED_STEP_FEATURES.contains(&action.as_str()) {
        return Err(bad(format!(
            "action key `{}` becomes the reserved step feature `{action}`",
            spec.keys.action
        )));
    }
    let path = |name: &str| format!("steps/observation/{name}");
    Ok(FeaturePaths {
        state: path(&observed[0].1),
        environment_state: path(&observed[1].1),
        action: format!("steps/{action}"),
        cameras: observed[2..].iter().map(|(_, n)| path(n)).collect(),
    })
}

/// The TFDS dataset name, which also begins every shard's file name: the last `/` part of
/// the spec's name (a LeRobot repo id is `owner/name`), lower case, with characters other
/// than letters, digits and `_` made `_`.
pub fn tfds_name(spec: &DatasetSpec) -> String {
    let last = spec.name.rsplit('/').next().unwrap_or_default();
    let name = sanitize(&last.to_ascii_lowercase());
    if name.is_empty() {
        "dataset".into()
    } else {
        name
    }
}

/// The final file name of shard `index` of `count`.
fn shard_name(name: &str, index: usize, count: usize) -> String {
    format!("{name}-{SPLIT}.tfrecord-{index:05}-of-{count:05}")
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::export::dataset::{CameraSpec, DatasetEpisode, DatasetStep, KeyMap, Provenance};
    use crate::render::image::RgbImage;

    fn spec(keys: KeyMap) -> DatasetSpec {
        DatasetSpec {
            name: "vlamotor/Pick-Cube".into(),
            fps: 10.0,
            robot_type: "panda".into(),
            state_names: (0..8).map(|i| format!("s{i}")).collect(),
            environment_names: (0..3).map(|i| format!("e{i}")).collect(),
            action_names: (0..7).map(|i| format!("a{i}")).collect(),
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
            keys,
        }
    }

    #[test]
    fn lerobot_and_openpi_keys_give_openvla_names() {
        for keys in [KeyMap::lerobot(), KeyMap::openpi()] {
            let p = feature_paths(&spec(keys)).unwrap();
            assert_eq!(p.state, "steps/observation/state");
            assert_eq!(p.environment_state, "steps/observation/environment_state");
            assert_eq!(
                p.cameras,
                ["steps/observation/image", "steps/observation/wrist_image"]
            );
        }
        assert_eq!(
            feature_paths(&spec(KeyMap::lerobot())).unwrap().action,
            "steps/action"
        );
        assert_eq!(
            feature_paths(&spec(KeyMap::openpi())).unwrap().action,
            "steps/actions"
        );
        assert_eq!(tfds_name(&spec(KeyMap::lerobot())), "pick_cube");
    }

    #[test]
    fn keys_that_collide_are_refused() {
        let mut keys = KeyMap::lerobot();
        keys.cameras.insert("wrist".into(), "image".into());
        let e = feature_paths(&spec(keys)).unwrap_err().to_string();
        assert!(e.contains("both become `steps/observation/image`"), "{e}");
        let mut keys = KeyMap::lerobot();
        keys.action = "is_first".into();
        let e = feature_paths(&spec(keys)).unwrap_err().to_string();
        assert!(e.contains("reserved"), "{e}");
        let mut keys = KeyMap::lerobot();
        keys.cameras.remove("wrist");
        let e = feature_paths(&spec(keys)).unwrap_err().to_string();
        assert!(e.contains("camera `wrist`"), "{e}");
    }

    fn episode(
        spec: &DatasetSpec,
        case: &str,
        task: &str,
        steps: usize,
        seed: f32,
    ) -> DatasetEpisode {
        let png = |c: &CameraSpec, k: usize| {
            RgbImage::filled(c.width, c.height, [k as u8, 40, 200])
                .to_png()
                .unwrap()
        };
        DatasetEpisode {
            task: task.into(),
            provenance: Provenance {
                kind: "repaired".into(),
                case_id: case.into(),
                scene_digest: "abc123".into(),
                policy: None,
                planner: Some("mock".into()),
                attempt: Some(2),
                origin: Some("from-failure".into()),
            },
            steps: (0..steps)
                .map(|k| DatasetStep {
                    state: (0..8).map(|i| seed + k as f32 * 0.5 + i as f32).collect(),
                    environment_state: (0..3).map(|i| -seed - i as f32 * 0.25).collect(),
                    action: (0..7).map(|i| (k * 7 + i) as f32 / 10.0 - seed).collect(),
                    images: spec.cameras.iter().map(|c| png(c, k)).collect(),
                })
                .collect(),
        }
    }

    fn write(dir: &Path, spec: &DatasetSpec, episodes: &[DatasetEpisode], limit: u64) {
        let mut sink = create(
            dir,
            spec,
            &RldsOptions {
                shard_size_limit: limit,
            },
        )
        .unwrap();
        for e in episodes {
            sink.push(e).unwrap();
        }
        let summary = sink.finish().unwrap();
        assert_eq!(summary.episodes, episodes.len());
    }

    fn read_all(dir: &Path) -> Result<Vec<DatasetEpisode>, ExportError> {
        let mut out = Vec::new();
        read(dir, |e| {
            out.push(e);
            Ok(())
        })?;
        Ok(out)
    }

    fn shard_files(dir: &Path) -> Vec<std::path::PathBuf> {
        let mut files: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.to_string_lossy().contains(".tfrecord-"))
            .collect();
        files.sort();
        files
    }

    #[test]
    fn records_frame_and_unframe() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.tfrecord");
        let records: [&[u8]; 3] = [b"first", b"", b"the third record"];
        let bytes: Vec<u8> = records.iter().flat_map(|r| proto::frame(r)).collect();
        std::fs::write(&path, bytes).unwrap();
        let mut seen = Vec::new();
        read::read_records(&path, |offset, data| {
            seen.push((offset, data));
            Ok(())
        })
        .unwrap();
        assert_eq!(
            seen,
            [
                (0, b"first".to_vec()),
                (21, vec![]),
                (37, b"the third record".to_vec())
            ]
        );
    }

    #[test]
    fn episodes_round_trip_across_shards() {
        let dir = tempfile::tempdir().unwrap();
        let spec = spec(KeyMap::lerobot());
        let episodes = [
            episode(&spec, "case-a", "put the cube in the bowl", 3, 0.0),
            episode(&spec, "case-b", "stack the blocks", 1, 1.5),
            episode(&spec, "case-c", "put the cube in the bowl", 4, -2.0),
        ];
        // Small enough that every episode gets a shard of its own.
        write(dir.path(), &spec, &episodes, 100);
        let names: Vec<String> = shard_files(dir.path())
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            [
                "pick_cube-train.tfrecord-00000-of-00003",
                "pick_cube-train.tfrecord-00001-of-00003",
                "pick_cube-train.tfrecord-00002-of-00003"
            ]
        );
        assert_eq!(read_spec(dir.path()).unwrap(), spec);
        assert_eq!(read_all(dir.path()).unwrap(), episodes);

        let again = tempfile::tempdir().unwrap();
        let openpi = DatasetSpec {
            keys: KeyMap::openpi(),
            ..spec.clone()
        };
        write(again.path(), &openpi, &episodes, 1 << 30);
        assert_eq!(shard_files(again.path()).len(), 1);
        assert_eq!(read_all(again.path()).unwrap(), episodes);
    }

    #[test]
    fn a_flipped_byte_is_found_and_located() {
        let dir = tempfile::tempdir().unwrap();
        let spec = spec(KeyMap::lerobot());
        let episodes = [
            episode(&spec, "case-a", "lift", 2, 0.0),
            episode(&spec, "case-b", "lift", 2, 1.0),
        ];
        write(dir.path(), &spec, &episodes, 1 << 30);
        let shard = shard_files(dir.path()).remove(0);
        let clean = std::fs::read(&shard).unwrap();
        let first = u64::from_le_bytes(clean[..8].try_into().unwrap()) + 16;
        for (at, needle) in [
            (first + 40, "checksum of its data"),
            (first + 2, "checksum of its length"),
            (first + 9, "checksum of its length"),
        ] {
            let mut bytes = clean.clone();
            bytes[at as usize] ^= 0x10;
            std::fs::write(&shard, &bytes).unwrap();
            let e = read_all(dir.path()).unwrap_err();
            let text = e.to_string();
            assert!(matches!(e, ExportError::Malformed { .. }), "{text}");
            assert!(text.contains(&format!("record at byte {first}")), "{text}");
            assert!(text.contains(needle), "{text}");
            assert!(text.contains("-of-00001"), "{text}");
        }
    }

    #[test]
    fn a_truncated_shard_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let spec = spec(KeyMap::lerobot());
        write(
            dir.path(),
            &spec,
            &[episode(&spec, "a", "lift", 2, 0.0)],
            1 << 30,
        );
        let shard = shard_files(dir.path()).remove(0);
        let bytes = std::fs::read(&shard).unwrap();
        for keep in [bytes.len() - 1, 20, 5] {
            std::fs::write(&shard, &bytes[..keep]).unwrap();
            let e = read_all(dir.path()).unwrap_err().to_string();
            assert!(e.contains("truncated"), "{e}");
        }
        std::fs::write(&shard, b"").unwrap();
        let e = read_all(dir.path()).unwrap_err().to_string();
        assert!(e.contains("0 episodes, dataset_info.json says 1"), "{e}");
        std::fs::remove_file(&shard).unwrap();
        let e = read_all(dir.path()).unwrap_err().to_string();
        assert!(e.contains("missing"), "{e}");
    }

    #[test]
    fn an_oversized_length_is_refused_before_allocating() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.tfrecord");
        let length = (u64::MAX / 2).to_le_bytes();
        let mut bytes = length.to_vec();
        bytes.extend_from_slice(&proto::masked_crc(&length).to_le_bytes());
        std::fs::write(&path, bytes).unwrap();
        let e = read::read_records(&path, |_, _| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("over the 1 GiB limit"), "{e}");
    }

    #[test]
    fn images_must_match_their_camera() {
        let dir = tempfile::tempdir().unwrap();
        let spec = spec(KeyMap::lerobot());
        let mut sink = create(dir.path(), &spec, &RldsOptions::default()).unwrap();
        let mut bad = episode(&spec, "a", "lift", 2, 0.0);
        bad.steps[1].images[1] = RgbImage::filled(5, 4, [0, 0, 0]).to_png().unwrap();
        let e = sink.push(&bad).unwrap_err().to_string();
        assert!(
            e.contains("step 1: the `wrist` image is 5x4, the camera 4x4"),
            "{e}"
        );
        bad.steps[1].images[1] = b"not a png".to_vec();
        let e = sink.push(&bad).unwrap_err().to_string();
        assert!(e.contains("is not a PNG"), "{e}");
    }

    #[test]
    fn the_metadata_describes_the_shards() {
        let dir = tempfile::tempdir().unwrap();
        let spec = spec(KeyMap::lerobot());
        let episodes = [
            episode(&spec, "a", "lift", 2, 0.0),
            episode(&spec, "b", "lift", 3, 1.0),
        ];
        write(dir.path(), &spec, &episodes, 1 << 30);
        let json = |f: &str| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(dir.path().join(f)).unwrap()).unwrap()
        };
        let info = json("dataset_info.json");
        assert_eq!(info["name"], "pick_cube");
        assert_eq!(info["splits"][0]["shardLengths"], serde_json::json!(["2"]));
        let size = std::fs::metadata(&shard_files(dir.path())[0])
            .unwrap()
            .len();
        assert_eq!(info["splits"][0]["numBytes"], size.to_string());
        let stats = json("dataset_statistics.json");
        assert_eq!(stats["num_transitions"], 5);
        assert_eq!(stats["num_trajectories"], 2);
        assert_eq!(
            stats["action"]["mask"],
            serde_json::json!([true, true, true, true, true, true, false])
        );
        assert_eq!(stats["proprio"]["q99"].as_array().unwrap().len(), 8);
        let features = json("features.json");
        let step = &features["featuresDict"]["features"]["steps"]["sequence"]["feature"]["featuresDict"]
            ["features"];
        let image = &step["observation"]["featuresDict"]["features"]["image"]["image"];
        assert_eq!(
            image["shape"]["dimensions"],
            serde_json::json!(["6", "8", "3"])
        );
        assert_eq!(image["encodingFormat"], "png");
        assert_eq!(
            step["action"]["tensor"]["shape"]["dimensions"],
            serde_json::json!(["7"])
        );
    }

    #[test]
    fn corrupt_examples_are_errors_never_panics() {
        use prost::Message as _;
        let dir = tempfile::tempdir().unwrap();
        let spec = spec(KeyMap::lerobot());
        let original = episode(&spec, "a", "lift", 2, 0.0);
        write(dir.path(), &spec, std::slice::from_ref(&original), 1 << 30);
        let shard = shard_files(dir.path()).remove(0);
        let mut data = Vec::new();
        read::read_records(&shard, |_, d| {
            data = d;
            Ok(())
        })
        .unwrap();
        let paths = feature_paths(&spec).unwrap();
        let decode = |bytes: &[u8]| {
            proto::Example::decode(bytes)
                .map_err(|e| e.to_string())
                .and_then(|ex| read::episode(&spec, &paths, ex))
        };
        assert_eq!(decode(&data).unwrap(), original);
        let mut errors = 0;
        for at in 0..data.len() {
            for mask in [0x01, 0x80, 0xff] {
                let mut bytes = data.clone();
                bytes[at] ^= mask;
                errors += usize::from(decode(&bytes).is_err());
            }
            errors += usize::from(decode(&data[..at]).is_err());
        }
        assert!(errors > data.len(), "{errors} errors");
    }
}
