//! The repair loop for one failed test case: abstract → plan → check (diagnostics back to
//! the planner, at most `max_fixes` times) → run from the failure's final state → on
//! failure, the error signal, the state deviation and a fresh image go into the next plan,
//! up to `max_attempts`. A repaired case's program is converted to the policy's action
//! space and replayed through the closed-loop episode ([`super::trajectory`]); the replay's
//! trace is the demonstration.
//!
//! Every attempt starts from the failure's final state, so each program is a whole repair
//! of that failure; the feedback says what the previous one did. A case whose state cannot
//! be repaired (object off the table, out of reach, lying on its side) is `unrecoverable`
//! with the reason and no planner is asked; a planner that cannot be reached makes the case
//! `errored`, which a later run tries again.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::abstraction::{Abstraction, AbstractionError, abstract_episode};
use super::planner::{AttemptFeedback, PlanContext, Planner, PlannerError, PlannerReply, Tokens};
use super::trajectory::{replay, to_policy_actions};
use crate::campaign::record::{RunFolderError, RunRecord};
use crate::campaign::trace::EpisodeTrace;
use crate::check::vlm::{VlmOptions, vlm_check};
use crate::check::{CheckOptions, CheckedProgram};
use crate::diag::render::{Source, render_prompt, to_json};
use crate::exec::feedback::ErrorSignal;
use crate::exec::frames::{Filmer, Moment, Viewpoint};
use crate::exec::run::{RunOptions, run_program};
use crate::lang::Form;
use crate::render::{CameraView, PinholeCamera, RenderOptions};
use crate::robot::Robot;
use crate::scene::{Scene, TaskSpec};
use crate::sim::{SimState, TaskReport};
use crate::skills::Registry;

/// Version of the [`RepairRecord`] format.
pub const REPAIR_FORMAT: u32 = 1;

/// Size of the image a planner is shown, pixels.
pub const IMAGE_SIZE: u32 = 224;

/// Which demonstrations a repaired case keeps.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum DemoMode {
    /// The repair itself, from the failure's final state.
    #[default]
    FromFailure,
    /// The successful program replayed from the scene's start: a clean demonstration.
    FromStart,
    /// Both.
    Both,
}

impl DemoMode {
    /// The stable spelling (`from-failure`, `from-start`, `both`).
    pub fn as_str(self) -> &'static str {
        match self {
            DemoMode::FromFailure => "from-failure",
            DemoMode::FromStart => "from-start",
            DemoMode::Both => "both",
        }
    }

    fn keeps_failure(self) -> bool {
        matches!(self, DemoMode::FromFailure | DemoMode::Both)
    }

    fn keeps_start(self) -> bool {
        matches!(self, DemoMode::FromStart | DemoMode::Both)
    }
}

/// Options of the loop.
#[derive(Debug, Clone, Copy)]
pub struct RepairOptions {
    /// Programs run per case at most.
    pub max_attempts: usize,
    /// Corrections asked per attempt when an answer does not check.
    pub max_fixes: usize,
    /// Which demonstrations to keep.
    pub demos: DemoMode,
    /// Ask the planner's model to write the failure abstraction (the ground truth is the
    /// default, and the fallback when its answer does not validate).
    pub model_abstraction: bool,
}

impl Default for RepairOptions {
    fn default() -> Self {
        RepairOptions {
            max_attempts: 3,
            max_fixes: 2,
            demos: DemoMode::FromFailure,
            model_abstraction: false,
        }
    }
}

/// How a case ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum RepairStatus {
    /// A program succeeded.
    Repaired,
    /// Every attempt failed.
    Failed,
    /// The failure's state cannot be repaired by the arm.
    Unrecoverable,
    /// The planner could not be reached (server errors, budget); run again later.
    Errored,
}

impl RepairStatus {
    /// The stable spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            RepairStatus::Repaired => "repaired",
            RepairStatus::Failed => "failed",
            RepairStatus::Unrecoverable => "unrecoverable",
            RepairStatus::Errored => "errored",
        }
    }
}

