//! The robot model: URDF loading, forward kinematics, the Jacobian and inverse kinematics.
//!
//! [`Robot`] is a serial chain from a base link to a tip link (the Panda's TCP by default),
//! loaded from a URDF with [`Robot::from_urdf_str`] or the embedded Panda via
//! [`Robot::panda`]. [`Robot::fk`] gives the tip pose, [`Robot::jacobian`] the geometric
//! Jacobian, [`Robot::limits`] the joint limits, and [`Ik`] solves a full 6-D tip pose:
//!
//! ```
//! use vlamotor::robot::{Ik, IkOptions, Robot};
//! let robot = Robot::panda();
//! let ready = robot.ready_pose();
//! let target = robot.fk(&ready);
//! let solution = Ik::new(&robot).solve(&target, &ready, &IkOptions::default()).unwrap();
//! assert!(solution.position_error < 1e-4);
//! ```
//!
//! Invariants: all kinematics is f64 nalgebra in the robot's base frame, metres and radians;
//! [`Pose`] is an `Isometry3<f64>`, [`JointConfig`] one position per actuated joint, base first.
//! This module knows nothing of scenes, collisions or the terminal.

pub mod analytic;
pub mod chain;
mod fk;
pub mod ik;
pub mod shapes;
mod urdf;

use std::path::Path;

use nalgebra::{DVector, Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

pub use chain::{Chain, JointKind, JointLimits};
pub use ik::{Ik, IkError, IkOptions, IkSolution};
pub use shapes::{LinkGeometry, LinkShape};

/// A rigid transform (metres, unit quaternion) in the robot's base frame unless stated.
pub type Pose = Isometry3<f64>;

/// Why numbers given for a pose are not one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PoseError {
    /// A position or quaternion component is NaN or infinite.
    #[error("position and quaternion must be finite numbers")]
    NotFinite,
    /// The quaternion is (numerically) zero, so it names no orientation.
    #[error("the quaternion (x, y, z, w) has zero length and names no orientation")]
    ZeroQuaternion,
}

/// Below this length a quaternion names no orientation: normalising it would only amplify
/// rounding noise into an arbitrary rotation.
const MIN_QUATERNION_NORM: f64 = 1e-9;

/// The unit quaternion for `[x, y, z, w]`, normalised, or why there is none.
///
/// Every quaternion that comes from a user (a `--pose` flag, a problem file, a record) goes
/// through here, so a huge, tiny or non-finite one is handled the same way everywhere. The
/// norm is taken after dividing by the largest component, so `1e200` does not overflow to
/// infinity (which would silently normalise to zero).
pub fn unit_quaternion(q: [f64; 4]) -> Result<UnitQuaternion<f64>, PoseError> {
    if q.iter().any(|v| !v.is_finite()) {
        return Err(PoseError::NotFinite);
    }
    let scale = q.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    if scale == 0.0 {
        return Err(PoseError::ZeroQuaternion);
    }
    let [x, y, z, w] = q.map(|v| v / scale);
    let scaled = Quaternion::new(w, x, y, z);
    // The true norm is `scale * scaled.norm()`; compared that way, it cannot overflow.
    if scaled.norm() < MIN_QUATERNION_NORM / scale {
        return Err(PoseError::ZeroQuaternion);
    }
    Ok(UnitQuaternion::new_normalize(scaled))
}

/// The pose at `position` (metres) with orientation `[x, y, z, w]` (normalised), or why the
/// numbers are not a pose: the one constructor for poses given as numbers.
pub fn pose_from_parts(position: [f64; 3], quaternion: [f64; 4]) -> Result<Pose, PoseError> {
    if position.iter().any(|v| !v.is_finite()) {
        return Err(PoseError::NotFinite);
    }
    Ok(Pose::from_parts(
        Translation3::from(Vector3::from(position)),
        unit_quaternion(quaternion)?,
    ))
}

/// One position per actuated joint, base first (radians for revolute, metres for prismatic).
pub type JointConfig = DVector<f64>;

/// The Franka Panda URDF shipped with vlamotor (joint origins and limits of franka_description,
/// capsule and box collision geometry).
pub const PANDA_URDF: &str = include_str!("../../assets/panda.urdf");

