//! [`World`]: a scene in rapier, with the Panda as kinematic links and a force-limited gripper.
//!
//! Conventions: z up, gravity −9.81 m/s² along z, SI units, the scene frame (the robot's
//! base frame when the scene's `robot.base` is the origin). Objects are dynamic bodies
//! (fixed when the scene says so) whose origin is their bounding-box centre; restitution is
//! 0. Friction of a contact is the *product* of the two surfaces' coefficients
//! (`CoefficientCombineRule::Multiply` on every collider): the table and the reference
//! surface are 1.0, so an object's catalog friction is its friction on the table, the pads
//! (1.1) grip a μ 0.8 cube with μ 0.88, and a μ 0.02 object slips out of any grasp — which
//! the maximum rule would hide, since the pads' 1.1 would always win.
//!
//! One call of [`World::step`] is one physics step (1/240 s by default): the gripper moves
//! its finger motors' setpoints, every kinematic link is posed from forward kinematics as
//! its next kinematic position, rapier steps (the dynamic fingers slide on their motorised
//! joints and stop on what they grip), the fingers' positions are read back and the
//! contacts are classified. Rapier runs single-threaded
//! here, and nothing is random, so the same scene and commands give bit-identical states.

use nalgebra::{Translation3, Vector3};
use rapier3d::prelude::{
    CoefficientCombineRule, ColliderBuilder, FrictionModel, PhysicsWorld, RigidBodyBuilder,
    RigidBodyHandle, RigidBodyVelocity,
};
use serde::Serialize;

use super::SimError;
use super::arm::Arm;
use super::contacts::{Contacts, Role, Touched};
use super::gripper::{DEFAULT_FORCE, DEFAULT_SPEED, Gripper, GripperLimits};
use super::shapes::{object_pose, opening, shape_half_extents, shape_to_parry};
use super::state::{ObjectState, STATE_FORMAT, SimState};
use super::tasks::{ObjectSnapshot, OpeningSnapshot, TaskSnapshot};
use crate::motion::convert::{pose_from_parry, pose_to_parry, vec_from_glam, vec_to_glam};
use crate::robot::{Pose, Robot, RobotError};
use crate::scene::{Scene, Shape};

/// Friction of the table top and of the reference surface of catalog coefficients.
pub const TABLE_FRICTION: f64 = 1.0;

/// An object lifted by more than this above its start, metres, is "lifted" (VLATest).
pub const LIFT_THRESHOLD: f64 = 0.02;

/// Objects slower than this (m/s) …
const REST_SPEED: f64 = 0.002;
/// … and turning slower than this (rad/s) …
const REST_SPIN: f64 = 0.02;
/// … for this long (s) are at rest.
const REST_TIME: f64 = 0.1;

/// Natural frequency of contacts between two dynamic bodies (a finger and what it grips, an
/// object on another), hertz; rapier's default is 30.
const DYNAMIC_CONTACT_HZ: f32 = 120.0;

/// Rolling resistance stand-in, per second: without it a ball nudged once rolls forever
/// (rapier has no rolling friction). At 5 a rolling ball loses its speed with a 0.2 s time
/// constant, a ball on a cloth-covered table; 0.1 (simulator 2) left balls a policy nudged
/// still rolling seconds later, when a repair reached for them. It slows every object's
/// turning, a tipping can's too.
const ANGULAR_DAMPING: f32 = 5.0;

/// How the world is simulated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldOptions {
    /// Physics steps per second (240: at 60 Hz the fingers squeeze objects out).
    pub rate_hz: f64,
    /// Constraint solver iterations per step.
    pub solver_iterations: usize,
    /// Finger speed, opening per second.
    pub gripper_speed: f64,
    /// Most force each finger's motor pushes with, newtons: the grip force on whatever the
    /// fingers close on.
    pub grip_force: f64,
}

