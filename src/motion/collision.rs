//! The collision model: the robot's link shapes against scene obstacles, against each other,
//! and a held object against both.
//!
//! [`CollisionWorld::is_free`] is the fast boolean path the planner calls (it stops at the
//! first contact); [`CollisionWorld::check`] returns the closest contact with the names of
//! what touches what, and [`CollisionWorld::contacts`] every contact. A pair is in contact
//! when its distance is below the safety margin.
//!
//! Pairs that are never checked, decided once when the world is built:
//! - a link against its own body (links joined by fixed joints), against the bodies one and
//!   two joints away (adjacent links always touch at the joint; the capsule model is
//!   conservative at the shoulder, where link 1 and link 3 would otherwise "collide" for any
//!   |q2| > 1.3 although the real arm cannot), and fingers against each other (siblings:
//!   they touch when the gripper closes on nothing);
//! - link pairs that overlap in at least 95 % of sampled configurations (they are built into
//!   the arm, like the shoulder capsules);
//! - a link against an obstacle it touches in every sampled configuration: a mounting
//!   contact, such as the base on the table it stands on, not something motion can change.
//!   [`CollisionWorld::ignored`] lists these so a bad scene is visible.

use nalgebra::{Point3, Vector3};

use std::cell::RefCell;

use super::geometry::{Prim, closer_than, distance, sphere_distance};
use crate::rng::SplitMix64 as Rng;
use crate::robot::{JointConfig, LinkShape, Pose, Robot};

/// A scene obstacle's shape, centred on its pose.
#[derive(Debug, Clone, PartialEq)]
pub enum ObstacleShape {
    /// A box with the given half sizes.
    Box {
        /// Half sizes along the box axes.
        half_extents: Vector3<f64>,
    },
    /// A sphere.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// A cylinder along the pose's z axis.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Half the height.
        half_height: f64,
    },
    /// An open-top box: a floor and four walls of thickness `wall`, outer size `size`.
    Container {
        /// Outer size.
        size: Vector3<f64>,
        /// Wall and floor thickness.
        wall: f64,
    },
}

impl ObstacleShape {
    /// The primitives making up this shape, in the shape's frame.
    fn prims(&self) -> Vec<Prim> {
        match *self {
            ObstacleShape::Box { half_extents } => vec![Prim::Box {
                pose: Pose::identity(),
                half: half_extents,
            }],
            ObstacleShape::Sphere { radius } => vec![Prim::Capsule {
                a: Point3::origin(),
                b: Point3::origin(),
                radius,
            }],
            ObstacleShape::Cylinder {
                radius,
                half_height,
            } => vec![Prim::Cylinder {
                pose: Pose::identity(),
                radius,
                half_height,
            }],
            ObstacleShape::Container { size, wall } => {
                let h = size / 2.0;
                let w = wall.min(h.x).min(h.y).min(size.z);
                let slab = |x: f64, y: f64, z: f64, hx: f64, hy: f64, hz: f64| Prim::Box {
                    pose: Pose::translation(x, y, z),
                    half: Vector3::new(hx, hy, hz),
                };
                vec![
                    slab(0.0, 0.0, -h.z + w / 2.0, h.x, h.y, w / 2.0),
                    slab(h.x - w / 2.0, 0.0, 0.0, w / 2.0, h.y, h.z),
                    slab(-h.x + w / 2.0, 0.0, 0.0, w / 2.0, h.y, h.z),
                    slab(0.0, h.y - w / 2.0, 0.0, h.x, w / 2.0, h.z),
                    slab(0.0, -h.y + w / 2.0, 0.0, h.x, w / 2.0, h.z),
                ]
            }
        }
    }

    /// Whether every size is finite and positive.
    fn is_valid(&self) -> bool {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        match self {
            ObstacleShape::Box { half_extents } => half_extents.iter().all(|v| ok(*v)),
            ObstacleShape::Sphere { radius } => ok(*radius),
            ObstacleShape::Cylinder {
                radius,
                half_height,
            } => ok(*radius) && ok(*half_height),
            ObstacleShape::Container { size, wall } => size.iter().all(|v| ok(*v)) && ok(*wall),
        }
    }
}

