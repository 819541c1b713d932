//! The whole loop in one call: demonstrations → the policy → a wide candidate pool → test →
//! select → repair → export → fine-tune → test again on unseen cases → report.
//!
//! Every stage writes its own folder under the work folder and calls the library entry
//! point the matching command uses (`campaign::pool::write_pool`, `run_pool`,
//! `campaign::selection`, `agent::folder`, `export::export`, `campaign::learned`), so the
//! pipeline is exactly the commands a user could type, and each stage is resumable the way
//! they are. [`stage`] decides which stages are complete for the same parameters and skips
//! them; [`assemble`] reads the folders back into the report.

pub mod assemble;
pub mod stage;

use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::json;

use crate::agent::folder::{FolderError, failures_to_repair, repair_failures};
use crate::agent::planner::Planner;
use crate::agent::repair::{DemoMode, RepairOptions, RepairStatus};
use crate::campaign::client::ClientOptions;
use crate::campaign::episode::{EpisodeOptions, Policy};
use crate::campaign::learned::{
    TrainOptions, TrainingLog, Weights, builtin_weights, train_episodes, write_dataset,
    write_trained,
};
use crate::campaign::policies::{PolicyBuildError, PolicySpec, read_weights};
use crate::campaign::pool::{
    CaseDone, Pool, PoolError, PoolRunOptions, Shard, run_pool, write_pool,
};
use crate::campaign::record::{RunFolderError, read_run_folder};
use crate::campaign::selection::{
    Evaluation, EvaluationRequest, RunInputs, SelectionError, evaluate,
};
use crate::campaign::{GenerateRequest, Profile};
use crate::export::convert::builtin_spec;
use crate::export::dataset::{ExportError, KeyMap};
use crate::export::{DatasetFormat, ExportOptions, export, training_episodes};
use crate::fsio::{self, FileError};
use crate::report::ReportError;
use crate::select::{self, Budget, Params, Request, SelectError, Strategy};
use crate::skills::Registry;
use crate::task::TaskKind;
use stage::{StageRecord, read_stage, stage_digest, write_stage};

/// The stage folders, in the order they run.
pub const STAGES: [&str; 12] = [
    "train-pool",
    "demos",
    "policy",
    "pool",
    "runs",
    "selection",
    "repairs",
    "export",
    "tuned",
    "unseen-pool",
    "before",
    "after",
];

/// The seed of the narrow pool the embedded policy was trained on: the demonstrations (the
/// original data, and the training set selection measures distances to) come from it.
pub const TRAIN_POOL_SEED: u64 = 100;

/// How big each part of a run is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Sizes {
    /// Narrow training-pool cases per task (the expert's demonstrations).
    pub train_per_task: usize,
    /// Wide candidate-pool cases per task.
    pub pool_per_task: usize,
    /// Wide unseen-pool cases per task (the test after fine-tuning).
    pub unseen_per_task: usize,
    /// Seeds per strategy when strategies are compared.
    pub repeats: u32,
}

impl Sizes {
    /// `--quick` (minutes on two cores) or the full run.
    pub fn new(quick: bool) -> Sizes {
        if quick {
            Sizes {
                train_per_task: 10,
                pool_per_task: 25,
                unseen_per_task: 25,
                repeats: 5,
            }
        } else {
            Sizes {
                train_per_task: 150,
                pool_per_task: 100,
                unseen_per_task: 100,
                repeats: 10,
            }
        }
    }
}

/// What one pipeline run does.
#[derive(Debug, Clone)]
pub struct PipelineOptions {
    /// The smaller sizes.
    pub quick: bool,
    /// The sizes (from `quick` unless overridden).
    pub sizes: Sizes,
    /// Seed of the candidate pool; the unseen pool uses `seed + 1`.
    pub seed: u64,
    /// The tasks.
    pub tasks: Vec<TaskKind>,
    /// Tests selected per task.
    pub budget: Budget,
    /// The policy under test.
    pub policy: PolicySpec,
    /// Options of a policy server's client.
    pub client: ClientOptions,
    /// The policy's training set (latents and actions, as `train-policy --dataset` writes
    /// it), needed for a policy server; the built-in policy's is made from the demos.
    pub train_set: Option<PathBuf>,
    /// Train the built-in policy from scratch on the demos for this many epochs, instead
    /// of using the embedded weights.
    pub train_epochs: Option<usize>,
    /// Fine-tuning: epochs and step size.
    pub finetune: TrainOptions,
    /// Parallel episodes in the test stages.
    pub jobs: NonZeroUsize,
    /// Repaired failures shown in full in the report.
    pub examples: usize,
    /// Stop after this stage (one of [`STAGES`]), without a report: to run a stage
    /// elsewhere (a Slurm array of `vlamotor test` into `WORK/runs`) and continue.
    pub stop_after: Option<&'static str>,
}

