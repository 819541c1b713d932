//! The pipeline report's data: what `report.json` holds and `report.html` shows.
//!
//! Plain data, filled by the pipeline and read back by tools; every field is serialised, so
//! renaming one breaks readers of older reports. Counts are plain numbers; rates and shares
//! are fractions in [0, 1] (the renderer shows them as percentages).

use serde::{Deserialize, Serialize};

/// Everything one pipeline run reports, section by section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct PipelineReport {
    /// The vlamotor version that wrote the report.
    pub vlamotor: String,
    /// The build id (commit and build date) of that binary.
    pub build: String,
    /// Whether the run used the reduced `--quick` sizes.
    pub quick: bool,
    /// Run parameters as name/value pairs, in display order (policy, planner, seed, tasks,
    /// budget, pool sizes...).
    pub params: Vec<(String, String)>,
    /// The pipeline's stages in the order they ran.
    pub stages: Vec<StageInfo>,
    /// Test selection, if the run got that far.
    pub selection: Option<SelectionSection>,
    /// Repair of the selected failures, if the run got that far.
    pub repair: Option<RepairSection>,
    /// Fine-tuning on the repaired data and the test on unseen cases, if it ran.
    pub fine_tuning: Option<FineTuningSection>,
    /// Repaired failures shown in full (abstraction, pictures, program).
    pub examples: Vec<Example>,
}

/// One stage of the pipeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct StageInfo {
    /// The stage's name (`generate`, `test`, `select`, ...).
    pub name: String,
    /// `ran` when it ran in this invocation, `resumed` when its output was reused.
    pub status: String,
    /// Wall-clock seconds it took (0 for a resumed stage).
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub seconds: f64,
    /// One line saying what it produced.
    pub summary: String,
}

/// A mean and standard deviation over repeated runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Stat {
    /// The mean.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub mean: f64,
    /// The standard deviation (0 for a single run).
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub std: f64,
}

/// How the tests to repair were chosen and how the strategies compare.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct SelectionSection {
    /// Candidate tests in the pool.
    pub pool: usize,
    /// How many of them fail.
    pub pool_failures: usize,
    /// Tests selected.
    pub budget: usize,
    /// Seeds each strategy was repeated over.
    pub repeats: u32,
    /// The paper's strategy's actual selection, per task.
    pub per_task: Vec<TaskSelection>,
    /// Every strategy's figures at `budget`, over `repeats` seeds.
    pub strategies: Vec<StrategyFigures>,
    /// Failure rate of the selection against the budget, per strategy.
    pub curve: Vec<CurvePoint>,
    /// The latents projected to two dimensions, one point per training sample or candidate.
    pub projection: Vec<ProjectedPoint>,
    /// How the projection was made, e.g. "PCA of the latents; axes explain 41 % and 22 %".
    pub projection_note: String,
}

/// One task's share of the selection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct TaskSelection {
    /// The task.
    pub task: String,
    /// Candidates of this task in the pool.
    pub candidates: usize,
    /// How many of them were selected.
    pub selected: usize,
    /// How many of the selected ones fail.
    pub failed: usize,
}

/// One strategy's figures at the report's budget.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct StrategyFigures {
    /// The strategy's name.
    pub strategy: String,
    /// Share of the selected tests that fail.
    pub failure_rate: Stat,
    /// Share of the pool's failure kinds the selection reaches.
    pub coverage: Stat,
}

/// One point of the failure-rate-versus-budget curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct CurvePoint {
    /// The strategy's name.
    pub strategy: String,
    /// Tests selected.
    pub budget: usize,
    /// Share of them that fail.
    pub failure_rate: Stat,
}

/// One sample in the 2-D projection of the latents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ProjectedPoint {
    /// First coordinate.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub x: f64,
    /// Second coordinate.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub y: f64,
    /// A training sample (not a candidate).
    pub training: bool,
    /// A candidate whose test fails.
    pub failed: bool,
    /// A candidate that was selected.
    pub selected: bool,
}

/// How the selected failures were repaired.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RepairSection {
    /// The planner that wrote the repair programs.
    pub planner: String,
    /// Failed cases given to the repair loop.
    pub cases: usize,
    /// Cases repaired (program checked, simulated and successful).
    pub repaired: usize,
    /// Cases whose attempts all failed.
    pub failed: usize,
    /// Cases no program can repair from their final state.
    pub unrecoverable: usize,
    /// Cases that stopped on an error (planner or I/O), not on a failed attempt.
    pub errored: usize,
    /// `repaired` as a share of the recoverable cases; `None` when none was recoverable.
    pub repaired_share: Option<f64>,
    /// Repaired cases by the attempt that succeeded: `"1"` → n, `"2"` → n, ...
    pub attempts: Vec<(String, usize)>,
    /// Runtime error signals seen in failed attempts, by kind.
    pub by_error_signal: Vec<(String, usize)>,
    /// Why cases were unrecoverable, by reason.
    pub unrecoverable_reasons: Vec<(String, usize)>,
    /// The same counts per task.
    pub by_task: Vec<TaskRepair>,
}

/// One task's repair counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct TaskRepair {
    /// The task.
    pub task: String,
    /// Cases of this task.
    pub cases: usize,
    /// How many were repaired.
    pub repaired: usize,
    /// How many were unrecoverable.
    pub unrecoverable: usize,
}

/// The policy fine-tuned on the repaired data, tested before and after on unseen cases.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct FineTuningSection {
    /// Unseen test cases both policies ran.
    pub unseen_cases: usize,
    /// The policy before fine-tuning.
    pub policy_before: String,
    /// The policy after fine-tuning.
    pub policy_after: String,
    /// Original (successful) episodes in the training data.
    pub original_episodes: usize,
    /// Repaired episodes added to it.
    pub repaired_episodes: usize,
    /// Training epochs.
    pub epochs: usize,
    /// Passes before and after, per task.
    pub per_task: Vec<TaskBeforeAfter>,
}

/// One task's result before and after fine-tuning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct TaskBeforeAfter {
    /// The task.
    pub task: String,
    /// Unseen cases of this task.
    pub cases: usize,
    /// Cases the policy passed before fine-tuning.
    pub passed_before: usize,
    /// Cases it passed after.
    pub passed_after: usize,
}

/// One repaired failure, shown in full.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Example {
    /// The test case's id.
    pub id: String,
    /// Its task.
    pub task: String,
    /// The instruction the policy was given.
    pub instruction: String,
    /// The failure abstraction's causal relations (shown above the pictures).
    pub causal_relations: Vec<String>,
    /// The repair program's text (shown under the pictures).
    pub program: String,
    /// Key into the images map: the failed episode's contact sheet (PNG).
    pub failed_sheet: String,
    /// Key into the images map: the repaired episode's contact sheet (PNG).
    pub repaired_sheet: String,
}

/// Read a number that [`super::to_json`] may have written as `null` (JSON has no NaN or
/// infinity, and serde_json writes them as `null`), so a report with a non-finite figure
/// still reads back.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}