/// A named obstacle in the world.
#[derive(Debug, Clone)]
pub struct Obstacle {
    /// Scene object id (or `table`).
    pub id: String,
    /// Its shape.
    pub shape: ObstacleShape,
    /// Its pose in the robot base frame.
    pub pose: Pose,
    prims: Vec<Prim>,
    part_bounds: Vec<(Point3<f64>, f64)>,
    bound: (Point3<f64>, f64),
}

impl Obstacle {
    fn new(id: String, shape: ObstacleShape, pose: Pose) -> Obstacle {
        let prims: Vec<Prim> = shape.prims().iter().map(|p| p.transformed(&pose)).collect();
        let bound = bound_of(&prims);
        let part_bounds = prims.iter().map(|p| p.bounding_sphere()).collect();
        Obstacle {
            id,
            shape,
            pose,
            prims,
            part_bounds,
            bound,
        }
    }
}

fn bound_of(prims: &[Prim]) -> (Point3<f64>, f64) {
    let spheres: Vec<_> = prims.iter().map(|p| p.bounding_sphere()).collect();
    let n = spheres.len().max(1) as f64;
    let c = Point3::from(spheres.iter().map(|s| s.0.coords).sum::<Vector3<f64>>() / n);
    let r = spheres
        .iter()
        .map(|s| (s.0 - c).norm() + s.1)
        .fold(0.0, f64::max);
    (c, r)
}

/// What a contact is between.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactKind {
    /// A robot link and a scene obstacle.
    Obstacle,
    /// Two robot links.
    SelfCollision,
    /// The held object and a scene obstacle.
    HeldObstacle,
    /// The held object and a robot link.
    HeldRobot,
}

/// The clearance of a configuration beyond the margin, metres ([`CollisionWorld::clearance`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearance {
    /// To the scene's obstacles, from the robot and the held object.
    pub obstacles: f64,
    /// Between the robot's own links, and between them and the held object.
    pub robot: f64,
}

impl Clearance {
    /// The smaller of the two.
    pub fn least(self) -> f64 {
        self.obstacles.min(self.robot)
    }
}

/// Smallest contact threshold: overlap (distance 0) counts as contact even at margin 0.
const CONTACT_EPSILON: f64 = 1e-9;

/// Two things closer than the safety margin.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Contact {
    /// The robot link (or, for held-object contacts, the held object's id).
    pub link: String,
    /// The obstacle id, or the other link's name.
    pub other: String,
    /// What kind of pair it is.
    pub kind: ContactKind,
    /// Distance between the solids, metres (0 or negative when they overlap).
    pub distance: f64,
}

/// A contact as a sentence for people: "the link `panda_leftfinger` touches the obstacle
/// `wall`", or "comes within 4.0 mm of" when the pair is apart but inside the safety margin.
/// (Overlapping solids report distance 0: the closed-form distances do not measure depth.)
impl std::fmt::Display for Contact {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (what, other) = match self.kind {
            ContactKind::Obstacle => ("the link", "the obstacle"),
            ContactKind::SelfCollision => ("the link", "the link"),
            ContactKind::HeldObstacle => ("the held object", "the obstacle"),
            ContactKind::HeldRobot => ("the held object", "the link"),
        };
        if self.distance > CONTACT_EPSILON {
            write!(
                f,
                "{what} `{}` comes within {:.1} mm of {other} `{}`",
                self.link,
                self.distance * 1000.0,
                self.other
            )
        } else {
            write!(f, "{what} `{}` touches {other} `{}`", self.link, self.other)
        }
    }
}

/// Why a held-object operation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CollisionError {
    /// No obstacle has that id.
    #[error("no obstacle `{0}` in the collision world")]
    NoSuchObstacle(String),
    /// A shape size or pose was not finite and positive.
    #[error("obstacle `{0}` has a size or pose that is not a finite positive number")]
    BadShape(String),
    /// The scene's robot could not be loaded.
    #[error("{0}")]
    Robot(crate::robot::RobotError),
}

#[derive(Debug, Clone)]
struct RobotPrim {
    link: usize,
    frame: usize,
    local: Prim,
}

#[derive(Debug, Clone)]
struct Held {
    id: String,
    shape: ObstacleShape,
    /// Object pose in the tip frame.
    tip_to_object: Pose,
    local: Vec<Prim>,
}

