//! The JSONL dataset: the simplest form a script can read without a parquet or TFRecord
//! library.
//!
//! ```text
//! OUT/info.json        the spec (names, rate, cameras, keys), totals, the task strings
//! OUT/episodes.jsonl   one line per episode: index, task, length, first and last step, provenance
//! OUT/steps.jsonl      one line per step: indices, timestamp, task, state, environment
//!                      state, action, is_first/is_last, and each camera's PNG file
//! OUT/stats.json       per feature: min, max, mean, std, count, q01, q10, q50, q90, q99
//! OUT/images/episode_000000/front_000000.png …
//! ```

use std::collections::BTreeMap;
use std::io::{BufRead, BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};

use super::dataset::{
    DatasetEpisode, DatasetSpec, DatasetStep, DatasetSummary, EpisodeSink, ExportError,
    FeatureStats, Provenance, StatsAccumulator,
};
use crate::fsio::{self, FileError};

/// The steps file.
pub const STEPS_FILE: &str = "steps.jsonl";
/// The episodes file.
pub const EPISODES_FILE: &str = "episodes.jsonl";
/// The statistics file.
pub const STATS_FILE: &str = "stats.json";
/// Marks the info file as this format's.
pub const JSONL_FORMAT: &str = "vlamotor-jsonl";
/// Version of the JSONL layout.
pub const JSONL_VERSION: u32 = 1;

/// Longest line read back (a step line with its arrays and file names).
const MAX_LINE_BYTES: usize = 1 << 20;
/// Largest image read back.
const MAX_IMAGE_BYTES: u64 = 64 << 20;
/// Largest info file read back.
const MAX_INFO_BYTES: u64 = 64 << 20;

/// `info.json`.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JsonlInfo {
    /// [`JSONL_FORMAT`].
    pub format: String,
    /// [`JSONL_VERSION`].
    pub version: u32,
    /// What every episode holds.
    pub spec: DatasetSpec,
    /// Episodes.
    pub total_episodes: usize,
    /// Steps.
    pub total_frames: usize,
    /// The task strings, by task index.
    pub tasks: Vec<String>,
}

/// One line of `episodes.jsonl`.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EpisodeLine {
    /// From 0.
    pub episode_index: usize,
    /// Index into the info's tasks.
    pub task_index: usize,
    /// The task string.
    pub task: String,
    /// Steps.
    pub length: usize,
    /// Global index of its first step.
    pub from_index: usize,
    /// Global index one past its last step.
    pub to_index: usize,
    /// Where it came from.
    pub provenance: Provenance,
}

fn io(action: &'static str, path: &Path, source: std::io::Error) -> ExportError {
    ExportError::File(FileError::Io {
        action,
        path: path.to_path_buf(),
        source,
    })
}

/// Writes a JSONL dataset into an empty folder.
pub struct JsonlWriter {
    dir: PathBuf,
    spec: DatasetSpec,
    steps: BufWriter<std::fs::File>,
    episodes: BufWriter<std::fs::File>,
    tasks: Vec<String>,
    frames: usize,
    episode_count: usize,
    stats: [StatsAccumulator; 3],
}

impl JsonlWriter {
    /// Start a dataset of `spec` in `dir` (an empty folder).
    pub fn create(dir: &Path, spec: &DatasetSpec) -> Result<JsonlWriter, ExportError> {
        let open = |name: &str| {
            let path = dir.join(name);
            std::fs::File::create(&path)
                .map(BufWriter::new)
                .map_err(|e| io("create", &path, e))
        };
        Ok(JsonlWriter {
            dir: dir.to_path_buf(),
            spec: spec.clone(),
            steps: open(STEPS_FILE)?,
            episodes: open(EPISODES_FILE)?,
            tasks: Vec::new(),
            frames: 0,
            episode_count: 0,
            stats: [
                StatsAccumulator::new(spec.state_names.len()),
                StatsAccumulator::new(spec.environment_names.len()),
                StatsAccumulator::new(spec.action_names.len()),
            ],
        })
    }
}

