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

use nalgebra::{DVector, Isometry3};

pub use chain::{Chain, JointKind, JointLimits};
pub use ik::{Ik, IkError, IkOptions, IkSolution};
pub use shapes::{LinkGeometry, LinkShape};

/// A rigid transform (metres, unit quaternion) in the robot's base frame unless stated.
pub type Pose = Isometry3<f64>;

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

    /// Load a robot from a URDF file.
    pub fn from_urdf_path(path: &Path, tip: Option<&str>) -> Result<Robot, RobotError> {
        let text = std::fs::read_to_string(path).map_err(|e| RobotError::Io {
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