impl PipelineOptions {
    /// The defaults for `quick` or the full run.
    pub fn new(quick: bool) -> PipelineOptions {
        PipelineOptions {
            quick,
            sizes: Sizes::new(quick),
            seed: 1,
            tasks: TaskKind::ALL.to_vec(),
            budget: Budget::Percent(25.0),
            policy: PolicySpec::Learned,
            client: ClientOptions::default(),
            train_set: None,
            train_epochs: None,
            // The recipe that did least harm on a separate pool (README).
            finetune: TrainOptions {
                epochs: 2,
                learning_rate: 1e-4,
                ..TrainOptions::default()
            },
            jobs: NonZeroUsize::MIN,
            examples: 3,
            stop_after: None,
        }
    }
}

/// Why the pipeline stopped.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum PipelineError {
    /// A file could not be read or written.
    #[error(transparent)]
    #[diagnostic(transparent)]
    File(#[from] FileError),
    /// A pool could not be made or run.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Pool(#[from] PoolError),
    /// A runs folder does not read.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Runs(#[from] RunFolderError),
    /// The policy could not be built.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Policy(#[from] PolicyBuildError),
    /// Selection failed.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Selection(#[from] SelectionError),
    /// Selection's arrays or request are not usable.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Select(#[from] SelectError),
    /// The repair loop failed.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Repair(#[from] FolderError),
    /// The export failed.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Export(#[from] ExportError),
    /// The report could not be rendered.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Report(#[from] ReportError),
    /// A stage cannot do its work with these options or inputs.
    #[error("stage `{stage}`: {problem}")]
    #[diagnostic(code(pipeline::stage))]
    Stage {
        /// The stage.
        stage: &'static str,
        /// What is wrong, and what to do.
        problem: String,
    },
    /// A test stage stopped on errors (a policy server that went away).
    #[error("stage `{stage}` stopped: {why}")]
    #[diagnostic(
        code(pipeline::stopped),
        help(
            "start the policy server (or fix what the errors say) and run the same command again: finished stages and cases are kept"
        )
    )]
    Stopped {
        /// The stage.
        stage: &'static str,
        /// Why.
        why: String,
    },
}

/// What a stage does this time.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StageAction {
    /// First run.
    Run,
    /// An interrupted run with the same parameters, continued.
    Continue,
    /// Complete with the same parameters: skipped.
    Skip,
    /// Made with other parameters (or by another upstream): emptied and run again.
    Rerun,
}

/// What the pipeline tells its caller as it goes.
#[derive(Debug)]
pub enum Event<'a> {
    /// A stage starts (or is skipped): its name, what happens, and how many steps it has
    /// when known.
    Stage {
        /// The stage.
        name: &'a str,
        /// What happens.
        action: StageAction,
        /// Steps, when known.
        total: Option<u64>,
    },
    /// One step of the current stage.
    Step {
        /// What it was.
        label: &'a str,
        /// Whether it went wrong (an errored case).
        bad: bool,
    },
    /// A stage ended, or was found complete.
    Done {
        /// Its record.
        record: &'a StageRecord,
        /// It was complete before this run and kept.
        kept: bool,
    },
}

/// What a pipeline run produced.
#[derive(Debug, Clone)]
pub struct PipelineOutcome {
    /// Each stage's record, in order.
    pub stages: Vec<(StageRecord, StageAction)>,
    /// The report, unless the run stopped early.
    pub report: Option<ReportFiles>,
}

/// The report a complete run wrote.
#[derive(Debug, Clone)]
pub struct ReportFiles {
    /// `WORK/report.html`.
    pub html: PathBuf,
    /// `WORK/report.json`.
    pub json: PathBuf,
    /// The report itself.
    pub report: crate::report::PipelineReport,
}