/// One answer and its check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Exchange {
    /// The messages sent (image bytes replaced by their digest).
    pub messages: Vec<serde_json::Value>,
    /// The raw answer.
    pub answer: String,
    /// The answer was cut off.
    pub truncated: bool,
    /// It checked.
    pub ok: bool,
    /// The checker's diagnostics (JSON form).
    pub diagnostics: Vec<serde_json::Value>,
    /// Requests sent.
    pub requests: u32,
    /// Tokens, when reported.
    pub tokens: Option<TokensRecord>,
}

/// Token counts in a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct TokensRecord {
    /// Prompt tokens.
    pub prompt: u64,
    /// Completion tokens.
    pub completion: u64,
}

impl From<Tokens> for TokensRecord {
    fn from(t: Tokens) -> TokensRecord {
        TokensRecord {
            prompt: t.prompt,
            completion: t.completion,
        }
    }
}

/// What a run of a program reported, for the record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RunOutcome {
    /// The program succeeded.
    pub success: bool,
    /// Per step: skill and status.
    pub steps: Vec<(String, String)>,
    /// The checker at the end.
    pub checker: Option<TaskReport>,
    /// The error signal.
    pub error_signal: Option<SignalRecord>,
    /// Where the world ended.
    pub state_deviation: Option<serde_json::Value>,
    /// Simulated seconds.
    pub duration_s: f64,
}

/// An error signal in a record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct SignalRecord {
    /// `grasp-missed`, `placement-misaligned`, …
    pub kind: String,
    /// 1-based step.
    pub step: usize,
    /// The sentence.
    pub message: String,
}

impl From<&ErrorSignal> for SignalRecord {
    fn from(e: &ErrorSignal) -> SignalRecord {
        SignalRecord {
            kind: e.kind.as_str().to_string(),
            step: e.step,
            message: e.message.clone(),
        }
    }
}

/// One attempt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Attempt {
    /// 1-based.
    pub index: usize,
    /// The planner's answers: the first, then each correction.
    pub exchanges: Vec<Exchange>,
    /// The program that ran, canonical DSL (`null` when no answer checked).
    pub program: Option<String>,
    /// What the run reported.
    pub run: Option<RunOutcome>,
    /// The planner failed with this.
    pub planner_error: Option<String>,
    /// Wall time of the attempt, milliseconds (planning, checking, simulating).
    pub wall_ms: f64,
}

/// A demonstration kept from a repaired case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Demo {
    /// `from-failure` or `from-start`.
    pub origin: DemoMode,
    /// The trace file beside the record.
    pub file: String,
    /// Control steps.
    pub steps: usize,
}

/// The record of one repaired (or not) case: `REPAIRS/<id>.repair.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RepairRecord {
    /// Must be [`REPAIR_FORMAT`].
    pub format: u32,
    /// The case id.
    pub id: String,
    /// The scene file (relative to its pool).
    pub scene: String,
    /// Digest of the scene text.
    pub scene_digest: String,
    /// The task.
    pub task: TaskSpec,
    /// The planner (`builtin`, `openai:MODEL`).
    pub planner: String,
    /// The simulator's behaviour version ([`crate::sim::SIM_VERSION`]).
    pub sim_version: u32,
    /// The policy whose failure this repairs, and its version.
    pub policy: String,
    /// The policy's version.
    pub policy_version: String,
    /// The object in the hand when the repair starts (its program is checked so).
    pub holding: Option<String>,
    /// How it ended.
    pub status: RepairStatus,
    /// Why (unrecoverable, errored, failed).
    pub reason: Option<String>,
    /// The failure's abstraction (the one the planner was given).
    pub abstraction: Abstraction,
    /// Who wrote it: `ground-truth`, or `model` (`--abstraction vlm`).
    pub abstraction_source: String,
    /// The model's abstraction answer, when one was asked for.
    pub abstraction_exchange: Option<Exchange>,
    /// Why the model's abstraction was not used, when it was not.
    pub abstraction_note: Option<String>,
    /// Every attempt.
    pub attempts: Vec<Attempt>,
    /// The successful program (canonical DSL), also written as `<id>.repair`.
    pub program: Option<String>,
    /// The replay of the converted actions from the failure succeeded (it proves the
    /// trajectory in the policy's action space).
    pub replay_success: Option<bool>,
    /// Demonstrations kept.
    pub demos: Vec<Demo>,
    /// Wall time of the whole case, milliseconds.
    pub wall_ms: f64,
}

