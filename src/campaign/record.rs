//! Run records: what `vlamotor test` keeps of one test case (the scene,
//! the result with every sub-predicate, and what the policy said), one JSON file per case so
//! shards merge by copying files and an interrupted campaign resumes where it stopped.

use serde::{Deserialize, Serialize};

use super::episode::{Action, Episode};
use crate::sim::tasks::Predicate;
use crate::task::TaskKind;

/// Version of the [`RunRecord`] format.
pub const RECORD_FORMAT: u32 = 1;

/// The record of one test case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RunRecord {
    /// Must be [`RECORD_FORMAT`].
    pub format: u32,
    /// The case id (from the pool's index).
    pub id: String,
    /// The scene file, relative to the pool directory.
    pub scene: String,
    /// [`scene_digest`] of the scene file's text, so a record is never taken for the run of
    /// a different scene that reuses the name.
    pub scene_digest: String,
    /// The simulator's behaviour version ([`crate::sim::SIM_VERSION`]; 1 for records from
    /// before it was kept).
    #[serde(default = "first_sim_version")]
    pub sim_version: u32,
    /// The policy that ran.
    pub policy: String,
    /// Its version ([`super::episode::Policy::version`]).
    pub policy_version: String,
    /// The task.
    pub task: TaskKind,
    /// The instruction the policy was given.
    pub instruction: String,
    /// Success at the final step.
    pub success_final: bool,
    /// Success at some step.
    pub success_any: bool,
    /// Every sub-predicate at the final step.
    pub predicates: Vec<Predicate>,
    /// The failure, named by the first sub-predicate that does not hold (`null` on success).
    pub failure: Option<String>,
    /// Control steps run.
    pub steps: usize,
    /// Simulated seconds.
    pub duration_s: f64,
    /// Control steps whose target had no IK solution.
    pub ik_failures: usize,
    /// The policy's first action (its prediction on the initial observation).
    pub first_action: Option<Action>,
    /// The policy's latent on the initial observation, when it exposes one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_latent: Option<Vec<f32>>,
    /// The TCP position after every control step, metres, rounded to 0.1 mm.
    #[serde(default)]
    pub tcp_path: Vec<[f32; 3]>,
    /// The episode's trace beside the record ([`episode_file`]): the world at every
    /// control step and the final simulator state, which a repair starts from. `null` in
    /// records written before traces were kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub episode: Option<String>,
    /// The vlamotor version that wrote the record (absent in older records).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vlamotor: Option<String>,
    /// The build that wrote it ([`crate::build_info::BUILD_ID`]; absent in older records).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub build: Option<String>,
}

fn first_sim_version() -> u32 {
    1
}

/// The file name of case `id`'s episode trace, beside its record.
pub fn episode_file(id: &str) -> String {
    format!("{id}.episode.json")
}

/// The file name of case `id`'s error record.
pub fn error_file(id: &str) -> String {
    format!("{id}.error.json")
}

/// The file name of case `id`'s run record.
pub fn record_file(id: &str) -> String {
    format!("{id}.run.json")
}

/// Version of the trajectory-coverage definition ([`coverage_cells`]).
pub const COVERAGE_VERSION: u32 = 1;

/// Edge of a coverage cell, metres.
pub const COVERAGE_CELL: f32 = 0.05;

/// Trajectory coverage, version [`COVERAGE_VERSION`]: the workspace is cut into cubes of
/// [`COVERAGE_CELL`]; a record covers the cells its TCP path passes through, and a set of
/// records covers the union of theirs. The coverage of a selection is the share of the cells
/// the whole pool covers that the selection covers too. (VLATest's formula is not public;
/// this one is ours and versioned.)
pub fn coverage_cells(record: &RunRecord) -> std::collections::BTreeSet<(i32, i32, i32)> {
    record
        .tcp_path
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .map(|p| {
            let cell = |v: f32| (v / COVERAGE_CELL).floor().clamp(-1e6, 1e6) as i32;
            (cell(p[0]), cell(p[1]), cell(p[2]))
        })
        .collect()
}

