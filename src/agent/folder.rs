//! The repair loop over a campaign's runs folder: which failures to repair, and a record
//! folder written as `vlamotor test` writes its own.
//!
//! Repair records are `REPAIRS/<id>.repair.json`, written atomically after the case's
//! program (`<id>.repair`) and demonstrations (`<id>.from-failure.episode.json`,
//! `<id>.from-start.episode.json`), so a record on disk means a finished case: running again
//! skips them (errored cases are tried again), and a kill loses at most the case in flight.
//! `vlamotor repair` and the pipeline both run through [`repair_failures`].

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use super::planner::Planner;
use super::repair::{
    Case, DemoMode, RepairError, RepairOptions, RepairRecord, RepairStatus, failure_file,
    repair_case, repair_program_file, repair_record_file,
};
use crate::campaign::pool::{Shard, is_plain_name};
use crate::campaign::record::{
    MAX_RECORD_BYTES, RunFolderError, RunRecord, read_nonempty_run_folder,
};
use crate::campaign::trace::EpisodeTrace;
use crate::fsio::{self, FileError};
use crate::skills::Registry;

/// Largest `--ids` file read.
pub const MAX_IDS_BYTES: u64 = 64 << 20;

/// Why the failures of a runs folder could not be repaired.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum FolderError {
    /// A file could not be read or written.
    #[error(transparent)]
    #[diagnostic(transparent)]
    File(#[from] FileError),
    /// The runs folder does not read.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Runs(#[from] RunFolderError),
    /// An ids file is not a list of case ids.
    #[error("{}: {problem}", path.display())]
    #[diagnostic(
        code(agent::ids),
        help("give a JSON list of case ids, or the output of `vlamotor select -o FILE`")
    )]
    BadIds {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// An id names no case of the runs folder.
    #[error("case `{id}` has no record in {}", dir.display())]
    #[diagnostic(code(agent::unknown_id), help("select from the same runs folder"))]
    UnknownId {
        /// The id.
        id: String,
        /// The runs folder.
        dir: PathBuf,
    },
    /// A record older than episode traces: nothing to start a repair from.
    #[error(
        "run record `{id}` was written before episode traces were kept, so a repair has no state to start from"
    )]
    #[diagnostic(
        code(agent::no_trace),
        help(
            "run `vlamotor test` again on the pool with this runs folder: records without traces are run anew"
        )
    )]
    NoTrace {
        /// The case.
        id: String,
    },
    /// A record's trace is missing or does not read.
    #[error("run record `{id}`: its episode trace: {problem}")]
    #[diagnostic(
        code(agent::bad_trace),
        help("run `vlamotor test` again with this runs folder to write it")
    )]
    BadTrace {
        /// The case.
        id: String,
        /// What is wrong.
        problem: String,
    },
    /// A case could not be worked on.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Repair(#[from] RepairError),
}

/// An ids file, as `repair --ids` reads it: a JSON list of case ids (strings, or objects with
/// an `id`), or a document with a `selected` list of such entries — what `vlamotor select
/// --output` and the pipeline's `selected.json` write. Other fields are ignored.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, schemars::JsonSchema)]
#[serde(untagged)]
pub enum IdsFile {
    /// A plain list.
    List(Vec<IdEntry>),
    /// A selection: its `selected` list.
    Selection {
        /// The selected cases.
        selected: Vec<IdEntry>,
    },
}

/// One case of an [`IdsFile`].
#[derive(Debug, Clone, PartialEq, serde::Deserialize, schemars::JsonSchema)]
#[serde(untagged)]
pub enum IdEntry {
    /// The id itself.
    Id(String),
    /// An object naming the case in its `id` field (a pick of `select`).
    Pick {
        /// The case id.
        id: String,
    },
}

impl IdsFile {
    /// Parse an ids file's text; the error says what is wrong in a sentence.
    pub fn from_json_str(text: &str) -> Result<IdsFile, String> {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
        serde_json::from_value(value).map_err(|_| "no list of case ids".to_string())
    }

    /// The ids, in the file's order.
    pub fn into_ids(self) -> Vec<String> {
        let (IdsFile::List(entries) | IdsFile::Selection { selected: entries }) = self;
        entries
            .into_iter()
            .map(|e| match e {
                IdEntry::Id(id) | IdEntry::Pick { id } => id,
            })
            .collect()
    }
}

/// The ids of an ids file ([`IdsFile`]).
pub fn read_ids(path: &Path) -> Result<Vec<String>, FolderError> {
    let text = fsio::read_text(path, MAX_IDS_BYTES)?;
    IdsFile::from_json_str(&text)
        .map(IdsFile::into_ids)
        .map_err(|problem| FolderError::BadIds {
            path: path.to_path_buf(),
            problem,
        })
}

/// A case's episode trace, read from beside its record in `runs`.
pub fn read_trace(runs: &Path, record: &RunRecord) -> Result<EpisodeTrace, FolderError> {
    let Some(file) = &record.episode else {
        return Err(FolderError::NoTrace {
            id: record.id.clone(),
        });
    };
    let bad = |problem: String| FolderError::BadTrace {
        id: record.id.clone(),
        problem,
    };
    if !is_plain_name(file) {
        return Err(bad(format!("`{file}` is not a plain file name")));
    }
    EpisodeTrace::read(&runs.join(file)).map_err(bad)
}

