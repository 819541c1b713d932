//! Exporting what runs produced: MCAP recordings of runs, and training datasets (LeRobot
//! v3.0, RLDS, JSONL) written from one in-memory episode form ([`dataset`]).
//!
//! [`export`] is the entry point `vlamotor export` and the pipeline call: episodes from
//! runs, demos and repairs folders ([`source`]) are converted ([`convert`]: camera frames
//! rendered from the recorded poses), datasets of any supported format are merged in, and
//! one dataset is written under a temporary name and renamed into place when complete.

pub mod convert;
pub mod dataset;
pub mod jsonl;
pub mod lerobot;
pub mod mcap;
pub mod rlds;
pub mod source;

use std::path::{Path, PathBuf};

use dataset::{DatasetEpisode, DatasetSpec, DatasetSummary, EpisodeSink, ExportError, StagedDir};
use source::{SourceEpisode, SourceKind};

use crate::agent::repair::failure_file;
use crate::campaign::trace::EpisodeTrace;

/// The dataset formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DatasetFormat {
    /// LeRobot v3.0.
    Lerobot,
    /// RLDS TFRecord shards.
    Rlds,
    /// JSONL with PNG files.
    Jsonl,
}

impl DatasetFormat {
    /// The name `--format` uses.
    pub fn as_str(self) -> &'static str {
        match self {
            DatasetFormat::Lerobot => "lerobot",
            DatasetFormat::Rlds => "rlds",
            DatasetFormat::Jsonl => "jsonl",
        }
    }
}

/// Options of [`export`].
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// The output format.
    pub format: DatasetFormat,
    /// What the dataset holds (names, rate, cameras, keys).
    pub spec: DatasetSpec,
    /// Export only the repair of a from-failure demonstration, not the failed episode
    /// before it.
    pub repair_segment_only: bool,
    /// Replace an existing output.
    pub replace: bool,
}

/// What [`export`] wrote.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ExportReport {
    /// The dataset folder.
    pub output: PathBuf,
    /// The format.
    pub format: &'static str,
    /// Totals.
    pub summary: DatasetSummary,
    /// Per source: its path, kind and episodes taken.
    pub sources: Vec<SourceCount>,
    /// Episodes by provenance kind (`original`, `repaired`).
    pub by_kind: std::collections::BTreeMap<String, usize>,
}

/// Episodes taken from one source.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SourceCount {
    /// The source folder.
    pub path: PathBuf,
    /// `runs`, `repairs`, `lerobot`, `rlds`, `jsonl`.
    pub kind: &'static str,
    /// Episodes taken.
    pub episodes: usize,
}

/// Hand every episode of dataset `dir` (of kind `kind`) to `visit`; returns its spec.
pub fn read_dataset(
    dir: &Path,
    kind: SourceKind,
    visit: &mut dyn FnMut(DatasetEpisode) -> Result<(), ExportError>,
) -> Result<DatasetSpec, ExportError> {
    match kind {
        SourceKind::Jsonl => jsonl::read(dir, visit),
        SourceKind::Rlds => rlds::read(dir, visit),
        SourceKind::Lerobot => lerobot::read(dir, visit),
        other => Err(ExportError::Malformed {
            path: dir.to_path_buf(),
            format: other.as_str(),
            problem: "it is a folder of episode traces, not a dataset".into(),
        }),
    }
}

/// The spec of dataset `dir`, without reading its episodes.
pub fn read_dataset_spec(dir: &Path, kind: SourceKind) -> Result<DatasetSpec, ExportError> {
    match kind {
        SourceKind::Jsonl => jsonl::read_spec(dir),
        SourceKind::Rlds => rlds::read_spec(dir),
        SourceKind::Lerobot => lerobot::read_spec(dir),
        other => Err(ExportError::Malformed {
            path: dir.to_path_buf(),
            format: other.as_str(),
            problem: "it is a folder of episode traces, not a dataset".into(),
        }),
    }
}

fn create_sink(
    dir: &Path,
    format: DatasetFormat,
    spec: &DatasetSpec,
) -> Result<Box<dyn EpisodeSink>, ExportError> {
    match format {
        DatasetFormat::Jsonl => Ok(Box::new(jsonl::JsonlWriter::create(dir, spec)?)),
        DatasetFormat::Rlds => rlds::create(dir, spec, &rlds::RldsOptions::default()),
        DatasetFormat::Lerobot => lerobot::create(dir, spec, &lerobot::LerobotOptions::default()),
    }
}

