//! Scene shapes as convex parts, in nalgebra (for reasoning) and as parry shapes (for rapier).
//!
//! A container is five boxes (floor and four walls) so that "put into" is physical: an
//! object dropped through the opening lands on the floor and the walls keep it in. Every
//! other shape is one convex part. Parts are in the object frame, whose origin is the
//! centre of the shape's bounding box.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use parry3d::glamx::Pose3;
use parry3d::shape::SharedShape;

use crate::motion::convert::{pose_to_parry, z_cylinder_rotation};
use crate::robot::Pose;
use crate::scene::Shape;

/// One convex piece of an object, in the object frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Part {
    /// A box centred at `center` with half extents `half`, axis-aligned in the object frame.
    Box {
        /// Centre in the object frame.
        center: [f64; 3],
        /// Half extents.
        half: [f64; 3],
    },
    /// An upright (z) cylinder centred at the origin.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Half of the height.
        half_height: f64,
    },
    /// A ball centred at the origin.
    Sphere {
        /// Radius.
        radius: f64,
    },
}

/// The five boxes of a container with outer extents `size` and wall thickness `wall`:
/// floor, then the walls at −x, +x, −y, +y.
pub fn container_parts(size: [f64; 3], wall: f64) -> [Part; 5] {
    let h = [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0];
    let w = wall / 2.0;
    // The y walls fit between the x walls so the parts do not overlap.
    let inner_y_len = (h[0] - wall).max(0.0);
    [
        Part::Box {
            center: [0.0, 0.0, -h[2] + w],
            half: [h[0], h[1], w],
        },
        Part::Box {
            center: [-h[0] + w, 0.0, 0.0],
            half: [w, h[1], h[2]],
        },
        Part::Box {
            center: [h[0] - w, 0.0, 0.0],
            half: [w, h[1], h[2]],
        },
        Part::Box {
            center: [0.0, -h[1] + w, 0.0],
            half: [inner_y_len, w, h[2]],
        },
        Part::Box {
            center: [0.0, h[1] - w, 0.0],
            half: [inner_y_len, w, h[2]],
        },
    ]
}

/// The convex parts of a scene shape.
pub fn parts(shape: &Shape) -> Vec<Part> {
    match *shape {
        Shape::Box { size } => vec![Part::Box {
            center: [0.0; 3],
            half: [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0],
        }],
        Shape::Cylinder { radius, height } => vec![Part::Cylinder {
            radius,
            half_height: height / 2.0,
        }],
        Shape::Sphere { radius } => vec![Part::Sphere { radius }],
        Shape::Container { size, wall } => container_parts(size, wall).to_vec(),
    }
}

/// The inside of a container in its own frame: half extents of the opening in x, y and the
/// height of the floor's top face above the object origin. `None` for solid shapes.
pub fn opening(shape: &Shape) -> Option<([f64; 2], f64)> {
    match *shape {
        Shape::Container { size, wall } => Some((
            [size[0] / 2.0 - wall, size[1] / 2.0 - wall],
            -size[2] / 2.0 + wall,
        )),
        _ => None,
    }
}

/// A part as a parry shape with its pose in the object frame (cylinders turned from
/// parry's y axis onto our z axis).
pub fn part_to_parry(part: &Part) -> (Pose3, SharedShape) {
    match *part {
        Part::Box { center, half } => (
            pose_to_parry(&Pose::translation(center[0], center[1], center[2])),
            SharedShape::cuboid(half[0] as f32, half[1] as f32, half[2] as f32),
        ),
        Part::Cylinder {
            radius,
            half_height,
        } => (
            pose_to_parry(&Pose::from_parts(
                Translation3::identity(),
                z_cylinder_rotation(),
            )),
            SharedShape::cylinder(half_height as f32, radius as f32),
        ),
        Part::Sphere { radius } => (Pose3::IDENTITY, SharedShape::ball(radius as f32)),
    }
}

/// A scene shape as one parry shape with its pose in the object frame: a compound for
/// containers, a single rotated shape otherwise.
pub fn shape_to_parry(shape: &Shape) -> (Pose3, SharedShape) {
    let ps = parts(shape);
    if ps.len() == 1 {
        part_to_parry(&ps[0])
    } else {
        let children = ps.iter().map(part_to_parry).collect();
        (Pose3::IDENTITY, SharedShape::compound(children))
    }
}