impl RunRecord {
    /// The record of `episode`, run on case `id` from the scene file `scene` whose text has
    /// the digest `scene_digest`.
    pub fn new(
        id: &str,
        scene: &str,
        scene_digest: &str,
        instruction: &str,
        episode: &Episode,
    ) -> RunRecord {
        let failure = (!episode.report.success_final).then(|| {
            episode
                .report
                .predicates
                .iter()
                .find(|p| !p.holds)
                .map_or_else(|| "task-not-met".to_string(), |p| p.name.clone())
        });
        RunRecord {
            format: RECORD_FORMAT,
            id: id.to_string(),
            scene: scene.to_string(),
            scene_digest: scene_digest.to_string(),
            sim_version: crate::sim::SIM_VERSION,
            policy: episode.policy.clone(),
            policy_version: episode.policy_version.clone(),
            task: episode.report.kind,
            instruction: instruction.to_string(),
            success_final: episode.report.success_final,
            success_any: episode.report.success_any,
            predicates: episode.report.predicates.clone(),
            failure,
            steps: episode.steps,
            duration_s: episode.duration_s,
            ik_failures: episode.ik_failures,
            first_action: episode.trace.actions.first().copied(),
            first_latent: episode.first_latent.clone(),
            tcp_path: episode
                .tcp_path
                .iter()
                .map(|p| p.map(|v| (v * 1e4).round() / 1e4))
                .collect(),
            episode: Some(episode_file(id)),
            vlamotor: Some(crate::build_info::VERSION.to_string()),
            build: Some(crate::build_info::BUILD_ID.to_string()),
        }
    }

    /// Parse a record, refusing other format versions.
    pub fn from_json_str(text: &str) -> Result<RunRecord, String> {
        let record: RunRecord = serde_json::from_str(text).map_err(|e| e.to_string())?;
        if record.format != RECORD_FORMAT {
            return Err(format!(
                "record format {} is not {RECORD_FORMAT}, the one this vlamotor reads",
                record.format
            ));
        }
        Ok(record)
    }
}

/// A case that could not be run: the policy server did not serve it (refused, timed out,
/// answered with an error or with something malformed) or the simulator refused its scene.
/// It is not a failure of the policy: it lies beside the run records as
/// `RUNS/<id>.error.json` ([`error_file`]), is counted as `errored`, and the next run of
/// the campaign tries the case again (and removes this record when it succeeds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ErrorRecord {
    /// Must be [`RECORD_FORMAT`].
    pub format: u32,
    /// The case id.
    pub id: String,
    /// The scene file, relative to the pool directory.
    pub scene: String,
    /// The task.
    pub task: TaskKind,
    /// The policy.
    pub policy: String,
    /// Its version.
    pub policy_version: String,
    /// What went wrong: `policy` (the policy or its server) or `simulator` (the scene could
    /// not be simulated, rendered or judged).
    pub kind: String,
    /// The control step it happened at, when an episode was running.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<usize>,
    /// Why, in words (the server's address included).
    pub reason: String,
    /// The vlamotor version that wrote it.
    pub vlamotor: String,
    /// The build that wrote it.
    pub build: String,
}

impl ErrorRecord {
    /// Parse an error record, refusing other format versions.
    pub fn from_json_str(text: &str) -> Result<ErrorRecord, String> {
        let record: ErrorRecord = serde_json::from_str(text).map_err(|e| e.to_string())?;
        if record.format != RECORD_FORMAT {
            return Err(format!(
                "record format {} is not {RECORD_FORMAT}, the one this vlamotor reads",
                record.format
            ));
        }
        Ok(record)
    }
}

/// Every error record (`*.error.json`) in `dir`, sorted by id.
pub fn read_error_folder(dir: &std::path::Path) -> Result<Vec<ErrorRecord>, RunFolderError> {
    read_record_folder(dir, ".error.json", ErrorRecord::from_json_str, |r| &r.id)
}

/// What a runs folder holds: `RUNS/campaign.json`, written by `vlamotor test` before its
/// first record, so a report knows how many cases the campaign has.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CampaignInfo {
    /// Must be [`RECORD_FORMAT`].
    pub format: u32,
    /// The pool, as the command line named it.
    pub pool: String,
    /// Cases in the pool (all shards).
    pub pool_cases: usize,
    /// The policy under test.
    pub policy: String,
    /// Its version.
    pub policy_version: String,
    /// Digest of the pool's parameters and case list ([`pool_digest`]): a runs folder holds
    /// one pool's records (absent in folders written before it was kept).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pool_digest: Option<String>,
}

/// The digest that names a pool: its index's parameters and cases, whatever its folder is
/// called or wherever it was copied.
pub fn pool_digest(index: &crate::campaign::generate::PoolIndex) -> String {
    scene_digest(&serde_json::to_string(index).unwrap_or_default())
}

