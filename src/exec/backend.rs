//! Where grounded motions are carried out: the interpreter plans, a backend executes.
//!
//! [`KinematicBackend`] executes instantly and ideally (the held object moves rigidly with
//! the hand, a released object drops onto what is below it). `vlamotor ground` uses it to
//! print a deterministic plan; the physics backend (rapier) implements the same trait.

use nalgebra::Vector3;

use super::belief::ObjectBelief;
use super::feedback::ErrorKind;
use super::geometry::{MAX_OPENING, grasp_width};
use crate::motion::Trajectory;
use crate::robot::{JointConfig, Pose, Robot};

/// A failure the world reports while executing.
#[derive(Debug, Clone, PartialEq)]
pub struct RuntimeIssue {
    /// Its kind.
    pub kind: ErrorKind,
    /// What happened.
    pub message: String,
}

/// The world the interpreter acts on.
pub trait Backend {
    /// The arm's joint configuration now.
    fn joints(&self) -> JointConfig;
    /// The gripper opening now, metres.
    fn gripper_width(&self) -> f64;
    /// Follow a timed joint trajectory to its end.
    fn follow(&mut self, trajectory: &Trajectory) -> Result<(), RuntimeIssue>;
    /// Move the fingers to `width`.
    fn set_gripper(&mut self, width: f64);
    /// Close the fingers until they touch something; returns the final width.
    fn close_gripper(&mut self) -> f64;
    /// Close on `object`; an error when the fingers do not end holding it.
    fn grasp(&mut self, object: &ObjectBelief) -> Result<(), RuntimeIssue>;
    /// Open fully, letting go of anything held.
    fn open_gripper(&mut self);
    /// Let time pass.
    fn wait(&mut self, seconds: f64);
    /// The true pose of an object (centre, yaw), as perception would report it.
    fn locate(&mut self, id: &str) -> Option<(Vector3<f64>, f64)>;
    /// Seconds of simulated time so far.
    fn time(&self) -> f64;
}

/// Ideal, instantaneous execution for grounding.
#[derive(Debug, Clone)]
pub struct KinematicBackend {
    robot: Robot,
    q: JointConfig,
    width: f64,
    objects: Vec<ObjectBelief>,
    held: Option<(usize, Pose)>,
    time: f64,
}

impl KinematicBackend {
    /// Start at `q` with the fingers open and the objects where `objects` says.
    pub fn new(robot: Robot, q: JointConfig, objects: Vec<ObjectBelief>) -> KinematicBackend {
        KinematicBackend {
            robot,
            q,
            width: MAX_OPENING,
            objects,
            held: None,
            time: 0.0,
        }
    }

    fn carry(&mut self) {
        if let Some((i, object_in_tcp)) = self.held {
            let tcp = self.robot.fk(&self.q);
            let pose = tcp * object_in_tcp;
            if let Some(o) = self.objects.get_mut(i) {
                o.position = pose.translation.vector;
                o.yaw = pose.rotation.euler_angles().2;
            }
        }
    }

    /// The highest support top under `xy` other than object `skip` (the table is z = 0).
    fn support_under(&self, xy: (f64, f64), skip: usize) -> f64 {
        self.objects
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != skip)
            .filter(|(_, o)| {
                let h = o.half_extents();
                let local = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, -o.yaw)
                    * Vector3::new(xy.0 - o.position.x, xy.1 - o.position.y, 0.0);
                local.x.abs() <= h.x && local.y.abs() <= h.y
            })
            .map(|(_, o)| o.support_height())
            .fold(0.0, f64::max)
    }
}

impl Backend for KinematicBackend {
    fn joints(&self) -> JointConfig {
        self.q.clone()
    }

    fn gripper_width(&self) -> f64 {
        self.width
    }

    fn follow(&mut self, trajectory: &Trajectory) -> Result<(), RuntimeIssue> {
        if let Some(end) = trajectory.waypoints().last() {
            self.q = end.clone();
        }
        self.time += trajectory.duration();
        self.carry();
        Ok(())
    }

    fn set_gripper(&mut self, width: f64) {
        self.width = width.clamp(0.0, MAX_OPENING);
    }

    fn close_gripper(&mut self) -> f64 {
        self.width = match self.held {
            Some((i, _)) => self
                .objects
                .get(i)
                .map_or(0.0, |o| grasp_width(o, super::belief::Approach::Top)),
            None => 0.0,
        };
        self.width
    }

    fn grasp(&mut self, object: &ObjectBelief) -> Result<(), RuntimeIssue> {
        let Some(index) = self.objects.iter().position(|o| o.id == object.id) else {
            return Err(RuntimeIssue {
                kind: ErrorKind::InvalidState,
                message: format!("there is no object `{}`", object.id),
            });
        };
        let truth = self.objects[index].clone();
        let tcp = self.robot.fk(&self.q);
        // The TCP must be inside the object's bounding box (slightly enlarged) to hold it.
        let local = truth
            .pose()
            .inverse_transform_point(&nalgebra::Point3::from(tcp.translation.vector));
        let h = truth.half_extents();
        let inside = local.x.abs() <= h.x + 0.01
            && local.y.abs() <= h.y + 0.01
            && local.z.abs() <= h.z + 0.01;
        let approach_z = tcp.rotation * Vector3::z();
        let approach = if approach_z.z < -0.7 {
            super::belief::Approach::Top
        } else if approach_z.x.abs() > approach_z.y.abs() {
            super::belief::Approach::Front
        } else {
            super::belief::Approach::Left
        };
        let width = grasp_width(&truth, approach);
        if self.width + 1e-4 < width {
            // The opening is reported as it was, before the fingers closed on top.
            let before = self.width;
            self.width = 0.0;
            return Err(RuntimeIssue {
                kind: ErrorKind::GraspMissed,
                message: format!(
                    "the gripper was open {:.1} cm but `{}` is {:.1} cm wide: the fingers landed on it",
                    before * 100.0,
                    truth.id,
                    width * 100.0
                ),
            });
        }
        if !inside {
            self.width = 0.0;
            let d = (tcp.translation.vector - truth.position).norm();
            return Err(RuntimeIssue {
                kind: ErrorKind::GraspMissed,
                message: format!(
                    "the fingers closed {:.1} cm from the centre of `{}`, beside it",
                    d * 100.0,
                    truth.id
                ),
            });
        }
        self.width = width;
        self.held = Some((index, tcp.inv_mul(&truth.pose())));
        Ok(())
    }

    fn open_gripper(&mut self) {
        self.width = MAX_OPENING;
        if let Some((i, _)) = self.held.take() {
            let xy = self.objects.get(i).map(|o| (o.position.x, o.position.y));
            if let Some(xy) = xy {
                let support = self.support_under(xy, i);
                if let Some(o) = self.objects.get_mut(i) {
                    o.position.z = support + o.half_extents().z;
                }
            }
        }
    }

    fn wait(&mut self, seconds: f64) {
        self.time += seconds;
    }

    fn locate(&mut self, id: &str) -> Option<(Vector3<f64>, f64)> {
        self.objects
            .iter()
            .find(|o| o.id == id)
            .map(|o| (o.position, o.yaw))
    }

    fn time(&self) -> f64 {
        self.time
    }
}
