//! LeRobot v3.0 datasets: the layout LeRobot's `LeRobotDataset` loads, with the frames
//! embedded as PNG in the data files (LeRobot's `image` features, no videos).
//!
//! ```text
//! data/chunk-000/file-000.parquet           frames: vectors, PNGs, index columns
//! meta/info.json                            features, totals, path templates
//! meta/stats.json                           per-feature statistics (normalisation)
//! meta/tasks.parquet                        task text → task_index (a pandas frame)
//! meta/episodes/chunk-000/file-000.parquet  one row per episode: length, where its
//!                                           frames are, its statistics, its provenance
//! meta/vlamotor.json                        the DatasetSpec, so it reads back exactly
//! ```
//!
//! [`create`] gives a streaming writer ([`LerobotWriter`]); [`read`] hands the episodes back
//! one at a time and [`read_spec`] reads only what a merge needs to compare.
//!
//! Statistics, in `stats.json` and per episode as the episode metadata's
//! `stats/{feature}/{min,max,mean,std,count,q01,…}` columns (as LeRobot writes them): the
//! float vectors and the index columns exactly, over every frame; the images per channel,
//! scaled to [0, 1] and shaped `[3][1][1]`, over the frames LeRobot itself would sample
//! (every frame of an episode up to 100, then about `len^0.75`; frames of 300 pixels a
//! side or more strided to ~150 first), exact over the sampled pixels, `count` being the
//! number of frames sampled. Only those frames are decoded.

mod meta;
mod read;
mod stats;
mod write;

use std::path::{Path, PathBuf};

use serde_json::{Value, json};

pub use read::{read, read_spec};
pub use write::{LerobotWriter, create};

use super::dataset::{DatasetSpec, DatasetStep, ExportError};

/// The format name errors report.
const FORMAT: &str = "LeRobot v3.0";

/// The `codebase_version` LeRobot checks before loading.
const CODEBASE_VERSION: &str = "v3.0";

/// LeRobot's data path template (`meta/info.json`'s `data_path`).
const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";

/// LeRobot's own video file size default: written to `info.json` although no video is,
/// because LeRobot rejects an `info.json` without a positive value.
const VIDEO_FILES_SIZE_IN_MB: u64 = 200;

/// The spec, for [`read`] and [`read_spec`].
const SPEC_FILE: &str = "meta/vlamotor.json";

/// The columns LeRobot adds to every dataset, after the dataset's own features.
const INDEX_COLUMNS: [&str; 5] = [
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
];

/// The statistics LeRobot keeps per feature, in the order `stats.json` lists them.
const STAT_NAMES: [&str; 10] = [
    "min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99",
];

/// How a LeRobot dataset is cut into files.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LerobotOptions {
    /// Bytes per data (and episode metadata) file: a file is closed before an episode that
    /// would take it past this size, so only an episode larger than the limit on its own
    /// makes a larger file. LeRobot's default is 100 MiB.
    pub file_size_limit: u64,
    /// Files per `chunk-NNN` folder (LeRobot's `chunks_size`, default 1000).
    pub chunks_size: usize,
}

impl Default for LerobotOptions {
    fn default() -> LerobotOptions {
        LerobotOptions {
            file_size_limit: 100 * 1024 * 1024,
            chunks_size: 1000,
        }
    }
}

/// Which part of a step a vector feature holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    State,
    Environment,
    Action,
}

/// A float vector feature of the dataset, as a column.
#[derive(Debug, Clone)]
struct VectorFeature {
    key: String,
    names: Vec<String>,
    part: Part,
}

impl VectorFeature {
    fn values<'a>(&self, step: &'a DatasetStep) -> &'a [f32] {
        match self.part {
            Part::State => &step.state,
            Part::Environment => &step.environment_state,
            Part::Action => &step.action,
        }
    }

    fn values_mut<'a>(&self, step: &'a mut DatasetStep) -> &'a mut Vec<f32> {
        match self.part {
            Part::State => &mut step.state,
            Part::Environment => &mut step.environment_state,
            Part::Action => &mut step.action,
        }
    }

    fn dim(&self) -> usize {
        self.names.len()
    }
}

/// A camera of the dataset, as a column.
#[derive(Debug, Clone)]
struct ImageFeature {
    key: String,
    width: u32,
    height: u32,
}

/// The columns a spec gives, in LeRobot's order: the dataset's features, then
/// [`INDEX_COLUMNS`].
#[derive(Debug, Clone)]
struct Layout {
    vectors: Vec<VectorFeature>,
    images: Vec<ImageFeature>,
}

