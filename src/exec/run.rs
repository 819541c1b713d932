//! A whole run in physics: settle the scene, interpret the program, judge the task, and
//! explain a failure with an error signal and a state deviation.

use std::time::{Duration, Instant};

use nalgebra::Vector3;
use serde::Serialize;

use super::backend::{Backend, RuntimeIssue};
use super::belief::{Belief, ObjectBelief};
use super::feedback::{ErrorKind, ErrorSignal};
use super::interp::{Interpreter, StepTrace};
use super::physics::{PhysicsBackend, Sample};
use crate::check::CheckedProgram;
use crate::motion::Trajectory;
use crate::robot::{JointConfig, Robot};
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
    /// The object the hand holds at the start (a run from a saved state that ended with it
    /// between the pads): the interpreter and the grasp watch take it as held.
    pub holding: Option<String>,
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
    /// Whether the hand holds A: a grasp of it succeeded, nothing since lost it, and both
    /// fingers touch it (fingers jammed against it after a missed grasp do not hold it).
    pub grasped: bool,
}

/// Error signal and state deviation (the feedback a VLM gets).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Feedback {
    /// What went wrong first.
    pub error_signal: ErrorSignal,
    /// Where the world is.
    pub state_deviation: StateDeviation,
}

impl Feedback {
    /// How the error signal and the state deviation contradict each other, if they do.
    ///
    /// Both go to the model together, so they must tell one story: after `grasp-missed` or
    /// `object-dropped` the hand holds nothing; `placement-misaligned` is about an object
    /// that was put down (not in the hand) near a target there is an offset to. The other
    /// kinds say nothing about the grasp. Runs keep this by construction; the tests check
    /// every kind against it.
    pub fn contradiction(&self) -> Option<String> {
        let d = &self.state_deviation;
        let kind = self.error_signal.kind;
        match kind {
            ErrorKind::GraspMissed | ErrorKind::ObjectDropped if d.grasped => Some(format!(
                "`{kind}` says the hand holds nothing, but the state says the object is grasped"
            )),
            ErrorKind::PlacementMisaligned if d.grasped => Some(format!(
                "`{kind}` says the object was put down, but the state says it is grasped"
            )),
            ErrorKind::PlacementMisaligned if d.target_offset.is_none() => Some(format!(
                "`{kind}` says the object is off its target, but the state has no target offset"
            )),
            ErrorKind::IkUnreachable
            | ErrorKind::NoPath
            | ErrorKind::Collision
            | ErrorKind::GraspMissed
            | ErrorKind::GraspSlipped
            | ErrorKind::ObjectDropped
            | ErrorKind::PlacementMisaligned
            | ErrorKind::TaskNotMet
            | ErrorKind::InvalidState => None,
        }
    }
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

/// Where the wall-clock time of a run went, and how much was simulated (`vlamotor bench
/// run`). Kept out of [`RunReport`] so that reports of identical runs stay equal.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunTimings {
    /// Building the rapier world (or restoring it from a saved state).
    pub build: Duration,
    /// Letting the scene settle before the program starts (physics).
    pub settle: Duration,
    /// The interpreter outside the backend: skill expansion, pose evaluation, IK and motion
    /// planning — grounding.
    pub ground: Duration,
    /// Inside the physics backend: stepping rapier, posing the arm, the gripper servo, the
    /// grasp watch and the task checker, plus the final rest.
    pub physics: Duration,
    /// Physics steps taken by this run, settling included.
    pub steps: u64,
    /// Simulated seconds of this run, settling included.
    pub simulated_s: f64,
}

impl RunTimings {
    /// Wall time spent stepping the world (settling and executing).
    pub fn physics_wall(&self) -> Duration {
        self.settle + self.physics
    }

    /// Simulated seconds per wall-clock second of physics (`None` before any physics ran).
    pub fn real_time_factor(&self) -> Option<f64> {
        let wall = self.physics_wall().as_secs_f64();
        (wall > 0.0).then(|| self.simulated_s / wall)
    }
}

