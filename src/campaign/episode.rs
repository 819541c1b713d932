//! Closed-loop episodes: a policy drives the simulated Panda at [`CONTROL_RATE`] with 7-D
//! end-effector deltas, the way OpenVLA- and Bridge-style VLAs act, and the task checker
//! judges every control step.
//!
//! Each control step: the policy sees an [`Observation`], returns an [`Action`] (translation
//! and roll/pitch/yaw deltas of the TCP in the base frame, clipped to
//! [`MAX_STEP_TRANSLATION`] and [`MAX_STEP_ROTATION`], and a gripper command, 1 open, 0
//! closed); the target TCP pose is solved by IK from the current joints, the arm is streamed
//! there linearly in joint space over the step's physics substeps, and the force-servoed
//! gripper opens or closes. An unreachable target leaves the arm where it is (counted in
//! [`Episode::ik_failures`]): a real controller would refuse it too.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use super::camera::{CameraImages, CameraRequest, Cameras};
use super::trace::EpisodeTrace;
use crate::render::RenderError;
use crate::robot::{Ik, IkOptions, JointConfig, Pose, Robot};
use crate::scene::{Scene, TaskSpec};
use crate::sim::tasks::{Checker, TaskReport};
use crate::sim::{SimError, SimState, World, WorldOptions};
use crate::task::TaskKind;

/// Policy decisions per second (VLATest and SimplerEnv run VLAs at about this rate).
pub const CONTROL_RATE: f64 = 10.0;

/// Largest TCP translation per control step, metres (larger commands are scaled down).
pub const MAX_STEP_TRANSLATION: f64 = 0.05;

/// Largest TCP rotation per control step, radians (per axis).
pub const MAX_STEP_ROTATION: f64 = 0.25;

/// Gripper opening for an "open" command.
pub const OPEN_WIDTH: f64 = 0.08;

/// Seconds the scene settles before the first observation.
const SETTLE_TIME: f64 = 1.0;

/// The episode length VLATest uses: 80 control steps to pick up, 120 for the other tasks.
pub fn default_horizon(kind: TaskKind) -> usize {
    match kind {
        TaskKind::PickUp => 80,
        _ => 120,
    }
}

/// One control command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct Action {
    /// TCP translation (x, y, z, metres) then rotation (roll, pitch, yaw about the base
    /// axes, radians), applied to the current TCP pose.
    pub delta: [f64; 6],
    /// Gripper command: 1 open, 0 closed (a value ≥ 0.5 opens).
    pub gripper: f64,
}

impl Action {
    /// Stay put with the gripper as commanded.
    pub fn hold(gripper: f64) -> Action {
        Action {
            delta: [0.0; 6],
            gripper,
        }
    }
}

/// What a policy sees at a control step.
pub struct Observation<'a> {
    /// The control step, from 0.
    pub step: usize,
    /// The task's instruction.
    pub instruction: &'a str,
    /// Proprioception: TCP position (3, metres), TCP orientation as the rotation vector
    /// from the top-down grasping orientation (3, radians: continuous where policies work,
    /// unlike Euler angles, whose roll flips between ±π there), gripper opening (metres)
    /// and gripper opening as a fraction of fully open.
    pub state: [f64; 8],
    /// The scene the episode runs.
    pub scene: &'a Scene,
    /// The simulated world. Only privileged policies (the scripted expert) read object
    /// poses from it; a camera renders from it.
    pub world: &'a World,
    /// The camera images, rendered when the policy asks for them ([`Policy::cameras`]).
    pub images: Option<&'a CameraImages>,
}

/// A policy's answer at a control step.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyOutput {
    /// What to do.
    pub action: Action,
    /// The policy's latent (its fused hidden state before the action head), when it has one.
    pub latent: Option<Vec<f32>>,
}

