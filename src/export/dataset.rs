//! The in-memory form every training-data format is written from and read back into: a
//! dataset is a [`DatasetSpec`] (names, rate, cameras, key names) and a stream of
//! [`DatasetEpisode`]s, each a task string, its provenance and its steps.
//!
//! Writers ([`EpisodeSink`]) take episodes one at a time, so an export of thousands of
//! rendered episodes never holds more than one in memory; readers hand them back one at a
//! time for merging and training. A dataset folder is built under a temporary name and
//! renamed into place only when complete ([`StagedDir`]): an interrupted export leaves no
//! folder that looks like a dataset.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::fsio::FileError;

/// Why a dataset could not be written or read.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum ExportError {
    /// A file could not be read or written.
    #[error(transparent)]
    #[diagnostic(transparent)]
    File(#[from] FileError),
    /// The output exists and `--force` was not given.
    #[error("`{path}` already exists")]
    #[diagnostic(
        code(export::exists),
        help("choose another output folder, or pass --force to replace it")
    )]
    Exists {
        /// The output.
        path: PathBuf,
    },
    /// An episode does not fit the dataset (dimensions, cameras, numbers).
    #[error("episode {episode}: {problem}")]
    #[diagnostic(code(export::episode))]
    BadEpisode {
        /// Which episode (its case id, or its index).
        episode: String,
        /// What is wrong.
        problem: String,
    },
    /// A dataset read back is not what its format says.
    #[error("`{path}` is not a valid {format} dataset: {problem}")]
    #[diagnostic(
        code(export::malformed),
        help("was it written by `vlamotor export`, and completely?")
    )]
    Malformed {
        /// The file or folder.
        path: PathBuf,
        /// `LeRobot v3.0`, `RLDS`, `JSONL`.
        format: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// Datasets to merge do not agree (keys, cameras, image size, rate, dimensions).
    #[error("cannot merge `{path}`: {problem}")]
    #[diagnostic(
        code(export::mismatch),
        help(
            "export with the same --keys, --cameras, --image-size and --fps as the dataset merged in"
        )
    )]
    Mismatch {
        /// The dataset that differs.
        path: PathBuf,
        /// How.
        problem: String,
    },
    /// The sources hold no successful episode.
    #[error("the sources hold no successful episode to export")]
    #[diagnostic(
        code(export::empty),
        help("export the folders of `vlamotor repair` (repaired cases) or `vlamotor demos`")
    )]
    NoEpisodes,
    /// An encoder (parquet, protobuf, PNG) failed.
    #[error("cannot encode {what}: {message}")]
    #[diagnostic(code(export::encode))]
    Encode {
        /// What was being encoded.
        what: String,
        /// The encoder's message.
        message: String,
    },
}

/// One camera of a dataset: its name in vlamotor (`front`: the scene camera, `wrist`: the
/// hand camera) and the size its frames are rendered at.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct CameraSpec {
    /// `front` or `wrist`.
    pub name: String,
    /// Pixels.
    pub width: u32,
    /// Pixels.
    pub height: u32,
}

/// The column (LeRobot), feature (RLDS) or field (JSONL) names a dataset uses for its parts,
/// so one dataset serves trainers that expect LeRobot's names and those (openpi's LIBERO
/// configs) that expect others.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct KeyMap {
    /// Proprioception, e.g. `observation.state` or `state`.
    pub state: String,
    /// The objects' poses as the built-in policy perceives them, e.g.
    /// `observation.environment_state`.
    pub environment_state: String,
    /// The 7-D action, e.g. `action` or `actions`.
    pub action: String,
    /// Camera name (`front`, `wrist`) → image key, e.g. `observation.images.front` or `image`.
    pub cameras: BTreeMap<String, String>,
}

impl KeyMap {
    /// LeRobot's conventional names.
    pub fn lerobot() -> KeyMap {
        KeyMap {
            state: "observation.state".into(),
            environment_state: "observation.environment_state".into(),
            action: "action".into(),
            cameras: [
                ("front".to_string(), "observation.images.front".to_string()),
                ("wrist".to_string(), "observation.images.wrist".to_string()),
            ]
            .into(),
        }
    }

    /// The names openpi's LIBERO training configs read.
    pub fn openpi() -> KeyMap {
        KeyMap {
            state: "state".into(),
            environment_state: "environment_state".into(),
            action: "actions".into(),
            cameras: [
                ("front".to_string(), "image".to_string()),
                ("wrist".to_string(), "wrist_image".to_string()),
            ]
            .into(),
        }
    }

    /// The image key of camera `name`.
    pub fn camera(&self, name: &str) -> Option<&str> {
        self.cameras.get(name).map(String::as_str)
    }

