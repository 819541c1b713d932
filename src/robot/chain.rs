//! The kinematic model: a serial chain of actuated joints from the base link to the tip link,
//! plus the links that hang off it (the fingers), each placed in one of the chain's frames.
//!
//! Frames are numbered: `0` is the base link, `i + 1` is the frame after actuated joint `i`,
//! and `dof + 1 + k` is side frame `k`. Fixed joints never get a frame of their own: they are
//! folded into the origin of the next joint (or into [`Chain::tip_offset`], or into a link's
//! offset), so forward kinematics costs one multiplication per actuated joint.

use nalgebra::{Unit, Vector3};

use super::Pose;

/// How an actuated joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis; position in radians.
    Revolute,
    /// Translation along the axis; position in metres.
    Prismatic,
}

/// Position, velocity and acceleration limits of one joint (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest position.
    pub lower: f64,
    /// Highest position.
    pub upper: f64,
    /// Largest speed, per second.
    pub velocity: f64,
    /// Largest acceleration, per second squared.
    pub acceleration: f64,
}

impl JointLimits {
    /// `value` moved into `[lower, upper]`.
    pub fn clamp(&self, value: f64) -> f64 {
        value.clamp(self.lower, self.upper)
    }

    /// Whether `value` lies in `[lower, upper]` up to `tolerance`.
    pub fn contains(&self, value: f64, tolerance: f64) -> bool {
        value >= self.lower - tolerance && value <= self.upper + tolerance
    }
}

/// One actuated joint of the chain.
#[derive(Debug, Clone)]
pub struct ChainJoint {
    /// The URDF joint name.
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Transform from the previous chain frame to this joint's frame at position 0, with any
    /// fixed joints in between folded in.
    pub origin: Pose,
    /// Motion axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Limits from the URDF.
    pub limits: JointLimits,
}

/// A frame off the chain: a link reached from a chain link through fixed or prismatic joints.
#[derive(Debug, Clone)]
pub struct SideFrame {
    /// Frame this one is attached to (a chain frame or an earlier side frame).
    pub parent: usize,
    /// Transform from the parent frame at joint position 0.
    pub origin: Pose,
    /// For a prismatic side joint (a finger): its axis and position range. The position is
    /// the finger opening of [`Chain::side_frame_pose`], clamped to this range.
    pub slide: Option<(Unit<Vector3<f64>>, f64, f64)>,
}

/// Where a link sits: in frame `frame`, displaced by `offset`.
#[derive(Debug, Clone)]
pub struct LinkPlacement {
    /// The URDF link name.
    pub name: String,
    /// Frame index (see the module docs).
    pub frame: usize,
    /// Link pose in that frame.
    pub offset: Pose,
    /// Index into [`Chain::links`] of the link its URDF joint hangs it from; `None` for the
    /// root. Kinematics never needs it (frames are folded); viewers drawing the link tree do.
    pub parent: Option<usize>,
}

/// The serial chain between a base link and a tip link, with its side links.
#[derive(Debug, Clone)]
pub struct Chain {
    /// Name of the robot in the URDF.
    pub robot_name: String,
    /// Root link.
    pub base_link: String,
    /// The link whose pose IK solves for (the TCP for the Panda).
    pub tip_link: String,
    /// Actuated joints, base first.
    pub joints: Vec<ChainJoint>,
    /// Transform from the last actuated joint's frame to the tip link.
    pub tip_offset: Pose,
    /// Frames of links off the chain.
    pub side_frames: Vec<SideFrame>,
    /// Every link of the URDF and where it sits.
    pub links: Vec<LinkPlacement>,
}

impl Chain {
    /// Number of actuated joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Number of frames (base, one per joint, side frames).
    pub fn frame_count(&self) -> usize {
        1 + self.joints.len() + self.side_frames.len()
    }

    /// Index of the link named `name`.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Pose of side frame `k` in its parent frame for a finger position `finger` (metres).
    pub fn side_frame_pose(&self, k: usize, finger: f64) -> Pose {
        let side = &self.side_frames[k];
        match side.slide {
            Some((axis, lo, hi)) => {
                let d = finger.clamp(lo, hi);
                side.origin * Pose::translation(axis.x * d, axis.y * d, axis.z * d)
            }
            None => side.origin,
        }
    }
}