/// Something that acts: the policy under test, an expert, a client of a policy server.
pub trait Policy {
    /// A short name for records.
    fn name(&self) -> &str;
    /// What makes this policy's behaviour: a version for a scripted one, a checkpoint's
    /// fingerprint for a learned one. A record of another version is not resumed.
    fn version(&self) -> &str;
    /// The camera images this policy looks at each control step; `None` (the default)
    /// renders nothing.
    fn cameras(&self) -> Option<CameraRequest> {
        None
    }
    /// Whether the next [`Policy::act`] looks at the images (a client executing an action
    /// chunk does not until the chunk is spent); rendering is skipped when it does not.
    fn needs_images(&self) -> bool {
        true
    }
    /// Called once before an episode.
    fn reset(&mut self, scene: &Scene, task: &TaskSpec);
    /// The action at this observation.
    fn act(&mut self, observation: &Observation<'_>) -> Result<PolicyOutput, String>;
}

/// Why an episode could not run.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum EpisodeError {
    /// The scene has no task to judge.
    #[error("the scene has no task, so an episode has nothing to judge")]
    #[diagnostic(
        code(campaign::no_task),
        help("add a `task` block to the scene (kind, object, target)")
    )]
    NoTask,
    /// The simulator refused the scene or a command.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Sim(#[from] SimError),
    /// The policy's camera images could not be rendered.
    #[error("the camera images cannot be rendered: {0}")]
    #[diagnostic(code(campaign::camera))]
    Camera(#[from] RenderError),
    /// The checker refused the task.
    #[error("the task cannot be judged: {0}")]
    #[diagnostic(code(campaign::bad_task))]
    Task(String),
    /// The policy failed.
    #[error("the policy failed at step {step}: {message}")]
    #[diagnostic(code(campaign::policy_failed))]
    Policy {
        /// The control step.
        step: usize,
        /// What it said.
        message: String,
    },
}

/// Options of an episode.
#[derive(Debug, Clone, Default)]
pub struct EpisodeOptions {
    /// Control steps (default: [`default_horizon`] of the task).
    pub horizon: Option<usize>,
    /// Start from this saved world instead of the scene's settled start (a repair's
    /// trajectory replays from the failure it repairs). The task checker then judges from
    /// this state: "lifted" and "moved" are measured from where things are in it.
    pub from_state: Option<SimState>,
}

/// A finished episode.
#[derive(Debug, Clone, Serialize)]
pub struct Episode {
    /// The policy's name.
    pub policy: String,
    /// The policy's [`Policy::version`].
    pub policy_version: String,
    /// The checker at the end: success at the final step, at any step, every predicate.
    pub report: TaskReport,
    /// Control steps run.
    pub steps: usize,
    /// Simulated seconds, settling excluded.
    pub duration_s: f64,
    /// Control steps whose target pose had no IK solution (the arm held still).
    pub ik_failures: usize,
    /// The latent at the first observation, when the policy gives one.
    pub first_latent: Option<Vec<f32>>,
    /// The TCP position after every control step, metres (what trajectory coverage counts).
    pub tcp_path: Vec<[f32; 3]>,
    /// The world at every control step, the start and the end (`trace.final_state` is what
    /// a repair starts from).
    #[serde(skip)]
    pub trace: EpisodeTrace,
}

/// Names of the proprioception's components (see [`Observation::state`]).
pub const STATE_NAMES: [&str; 8] = [
    "tcp_x",
    "tcp_y",
    "tcp_z",
    "tcp_rx",
    "tcp_ry",
    "tcp_rz",
    "gripper_width",
    "gripper_open_fraction",
];

/// Names of an action's components (see [`Action`]).
pub const ACTION_NAMES: [&str; 7] = ["dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper"];

/// Proprioception of `world` (see [`Observation::state`]).
pub fn proprio(world: &World) -> [f64; 8] {
    proprio_of(&world.ee_pose(), world.gripper_width())
}