/// What a stage does: given its folder and the event sink, its summary line.
type StageWork<'a> =
    dyn FnMut(&Path, &mut dyn FnMut(Event<'_>)) -> Result<String, PipelineError> + 'a;

/// Runs stages, skipping the complete ones.
struct Runner<'e> {
    work: PathBuf,
    events: &'e mut dyn FnMut(Event<'_>),
    stages: Vec<(StageRecord, StageAction)>,
    stop_after: Option<&'static str>,
    stopped: bool,
}

impl Runner<'_> {
    fn dir(&self, name: &str) -> PathBuf {
        self.work.join(name)
    }

    /// Run stage `name` with `params` after stages `upstream` unless it is complete;
    /// `work(dir, events)` does the work and returns the summary line. The stage's digest.
    fn stage(
        &mut self,
        name: &'static str,
        params: serde_json::Value,
        upstream: &[&str],
        total: Option<u64>,
        work: &mut StageWork<'_>,
    ) -> Result<String, PipelineError> {
        let dir = self.dir(name);
        let digest = stage_digest(name, &params, upstream);
        if self.stopped {
            return Ok(digest);
        }
        self.stopped = self.stop_after == Some(name);
        let previous = read_stage(&dir);
        let action = match &previous {
            Some(r) if r.digest == digest && r.done => StageAction::Skip,
            Some(r) if r.digest == digest => StageAction::Continue,
            Some(_) => StageAction::Rerun,
            // A folder without a record is not ours to empty: records put there by hand
            // (the shards of a Slurm array) are resumed, and foreign ones refused, by the
            // stage's own writer.
            None if dir.exists() => StageAction::Continue,
            None => StageAction::Run,
        };
        (self.events)(Event::Stage {
            name,
            action: action.clone(),
            total: (action != StageAction::Skip).then_some(total).flatten(),
        });
        if action == StageAction::Skip {
            if let Some(record) = previous {
                (self.events)(Event::Done {
                    record: &record,
                    kept: true,
                });
                self.stages.push((record, action));
            }
            return Ok(digest);
        }
        if action == StageAction::Rerun {
            stage::clear_dir(&dir)?;
        }
        fsio::create_dir_all(&dir)?;
        let mut record = StageRecord {
            format: stage::STAGE_FORMAT,
            stage: name.to_string(),
            digest: digest.clone(),
            params,
            done: false,
            seconds: 0.0,
            summary: String::new(),
        };
        write_stage(&dir, &record)?;
        let started = Instant::now();
        record.summary = work(&dir, &mut *self.events)?;
        record.seconds = (started.elapsed().as_secs_f64() * 100.0).round() / 100.0;
        record.done = true;
        write_stage(&dir, &record)?;
        (self.events)(Event::Done {
            record: &record,
            kept: false,
        });
        self.stages.push((record, action));
        Ok(digest)
    }
}

/// The tasks as names, for parameters.
fn task_names(tasks: &[TaskKind]) -> Vec<&'static str> {
    tasks.iter().map(|t| t.as_str()).collect()
}

/// Build `jobs` workers of `spec` (with `weights` for the built-in learned policy).
fn workers(
    spec: &PolicySpec,
    weights: Option<&Path>,
    client: &ClientOptions,
    jobs: NonZeroUsize,
) -> Result<Vec<Box<dyn Policy + Send>>, PipelineError> {
    (0..jobs.get())
        .map(|_| spec.build(weights, client).map_err(PipelineError::from))
        .collect()
}

