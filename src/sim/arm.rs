//! The robot in the physics world: one kinematic, position-based body per link with
//! geometry, posed from our own forward kinematics before every physics step.
//!
//! *Why kinematic and not a rapier multibody:* the interpreter already has a timed joint
//! trajectory; a kinematic arm follows it exactly (no tracking error to tune), pushes
//! objects with infinite mass like a stiff position-controlled Panda, and rapier derives
//! each link's velocity from consecutive poses.
//!
//! The two fingers are the exception: each is a dynamic body of [`FINGER_MASS`] on a
//! prismatic joint to a kinematic anchor posed at its parent frame (the hand), driven along
//! the joint by a position motor whose force is capped at the grip force; the joint carries
//! the finger, and through the pads' friction a grasped object, with the hand.
//! [`super::gripper`] moves the motors' setpoints. *Why dynamic:* the grip force of a
//! kinematic pad is whatever its penetration makes it (see [`super::gripper`]); a capped
//! motor pushing a body that the solver stops at the object's surface gives the set force.
//! Fingers and the other links never collide with each other (collision groups): the
//! hand's capsule overlaps the finger bodies by design, as on the robot.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::{
    ActiveCollisionTypes, CoefficientCombineRule, ColliderBuilder, ColliderHandle, Group,
    ImpulseJointHandle, InteractionGroups, InteractionTestMode, JointAxis, MotorModel,
    PhysicsWorld, PrismaticJointBuilder, RigidBodyBuilder, RigidBodyHandle, RigidBodyVelocity,
};

use super::contacts::Role;
use super::gripper::{FINGER_MASS, motor_damping, motor_stiffness};
use crate::motion::convert::{
    point_to_glam, pose_from_parry, pose_to_parry, vec_to_glam, z_cylinder_rotation,
};
use crate::robot::{LinkShape, Pose, Robot};

/// Arm links other than the fingers: they touch everything but the fingers.
const LINKS: InteractionGroups = InteractionGroups::new(
    Group::GROUP_1,
    Group::ALL.difference(Group::GROUP_2),
    InteractionTestMode::And,
);

/// The fingers: they touch neither the other links nor each other.
const FINGERS: InteractionGroups = InteractionGroups::new(
    Group::GROUP_2,
    Group::ALL.difference(Group::GROUP_1.union(Group::GROUP_2)),
    InteractionTestMode::And,
);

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
    /// The body: kinematic, or dynamic for a finger of the gripper.
    pub body: RigidBodyHandle,
    /// Which finger (0 left, 1 right) this link is, if it is one.
    pub finger: Option<usize>,
}

/// A finger of the gripper: a dynamic body on a motorised prismatic joint.
#[derive(Debug, Clone)]
struct Finger {
    /// Index into [`Arm::links`].
    link: usize,
    /// The side frame the finger slides in.
    side: usize,
    /// The kinematic body posed at the side frame's parent.
    anchor: RigidBodyHandle,
    /// The joint from the anchor to the finger.
    joint: ImpulseJointHandle,
    /// The joint frame (x along the slide) in the anchor's frame, at position 0.
    frame1: Pose,
    /// The joint frame in the finger body's frame.
    frame2: Pose,
    /// Where the joint frame's origin was posed the last two steps (older first).
    trail: [Vector3<f64>; 2],
    /// Acceleration of the joint frame along the slide over the coming step, m/s².
    accel: f64,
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
    /// The two fingers, when the robot has a gripper (two sliding links with pads).
    fingers: Option<[Finger; 2]>,
    frames: Vec<Pose>,
}

/// Rotation taking x to `axis`.
fn x_to(axis: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), axis).unwrap_or_else(|| {
        // `axis` is −x: half a turn about z.
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
    })
}