/// The robot and its surroundings, ready for collision queries.
#[derive(Debug, Clone)]
pub struct CollisionWorld {
    robot: Robot,
    margin: f64,
    width: f64,
    prims: Vec<RobotPrim>,
    self_pairs: Vec<(usize, usize)>,
    obstacles: Vec<Obstacle>,
    /// Per obstacle, the robot primitives that are mounted on it (never checked).
    mounted: Vec<Vec<bool>>,
    /// Robot primitives the held object is never checked against (hand and fingers).
    held_skip: Vec<bool>,
    held: Option<Held>,
    samples: Vec<JointConfig>,
}

/// Per-thread buffers for one query, so the hot path does not allocate.
#[derive(Default)]
struct Scratch {
    frames: Vec<Pose>,
    prims: Vec<Prim>,
    bounds: Vec<(Point3<f64>, f64)>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// Parent frame of each frame (`None` for the base).
fn frame_parents(robot: &Robot) -> Vec<Option<usize>> {
    let chain = robot.chain();
    let mut parents = vec![None];
    parents.extend((0..chain.dof()).map(Some));
    parents.extend(chain.side_frames.iter().map(|s| Some(s.parent)));
    parents
}

impl CollisionWorld {
    /// A world with only the robot; `margin` (metres) is the clearance below which a pair
    /// counts as in contact. The gripper starts fully open.
    pub fn new(robot: Robot, margin: f64) -> CollisionWorld {
        let margin = if margin.is_finite() {
            margin.max(0.0)
        } else {
            0.0
        };
        let chain = robot.chain();
        let prims: Vec<RobotPrim> = robot
            .geometry()
            .iter()
            .map(|g| {
                let link = &chain.links[g.link];
                let local = match &g.shape {
                    LinkShape::Capsule { a, b, radius } => Prim::Capsule {
                        a: *a,
                        b: *b,
                        radius: *radius,
                    },
                    LinkShape::Sphere { center, radius } => Prim::Capsule {
                        a: *center,
                        b: *center,
                        radius: *radius,
                    },
                    LinkShape::Box { pose, half_extents } => Prim::Box {
                        pose: *pose,
                        half: *half_extents,
                    },
                    LinkShape::Cylinder {
                        pose,
                        radius,
                        half_height,
                    } => Prim::Cylinder {
                        pose: *pose,
                        radius: *radius,
                        half_height: *half_height,
                    },
                };
                RobotPrim {
                    link: g.link,
                    frame: link.frame,
                    local: local.transformed(&link.offset),
                }
            })
            .collect();

        // Frames with geometry, and each one's nearest ancestor with geometry.
        let parents = frame_parents(&robot);
        let has_geometry: Vec<bool> = (0..parents.len())
            .map(|f| prims.iter().any(|p| p.frame == f))
            .collect();
        let geometric_parent = |mut f: usize| -> Option<usize> {
            while let Some(p) = parents[f] {
                if has_geometry[p] {
                    return Some(p);
                }
                f = p;
            }
            None
        };
        let tip_frame = chain.dof();
        let is_side = |f: usize| f > chain.dof();

        // Deterministic samples for the "always in contact" rules.
        let mut rng = Rng::new(0xC0111DE);
        let mut samples = vec![robot.ready_pose()];
        for _ in 0..255 {
            samples.push(JointConfig::from_iterator(
                robot.dof(),
                robot.limits().iter().map(|l| rng.uniform(l.lower, l.upper)),
            ));
        }

        let mut world = CollisionWorld {
            width: 0.08,
            margin,
            prims,
            self_pairs: Vec::new(),
            obstacles: Vec::new(),
            mounted: Vec::new(),
            held_skip: Vec::new(),
            held: None,
            samples,
            robot: robot.clone(),
        };
        let n = world.prims.len();
        let mut candidates = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let (fi, fj) = (world.prims[i].frame, world.prims[j].frame);
                let near = |a: usize, b: usize| {
                    let p1 = geometric_parent(a);
                    p1 == Some(b) || p1.and_then(geometric_parent) == Some(b)
                };
                let adjacent = fi == fj
                    || near(fi, fj)
                    || near(fj, fi)
                    || (is_side(fi) && is_side(fj) && parents[fi] == parents[fj]);
                if !adjacent {
                    candidates.push((i, j));
                }
            }
        }
        let world_prims: Vec<Vec<Prim>> = world
            .samples
            .iter()
            .map(|q| world.robot_prims(q.as_slice()))
            .collect();
        for (i, j) in candidates {
            let hits = world_prims
                .iter()
                .filter(|w| distance(&w[i], &w[j]) < 0.0)
                .count();
            if (hits as f64) < 0.95 * world_prims.len() as f64 {
                world.self_pairs.push((i, j));
            }
        }
        // The held object moves with the tip: skip the tip body and everything below it.
        world.held_skip = world
            .prims
            .iter()
            .map(|p| {
                let mut f = p.frame;
                loop {
                    if f == tip_frame {
                        return true;
                    }
                    match parents[f] {
                        Some(pf) => f = pf,
                        None => return false,
                    }
                }
            })
            .collect();
        world
    }

    /// The robot this world checks.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The safety margin, metres.
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// Change the safety margin (negative or non-finite values become 0).
    pub fn set_margin(&mut self, margin: f64) {
        self.margin = if margin.is_finite() {
            margin.max(0.0)
        } else {
            0.0
        };
        // Mounting contacts depend on the margin.
        self.mounted = self
            .obstacles
            .iter()
            .map(|o| self.mounting_mask(&o.prims))
            .collect();
    }

    /// Set the gripper opening (metres between the fingers) used for the finger shapes.
    pub fn set_gripper_width(&mut self, width: f64) {
        if width.is_finite() {
            self.width = width.max(0.0);
        }
    }

    /// The gripper opening in use.
    pub fn gripper_width(&self) -> f64 {
        self.width
    }

    /// The obstacles, in insertion order.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Number of link pairs checked for self-collision.
    pub fn self_pair_count(&self) -> usize {
        self.self_pairs.len()
    }

    /// (link, obstacle) pairs skipped as mounting contacts.
    pub fn ignored(&self) -> Vec<(String, String)> {
        let links = &self.robot.chain().links;
        let mut out = Vec::new();
        for (o, mask) in self.obstacles.iter().zip(&self.mounted) {
            for (p, &m) in self.prims.iter().zip(mask) {
                let pair = (links[p.link].name.clone(), o.id.clone());
                if m && !out.contains(&pair) {
                    out.push(pair);
                }
            }
        }
        out
    }

    /// Add an obstacle (an existing one with the same id is replaced).
    pub fn add(
        &mut self,
        id: &str,
        shape: ObstacleShape,
        pose: Pose,
    ) -> Result<(), CollisionError> {
        if !shape.is_valid() || !crate::robot::ik::pose_is_finite(&pose) {
            return Err(CollisionError::BadShape(id.to_string()));
        }
        self.remove(id);
        let obstacle = Obstacle::new(id.to_string(), shape, pose);
        let mask = self.mounting_mask(&obstacle.prims);
        self.obstacles.push(obstacle);
        self.mounted.push(mask);
        Ok(())
    }

    /// Add a box with half sizes `half_extents` centred at `pose`.
    pub fn add_box(
        &mut self,
        id: &str,
        pose: Pose,
        half_extents: Vector3<f64>,
    ) -> Result<(), CollisionError> {
        self.add(id, ObstacleShape::Box { half_extents }, pose)
    }

    /// Add a sphere.
    pub fn add_sphere(
        &mut self,
        id: &str,
        center: Point3<f64>,
        radius: f64,
    ) -> Result<(), CollisionError> {
        self.add(
            id,
            ObstacleShape::Sphere { radius },
            Pose::translation(center.x, center.y, center.z),
        )
    }

    /// Add a cylinder along the z axis of `pose`.
    pub fn add_cylinder(
        &mut self,
        id: &str,
        pose: Pose,
        radius: f64,
        half_height: f64,
    ) -> Result<(), CollisionError> {
        self.add(
            id,
            ObstacleShape::Cylinder {
                radius,
                half_height,
            },
            pose,
        )
    }

    /// Add an open-top container of outer size `size` and wall thickness `wall`.
    pub fn add_container(
        &mut self,
        id: &str,
        pose: Pose,
        size: Vector3<f64>,
        wall: f64,
    ) -> Result<(), CollisionError> {
        self.add(id, ObstacleShape::Container { size, wall }, pose)
    }

    /// Remove and return the obstacle `id`.
    pub fn remove(&mut self, id: &str) -> Option<Obstacle> {
        let i = self.obstacles.iter().position(|o| o.id == id)?;
        self.mounted.remove(i);
        Some(self.obstacles.remove(i))
    }

    /// Grasp obstacle `id`: it leaves the world and moves rigidly with the tip from its pose
    /// relative to the tip at configuration `q`.
    pub fn attach(&mut self, id: &str, q: &JointConfig) -> Result<(), CollisionError> {
        let Some(obstacle) = self.remove(id) else {
            return Err(CollisionError::NoSuchObstacle(id.to_string()));
        };
        let tip = self.robot.fk(q);
        let tip_to_object = tip.inv_mul(&obstacle.pose);
        self.attach_shape(id, obstacle.shape, tip_to_object)
    }

    /// Hold a shape at `tip_to_object` in the tip frame (replacing any held object).
    pub fn attach_shape(
        &mut self,
        id: &str,
        shape: ObstacleShape,
        tip_to_object: Pose,
    ) -> Result<(), CollisionError> {
        if !shape.is_valid() || !crate::robot::ik::pose_is_finite(&tip_to_object) {
            return Err(CollisionError::BadShape(id.to_string()));
        }
        let local = shape
            .prims()
            .iter()
            .map(|p| p.transformed(&tip_to_object))
            .collect();
        self.held = Some(Held {
            id: id.to_string(),
            shape,
            tip_to_object,
            local,
        });
        Ok(())
    }

    /// Release the held object at configuration `q`: it becomes an obstacle again where it
    /// is now. Returns its id.
    pub fn detach(&mut self, q: &JointConfig) -> Option<String> {
        let held = self.held.take()?;
        let pose = self.robot.fk(q) * held.tip_to_object;
        let id = held.id.clone();
        // The shape was valid when attached and the pose comes from FK, so this succeeds.
        let _ = self.add(&id, held.shape, pose);
        Some(id)
    }

    /// An upper bound on how far any point of the robot (and of the held object) moves,
    /// metres, along the straight joint-space motion from `a` to `b`: the sum over joints of
    /// |Δq| times the joint's lever arm (a prismatic joint moves everything by |Δq|).
    ///
    /// A joint's lever arm bounds the distance of every solid it carries from its axis: the
    /// chain's joint offsets up to the solid's frame, plus the solid's bounding sphere (the
    /// fingers' slide at its widest). Joint angles enter linearly, so the bound holds for
    /// every part of the motion in proportion. With [`CollisionWorld::clearance`] it certifies
    /// the motion between two checks ([`crate::motion::rrt::edge_free`]).
    pub fn sweep_bound(&self, a: &[f64], b: &[f64]) -> f64 {
        let chain = self.robot.chain();
        let dof = chain.dof();
        let offset = |j: usize| chain.joints[j].origin.translation.vector.norm();
        // The farthest a solid attached to frame `f` (chain frames 0..=dof, side frames after)
        // reaches from the origin of chain frame `i + 1` (on joint i's axis), for f carried by
        // joint i; None when joint i does not carry frame f.
        let along = |i: usize, f: usize| -> Option<f64> {
            let (chain_frame, extra) = if f <= dof {
                (f, 0.0)
            } else {
                let side = &chain.side_frames[f - dof - 1];
                let slide = side.slide.map_or(0.0, |(_, lo, hi)| lo.abs().max(hi.abs()));
                (side.parent, side.origin.translation.vector.norm() + slide)
            };
            (chain_frame > i).then(|| (i + 1..chain_frame).map(offset).sum::<f64>() + extra)
        };
        let mut lever = vec![0.0_f64; dof];
        for (i, arm) in lever.iter_mut().enumerate() {
            for p in &self.prims {
                if let Some(d) = along(i, p.frame) {
                    let (c, r) = p.local.bounding_sphere();
                    *arm = arm.max(d + c.coords.norm() + r);
                }
            }
            if let Some(held) = &self.held {
                let tip = chain.tip_offset.translation.vector.norm();
                let d = (i + 1..dof).map(offset).sum::<f64>() + tip;
                for p in &held.local {
                    let (c, r) = p.bounding_sphere();
                    *arm = arm.max(d + c.coords.norm() + r);
                }
            }
        }
        a.iter()
            .zip(b)
            .zip(&chain.joints)
            .zip(&lever)
            .map(|(((x, y), joint), arm)| {
                let dq = (y - x).abs();
                match joint.kind {
                    crate::robot::JointKind::Prismatic => dq,
                    crate::robot::JointKind::Revolute => dq * arm,
                }
            })
            .sum()
    }

    /// The id of the held object, if any.
    pub fn held(&self) -> Option<&str> {
        self.held.as_ref().map(|h| h.id.as_str())
    }

    fn mounting_mask(&self, obstacle: &[Prim]) -> Vec<bool> {
        let mut mask = vec![true; self.prims.len()];
        // Fewer samples than for self pairs: this runs for every obstacle added.
        for q in self.samples.iter().take(32) {
            let world = self.robot_prims(q.as_slice());
            for (i, p) in world.iter().enumerate() {
                if mask[i]
                    && obstacle
                        .iter()
                        .all(|o| distance(p, o) >= self.margin.max(CONTACT_EPSILON))
                {
                    mask[i] = false;
                }
            }
            if mask.iter().all(|m| !m) {
                break;
            }
        }
        mask
    }

    /// Robot primitives placed in the base frame for `q`.
    fn robot_prims(&self, q: &[f64]) -> Vec<Prim> {
        let mut frames = Vec::with_capacity(self.robot.chain().frame_count());
        self.robot.frames_into(q, self.width, &mut frames);
        self.prims
            .iter()
            .map(|p| p.local.transformed(&frames[p.frame]))
            .collect()
    }

    /// Whether `q` is collision-free (stops at the first contact).
    pub fn is_free(&self, q: &JointConfig) -> bool {
        self.is_free_slice(q.as_slice())
    }

    /// [`CollisionWorld::is_free`] on a plain slice.
    pub fn is_free_slice(&self, q: &[f64]) -> bool {
        self.is_free_padded(q, 0.0)
    }

    /// Whether `q` is free with `pad` metres of clearance beyond the margin (tree nodes and
    /// shortcut corners keep a pad, so the edges from them can be certified).
    pub fn is_free_padded(&self, q: &[f64], pad: f64) -> bool {
        let mut free = true;
        self.visit_padded(q, pad, &mut |_, _, _, _| {
            free = false;
            false
        });
        free
    }

    /// How much clearance `q` has beyond the margin, metres, up to `cap`: the smallest
    /// distance of any checked pair minus the margin (negative when something is closer than
    /// the margin, `-margin` when it overlaps), or `cap` when nothing is within
    /// `margin + cap`. Split by how the pair moves: against the scene's obstacles (only the
    /// robot's side moves), and between two parts of the robot and what it holds (both sides
    /// move, so a motion closes such a gap up to twice as fast).
    pub fn clearance(&self, q: &[f64], cap: f64) -> Clearance {
        let mut least = Clearance {
            obstacles: cap,
            robot: cap,
        };
        let margin = self.margin;
        self.visit_padded(q, cap, &mut |_, _, kind, d| {
            let gap = match kind {
                ContactKind::Obstacle | ContactKind::HeldObstacle => &mut least.obstacles,
                ContactKind::SelfCollision | ContactKind::HeldRobot => &mut least.robot,
            };
            *gap = gap.min(d - margin);
            true
        });
        least
    }

    /// The closest contact at `q`, or `None` when `q` is collision-free.
    pub fn check(&self, q: &JointConfig) -> Option<Contact> {
        self.contacts(q)
            .into_iter()
            .min_by(|a, b| a.distance.total_cmp(&b.distance))
    }

    /// Every contact at `q` (one per pair of named things, the closest distance).
    pub fn contacts(&self, q: &JointConfig) -> Vec<Contact> {
        let mut out: Vec<Contact> = Vec::new();
        self.visit(q.as_slice(), &mut |link, other, kind, d| {
            if let Some(c) = out
                .iter_mut()
                .find(|c| c.link == link && c.other == other && c.kind == kind)
            {
                c.distance = c.distance.min(d);
            } else {
                out.push(Contact {
                    link: link.to_string(),
                    other: other.to_string(),
                    kind,
                    distance: d,
                });
            }
            true
        });
        out
    }

    /// Call `f(link, other, kind, distance)` for each pair closer than the margin; stop when
    /// `f` returns false.
    fn visit(&self, q: &[f64], f: &mut dyn FnMut(&str, &str, ContactKind, f64) -> bool) {
        self.visit_padded(q, 0.0, f)
    }

    fn visit_padded(
        &self,
        q: &[f64],
        pad: f64,
        f: &mut dyn FnMut(&str, &str, ContactKind, f64) -> bool,
    ) {
        SCRATCH.with(|cell| match cell.try_borrow_mut() {
            Ok(mut scratch) => self.visit_with(q, pad, &mut scratch, f),
            // Re-entered from inside a callback: use fresh buffers.
            Err(_) => self.visit_with(q, pad, &mut Scratch::default(), f),
        })
    }

    fn visit_with(
        &self,
        q: &[f64],
        pad: f64,
        scratch: &mut Scratch,
        f: &mut dyn FnMut(&str, &str, ContactKind, f64) -> bool,
    ) {
        let links = &self.robot.chain().links;
        let Scratch {
            frames,
            prims: world,
            bounds,
        } = scratch;
        self.robot.frames_into(q, self.width, frames);
        world.clear();
        world.extend(
            self.prims
                .iter()
                .map(|p| p.local.transformed(&frames[p.frame])),
        );
        bounds.clear();
        bounds.extend(world.iter().map(|p| p.bounding_sphere()));
        // Distances are clamped at 0 for overlapping shapes, so the threshold must be above 0
        // even at margin 0: touching or overlapping is always a contact.
        let m = (self.margin + pad.max(0.0)).max(CONTACT_EPSILON);
        for (o, obstacle) in self.obstacles.iter().enumerate() {
            let mask = &self.mounted[o];
            for (i, p) in world.iter().enumerate() {
                let (c, r) = bounds[i];
                if mask[i] || (c - obstacle.bound.0).norm() - r - obstacle.bound.1 >= m {
                    continue;
                }
                for (part, pb) in obstacle.prims.iter().zip(&obstacle.part_bounds) {
                    if (c - pb.0).norm() - r - pb.1 >= m || sphere_distance(&c, r, part) >= m {
                        continue;
                    }
                    if let Some(d) = closer_than(p, part, m)
                        && !f(
                            &links[self.prims[i].link].name,
                            &obstacle.id,
                            ContactKind::Obstacle,
                            d,
                        )
                    {
                        return;
                    }
                }
            }
        }
        for &(i, j) in &self.self_pairs {
            if (bounds[i].0 - bounds[j].0).norm() - bounds[i].1 - bounds[j].1 >= m {
                continue;
            }
            if let Some(d) = closer_than(&world[i], &world[j], m)
                && !f(
                    &links[self.prims[i].link].name,
                    &links[self.prims[j].link].name,
                    ContactKind::SelfCollision,
                    d,
                )
            {
                return;
            }
        }
        if let Some(held) = &self.held {
            let tip = frames[self.robot.dof()] * self.robot.chain().tip_offset;
            let parts: Vec<Prim> = held.local.iter().map(|p| p.transformed(&tip)).collect();
            let hb = bound_of(&parts);
            for obstacle in &self.obstacles {
                if (hb.0 - obstacle.bound.0).norm() - hb.1 - obstacle.bound.1 >= m {
                    continue;
                }
                for a in &parts {
                    for b in &obstacle.prims {
                        if let Some(d) = closer_than(a, b, m)
                            && !f(&held.id, &obstacle.id, ContactKind::HeldObstacle, d)
                        {
                            return;
                        }
                    }
                }
            }
            for (i, p) in world.iter().enumerate() {
                if self.held_skip[i] || (bounds[i].0 - hb.0).norm() - bounds[i].1 - hb.1 >= m {
                    continue;
                }
                for a in &parts {
                    if let Some(d) = closer_than(a, p, m)
                        && !f(
                            &held.id,
                            &links[self.prims[i].link].name,
                            ContactKind::HeldRobot,
                            d,
                        )
                    {
                        return;
                    }
                }
            }
        }
    }
}