/// The failed cases of `runs` to repair: those of `ids` when given (each must have a record),
/// in shard `shard`, sorted by id. Every one must have its episode trace, checked before any
/// repair starts: an old record is refused, never skipped.
pub fn failures_to_repair(
    runs: &Path,
    ids: Option<&[String]>,
    shard: Shard,
) -> Result<Vec<RunRecord>, FolderError> {
    let mut records = read_nonempty_run_folder(runs)?;
    if let Some(ids) = ids {
        let known: HashSet<&str> = records.iter().map(|r| r.id.as_str()).collect();
        if let Some(missing) = ids.iter().find(|id| !known.contains(id.as_str())) {
            return Err(FolderError::UnknownId {
                id: missing.clone(),
                dir: runs.to_path_buf(),
            });
        }
        let wanted: HashSet<&str> = ids.iter().map(String::as_str).collect();
        records.retain(|r| wanted.contains(r.id.as_str()));
    }
    let failures: Vec<RunRecord> = records
        .into_iter()
        .filter(|r| !r.success_final)
        .enumerate()
        .filter(|(i, _)| shard.holds(*i))
        .map(|(_, r)| r)
        .collect();
    if let Some(old) = failures.iter().find(|r| r.episode.is_none()) {
        return Err(FolderError::NoTrace { id: old.id.clone() });
    }
    Ok(failures)
}

/// The finished record of `record`'s case in `dir`, if any, made by this planner for this
/// very run record (same scene, policy and simulator).
fn finished(dir: &Path, record: &RunRecord, planner: &str) -> Option<RepairRecord> {
    let text = fsio::read_text(&dir.join(repair_record_file(&record.id)), MAX_RECORD_BYTES).ok()?;
    RepairRecord::from_json_str(&text).ok().filter(|r| {
        r.status != RepairStatus::Errored
            && r.planner == planner
            && r.sim_version == crate::sim::SIM_VERSION
            && r.scene_digest == record.scene_digest
            && r.policy_version == record.policy_version
    })
}

/// What [`repair_failures`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct FolderRepair {
    /// The planner's name.
    pub planner: String,
    /// One record per failure, in the order given.
    pub records: Vec<RepairRecord>,
    /// How many of them were finished before and read back.
    pub resumed: usize,
}

/// Repair `failures` (from [`failures_to_repair`]) into `out`, one record per case,
/// `on_case(record, resumed)` called after each.
pub fn repair_failures(
    runs: &Path,
    failures: &[RunRecord],
    out: &Path,
    planner: &mut dyn Planner,
    registry: &Registry,
    options: &RepairOptions,
    on_case: &mut dyn FnMut(&RepairRecord, bool),
) -> Result<FolderRepair, FolderError> {
    fsio::create_dir_all(out)?;
    let name = planner.name();
    let mut records = Vec::with_capacity(failures.len());
    let mut resumed = 0;
    for record in failures {
        if let Some(r) = finished(out, record, &name) {
            resumed += 1;
            on_case(&r, true);
            records.push(r);
            continue;
        }
        let trace = read_trace(runs, record)?;
        let case = Case {
            scene: &trace.scene,
            record,
            trace: &trace,
        };
        let done = repair_case(&case, &record.scene, planner, registry, options)?;
        // The failed episode first, so a from-failure demonstration on disk can always be
        // joined to it.
        if done
            .record
            .demos
            .iter()
            .any(|d| d.origin == DemoMode::FromFailure)
        {
            fsio::write_atomic(
                &out.join(failure_file(&record.id)),
                trace.to_json_string().as_bytes(),
            )?;
        }
        for ((_, t), demo) in done.traces.iter().zip(&done.record.demos) {
            fsio::write_atomic(&out.join(&demo.file), t.to_json_string().as_bytes())?;
        }
        if let Some(program) = &done.record.program {
            fsio::write_atomic(
                &out.join(repair_program_file(&record.id)),
                program.as_bytes(),
            )?;
        }
        let file = out.join(repair_record_file(&record.id));
        let text = serde_json::to_string_pretty(&done.record).map_err(|e| FileError::Io {
            action: "serialise",
            path: file.clone(),
            source: std::io::Error::other(e),
        })?;
        fsio::write_atomic(&file, format!("{text}\n").as_bytes())?;
        on_case(&done.record, false);
        records.push(done.record);
    }
    Ok(FolderRepair {
        planner: name,
        records,
        resumed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ids(text: &str) -> Result<Vec<String>, String> {
        IdsFile::from_json_str(text).map(IdsFile::into_ids)
    }

    #[test]
    fn an_ids_file_is_a_list_or_a_selection() {
        assert_eq!(ids(r#"["a", "b"]"#).unwrap(), ["a", "b"]);
        assert_eq!(
            ids(r#"[{"id": "a", "index": 3}, "b"]"#).unwrap(),
            ["a", "b"]
        );
        let selection = r#"{"selected": [{"id": "c", "uncertainty": 1.0}], "budget": 1}"#;
        assert_eq!(ids(selection).unwrap(), ["c"]);
        assert_eq!(ids("[]").unwrap(), Vec::<String>::new());
    }

    #[test]
    fn anything_else_is_refused_not_read_as_no_ids() {
        for text in [
            r#"{}"#,
            r#""a""#,
            "3",
            r#"{"selected": 3}"#,
            r#"[1]"#,
            r#"[{"name": "a"}]"#,
        ] {
            let err = ids(text).unwrap_err();
            assert_eq!(err, "no list of case ids", "{text}");
        }
        assert!(ids("[").unwrap_err().starts_with("not JSON"));
    }
}
