//! Where the gripper goes: grasp, placement and alignment poses per shape.
//!
//! TCP convention (the Panda's): the TCP z axis points out of the fingers (the approach
//! direction) and the fingers close along its y axis. The ready pose has the TCP looking
//! straight down with x along +x, so a top grasp is a rotation of that about world z.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

use super::belief::{Approach, Belief, ObjectBelief};
use crate::robot::Pose;
use crate::scene::Shape;

/// Largest opening of the Panda gripper.
pub const MAX_OPENING: f64 = 0.08;

/// How far below an object's top the TCP sits in a top grasp (at most half the height): the
/// hand body ends 2.3 cm above the TCP, so deeper would press the object into the table.
const TOP_GRASP_DEPTH: f64 = 0.02;

/// How far below its top the TCP may go at most in a top grasp of a round object: the hand
/// body ends 2.3 cm above the TCP, less a 1.5 mm margin so it never presses on the object.
const HAND_CLEARANCE: f64 = 0.0215;

/// Margin added to an object's width for the default pre-grasp opening.
const OPENING_MARGIN: f64 = 0.02;

/// Gap left under a placed object so it is set down, not pushed into the support.
const PLACE_CLEARANCE: f64 = 0.005;

/// The top-down TCP orientation turned by `yaw` about world z.
fn top_down(yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)
        * UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0)
}

/// The hand yaw that closes the fingers along horizontal axis `axis`, folded into
/// (centre − π/2, centre + π/2]: the gripper is symmetric, so of the two turns the one
/// nearest `centre` is chosen.
fn yaw_closing_along(axis: Vector3<f64>, centre: f64) -> f64 {
    // At yaw θ the closing axis (TCP y) is (sin θ, −cos θ, 0).
    let mut theta = axis.x.atan2(-axis.y);
    while theta > centre + std::f64::consts::FRAC_PI_2 {
        theta -= std::f64::consts::PI;
    }
    while theta <= centre - std::f64::consts::FRAC_PI_2 {
        theta += std::f64::consts::PI;
    }
    theta
}

/// The hand yaw that looks radially out from the base at `position`: the arm reaches it by
/// turning its first joint, leaving the wrist near its ready angle.
fn radial_yaw(position: &Vector3<f64>) -> f64 {
    if position.x.abs() + position.y.abs() < 1e-9 {
        0.0
    } else {
        position.y.atan2(position.x)
    }
}

/// Nearer the base axis than this, a top grasp of a ball tilts the fingers towards the base,
/// metres.
const TILT_FROM: f64 = 0.34;

/// The most it tilts them (at [`TILT_FROM`] less [`TILT_RAMP`] and nearer), radians.
const MAX_TILT: f64 = 0.5;

/// Over how much nearer the tilt grows from nothing to [`MAX_TILT`], metres.
const TILT_RAMP: f64 = 0.06;

/// How far a top grasp of a ball at `position` tilts the fingers towards the base, radians.
fn near_base_tilt(position: &Vector3<f64>) -> f64 {
    let r = Vector3::new(position.x, position.y, 0.0).norm();
    MAX_TILT * ((TILT_FROM - r) / TILT_RAMP).clamp(0.0, 1.0)
}

/// The horizontal axis across which an object is narrowest (for boxes), in the base frame.
fn narrow_axis(object: &ObjectBelief) -> Option<Vector3<f64>> {
    let (c, s) = (object.yaw.cos(), object.yaw.sin());
    match object.shape {
        Shape::Box { size } | Shape::Container { size, .. } => Some(if size[0] <= size[1] {
            Vector3::new(c, s, 0.0)
        } else {
            Vector3::new(-s, c, 0.0)
        }),
        Shape::Cylinder { .. } | Shape::Sphere { .. } => None,
    }
}

