//! A pipeline stage's bookkeeping: `WORK/<stage>/stage.json` says which parameters the
//! folder was made with and whether it is complete.
//!
//! A stage's digest covers its own parameters and the digests of the stages it reads, so a
//! changed parameter re-runs its stage and every stage downstream of it, and nothing else.
//! The record is written twice: `done: false` before the work (so an interrupted stage with
//! the same digest resumes in place, through the resumable writers below it) and
//! `done: true` after. A folder whose record has another digest is emptied first: a stage
//! never mixes the outputs of two parameter sets.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::campaign::record::scene_digest;
use crate::fsio::{self, FileError};

/// The record's file name.
pub const STAGE_FILE: &str = "stage.json";

/// Format of [`StageRecord`].
pub const STAGE_FORMAT: u32 = 1;

/// `WORK/<stage>/stage.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct StageRecord {
    /// [`STAGE_FORMAT`].
    pub format: u32,
    /// The stage's name.
    pub stage: String,
    /// Digest of the parameters and the upstream digests.
    pub digest: String,
    /// The parameters, for people.
    pub params: serde_json::Value,
    /// The work finished.
    pub done: bool,
    /// Wall time of the run that finished it, seconds.
    pub seconds: f64,
    /// One line on what it made.
    pub summary: String,
}

/// The digest of a stage with `params` reading stages of digests `upstream`.
pub fn stage_digest(stage: &str, params: &serde_json::Value, upstream: &[&str]) -> String {
    let text = serde_json::json!({"stage": stage, "params": params, "upstream": upstream});
    scene_digest(&text.to_string())
}

/// Read a stage's record; `None` when there is none or it does not parse (then the folder
/// is treated as another parameter set's).
pub fn read_stage(dir: &Path) -> Option<StageRecord> {
    let text = fsio::read_text(&dir.join(STAGE_FILE), 1 << 20).ok()?;
    serde_json::from_str::<StageRecord>(&text)
        .ok()
        .filter(|r| r.format == STAGE_FORMAT)
}

/// Write a stage's record atomically.
pub fn write_stage(dir: &Path, record: &StageRecord) -> Result<(), FileError> {
    let path = dir.join(STAGE_FILE);
    let text = serde_json::to_string_pretty(record).map_err(|e| FileError::Io {
        action: "serialise",
        path: path.clone(),
        source: std::io::Error::other(e),
    })?;
    fsio::write_atomic(&path, format!("{text}\n").as_bytes())
}

/// Remove everything in `dir` (a stage folder of the pipeline's work folder), keeping the
/// folder. Only called on folders the pipeline made: the work folder's own stage names.
pub fn clear_dir(dir: &Path) -> Result<(), FileError> {
    let io = |path: PathBuf, source| FileError::Io {
        action: "clear",
        path,
        source,
    };
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io(dir.to_path_buf(), e)),
    };
    for entry in entries {
        let entry = entry.map_err(|e| io(dir.to_path_buf(), e))?;
        let path = entry.path();
        // `file_type` does not follow links: a link is removed, never what it points at.
        let is_dir = entry.file_type().is_ok_and(|t| t.is_dir());
        let removed = if is_dir {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        removed.map_err(|e| io(path.clone(), e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_digest_changes_with_params_and_upstream() {
        let p = serde_json::json!({"count": 10});
        let a = stage_digest("pool", &p, &["x"]);
        assert_eq!(a, stage_digest("pool", &p, &["x"]));
        assert_ne!(
            a,
            stage_digest("pool", &serde_json::json!({"count": 11}), &["x"])
        );
        assert_ne!(a, stage_digest("pool", &p, &["y"]));
        assert_ne!(a, stage_digest("runs", &p, &["x"]));
    }

    #[test]
    fn records_round_trip_and_clearing_keeps_the_folder() {
        let dir = std::env::temp_dir().join(format!("vlamotor-stage-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("sub")).unwrap();
        std::fs::write(dir.join("sub/a.txt"), b"a").unwrap();
        let record = StageRecord {
            format: STAGE_FORMAT,
            stage: "pool".into(),
            digest: "d".into(),
            params: serde_json::json!({}),
            done: true,
            seconds: 1.5,
            summary: "40 scenes".into(),
        };
        write_stage(&dir, &record).unwrap();
        assert_eq!(read_stage(&dir), Some(record));
        clear_dir(&dir).unwrap();
        assert!(dir.is_dir());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        assert_eq!(read_stage(&dir), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