/// `values` as a JSON array of the shortest decimals that read back as the same `f32`s
/// (a JSON number is a double: written directly, 0.1f32 would show as 0.10000000149…).
fn shortest(values: &[f32]) -> Value {
    Value::Array(
        values
            .iter()
            .map(|v| {
                v.to_string()
                    .parse::<f64>()
                    .ok()
                    .and_then(serde_json::Number::from_f64)
                    .map_or(Value::Null, Value::Number)
            })
            .collect(),
    )
}

fn image_file(episode: usize, camera: &str, frame: usize) -> String {
    format!("images/episode_{episode:06}/{camera}_{frame:06}.png")
}

impl EpisodeSink for JsonlWriter {
    fn push(&mut self, episode: &DatasetEpisode) -> Result<(), ExportError> {
        episode.validate(&self.spec)?;
        let e = self.episode_count;
        let task_index = match self.tasks.iter().position(|t| *t == episode.task) {
            Some(i) => i,
            None => {
                self.tasks.push(episode.task.clone());
                self.tasks.len() - 1
            }
        };
        if !self.spec.cameras.is_empty() {
            let folder = self.dir.join(format!("images/episode_{e:06}"));
            std::fs::create_dir_all(&folder).map_err(|err| io("create", &folder, err))?;
        }
        let from = self.frames;
        let last = episode.steps.len() - 1;
        for (k, step) in episode.steps.iter().enumerate() {
            let mut line = Map::new();
            line.insert("index".into(), json!(self.frames));
            line.insert("episode_index".into(), json!(e));
            line.insert("frame_index".into(), json!(k));
            line.insert("timestamp".into(), json!(k as f64 / self.spec.fps));
            line.insert("task_index".into(), json!(task_index));
            line.insert("task".into(), json!(episode.task));
            line.insert(self.spec.keys.state.clone(), shortest(&step.state));
            line.insert(
                self.spec.keys.environment_state.clone(),
                shortest(&step.environment_state),
            );
            line.insert(self.spec.keys.action.clone(), shortest(&step.action));
            line.insert("is_first".into(), json!(k == 0));
            line.insert("is_last".into(), json!(k == last));
            for (camera, png) in self.spec.cameras.iter().zip(&step.images) {
                let file = image_file(e, &camera.name, k);
                let path = self.dir.join(&file);
                std::fs::write(&path, png).map_err(|err| io("write", &path, err))?;
                let key = self
                    .spec
                    .keys
                    .camera(&camera.name)
                    .unwrap_or(&camera.name)
                    .to_string();
                line.insert(key, json!(file));
            }
            let path = self.dir.join(STEPS_FILE);
            serde_json::to_writer(&mut self.steps, &Value::Object(line))
                .map_err(|err| io("write", &path, err.into()))?;
            self.steps
                .write_all(b"\n")
                .map_err(|err| io("write", &path, err))?;
            self.stats[0].push(&step.state);
            self.stats[1].push(&step.environment_state);
            self.stats[2].push(&step.action);
            self.frames += 1;
        }
        let line = EpisodeLine {
            episode_index: e,
            task_index,
            task: episode.task.clone(),
            length: episode.steps.len(),
            from_index: from,
            to_index: self.frames,
            provenance: episode.provenance.clone(),
        };
        let path = self.dir.join(EPISODES_FILE);
        serde_json::to_writer(&mut self.episodes, &line)
            .map_err(|err| io("write", &path, err.into()))?;
        self.episodes
            .write_all(b"\n")
            .map_err(|err| io("write", &path, err))?;
        self.episode_count += 1;
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<DatasetSummary, ExportError> {
        let this = *self;
        for (name, file) in [(STEPS_FILE, this.steps), (EPISODES_FILE, this.episodes)] {
            let path = this.dir.join(name);
            let file = file
                .into_inner()
                .map_err(|e| io("write", &path, e.into_error()))?;
            file.sync_all().map_err(|e| io("sync", &path, e))?;
        }
        let keys = &this.spec.keys;
        let mut stats: BTreeMap<String, FeatureStats> = BTreeMap::new();
        for (key, acc) in [&keys.state, &keys.environment_state, &keys.action]
            .into_iter()
            .zip(&this.stats)
        {
            if let Some(s) = acc.stats() {
                stats.insert(key.clone(), s);
            }
        }
        let text = serde_json::to_string_pretty(&stats).unwrap_or_default();
        fsio::write_atomic(&this.dir.join(STATS_FILE), format!("{text}\n").as_bytes())?;
        let info = JsonlInfo {
            format: JSONL_FORMAT.into(),
            version: JSONL_VERSION,
            spec: this.spec.clone(),
            total_episodes: this.episode_count,
            total_frames: this.frames,
            tasks: this.tasks.clone(),
        };
        // Written last: a folder with an info file has every step and episode line.
        let text = serde_json::to_string_pretty(&info).unwrap_or_default();
        fsio::write_atomic(
            &this.dir.join(super::source::JSONL_INFO),
            format!("{text}\n").as_bytes(),
        )?;
        Ok(DatasetSummary {
            episodes: this.episode_count,
            frames: this.frames,
            tasks: this.tasks.len(),
            files: 2,
        })
    }
}

/// The spec of the JSONL dataset in `dir`.
pub fn read_spec(dir: &Path) -> Result<DatasetSpec, ExportError> {
    Ok(read_info(dir)?.spec)
}

fn malformed(path: &Path, problem: String) -> ExportError {
    ExportError::Malformed {
        path: path.to_path_buf(),
        format: "JSONL",
        problem,
    }
}

fn read_info(dir: &Path) -> Result<JsonlInfo, ExportError> {
    let path = dir.join(super::source::JSONL_INFO);
    let text = fsio::read_text(&path, MAX_INFO_BYTES)?;
    let info: JsonlInfo =
        serde_json::from_str(&text).map_err(|e| malformed(&path, e.to_string()))?;
    if info.format != JSONL_FORMAT || info.version != JSONL_VERSION {
        return Err(malformed(
            &path,
            format!(
                "it is `{}` version {}, not {JSONL_FORMAT} version {JSONL_VERSION}",
                info.format, info.version
            ),
        ));
    }
    info.spec.keys.validate().map_err(|e| malformed(&path, e))?;
    Ok(info)
}

/// Lines of a file, each at most [`MAX_LINE_BYTES`].
fn lines(path: &Path) -> Result<impl Iterator<Item = Result<String, ExportError>>, ExportError> {
    let file = std::fs::File::open(path).map_err(|e| io("open", path, e))?;
    let mut reader = std::io::BufReader::new(file);
    let path = path.to_path_buf();
    let mut number = 0usize;
    Ok(std::iter::from_fn(move || {
        let mut line = Vec::new();
        number += 1;
        let read = std::io::Read::take(&mut reader, MAX_LINE_BYTES as u64 + 1)
            .read_until(b'\n', &mut line);
        match read {
            Err(e) => Some(Err(io("read", &path, e))),
            Ok(0) => None,
            Ok(_) if line.len() > MAX_LINE_BYTES => Some(Err(malformed(
                &path,
                format!("line {number} is longer than {MAX_LINE_BYTES} bytes"),
            ))),
            Ok(_) => Some(
                String::from_utf8(line)
                    .map(|l| l.trim_end().to_string())
                    .map_err(|_| malformed(&path, format!("line {number} is not UTF-8"))),
            ),
        }
    }))
}

fn floats(line: &Map<String, Value>, key: &str, len: usize, at: &str) -> Result<Vec<f32>, String> {
    let values = line
        .get(key)
        .and_then(Value::as_array)
        .ok_or_else(|| format!("{at}: no array `{key}`"))?;
    if values.len() != len {
        return Err(format!(
            "{at}: `{key}` has {} numbers, not {len}",
            values.len()
        ));
    }
    values
        .iter()
        .map(|v| {
            v.as_f64()
                .filter(|x| x.is_finite())
                .map(|x| x as f32)
                .ok_or_else(|| format!("{at}: `{key}` holds {v}, not a finite number"))
        })
        .collect()
}

/// Read the JSONL dataset in `dir`, handing each episode to `visit` in order; returns the
/// spec. Every line is checked: indices continuous, episodes as long as they say, image
/// files inside the dataset.
pub fn read(
    dir: &Path,
    visit: &mut dyn FnMut(DatasetEpisode) -> Result<(), ExportError>,
) -> Result<DatasetSpec, ExportError> {
    let info = read_info(dir)?;
    let spec = info.spec;
    let steps_path = dir.join(STEPS_FILE);
    let episodes_path = dir.join(EPISODES_FILE);
    let mut steps = lines(&steps_path)?;
    let mut index = 0usize;
    let mut episodes = 0usize;
    for line in lines(&episodes_path)? {
        let line = line?;
        if line.is_empty() {
            continue;
        }
        let meta: EpisodeLine = serde_json::from_str(&line)
            .map_err(|e| malformed(&episodes_path, format!("episode {episodes}: {e}")))?;
        if meta.episode_index != episodes || meta.from_index != index {
            return Err(malformed(
                &episodes_path,
                format!("episode {episodes} is out of order or its steps are not continuous"),
            ));
        }
        if meta.to_index < meta.from_index || meta.to_index - meta.from_index != meta.length {
            return Err(malformed(
                &episodes_path,
                format!("episode {episodes}: its length does not match its step range"),
            ));
        }
        let mut out = Vec::with_capacity(meta.length.min(100_000));
        for k in 0..meta.length {
            let at = format!("step {index}");
            let text = steps
                .next()
                .ok_or_else(|| malformed(&steps_path, format!("{at} is missing")))??;
            let line: Map<String, Value> = serde_json::from_str(&text)
                .map_err(|e| malformed(&steps_path, format!("{at}: {e}")))?;
            let int = |key: &str| line.get(key).and_then(Value::as_u64).map(|v| v as usize);
            if int("index") != Some(index)
                || int("episode_index") != Some(episodes)
                || int("frame_index") != Some(k)
            {
                return Err(malformed(
                    &steps_path,
                    format!("{at}: its indices do not continue the dataset"),
                ));
            }
            let bad = |p: String| malformed(&steps_path, p);
            let state =
                floats(&line, &spec.keys.state, spec.state_names.len(), &at).map_err(bad)?;
            let environment_state = floats(
                &line,
                &spec.keys.environment_state,
                spec.environment_names.len(),
                &at,
            )
            .map_err(bad)?;
            let action =
                floats(&line, &spec.keys.action, spec.action_names.len(), &at).map_err(bad)?;
            let mut images = Vec::with_capacity(spec.cameras.len());
            for camera in &spec.cameras {
                let key = spec.keys.camera(&camera.name).unwrap_or(&camera.name);
                let file = line
                    .get(key)
                    .and_then(Value::as_str)
                    .filter(|f| *f == image_file(episodes, &camera.name, k))
                    .ok_or_else(|| {
                        malformed(&steps_path, format!("{at}: `{key}` is not its image file"))
                    })?;
                let path = dir.join(file);
                let bytes = read_bounded(&path)?;
                images.push(bytes);
            }
            out.push(DatasetStep {
                state,
                environment_state,
                action,
                images,
            });
            index += 1;
        }
        let episode = DatasetEpisode {
            task: meta.task,
            provenance: meta.provenance,
            steps: out,
        };
        episode.validate(&spec)?;
        visit(episode)?;
        episodes += 1;
    }
    if episodes != info.total_episodes || index != info.total_frames {
        return Err(malformed(
            dir,
            format!(
                "it holds {episodes} episodes of {index} steps, its info says {} of {}",
                info.total_episodes, info.total_frames
            ),
        ));
    }
    if steps.next().is_some() {
        return Err(malformed(
            &steps_path,
            "it has steps past the last episode".into(),
        ));
    }
    Ok(spec)
}

fn read_bounded(path: &Path) -> Result<Vec<u8>, ExportError> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| io("open", path, e))?;
    let mut bytes = Vec::new();
    file.take(MAX_IMAGE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| io("read", path, e))?;
    if bytes.len() as u64 > MAX_IMAGE_BYTES {
        return Err(ExportError::File(FileError::TooLarge {
            path: path.to_path_buf(),
            max: MAX_IMAGE_BYTES,
        }));
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::dataset::{CameraSpec, KeyMap};

    fn spec() -> DatasetSpec {
        DatasetSpec {
            name: "t".into(),
            fps: 10.0,
            robot_type: "panda".into(),
            state_names: vec!["a".into(), "b".into()],
            environment_names: vec!["e".into()],
            action_names: vec!["x".into()],
            cameras: vec![CameraSpec {
                name: "front".into(),
                width: 4,
                height: 4,
            }],
            keys: KeyMap::lerobot(),
        }
    }

    fn episode(task: &str, n: usize, v: f32) -> DatasetEpisode {
        DatasetEpisode {
            task: task.into(),
            provenance: Provenance {
                kind: "original".into(),
                case_id: format!("c{n}"),
                scene_digest: "d".into(),
                policy: Some("expert".into()),
                planner: None,
                attempt: None,
                origin: None,
            },
            steps: (0..n)
                .map(|k| DatasetStep {
                    state: vec![v, k as f32],
                    environment_state: vec![0.5],
                    action: vec![-v],
                    images: vec![vec![1, 2, 3, k as u8]],
                })
                .collect(),
        }
    }

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let mut w: Box<dyn EpisodeSink> =
            Box::new(JsonlWriter::create(dir.path(), &spec()).unwrap());
        let eps = vec![
            episode("a", 3, 0.25),
            episode("b", 2, 1.5),
            episode("a", 1, 2.0),
        ];
        for e in &eps {
            w.push(e).unwrap();
        }
        let summary = w.finish().unwrap();
        assert_eq!((summary.episodes, summary.frames, summary.tasks), (3, 6, 2));
        let mut back = Vec::new();
        let s = read(dir.path(), &mut |e| {
            back.push(e);
            Ok(())
        })
        .unwrap();
        assert_eq!(s, spec());
        assert_eq!(back, eps);
        let stats: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join(STATS_FILE)).unwrap())
                .unwrap();
        assert_eq!(stats["action"]["count"][0], 6);
    }

    #[test]
    fn tampering_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let mut w: Box<dyn EpisodeSink> =
            Box::new(JsonlWriter::create(dir.path(), &spec()).unwrap());
        w.push(&episode("a", 3, 0.25)).unwrap();
        w.finish().unwrap();
        let steps = dir.path().join(STEPS_FILE);
        let text = std::fs::read_to_string(&steps).unwrap();
        let cut: Vec<&str> = text.lines().take(2).collect();
        std::fs::write(&steps, cut.join("\n")).unwrap();
        assert!(matches!(
            read(dir.path(), &mut |_| Ok(())),
            Err(ExportError::Malformed { .. })
        ));
        std::fs::write(&steps, text.replace("0.25", "\"x\"")).unwrap();
        assert!(read(dir.path(), &mut |_| Ok(())).is_err());
        std::fs::write(&steps, text.replace("images/episode_000000", "../../etc")).unwrap();
        assert!(read(dir.path(), &mut |_| Ok(())).is_err());
    }
}