/// The yaw a top grasp of `object` uses: across its narrow axis (the turn nearest the radial
/// direction), or the radial direction itself for round shapes.
pub fn grasp_yaw(object: &ObjectBelief) -> f64 {
    let radial = radial_yaw(&object.position);
    narrow_axis(object).map_or(radial, |axis| yaw_closing_along(axis, radial))
}

/// How far `object` reaches from its centre along horizontal direction `d` (a unit vector).
fn depth_along(object: &ObjectBelief, d: Vector3<f64>) -> f64 {
    match object.shape {
        Shape::Cylinder { radius, .. } | Shape::Sphere { radius } => radius,
        Shape::Box { size } | Shape::Container { size, .. } => {
            let (c, s) = (object.yaw.cos(), object.yaw.sin());
            let ax = Vector3::new(c, s, 0.0);
            let ay = Vector3::new(-s, c, 0.0);
            (size[0] * d.dot(&ax).abs() + size[1] * d.dot(&ay).abs()) / 2.0
        }
    }
}

/// The TCP pose that grasps `object` with `plan`.
pub fn grasp_pose(object: &ObjectBelief, belief: &Belief) -> Pose {
    let plan = belief.grasp(&object.id);
    let offset = UnitQuaternion::from_euler_angles(0.0, 0.0, object.yaw) * plan.point;
    let centre = object.position + offset;
    match plan.approach {
        Approach::Top => {
            let half_h = object.half_extents().z;
            let depth = match object.shape {
                // A sphere is gripped at its equator, where the pads' squeeze is horizontal,
                // or as near it as the hand allows: above it the squeeze pushes the ball out
                // and down (the pads are 18.5 mm tall, centred on the TCP).
                Shape::Sphere { radius } => radius.min(HAND_CLEARANCE),
                _ => TOP_GRASP_DEPTH.min(half_h),
            };
            let z = object.top() - depth;
            // Near the base a hand looking straight down folds the elbow to its limit, so
            // the straight way down leaves the workspace: a ball is taken with the fingers
            // tilted towards the base about the closing axis, which moves the wrist outward.
            // (Tilted over a can's rim the palm would hit it, and the fingertips would reach
            // the table beside a flat object.)
            let tilt = match object.shape {
                Shape::Sphere { .. } => near_base_tilt(&centre),
                _ => 0.0,
            };
            let tilt = UnitQuaternion::from_euler_angles(0.0, -tilt, 0.0);
            Pose::from_parts(
                Vector3::new(centre.x, centre.y, z).into(),
                top_down(grasp_yaw(object)) * tilt,
            )
        }
        side => {
            let z_axis = side.vector();
            let y_axis = z_axis.cross(&Vector3::z()).normalize();
            let x_axis = y_axis.cross(&z_axis);
            let rotation = Rotation3::from_basis_unchecked(&[x_axis, y_axis, z_axis]);
            // The pads close at the centre's height, but the hand body ends 2.3 cm behind
            // the TCP: for an object deeper than that along the approach the TCP stops short
            // of the centre, or the palm would run into the object's near side.
            let back_off = (depth_along(object, z_axis) - HAND_CLEARANCE).max(0.0);
            Pose::from_parts(
                (centre - z_axis * back_off).into(),
                UnitQuaternion::from_rotation_matrix(&rotation),
            )
        }
    }
}

/// The object's width across the fingers for a grasp from `approach`.
pub fn grasp_width(object: &ObjectBelief, approach: Approach) -> f64 {
    match object.shape {
        Shape::Cylinder { radius, .. } | Shape::Sphere { radius } => 2.0 * radius,
        Shape::Box { size } | Shape::Container { size, .. } => match approach {
            Approach::Top => size[0].min(size[1]),
            side => {
                // Extent of the box along the closing axis (horizontal, across the approach).
                let closing = side.vector().cross(&Vector3::z());
                let (c, s) = (object.yaw.cos(), object.yaw.sin());
                let ax = Vector3::new(c, s, 0.0);
                let ay = Vector3::new(-s, c, 0.0);
                size[0] * closing.dot(&ax).abs() + size[1] * closing.dot(&ay).abs()
            }
        },
    }
}