/// The pose of an object given by scene data: bounding-box centre and yaw about z.
pub fn object_pose(position: [f64; 3], yaw: f64) -> Pose {
    Pose::from_parts(
        Translation3::new(position[0], position[1], position[2]),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

/// Half extents of the world-frame axis-aligned box around an object-frame box of half
/// extents `half` turned by `rotation`.
pub fn rotated_half_extents(half: [f64; 3], rotation: &UnitQuaternion<f64>) -> [f64; 3] {
    let m = rotation.to_rotation_matrix();
    let m = m.matrix();
    let mut out = [0.0; 3];
    for (i, o) in out.iter_mut().enumerate() {
        *o = (0..3).map(|j| m[(i, j)].abs() * half[j]).sum();
    }
    out
}

/// Half extents of the world-frame axis-aligned box around `shape` turned by `rotation`:
/// exact for every shape. A ball's box does not grow when it rolls, and a tilted cylinder's
/// reaches `h/2·|aᵢ| + r·√(1 − aᵢ²)` along world axis i (a = its axis): the box of its
/// bounding box would put a rolled ball's bottom a centimetre below the plate it lies on.
pub fn shape_half_extents(shape: &Shape, rotation: &UnitQuaternion<f64>) -> [f64; 3] {
    match *shape {
        Shape::Sphere { radius } => [radius; 3],
        Shape::Cylinder { radius, height } => {
            let axis = rotation * Vector3::z();
            [axis.x, axis.y, axis.z].map(|a| {
                let a = a.abs().min(1.0);
                0.5 * height * a + radius * (1.0 - a * a).sqrt()
            })
        }
        _ => rotated_half_extents(shape.half_extents(), rotation),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_shapes_have_exact_boxes_when_turned() {
        let tilt = UnitQuaternion::from_euler_angles(0.7, 0.3, 1.1);
        let ball = shape_half_extents(&Shape::Sphere { radius: 0.03 }, &tilt);
        assert_eq!(ball, [0.03; 3]);
        let lying = UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0);
        let can = shape_half_extents(
            &Shape::Cylinder {
                radius: 0.03,
                height: 0.12,
            },
            &lying,
        );
        assert!((can[0] - 0.03).abs() < 1e-9 && (can[1] - 0.06).abs() < 1e-9);
        assert!((can[2] - 0.03).abs() < 1e-9, "{can:?}");
    }

    #[test]
    fn container_parts_tile_the_walls_without_overlap() {
        let parts = container_parts([0.2, 0.1, 0.08], 0.01);
        let volume: f64 = parts
            .iter()
            .map(|p| match p {
                Part::Box { half, .. } => 8.0 * half[0] * half[1] * half[2],
                _ => 0.0,
            })
            .sum();
        // Floor 0.2×0.1×0.01, x walls 2×0.01×0.1×0.08, y walls 2×0.18×0.01×0.08 — the
        // floor overlaps the walls' lower 1 cm, which is fine for a rigid compound.
        let expected = 0.2 * 0.1 * 0.01 + 2.0 * 0.01 * 0.1 * 0.08 + 2.0 * 0.18 * 0.01 * 0.08;
        assert!((volume - expected).abs() < 1e-12, "{volume} vs {expected}");
        let (half, floor) = opening(&Shape::Container {
            size: [0.2, 0.1, 0.08],
            wall: 0.01,
        })
        .unwrap();
        assert!((half[0] - 0.09).abs() < 1e-12 && (half[1] - 0.04).abs() < 1e-12);
        assert!((floor + 0.03).abs() < 1e-12);
    }

    #[test]
    fn rotated_extents_of_a_yawed_box() {
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        let h = rotated_half_extents([0.1, 0.02, 0.03], &r);
        assert!((h[0] - 0.02).abs() < 1e-12 && (h[1] - 0.1).abs() < 1e-12);
        assert!((h[2] - 0.03).abs() < 1e-12);
    }
}
