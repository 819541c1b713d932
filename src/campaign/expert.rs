//! A scripted expert: a privileged policy that reads object poses from the simulator and
//! steers the TCP through the same grasp and place poses the interpreter grounds skills
//! into (`exec::geometry`), with 7-D delta actions.
//!
//! It is an oracle, not a policy under test: it shows that the episode loop can solve every
//! task, and its episodes are demonstrations for a learned policy. Phases: above the grasp,
//! down to it, close, lift; for the tasks with a target, over the place pose, down, open,
//! back up; then hold.

use nalgebra::{UnitQuaternion, Vector3};

use super::episode::{Action, Observation, Policy, PolicyOutput};
use crate::exec::belief::{Belief, ObjectBelief};
use crate::exec::geometry;
use crate::robot::Pose;
use crate::scene::{Scene, TaskSpec};
use crate::task::TaskKind;

/// Height of the approach and lift waypoints above the grasp or place pose, metres.
const CLEARANCE: f64 = 0.10;

/// A waypoint is reached within this distance, metres, and this angle, radians.
const REACHED: (f64, f64) = (0.006, 0.03);

/// Control steps the fingers get to open, and at least to close.
const GRIPPER_STEPS: usize = 8;

/// Most control steps the fingers get to close: the force servo squeezes slowly, so a light
/// or round object needs longer before the grip is firm.
const MAX_CLOSE_STEPS: usize = 20;

/// The grip counts as settled when the opening changes less than this per control step.
const SETTLED_WIDTH: f64 = 3e-4;

/// Gap between A and B when A is moved near B, beyond their half sizes, metres.
const NEAR_GAP: f64 = 0.04;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    AboveGrasp,
    Grasp,
    Close(usize),
    Lift,
    AbovePlace,
    Place,
    Open(usize),
    Retreat,
    Done,
}

/// The scripted expert.
#[derive(Debug, Clone)]
pub struct ScriptedExpert {
    task: Option<TaskSpec>,
    belief: Option<Belief>,
    phase: Phase,
    grasp: Option<Pose>,
    place: Option<Pose>,
    last_width: f64,
}

impl Default for ScriptedExpert {
    fn default() -> Self {
        ScriptedExpert {
            task: None,
            belief: None,
            phase: Phase::AboveGrasp,
            grasp: None,
            place: None,
            last_width: f64::NAN,
        }
    }
}

fn raised(pose: &Pose, dz: f64) -> Pose {
    let mut p = *pose;
    p.translation.vector.z += dz;
    p
}

/// Largest TCP step while the hand holds the object, metres: the arm's motion is
/// kinematic, so a full-speed step would jerk a light or round object out of the grip.
const CARRY_STEP: f64 = 0.02;

/// The action that moves `tcp` toward `goal`, closed gripper steps limited to
/// [`CARRY_STEP`] (the episode loop clips every step further).
fn toward(tcp: &Pose, goal: &Pose, gripper: f64) -> (Action, bool) {
    let mut dp = goal.translation.vector - tcp.translation.vector;
    if gripper < 0.5 && dp.norm() > CARRY_STEP {
        dp *= CARRY_STEP / dp.norm();
    }
    let turn = goal.rotation * tcp.rotation.inverse();
    let (r, p, y) = turn.euler_angles();
    let reached = (goal.translation.vector - tcp.translation.vector).norm() < REACHED.0
        && turn.angle() < REACHED.1;
    (
        Action {
            delta: [dp.x, dp.y, dp.z, r, p, y],
            gripper,
        },
        reached,
    )
}

impl ScriptedExpert {
    /// The belief of the world now: every object where the simulator has it.
    fn perceive(&self, observation: &Observation<'_>) -> Belief {
        let mut belief = Belief::from_scene(observation.scene);
        for (id, b) in belief.objects.iter_mut() {
            if let Some(o) = observation.world.object(id) {
                b.position = Vector3::from(o.position);
                b.yaw = o.yaw;
            }
        }
        belief
    }

