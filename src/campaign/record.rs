//! Run records: what `vlamotor test` keeps of one test case (DESIGN.md §Files: the scene,
//! the result with every sub-predicate, and what the policy said), one JSON file per case so
//! shards merge by copying files and an interrupted campaign resumes where it stopped.

use serde::{Deserialize, Serialize};

use super::episode::{Action, Episode};
use crate::sim::tasks::Predicate;
use crate::task::TaskKind;

/// Version of the [`RunRecord`] format.
pub const RECORD_FORMAT: u32 = 1;

/// The record of one test case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRecord {
    /// Must be [`RECORD_FORMAT`].
    pub format: u32,
    /// The case id (from the pool's index).
    pub id: String,
    /// The scene file, relative to the pool directory.
    pub scene: String,
    /// The policy that ran.
    pub policy: String,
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
}

impl RunRecord {
    /// The record of `episode`, run on case `id` from `scene`.
    pub fn new(id: &str, scene: &str, instruction: &str, episode: &Episode) -> RunRecord {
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
            policy: episode.policy.clone(),
            task: episode.report.kind,
            instruction: instruction.to_string(),
            success_final: episode.report.success_final,
            success_any: episode.report.success_any,
            predicates: episode.report.predicates.clone(),
            failure,
            steps: episode.steps,
            duration_s: episode.duration_s,
            ik_failures: episode.ik_failures,
            first_action: episode.actions.first().copied(),
            first_latent: episode.first_latent.clone(),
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