/// Proprioception of a hand at TCP pose `tcp` with the gripper `width` open.
pub fn proprio_of(tcp: &Pose, width: f64) -> [f64; 8] {
    let top_down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let r = (tcp.rotation * top_down.inverse()).scaled_axis();
    let t = tcp.translation.vector;
    [
        t.x,
        t.y,
        t.z,
        r.x,
        r.y,
        r.z,
        width,
        (width / OPEN_WIDTH).clamp(0.0, 1.0),
    ]
}

impl Action {
    /// The action as a vector in the order of [`ACTION_NAMES`].
    pub fn to_vector(&self) -> [f64; 7] {
        let d = self.delta;
        [d[0], d[1], d[2], d[3], d[4], d[5], self.gripper]
    }
}

/// An action with non-finite parts replaced (NaN holds still, the gripper keeps its last
/// command) and its deltas clipped to the per-step limits.
pub fn sanitize(action: &Action, last_gripper: f64) -> Action {
    let mut delta = action.delta.map(|v| if v.is_finite() { v } else { 0.0 });
    // Scaled by the largest component first, which keeps the direction: a huge finite
    // command (whose norm would overflow) is still a full step where it points.
    let largest = delta[..3].iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    if largest > MAX_STEP_TRANSLATION {
        for v in &mut delta[..3] {
            *v *= MAX_STEP_TRANSLATION / largest;
        }
    }
    let norm = Vector3::new(delta[0], delta[1], delta[2]).norm();
    if norm > MAX_STEP_TRANSLATION {
        for v in &mut delta[..3] {
            *v *= MAX_STEP_TRANSLATION / norm;
        }
    }
    for v in &mut delta[3..] {
        *v = v.clamp(-MAX_STEP_ROTATION, MAX_STEP_ROTATION);
    }
    let gripper = if action.gripper.is_finite() {
        action.gripper.clamp(0.0, 1.0)
    } else {
        last_gripper
    };
    Action { delta, gripper }
}

/// The TCP pose an action asks for from `tcp`.
pub fn target_pose(tcp: &Pose, action: &Action) -> Pose {
    let d = action.delta;
    let rotation = UnitQuaternion::from_euler_angles(d[3], d[4], d[5]) * tcp.rotation;
    Pose::from_parts(
        Translation3::from(tcp.translation.vector + Vector3::new(d[0], d[1], d[2])),
        rotation,
    )
}

