//! Where training episodes come from: the folders vlamotor writes (a `test` or `demos`
//! runs folder, a `repair` folder) and the datasets it exports, recognised by what they
//! hold.

use std::path::Path;

use super::dataset::{ExportError, Provenance};
use crate::agent::repair::{RepairStatus, read_repair_folder};
use crate::campaign::pool::is_plain_name;
use crate::campaign::record::{CAMPAIGN_FILE, read_run_folder};
use crate::campaign::trace::EpisodeTrace;
use crate::fsio;

/// What a source folder is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceKind {
    /// Run records with traces (`vlamotor test`, `vlamotor demos`): their successes.
    Runs,
    /// Repair records with their demonstrations (`vlamotor repair`).
    Repairs,
    /// A LeRobot v3.0 dataset.
    Lerobot,
    /// An RLDS dataset (TFRecord shards).
    Rlds,
    /// A JSONL dataset.
    Jsonl,
}

impl SourceKind {
    /// The format's name, as `--format` spells it (`runs`, `repairs` for folders).
    pub fn as_str(self) -> &'static str {
        match self {
            SourceKind::Runs => "runs",
            SourceKind::Repairs => "repairs",
            SourceKind::Lerobot => "lerobot",
            SourceKind::Rlds => "rlds",
            SourceKind::Jsonl => "jsonl",
        }
    }

    /// Whether it is an exported dataset (rather than episode traces).
    pub fn is_dataset(self) -> bool {
        matches!(
            self,
            SourceKind::Lerobot | SourceKind::Rlds | SourceKind::Jsonl
        )
    }
}

/// The file that marks a JSONL dataset.
pub const JSONL_INFO: &str = "info.json";
/// The file that marks a LeRobot dataset.
pub const LEROBOT_INFO: &str = "meta/info.json";
/// The file that marks an RLDS dataset.
pub const RLDS_INFO: &str = "dataset_info.json";

/// What the folder at `path` is.
pub fn detect(path: &Path) -> Result<SourceKind, ExportError> {
    let not_a_source = |problem: &str| ExportError::Malformed {
        path: path.to_path_buf(),
        format: "source",
        problem: problem.to_string(),
    };
    if !path.is_dir() {
        return Err(not_a_source("it is not a folder"));
    }
    if path.join(LEROBOT_INFO).is_file() {
        return Ok(SourceKind::Lerobot);
    }
    if path.join(RLDS_INFO).is_file() {
        return Ok(SourceKind::Rlds);
    }
    if path.join(JSONL_INFO).is_file() && path.join(super::jsonl::STEPS_FILE).is_file() {
        return Ok(SourceKind::Jsonl);
    }
    let mut runs = path.join(CAMPAIGN_FILE).is_file();
    let mut repairs = false;
    let entries = std::fs::read_dir(path).map_err(|source| fsio::FileError::Io {
        action: "list",
        path: path.to_path_buf(),
        source,
    })?;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        repairs |= name.ends_with(".repair.json");
        runs |= name.ends_with(".run.json");
    }
    match (repairs, runs) {
        (true, _) => Ok(SourceKind::Repairs),
        (false, true) => Ok(SourceKind::Runs),
        _ => Err(not_a_source(
            "it holds no run records, no repair records and no dataset \
             (make episodes with `vlamotor demos`, `vlamotor test` or `vlamotor repair`)",
        )),
    }
}

/// One episode in the episode form, with where it came from.
#[derive(Debug, Clone)]
pub struct SourceEpisode {
    /// The episode.
    pub trace: EpisodeTrace,
    /// Its provenance.
    pub provenance: Provenance,
}

/// Hand every successful episode of the runs or repairs folder `dir` to `visit`, in case
/// order; returns how many. Failed runs and unrepaired cases hold no demonstration and are
/// skipped.
pub fn read_traces(
    dir: &Path,
    kind: SourceKind,
    visit: &mut dyn FnMut(SourceEpisode) -> Result<(), ExportError>,
) -> Result<usize, ExportError> {
    let malformed = |path: &Path, problem: String| ExportError::Malformed {
        path: path.to_path_buf(),
        format: kind.as_str(),
        problem,
    };
    let trace_at = |file: &str| -> Result<EpisodeTrace, ExportError> {
        if !is_plain_name(file) {
            return Err(malformed(dir, format!("`{file}` is not a plain file name")));
        }
        EpisodeTrace::read(&dir.join(file)).map_err(|e| malformed(&dir.join(file), e))
    };
    let mut count = 0;
    match kind {
        SourceKind::Runs => {
            let records = read_run_folder(dir).map_err(|e| malformed(dir, e.to_string()))?;
            for record in records.iter().filter(|r| r.success_final) {
                let Some(file) = &record.episode else {
                    return Err(malformed(
                        dir,
                        format!(
                            "run record `{}` has no episode trace: run `vlamotor test` again to write one",
                            record.id
                        ),
                    ));
                };
                let trace = trace_at(file)?;
                visit(SourceEpisode {
                    trace,
                    provenance: Provenance {
                        kind: "original".into(),
                        case_id: record.id.clone(),
                        scene_digest: record.scene_digest.clone(),
                        policy: Some(record.policy.clone()),
                        planner: None,
                        attempt: None,
                        origin: None,
                    },
                })?;
                count += 1;
            }
        }
        SourceKind::Repairs => {
            for record in read_repair_folder(dir).map_err(|e| malformed(dir, e.to_string()))? {
                if record.status != RepairStatus::Repaired {
                    continue;
                }
                let attempt = record
                    .attempts
                    .iter()
                    .rev()
                    .find(|a| a.run.as_ref().is_some_and(|r| r.success))
                    .map(|a| a.index as u32);
                for demo in &record.demos {
                    let trace = trace_at(&demo.file)?;
                    visit(SourceEpisode {
                        trace,
                        provenance: Provenance {
                            kind: "repaired".into(),
                            case_id: record.id.clone(),
                            scene_digest: record.scene_digest.clone(),
                            policy: Some(record.policy.clone()),
                            planner: Some(record.planner.clone()),
                            attempt,
                            origin: Some(demo.origin.as_str().to_string()),
                        },
                    })?;
                    count += 1;
                }
            }
        }
        other => {
            return Err(malformed(
                dir,
                format!("a {} dataset holds no episode traces", other.as_str()),
            ));
        }
    }
    Ok(count)
}
