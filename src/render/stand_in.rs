//! A fixed stand-in for the Panda at its ready pose, as render primitives.
//!
//! The renderer draws whatever robot primitives it is given; forward kinematics lives in
//! the robot module. Until a scene's arm can be posed from its joints, benchmarks, tests
//! and documentation images use this one fixed arm: the link capsules of the Panda
//! collision model (REFERENCE.md §Franka Panda) at `scene::READY_JOINTS`, evaluated once
//! offline and written down as numbers, plus two finger boxes. It is data, not kinematics:
//! it does not follow joints or the robot's base.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::world::{Capsule, OrientedBox, RobotGeometry};

/// The Panda's hand pose at the ready configuration (hand z = approach = world −z).
pub fn panda_ready_hand() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.3069, 0.0, 0.5903),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// Twelve link capsules and two finger boxes of the Panda at its ready pose, base at the
/// origin, fingers open 8 cm.
pub fn panda_ready() -> RobotGeometry {
    let c = |a: [f64; 3], b: [f64; 3], radius| Capsule { a, b, radius };
    let capsules = vec![
        c([-0.0900, 0.0, 0.0600], [-0.0600, 0.0, 0.0600], 0.060),
        c([0.0, 0.0, 0.0], [0.0, 0.0, 0.2830], 0.060),
        c([0.0, -0.0600, 0.3330], [0.0, 0.0600, 0.3330], 0.060),
        c([-0.0679, 0.0, 0.4009], [-0.1739, 0.0, 0.5069], 0.060),
        c([-0.1651, 0.0600, 0.6148], [-0.1651, -0.0600, 0.6148], 0.060),
        c([-0.0911, 0.0, 0.6973], [0.0089, 0.0, 0.6973], 0.060),
        c([0.0189, 0.0800, 0.6973], [0.1589, 0.0800, 0.6973], 0.025),
        c([0.2189, 0.0700, 0.6973], [0.2189, -0.0100, 0.6973], 0.050),
        c([0.3069, 0.0, 0.7573], [0.3069, 0.0, 0.6173], 0.040),
        c([0.3069, -0.0550, 0.6153], [0.3069, -0.0650, 0.6153], 0.030),
        c([0.3069, 0.0500, 0.5503], [0.3069, -0.0500, 0.5503], 0.040),
        c([0.3069, 0.0500, 0.4903], [0.3069, -0.0500, 0.4903], 0.020),
    ];
    let hand = panda_ready_hand();
    let finger = |side: f64| OrientedBox {
        // Finger joints sit 5.84 cm along the hand's z; each pad reaches 5.4 cm further.
        pose: hand * Isometry3::translation(0.0, side * 0.046, 0.0584 + 0.027),
        half_extents: [0.011, 0.006, 0.027],
    };
    RobotGeometry {
        capsules,
        boxes: vec![finger(1.0), finger(-1.0)],
    }
}