impl Layout {
    /// Vectors without components get no column: LeRobot has no use for a zero-width
    /// feature (its normalisation would divide by nothing), and the spec restores them.
    fn new(spec: &DatasetSpec) -> Result<Layout, String> {
        spec.keys.validate()?;
        if !(spec.fps.is_finite() && spec.fps > 0.0) {
            return Err(format!("the rate {} fps is not positive", spec.fps));
        }
        let vectors = [
            (&spec.keys.state, &spec.state_names, Part::State),
            (
                &spec.keys.environment_state,
                &spec.environment_names,
                Part::Environment,
            ),
            (&spec.keys.action, &spec.action_names, Part::Action),
        ]
        .into_iter()
        .filter(|(_, names, _)| !names.is_empty())
        .map(|(key, names, part)| VectorFeature {
            key: key.clone(),
            names: names.clone(),
            part,
        })
        .collect();
        let mut seen = std::collections::BTreeSet::new();
        if let Some(twice) = spec.cameras.iter().find(|c| !seen.insert(c.name.as_str())) {
            return Err(format!("camera `{}` is listed twice", twice.name));
        }
        let mut images = Vec::new();
        for camera in &spec.cameras {
            let key = spec
                .keys
                .camera(&camera.name)
                .ok_or_else(|| format!("camera `{}` has no key", camera.name))?;
            if camera.width == 0 || camera.height == 0 {
                return Err(format!("camera `{}` has no pixels", camera.name));
            }
            images.push(ImageFeature {
                key: key.to_string(),
                width: camera.width,
                height: camera.height,
            });
        }
        Ok(Layout { vectors, images })
    }

    /// `meta/info.json`'s `features`, in column order.
    fn info_features(&self) -> serde_json::Map<String, Value> {
        let mut features = serde_json::Map::new();
        for v in &self.vectors {
            features.insert(
                v.key.clone(),
                json!({"dtype": "float32", "shape": [v.dim()], "names": v.names}),
            );
        }
        for i in &self.images {
            features.insert(
                i.key.clone(),
                json!({
                    "dtype": "image",
                    "shape": [i.height, i.width, 3],
                    "names": ["height", "width", "channels"],
                }),
            );
        }
        for name in INDEX_COLUMNS {
            let dtype = if name == "timestamp" {
                "float32"
            } else {
                "int64"
            };
            features.insert(
                name.to_string(),
                json!({"dtype": dtype, "shape": [1], "names": null}),
            );
        }
        features
    }

    /// The Hugging Face `datasets` features of the data files (their `huggingface` schema
    /// metadata), so `datasets.load_dataset("parquet", …)` decodes the images without being
    /// told the features. `Sequence` is the spelling every `datasets` version reads.
    fn hf_features(&self) -> Value {
        let mut features = serde_json::Map::new();
        let value = |dtype: &str| json!({"dtype": dtype, "_type": "Value"});
        for v in &self.vectors {
            let feature = if v.dim() == 1 {
                value("float32")
            } else {
                json!({"feature": value("float32"), "length": v.dim(), "_type": "Sequence"})
            };
            features.insert(v.key.clone(), feature);
        }
        for i in &self.images {
            features.insert(i.key.clone(), json!({"_type": "Image"}));
        }
        for name in INDEX_COLUMNS {
            let dtype = if name == "timestamp" {
                "float32"
            } else {
                "int64"
            };
            features.insert(name.to_string(), value(dtype));
        }
        json!({"info": {"features": features}})
    }
}

/// `chunk-NNN/file-NNN` of the `n`-th file (from 0) of a sequence, `chunks_size` files per
/// chunk, as LeRobot numbers them.
fn chunk_file(n: usize, chunks_size: usize) -> (usize, usize) {
    let per = chunks_size.max(1);
    (n / per, n % per)
}

/// The path of a data or episode metadata file inside `dir` (`data` or `meta/episodes`).
fn chunk_path(root: &Path, dir: &str, chunk: usize, file: usize) -> PathBuf {
    root.join(dir)
        .join(format!("chunk-{chunk:03}"))
        .join(format!("file-{file:03}.parquet"))
}

/// Width and height from a PNG's header, if `bytes` starts like a PNG.
fn png_size(bytes: &[u8]) -> Option<(u32, u32)> {
    const SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";
    if bytes.len() < 24 || &bytes[..8] != SIGNATURE || &bytes[12..16] != b"IHDR" {
        return None;
    }
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    Some((be(&bytes[16..20]), be(&bytes[20..24])))
}

/// A [`ExportError::Malformed`] about `path`.
fn malformed(path: &Path, problem: impl Into<String>) -> ExportError {
    ExportError::Malformed {
        path: path.to_path_buf(),
        format: FORMAT,
        problem: problem.into(),
    }
}

/// The fps as `info.json` holds it: LeRobot's `fps` is an integer, so a whole rate is
/// written as one.
fn fps_json(fps: f64) -> Value {
    if fps.fract() == 0.0 && fps <= u32::MAX as f64 {
        json!(fps as u64)
    } else {
        json!(fps)
    }
}

#[cfg(test)]
mod tests;