/// Tip link used for the embedded Panda: the tool centre point between the finger pads.
pub const PANDA_TIP: &str = "panda_hand_tcp";

/// The Panda's ready pose `[0, -π/4, 0, -3π/4, 0, π/2, π/4]` (the scene's default start).
pub const PANDA_READY: [f64; 7] = crate::scene::READY_JOINTS;

/// Why a robot description or a joint configuration was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RobotError {
    /// The URDF text is not valid URDF.
    #[error("the URDF could not be read: {message}")]
    Urdf {
        /// The parser's message.
        message: String,
    },
    /// The file could not be read.
    #[error("cannot read {path}: {message}")]
    Io {
        /// The path as given.
        path: String,
        /// The operating system's message.
        message: String,
    },
    /// A requested link does not exist.
    #[error("link `{link}` is not in the URDF (links: {known})")]
    NoSuchLink {
        /// The name asked for.
        link: String,
        /// What exists.
        known: String,
    },
    /// The links do not form one tree.
    #[error("link `{link}` {reason}")]
    NotATree {
        /// The link at fault.
        link: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A joint is malformed or of an unsupported type.
    #[error("joint `{joint}`: {reason}")]
    BadJoint {
        /// The joint at fault.
        joint: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A link's collision geometry cannot be used.
    #[error("link `{link}`: {reason}")]
    BadGeometry {
        /// The link at fault.
        link: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A joint configuration has the wrong length.
    #[error("expected {expected} joint positions, found {found}")]
    WrongDof {
        /// The robot's number of joints.
        expected: usize,
        /// What was given.
        found: usize,
    },
    /// A joint position is NaN or infinite.
    #[error("joint `{joint}` position is not a finite number ({value})")]
    NotFinite {
        /// The joint at fault.
        joint: String,
        /// The value given.
        value: f64,
    },
    /// A joint position is outside its limits.
    #[error("joint `{joint}` position {value:.4} is outside its limits [{lower:.4}, {upper:.4}]")]
    OutOfLimits {
        /// The joint at fault.
        joint: String,
        /// The value given.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
}

/// A serial robot arm: its kinematic chain, joint limits and collision geometry.
#[derive(Debug, Clone)]
pub struct Robot {
    chain: Chain,
    geometry: Vec<LinkGeometry>,
    limits: Vec<JointLimits>,
    analytic: Option<analytic::PandaAnalytic>,
}

/// URDF files larger than this are refused (16 MiB; the embedded Panda's is 7 kB).
pub const MAX_URDF_BYTES: u64 = 16 * 1024 * 1024;

impl Robot {
    /// The embedded Franka Panda, tip at the TCP.
    pub fn panda() -> Robot {
        // The embedded description is fixed at build time and covered by tests, so a failure
        // here is a bug in the shipped asset, not a user error.
        Self::from_urdf_str(PANDA_URDF, Some(PANDA_TIP))
            .unwrap_or_else(|e| panic!("embedded Panda URDF is invalid: {e}"))
    }

    /// Load a robot from URDF text; `tip` names the tip link (default: the leaf link with the
    /// most revolute joints above it).
    pub fn from_urdf_str(text: &str, tip: Option<&str>) -> Result<Robot, RobotError> {
        let parsed = urdf::parse(text, tip)?;
        Ok(Self::from_parts(parsed.chain, parsed.geometry))
    }

    /// The robot a scene names: its `robot.urdf` (already resolved against the scene file's
    /// directory by [`crate::scene::Scene::from_path`]), or the embedded Panda. Every command
    /// that builds a robot from a scene goes through here.
    pub fn for_scene(scene: &crate::scene::Scene) -> Result<Robot, RobotError> {
        match &scene.robot.urdf {
            Some(path) => Self::from_urdf_path(Path::new(path), None),
            None => Ok(Self::panda()),
        }
    }

    /// Load a robot from a URDF file (`-` reads standard input) of at most
    /// [`MAX_URDF_BYTES`].
    pub fn from_urdf_path(path: &Path, tip: Option<&str>) -> Result<Robot, RobotError> {
        let text = crate::fsio::read_text(path, MAX_URDF_BYTES).map_err(|e| RobotError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_urdf_str(&text, tip)
    }

    fn from_parts(chain: Chain, geometry: Vec<LinkGeometry>) -> Robot {
        let limits = chain.joints.iter().map(|j| j.limits).collect();
        let mut robot = Robot {
            chain,
            geometry,
            limits,
            analytic: None,
        };
        robot.analytic = analytic::PandaAnalytic::detect(&robot);
        robot
    }

    /// Number of actuated joints.
    pub fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// The kinematic chain (joints, frames, links).
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// Collision shapes of the links.
    pub fn geometry(&self) -> &[LinkGeometry] {
        &self.geometry
    }

    /// Limits of each actuated joint, base first.
    pub fn limits(&self) -> &[JointLimits] {
        &self.limits
    }

    /// Names of the actuated joints, base first.
    pub fn joint_names(&self) -> Vec<&str> {
        self.chain.joints.iter().map(|j| j.name.as_str()).collect()
    }

    /// The closed-form Panda IK, when this robot has the Panda's kinematics.
    pub fn analytic(&self) -> Option<&analytic::PandaAnalytic> {
        self.analytic.as_ref()
    }

    /// A comfortable default configuration: the Panda's ready pose for a Panda, otherwise
    /// each joint at 0 moved into its limits.
    pub fn ready_pose(&self) -> JointConfig {
        if self.analytic.is_some() {
            JointConfig::from_row_slice(&PANDA_READY)
        } else {
            JointConfig::from_iterator(self.dof(), self.limits.iter().map(|l| l.clamp(0.0)))
        }
    }

    /// Whether `q` is within all joint limits (up to `tolerance`).
    pub fn within_limits(&self, q: &[f64], tolerance: f64) -> bool {
        q.len() == self.dof()
            && q.iter()
                .zip(&self.limits)
                .all(|(v, l)| l.contains(*v, tolerance))
    }

    /// Check a configuration from outside (CLI, files): right length, finite, in limits.
    pub fn check_joints(&self, q: &[f64]) -> Result<JointConfig, RobotError> {
        if q.len() != self.dof() {
            return Err(RobotError::WrongDof {
                expected: self.dof(),
                found: q.len(),
            });
        }
        for (i, (&v, l)) in q.iter().zip(&self.limits).enumerate() {
            let joint = self.chain.joints[i].name.clone();
            if !v.is_finite() {
                return Err(RobotError::NotFinite { joint, value: v });
            }
            if !l.contains(v, 1e-9) {
                return Err(RobotError::OutOfLimits {
                    joint,
                    value: v,
                    lower: l.lower,
                    upper: l.upper,
                });
            }
        }
        Ok(JointConfig::from_row_slice(q))
    }
}

#[cfg(test)]
mod pose_tests {
    use super::*;

    #[test]
    fn a_huge_quaternion_normalises_without_overflow() {
        let q = unit_quaternion([1e200, 1e200, 0.0, 0.0]).unwrap();
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let c = q.coords;
        assert!((c.x - h).abs() < 1e-12 && (c.y - h).abs() < 1e-12, "{c:?}");
        assert!(c.z.abs() < 1e-12 && c.w.abs() < 1e-12, "{c:?}");
    }

    #[test]
    fn a_tiny_but_real_quaternion_normalises() {
        let q = unit_quaternion([0.0, 0.0, 0.0, 1e-6]).unwrap();
        assert!((q.coords.w - 1.0).abs() < 1e-12);
    }

    #[test]
    fn zero_and_non_finite_quaternions_are_refused() {
        for q in [[0.0; 4], [0.0, 0.0, 1e-12, 0.0], [5e-324, 0.0, 0.0, 0.0]] {
            assert_eq!(unit_quaternion(q), Err(PoseError::ZeroQuaternion), "{q:?}");
        }
        for q in [
            [f64::NAN, 0.0, 0.0, 1.0],
            [0.0, f64::INFINITY, 0.0, 1.0],
            [0.0, 0.0, f64::NEG_INFINITY, 0.0],
        ] {
            assert_eq!(unit_quaternion(q), Err(PoseError::NotFinite), "{q:?}");
        }
        assert_eq!(
            pose_from_parts([f64::NAN, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
            Err(PoseError::NotFinite)
        );
    }
}