impl RepairRecord {
    /// Parse a record, refusing other format versions.
    pub fn from_json_str(text: &str) -> Result<RepairRecord, String> {
        let record: RepairRecord = serde_json::from_str(text).map_err(|e| e.to_string())?;
        if record.format != REPAIR_FORMAT {
            return Err(format!(
                "repair record format {} is not {REPAIR_FORMAT}, the one this vlamotor reads",
                record.format
            ));
        }
        Ok(record)
    }
}

/// A failed case to repair.
#[derive(Debug, Clone, Copy)]
pub struct Case<'a> {
    /// The scene.
    pub scene: &'a Scene,
    /// Its run record.
    pub record: &'a RunRecord,
    /// Its episode trace.
    pub trace: &'a EpisodeTrace,
}

/// What a repaired case produced besides its record.
#[derive(Debug, Clone, PartialEq)]
pub struct RepairOutput {
    /// The record.
    pub record: RepairRecord,
    /// Demonstrations (origin, trace), in the order of `record.demos`.
    pub traces: Vec<(DemoMode, EpisodeTrace)>,
}

/// Why a case could not be worked on at all.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum RepairError {
    /// The record's scene has no task.
    #[error("case `{0}`: the scene has no task")]
    #[diagnostic(code(agent::no_task))]
    NoTask(String),
    /// The trace does not fit the scene.
    #[error("case `{id}`: {source}")]
    #[diagnostic(code(agent::abstraction))]
    Abstraction {
        /// The case.
        id: String,
        /// Why.
        source: AbstractionError,
    },
}

/// The abstraction of a recorded case.
pub fn abstract_case(case: &Case<'_>) -> Result<Abstraction, RepairError> {
    let id = &case.record.id;
    let task = case
        .scene
        .task
        .as_ref()
        .ok_or_else(|| RepairError::NoTask(id.clone()))?;
    let failing = crate::sim::tasks::failing(&case.record.predicates);
    abstract_episode(
        case.scene,
        task,
        case.trace,
        case.record.success_final,
        &failing,
    )
    .map_err(|source| RepairError::Abstraction {
        id: id.clone(),
        source,
    })
}

/// The scene camera's view of `state`, as PNG (`None` when it cannot be rendered).
pub fn scene_image(scene: &Scene, state: &SimState) -> Option<Vec<u8>> {
    let camera = PinholeCamera::view(CameraView::Scene, scene, IMAGE_SIZE, IMAGE_SIZE).ok()?;
    let filmer = Filmer::new(
        scene,
        Some(Robot::panda()),
        Viewpoint::Fixed(camera),
        RenderOptions {
            threads: 1,
            ..RenderOptions::default()
        },
    );
    filmer
        .frame(&Moment::from_state(state))
        .ok()?
        .rgb
        .to_png()
        .ok()
}

/// The canonical DSL of a checked program.
pub fn program_text(program: &CheckedProgram, registry: &Registry) -> String {
    let json = program.to_json().to_string();
    let read = crate::check::input::read_program(&json, Form::Json);
    match read.program {
        Some(p) => crate::lang::printer::to_dsl(&p, registry),
        None => json,
    }
}

fn exchange(reply: &PlannerReply, ok: bool, diagnostics: Vec<serde_json::Value>) -> Exchange {
    Exchange {
        messages: reply.messages.clone(),
        answer: reply.text.clone(),
        truncated: reply.truncated,
        ok,
        diagnostics,
        requests: reply.requests,
        tokens: reply.tokens.map(TokensRecord::from),
    }
}

