//! Writing: episodes stream into shards; `finish` names the shards and writes the metadata.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use prost::Message as _;
use serde_json::{Value, json};

use super::proto::{Example, Feature, Features, frame};
use super::{FeaturePaths, RldsOptions, SPEC_FILE, SPLIT, VERSION, feature_paths, tfds_name};
use crate::export::dataset::{
    DatasetEpisode, DatasetSpec, DatasetSummary, EpisodeSink, ExportError, FeatureStats,
    StatsAccumulator,
};
use crate::fsio::{FileError, write_atomic};

/// Writes an RLDS dataset into an empty folder, one episode at a time (see the
/// [module documentation](super) for the layout).
#[derive(Debug)]
pub struct RldsWriter {
    dir: PathBuf,
    spec: DatasetSpec,
    name: String,
    paths: FeaturePaths,
    limit: u64,
    /// The shard being written, if any.
    shard: Option<OpenShard>,
    /// Closed shards under their temporary names, and their episode counts.
    closed: Vec<(PathBuf, u64)>,
    episodes: u64,
    total_bytes: u64,
    frames: usize,
    tasks: BTreeSet<String>,
    actions: StatsAccumulator,
    states: StatsAccumulator,
}

/// A shard being written, under a temporary name until `finish` knows how many there are.
#[derive(Debug)]
struct OpenShard {
    out: BufWriter<File>,
    path: PathBuf,
    bytes: u64,
    episodes: u64,
}

/// [`RldsWriter::new`], boxed as the sink every export format is driven through.
pub fn create(
    dir: &Path,
    spec: &DatasetSpec,
    options: &RldsOptions,
) -> Result<Box<dyn EpisodeSink>, ExportError> {
    Ok(Box::new(RldsWriter::new(dir, spec, options)?))
}

