//! The planner interface: a failure (its abstraction, the feedback of the last attempt, an
//! image of the scene) in, the text of a Repair program out.
//!
//! Two planners implement it: [`super::builtin::BuiltinPlanner`] (offline, deterministic)
//! and [`super::vlm::VlmPlanner`] (a vision-language model behind an OpenAI-compatible
//! server). The repair loop ([`super::repair`]) checks every answer; when an answer does
//! not check, its diagnostics go back through [`Planner::fix`] in the same conversation.

use serde::Serialize;

use super::abstraction::Abstraction;
use crate::exec::feedback::ErrorSignal;
use crate::exec::run::StateDeviation;
use crate::scene::{Scene, TaskSpec};
use crate::skills::Registry;

/// What the last attempt did, for the next one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AttemptFeedback {
    /// The program that ran (canonical DSL), or the answer that did not check.
    pub program: String,
    /// The program did not check: the re-prompt diagnostics.
    pub diagnostics: Option<String>,
    /// What went wrong at run time.
    pub error_signal: Option<ErrorSignal>,
    /// Where the world ended, against the goal.
    pub state_deviation: Option<StateDeviation>,
}

impl AttemptFeedback {
    /// The feedback as text for a prompt.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(s, "The previous program was:\n{}", self.program.trim_end());
        if let Some(d) = &self.diagnostics {
            let _ = writeln!(s, "It did not check:\n{}", d.trim_end());
        }
        if let Some(e) = &self.error_signal {
            let _ = writeln!(
                s,
                "It failed at step {} with `{}`: {}",
                e.step,
                e.kind.as_str(),
                e.message
            );
        }
        if let Some(d) = &self.state_deviation {
            let _ = writeln!(
                s,
                "State deviation: object at {}, offset from the target {}, end effector {} from the object, gripper open {:.1} cm, {}",
                d.object_position
                    .map(|p| format!("({:.3}, {:.3}, {:.3}) m", p[0], p[1], p[2]))
                    .unwrap_or_else(|| "unknown".into()),
                d.target_offset
                    .map(|p| format!(
                        "(dx {:.1} cm, dy {:.1} cm, dz {:.1} cm)",
                        p[0] * 100.0,
                        p[1] * 100.0,
                        p[2] * 100.0
                    ))
                    .unwrap_or_else(|| "none".into()),
                d.ee_to_object
                    .map(|v| format!("{:.1} cm", v * 100.0))
                    .unwrap_or_else(|| "unknown".into()),
                d.gripper_width * 100.0,
                if d.grasped {
                    "holding it"
                } else {
                    "not holding it"
                }
            );
        }
        s
    }
}

/// Everything a planner may look at for one attempt.
#[derive(Debug, Clone, Copy)]
pub struct PlanContext<'a> {
    /// The scene.
    pub scene: &'a Scene,
    /// The task to complete.
    pub task: &'a TaskSpec,
    /// The skills a program may call.
    pub registry: &'a Registry,
    /// What went wrong in the episode.
    pub abstraction: &'a Abstraction,
    /// The object in the hand at the start of the repair, if any.
    pub holding: Option<&'a str>,
    /// The scene camera's view now (PNG), for planners that look.
    pub image_png: Option<&'a [u8]>,
    /// 1-based attempt.
    pub attempt: usize,
    /// The previous attempt's outcome (`None` on the first).
    pub previous: Option<&'a AttemptFeedback>,
}

/// Token counts a server reported.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Tokens {
    /// Prompt tokens.
    pub prompt: u64,
    /// Completion tokens.
    pub completion: u64,
}

/// A planner's answer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlannerReply {
    /// The raw answer (checked by the loop, leniently).
    pub text: String,
    /// The messages sent for it, as recorded (image bytes replaced by their digest).
    pub messages: Vec<serde_json::Value>,
    /// Tokens, when the server reported them.
    pub tokens: Option<Tokens>,
    /// Requests sent for this answer (retries included).
    pub requests: u32,
    /// The answer was cut off (the server's `finish_reason` was `length`).
    pub truncated: bool,
}

impl PlannerReply {
    /// An answer made offline.
    pub fn offline(text: String) -> PlannerReply {
        PlannerReply {
            text,
            messages: Vec::new(),
            tokens: None,
            requests: 0,
            truncated: false,
        }
    }
}

/// Why a planner gave no answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error, miette::Diagnostic)]
pub enum PlannerError {
    /// The model server could not serve the request (after retries).
    #[error("the planner's server failed: {0}")]
    #[diagnostic(code(agent::planner_server))]
    Server(String),
    /// The request budget is spent.
    #[error("the planner's request budget is spent: {0}")]
    #[diagnostic(code(agent::planner_budget), help("raise --max-requests"))]
    Budget(String),
    /// The planner has nothing (more) to propose.
    #[error("the planner has no program to propose: {0}")]
    #[diagnostic(code(agent::planner_gave_up))]
    GaveUp(String),
}

/// Something that writes repair programs.
pub trait Planner {
    /// A short name for records (`builtin`, `openai:gpt-4o`).
    fn name(&self) -> String;
    /// Whether the loop should render an image of the scene for it.
    fn wants_image(&self) -> bool {
        false
    }
    /// A failure abstraction written by the planner's model (the ICAL step) from the image,
    /// the instruction and the ground truth in `context.abstraction`: the raw answer, which
    /// the loop validates ([`Abstraction::with_model_parts`]). `None` for planners that
    /// write none; the ground-truth abstraction is then used, as it is when the answer does
    /// not validate.
    fn abstract_failure(
        &mut self,
        _context: &PlanContext<'_>,
    ) -> Option<Result<PlannerReply, PlannerError>> {
        None
    }
    /// A program for this attempt (a new conversation).
    fn plan(&mut self, context: &PlanContext<'_>) -> Result<PlannerReply, PlannerError>;
    /// A corrected program, after the last answer got these re-prompt diagnostics
    /// (`vlm-check --format prompt`), in the same conversation.
    fn fix(
        &mut self,
        context: &PlanContext<'_>,
        diagnostics: &str,
    ) -> Result<PlannerReply, PlannerError>;
}
