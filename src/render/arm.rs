//! The robot drawn at a joint configuration: its collision primitives posed by the robot
//! model's forward kinematics, in the scene frame.
//!
//! This is the only place `render` touches `robot`; everything else draws the
//! [`RobotGeometry`] it is given, so a simulator can pass primitives posed any other way.

use nalgebra::{Isometry3, Translation3, Vector3};

use super::RenderError;
use super::world::{Capsule, OrientedBox, OrientedCylinder, RobotGeometry};
use crate::robot::{LinkShape, Pose, Robot};

impl RobotGeometry {
    /// The robot's primitives at joint positions `q` with the gripper open `gripper_width`
    /// metres, its base standing at `base` in the scene (`scene.robot.base`).
    pub fn posed(
        robot: &Robot,
        q: &[f64],
        gripper_width: f64,
        base: [f64; 3],
    ) -> Result<RobotGeometry, RenderError> {
        let links = link_poses(robot, q, gripper_width, base)?;
        let mut out = RobotGeometry::default();
        for g in robot.geometry() {
            let Some((_, link)) = links.get(g.link) else {
                continue;
            };
            match &g.shape {
                LinkShape::Capsule { a, b, radius } => out.capsules.push(Capsule {
                    a: (link * a).coords.into(),
                    b: (link * b).coords.into(),
                    radius: *radius,
                }),
                LinkShape::Sphere { center, radius } => {
                    let c = (link * center).coords.into();
                    out.capsules.push(Capsule {
                        a: c,
                        b: c,
                        radius: *radius,
                    })
                }
                LinkShape::Box { pose, half_extents } => out.boxes.push(OrientedBox {
                    pose: link * pose,
                    half_extents: (*half_extents).into(),
                }),
                LinkShape::Cylinder {
                    pose,
                    radius,
                    half_height,
                } => out.cylinders.push(OrientedCylinder {
                    pose: link * pose,
                    radius: *radius,
                    half_height: *half_height,
                }),
            }
        }
        Ok(out)
    }
}

/// The scene-frame pose of the link named `name` at `q` (e.g. `panda_hand`, the frame a
/// [`super::WristMount`] is given in), or `None` when the robot has no such link.
pub fn link_pose(
    robot: &Robot,
    q: &[f64],
    gripper_width: f64,
    base: [f64; 3],
    name: &str,
) -> Result<Option<Isometry3<f64>>, RenderError> {
    Ok(link_poses(robot, q, gripper_width, base)?
        .into_iter()
        .find(|(n, _)| n == name)
        .map(|(_, p)| p))
}

fn link_poses(
    robot: &Robot,
    q: &[f64],
    gripper_width: f64,
    base: [f64; 3],
) -> Result<Vec<(String, Pose)>, RenderError> {
    let joints = robot
        .check_joints(q)
        .map_err(|e| RenderError::BadGeometry {
            what: "the robot".into(),
            problem: e.to_string(),
        })?;
    if !(gripper_width.is_finite() && base.iter().all(|b| b.is_finite())) {
        return Err(RenderError::NotFinite {
            what: "robot base or gripper width",
        });
    }
    let shift = Translation3::from(Vector3::from(base));
    Ok(robot
        .link_poses(&joints, gripper_width)
        .into_iter()
        .map(|(n, p)| (n, shift * p))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::READY_JOINTS;

    #[test]
    fn panda_at_ready_reaches_its_tcp() {
        let robot = Robot::panda();
        let g = RobotGeometry::posed(&robot, &READY_JOINTS, 0.08, [0.0; 3]).unwrap();
        assert!(g.capsules.len() >= 10, "{}", g.capsules.len());
        assert!(!g.boxes.is_empty(), "finger pads");
        // The ready TCP is at (0.3069, 0, 0.4869): two finger pads flank it, 8 cm apart.
        let tcp = Vector3::new(0.3069, 0.0, 0.4869);
        let pads: Vec<_> = g
            .boxes
            .iter()
            .map(|b| b.pose.translation.vector - tcp)
            .filter(|d| d.x.abs() < 1e-3 && d.z.abs() < 1e-3)
            .collect();
        assert_eq!(pads.len(), 2, "{:?}", g.boxes);
        assert!(pads.iter().all(|d| (d.y.abs() - 0.0476).abs() < 1e-3));
        let hand = link_pose(&robot, &READY_JOINTS, 0.08, [0.0; 3], "panda_hand")
            .unwrap()
            .unwrap();
        assert!((hand.translation.vector - Vector3::new(0.3069, 0.0, 0.5903)).norm() < 1e-3);
        // The base shifts everything.
        let moved = RobotGeometry::posed(&robot, &READY_JOINTS, 0.08, [0.0, 0.5, 0.0]).unwrap();
        assert!((moved.capsules[1].a[1] - g.capsules[1].a[1] - 0.5).abs() < 1e-12);
        assert!(RobotGeometry::posed(&robot, &[0.0; 3], 0.08, [0.0; 3]).is_err());
    }
}
