//! Straight-line Cartesian motion (`move_linear`) for approach and retreat.
//!
//! The tip pose is interpolated from the start pose to the target (linear in position,
//! spherical-linear in orientation) in steps of at most `max_step` metres and `max_rot_step`
//! radians. Each step is solved by IK seeded from the previous one, so the arm follows one
//! continuous branch; a joint jump larger than `max_joint_jump` between two steps means the
//! line crosses a singularity or a joint limit and the motion is refused rather than letting
//! the arm swing. Every step, and the joint-space edge between steps, is collision-checked.

use super::collision::{CollisionWorld, Contact};
use super::rrt::edge_free;
use crate::robot::{Ik, IkError, IkOptions, JointConfig, Pose};

/// Step sizes and checks of a Cartesian line.
#[derive(Debug, Clone)]
pub struct LinearOptions {
    /// Largest position step, metres.
    pub max_step: f64,
    /// Largest orientation step, radians.
    pub max_rot_step: f64,
    /// Largest change of any joint between two steps, radians.
    pub max_joint_jump: f64,
}

impl Default for LinearOptions {
    fn default() -> Self {
        Self {
            max_step: 0.005,
            max_rot_step: 0.05,
            max_joint_jump: 0.15,
        }
    }
}

/// Why a Cartesian line failed, and where along it (fraction 0..1).
#[derive(Debug, Clone, PartialEq)]
pub enum LinearFailure {
    /// IK found no configuration for an intermediate pose.
    Ik {
        /// Fraction of the line.
        fraction: f64,
        /// The IK error.
        error: IkError,
    },
    /// The joints would jump (singularity or limit on the way).
    Jump {
        /// Fraction of the line.
        fraction: f64,
        /// The largest joint change, radians.
        jump: f64,
    },
    /// The line runs into something.
    Collision {
        /// Fraction of the line.
        fraction: f64,
        /// What touches what.
        contact: Option<Contact>,
    },
}

/// Joint waypoints that move the tip along the straight line from `start`'s tip pose to
/// `target`, collision-checked at `resolution`.
pub fn linear_path(
    world: &CollisionWorld,
    start: &JointConfig,
    target: &Pose,
    options: &LinearOptions,
    ik_options: &IkOptions,
    resolution: f64,
) -> Result<Vec<JointConfig>, LinearFailure> {
    let robot = world.robot();
    let from = robot.fk(start);
    let dist = (target.translation.vector - from.translation.vector).norm();
    let angle = from.rotation.angle_to(&target.rotation);
    let n = (dist / options.max_step.max(1e-4))
        .max(angle / options.max_rot_step.max(1e-3))
        .ceil()
        .max(1.0) as usize;
    // Stay on the seed's branch: no random restarts inside a line.
    let ik_options = IkOptions {
        restarts: 0,
        use_analytic: false,
        ..ik_options.clone()
    };
    let ik = Ik::new(robot);
    let mut path = vec![start.clone()];
    let mut q = start.clone();
    for k in 1..=n {
        let s = k as f64 / n as f64;
        let pose = Pose::from_parts(
            from.translation
                .vector
                .lerp(&target.translation.vector, s)
                .into(),
            from.rotation.slerp(&target.rotation, s),
        );
        let next = ik
            .solve(&pose, &q, &ik_options)
            .map_err(|error| LinearFailure::Ik { fraction: s, error })?
            .joints;
        let jump = (&next - &q).amax();
        if jump > options.max_joint_jump {
            return Err(LinearFailure::Jump { fraction: s, jump });
        }
        if !edge_free(world, q.as_slice(), next.as_slice(), resolution, 0.0) {
            let contact = world.check(&next);
            return Err(LinearFailure::Collision {
                fraction: s,
                contact,
            });
        }
        path.push(next.clone());
        q = next;
    }
    Ok(path)
}