fn round_ms(start: Instant) -> f64 {
    (start.elapsed().as_secs_f64() * 1e4).round() / 10.0
}

/// Repair one failed case with `planner`.
pub fn repair_case(
    case: &Case<'_>,
    scene_file: &str,
    planner: &mut dyn Planner,
    registry: &Registry,
    options: &RepairOptions,
) -> Result<RepairOutput, RepairError> {
    let started = Instant::now();
    let abstraction = abstract_case(case)?;
    let task = abstraction.task.clone();
    let trace = case.trace;
    let mut record = RepairRecord {
        format: REPAIR_FORMAT,
        id: case.record.id.clone(),
        scene: scene_file.to_string(),
        scene_digest: case.record.scene_digest.clone(),
        task: task.clone(),
        planner: planner.name(),
        sim_version: crate::sim::SIM_VERSION,
        policy: case.record.policy.clone(),
        policy_version: case.record.policy_version.clone(),
        holding: None,
        status: RepairStatus::Failed,
        reason: None,
        abstraction: abstraction.clone(),
        abstraction_source: "ground-truth".to_string(),
        abstraction_exchange: None,
        abstraction_note: None,
        attempts: Vec::new(),
        program: None,
        replay_success: None,
        demos: Vec::new(),
        wall_ms: 0.0,
    };
    let mut traces = Vec::new();
    if !abstraction.recoverability.recoverable {
        record.status = RepairStatus::Unrecoverable;
        record.reason = abstraction.recoverability.reason.clone();
        record.wall_ms = round_ms(started);
        return Ok(RepairOutput { record, traces });
    }
    let last = trace.frames.last();
    let holding = trace
        .object_index(&task.object)
        .filter(|i| last.is_some_and(|f| f.grasped.contains(i)))
        .map(|_| task.object.clone());
    record.holding = holding.clone();
    let check = VlmOptions {
        check: CheckOptions {
            scene: Some(case.scene),
            task: None,
            holding: holding.as_deref(),
        },
        strict: false,
    };
    let mut image = planner
        .wants_image()
        .then(|| scene_image(case.scene, &trace.final_state))
        .flatten();
    let mut abstraction = abstraction;
    if options.model_abstraction {
        let context = PlanContext {
            scene: case.scene,
            task: &task,
            registry,
            abstraction: &abstraction,
            holding: holding.as_deref(),
            image_png: image.as_deref(),
            attempt: 0,
            previous: None,
        };
        match planner.abstract_failure(&context) {
            None => {
                record.abstraction_note =
                    Some("this planner writes no abstraction; the ground truth is used".into())
            }
            Some(Err(e)) => {
                record.abstraction_note = Some(format!("{e}; the ground truth is used"))
            }
            Some(Ok(reply)) => {
                let checked = abstraction.with_model_parts(&reply.text, case.scene);
                record.abstraction_exchange = Some(exchange(&reply, checked.is_ok(), Vec::new()));
                match checked {
                    Ok(model) => {
                        abstraction = model;
                        record.abstraction = abstraction.clone();
                        record.abstraction_source = "model".into();
                    }
                    Err(e) => {
                        record.abstraction_note = Some(format!(
                            "the model's abstraction does not validate ({e}); the ground truth is used"
                        ))
                    }
                }
            }
        }
    }
    let mut previous: Option<AttemptFeedback> = None;
    for index in 1..=options.max_attempts.max(1) {
        let attempt_start = Instant::now();
        let context = PlanContext {
            scene: case.scene,
            task: &task,
            registry,
            abstraction: &abstraction,
            holding: holding.as_deref(),
            image_png: image.as_deref(),
            attempt: index,
            previous: previous.as_ref(),
        };
        let mut attempt = Attempt {
            index,
            exchanges: Vec::new(),
            program: None,
            run: None,
            planner_error: None,
            wall_ms: 0.0,
        };
        let mut reply = planner.plan(&context);
        let mut checked = None;
        let mut last_answer = String::new();
        let mut last_diagnostics = None;
        for fix in 0..=options.max_fixes {
            let r = match reply {
                Ok(r) => r,
                Err(e) => {
                    attempt.planner_error = Some(e.to_string());
                    let errored = matches!(e, PlannerError::Server(_) | PlannerError::Budget(_));
                    attempt.wall_ms = round_ms(attempt_start);
                    record.attempts.push(attempt);
                    if errored {
                        record.status = RepairStatus::Errored;
                        record.reason = Some(e.to_string());
                        record.wall_ms = round_ms(started);
                        return Ok(RepairOutput { record, traces });
                    }
                    record.reason = Some(e.to_string());
                    record.wall_ms = round_ms(started);
                    return Ok(RepairOutput { record, traces });
                }
            };
            let verdict = vlm_check(&r.text, registry, &check);
            let source = Source {
                name: "answer",
                text: &verdict.source_text,
            };
            let diagnostics: Vec<serde_json::Value> = verdict
                .report
                .diagnostics
                .iter()
                .map(|d| serde_json::to_value(to_json(d, Some(source))).unwrap_or_default())
                .collect();
            let ok = verdict.report.ok() && !r.truncated;
            attempt.exchanges.push(exchange(&r, ok, diagnostics));
            last_answer = r.text.clone();
            if ok {
                checked = verdict.report.program;
                break;
            }
            let mut prompt = render_prompt(&verdict.report.diagnostics, Some(source));
            if r.truncated {
                prompt = format!(
                    "The answer was cut off before it ended. Return the complete program, shorter if needed.\n{prompt}"
                );
            }
            last_diagnostics = Some(prompt.clone());
            if fix == options.max_fixes {
                break;
            }
            reply = planner.fix(&context, &prompt);
        }
        let Some(program) = checked else {
            previous = Some(AttemptFeedback {
                program: last_answer,
                diagnostics: last_diagnostics,
                error_signal: None,
                state_deviation: None,
            });
            attempt.wall_ms = round_ms(attempt_start);
            record.attempts.push(attempt);
            continue;
        };
        let text = program_text(&program, registry);
        attempt.program = Some(text.clone());
        let run = run_program(
            &program,
            case.scene,
            registry,
            &RunOptions {
                from_state: Some(trace.final_state.clone()),
                record_period: Some(0.0),
                holding: holding.clone(),
            },
        );
        let run = match run {
            Ok(run) => run,
            Err(e) => {
                // The simulator refused the state: nothing a planner can change.
                attempt.wall_ms = round_ms(attempt_start);
                record.attempts.push(attempt);
                record.status = RepairStatus::Unrecoverable;
                record.reason = Some(format!("the failure's state cannot be simulated: {e}"));
                record.wall_ms = round_ms(started);
                return Ok(RepairOutput { record, traces });
            }
        };
        attempt.run = Some(RunOutcome {
            success: run.success,
            steps: run
                .steps
                .iter()
                .map(|s| {
                    (
                        s.skill.clone(),
                        serde_json::to_value(s.status)
                            .ok()
                            .and_then(|v| v.as_str().map(str::to_string))
                            .unwrap_or_default(),
                    )
                })
                .collect(),
            checker: run.checker.clone(),
            error_signal: run
                .feedback
                .as_ref()
                .map(|f| SignalRecord::from(&f.error_signal)),
            state_deviation: run
                .feedback
                .as_ref()
                .and_then(|f| serde_json::to_value(&f.state_deviation).ok()),
            duration_s: run.duration_s,
        });
        if run.success {
            record.status = RepairStatus::Repaired;
            record.program = Some(text.clone());
            match to_policy_actions(&run.samples) {
                Ok(actions) => {
                    let replayed = replay(case.scene, &actions, Some(&trace.final_state));
                    let ok = replayed.as_ref().is_ok_and(|e| e.report.success_final);
                    record.replay_success = Some(ok);
                    if !ok {
                        record.reason = Some(match &replayed {
                            Ok(e) => format!(
                                "the replay in the policy's action space does not meet the task: {} do not hold",
                                e.report.failing().join(", ")
                            ),
                            Err(e) => format!("the replay could not run: {e}"),
                        });
                    }
                    if let (true, Ok(episode), true) = (ok, replayed, options.demos.keeps_failure())
                    {
                        record.demos.push(Demo {
                            origin: DemoMode::FromFailure,
                            file: demo_file(&record.id, DemoMode::FromFailure),
                            steps: episode.steps,
                        });
                        traces.push((DemoMode::FromFailure, episode.trace));
                    }
                }
                Err(e) => {
                    record.replay_success = Some(false);
                    record.reason = Some(format!("the trajectory could not be converted: {e}"));
                }
            }
            if options.demos.keeps_start()
                && let Some((steps, t)) = from_start(case.scene, &program, registry, &holding)
            {
                record.demos.push(Demo {
                    origin: DemoMode::FromStart,
                    file: demo_file(&record.id, DemoMode::FromStart),
                    steps,
                });
                traces.push((DemoMode::FromStart, t));
            }
            attempt.wall_ms = round_ms(attempt_start);
            record.attempts.push(attempt);
            record.wall_ms = round_ms(started);
            return Ok(RepairOutput { record, traces });
        }
        previous = Some(AttemptFeedback {
            program: text,
            diagnostics: None,
            error_signal: run.feedback.as_ref().map(|f| f.error_signal.clone()),
            state_deviation: run.feedback.as_ref().map(|f| f.state_deviation.clone()),
        });
        if planner.wants_image() {
            image = scene_image(case.scene, &run.final_state);
        }
        attempt.wall_ms = round_ms(attempt_start);
        record.attempts.push(attempt);
    }
    record.status = RepairStatus::Failed;
    record.reason = Some(match &previous {
        Some(AttemptFeedback {
            error_signal: Some(e),
            ..
        }) => format!(
            "the last attempt failed with `{}`: {}",
            e.kind.as_str(),
            e.message
        ),
        Some(AttemptFeedback {
            diagnostics: Some(_),
            ..
        }) => "the last answer did not check".to_string(),
        _ => "no attempt succeeded".to_string(),
    });
    record.wall_ms = round_ms(started);
    Ok(RepairOutput { record, traces })
}