/// A backend that adds the wall time spent in `inner` to `spent`, so a run can tell
/// grounding (the interpreter between calls) from physics (inside them).
struct Timed<B> {
    inner: B,
    spent: Duration,
}

impl<B> Timed<B> {
    fn measure<T>(&mut self, f: impl FnOnce(&mut B) -> T) -> T {
        let start = Instant::now();
        let out = f(&mut self.inner);
        self.spent += start.elapsed();
        out
    }
}

impl<B: Backend> Backend for Timed<B> {
    fn joints(&self) -> JointConfig {
        self.inner.joints()
    }

    fn gripper_width(&self) -> f64 {
        self.inner.gripper_width()
    }

    fn follow(&mut self, trajectory: &Trajectory) -> Result<(), RuntimeIssue> {
        self.measure(|b| b.follow(trajectory))
    }

    fn set_gripper(&mut self, width: f64) {
        self.measure(|b| b.set_gripper(width))
    }

    fn close_gripper(&mut self) -> f64 {
        self.measure(|b| b.close_gripper())
    }

    fn grasp(&mut self, object: &ObjectBelief) -> Result<(), RuntimeIssue> {
        self.measure(|b| b.grasp(object))
    }

    fn open_gripper(&mut self) {
        self.measure(|b| b.open_gripper())
    }

    fn wait(&mut self, seconds: f64) {
        self.measure(|b| b.wait(seconds))
    }

    fn locate(&mut self, id: &str) -> Option<(Vector3<f64>, f64)> {
        self.measure(|b| b.locate(id))
    }

    fn time(&self) -> f64 {
        self.inner.time()
    }
}

/// Run a checked program in `scene`; the task is the program's, else the scene's.
pub fn run_program(
    program: &CheckedProgram,
    scene: &Scene,
    registry: &Registry,
    options: &RunOptions,
) -> Result<RunReport, SimError> {
    run_program_timed(program, scene, registry, options).map(|(report, _)| report)
}

