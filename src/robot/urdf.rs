//! Loading a URDF into a [`Chain`] and its collision geometry.
//!
//! Any tree-shaped URDF with one root loads; the chain is the path from the root to the
//! chosen tip link. Links off that path are kept as side links so their collision geometry
//! follows the arm (prismatic side joints, such as fingers, follow the gripper opening;
//! revolute side joints stay at the position nearest 0). Every error names the link or joint
//! at fault.

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use super::chain::{Chain, ChainJoint, JointKind, JointLimits, LinkPlacement, SideFrame};
use super::shapes::{LinkGeometry, LinkShape};
use super::{Pose, RobotError};

/// Acceleration assumed for a joint whose URDF gives none (URDF before 1.2), in units/s².
pub const DEFAULT_ACCELERATION: f64 = 10.0;

/// A parsed robot description: the chain and the shapes on its links.
pub(crate) struct Parsed {
    pub chain: Chain,
    pub geometry: Vec<LinkGeometry>,
}

fn pose_of(origin: &urdf_rs::Pose) -> Pose {
    let [x, y, z] = origin.xyz.0;
    let [r, p, yaw] = origin.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, yaw),
    )
}

fn finite_pose(pose: &Pose) -> bool {
    pose.translation.vector.iter().all(|v| v.is_finite())
        && pose.rotation.coords.iter().all(|v| v.is_finite())
}

fn unit_axis(joint: &urdf_rs::Joint) -> Result<Unit<Vector3<f64>>, RobotError> {
    let [x, y, z] = joint.axis.xyz.0;
    let v = Vector3::new(x, y, z);
    let n = v.norm();
    if !n.is_finite() || n < 1e-9 {
        return Err(RobotError::BadJoint {
            joint: joint.name.clone(),
            reason: format!("axis ({x}, {y}, {z}) has no direction"),
        });
    }
    Ok(Unit::new_unchecked(v / n))
}

fn limits_of(joint: &urdf_rs::Joint) -> Result<JointLimits, RobotError> {
    let l = &joint.limit;
    let (lower, upper) = if joint.joint_type == urdf_rs::JointType::Continuous {
        (-std::f64::consts::PI, std::f64::consts::PI)
    } else {
        (l.lower, l.upper)
    };
    if !(lower.is_finite() && upper.is_finite() && lower < upper) {
        return Err(RobotError::BadJoint {
            joint: joint.name.clone(),
            reason: format!(
                "position limits [{lower}, {upper}] are not a range (add <limit lower=.. upper=..>)"
            ),
        });
    }
    if !(l.velocity.is_finite() && l.velocity > 0.0) {
        return Err(RobotError::BadJoint {
            joint: joint.name.clone(),
            reason: format!("velocity limit {} must be positive", l.velocity),
        });
    }
    let acceleration = if l.acceleration.is_finite() && l.acceleration > 0.0 {
        l.acceleration
    } else {
        DEFAULT_ACCELERATION
    };
    Ok(JointLimits {
        lower,
        upper,
        velocity: l.velocity,
        acceleration,
    })
}

fn shape_of(link: &str, collision: &urdf_rs::Collision) -> Result<LinkShape, RobotError> {
    let pose = pose_of(&collision.origin);
    let bad = |what: String| RobotError::BadGeometry {
        link: link.to_string(),
        reason: what,
    };
    if !finite_pose(&pose) {
        return Err(bad("collision origin is not finite".into()));
    }
    let positive = |v: f64| v.is_finite() && v > 0.0;
    Ok(match &collision.geometry {
        urdf_rs::Geometry::Box { size } => {
            let [x, y, z] = size.0;
            if !(positive(x) && positive(y) && positive(z)) {
                return Err(bad(format!("box size ({x}, {y}, {z}) must be positive")));
            }
            LinkShape::Box {
                pose,
                half_extents: Vector3::new(x, y, z) / 2.0,
            }
        }
        urdf_rs::Geometry::Cylinder { radius, length } => {
            if !(positive(*radius) && positive(*length)) {
                return Err(bad(format!(
                    "cylinder radius {radius} and length {length} must be positive"
                )));
            }
            LinkShape::Cylinder {
                pose,
                radius: *radius,
                half_height: length / 2.0,
            }
        }
        urdf_rs::Geometry::Capsule { radius, length } => {
            if !(positive(*radius) && length.is_finite() && *length >= 0.0) {
                return Err(bad(format!(
                    "capsule radius {radius} and length {length} must be positive"
                )));
            }
            LinkShape::Capsule {
                a: pose * Point3::new(0.0, 0.0, -length / 2.0),
                b: pose * Point3::new(0.0, 0.0, length / 2.0),
                radius: *radius,
            }
        }
        urdf_rs::Geometry::Sphere { radius } => {
            if !positive(*radius) {
                return Err(bad(format!("sphere radius {radius} must be positive")));
            }
            LinkShape::Sphere {
                center: Point3::from(pose.translation.vector),
                radius: *radius,
            }
        }
        urdf_rs::Geometry::Mesh { filename, .. } => {
            return Err(bad(format!(
                "mesh collision geometry ({filename}) is not supported: \
                 describe the link with capsules, boxes, cylinders or spheres"
            )));
        }
    })
}