    /// Every key is non-empty and distinct, and the reserved LeRobot columns are not reused.
    pub fn validate(&self) -> Result<(), String> {
        let mut seen = std::collections::BTreeSet::new();
        let reserved = [
            "timestamp",
            "frame_index",
            "episode_index",
            "index",
            "task_index",
        ];
        for key in [&self.state, &self.environment_state, &self.action]
            .into_iter()
            .chain(self.cameras.values())
        {
            if key.trim().is_empty() {
                return Err("a key is empty".into());
            }
            if reserved.contains(&key.as_str()) {
                return Err(format!("`{key}` is a reserved column name"));
            }
            if !seen.insert(key.as_str()) {
                return Err(format!("`{key}` is used twice"));
            }
        }
        Ok(())
    }
}

/// What a dataset holds, the same for every episode in it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct DatasetSpec {
    /// The dataset's name (RLDS shard names, LeRobot's repo id).
    pub name: String,
    /// Frames per second.
    pub fps: f64,
    /// `panda`.
    pub robot_type: String,
    /// Names of the proprioception's components.
    pub state_names: Vec<String>,
    /// Names of the environment state's components.
    pub environment_names: Vec<String>,
    /// Names of the action's components.
    pub action_names: Vec<String>,
    /// The cameras, in the order of [`DatasetStep::images`].
    pub cameras: Vec<CameraSpec>,
    /// The key names.
    pub keys: KeyMap,
}

impl DatasetSpec {
    /// Why `other` (a dataset to merge in) cannot join a dataset of this spec, if it cannot.
    /// The name may differ.
    pub fn mismatch(&self, other: &DatasetSpec) -> Option<String> {
        if (self.fps - other.fps).abs() > 1e-9 {
            return Some(format!("{} fps, not {}", other.fps, self.fps));
        }
        if self.keys != other.keys {
            return Some("its key names differ".into());
        }
        if self.cameras != other.cameras {
            let show = |c: &[CameraSpec]| {
                c.iter()
                    .map(|c| format!("{} {}x{}", c.name, c.width, c.height))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            return Some(format!(
                "cameras [{}], not [{}]",
                show(&other.cameras),
                show(&self.cameras)
            ));
        }
        if self.state_names != other.state_names
            || self.environment_names != other.environment_names
            || self.action_names != other.action_names
        {
            return Some("its state, environment or action components differ".into());
        }
        None
    }
}

/// Where an episode came from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Provenance {
    /// `original` (a policy's or the expert's own successful episode) or `repaired`.
    pub kind: String,
    /// The test case's id.
    pub case_id: String,
    /// Digest of the scene text.
    pub scene_digest: String,
    /// The policy that acted (original episodes), e.g. `expert`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<String>,
    /// The planner that wrote the repair (repaired episodes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planner: Option<String>,
    /// The repair attempt that succeeded, 1-based (repaired episodes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attempt: Option<u32>,
    /// `from-failure` or `from-start` (repaired episodes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<String>,
}

/// One step: what was observed and what was done.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetStep {
    /// Proprioception (see [`DatasetSpec::state_names`]).
    pub state: Vec<f32>,
    /// The objects as perceived (see [`DatasetSpec::environment_names`]).
    pub environment_state: Vec<f32>,
    /// The action taken (see [`DatasetSpec::action_names`]).
    pub action: Vec<f32>,
    /// One PNG per camera of the spec, in its order.
    pub images: Vec<Vec<u8>>,
}

/// One episode of a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetEpisode {
    /// The instruction, e.g. "put the can on the plate".
    pub task: String,
    /// Where it came from.
    pub provenance: Provenance,
    /// The steps, in order (at least one).
    pub steps: Vec<DatasetStep>,
}

impl DatasetEpisode {
    /// Check the episode against `spec`: at least one step, the dimensions of every part,
    /// one image per camera, finite numbers.
    pub fn validate(&self, spec: &DatasetSpec) -> Result<(), ExportError> {
        let bad = |problem: String| ExportError::BadEpisode {
            episode: self.provenance.case_id.clone(),
            problem,
        };
        if self.steps.is_empty() {
            return Err(bad("it has no steps".into()));
        }
        if self.task.trim().is_empty() {
            return Err(bad("its task text is empty".into()));
        }
        for (k, step) in self.steps.iter().enumerate() {
            for (what, values, names) in [
                ("state", &step.state, &spec.state_names),
                (
                    "environment state",
                    &step.environment_state,
                    &spec.environment_names,
                ),
                ("action", &step.action, &spec.action_names),
            ] {
                if values.len() != names.len() {
                    return Err(bad(format!(
                        "step {k}: the {what} has {} components, the dataset {}",
                        values.len(),
                        names.len()
                    )));
                }
                if let Some(v) = values.iter().find(|v| !v.is_finite()) {
                    return Err(bad(format!("step {k}: the {what} holds {v}")));
                }
            }
            if step.images.len() != spec.cameras.len() {
                return Err(bad(format!(
                    "step {k}: {} images for {} cameras",
                    step.images.len(),
                    spec.cameras.len()
                )));
            }
        }
        Ok(())
    }
}