impl Default for WorldOptions {
    fn default() -> Self {
        WorldOptions {
            rate_hz: 240.0,
            solver_iterations: 8,
            gripper_speed: DEFAULT_SPEED,
            grip_force: DEFAULT_FORCE,
        }
    }
}

/// A contact between a robot link and an object or the table, now.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub struct ArmContact {
    /// The URDF link name (`panda_link5`, `panda_leftfinger`).
    pub link: String,
    /// The object id, or `table`.
    pub other: String,
    /// Whether the link is a finger (a finger on the object being grasped is expected).
    pub finger: bool,
}

/// A robot link started or stopped touching something.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmContactEvent {
    /// Simulated time of the step after which the change was seen, seconds.
    pub time: f64,
    /// Who touched what.
    pub contact: ArmContact,
    /// `true` when the contact began, `false` when it ended.
    pub started: bool,
}

/// How far one object moved during [`World::settle`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectMove {
    /// The object's id.
    pub id: String,
    /// Straight-line displacement of its centre, metres.
    pub distance: f64,
    /// Change of height, metres (negative: it sank or fell).
    pub dz: f64,
}

/// What [`World::settle`] found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SettleReport {
    /// Whether every object came to rest before the time limit.
    pub settled: bool,
    /// Simulated time spent, seconds.
    pub time: f64,
    /// Every movable object's displacement, scene order.
    pub moved: Vec<ObjectMove>,
}

#[derive(Debug, Clone)]
struct SimObject {
    id: String,
    shape: Shape,
    body: RigidBodyHandle,
    fixed: bool,
    start: [f64; 3],
}

/// A scene simulated with rapier.
pub struct World {
    phys: PhysicsWorld,
    robot: Robot,
    base: Pose,
    objects: Vec<SimObject>,
    arm: Arm,
    gripper: Gripper,
    limits: GripperLimits,
    q: Vec<f64>,
    dt: f64,
    start_time: f64,
    start_steps: u64,
    steps: u64,
    contacts: Contacts,
    contacts_stale: bool,
    events: Vec<ArmContactEvent>,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World")
            .field("time", &self.time())
            .field("objects", &self.objects.len())
            .field("q", &self.q)
            .field("gripper", &self.gripper)
            .finish()
    }
}