/// Every episode of `sources` (runs, demos and repairs folders, and datasets), in the
/// dataset form of `spec`, handed to `visit` one at a time with the index of its source.
/// Datasets must match `spec` (cameras, sizes, keys, rate).
pub fn for_each_episode(
    sources: &[PathBuf],
    spec: &DatasetSpec,
    repair_segment_only: bool,
    visit: &mut dyn FnMut(usize, DatasetEpisode) -> Result<(), ExportError>,
) -> Result<Vec<SourceCount>, ExportError> {
    let kinds = sources
        .iter()
        .map(|s| source::detect(s))
        .collect::<Result<Vec<_>, _>>()?;
    // Every dataset's spec is checked before anything is converted: a mismatch found late
    // would waste the rendering done before it.
    for (path, kind) in sources.iter().zip(&kinds) {
        if kind.is_dataset() {
            let other = read_dataset_spec(path, *kind)?;
            if let Some(problem) = spec.mismatch(&other) {
                return Err(ExportError::Mismatch {
                    path: path.clone(),
                    problem,
                });
            }
        }
    }
    let mut counts = Vec::with_capacity(sources.len());
    for (i, (path, kind)) in sources.iter().zip(&kinds).enumerate() {
        let mut n = 0;
        if kind.is_dataset() {
            read_dataset(path, *kind, &mut |episode| {
                n += 1;
                visit(i, episode)
            })?;
        } else {
            source::read_traces(path, *kind, &mut |episode: SourceEpisode| {
                let prefix = match (&episode.provenance.origin, repair_segment_only) {
                    (Some(origin), false) if origin == "from-failure" => {
                        Some(failure_prefix(path, &episode)?)
                    }
                    _ => None,
                };
                let converted = convert::dataset_episode(&episode, prefix.as_ref(), spec)?;
                n += 1;
                visit(i, converted)
            })?;
        }
        counts.push(SourceCount {
            path: path.clone(),
            kind: kind.as_str(),
            episodes: n,
        });
    }
    Ok(counts)
}

/// The failed episode a from-failure repair in `dir` continues.
fn failure_prefix(dir: &Path, episode: &SourceEpisode) -> Result<EpisodeTrace, ExportError> {
    let path = dir.join(failure_file(&episode.provenance.case_id));
    if !path.is_file() {
        return Err(ExportError::BadEpisode {
            episode: episode.provenance.case_id.clone(),
            problem: format!(
                "the failed episode its repair continues is not in {} (repairs folders from \
                 before it was kept): pass --repair-segment-only, or run `vlamotor repair` again",
                dir.display()
            ),
        });
    }
    EpisodeTrace::read(&path).map_err(|problem| ExportError::Malformed {
        path: path.clone(),
        format: "repairs",
        problem,
    })
}

/// Export `sources` into one dataset at `out`, calling `progress` after each episode.
pub fn export(
    sources: &[PathBuf],
    out: &Path,
    options: &ExportOptions,
    progress: &mut dyn FnMut(&DatasetEpisode),
) -> Result<ExportReport, ExportError> {
    options
        .spec
        .keys
        .validate()
        .map_err(|problem| ExportError::Mismatch {
            path: out.to_path_buf(),
            problem: format!("the key names: {problem}"),
        })?;
    let staged = StagedDir::new(out, options.replace)?;
    let mut sink = create_sink(staged.path(), options.format, &options.spec)?;
    let mut by_kind = std::collections::BTreeMap::new();
    let counts = for_each_episode(
        sources,
        &options.spec,
        options.repair_segment_only,
        &mut |_, episode| {
            sink.push(&episode)?;
            *by_kind.entry(episode.provenance.kind.clone()).or_insert(0) += 1;
            progress(&episode);
            Ok(())
        },
    )?;
    if by_kind.is_empty() {
        return Err(ExportError::NoEpisodes);
    }
    let summary = sink.finish()?;
    let output = staged.publish()?;
    Ok(ExportReport {
        output,
        format: options.format.as_str(),
        summary,
        sources: counts,
        by_kind,
    })
}

/// The built-in policy's training samples of `sources` (runs, demos and repairs folders,
/// and datasets of any format vlamotor exports), one list per episode. Datasets must hold
/// the built-in robot's state, environment state and actions at the control rate.
pub fn training_episodes(
    sources: &[PathBuf],
) -> Result<(Vec<Vec<crate::campaign::learned::Sample>>, Vec<SourceCount>), ExportError> {
    let rate = crate::campaign::episode::CONTROL_RATE;
    let spec = convert::builtin_spec("training", rate, Vec::new(), dataset::KeyMap::lerobot());
    let mut episodes = Vec::new();
    let mut counts = Vec::with_capacity(sources.len());
    for path in sources {
        let kind = source::detect(path)?;
        let mut n = 0;
        if kind.is_dataset() {
            let other = read_dataset_spec(path, kind)?;
            let same_parts = other.state_names == spec.state_names
                && other.environment_names == spec.environment_names
                && other.action_names == spec.action_names;
            if !same_parts || (other.fps - rate).abs() > 1e-9 {
                return Err(ExportError::Mismatch {
                    path: path.clone(),
                    problem: format!(
                        "the built-in policy learns {rate} fps episodes of its own state, \
                         environment state and actions; this dataset has others"
                    ),
                });
            }
            read_dataset(path, kind, &mut |episode| {
                episodes.push(convert::samples(&episode)?);
                n += 1;
                Ok(())
            })?;
        } else {
            // Training needs no pictures, and the failed episode before a repair would
            // teach the failure: only the repair's own steps are learned.
            source::read_traces(path, kind, &mut |episode| {
                let converted = convert::dataset_episode(&episode, None, &spec)?;
                episodes.push(convert::samples(&converted)?);
                n += 1;
                Ok(())
            })?;
        }
        counts.push(SourceCount {
            path: path.clone(),
            kind: kind.as_str(),
            episodes: n,
        });
    }
    Ok((episodes, counts))
}