/// The planned pre-grasp opening: the width set by `set_opening`, else the object's width plus a margin.
pub fn opening(object: &ObjectBelief, belief: &Belief) -> f64 {
    belief.next_opening.unwrap_or_else(|| {
        (grasp_width(object, belief.grasp(&object.id).approach) + OPENING_MARGIN).min(MAX_OPENING)
    })
}

/// The TCP pose that sets the held object on (or into) `target`, including the placement offset.
/// `None` when nothing is held.
pub fn place_pose(target: &ObjectBelief, belief: &Belief) -> Option<Pose> {
    let (held_id, tcp_in_object) = belief.held.as_ref()?;
    let held = belief.objects.get(held_id)?;
    let offset = belief
        .place_offsets
        .get(&target.id)
        .copied()
        .unwrap_or_else(Vector3::zeros);
    let z = target.support_height() + held.half_extents().z + PLACE_CLEARANCE + offset.z;
    let object_pose = Pose::from_parts(
        Vector3::new(
            target.position.x + offset.x,
            target.position.y + offset.y,
            z,
        )
        .into(),
        UnitQuaternion::from_euler_angles(0.0, 0.0, held.yaw),
    );
    let tcp = object_pose * tcp_in_object;
    if !matches!(held.shape, Shape::Sphere { .. }) || (tcp.rotation * Vector3::z()).z < -0.999 {
        return Some(tcp);
    }
    // A ball taken with the fingers tilted near the base is set down with the hand looking
    // straight down again, turned about the ball's centre (a ball looks the same any way
    // round): tilted far out, the wrist would be beyond reach.
    let closing = tcp.rotation * Vector3::y();
    let upright = top_down(closing.x.atan2(-closing.y));
    let turn = upright * tcp.rotation.inverse();
    let centre = object_pose.translation.vector;
    Some(Pose::from_parts(
        (centre + turn * (tcp.translation.vector - centre)).into(),
        upright,
    ))
}