/// A dataset writer: episodes in, one at a time, then `finish` writes the metadata.
pub trait EpisodeSink {
    /// Append an episode (already validated against the spec the sink was made with).
    fn push(&mut self, episode: &DatasetEpisode) -> Result<(), ExportError>;
    /// Write what depends on every episode (statistics, indices, info) and close the files.
    fn finish(self: Box<Self>) -> Result<DatasetSummary, ExportError>;
}

/// What a finished dataset holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    /// Episodes.
    pub episodes: usize,
    /// Steps over all episodes.
    pub frames: usize,
    /// Distinct task strings.
    pub tasks: usize,
    /// Data files written (parquet files, TFRecord shards, JSONL files).
    pub files: usize,
}

/// Statistics of one feature, per component, as LeRobot's `stats.json` holds them.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
pub struct FeatureStats {
    /// Smallest value.
    pub min: Vec<f64>,
    /// Largest value.
    pub max: Vec<f64>,
    /// Mean.
    pub mean: Vec<f64>,
    /// Population standard deviation.
    pub std: Vec<f64>,
    /// Values seen (the same for every component).
    pub count: Vec<u64>,
    /// 1st percentile.
    pub q01: Vec<f64>,
    /// 10th percentile.
    pub q10: Vec<f64>,
    /// Median.
    pub q50: Vec<f64>,
    /// 90th percentile.
    pub q90: Vec<f64>,
    /// 99th percentile.
    pub q99: Vec<f64>,
}

/// Collects the values of a vector feature and computes its [`FeatureStats`] exactly (the
/// values are kept: a dataset's low-dimensional features are small).
#[derive(Debug, Clone, Default)]
pub struct StatsAccumulator {
    columns: Vec<Vec<f64>>,
}

impl StatsAccumulator {
    /// An accumulator for vectors of `dim` components.
    pub fn new(dim: usize) -> StatsAccumulator {
        StatsAccumulator {
            columns: vec![Vec::new(); dim],
        }
    }

    /// Add one vector (extra components are ignored, missing ones are not counted).
    pub fn push(&mut self, values: &[f32]) {
        for (column, &v) in self.columns.iter_mut().zip(values) {
            column.push(f64::from(v));
        }
    }

    /// The statistics so far (`None` before the first value).
    pub fn stats(&self) -> Option<FeatureStats> {
        if self.columns.first().is_none_or(Vec::is_empty) {
            return None;
        }
        let mut s = FeatureStats::default();
        for column in &self.columns {
            let mut sorted = column.clone();
            sorted.sort_by(f64::total_cmp);
            let n = sorted.len() as f64;
            let mean = sorted.iter().sum::<f64>() / n;
            let var = sorted.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
            s.min.push(sorted[0]);
            s.max.push(sorted[sorted.len() - 1]);
            s.mean.push(mean);
            s.std.push(var.sqrt());
            s.count.push(sorted.len() as u64);
            s.q01.push(quantile(&sorted, 0.01));
            s.q10.push(quantile(&sorted, 0.10));
            s.q50.push(quantile(&sorted, 0.50));
            s.q90.push(quantile(&sorted, 0.90));
            s.q99.push(quantile(&sorted, 0.99));
        }
        Some(s)
    }
}

/// The `q` quantile of sorted values by linear interpolation (numpy's default).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let pos = q.clamp(0.0, 1.0) * (n - 1) as f64;
            let lo = pos.floor() as usize;
            let hi = (lo + 1).min(n - 1);
            sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
        }
    }
}

/// A dataset folder under construction: everything is written into a hidden temporary
/// folder beside the output, which [`StagedDir::publish`] renames into place (replacing an
/// older dataset only when asked). Dropped unpublished — an error, a panic — the temporary
/// folder is removed; killed, it stays hidden and incomplete, never at the output's name.
#[derive(Debug)]
pub struct StagedDir {
    tmp: PathBuf,
    out: PathBuf,
    replace: bool,
    published: bool,
}