/// Run `policies` over the pool in `pool_dir` into `out`; the summary line.
fn test_stage(
    stage: &'static str,
    pool_dir: &Path,
    policies: &mut [Box<dyn Policy + Send>],
    out: &Path,
    events: &mut dyn FnMut(Event<'_>),
) -> Result<String, PipelineError> {
    let pool = Pool::open(pool_dir)?;
    let options = PoolRunOptions {
        shard: Shard::ALL,
        episode: EpisodeOptions::default(),
        max_successes: None,
        max_errors: Some(5),
        force: false,
    };
    let run = run_pool(&pool, policies, out, &options, &mut |done| match done {
        CaseDone::Ran(r) => events(Event::Step {
            label: &format!("{} {}", r.id, if r.success_final { "ok" } else { "failed" }),
            bad: false,
        }),
        CaseDone::Resumed(r) => events(Event::Step {
            label: &format!("{} resumed", r.id),
            bad: false,
        }),
        CaseDone::Errored(e) => events(Event::Step {
            label: &format!("{} errored: {}", e.id, e.reason),
            bad: true,
        }),
    })?;
    if let Some(why) = run.stopped {
        return Err(PipelineError::Stopped { stage, why });
    }
    let passed = run.records.iter().filter(|r| r.success_final).count();
    let mut summary = format!("{passed} of {} cases succeeded", run.records.len());
    if run.resumed > 0 {
        summary.push_str(&format!(" ({} resumed)", run.resumed));
    }
    if !run.errored.is_empty() {
        summary.push_str(&format!(", {} errored", run.errored.len()));
    }
    Ok(summary)
}

/// Generate a pool into `dir`; the summary line.
fn pool_stage(
    dir: &Path,
    request: &GenerateRequest,
    events: &mut dyn FnMut(Event<'_>),
) -> Result<String, PipelineError> {
    let written = write_pool(dir, request, true, &mut |id| {
        events(Event::Step {
            label: id,
            bad: false,
        })
    })?;
    Ok(format!(
        "{} {} scenes (seed {})",
        written.index.cases.len(),
        request.profile,
        request.seed
    ))
}

/// The selection stage's file of picks.
pub const SELECTED_FILE: &str = "selected.json";
/// The selection stage's strategy comparison at the budget and over budgets.
pub const EVALUATION_FILE: &str = "evaluation.json";
/// Shares of the pool at which the strategies are compared for the curve, percent.
pub const CURVE_PERCENTS: [f64; 5] = [5.0, 10.0, 20.0, 30.0, 50.0];
/// Strategies the report compares.
pub const COMPARED: [Strategy; 3] = [Strategy::Vlamotor, Strategy::Uncertainty, Strategy::Random];

/// [`SELECTED_FILE`]: the tests the selection stage picked for repair.
#[derive(Debug, Clone, PartialEq, serde::Serialize, schemars::JsonSchema)]
pub struct SelectedFile {
    /// The strategy that picked them.
    pub strategy: Strategy,
    /// The budget of each task, as given (`50%`, `10`).
    pub budget_per_task: String,
    /// Every pick, tasks in order.
    pub selected: Vec<SelectedCase>,
    /// What each task's selection holds.
    pub per_task: Vec<TaskPicks>,
}

/// One picked test of [`SelectedFile`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, schemars::JsonSchema)]
pub struct SelectedCase {
    /// The case id.
    pub id: String,
    /// Its task.
    pub task: TaskKind,
    /// Its uncertainty U, the score it was picked by.
    pub uncertainty: f64,
}

/// One task's share of [`SelectedFile`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, schemars::JsonSchema)]
pub struct TaskPicks {
    /// The task.
    pub task: TaskKind,
    /// Its cases in the pool.
    pub candidates: usize,
    /// How many were picked.
    pub selected: usize,
    /// How many of those failed in the runs.
    pub failed: usize,
}

/// [`EVALUATION_FILE`]: the strategies compared at the budget and along the budget curve.
#[derive(Debug, Clone, PartialEq, serde::Serialize, schemars::JsonSchema)]
pub struct EvaluationFile {
    /// At the number of tests the selection picked.
    pub at_budget: Evaluation,
    /// At each of [`CURVE_PERCENTS`] the pool allows.
    pub curve: Vec<Evaluation>,
}

/// Select `budget` tests per task with the paper's strategy, and compare strategies over
/// the pool; writes [`SELECTED_FILE`] and [`EVALUATION_FILE`]. The summary line.
fn selection_stage(
    runs: &Path,
    train: &Path,
    tasks: &[TaskKind],
    budget: Budget,
    repeats: u32,
    out: &Path,
) -> Result<String, PipelineError> {
    let inputs = RunInputs::load(runs, train)?;
    let (train_samples, _) = inputs.samples()?;
    let mut selected = Vec::new();
    let mut per_task = Vec::new();
    for &task in tasks {
        let rows: Vec<usize> = (0..inputs.records.len())
            .filter(|&i| inputs.records[i].task == task)
            .collect();
        if rows.is_empty() {
            continue;
        }
        let (latents, predictions) = inputs.rows(&rows);
        let candidates = inputs.candidates_of(&latents, &predictions)?;
        let picks = select::select(
            &train_samples,
            &candidates,
            &Request {
                strategy: Strategy::Vlamotor,
                budget,
                params: Params::default(),
                seed: 0,
                threads: None,
            },
        )?;
        let ids: Vec<&str> = picks
            .picks
            .iter()
            .map(|p| inputs.records[rows[p.index]].id.as_str())
            .collect();
        let failed = picks
            .picks
            .iter()
            .filter(|p| !inputs.records[rows[p.index]].success_final)
            .count();
        per_task.push(TaskPicks {
            task,
            candidates: rows.len(),
            selected: ids.len(),
            failed,
        });
        selected.extend(picks.picks.iter().map(|p| SelectedCase {
            id: inputs.records[rows[p.index]].id.clone(),
            task,
            uncertainty: p.uncertainty,
        }));
    }
    let picked = selected.len();
    let failed: usize = per_task.iter().map(|t| t.failed).sum();
    write_json(
        &out.join(SELECTED_FILE),
        &SelectedFile {
            strategy: Strategy::Vlamotor,
            budget_per_task: budget.to_string(),
            selected,
            per_task,
        },
    )?;
    let compare = |budget: Budget| {
        evaluate(
            &inputs,
            &EvaluationRequest {
                strategies: COMPARED.to_vec(),
                budget,
                repeats,
                params: Params::default(),
                threads: None,
            },
        )
    };
    let at_budget = compare(Budget::Count(picked.max(1)))?;
    let mut curve = Vec::new();
    for percent in CURVE_PERCENTS {
        if Budget::Percent(percent)
            .resolve(inputs.records.len())
            .is_ok()
        {
            curve.push(compare(Budget::Percent(percent))?);
        }
    }
    write_json(
        &out.join(EVALUATION_FILE),
        &EvaluationFile { at_budget, curve },
    )?;
    Ok(format!(
        "{picked} tests selected ({} per task), {failed} of them failed",
        budget
    ))
}

/// Write `value` as pretty JSON, atomically.
fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), PipelineError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| FileError::Io {
        action: "serialise",
        path: path.to_path_buf(),
        source: std::io::Error::other(e),
    })?;
    fsio::write_atomic(path, format!("{text}\n").as_bytes())?;
    Ok(())
}