/// [`run_program`], also saying where the wall-clock time went ([`RunTimings`]).
pub fn run_program_timed(
    program: &CheckedProgram,
    scene: &Scene,
    registry: &Registry,
    options: &RunOptions,
) -> Result<(RunReport, RunTimings), SimError> {
    let robot = Robot::panda();
    let mut timings = RunTimings::default();
    let started = Instant::now();
    let (mut world, start_time, start_steps) = match &options.from_state {
        Some(state) => {
            let w = World::from_state(scene, &robot, WorldOptions::default(), state)?;
            timings.build = started.elapsed();
            let (t, n) = (w.time(), w.steps());
            (w, t, n)
        }
        None => {
            let mut w = World::new(scene, &robot, WorldOptions::default())?;
            timings.build = started.elapsed();
            let (t, n) = (w.time(), w.steps());
            let settling = Instant::now();
            w.settle(1.0);
            timings.settle = settling.elapsed();
            (w, t, n)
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
    let mut backend = PhysicsBackend::new(world, checker, options.record_period);
    let held = options
        .holding
        .as_deref()
        .filter(|id| backend.assume_held(id));
    // The belief starts from what perception would report after settling.
    let mut belief_scene = scene.clone();
    for o in &mut belief_scene.objects {
        if let Some(s) = backend.world().object(&o.id) {
            o.pose.position = s.position;
            o.pose.yaw = s.yaw;
        }
    }
    let backend = Timed {
        inner: backend,
        spent: Duration::ZERO,
    };
    let interpreting = Instant::now();
    let mut interpreter = Interpreter::new(registry, scene, robot, backend);
    interpreter.belief = Belief::from_scene(&belief_scene);
    if let Some(id) = held
        && let Some(o) = interpreter.belief.objects.get(id)
    {
        let tcp = interpreter.backend.inner.world().ee_pose();
        interpreter.belief.held = Some((id.to_string(), o.pose().inv_mul(&tcp)));
    }
    let trace = interpreter.run(program);
    let mut timed = interpreter.backend;
    timings.ground = interpreting.elapsed().saturating_sub(timed.spent);
    // Let the world come to rest so the final verdict is about where things stay.
    timed.wait(0.5);
    timings.physics = timed.spent;
    let backend = timed.inner;
    let report = backend.report().cloned();
    let success_final = report.as_ref().is_some_and(|r| r.success_final);
    let error = trace.error.clone().or_else(|| {
        let task = task.as_ref().filter(|_| !success_final)?;
        let failed: Vec<&str> = report.as_ref().map(TaskReport::failing).unwrap_or_default();
        let placement = failed.iter().any(|n| {
            n.contains("offset")
                || n.contains("above")
                || n.contains("inside")
                || n.contains("near")
        });
        // Misaligned means put down in the wrong place: the object must have been in the
        // hand and be out of it now. An object never picked up, or still held, was not
        // placed at all, and saying so is what the model needs to hear.
        let held_before = backend.ever_held(&task.object);
        let held_now = backend.holds(&task.object);
        let mut message = format!(
            "every step ran but the task is not met: {} do not hold",
            failed.join(", ")
        );
        if !held_before {
            message.push_str(&format!("; `{}` was never grasped", task.object));
        } else if held_now {
            message.push_str(&format!("; `{}` is still in the hand", task.object));
        }
        Some(ErrorSignal {
            kind: if placement && held_before && !held_now {
                ErrorKind::PlacementMisaligned
            } else {
                ErrorKind::TaskNotMet
            },
            step: trace.steps.len(),
            message,
        })
    });
    let world = backend.world();
    timings.simulated_s = world.time() - start_time;
    // Counted by the world, not derived from the simulated time, so a check that the two
    // agree (steps ≈ simulated × rate) means something.
    timings.steps = world.steps().saturating_sub(start_steps);
    let holds = task.as_ref().is_some_and(|t| backend.holds(&t.object));
    let feedback = error.map(|error_signal| Feedback {
        error_signal,
        state_deviation: deviation(world, task.as_ref(), scene, holds),
    });
    let run = RunReport {
        success: feedback.is_none() && (task.is_none() || success_final),
        steps: trace.steps,
        checker: report,
        feedback,
        duration_s: (world.time() * 1e4).round() / 1e4,
        final_state: world.snapshot(),
        samples: backend.samples,
    };
    Ok((run, timings))
}

/// The state deviation; `holds` is whether the hand holds the task's object (see
/// [`PhysicsBackend::holds`]), which the world's contacts alone cannot tell.
fn deviation(world: &World, task: Option<&TaskSpec>, scene: &Scene, holds: bool) -> StateDeviation {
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
        grasped: holds,
    }
}

fn round4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feedback(kind: ErrorKind, grasped: bool, offset: bool) -> Feedback {
        Feedback {
            error_signal: ErrorSignal {
                kind,
                step: 1,
                message: String::new(),
            },
            state_deviation: StateDeviation {
                object_position: Some([0.5, 0.0, 0.03]),
                target_offset: offset.then_some([0.1, 0.0, 0.0]),
                ee_to_object: Some(0.0),
                gripper_width: 0.04,
                grasped,
            },
        }
    }

    #[test]
    fn every_error_kind_has_a_consistency_rule() {
        for kind in ErrorKind::ALL {
            let (holds_nothing, placed) = match kind {
                ErrorKind::GraspMissed | ErrorKind::ObjectDropped => (true, false),
                ErrorKind::PlacementMisaligned => (true, true),
                _ => (false, false),
            };
            for grasped in [false, true] {
                for offset in [false, true] {
                    let bad = (holds_nothing && grasped) || (placed && !offset);
                    assert_eq!(
                        feedback(kind, grasped, offset).contradiction().is_some(),
                        bad,
                        "{kind}, grasped {grasped}, offset {offset}"
                    );
                }
            }
        }
    }
}