fn io(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> ExportError {
    let path = path.to_path_buf();
    move |source| {
        ExportError::File(FileError::Io {
            action,
            path,
            source,
        })
    }
}

impl RldsWriter {
    /// A writer into `dir` (an existing, empty folder, e.g. a
    /// [`StagedDir`](crate::export::dataset::StagedDir)'s) of episodes of `spec`. Fails when
    /// the spec's keys cannot be RLDS feature names ([`feature_paths`]).
    pub fn new(
        dir: &Path,
        spec: &DatasetSpec,
        options: &RldsOptions,
    ) -> Result<RldsWriter, ExportError> {
        let paths = feature_paths(spec)?;
        if !dir.is_dir() {
            return Err(io("write the RLDS dataset into", dir)(std::io::Error::new(
                std::io::ErrorKind::NotFound,
                "not a folder",
            )));
        }
        Ok(RldsWriter {
            dir: dir.to_path_buf(),
            spec: spec.clone(),
            name: tfds_name(spec),
            paths,
            limit: options.shard_size_limit.max(1),
            shard: None,
            closed: Vec::new(),
            episodes: 0,
            total_bytes: 0,
            frames: 0,
            tasks: BTreeSet::new(),
            actions: StatsAccumulator::new(spec.action_names.len()),
            states: StatsAccumulator::new(spec.state_names.len()),
        })
    }

    /// The episode as one `tf.train.Example`.
    fn example(&self, episode: &DatasetEpisode) -> Example {
        let steps = &episode.steps;
        let n = steps.len();
        let last = |k: usize| i64::from(k + 1 == n);
        let mut f = BTreeMap::new();
        let mut put = |name: &str, feature: Feature| {
            f.insert(name.to_string(), feature);
        };
        put(
            "steps/is_first",
            Feature::ints((0..n).map(|k| i64::from(k == 0)).collect()),
        );
        put("steps/is_last", Feature::ints((0..n).map(last).collect()));
        // Every exported episode ends in success: its last step is terminal and rewarded.
        put(
            "steps/is_terminal",
            Feature::ints((0..n).map(last).collect()),
        );
        put(
            "steps/reward",
            Feature::floats((0..n).map(|k| last(k) as f32).collect()),
        );
        put("steps/discount", Feature::floats(vec![1.0; n]));
        put(
            "steps/language_instruction",
            Feature::bytes(vec![episode.task.as_bytes().to_vec(); n]),
        );
        let floats = |part: fn(&crate::export::dataset::DatasetStep) -> &Vec<f32>| {
            Feature::floats(steps.iter().flat_map(|s| part(s).iter().copied()).collect())
        };
        put(&self.paths.action, floats(|s| &s.action));
        put(&self.paths.state, floats(|s| &s.state));
        put(
            &self.paths.environment_state,
            floats(|s| &s.environment_state),
        );
        for (c, path) in self.paths.cameras.iter().enumerate() {
            let images = steps
                .iter()
                .map(|s| s.images.get(c).cloned().unwrap_or_default())
                .collect();
            put(path, Feature::bytes(images));
        }
        let p = &episode.provenance;
        let text = |s: &str| Feature::bytes(vec![s.as_bytes().to_vec()]);
        let optional = |s: &Option<String>| text(s.as_deref().unwrap_or_default());
        put("episode_metadata/file_path", text(&p.case_id));
        put("episode_metadata/kind", text(&p.kind));
        put("episode_metadata/case_id", text(&p.case_id));
        put("episode_metadata/scene_digest", text(&p.scene_digest));
        put("episode_metadata/policy", optional(&p.policy));
        put("episode_metadata/planner", optional(&p.planner));
        put("episode_metadata/origin", optional(&p.origin));
        put(
            "episode_metadata/attempt",
            Feature::ints(vec![i64::from(p.attempt.unwrap_or(0))]),
        );
        Example {
            features: Some(Features { feature: f }),
        }
    }

    /// Every image must be an 8-bit RGB PNG of its camera's size: `features.json` declares
    /// that shape, and a trainer finding another fails far from the export that caused it.
    fn check_images(&self, episode: &DatasetEpisode) -> Result<(), ExportError> {
        for (k, step) in episode.steps.iter().enumerate() {
            for (camera, png) in self.spec.cameras.iter().zip(&step.images) {
                let problem = match png_header(png) {
                    None => Some("is not a PNG".to_string()),
                    Some((w, h, 8, 2)) if (w, h) == (camera.width, camera.height) => None,
                    Some((w, h, 8, 2)) => Some(format!(
                        "is {w}x{h}, the camera {}x{}",
                        camera.width, camera.height
                    )),
                    Some(_) => Some("is not an 8-bit RGB PNG".to_string()),
                };
                if let Some(problem) = problem {
                    return Err(ExportError::BadEpisode {
                        episode: episode.provenance.case_id.clone(),
                        problem: format!("step {k}: the `{}` image {problem}", camera.name),
                    });
                }
            }
        }
        Ok(())
    }

    fn close_shard(&mut self) -> Result<(), ExportError> {
        if let Some(shard) = self.shard.take() {
            let file = shard
                .out
                .into_inner()
                .map_err(|e| io("write", &shard.path)(e.into_error()))?;
            file.sync_all().map_err(io("sync", &shard.path))?;
            self.closed.push((shard.path, shard.episodes));
        }
        Ok(())
    }

    fn shard_lengths(&self) -> Vec<u64> {
        self.closed.iter().map(|(_, n)| *n).collect()
    }
    fn write_metadata(&self) -> Result<(), ExportError> {
        let json_file = |file: &str, value: &Value| -> Result<(), ExportError> {
            let mut text =
                serde_json::to_string_pretty(value).map_err(|e| ExportError::Encode {
                    what: file.to_string(),
                    message: e.to_string(),
                })?;
            text.push('\n');
            Ok(write_atomic(&self.dir.join(file), text.as_bytes())?)
        };
        json_file("dataset_info.json", &self.dataset_info())?;
        json_file("features.json", &self.features())?;
        json_file("dataset_statistics.json", &self.statistics())?;
        let spec = serde_json::to_value(&self.spec).map_err(|e| ExportError::Encode {
            what: SPEC_FILE.into(),
            message: e.to_string(),
        })?;
        json_file(SPEC_FILE, &spec)
    }

    /// TFDS's `DatasetInfo` proto in its JSON form (int64 fields are strings there).
    fn dataset_info(&self) -> Value {
        json!({
            "citation": "",
            "description": format!(
                "Successful robot episodes ({} of them) exported by vlamotor: policies' \
                 originals and repairs of their failures, found and verified in simulation.",
                self.episodes
            ),
            "fileFormat": "tfrecord",
            "moduleName": "vlamotor.export.rlds",
            "name": self.name,
            "releaseNotes": { VERSION: format!("Exported by vlamotor {}.", env!("CARGO_PKG_VERSION")) },
            "splits": [{
                "filepathTemplate": "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}",
                "name": SPLIT,
                "numBytes": self.total_bytes.to_string(),
                "shardLengths": self.shard_lengths().iter().map(u64::to_string).collect::<Vec<_>>(),
            }],
            "version": VERSION,
        })
    }

    /// TFDS's `FeaturesDict.to_json`: the feature tree `tfds.builder_from_directory` decodes
    /// the Examples with.
    fn features(&self) -> Value {
        const PY: &str = "tensorflow_datasets.core.features.";
        let dict = |features: serde_json::Map<String, Value>| {
            json!({
                "pythonClassName": format!("{PY}features_dict.FeaturesDict"),
                "featuresDict": { "features": features },
            })
        };
        let tensor = |dim: usize, description: String| {
            json!({
                "pythonClassName": format!("{PY}tensor_feature.Tensor"),
                "tensor": { "shape": { "dimensions": [dim.to_string()] }, "dtype": "float32", "encoding": "none" },
                "description": description,
            })
        };
        let scalar = |dtype: &str, description: &str| {
            json!({
                "pythonClassName": format!("{PY}scalar.Scalar"),
                "tensor": { "shape": {}, "dtype": dtype, "encoding": "none" },
                "description": description,
            })
        };
        let text = |description: &str| {
            json!({
                "pythonClassName": format!("{PY}text_feature.Text"),
                "text": {},
                "description": description,
            })
        };
        let leaf = |path: &str| path.rsplit('/').next().unwrap_or(path).to_string();
        let components = |names: &[String]| names.join(", ");

        let mut observation = serde_json::Map::new();
        for (camera, path) in self.spec.cameras.iter().zip(&self.paths.cameras) {
            observation.insert(
                leaf(path),
                json!({
                    "pythonClassName": format!("{PY}image_feature.Image"),
                    "image": {
                        "shape": { "dimensions": [camera.height.to_string(), camera.width.to_string(), "3"] },
                        "dtype": "uint8",
                        "encodingFormat": "png",
                    },
                    "description": format!("The `{}` camera, RGB.", camera.name),
                }),
            );
        }
        observation.insert(
            leaf(&self.paths.state),
            tensor(
                self.spec.state_names.len(),
                format!("Robot state: [{}].", components(&self.spec.state_names)),
            ),
        );
        observation.insert(
            leaf(&self.paths.environment_state),
            tensor(
                self.spec.environment_names.len(),
                format!(
                    "Objects as perceived: [{}].",
                    components(&self.spec.environment_names)
                ),
            ),
        );
        let mut step = serde_json::Map::new();
        step.insert("observation".into(), dict(observation));
        step.insert(
            leaf(&self.paths.action),
            tensor(
                self.spec.action_names.len(),
                format!("Robot action: [{}].", components(&self.spec.action_names)),
            ),
        );
        step.insert(
            "is_first".into(),
            scalar("bool", "True on first step of the episode."),
        );
        step.insert(
            "is_last".into(),
            scalar("bool", "True on last step of the episode."),
        );
        step.insert(
            "is_terminal".into(),
            scalar(
                "bool",
                "True on last step of the episode: it ends in success.",
            ),
        );
        step.insert(
            "reward".into(),
            scalar("float32", "1 on the final step (the task is done), else 0."),
        );
        step.insert("discount".into(), scalar("float32", "Always 1."));
        step.insert("language_instruction".into(), text("Language Instruction."));

        let mut metadata = serde_json::Map::new();
        for (name, description) in [
            ("file_path", "The test case the episode comes from."),
            ("kind", "`original` (a policy's own success) or `repaired`."),
            ("case_id", "The test case's id."),
            ("scene_digest", "Digest of the scene text."),
            (
                "policy",
                "The policy that acted (original episodes), else empty.",
            ),
            ("planner", "The planner that wrote the repair, else empty."),
            (
                "origin",
                "`from-failure` or `from-start` (repairs), else empty.",
            ),
        ] {
            metadata.insert(name.into(), text(description));
        }
        metadata.insert(
            "attempt".into(),
            scalar(
                "int64",
                "The repair attempt that succeeded, 1-based; 0 if none.",
            ),
        );

        let mut top = serde_json::Map::new();
        top.insert(
            "steps".into(),
            json!({
                "pythonClassName": format!("{PY}dataset_feature.Dataset"),
                "sequence": { "feature": dict(step), "length": "-1" },
            }),
        );
        top.insert("episode_metadata".into(), dict(metadata));
        dict(top)
    }

    /// OpenVLA's `dataset_statistics.json` (`get_dataset_statistics`, with the action mask
    /// `make_dataset_from_rlds` adds: every dimension normalized but the gripper, the last).
    fn statistics(&self) -> Value {
        let stats = |acc: &StatsAccumulator| {
            let s = acc.stats().unwrap_or_else(empty_stats);
            json!({
                "mean": s.mean, "std": s.std, "max": s.max, "min": s.min,
                "q01": s.q01, "q99": s.q99,
            })
        };
        let dim = self.spec.action_names.len();
        let mut action = stats(&self.actions);
        if let Value::Object(map) = &mut action {
            let mask: Vec<bool> = (0..dim).map(|i| i + 1 < dim).collect();
            map.insert("mask".into(), json!(mask));
        }
        json!({
            "action": action,
            "proprio": stats(&self.states),
            "num_transitions": self.frames,
            "num_trajectories": self.episodes,
        })
    }
}

/// Statistics of no values: empty lists (an export of no episodes).
fn empty_stats() -> FeatureStats {
    FeatureStats::default()
}

/// Width, height, bit depth and colour type from a PNG's signature and IHDR chunk.
fn png_header(png: &[u8]) -> Option<(u32, u32, u8, u8)> {
    const SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";
    if png.len() < 26 || !png.starts_with(SIGNATURE) || &png[12..16] != b"IHDR" {
        return None;
    }
    let be = |at: usize| u32::from_be_bytes([png[at], png[at + 1], png[at + 2], png[at + 3]]);
    Some((be(16), be(20), png[24], png[25]))
}

impl EpisodeSink for RldsWriter {
    fn push(&mut self, episode: &DatasetEpisode) -> Result<(), ExportError> {
        episode.validate(&self.spec)?;
        self.check_images(episode)?;
        let record = frame(&self.example(episode).encode_to_vec());
        let len = record.len() as u64;
        if self
            .shard
            .as_ref()
            .is_some_and(|shard| shard.bytes + len > self.limit)
        {
            self.close_shard()?;
        }
        let shard = match &mut self.shard {
            Some(shard) => shard,
            None => {
                let path = self.dir.join(format!(
                    "{}-{SPLIT}.tfrecord-{:05}.partial",
                    self.name,
                    self.closed.len()
                ));
                let file = File::create(&path).map_err(io("create", &path))?;
                self.shard.insert(OpenShard {
                    out: BufWriter::new(file),
                    path,
                    bytes: 0,
                    episodes: 0,
                })
            }
        };
        shard
            .out
            .write_all(&record)
            .map_err(io("write", &shard.path))?;
        shard.bytes += len;
        shard.episodes += 1;
        self.total_bytes += len;
        self.episodes += 1;
        self.frames += episode.steps.len();
        self.tasks.insert(episode.task.clone());
        for step in &episode.steps {
            self.actions.push(&step.action);
            self.states.push(&step.state);
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<DatasetSummary, ExportError> {
        self.close_shard()?;
        let count = self.closed.len();
        for (index, (partial, _)) in self.closed.iter().enumerate() {
            let final_path = self.dir.join(super::shard_name(&self.name, index, count));
            std::fs::rename(partial, &final_path).map_err(io("rename", partial))?;
        }
        self.write_metadata()?;
        if let Ok(dir) = File::open(&self.dir) {
            // Makes the renames durable; the caller's publish syncs the parent folder again,
            // so a failure here loses nothing.
            let _ = dir.sync_all();
        }
        Ok(DatasetSummary {
            episodes: self.episodes as usize,
            frames: self.frames,
            tasks: self.tasks.len(),
            files: count,
        })
    }
}
