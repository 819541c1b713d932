//! Straight-line Cartesian motion (`move_linear`) for approach and retreat.
//!
//! The tip pose is interpolated from the start pose to the target (linear in position,
//! spherical-linear in orientation) in steps of at most `max_step` metres and `max_rot_step`
//! radians. Each step is solved by IK seeded from the previous one, so the arm follows one
//! continuous branch; a joint jump larger than `max_joint_jump` between two steps means the
//! line crosses a singularity or a joint limit and the motion is refused rather than letting
//! the arm swing. Every step, and the joint-space edge between steps, is collision-checked.
//! The dense steps are then thinned to the waypoints needed to stay within
//! [`LinearOptions::joint_tolerance`] of them (so the tip stays within about a millimetre of
//! the line between waypoints), because the timed motion comes to rest at each waypoint.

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
    /// How far (radians, any joint) the returned waypoints may be thinned from the dense IK
    /// solutions: the timed motion stops at every waypoint, so fewer waypoints is a faster,
    /// smoother motion. 0 keeps every step.
    pub joint_tolerance: f64,
}

impl Default for LinearOptions {
    fn default() -> Self {
        Self {
            max_step: 0.005,
            max_rot_step: 0.05,
            max_joint_jump: 0.15,
            joint_tolerance: 1e-3,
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
    Ok(thin(world, &path, options.joint_tolerance, resolution))
}

/// Douglas–Peucker in joint space: keep the waypoints needed to stay within `tolerance` of
/// the dense path, and only where the straight joint edge between kept waypoints is free.
fn thin(
    world: &CollisionWorld,
    path: &[JointConfig],
    tolerance: f64,
    resolution: f64,
) -> Vec<JointConfig> {
    if path.len() <= 2 || tolerance <= 0.0 {
        return path.to_vec();
    }
    let mut keep = vec![false; path.len()];
    keep[0] = true;
    keep[path.len() - 1] = true;
    let mut stack = vec![(0, path.len() - 1)];
    while let Some((a, b)) = stack.pop() {
        if b <= a + 1 {
            continue;
        }
        // Farthest interior waypoint from the chord a–b (max-joint deviation at the same
        // fraction of the chord, by index: the steps are evenly spaced along the line).
        let mut worst = (0.0, a + 1);
        for k in a + 1..b {
            let t = (k - a) as f64 / (b - a) as f64;
            let on_chord = &path[a] + (&path[b] - &path[a]) * t;
            let d = (&path[k] - on_chord).amax();
            if d > worst.0 {
                worst = (d, k);
            }
        }
        let free = || {
            edge_free(
                world,
                path[a].as_slice(),
                path[b].as_slice(),
                resolution,
                0.0,
            )
        };
        if worst.0 > tolerance || !free() {
            keep[worst.1] = true;
            stack.push((a, worst.1));
            stack.push((worst.1, b));
        }
    }
    path.iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(q, _)| q.clone())
        .collect()
}