impl World {
    /// Build the world of `scene` (validated again here) with `robot` at the scene's base,
    /// in its start configuration, gripper open.
    pub fn new(scene: &Scene, robot: &Robot, options: WorldOptions) -> Result<World, SimError> {
        let problems = scene.problems();
        if !problems.is_empty() {
            return Err(SimError::InvalidScene { problems });
        }
        if let Some(urdf) = &scene.robot.urdf {
            return Err(SimError::UnsupportedRobot { urdf: urdf.clone() });
        }
        if !(options.rate_hz.is_finite() && (30.0..=10_000.0).contains(&options.rate_hz)) {
            return Err(SimError::Options(format!(
                "rate_hz {} must be between 30 and 10000 steps per second",
                options.rate_hz
            )));
        }
        let speed_ok = options.gripper_speed.is_finite() && options.gripper_speed > 0.0;
        // A force-limited finger with no force does not move at all.
        let force_ok = options.grip_force.is_finite()
            && options.grip_force > 0.0
            && options.grip_force <= 500.0;
        if !speed_ok || !force_ok {
            return Err(SimError::Options(format!(
                "gripper speed {} m/s must be positive and force {} N in (0, 500]",
                options.gripper_speed, options.grip_force
            )));
        }
        let b = scene.robot.base;
        if b.iter().any(|v| !v.is_finite()) {
            return Err(SimError::NotFinite {
                what: "robot.base".into(),
                value: f64::NAN,
            });
        }
        let base = Pose::translation(b[0], b[1], b[2]);
        let q = validate_joints(robot, &scene.robot.start_joints())?;

        let dt = 1.0 / options.rate_hz;
        let mut phys = PhysicsWorld::new();
        phys.gravity = vec_to_glam(&Vector3::new(0.0, 0.0, -9.81));
        let params = &mut phys.integration_parameters;
        params.dt = dt as f32;
        params.num_solver_iterations = options.solver_iterations.clamp(1, 64);
        // Tabletop objects are centimetres: rapier's defaults (tuned for metre-sized bodies)
        // would let a resting cube sink 5 mm.
        params.length_unit = 0.1;
        // Every step re-derives what touches what from fresh contacts: the gripper servoes on
        // the pads' impulses and grasps, supports and collisions are read from each point's
        // `dist`. Rapier's contact recycling reuses a pair's points from an earlier full
        // update while it judges the pair to have barely moved; pads closing on a resting
        // cube were first seen 3.3 mm inside it (the grip locked at 41 N, holding even a
        // μ 0.02 cube), and a hand coming down onto a basket's rim read the same 1.7 mm gap
        // for 0.9 s and never touched it.
        params.contact_recycling = false;
        // One Coulomb friction constraint per contact point. With the default simplified
        // model (one per manifold, plus a twist constraint) the grip on a can, held on the
        // two lines where the pads touch it, dipped to 6 N on some steps and the can crept
        // down the pads; per point the force stays within a newton of the servo's 20 N and
        // the can holds still. It costs no measurable time (benches/sim.rs).
        params.friction_model = FrictionModel::Coulomb;
        // Contacts between two moving bodies are springs whose stiffness rapier scales by
        // their mass; at the default 30 Hz a finger gripping a 90 g cube with 20 N sank 1 cm
        // into it. At 120 Hz the pads sink a fraction of a millimetre, as the kinematic pads
        // did against the 60 Hz of contacts with a body that does not move (the table's).
        params.contact_softness.natural_frequency = DYNAMIC_CONTACT_HZ;

        let t = &scene.table;
        let table_body = phys.insert_body(
            RigidBodyBuilder::fixed()
                .pose(pose_to_parry(&Pose::translation(
                    t.center[0],
                    t.center[1],
                    t.top_z - t.thickness / 2.0,
                )))
                .build(),
        );
        phys.insert_collider(
            ColliderBuilder::cuboid(
                (t.size[0] / 2.0) as f32,
                (t.size[1] / 2.0) as f32,
                (t.thickness / 2.0) as f32,
            )
            .friction(TABLE_FRICTION as f32)
            .friction_combine_rule(CoefficientCombineRule::Multiply)
            .restitution(0.0)
            .user_data(Role::Table.encode())
            .build(),
            Some(table_body),
        );

        let mut objects = Vec::with_capacity(scene.objects.len());
        for (i, o) in scene.objects.iter().enumerate() {
            let pose = pose_to_parry(&object_pose(o.pose.position, o.pose.yaw));
            let builder = if o.fixed {
                RigidBodyBuilder::fixed()
            } else {
                RigidBodyBuilder::dynamic().angular_damping(ANGULAR_DAMPING)
            };
            let body = phys.insert_body(builder.pose(pose).build());
            let (local, shape) = shape_to_parry(&o.shape);
            let mut collider = ColliderBuilder::new(shape)
                .position(local)
                .friction(o.friction as f32)
                .friction_combine_rule(CoefficientCombineRule::Multiply)
                .restitution(0.0)
                .user_data(Role::Object(i).encode());
            if !o.fixed {
                collider = collider.mass(o.mass as f32);
            }
            phys.insert_collider(collider.build(), Some(body));
            objects.push(SimObject {
                id: o.id.clone(),
                shape: o.shape.clone(),
                body,
                fixed: o.fixed,
                start: o.pose.position,
            });
        }

        let arm = Arm::build(robot, &base, &q, [0.0; 2], &mut phys);
        let limits = GripperLimits {
            max_width: arm.max_width,
            speed: options.gripper_speed,
            force: options.grip_force,
        };
        let mut world = World {
            phys,
            robot: robot.clone(),
            base,
            objects,
            arm,
            gripper: Gripper::at(limits.max_width),
            limits,
            q,
            dt,
            start_time: 0.0,
            start_steps: 0,
            steps: 0,
            contacts: Contacts::default(),
            contacts_stale: true,
            events: Vec::new(),
        };
        world.place_arm();
        Ok(world)
    }