impl StagedDir {
    /// Start a dataset at `out`. An existing `out` is an error unless `replace`.
    pub fn new(out: &Path, replace: bool) -> Result<StagedDir, ExportError> {
        if out.exists() && !replace {
            return Err(ExportError::Exists {
                path: out.to_path_buf(),
            });
        }
        let parent = out
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let name = out
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "dataset".into());
        std::fs::create_dir_all(parent).map_err(|source| FileError::Io {
            action: "create the folder",
            path: parent.to_path_buf(),
            source,
        })?;
        remove_stale_partials(parent, &name);
        let tmp = parent.join(format!(".{name}.{}.partial", std::process::id()));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|source| FileError::Io {
                action: "remove the stale temporary folder",
                path: tmp.clone(),
                source,
            })?;
        }
        std::fs::create_dir(&tmp).map_err(|source| FileError::Io {
            action: "create the temporary folder",
            path: tmp.clone(),
            source,
        })?;
        Ok(StagedDir {
            tmp,
            out: out.to_path_buf(),
            replace,
            published: false,
        })
    }

    /// Where to write the dataset's files now.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Make the dataset visible at its output path.
    pub fn publish(mut self) -> Result<PathBuf, ExportError> {
        let io = |action, path: &Path, source| FileError::Io {
            action,
            path: path.to_path_buf(),
            source,
        };
        if self.out.exists() {
            if !self.replace {
                return Err(ExportError::Exists {
                    path: self.out.clone(),
                });
            }
            // Moved aside first, so the output is never missing and never mixed.
            let old = self.tmp.with_extension("old");
            std::fs::rename(&self.out, &old).map_err(|e| io("move aside", &self.out, e))?;
            std::fs::rename(&self.tmp, &self.out).map_err(|e| io("rename", &self.tmp, e))?;
            std::fs::remove_dir_all(&old).map_err(|e| io("remove", &old, e))?;
        } else {
            std::fs::rename(&self.tmp, &self.out).map_err(|e| io("rename", &self.tmp, e))?;
        }
        if let Some(parent) = self.out.parent().filter(|p| !p.as_os_str().is_empty())
            && let Ok(dir) = std::fs::File::open(parent)
        {
            let _ = dir.sync_all();
        }
        self.published = true;
        Ok(self.out.clone())
    }
}

/// Remove the temporary folders that killed exports to `parent/name` left behind (their
/// process is gone); a live export's folder is left alone.
fn remove_stale_partials(parent: &Path, name: &str) {
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    let prefix = format!(".{name}.");
    for entry in entries.flatten() {
        let file = entry.file_name();
        let file = file.to_string_lossy();
        let Some(pid) = file
            .strip_prefix(&prefix)
            .and_then(|rest| rest.strip_suffix(".partial"))
            .and_then(|pid| pid.parse::<u32>().ok())
        else {
            continue;
        };
        // Without /proc there is no cheap way to tell: leave it.
        let alive = pid == std::process::id()
            || !Path::new("/proc").is_dir()
            || Path::new(&format!("/proc/{pid}")).exists();
        if !alive {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.published {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_like_numpy() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 4.0);
        assert!((quantile(&v, 0.5) - 2.5).abs() < 1e-12);
        assert!((quantile(&v, 0.1) - 1.3).abs() < 1e-12);
    }

    #[test]
    fn stats_per_component() {
        let mut acc = StatsAccumulator::new(2);
        assert!(acc.stats().is_none());
        for i in 0..=100 {
            acc.push(&[i as f32, -(i as f32)]);
        }
        let s = acc.stats().unwrap();
        assert_eq!(s.count, vec![101, 101]);
        assert_eq!(s.min, vec![0.0, -100.0]);
        assert!((s.q01[0] - 1.0).abs() < 1e-9);
        assert!((s.q99[1] + 1.0).abs() < 1e-9);
        assert!((s.mean[0] - 50.0).abs() < 1e-9);
    }

    #[test]
    fn key_maps_validate() {
        KeyMap::lerobot().validate().unwrap();
        KeyMap::openpi().validate().unwrap();
        let mut k = KeyMap::lerobot();
        k.action = k.state.clone();
        assert!(k.validate().unwrap_err().contains("twice"));
        k.action = "index".into();
        assert!(k.validate().unwrap_err().contains("reserved"));
    }

    #[test]
    fn a_staged_dir_appears_only_when_published() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("ds");
        {
            let staged = StagedDir::new(&out, false).unwrap();
            std::fs::write(staged.path().join("a"), b"x").unwrap();
            assert!(!out.exists());
        }
        assert!(!out.exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let staged = StagedDir::new(&out, false).unwrap();
        std::fs::write(staged.path().join("a"), b"x").unwrap();
        staged.publish().unwrap();
        assert!(out.join("a").exists());
        assert!(matches!(
            StagedDir::new(&out, false),
            Err(ExportError::Exists { .. })
        ));
        let staged = StagedDir::new(&out, true).unwrap();
        std::fs::write(staged.path().join("b"), b"y").unwrap();
        staged.publish().unwrap();
        assert!(out.join("b").exists() && !out.join("a").exists());
    }
}