/// The weights file the `policy` stage writes.
pub const WEIGHTS_FILE: &str = "weights.json";
/// The training-set folder the `policy` stage writes (what selection measures against).
pub const DATASET_DIR: &str = "dataset";
/// The dataset folder the `export` stage writes.
pub const EXPORT_DIR: &str = "dataset";

/// The ids the selection stage picked that failed: what the repair stage repairs.
fn selected_failures(selection: &Path, runs: &Path) -> Result<Vec<String>, PipelineError> {
    let ids = crate::agent::folder::read_ids(&selection.join(SELECTED_FILE))?;
    let failed: std::collections::HashSet<String> = read_run_folder(runs)?
        .into_iter()
        .filter(|r| !r.success_final)
        .map(|r| r.id)
        .collect();
    Ok(ids.into_iter().filter(|id| failed.contains(id)).collect())
}

/// Run the whole loop in `work`, `planner` writing the repairs; `registry` is the skill
/// library they are checked against. Complete stages with the same parameters are skipped.
pub fn run_pipeline(
    work: &Path,
    options: &PipelineOptions,
    planner: &mut dyn Planner,
    registry: &Registry,
    events: &mut dyn FnMut(Event<'_>),
) -> Result<PipelineOutcome, PipelineError> {
    let builtin = options.policy == PolicySpec::Learned;
    if !builtin && options.train_set.is_none() {
        return Err(PipelineError::Stage {
            stage: "selection",
            problem: format!(
                "selection measures each candidate's latent against the policy's training set, \
                 and vlamotor cannot compute it for `{}`: pass --train-set DS (latents.npy, \
                 actions.npy and meta.json of the policy's training data)",
                options.policy
            ),
        });
    }
    if options.tasks.is_empty() {
        return Err(PipelineError::Stage {
            stage: "train-pool",
            problem: "no task to run: name at least one".into(),
        });
    }
    fsio::create_dir_all(work)?;
    let mut runner = Runner {
        work: work.to_path_buf(),
        events,
        stages: Vec::new(),
        stop_after: options.stop_after,
        stopped: false,
    };
    let sizes = options.sizes;
    let tasks = task_names(&options.tasks);
    let train_request = GenerateRequest {
        tasks: options.tasks.clone(),
        count: sizes.train_per_task,
        seed: TRAIN_POOL_SEED,
        profile: Profile::Narrow,
    };
    let n_train = (train_request.tasks.len() * train_request.count) as u64;
    let d_train_pool = runner.stage(
        "train-pool",
        json!({"tasks": tasks, "count": sizes.train_per_task, "seed": TRAIN_POOL_SEED,
               "profile": "narrow", "generator": crate::campaign::GENERATOR_VERSION}),
        &[],
        Some(n_train),
        &mut |dir, ev| pool_stage(dir, &train_request, ev),
    )?;
    let train_pool_dir = runner.dir("train-pool");
    let jobs = options.jobs;
    let d_demos = runner.stage(
        "demos",
        json!({"policy": "expert", "sim": crate::sim::SIM_VERSION}),
        &[&d_train_pool],
        Some(n_train),
        &mut |dir, ev| {
            let mut experts = workers(&PolicySpec::Expert, None, &ClientOptions::default(), jobs)?;
            test_stage("demos", &train_pool_dir, &mut experts, dir, ev)
        },
    )?;
    let demos_dir = runner.dir("demos");

    // The policy under test, and the training set selection measures against.
    let train_epochs = options.train_epochs;
    let d_policy = runner.stage(
        "policy",
        json!({"policy": options.policy.to_string(), "train_epochs": train_epochs,
               "train_set": options.train_set.as_ref().map(|p| p.display().to_string())}),
        &[&d_demos],
        None,
        &mut |dir, _| {
            if !builtin {
                return Ok(format!(
                    "{} (a server; its own training set)",
                    options.policy
                ));
            }
            let (episodes, counts) = training_episodes(std::slice::from_ref(&demos_dir))?;
            let weights: Weights = match train_epochs {
                None => builtin_weights().map_err(|problem| PipelineError::Stage {
                    stage: "policy",
                    problem: format!("the embedded weights: {problem}"),
                })?,
                Some(epochs) => {
                    let train = TrainOptions {
                        epochs,
                        ..TrainOptions::default()
                    };
                    let report =
                        train_episodes(&episodes, &train, None, &mut |_| {}).ok_or_else(|| {
                            PipelineError::Stage {
                                stage: "policy",
                                problem: "the expert solved no demonstration to learn from".into(),
                            }
                        })?;
                    let weights = report.weights.clone().ok_or_else(|| PipelineError::Stage {
                        stage: "policy",
                        problem: "training returned no weights".into(),
                    })?;
                    let sources: Vec<serde_json::Value> = counts.iter().map(|c| json!(c)).collect();
                    let log = TrainingLog {
                        weights: weights.fingerprint(),
                        init: None,
                        sources: &sources,
                        options: &train,
                        report: &report,
                    };
                    write_trained(&dir.join("trained.json"), &weights, &log, None)?;
                    weights
                }
            };
            let text = serde_json::to_string(&weights).map_err(|e| FileError::Io {
                action: "serialise",
                path: dir.join(WEIGHTS_FILE),
                source: std::io::Error::other(e),
            })?;
            fsio::write_atomic(&dir.join(WEIGHTS_FILE), format!("{text}\n").as_bytes())?;
            let flat: Vec<_> = episodes.iter().flatten().copied().collect();
            write_dataset(&dir.join(DATASET_DIR), &weights, &flat)?;
            Ok(format!(
                "{} weights {}; training set of {} samples from {} demonstrations",
                if train_epochs.is_some() {
                    "trained"
                } else {
                    "embedded"
                },
                weights.fingerprint(),
                flat.len(),
                episodes.len()
            ))
        },
    )?;
    let policy_dir = runner.dir("policy");
    let weights_path = builtin.then(|| policy_dir.join(WEIGHTS_FILE));
    let train_set = options
        .train_set
        .clone()
        .unwrap_or_else(|| policy_dir.join(DATASET_DIR));

    let pool_request = GenerateRequest {
        tasks: options.tasks.clone(),
        count: sizes.pool_per_task,
        seed: options.seed,
        profile: Profile::Wide,
    };
    let n_pool = (pool_request.tasks.len() * pool_request.count) as u64;
    let d_pool = runner.stage(
        "pool",
        json!({"tasks": tasks, "count": sizes.pool_per_task, "seed": options.seed,
               "profile": "wide", "generator": crate::campaign::GENERATOR_VERSION}),
        &[],
        Some(n_pool),
        &mut |dir, ev| pool_stage(dir, &pool_request, ev),
    )?;
    let pool_dir = runner.dir("pool");
    let client = &options.client;
    let policy_params = json!({"policy": options.policy.to_string(),
                               "client": format!("{client:?}"), "sim": crate::sim::SIM_VERSION});
    let d_runs = runner.stage(
        "runs",
        policy_params.clone(),
        &[&d_pool, &d_policy],
        Some(n_pool),
        &mut |dir, ev| {
            let mut policies = workers(&options.policy, weights_path.as_deref(), client, jobs)?;
            test_stage("runs", &pool_dir, &mut policies, dir, ev)
        },
    )?;
    let runs_dir = runner.dir("runs");

    let d_selection = runner.stage(
        "selection",
        json!({"budget": options.budget.to_string(), "repeats": sizes.repeats,
               "strategies": COMPARED, "curve": CURVE_PERCENTS}),
        &[&d_runs, &d_policy],
        None,
        &mut |dir, _| {
            selection_stage(
                &runs_dir,
                &train_set,
                &options.tasks,
                options.budget,
                sizes.repeats,
                dir,
            )
        },
    )?;
    let selection_dir = runner.dir("selection");

    let planner_name = planner.name();
    let to_repair = if runner.stopped {
        Vec::new()
    } else {
        selected_failures(&selection_dir, &runs_dir)?
    };
    let d_repairs = runner.stage(
        "repairs",
        json!({"planner": planner_name, "max_attempts": RepairOptions::default().max_attempts,
               "demos": "both", "sim": crate::sim::SIM_VERSION}),
        &[&d_selection],
        Some(to_repair.len() as u64),
        &mut |dir, ev| {
            let failures = failures_to_repair(&runs_dir, Some(&to_repair), Shard::ALL)?;
            let repair_options = RepairOptions {
                demos: DemoMode::Both,
                ..RepairOptions::default()
            };
            let run = repair_failures(
                &runs_dir,
                &failures,
                dir,
                &mut *planner,
                registry,
                &repair_options,
                &mut |r, resumed| {
                    let label = if resumed {
                        format!("{} resumed", r.id)
                    } else {
                        format!("{} {}", r.id, r.status.as_str())
                    };
                    ev(Event::Step {
                        label: &label,
                        bad: r.status == RepairStatus::Errored,
                    })
                },
            )?;
            let repaired = run
                .records
                .iter()
                .filter(|r| r.status == RepairStatus::Repaired)
                .count();
            Ok(format!(
                "{repaired} of {} selected failures repaired",
                run.records.len()
            ))
        },
    )?;
    let repairs_dir = runner.dir("repairs");

    let d_export = runner.stage(
        "export",
        json!({"format": "lerobot", "cameras": [], "sources": ["repairs", "demos"]}),
        &[&d_repairs, &d_demos],
        None,
        &mut |dir, ev| {
            let spec = builtin_spec(
                "vlamotor-pipeline",
                crate::campaign::episode::CONTROL_RATE,
                Vec::new(),
                KeyMap::lerobot(),
            );
            let report = export(
                &[repairs_dir.clone(), demos_dir.clone()],
                &dir.join(EXPORT_DIR),
                &ExportOptions {
                    format: DatasetFormat::Lerobot,
                    spec,
                    repair_segment_only: false,
                    replace: true,
                },
                &mut |episode| {
                    ev(Event::Step {
                        label: &episode.provenance.case_id,
                        bad: false,
                    })
                },
            )?;
            let by_kind: Vec<String> = report
                .by_kind
                .iter()
                .map(|(k, n)| format!("{n} {k}"))
                .collect();
            Ok(format!(
                "LeRobot dataset of {} episodes ({}), {} frames",
                report.summary.episodes,
                by_kind.join(", "),
                report.summary.frames
            ))
        },
    )?;
    let export_dir = runner.dir("export").join(EXPORT_DIR);

    let finetune = options.finetune;
    let d_tuned = runner.stage(
        "tuned",
        json!({"options": finetune, "policy": options.policy.to_string()}),
        &[&d_export, &d_policy],
        None,
        &mut |dir, _| {
            let Some(weights_path) = &weights_path else {
                return Ok(format!(
                    "not fine-tuned: vlamotor trains only its built-in policy; train `{}` on {}",
                    options.policy,
                    export_dir.display()
                ));
            };
            let init = read_weights(weights_path)?;
            let (episodes, counts) = training_episodes(std::slice::from_ref(&export_dir))?;
            let report = train_episodes(&episodes, &finetune, Some(&init), &mut |_| {})
                .ok_or_else(|| PipelineError::Stage {
                    stage: "tuned",
                    problem: "the exported dataset has no episode to learn from".into(),
                })?;
            let weights = report.weights.clone().ok_or_else(|| PipelineError::Stage {
                stage: "tuned",
                problem: "training returned no weights".into(),
            })?;
            let sources: Vec<serde_json::Value> = counts.iter().map(|c| json!(c)).collect();
            let log = TrainingLog {
                weights: weights.fingerprint(),
                init: Some(weights_path.display().to_string()),
                sources: &sources,
                options: &finetune,
                report: &report,
            };
            write_trained(&dir.join(WEIGHTS_FILE), &weights, &log, None)?;
            Ok(format!(
                "fine-tuned {} on {} episodes for {} epochs: weights {}",
                init.fingerprint(),
                report.train_episodes + report.validation_episodes,
                finetune.epochs,
                weights.fingerprint()
            ))
        },
    )?;
    let tuned_weights = runner.dir("tuned").join(WEIGHTS_FILE);

    let unseen_request = GenerateRequest {
        seed: options.seed.wrapping_add(1),
        count: sizes.unseen_per_task,
        ..pool_request.clone()
    };
    let n_unseen = (unseen_request.tasks.len() * unseen_request.count) as u64;
    let d_unseen = runner.stage(
        "unseen-pool",
        json!({"tasks": tasks, "count": sizes.unseen_per_task, "seed": unseen_request.seed,
               "profile": "wide", "generator": crate::campaign::GENERATOR_VERSION}),
        &[],
        Some(n_unseen),
        &mut |dir, ev| {
            let summary = pool_stage(dir, &unseen_request, ev)?;
            // Unseen means unseen: no scene of the candidate pool comes back.
            let seen: std::collections::HashSet<String> = read_run_folder(&runs_dir)?
                .into_iter()
                .map(|r| r.scene_digest)
                .collect();
            let unseen = Pool::open(dir)?;
            for case in &unseen.index.cases {
                if seen.contains(&unseen.scene(case)?.digest) {
                    return Err(PipelineError::Stage {
                        stage: "unseen-pool",
                        problem: format!("case `{}` is a scene of the candidate pool", case.id),
                    });
                }
            }
            Ok(summary)
        },
    )?;
    let unseen_dir = runner.dir("unseen-pool");
    let _ = runner.stage(
        "before",
        policy_params.clone(),
        &[&d_unseen, &d_policy],
        Some(n_unseen),
        &mut |dir, ev| {
            let mut policies = workers(&options.policy, weights_path.as_deref(), client, jobs)?;
            test_stage("before", &unseen_dir, &mut policies, dir, ev)
        },
    )?;
    let _ = runner.stage(
        "after",
        policy_params,
        &[&d_unseen, &d_tuned],
        Some(n_unseen),
        &mut |dir, ev| {
            if weights_path.is_none() {
                return Ok("not run: the policy was not fine-tuned".into());
            }
            let mut policies = workers(&options.policy, Some(&tuned_weights), client, jobs)?;
            test_stage("after", &unseen_dir, &mut policies, dir, ev)
        },
    )?;

    let stages = runner.stages;
    if runner.stopped && options.stop_after != Some("after") {
        return Ok(PipelineOutcome {
            stages,
            report: None,
        });
    }
    let report = assemble::assemble(work, options, &planner_name, &stages)?;
    let (html, json_path) = assemble::write_report(work, &report)?;
    Ok(PipelineOutcome {
        stages,
        report: Some(ReportFiles {
            html,
            json: json_path,
            report: report.report,
        }),
    })
}
