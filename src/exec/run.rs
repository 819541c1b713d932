//! A whole run in physics: settle the scene, interpret the program, judge the task, and
//! explain a failure with an error signal and a state deviation.

use serde::Serialize;

use super::belief::Belief;
use super::feedback::{ErrorKind, ErrorSignal};
use super::interp::{Interpreter, StepTrace};
use super::physics::{PhysicsBackend, Sample};
use crate::check::CheckedProgram;
use crate::robot::Robot;
use crate::scene::{Scene, TaskSpec};
use crate::sim::tasks::{Checker, TaskReport};
use crate::sim::{SimError, SimState, World, WorldOptions};
use crate::skills::Registry;

/// Options of a run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Continue from this saved state instead of the scene's start.
    pub from_state: Option<SimState>,
    /// Keep a sample of the world every so many seconds (for recordings).
    pub record_period: Option<f64>,
}

/// How far the world is from the goal, in numbers a model can act on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StateDeviation {
    /// Object A's position now.
    pub object_position: Option<[f64; 3]>,
    /// Offset of A from B's centre (x, y) and of A's bottom above B's support (z), metres.
    pub target_offset: Option<[f64; 3]>,
    /// Distance from the end effector to A, metres.
    pub ee_to_object: Option<f64>,
    /// Gripper opening, metres.
    pub gripper_width: f64,
    /// Whether A is held by both fingers.
    pub grasped: bool,
}

/// Error signal and state deviation (DESIGN.md: the feedback a VLM gets).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Feedback {
    /// What went wrong first.
    pub error_signal: ErrorSignal,
    /// Where the world is.
    pub state_deviation: StateDeviation,
}

/// The report of `vlamotor run`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    /// No step failed and the task holds at the end.
    pub success: bool,
    /// Per step.
    pub steps: Vec<StepTrace>,
    /// The task checker: success at the final step, at any step, and every sub-predicate.
    pub checker: Option<TaskReport>,
    /// `null` on success.
    pub feedback: Option<Feedback>,
    /// Simulated seconds.
    pub duration_s: f64,
    /// The world at the end, to continue from (`--save-state`).
    #[serde(skip)]
    pub final_state: SimState,
    /// Recorded samples.
    #[serde(skip)]
    pub samples: Vec<Sample>,
}

/// Run a checked program in `scene`; the task is the program's, else the scene's.
pub fn run_program(
    program: &CheckedProgram,
    scene: &Scene,
    registry: &Registry,
    options: &RunOptions,
) -> Result<RunReport, SimError> {
    let robot = Robot::panda();
    let mut world = match &options.from_state {
        Some(state) => World::from_state(scene, &robot, WorldOptions::default(), state)?,
        None => {
            let mut w = World::new(scene, &robot, WorldOptions::default())?;
            w.settle(1.0);
            w
        }
    };
    let _ = world.take_events();
    let task: Option<TaskSpec> = program
        .task
        .as_ref()
        .and_then(|t| {
            Some(TaskSpec {
                kind: t.kind,
                object: t.object.clone()?,
                target: t.target.clone(),
                instruction: String::new(),
            })
        })
        .or_else(|| scene.task.clone());
    let checker = task
        .as_ref()
        .and_then(|t| Checker::new(t, &world.task_snapshot()).ok());
    let backend = PhysicsBackend::new(world, checker, options.record_period);
    // The belief starts from what perception would report after settling.
    let mut belief_scene = scene.clone();
    for o in &mut belief_scene.objects {
        if let Some(s) = backend.world().object(&o.id) {
            o.pose.position = s.position;
            o.pose.yaw = s.yaw;
        }
    }
    let mut interpreter = Interpreter::new(registry, scene, robot, backend);
    interpreter.belief = Belief::from_scene(&belief_scene);
    let trace = interpreter.run(program);
    let mut backend = interpreter.backend;
    // Let the world come to rest so the final verdict is about where things stay.
    use super::backend::Backend as _;
    backend.wait(0.5);
    let report = backend.report().cloned();
    let success_final = report.as_ref().is_some_and(|r| r.success_final);
    let error = trace.error.clone().or_else(|| {
        (task.is_some() && !success_final).then(|| {
            let failed: Vec<&str> = report
                .as_ref()
                .map(|r| {
                    r.predicates
                        .iter()
                        .filter(|p| !p.holds)
                        .map(|p| p.name.as_str())
                        .collect()
                })
                .unwrap_or_default();
            let placement = failed.iter().any(|n| {
                n.contains("offset")
                    || n.contains("above")
                    || n.contains("inside")
                    || n.contains("near")
            });
            ErrorSignal {
                kind: if placement {
                    ErrorKind::PlacementMisaligned
                } else {
                    ErrorKind::TaskNotMet
                },
                step: trace.steps.len(),
                message: format!(
                    "every step ran but the task is not met: {} do not hold",
                    failed.join(", ")
                ),
            }
        })
    });
    let world = backend.world();
    let feedback = error.map(|error_signal| Feedback {
        error_signal,
        state_deviation: deviation(world, task.as_ref(), scene),
    });
    Ok(RunReport {
        success: feedback.is_none() && (task.is_none() || success_final),
        steps: trace.steps,
        checker: report,
        feedback,
        duration_s: (world.time() * 1e4).round() / 1e4,
        final_state: world.snapshot(),
        samples: backend.samples,
    })
}

fn deviation(world: &World, task: Option<&TaskSpec>, scene: &Scene) -> StateDeviation {
    let object = task.and_then(|t| world.object(&t.object));
    let ee = world.ee_pose().translation.vector;
    let target_offset = task.and_then(|t| {
        let a = world.object(&t.object)?;
        let b = world.object(t.target.as_ref()?)?;
        let a_half = scene.object(&t.object)?.shape.half_extents()[2];
        let b_shape = &scene.object(t.target.as_ref()?)?.shape;
        let b_support = match b_shape {
            crate::scene::Shape::Container { wall, .. } => {
                b.position[2] - b_shape.half_extents()[2] + wall
            }
            _ => b.position[2] + b_shape.half_extents()[2],
        };
        Some([
            round4(a.position[0] - b.position[0]),
            round4(a.position[1] - b.position[1]),
            round4(a.position[2] - a_half - b_support),
        ])
    });
    StateDeviation {
        object_position: object.as_ref().map(|o| o.position.map(round4)),
        target_offset,
        ee_to_object: object
            .as_ref()
            .map(|o| round4((ee - nalgebra::Vector3::from(o.position)).norm())),
        gripper_width: round4(world.gripper_width()),
        grasped: task.is_some_and(|t| world.grasped(&t.object)),
    }
}

fn round4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}