    /// Where A goes: on or into B, or beside B on the table for "move near".
    fn place_pose(&self, belief: &Belief, task: &TaskSpec, scene: &Scene) -> Option<Pose> {
        let target = belief.objects.get(task.target.as_ref()?)?;
        match task.kind {
            TaskKind::PickUp => None,
            TaskKind::PutOn | TaskKind::PutInto => geometry::place_pose(target, belief),
            TaskKind::MoveTo => {
                let held = belief.objects.get(&task.object)?;
                let (_, tcp_in_object) = belief.held.as_ref()?;
                let away = held.position - target.position;
                let dir = Vector3::new(away.x, away.y, 0.0)
                    .try_normalize(1e-6)
                    .unwrap_or_else(|| Vector3::new(-1.0, 0.0, 0.0));
                let reach = target.half_extents().xy().norm() + held.half_extents().xy().norm();
                let xy = target.position + dir * (reach + NEAR_GAP);
                let table = scene.table.top_z;
                let object_pose = Pose::from_parts(
                    Vector3::new(xy.x, xy.y, table + held.half_extents().z + 0.005).into(),
                    UnitQuaternion::from_euler_angles(0.0, 0.0, held.yaw),
                );
                Some(object_pose * tcp_in_object)
            }
        }
    }
}

impl Policy for ScriptedExpert {
    fn name(&self) -> &str {
        "expert"
    }

    fn version(&self) -> &str {
        // Bump when the expert's behaviour changes, so old records are run again.
        "3"
    }

    fn reset(&mut self, _scene: &Scene, task: &TaskSpec) {
        *self = ScriptedExpert {
            task: Some(task.clone()),
            ..ScriptedExpert::default()
        };
    }

    fn act(&mut self, observation: &Observation<'_>) -> Result<PolicyOutput, String> {
        let task = self
            .task
            .clone()
            .ok_or_else(|| "the expert was not reset with a task".to_string())?;
        let tcp = observation.world.ee_pose();
        if self.belief.is_none() {
            let belief = self.perceive(observation);
            let object: &ObjectBelief = belief
                .objects
                .get(&task.object)
                .ok_or_else(|| format!("no object `{}` in the scene", task.object))?;
            self.grasp = Some(geometry::grasp_pose(object, &belief));
            self.belief = Some(belief);
        }
        let grasp = self.grasp.ok_or("no grasp pose")?;
        let (action, next) = match self.phase {
            Phase::AboveGrasp => {
                let (a, done) = toward(&tcp, &raised(&grasp, CLEARANCE), 1.0);
                (a, done.then_some(Phase::Grasp))
            }
            Phase::Grasp => {
                let (a, done) = toward(&tcp, &grasp, 1.0);
                (a, done.then_some(Phase::Close(0)))
            }
            Phase::Close(n) => {
                let width = observation.world.gripper_width();
                let settled = (width - self.last_width).abs() < SETTLED_WIDTH;
                self.last_width = width;
                let done = (n + 1 >= GRIPPER_STEPS && settled) || n + 1 >= MAX_CLOSE_STEPS;
                if done {
                    // Holding: remember where the hand holds A, for the place pose.
                    let mut belief = self.perceive(observation);
                    if let Some(o) = belief.objects.get(&task.object) {
                        belief.held = Some((task.object.clone(), o.pose().inv_mul(&tcp)));
                    }
                    self.place = self.place_pose(&belief, &task, observation.scene);
                    self.belief = Some(belief);
                }
                (
                    Action::hold(0.0),
                    Some(if done {
                        Phase::Lift
                    } else {
                        Phase::Close(n + 1)
                    }),
                )
            }
            Phase::Lift => {
                let (a, done) = toward(&tcp, &raised(&grasp, CLEARANCE), 0.0);
                let next = match (&self.place, done) {
                    (_, false) => None,
                    (Some(_), true) => Some(Phase::AbovePlace),
                    (None, true) => Some(Phase::Done),
                };
                (a, next)
            }
            Phase::AbovePlace => {
                let place = self.place.ok_or("no place pose")?;
                let (a, done) = toward(&tcp, &raised(&place, CLEARANCE), 0.0);
                (a, done.then_some(Phase::Place))
            }
            Phase::Place => {
                let place = self.place.ok_or("no place pose")?;
                let (a, done) = toward(&tcp, &place, 0.0);
                (a, done.then_some(Phase::Open(0)))
            }
            Phase::Open(n) => (
                Action::hold(1.0),
                Some(if n + 1 >= GRIPPER_STEPS {
                    Phase::Retreat
                } else {
                    Phase::Open(n + 1)
                }),
            ),
            Phase::Retreat => {
                let place = self.place.ok_or("no place pose")?;
                let (a, done) = toward(&tcp, &raised(&place, CLEARANCE), 1.0);
                (a, done.then_some(Phase::Done))
            }
            Phase::Done => {
                let holding = self.place.is_none();
                (Action::hold(if holding { 0.0 } else { 1.0 }), None)
            }
        };
        if let Some(next) = next {
            self.phase = next;
        }
        Ok(PolicyOutput {
            action,
            latent: None,
        })
    }
}
