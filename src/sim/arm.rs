//! The robot in the physics world: one kinematic, position-based body per link with
//! geometry, posed from our own forward kinematics before every physics step.
//!
//! *Why kinematic and not a rapier multibody:* the interpreter already has a timed joint
//! trajectory; a kinematic arm follows it exactly (no tracking error to tune), pushes
//! objects with infinite mass like a stiff position-controlled Panda, and rapier derives
//! each link's velocity from consecutive poses, so friction on the finger pads carries a
//! grasped object. The fingers are kinematic too; [`super::gripper`] decides their opening.

use nalgebra::Translation3;
use rapier3d::prelude::{
    ActiveCollisionTypes, CoefficientCombineRule, ColliderBuilder, ColliderHandle, PhysicsWorld,
    RigidBodyBuilder, RigidBodyHandle,
};

use super::contacts::Role;
use crate::motion::convert::{point_to_glam, pose_to_parry, z_cylinder_rotation};
use crate::robot::{LinkShape, Pose, Robot};

/// Friction of the rubber finger pads (Franka Hand).
pub const PAD_FRICTION: f64 = 1.1;

/// Friction of the arm's links and finger bodies (painted aluminium and plastic).
pub const LINK_FRICTION: f64 = 0.5;

/// One link of the arm in the physics world.
#[derive(Debug, Clone)]
pub(crate) struct ArmLink {
    /// The URDF link name.
    pub name: String,
    /// Index into the chain's links (for its pose).
    pub link: usize,
    /// The kinematic body.
    pub body: RigidBodyHandle,
    /// Which finger (0 left, 1 right) this link is, if it is one.
    pub finger: Option<usize>,
}

/// The arm's bodies and the scratch space to pose them.
#[derive(Debug, Clone)]
pub(crate) struct Arm {
    /// Links with geometry, URDF order.
    pub links: Vec<ArmLink>,
    /// Largest gripper opening (sum of both finger ranges), metres.
    pub max_width: f64,
    /// Links that only turn on the base (the base link and the first link, placed in
    /// frames 0 and 1): they stand on the table, so touching it is no collision.
    pub base_links: Vec<usize>,
    frames: Vec<Pose>,
}

impl Arm {
    /// Insert the robot's links into `phys`, posed at `q` with opening `width`, with the base
    /// at `base` in the scene frame.
    pub fn build(
        robot: &Robot,
        base: &Pose,
        q: &[f64],
        width: f64,
        phys: &mut PhysicsWorld,
    ) -> Arm {
        let chain = robot.chain();
        let dof = chain.dof();
        // A finger is a link placed in a sliding side frame; URDF order gives left, right.
        let sliding = |frame: usize| {
            frame > dof
                && chain
                    .side_frames
                    .get(frame - dof - 1)
                    .is_some_and(|s| s.slide.is_some())
        };
        let mut max_width: f64 = 0.0;
        for s in &chain.side_frames {
            if let Some((_, _, hi)) = s.slide {
                max_width = max_width.max(2.0 * hi);
            }
        }
        let mut frames = Vec::new();
        robot.frames_into(q, width, &mut frames);
        let mut links = Vec::new();
        let mut pad_candidates: Vec<(usize, ColliderHandle, f64)> = Vec::new();
        let mut finger_count = 0usize;
        for (li, placement) in chain.links.iter().enumerate() {
            let shapes: Vec<&LinkShape> = robot
                .geometry()
                .iter()
                .filter(|g| g.link == li)
                .map(|g| &g.shape)
                .collect();
            if shapes.is_empty() {
                continue;
            }
            let finger = if sliding(placement.frame) {
                finger_count += 1;
                Some(finger_count - 1)
            } else {
                None
            };
            let pose = base * frames[placement.frame] * placement.offset;
            let body = phys.insert_body(
                RigidBodyBuilder::kinematic_position_based()
                    .pose(pose_to_parry(&pose))
                    .build(),
            );
            let index = links.len();
            // The distal box of a finger is its pad: the one farthest along the finger.
            for shape in &shapes {
                let (builder, reach) = link_collider(shape);
                let is_box = matches!(shape, LinkShape::Box { .. });
                let friction = if finger.is_some() && is_box {
                    PAD_FRICTION
                } else {
                    LINK_FRICTION
                };
                let collider = builder
                    .friction(friction as f32)
                    .friction_combine_rule(CoefficientCombineRule::Multiply)
                    .restitution(0.0)
                    // Kinematic–fixed contacts exert nothing, but they let us report the
                    // arm touching the table or a fixed obstacle.
                    .active_collision_types(
                        ActiveCollisionTypes::default() | ActiveCollisionTypes::KINEMATIC_FIXED,
                    )
                    .user_data(Role::Link(index).encode())
                    .build();
                let handle = phys.insert_collider(collider, Some(body));
                if let Some(f) = finger
                    && is_box
                {
                    pad_candidates.push((f, handle, reach));
                }
            }
            links.push(ArmLink {
                name: placement.name.clone(),
                link: li,
                body,
                finger,
            });
        }
        let pads = if finger_count == 2 {
            let pick = |f: usize| {
                pad_candidates
                    .iter()
                    .filter(|(g, _, _)| *g == f)
                    .max_by(|a, b| a.2.total_cmp(&b.2))
                    .map(|(_, h, _)| *h)
            };
            match (pick(0), pick(1)) {
                (Some(l), Some(r)) => {
                    for (f, h) in [(0, l), (1, r)] {
                        if let Some(c) = phys.colliders.get_mut(h) {
                            c.user_data = Role::Pad(f).encode();
                        }
                    }
                    Some([l, r])
                }
                _ => None,
            }
        } else {
            None
        };
        let base_links = links
            .iter()
            .enumerate()
            .filter(|(_, l)| chain.links[l.link].frame <= 1)
            .map(|(i, _)| i)
            .collect();
        Arm {
            links,
            max_width: if pads.is_some() { max_width } else { 0.0 },
            base_links,
            frames,
        }
    }