fn is_actuated(t: &urdf_rs::JointType) -> bool {
    matches!(
        t,
        urdf_rs::JointType::Revolute
            | urdf_rs::JointType::Continuous
            | urdf_rs::JointType::Prismatic
    )
}

/// Build the chain from parsed URDF data; `tip` names the tip link (default: the leaf link
/// with the most revolute joints above it, fewest prismatic ones breaking ties).
pub(crate) fn build(robot: &urdf_rs::Robot, tip: Option<&str>) -> Result<Parsed, RobotError> {
    let link_names: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
    let mut parent_joint: HashMap<&str, usize> = HashMap::new();
    for (j, joint) in robot.joints.iter().enumerate() {
        for end in [&joint.parent.link, &joint.child.link] {
            if !link_names.contains(&end.as_str()) {
                return Err(RobotError::BadJoint {
                    joint: joint.name.clone(),
                    reason: format!("refers to link `{end}`, which the URDF does not define"),
                });
            }
        }
        if parent_joint.insert(joint.child.link.as_str(), j).is_some() {
            return Err(RobotError::NotATree {
                link: joint.child.link.clone(),
                reason: "is the child of two joints".into(),
            });
        }
    }
    let roots: Vec<&str> = link_names
        .iter()
        .copied()
        .filter(|l| !parent_joint.contains_key(l))
        .collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => {
            return Err(RobotError::NotATree {
                link: link_names.first().copied().unwrap_or("<none>").to_string(),
                reason: "every link has a parent: the joints form a loop or there are no links"
                    .into(),
            });
        }
        many => {
            return Err(RobotError::NotATree {
                link: many[1].to_string(),
                reason: format!("is a second root link besides `{}`", many[0]),
            });
        }
    };

    // Root path of every link (joint indices, root first); also detects loops.
    let path_of = |link: &str| -> Result<Vec<usize>, RobotError> {
        let mut path = Vec::new();
        let mut cur = link;
        while let Some(&j) = parent_joint.get(cur) {
            if path.len() > robot.joints.len() {
                return Err(RobotError::NotATree {
                    link: link.to_string(),
                    reason: "its parent joints form a loop".into(),
                });
            }
            path.push(j);
            cur = robot.joints[j].parent.link.as_str();
        }
        path.reverse();
        Ok(path)
    };

    let tip_name = match tip {
        Some(t) => {
            if !link_names.contains(&t) {
                return Err(RobotError::NoSuchLink {
                    link: t.to_string(),
                    known: link_names.join(", "),
                });
            }
            t.to_string()
        }
        None => {
            let mut best: Option<(usize, usize, &str)> = None;
            for &l in &link_names {
                if robot.joints.iter().any(|j| j.parent.link == l) {
                    continue; // not a leaf
                }
                let path = path_of(l)?;
                let rev = path
                    .iter()
                    .filter(|&&j| robot.joints[j].joint_type != urdf_rs::JointType::Prismatic)
                    .filter(|&&j| is_actuated(&robot.joints[j].joint_type))
                    .count();
                let pri = path
                    .iter()
                    .filter(|&&j| robot.joints[j].joint_type == urdf_rs::JointType::Prismatic)
                    .count();
                if best.is_none_or(|(br, bp, _)| rev > br || (rev == br && pri < bp)) {
                    best = Some((rev, pri, l));
                }
            }
            best.map(|b| b.2).unwrap_or(root).to_string()
        }
    };

    let tip_path = path_of(&tip_name)?;
    let mut joints = Vec::new();
    let mut placements: HashMap<String, (usize, Pose)> = HashMap::new();
    placements.insert(root.to_string(), (0, Pose::identity()));
    let mut acc = Pose::identity();
    for &j in &tip_path {
        let joint = &robot.joints[j];
        let origin = pose_of(&joint.origin);
        if !finite_pose(&origin) {
            return Err(RobotError::BadJoint {
                joint: joint.name.clone(),
                reason: "origin is not finite".into(),
            });
        }
        match joint.joint_type {
            urdf_rs::JointType::Fixed => acc *= origin,
            urdf_rs::JointType::Revolute
            | urdf_rs::JointType::Continuous
            | urdf_rs::JointType::Prismatic => {
                let kind = if joint.joint_type == urdf_rs::JointType::Prismatic {
                    JointKind::Prismatic
                } else {
                    JointKind::Revolute
                };
                joints.push(ChainJoint {
                    name: joint.name.clone(),
                    kind,
                    origin: acc * origin,
                    axis: unit_axis(joint)?,
                    limits: limits_of(joint)?,
                });
                acc = Pose::identity();
            }
            ref other => {
                return Err(RobotError::BadJoint {
                    joint: joint.name.clone(),
                    reason: format!("joint type {other:?} is not supported on the arm chain"),
                });
            }
        }
        placements.insert(joint.child.link.clone(), (joints.len(), acc));
    }
    if joints.is_empty() {
        return Err(RobotError::NoSuchLink {
            link: tip_name.clone(),
            known: "a tip link with at least one revolute or prismatic joint above it".into(),
        });
    }
    let tip_offset = acc;

    // Side links: walk the joints in an order where parents are placed first.
    let mut side_frames: Vec<SideFrame> = Vec::new();
    let frame_base = joints.len() + 1;
    let mut pending: Vec<usize> = (0..robot.joints.len())
        .filter(|j| !tip_path.contains(j))
        .collect();
    while !pending.is_empty() {
        let before = pending.len();
        let mut rest = Vec::new();
        for j in pending {
            let joint = &robot.joints[j];
            let Some(&(frame, offset)) = placements.get(joint.parent.link.as_str()) else {
                rest.push(j);
                continue;
            };
            let origin = offset * pose_of(&joint.origin);
            if !finite_pose(&origin) {
                return Err(RobotError::BadJoint {
                    joint: joint.name.clone(),
                    reason: "origin is not finite".into(),
                });
            }
            let placed = match joint.joint_type {
                urdf_rs::JointType::Fixed => (frame, origin),
                urdf_rs::JointType::Prismatic => {
                    let l = limits_of(joint)?;
                    side_frames.push(SideFrame {
                        parent: frame,
                        origin,
                        slide: Some((unit_axis(joint)?, l.lower, l.upper)),
                    });
                    (frame_base + side_frames.len() - 1, Pose::identity())
                }
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    let l = limits_of(joint)?;
                    let angle = l.clamp(0.0);
                    let rot = UnitQuaternion::from_axis_angle(&unit_axis(joint)?, angle);
                    (
                        frame,
                        origin * Isometry3::from_parts(Translation3::identity(), rot),
                    )
                }
                ref other => {
                    return Err(RobotError::BadJoint {
                        joint: joint.name.clone(),
                        reason: format!("joint type {other:?} is not supported"),
                    });
                }
            };
            placements.insert(joint.child.link.clone(), placed);
        }
        if rest.len() == before {
            // Unreachable for a tree with one root, but never loop forever on bad input.
            let j = &robot.joints[rest[0]];
            return Err(RobotError::NotATree {
                link: j.child.link.clone(),
                reason: "is not connected to the root link".into(),
            });
        }
        pending = rest;
    }

    let mut links = Vec::with_capacity(robot.links.len());
    let mut geometry = Vec::new();
    for link in &robot.links {
        let Some(&(frame, offset)) = placements.get(link.name.as_str()) else {
            return Err(RobotError::NotATree {
                link: link.name.clone(),
                reason: "is not connected to the root link".into(),
            });
        };
        let index = links.len();
        links.push(LinkPlacement {
            name: link.name.clone(),
            frame,
            offset,
            parent: None,
        });
        for collision in &link.collision {
            geometry.push(LinkGeometry {
                link: index,
                shape: shape_of(&link.name, collision)?,
            });
        }
    }
    // Every link but the root is some joint's child (checked above: all are placed).
    let parents: Vec<Option<usize>> = links
        .iter()
        .map(|link| {
            let joint = robot.joints.iter().find(|j| j.child.link == link.name)?;
            links.iter().position(|l| l.name == joint.parent.link)
        })
        .collect();
    for (link, parent) in links.iter_mut().zip(parents) {
        link.parent = parent;
    }

    Ok(Parsed {
        chain: Chain {
            robot_name: robot.name.clone(),
            base_link: root.to_string(),
            tip_link: tip_name,
            joints,
            tip_offset,
            side_frames,
            links,
        },
        geometry,
    })
}

/// Parse URDF text and build the chain.
pub(crate) fn parse(text: &str, tip: Option<&str>) -> Result<Parsed, RobotError> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| RobotError::Urdf {
        message: e.to_string(),
    })?;
    build(&robot, tip)
}