/// `pose` turned about world z so that a top-down gripper closes across `object`'s narrow axis.
pub fn aligned(pose: &Pose, object: &ObjectBelief) -> Pose {
    let z_axis = pose.rotation * Vector3::z();
    if z_axis.z < -0.7 {
        return Pose::from_parts(pose.translation, top_down(grasp_yaw(object)));
    }
    // Not top-down: turn about world z by the yaw difference of the closing axes.
    let y_axis = pose.rotation * Vector3::y();
    let current = yaw_closing_along(
        Vector3::new(y_axis.x, y_axis.y, 0.0),
        radial_yaw(&pose.translation.vector),
    );
    let turn = UnitQuaternion::from_euler_angles(0.0, 0.0, grasp_yaw(object) - current);
    Pose::from_parts(pose.translation, turn * pose.rotation)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exec::belief::GraspPlan;

    fn cube(yaw: f64) -> ObjectBelief {
        ObjectBelief {
            id: "c".into(),
            shape: Shape::Box {
                size: [0.04, 0.08, 0.05],
            },
            position: Vector3::new(0.5, 0.0, 0.025),
            yaw,
        }
    }

    fn belief_with(o: &ObjectBelief) -> Belief {
        let mut b = Belief {
            objects: Default::default(),
            grasps: Default::default(),
            next_opening: None,
            place_offsets: Default::default(),
            held: None,
        };
        b.objects.insert(o.id.clone(), o.clone());
        b
    }

    #[test]
    fn top_grasp_closes_across_the_narrow_side() {
        for yaw in [0.0, 0.4, -1.2, 2.0] {
            let c = cube(yaw);
            let p = grasp_pose(&c, &belief_with(&c));
            let closing = p.rotation * Vector3::y();
            let narrow = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
            assert!(closing.dot(&narrow).abs() > 0.999, "yaw {yaw}");
            assert!((p.rotation * Vector3::z()).z < -0.999, "points down");
            // 2 cm below the 5 cm top.
            assert!((p.translation.z - 0.03).abs() < 1e-12);
        }
        assert_eq!(opening(&cube(0.0), &belief_with(&cube(0.0))), 0.06);
    }

    #[test]
    fn a_ball_is_gripped_as_near_its_equator_as_the_hand_allows() {
        for (radius, above_centre) in [(0.03, 0.0085), (0.037, 0.0155), (0.015, 0.0)] {
            let ball = ObjectBelief {
                id: "b".into(),
                shape: Shape::Sphere { radius },
                position: Vector3::new(0.5, 0.1, radius),
                yaw: 0.0,
            };
            let p = grasp_pose(&ball, &belief_with(&ball));
            let z = p.translation.z - radius;
            assert!((z - above_centre).abs() < 1e-12, "r {radius}: {z}");
            // The pads (18.5 mm tall, centred on the TCP) reach below the equator where the
            // hand leaves room, and the hand (2.3 cm above the TCP) clears the top.
            assert!(ball.top() - p.translation.z < 0.023);
        }
    }

    #[test]
    fn side_grasp_points_along_the_approach() {
        let c = cube(0.0);
        let mut b = belief_with(&c);
        b.grasps.insert(
            "c".into(),
            GraspPlan {
                point: Vector3::zeros(),
                approach: Approach::Front,
            },
        );
        let p = grasp_pose(&c, &b);
        assert!(((p.rotation * Vector3::z()) - Vector3::x()).norm() < 1e-12);
        assert!((grasp_width(&c, Approach::Front) - 0.08).abs() < 1e-12);
    }

    #[test]
    fn a_side_grasp_keeps_the_palm_off_a_wide_object() {
        // A can 6.6 cm across: with the TCP at its axis the palm (2.3 cm behind the TCP)
        // would be inside it, so the TCP stops 3.3 - 2.15 cm short of the axis.
        let can = ObjectBelief {
            id: "can".into(),
            shape: Shape::Cylinder {
                radius: 0.033,
                height: 0.12,
            },
            position: Vector3::new(0.5, 0.1, 0.06),
            yaw: 0.0,
        };
        let mut b = belief_with(&can);
        b.grasps.insert(
            "can".into(),
            GraspPlan {
                point: Vector3::zeros(),
                approach: Approach::Front,
            },
        );
        let p = grasp_pose(&can, &b);
        assert!((p.translation.x - (0.5 - (0.033 - HAND_CLEARANCE))).abs() < 1e-12);
        assert!((p.translation.y - 0.1).abs() < 1e-12 && (p.translation.z - 0.06).abs() < 1e-12);
        // A thin object needs no back-off: the TCP is at its centre.
        let mut thin = can.clone();
        thin.shape = Shape::Cylinder {
            radius: 0.015,
            height: 0.12,
        };
        let p = grasp_pose(&thin, &b);
        assert!((p.translation.x - 0.5).abs() < 1e-12);
    }

    #[test]
    fn placing_keeps_the_grasp_transform() {
        let c = cube(0.0);
        let plate = ObjectBelief {
            id: "p".into(),
            shape: Shape::Cylinder {
                radius: 0.1,
                height: 0.02,
            },
            position: Vector3::new(0.4, -0.2, 0.01),
            yaw: 0.0,
        };
        let mut b = belief_with(&c);
        b.objects.insert("p".into(), plate.clone());
        let tcp = grasp_pose(&c, &b);
        b.held = Some(("c".into(), c.pose().inv_mul(&tcp)));
        b.place_offsets
            .insert("p".into(), Vector3::new(0.0, -0.01, 0.0));
        let place = place_pose(&plate, &b).unwrap();
        let object_at = place * b.held.as_ref().unwrap().1.inverse();
        assert!((object_at.translation.z - (0.02 + 0.025 + PLACE_CLEARANCE)).abs() < 1e-12);
        assert!((object_at.translation.y - (-0.21)).abs() < 1e-12);
    }

    #[test]
    fn a_ball_near_the_base_is_taken_with_the_fingers_tilted_towards_it() {
        let ball_at = |x: f64, y: f64| ObjectBelief {
            id: "b".into(),
            shape: Shape::Sphere { radius: 0.03 },
            position: Vector3::new(x, y, 0.03),
            yaw: 0.0,
        };
        let approach = |o: &ObjectBelief| grasp_pose(o, &belief_with(o)).rotation * Vector3::z();
        // Out from the base the fingers point straight down.
        assert!(approach(&ball_at(0.5, 0.0)).z < -0.999);
        assert!(approach(&ball_at(0.34, 0.0)).z < -0.999);
        // Near it they lean towards the base by up to 0.5 rad, the pads still closing
        // horizontally and the grasp point unchanged.
        for (x, y) in [(0.26, 0.05), (0.2, -0.1)] {
            let ball = ball_at(x, y);
            let pose = grasp_pose(&ball, &belief_with(&ball));
            let z = approach(&ball);
            let inward = -Vector3::new(x, y, 0.0).normalize();
            assert!((z.z + MAX_TILT.cos()).abs() < 1e-9, "{z:?}");
            assert!((z.dot(&inward) - MAX_TILT.sin()).abs() < 1e-9, "{z:?}");
            assert!((pose.rotation * Vector3::y()).z.abs() < 1e-12);
            assert!((pose.translation.vector.xy() - Vector3::new(x, y, 0.0).xy()).norm() < 1e-12);
        }
        // Halfway along the ramp, half the tilt.
        let z = approach(&ball_at(TILT_FROM - TILT_RAMP / 2.0, 0.0));
        assert!((z.z + (MAX_TILT / 2.0).cos()).abs() < 1e-9);
        // Other shapes keep a straight top grasp wherever they are.
        let mut can = ball_at(0.26, 0.05);
        can.shape = Shape::Cylinder {
            radius: 0.033,
            height: 0.12,
        };
        assert!(approach(&can).z < -0.999);
    }

    #[test]
    fn a_ball_taken_tilted_is_set_down_with_the_hand_straight_again() {
        let ball = ObjectBelief {
            id: "b".into(),
            shape: Shape::Sphere { radius: 0.03 },
            position: Vector3::new(0.26, 0.05, 0.03),
            yaw: 0.0,
        };
        let plate = ObjectBelief {
            id: "p".into(),
            shape: Shape::Box {
                size: [0.2, 0.2, 0.02],
            },
            position: Vector3::new(0.6, -0.1, 0.01),
            yaw: 0.0,
        };
        let mut b = belief_with(&ball);
        b.objects.insert(plate.id.clone(), plate.clone());
        let grasp = grasp_pose(&ball, &b);
        assert!((grasp.rotation * Vector3::z()).z > -0.999);
        b.held = Some((ball.id.clone(), ball.pose().inv_mul(&grasp)));
        let place = place_pose(&plate, &b).unwrap();
        assert!((place.rotation * Vector3::z()).z < -1.0 + 1e-12);
        // The fingers still close along the same horizontal axis, and the hand turned about
        // the ball's centre, which rests on the plate: the TCP is as far from it as at the
        // grasp.
        let closing = |p: &Pose| p.rotation * Vector3::y();
        assert!(closing(&place).dot(&closing(&grasp)) > 1.0 - 1e-12);
        let centre = Vector3::new(0.6, -0.1, 0.02 + 0.03 + PLACE_CLEARANCE);
        let above = grasp.translation.z - ball.position.z;
        assert!(((place.translation.vector - centre).norm() - above).abs() < 1e-9);
        assert!(place.translation.z > centre.z);
    }
}