/// The program run from the scene's start, converted and replayed: its trace when both
/// succeed. A program that starts holding the object cannot run from the start.
fn from_start(
    scene: &Scene,
    program: &CheckedProgram,
    registry: &Registry,
    holding: &Option<String>,
) -> Option<(usize, EpisodeTrace)> {
    if holding.is_some() {
        return None;
    }
    let run = run_program(
        program,
        scene,
        registry,
        &RunOptions {
            record_period: Some(0.0),
            ..RunOptions::default()
        },
    )
    .ok()?;
    if !run.success {
        return None;
    }
    let actions = to_policy_actions(&run.samples).ok()?;
    let episode = replay(scene, &actions, None).ok()?;
    episode
        .report
        .success_final
        .then_some((episode.steps, episode.trace))
}

/// The file name of a case's demonstration trace.
pub fn demo_file(id: &str, origin: DemoMode) -> String {
    match origin {
        DemoMode::FromStart => format!("{id}.from-start.episode.json"),
        _ => format!("{id}.from-failure.episode.json"),
    }
}

/// The file name of a case's repair record.
pub fn repair_record_file(id: &str) -> String {
    format!("{id}.repair.json")
}

/// The file name of a case's final program.
pub fn repair_program_file(id: &str) -> String {
    format!("{id}.repair")
}

/// The file beside a repair record that keeps the failed episode a from-failure
/// demonstration continues (so an export can join the two).
pub fn failure_file(id: &str) -> String {
    format!("{id}.failure.episode.json")
}

/// Every repair record (`*.repair.json`) in `dir`, sorted by id; two records of one case are
/// refused.
pub fn read_repair_folder(dir: &std::path::Path) -> Result<Vec<RepairRecord>, RunFolderError> {
    crate::campaign::record::read_record_folder(
        dir,
        ".repair.json",
        RepairRecord::from_json_str,
        |r| &r.id,
    )
}
