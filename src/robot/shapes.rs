//! Collision geometry declared by the robot description: primitives attached to links.
//!
//! Only primitives are accepted (capsule, sphere, box, cylinder) because the collision
//! checker in `motion` computes their distances in closed form; a mesh is a load error.

use nalgebra::{Point3, Vector3};

use super::Pose;

/// A primitive in its link's frame.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkShape {
    /// Points within `radius` of the segment `a`–`b`.
    Capsule {
        /// First end of the core segment.
        a: Point3<f64>,
        /// Second end of the core segment.
        b: Point3<f64>,
        /// Radius around the segment.
        radius: f64,
    },
    /// Points within `radius` of `center`.
    Sphere {
        /// Centre.
        center: Point3<f64>,
        /// Radius.
        radius: f64,
    },
    /// A box centred at `pose` with the given half extents along its axes.
    Box {
        /// Centre and orientation in the link frame.
        pose: Pose,
        /// Half sizes along the box's own x, y, z.
        half_extents: Vector3<f64>,
    },
    /// A cylinder about the z axis of `pose`.
    Cylinder {
        /// Centre and orientation in the link frame.
        pose: Pose,
        /// Radius.
        radius: f64,
        /// Half of the height along z.
        half_height: f64,
    },
}

/// A shape attached to one link.
#[derive(Debug, Clone)]
pub struct LinkGeometry {
    /// Index into [`super::chain::Chain::links`].
    pub link: usize,
    /// The primitive, in that link's frame.
    pub shape: LinkShape,
}