/// The file name of a runs folder's [`CampaignInfo`].
pub const CAMPAIGN_FILE: &str = "campaign.json";

/// Largest run record read.
pub const MAX_RECORD_BYTES: u64 = 64 << 20;

/// Why a folder of run records could not be read.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum RunFolderError {
    /// The folder cannot be listed.
    #[error("cannot read the runs folder {path}: {message}")]
    #[diagnostic(code(campaign::runs_folder))]
    Unreadable {
        /// The folder.
        path: String,
        /// What the system said.
        message: String,
    },
    /// A file is not a run record.
    #[error("{path}: not a run record: {message}")]
    #[diagnostic(
        code(campaign::bad_record),
        help(
            "run the campaign again with `vlamotor test`, or remove the file (`vlamotor schema --of record` is the format)"
        )
    )]
    BadRecord {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
    /// The folder holds no run record where some are needed.
    #[error("{path} holds no run records")]
    #[diagnostic(
        code(campaign::no_runs),
        help("make them with `vlamotor test POOL --policy learned -o RUNS`")
    )]
    Empty {
        /// The folder.
        path: String,
    },
    /// Two records of one case.
    #[error("{path} holds two records of case `{id}`: one run per case")]
    #[diagnostic(code(campaign::duplicate_record))]
    Duplicate {
        /// The folder.
        path: String,
        /// The case.
        id: String,
    },
}

/// The run records of `dir` ([`read_run_folder`]), refusing a folder without any: what a
/// stage that works on a campaign's records (selection, repair) reads.
pub fn read_nonempty_run_folder(dir: &std::path::Path) -> Result<Vec<RunRecord>, RunFolderError> {
    let records = read_run_folder(dir)?;
    if records.is_empty() {
        return Err(RunFolderError::Empty {
            path: dir.display().to_string(),
        });
    }
    Ok(records)
}

/// Every run record (`*.run.json`) in `dir`, sorted by id (so nothing depends on the file
/// system's listing order); two records of one case are refused.
pub fn read_run_folder(dir: &std::path::Path) -> Result<Vec<RunRecord>, RunFolderError> {
    read_record_folder(dir, ".run.json", RunRecord::from_json_str, |r| &r.id)
}

/// Every record whose file name ends in `suffix` in `dir`, parsed by `parse`, sorted by
/// `id`; two records of one id are refused.
pub fn read_record_folder<T>(
    dir: &std::path::Path,
    suffix: &str,
    parse: impl Fn(&str) -> Result<T, String>,
    id: impl Fn(&T) -> &str,
) -> Result<Vec<T>, RunFolderError> {
    let entries = std::fs::read_dir(dir).map_err(|e| RunFolderError::Unreadable {
        path: dir.display().to_string(),
        message: e.to_string(),
    })?;
    let mut records = Vec::new();
    for entry in entries.flatten() {
        let path = entry.path();
        if !path.to_string_lossy().ends_with(suffix) {
            continue;
        }
        let bad = |message: String| RunFolderError::BadRecord {
            path: path.display().to_string(),
            message,
        };
        let text =
            crate::fsio::read_text(&path, MAX_RECORD_BYTES).map_err(|e| bad(e.to_string()))?;
        records.push(parse(&text).map_err(bad)?);
    }
    records.sort_by(|a, b| id(a).cmp(id(b)));
    if let Some(pair) = records.windows(2).find(|w| id(&w[0]) == id(&w[1])) {
        return Err(RunFolderError::Duplicate {
            path: dir.display().to_string(),
            id: id(&pair[0]).to_string(),
        });
    }
    Ok(records)
}

/// A stable fingerprint of a scene file's text: 64-bit FNV-1a, in hex. Not cryptographic;
/// it tells a rerun whether a record belongs to this very scene.
pub fn scene_digest(text: &str) -> String {
    bytes_digest(text.as_bytes())
}

/// [`scene_digest`] of any bytes (a weights file's, say).
pub fn bytes_digest(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_digest_is_fnv1a_and_tells_texts_apart() {
        // FNV-1a 64 reference values.
        assert_eq!(scene_digest(""), "cbf29ce484222325");
        assert_eq!(scene_digest("a"), "af63dc4c8601ec8c");
        assert_ne!(scene_digest("{\"x\": 1}"), scene_digest("{\"x\": 2}"));
    }
}