/// Run `policy` on `scene` (its task) from a settled start.
pub fn run_episode(
    scene: &Scene,
    policy: &mut dyn Policy,
    options: &EpisodeOptions,
) -> Result<Episode, EpisodeError> {
    let task = scene.task.clone().ok_or(EpisodeError::NoTask)?;
    let robot = Robot::panda();
    let mut world = match &options.from_state {
        Some(state) => World::from_state(scene, &robot, WorldOptions::default(), state)?,
        None => {
            let mut world = World::new(scene, &robot, WorldOptions::default())?;
            world.settle(SETTLE_TIME);
            world
        }
    };
    let _ = world.take_events();
    let mut trace = EpisodeTrace::start(scene, &world, CONTROL_RATE);
    let start = world.time();
    let mut checker = Checker::new(&task, &world.task_snapshot())
        .map_err(|e| EpisodeError::Task(e.to_string()))?;
    policy.reset(scene, &task);
    let ik = Ik::new(&robot);
    // Small steps from the current joints: damped least squares from there converges, and
    // staying near the seed keeps the arm from flipping configuration mid-episode.
    let ik_options = IkOptions {
        restarts: 0,
        ..IkOptions::default()
    };
    let horizon = options
        .horizon
        .unwrap_or_else(|| default_horizon(task.kind));
    let substeps = (1.0 / (CONTROL_RATE * world.dt())).round().max(1.0) as usize;
    let mut tcp_path = Vec::with_capacity(horizon);
    let mut first_latent = None;
    let mut ik_failures = 0;
    let mut gripper = 1.0;
    let cameras = match policy.cameras() {
        Some(request) => Some(Cameras::new(scene, &robot, &request)?),
        None => None,
    };
    for step in 0..horizon {
        let images = match &cameras {
            Some(cameras) if policy.needs_images() => Some(cameras.capture(&world)?),
            _ => None,
        };
        let observation = Observation {
            step,
            instruction: &task.instruction,
            state: proprio(&world),
            scene,
            world: &world,
            images: images.as_ref(),
        };
        let out = policy
            .act(&observation)
            .map_err(|message| EpisodeError::Policy { step, message })?;
        if step == 0 {
            first_latent = out.latent.clone();
        }
        let action = sanitize(&out.action, gripper);
        gripper = action.gripper;
        let q0 = JointConfig::from_row_slice(world.arm_joints());
        let target = target_pose(&world.ee_pose(), &action);
        let q1 = match ik.solve(&target, &q0, &ik_options) {
            Ok(solution) => solution.joints,
            Err(_) => {
                ik_failures += 1;
                q0.clone()
            }
        };
        world.set_gripper(if gripper >= 0.5 { OPEN_WIDTH } else { 0.0 })?;
        for k in 1..=substeps {
            let q = &q0 + (&q1 - &q0) * (k as f64 / substeps as f64);
            world.set_arm_target(q.as_slice())?;
            world.step();
        }
        checker.update(&world.task_snapshot());
        trace.push(action, &world);
        let t = world.ee_pose().translation.vector;
        tcp_path.push([t.x as f32, t.y as f32, t.z as f32]);
    }
    trace.finish(&world);
    Ok(Episode {
        policy: policy.name().to_string(),
        policy_version: policy.version().to_string(),
        report: checker.report().clone(),
        steps: horizon,
        duration_s: ((world.time() - start) * 1e4).round() / 1e4,
        ik_failures,
        first_latent,
        tcp_path,
        trace,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actions_are_clipped_and_nan_holds_still() {
        let a = sanitize(
            &Action {
                delta: [0.3, 0.4, 0.0, 1.0, -1.0, f64::NAN],
                gripper: f64::NAN,
            },
            0.0,
        );
        let t = Vector3::new(a.delta[0], a.delta[1], a.delta[2]);
        assert!((t.norm() - MAX_STEP_TRANSLATION).abs() < 1e-12);
        assert!(
            (a.delta[0] / a.delta[1] - 0.75).abs() < 1e-12,
            "direction kept"
        );
        assert_eq!(&a.delta[3..], &[MAX_STEP_ROTATION, -MAX_STEP_ROTATION, 0.0]);
        assert_eq!(a.gripper, 0.0, "a NaN gripper keeps the last command");
        let huge = sanitize(
            &Action {
                delta: [1e200, 0.0, -1e300, 0.0, 0.0, 0.0],
                gripper: 1.0,
            },
            1.0,
        );
        let t = Vector3::new(huge.delta[0], huge.delta[1], huge.delta[2]);
        assert!((t.norm() - MAX_STEP_TRANSLATION).abs() < 1e-12, "{t:?}");
        assert!(huge.delta[0] > 0.0 && huge.delta[2] < 0.0);
    }

    #[test]
    fn a_target_pose_moves_and_turns_the_tcp_in_the_base_frame() {
        let tcp = Pose::from_parts(
            Translation3::new(0.4, 0.0, 0.3),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        );
        let t = target_pose(
            &tcp,
            &Action {
                delta: [0.01, -0.02, 0.03, 0.0, 0.0, 0.1],
                gripper: 1.0,
            },
        );
        assert!((t.translation.vector - Vector3::new(0.41, -0.02, 0.33)).norm() < 1e-12);
        let turn = t.rotation * tcp.rotation.inverse();
        assert!((turn.angle() - 0.1).abs() < 1e-9);
        assert!((turn.axis().unwrap().into_inner() - Vector3::z()).norm() < 1e-9);
    }
}