impl Arm {
    /// Insert the robot's links into `phys`, posed at `q` with the fingers at `fingers`
    /// (metres along their joints), with the base at `base` in the scene frame.
    pub fn build(
        robot: &Robot,
        base: &Pose,
        q: &[f64],
        fingers: [f64; 2],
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
        let finger_links = chain
            .links
            .iter()
            .enumerate()
            .filter(|(li, p)| sliding(p.frame) && robot.geometry().iter().any(|g| g.link == *li))
            .count();
        // Only a two-finger gripper gets dynamic fingers; other sliding links stay closed.
        let gripper = finger_links == 2;
        let mut max_width: f64 = 0.0;
        for s in &chain.side_frames {
            if let Some((_, _, hi)) = s.slide {
                max_width = max_width.max(2.0 * hi);
            }
        }
        let width = if gripper {
            fingers[0] + fingers[1]
        } else {
            0.0
        };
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
            let dynamic = gripper && finger.is_some();
            let pose = base * frames[placement.frame] * placement.offset;
            let builder = if dynamic {
                // The joint holds it; it must never fall asleep in a grasp.
                RigidBodyBuilder::dynamic().can_sleep(false)
            } else {
                RigidBodyBuilder::kinematic_position_based()
            };
            let body = phys.insert_body(builder.pose(pose_to_parry(&pose)).build());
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
                let mut builder = builder
                    .friction(friction as f32)
                    .friction_combine_rule(CoefficientCombineRule::Multiply)
                    .restitution(0.0)
                    // Kinematic–fixed contacts exert nothing, but they let us report the
                    // arm touching the table or a fixed obstacle.
                    .active_collision_types(
                        ActiveCollisionTypes::default() | ActiveCollisionTypes::KINEMATIC_FIXED,
                    )
                    .collision_groups(if dynamic { FINGERS } else { LINKS })
                    .user_data(Role::Link(index).encode());
                if dynamic {
                    builder = builder.mass((FINGER_MASS / shapes.len() as f64) as f32);
                }
                let handle = phys.insert_collider(builder.build(), Some(body));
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
        let pads = if gripper {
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
        let finger_bodies = if gripper {
            let mut made = Vec::new();
            for (index, link) in links.iter().enumerate() {
                if link.finger.is_none() {
                    continue;
                }
                let placement = &chain.links[link.link];
                let side_index = placement.frame - dof - 1;
                let side = &chain.side_frames[side_index];
                let Some((axis, lo, hi)) = side.slide else {
                    continue;
                };
                let anchor_pose = base * frames[side.parent];
                let anchor = phys.insert_body(
                    RigidBodyBuilder::kinematic_position_based()
                        .pose(pose_to_parry(&anchor_pose))
                        .build(),
                );
                let turn = Pose::from_parts(Translation3::identity(), x_to(&axis));
                let frame1 = side.origin * turn;
                let frame2 = placement.offset.inverse() * turn;
                let stiffness = motor_stiffness(0.0);
                let joint = PrismaticJointBuilder::new(vec_to_glam(&Vector3::x()))
                    .contacts_enabled(false)
                    .limits([lo as f32, hi as f32])
                    .motor_model(MotorModel::ForceBased)
                    .motor_position(0.0, stiffness as f32, motor_damping(stiffness) as f32)
                    .build();
                let mut data = joint.data;
                data.set_local_frame1(pose_to_parry(&frame1));
                data.set_local_frame2(pose_to_parry(&frame2));
                let joint = phys.insert_impulse_joint(anchor, link.body, data);
                made.push(Finger {
                    link: index,
                    side: side_index,
                    anchor,
                    joint,
                    frame1,
                    frame2,
                    trail: [Vector3::zeros(); 2],
                    accel: 0.0,
                });
            }
            made.try_into().ok()
        } else {
            None
        };
        let base_links = links
            .iter()
            .enumerate()
            .filter(|(_, l)| chain.links[l.link].frame <= 1)
            .map(|(i, _)| i)
            .collect();
        let fingers = if pads.is_some() { finger_bodies } else { None };
        let mut arm = Arm {
            links,
            max_width: if fingers.is_some() { max_width } else { 0.0 },
            base_links,
            fingers,
            frames,
        };
        arm.pose(robot, base, q, [0.0; 2], phys, true, 0.0);
        arm
    }

    /// Pose every kinematic link (and the fingers' anchors) for `q` as the kinematic target
    /// of the next step of `dt` seconds, or immediately (`teleport`, for construction and
    /// restored states, which also puts the fingers at `fingers` along their joints, at rest).
    #[allow(clippy::too_many_arguments)]
    pub fn pose(
        &mut self,
        robot: &Robot,
        base: &Pose,
        q: &[f64],
        fingers: [f64; 2],
        phys: &mut PhysicsWorld,
        teleport: bool,
        dt: f64,
    ) {
        let width = if self.fingers.is_some() {
            fingers[0] + fingers[1]
        } else {
            0.0
        };
        robot.frames_into(q, width, &mut self.frames);
        let chain = robot.chain();
        let place = |phys: &mut PhysicsWorld, handle: RigidBodyHandle, pose: &Pose| {
            let pose = pose_to_parry(pose);
            if let Some(body) = phys.bodies.get_mut(handle) {
                if teleport {
                    body.set_position(pose, true);
                }
                body.set_next_kinematic_position(pose);
            }
        };
        for (index, link) in self.links.iter().enumerate() {
            let dynamic = self
                .fingers
                .as_ref()
                .is_some_and(|f| f.iter().any(|f| f.link == index));
            if dynamic {
                continue;
            }
            let placement = &chain.links[link.link];
            place(
                phys,
                link.body,
                &(base * self.frames[placement.frame] * placement.offset),
            );
        }
        let Some(list) = &mut self.fingers else {
            return;
        };
        for (f, finger) in list.iter_mut().enumerate() {
            let parent = base * self.frames[chain.side_frames[finger.side].parent];
            place(phys, finger.anchor, &parent);
            let joint = parent * finger.frame1;
            let origin = joint.translation.vector;
            if teleport || dt <= 0.0 {
                finger.trail = [origin; 2];
                finger.accel = 0.0;
            } else {
                let [before, last] = finger.trail;
                let a = (origin - 2.0 * last + before) / (dt * dt);
                finger.accel = a.dot(&(joint.rotation * Vector3::x()));
                finger.trail = [last, origin];
            }
            if teleport {
                let along = Pose::translation(fingers[f], 0.0, 0.0);
                let pose = parent * finger.frame1 * along * finger.frame2.inverse();
                if let Some(body) = phys.bodies.get_mut(self.links[finger.link].body) {
                    body.set_position(pose_to_parry(&pose), true);
                    body.set_vels(RigidBodyVelocity::zero(), true);
                }
            }
        }
    }

    /// Drive the finger motors toward `setpoints` (metres along the joints) moving at
    /// `velocities`, gripping with at most `force` newtons each.
    ///
    /// The cap is the grip force plus what the finger's own inertia needs to follow the
    /// hand along its slide this step: the drive carries the finger, the cap limits the
    /// grip. *Why:* a policy's commands change the hand's velocity between control steps
    /// (0.15 m/s in one physics step, 36 m/s²), and a [`FINGER_MASS`] finger needs 18 N for
    /// that; taken from a 20 N cap, the fingers and a light object sloshed along the closing
    /// axis until a sponge squirted out at 20 m/s.
    pub fn drive(
        &self,
        phys: &mut PhysicsWorld,
        setpoints: [f64; 2],
        velocities: [f64; 2],
        force: f64,
    ) {
        let Some(list) = &self.fingers else {
            return;
        };
        let stiffness = motor_stiffness(force);
        let damping = motor_damping(stiffness);
        for (f, finger) in list.iter().enumerate() {
            let cap = force + FINGER_MASS * finger.accel.abs();
            if let Some(joint) = phys.impulse_joints.get_mut(finger.joint, true) {
                joint
                    .data
                    .set_motor(
                        JointAxis::LinX,
                        setpoints[f] as f32,
                        velocities[f] as f32,
                        stiffness as f32,
                        damping as f32,
                    )
                    .set_motor_max_force(JointAxis::LinX, cap as f32);
            }
        }
    }

    /// Each finger's position along its joint now, metres (zeros without a gripper).
    pub fn finger_positions(&self, phys: &PhysicsWorld) -> [f64; 2] {
        let Some(list) = &self.fingers else {
            return [0.0; 2];
        };
        let at = |finger: &Finger| {
            let (Some(anchor), Some(body)) = (
                phys.bodies.get(finger.anchor),
                phys.bodies.get(self.links[finger.link].body),
            ) else {
                return 0.0;
            };
            let f1 = pose_from_parry(anchor.position()) * finger.frame1;
            let f2 = pose_from_parry(body.position()) * finger.frame2;
            f1.inv_mul(&f2).translation.vector.x
        };
        [at(&list[0]), at(&list[1])]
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