    /// Build the world of `scene` and restore `state` into it (a run continued from the end
    /// of an earlier episode). Every object of the scene must be in the state, and only those.
    pub fn from_state(
        scene: &Scene,
        robot: &Robot,
        options: WorldOptions,
        state: &SimState,
    ) -> Result<World, SimError> {
        let mut problems = state.problems();
        for o in &state.objects {
            if scene.object(&o.id).is_none() {
                problems.push(format!("state object `{}` is not in the scene", o.id));
            }
        }
        for id in scene.object_ids() {
            if !state.objects.iter().any(|o| o.id == id) {
                problems.push(format!("scene object `{id}` is missing from the state"));
            }
        }
        if !problems.is_empty() {
            return Err(SimError::State { problems });
        }
        let mut world = World::new(scene, robot, options)?;
        world.q = validate_joints(robot, &state.arm_joints)?;
        let mut g = state.gripper;
        let max = world.limits.max_width;
        g.width = g.width.clamp(0.0, max);
        g.target = g.target.clamp(0.0, max);
        let half = |v: [f64; 2]| v.map(|x| x.clamp(0.0, max / 2.0));
        g.fingers = g.fingers.map(half);
        g.setpoints = g.setpoints.map(half);
        world.gripper = g;
        for s in &state.objects {
            let Some(i) = world.index(&s.id) else {
                continue;
            };
            let handle = world.objects[i].body;
            if let Some(body) = world.phys.bodies.get_mut(handle) {
                let rotation =
                    nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                        s.rotation[3],
                        s.rotation[0],
                        s.rotation[1],
                        s.rotation[2],
                    ));
                let pose = Pose::from_parts(
                    Translation3::new(s.position[0], s.position[1], s.position[2]),
                    rotation,
                );
                body.set_position(pose_to_parry(&pose), true);
                if body.is_dynamic() {
                    body.set_vels(
                        RigidBodyVelocity::new(
                            vec_to_glam(&Vector3::from(s.linear_velocity)),
                            vec_to_glam(&Vector3::from(s.angular_velocity)),
                        ),
                        true,
                    );
                }
            }
        }
        world.start_time = state.time;
        world.start_steps = state.steps;
        world.place_arm();
        Ok(world)
    }

    /// Pose the arm without motion (construction, restore, reset), the fingers where the
    /// gripper state has them and their motors at its setpoints. Contacts are only known
    /// after rapier's next step, so that step holds the setpoints still: a restored grasp
    /// must not close further just because its contacts are not seen yet.
    fn place_arm(&mut self) {
        let fingers = self.gripper.fingers();
        self.arm.pose(
            &self.robot,
            &self.base,
            &self.q,
            fingers,
            &mut self.phys,
            true,
            self.dt,
        );
        self.arm.drive(
            &mut self.phys,
            self.gripper.setpoints(),
            [0.0; 2],
            self.limits.force,
        );
        self.contacts_stale = true;
    }

    fn gather(&self) -> Contacts {
        let pad_links = [0, 1].map(|f| self.arm.links.iter().position(|l| l.finger == Some(f)));
        Contacts::gather(&self.phys, pad_links, &self.arm.base_links)
    }

    // ── Commands ────────────────────────────────────────────────────────────────────────

    /// Command the arm's joints for the next step. The arm is kinematic and follows
    /// exactly, so feed it a timed trajectory one sample per step: a jump moves the links
    /// in one step and hits whatever is in the way at that speed.
    pub fn set_arm_target(&mut self, q: &[f64]) -> Result<(), SimError> {
        self.q = validate_joints(&self.robot, q)?;
        Ok(())
    }

    /// Put the arm at `q` at once, with no motion in between (setting up a test or an
    /// episode; objects in the way are pushed out, not swept).
    pub fn reset_arm(&mut self, q: &[f64]) -> Result<(), SimError> {
        self.q = validate_joints(&self.robot, q)?;
        self.place_arm();
        Ok(())
    }

    /// Command the gripper opening (metres between the pads, clamped to what it opens).
    /// The fingers move at the gripper's speed and stop on contact, pushing with the grip
    /// force.
    pub fn set_gripper(&mut self, width: f64) -> Result<(), SimError> {
        if !width.is_finite() {
            return Err(SimError::NotFinite {
                what: "gripper width".into(),
                value: width,
            });
        }
        self.gripper.target = width.clamp(0.0, self.limits.max_width);
        Ok(())
    }

    /// One physics step.
    pub fn step(&mut self) {
        let velocities = if self.contacts_stale {
            [0.0; 2]
        } else {
            self.gripper.update(self.dt, &self.limits)
        };
        self.arm.pose(
            &self.robot,
            &self.base,
            &self.q,
            self.gripper.fingers(),
            &mut self.phys,
            false,
            self.dt,
        );
        self.arm.drive(
            &mut self.phys,
            self.gripper.setpoints(),
            velocities,
            self.limits.force,
        );
        self.phys.step();
        self.steps += 1;
        let now = self.gather();
        let fingers = self.arm.finger_positions(&self.phys);
        let both = now.pads.iter().all(|p| !p.is_empty());
        let [l, r] = now.pad_impulse;
        self.gripper.measured(fingers, both, l.min(r) / self.dt);
        let time = self.time();
        for (started, set_a, set_b) in [
            (true, &now.arm, &self.contacts.arm),
            (false, &self.contacts.arm, &now.arm),
        ] {
            for key in set_a.difference(set_b) {
                let contact = self.arm_contact(*key);
                self.events.push(ArmContactEvent {
                    time,
                    contact,
                    started,
                });
            }
        }
        self.contacts = now;
        self.contacts_stale = false;
    }

    /// Step for `seconds` of simulated time (rounded to whole steps; nothing for NaN or ≤ 0).
    pub fn run_for(&mut self, seconds: f64) {
        let n = if seconds.is_finite() && seconds > 0.0 {
            (seconds / self.dt).round() as u64
        } else {
            0
        };
        for _ in 0..n {
            self.step();
        }
    }

    /// Step until every movable object is at rest (slower than 2 mm/s and 0.02 rad/s for
    /// 0.1 s) or `max_time` seconds have passed, and report how far each moved.
    pub fn settle(&mut self, max_time: f64) -> SettleReport {
        let start: Vec<[f64; 3]> = (0..self.objects.len()).map(|i| self.position(i)).collect();
        let max_steps = if max_time.is_finite() && max_time > 0.0 {
            (max_time / self.dt).ceil() as u64
        } else {
            0
        };
        let need = (REST_TIME / self.dt).ceil() as u64;
        let (mut still, mut taken) = (0u64, 0u64);
        while taken < max_steps && still < need {
            self.step();
            taken += 1;
            if self.all_at_rest() {
                still += 1;
            } else {
                still = 0;
            }
        }
        let moved = self
            .objects
            .iter()
            .enumerate()
            .filter(|(_, o)| !o.fixed)
            .map(|(i, o)| {
                let p = self.position(i);
                let d = Vector3::from(p) - Vector3::from(start[i]);
                ObjectMove {
                    id: o.id.clone(),
                    distance: d.norm(),
                    dz: d.z,
                }
            })
            .collect();
        SettleReport {
            settled: still >= need || (max_steps == 0 && self.all_at_rest()),
            time: taken as f64 * self.dt,
            moved,
        }
    }

    fn all_at_rest(&self) -> bool {
        self.objects.iter().filter(|o| !o.fixed).all(|o| {
            self.phys.bodies.get(o.body).is_none_or(|b| {
                b.is_sleeping()
                    || ((b.linvel().length() as f64) < REST_SPEED
                        && (b.angvel().length() as f64) < REST_SPIN)
            })
        })
    }

    // ── Queries ─────────────────────────────────────────────────────────────────────────

    /// Simulated time, seconds.
    pub fn time(&self) -> f64 {
        self.start_time + self.steps as f64 * self.dt
    }

    /// Physics steps taken since the scene's start, counting those of a restored state (the
    /// `steps` of [`World::snapshot`]).
    pub fn steps(&self) -> u64 {
        self.start_steps + self.steps
    }

    /// Length of one physics step, seconds.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The robot simulated.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The commanded (and, the arm being kinematic, actual) joint positions.
    pub fn arm_joints(&self) -> &[f64] {
        &self.q
    }

    /// Tool-centre-point pose by forward kinematics, in the scene frame.
    pub fn ee_pose(&self) -> Pose {
        self.base * self.robot.fk_slice(&self.q)
    }

    /// Current opening between the pads, metres.
    pub fn gripper_width(&self) -> f64 {
        self.gripper.width
    }

    /// Grip force: the smaller of the two pads' normal forces from objects over the last
    /// step, newtons.
    pub fn grip_force(&self) -> f64 {
        let [l, r] = self.contacts.pad_impulse;
        l.min(r) / self.dt
    }

    /// The gripper's full state (opening, command, fingers, motor setpoints).
    pub fn gripper(&self) -> Gripper {
        self.gripper
    }

    /// Ids of every object, scene order.
    pub fn object_ids(&self) -> impl Iterator<Item = &str> {
        self.objects.iter().map(|o| o.id.as_str())
    }

    /// Pose and velocity of object `id`.
    pub fn object(&self, id: &str) -> Option<ObjectState> {
        self.index(id).map(|i| self.object_state(i))
    }

    /// Pose and velocity of every object, scene order.
    pub fn objects(&self) -> Vec<ObjectState> {
        (0..self.objects.len())
            .map(|i| self.object_state(i))
            .collect()
    }

    /// Whether the left and the right pad touch object `id` ((false, false) if unknown).
    pub fn fingers_touching(&self, id: &str) -> (bool, bool) {
        match self.index(id) {
            Some(i) => (
                self.contacts.pads[0].contains(&i),
                self.contacts.pads[1].contains(&i),
            ),
            None => (false, false),
        }
    }

    /// Whether both pads touch object `id`.
    pub fn grasped(&self, id: &str) -> bool {
        self.fingers_touching(id) == (true, true)
    }

    /// Whether object `id` touches the table or another object.
    pub fn supported(&self, id: &str) -> bool {
        self.index(id)
            .is_some_and(|i| self.contacts.supported.contains(&i))
    }

    /// Height of object `id` above where the scene put it, metres.
    pub fn lift(&self, id: &str) -> Option<f64> {
        self.index(id)
            .map(|i| self.position(i)[2] - self.objects[i].start[2])
    }

    /// Whether object `id` is off its support and higher than [`LIFT_THRESHOLD`] above its start.
    pub fn lifted(&self, id: &str) -> bool {
        self.lift(id).is_some_and(|dz| dz > LIFT_THRESHOLD) && !self.supported(id)
    }

    /// Every robot link touching an object or the table now (the base on the table excluded).
    pub fn arm_contacts(&self) -> Vec<ArmContact> {
        self.contacts
            .arm
            .iter()
            .map(|k| self.arm_contact(*k))
            .collect()
    }

    /// Contact changes since the last call, in time order.
    pub fn take_events(&mut self) -> Vec<ArmContactEvent> {
        std::mem::take(&mut self.events)
    }

    /// What the task checkers see now.
    pub fn task_snapshot(&self) -> TaskSnapshot {
        let objects = (0..self.objects.len())
            .map(|i| {
                let o = &self.objects[i];
                let pose = self.pose(i);
                // Exact for round shapes: a ball's box does not turn with it, or one that
                // rolled onto a plate would reach into the plate by its box and fail "above
                // the target" (and a tilted cylinder's box would reach below it).
                let half = shape_half_extents(&o.shape, &pose.rotation);
                let p = pose.translation.vector;
                ObjectSnapshot {
                    id: o.id.clone(),
                    position: [p.x, p.y, p.z],
                    half_extents: half,
                    opening: opening(&o.shape).map(|(half_xy, floor)| OpeningSnapshot {
                        half_xy,
                        floor_z: p.z + floor,
                    }),
                    grasped: self.contacts.pads.iter().all(|s| s.contains(&i)),
                    robot_contact: self.contacts.robot.contains(&i),
                    supported: self.contacts.supported.contains(&i),
                }
            })
            .collect();
        TaskSnapshot {
            time: self.time(),
            objects,
        }
    }

    /// Everything needed to continue this run later with [`World::from_state`].
    pub fn snapshot(&self) -> SimState {
        SimState {
            format: STATE_FORMAT,
            time: self.time(),
            steps: self.steps(),
            arm_joints: self.q.clone(),
            gripper: self.gripper,
            objects: self.objects(),
        }
    }

    // ── Helpers ─────────────────────────────────────────────────────────────────────────

    fn index(&self, id: &str) -> Option<usize> {
        self.objects.iter().position(|o| o.id == id)
    }

    fn pose(&self, i: usize) -> Pose {
        self.phys
            .bodies
            .get(self.objects[i].body)
            .map(|b| pose_from_parry(b.position()))
            .unwrap_or_else(Pose::identity)
    }

    fn position(&self, i: usize) -> [f64; 3] {
        let p = self.pose(i).translation.vector;
        [p.x, p.y, p.z]
    }

    fn object_state(&self, i: usize) -> ObjectState {
        let o = &self.objects[i];
        let (pose, lin, ang) = match self.phys.bodies.get(o.body) {
            Some(b) => (
                pose_from_parry(b.position()),
                vec_from_glam(b.linvel()),
                vec_from_glam(b.angvel()),
            ),
            None => (Pose::identity(), Vector3::zeros(), Vector3::zeros()),
        };
        let x = pose.rotation * Vector3::x();
        let q = pose.rotation.coords; // x, y, z, w
        let p = pose.translation.vector;
        ObjectState {
            id: o.id.clone(),
            position: [p.x, p.y, p.z],
            yaw: x.y.atan2(x.x),
            rotation: [q.x, q.y, q.z, q.w],
            linear_velocity: [lin.x, lin.y, lin.z],
            angular_velocity: [ang.x, ang.y, ang.z],
        }
    }

    fn arm_contact(&self, (link, touched): (usize, Touched)) -> ArmContact {
        let l = self.arm.links.get(link);
        ArmContact {
            link: l.map(|l| l.name.clone()).unwrap_or_default(),
            other: match touched {
                Touched::Table => "table".to_string(),
                Touched::Object(i) => self
                    .objects
                    .get(i)
                    .map(|o| o.id.clone())
                    .unwrap_or_default(),
            },
            finger: l.is_some_and(|l| l.finger.is_some()),
        }
    }
}

/// Joint positions from outside: right length, finite, within limits (a hair outside is
/// clamped: trajectory sampling rounds).
fn validate_joints(robot: &Robot, q: &[f64]) -> Result<Vec<f64>, SimError> {
    match robot.check_joints(q) {
        Ok(v) => Ok(v.as_slice().to_vec()),
        Err(RobotError::OutOfLimits { .. }) if robot.within_limits(q, 1e-6) => Ok(q
            .iter()
            .zip(robot.limits())
            .map(|(v, l)| l.clamp(*v))
            .collect()),
        Err(e) => Err(SimError::Joints(e)),
    }
}