    /// Pose every link for `q` and `width`: as the kinematic target of the next step, or
    /// immediately (`teleport`, for construction and restored states).
    pub fn pose(
        &mut self,
        robot: &Robot,
        base: &Pose,
        q: &[f64],
        width: f64,
        phys: &mut PhysicsWorld,
        teleport: bool,
    ) {
        robot.frames_into(q, width, &mut self.frames);
        let chain = robot.chain();
        for link in &self.links {
            let placement = &chain.links[link.link];
            let pose = pose_to_parry(&(base * self.frames[placement.frame] * placement.offset));
            if let Some(body) = phys.bodies.get_mut(link.body) {
                if teleport {
                    body.set_position(pose, true);
                    body.set_next_kinematic_position(pose);
                } else {
                    body.set_next_kinematic_position(pose);
                }
            }
        }
    }
}

/// A collider builder for a link primitive (in the link frame) and how far it reaches from
/// the link origin (to find the pads).
fn link_collider(shape: &LinkShape) -> (ColliderBuilder, f64) {
    match shape {
        LinkShape::Capsule { a, b, radius } => {
            let reach = a.coords.norm().max(b.coords.norm());
            if (b - a).norm_squared() < 1e-24 {
                (
                    ColliderBuilder::ball(*radius as f32).translation(point_to_glam(a)),
                    reach,
                )
            } else {
                (
                    ColliderBuilder::capsule_from_endpoints(
                        point_to_glam(a),
                        point_to_glam(b),
                        *radius as f32,
                    ),
                    reach,
                )
            }
        }
        LinkShape::Sphere { center, radius } => (
            ColliderBuilder::ball(*radius as f32).translation(point_to_glam(center)),
            center.coords.norm(),
        ),
        LinkShape::Box { pose, half_extents } => (
            ColliderBuilder::cuboid(
                half_extents.x as f32,
                half_extents.y as f32,
                half_extents.z as f32,
            )
            .position(pose_to_parry(pose)),
            pose.translation.vector.norm(),
        ),
        LinkShape::Cylinder {
            pose,
            radius,
            half_height,
        } => {
            let turned = Pose::from_parts(
                Translation3::from(pose.translation.vector),
                pose.rotation * z_cylinder_rotation(),
            );
            (
                ColliderBuilder::cylinder(*half_height as f32, *radius as f32)
                    .position(pose_to_parry(&turned)),
                pose.translation.vector.norm(),
            )
        }
    }
}
