//! The one seam between vlamotor's f64 nalgebra kinematics and parry's f32 glam types.
//!
//! parry 0.31 uses `glam::Vec3` and `glamx::Pose3` (f32). Nothing else in `motion` touches
//! glam: every conversion goes through the functions here, so precision loss (f32 keeps
//! about 7 digits: 0.1 µm at a metre) happens in one known place. parry's cylinders are
//! y-aligned while ours are z-aligned; the rotation between them is applied here too.

use nalgebra::{Point3, UnitQuaternion, Vector3};
use parry3d::glamx::{Pose3, Quat, Vec3};
use parry3d::shape::{Ball, Capsule, Cuboid, Cylinder, Shape};

use super::geometry::Prim;
use crate::robot::Pose;

/// A nalgebra vector as glam f32.
pub fn vec_to_glam(v: &Vector3<f64>) -> Vec3 {
    Vec3::new(v.x as f32, v.y as f32, v.z as f32)
}

/// A nalgebra point as glam f32.
pub fn point_to_glam(p: &Point3<f64>) -> Vec3 {
    vec_to_glam(&p.coords)
}

/// A nalgebra rotation as a glam f32 quaternion.
pub fn rotation_to_glam(q: &UnitQuaternion<f64>) -> Quat {
    let c = q.coords; // x, y, z, w
    Quat::from_xyzw(c.x as f32, c.y as f32, c.z as f32, c.w as f32).normalize()
}

/// A nalgebra pose as a parry pose.
pub fn pose_to_parry(p: &Pose) -> Pose3 {
    Pose3::from_parts(
        vec_to_glam(&p.translation.vector),
        rotation_to_glam(&p.rotation),
    )
}

/// A glam vector back to nalgebra f64.
pub fn vec_from_glam(v: Vec3) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// A primitive as a parry shape and its pose (z-aligned cylinders rotated into parry's y).
pub fn prim_to_parry(prim: &Prim) -> (Pose3, Box<dyn Shape>) {
    match *prim {
        Prim::Capsule { a, b, radius } => {
            let shape: Box<dyn Shape> = if (b - a).norm_squared() < 1e-24 {
                Box::new(Ball::new(radius as f32))
            } else {
                let c = nalgebra::center(&a, &b);
                Box::new(Capsule::new(
                    point_to_glam(&(a - c.coords)),
                    point_to_glam(&(b - c.coords)),
                    radius as f32,
                ))
            };
            let c = nalgebra::center(&a, &b);
            (Pose3::from_translation(point_to_glam(&c)), shape)
        }
        Prim::Box { pose, half } => (
            pose_to_parry(&pose),
            Box::new(Cuboid::new(vec_to_glam(&half))),
        ),
        Prim::Cylinder {
            pose,
            radius,
            half_height,
        } => {
            // parry's cylinder axis is y; ours is z: rotate y onto z (+90° about x).
            let to_y =
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
            let p = Pose::from_parts(pose.translation, pose.rotation * to_y);
            (
                pose_to_parry(&p),
                Box::new(Cylinder::new(half_height as f32, radius as f32)),
            )
        }
    }
}

/// Distance between two primitives computed by parry (GJK), for pairs without a closed form
/// and as the reference the closed forms are tested against. 0 when they overlap.
pub fn parry_distance(x: &Prim, y: &Prim) -> f64 {
    let (px, sx) = prim_to_parry(x);
    let (py, sy) = prim_to_parry(y);
    match parry3d::query::distance(&px, sx.as_ref(), &py, sy.as_ref()) {
        Ok(d) => d.distance as f64,
        // Every pair of the shapes above is supported by parry's dispatcher; should one not
        // be, report contact: a conservative answer for a collision checker.
        Err(_) => 0.0,
    }
}

/// A glam f32 quaternion back to a nalgebra f64 rotation.
pub fn rotation_from_glam(q: Quat) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        q.w as f64, q.x as f64, q.y as f64, q.z as f64,
    ))
}

/// A parry (or rapier) pose back to a nalgebra f64 pose.
pub fn pose_from_parry(p: &Pose3) -> Pose {
    Pose::from_parts(
        nalgebra::Translation3::from(vec_from_glam(p.translation)),
        rotation_from_glam(p.rotation),
    )
}

/// The rotation that turns parry's y-aligned cylinder axis onto our z axis (+90° about x).
pub fn z_cylinder_rotation() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
}
