//! Task success checkers with VLATest's thresholds.
//!
//! A [`Checker`] is made from the task and the first [`TaskSnapshot`] (the initial poses)
//! and fed one snapshot per *checker step*. Which steps those are is the caller's choice
//! and belongs in its run record; vlamotor's interpreter feeds one every 0.1 s of simulated
//! time (VLATest checks once per policy step, a few per second, and pick-up's "5
//! consecutive steps" is counted in checker steps). Every step re-evaluates every
//! sub-predicate; the [`TaskReport`] holds the latest ones by name with the measured value
//! and the threshold, success at the final step and success at any step (the public tools
//! disagree on which one counts, so both are kept).
//!
//! Thresholds (metres): see the constants. Half extents are those of the world-frame box
//! around each object's (rotated) bounding box, so ‖half_xy‖ is VLATest's ½‖bbox_xy‖.
//!
//! One reading needs saying: VLATest's rule asks for `0 < gap` on top of the target (gap =
//! offset_z − B_half_z − A_half_z). An object resting on another has gap ≈ 0, a hair below
//! zero where the contact solver lets it sink; so "above" here is `gap > −RESTING_SLOP`
//! (SimplerEnv's own test is the weaker `offset_z > 0`).

use serde::{Deserialize, Serialize};

use crate::scene::TaskSpec;
use crate::task::TaskKind;

/// Pick up: the object must rise more than this above its start.
pub const LIFT_DZ: f64 = 0.02;
/// Pick up: … for at least this many consecutive checker steps.
pub const LIFT_STEPS: u32 = 5;
/// Move near: A must move more than this (in x, y).
pub const MOVED_XY: f64 = 0.03;
/// Move near: margin added to the two half diagonals.
pub const NEAR_MARGIN: f64 = 0.05;
/// Move near: A may be this much farther from B than another object and still be closest.
pub const CLOSEST_TOLERANCE: f64 = 0.01;
/// Move near: no other object may sink by more than this (a knocked-over or dropped object).
pub const DROP_DZ: f64 = -0.02;
/// Put on / into: margin added to B's half diagonal for the x, y test.
pub const XY_MARGIN: f64 = 0.003;
/// Put on: largest gap between A's bottom and B's top.
pub const ON_GAP: f64 = 0.02;
/// Put into: largest gap between A's bottom and B's floor.
pub const INTO_GAP: f64 = 0.06;
/// How far below "touching" a resting object may sink into its support (contact slop).
pub const RESTING_SLOP: f64 = 0.002;

/// The inside of a container, world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OpeningSnapshot {
    /// Half extents of the opening in x, y.
    pub half_xy: [f64; 2],
    /// Height of the floor's top face.
    pub floor_z: f64,
}

/// One object as the checkers see it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectSnapshot {
    /// The object's id.
    pub id: String,
    /// Centre of its bounding box, world frame.
    pub position: [f64; 3],
    /// Half extents of its world-frame bounding box.
    pub half_extents: [f64; 3],
    /// The opening, for containers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opening: Option<OpeningSnapshot>,
    /// Both finger pads touch it.
    pub grasped: bool,
    /// Some part of the robot touches it.
    pub robot_contact: bool,
    /// It touches the table or another object.
    pub supported: bool,
}

/// Every object at one checker step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskSnapshot {
    /// Simulated time, seconds.
    pub time: f64,
    /// Objects, any order.
    pub objects: Vec<ObjectSnapshot>,
}

impl TaskSnapshot {
    /// The object with this id.
    pub fn object(&self, id: &str) -> Option<&ObjectSnapshot> {
        self.objects.iter().find(|o| o.id == id)
    }
}

/// One sub-predicate at one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Predicate {
    /// Stable name (`lifted`, `near_target`…).
    pub name: String,
    /// Whether it holds.
    pub holds: bool,
    /// The measured quantity, when there is one (metres, or a step count).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// The threshold it is compared with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threshold: Option<f64>,
}

impl Predicate {
    fn new(name: &str, holds: bool, value: Option<f64>, threshold: Option<f64>) -> Predicate {
        Predicate {
            name: name.to_string(),
            holds,
            value: value.filter(|v| v.is_finite()),
            threshold,
        }
    }
}

/// The checker's verdict so far.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct TaskReport {
    /// Which task.
    pub kind: TaskKind,
    /// Object A.
    pub object: String,
    /// Object B, when the task has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<String>,
    /// Checker steps seen.
    pub steps: u32,
    /// Success at the latest step.
    pub success_final: bool,
    /// Success at some step.
    pub success_any: bool,
    /// Time of the first successful step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_success_time: Option<f64>,
    /// Every sub-predicate at the latest step, in a fixed order per task.
    pub predicates: Vec<Predicate>,
}

impl TaskReport {
    /// The predicate named `name` at the latest step.
    pub fn predicate(&self, name: &str) -> Option<&Predicate> {
        self.predicates.iter().find(|p| p.name == name)
    }

    /// The names of the predicates that do not hold at the latest step, in order.
    pub fn failing(&self) -> Vec<&str> {
        failing(&self.predicates)
    }
}

/// The names of the predicates in `predicates` that do not hold, in order.
pub fn failing(predicates: &[Predicate]) -> Vec<&str> {
    predicates
        .iter()
        .filter(|p| !p.holds)
        .map(|p| p.name.as_str())
        .collect()
}

/// Why a checker could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error, miette::Diagnostic)]
pub enum TaskError {
    /// The task names an object the initial snapshot lacks.
    #[error("task object `{0}` is not in the scene")]
    #[diagnostic(code(sim::task_object))]
    UnknownObject(String),
    /// A task that needs a target has none.
    #[error("a {0} task needs a target object")]
    #[diagnostic(code(sim::task_target))]
    MissingTarget(TaskKind),
}

/// A running success checker for one task.
#[derive(Debug, Clone)]
pub struct Checker {
    kind: TaskKind,
    object: String,
    target: Option<String>,
    initial: TaskSnapshot,
    streak: u32,
    report: TaskReport,
}

impl Checker {
    /// A checker for `task`, with `initial` as the start poses (evaluated as step 0 is not:
    /// the first [`Checker::update`] is the first checker step).
    pub fn new(task: &TaskSpec, initial: &TaskSnapshot) -> Result<Checker, TaskError> {
        if initial.object(&task.object).is_none() {
            return Err(TaskError::UnknownObject(task.object.clone()));
        }
        let target = if task.kind.has_target() {
            let t = task
                .target
                .clone()
                .ok_or(TaskError::MissingTarget(task.kind))?;
            if initial.object(&t).is_none() {
                return Err(TaskError::UnknownObject(t));
            }
            Some(t)
        } else {
            None
        };
        Ok(Checker {
            kind: task.kind,
            object: task.object.clone(),
            target: target.clone(),
            initial: initial.clone(),
            streak: 0,
            report: TaskReport {
                kind: task.kind,
                object: task.object.clone(),
                target,
                steps: 0,
                success_final: false,
                success_any: false,
                first_success_time: None,
                predicates: Vec::new(),
            },
        })
    }

    /// Evaluate one checker step; returns whether the task is met at this step.
    pub fn update(&mut self, snap: &TaskSnapshot) -> bool {
        let (success, predicates) = match self.kind {
            TaskKind::PickUp => self.pick_up(snap),
            TaskKind::MoveTo => self.move_near(snap),
            TaskKind::PutOn => self.put(snap, false),
            TaskKind::PutInto => self.put(snap, true),
        };
        let r = &mut self.report;
        r.steps += 1;
        r.success_final = success;
        if success && !r.success_any {
            r.success_any = true;
            r.first_success_time = Some(snap.time);
        }
        r.predicates = predicates;
        success
    }

    /// The verdict so far.
    pub fn report(&self) -> &TaskReport {
        &self.report
    }

    fn pick_up(&mut self, snap: &TaskSnapshot) -> (bool, Vec<Predicate>) {
        let (Some(a), Some(a0)) = (snap.object(&self.object), self.initial.object(&self.object))
        else {
            self.streak = 0;
            return (
                false,
                missing(&["grasped", "robot_only_contact", "lifted", "lifted_steps"]),
            );
        };
        let dz = a.position[2] - a0.position[2];
        let lifted = dz > LIFT_DZ;
        let robot_only = a.robot_contact && !a.supported;
        if lifted && (a.grasped || robot_only) {
            self.streak += 1;
        } else {
            self.streak = 0;
        }
        let ok = self.streak >= LIFT_STEPS;
        (
            ok,
            vec![
                Predicate::new("grasped", a.grasped, None, None),
                Predicate::new("robot_only_contact", robot_only, None, None),
                Predicate::new("lifted", lifted, Some(dz), Some(LIFT_DZ)),
                Predicate::new(
                    "lifted_steps",
                    ok,
                    Some(self.streak as f64),
                    Some(LIFT_STEPS as f64),
                ),
            ],
        )
    }

    fn move_near(&self, snap: &TaskSnapshot) -> (bool, Vec<Predicate>) {
        let names = [
            "moved",
            "moved_most",
            "near_target",
            "closest_to_target",
            "others_not_dropped",
        ];
        let tid = self.target.as_deref().unwrap_or_default();
        let (Some(a), Some(a0), Some(b)) = (
            snap.object(&self.object),
            self.initial.object(&self.object),
            snap.object(tid),
        ) else {
            return (false, missing(&names));
        };
        let disp_a = dist_xy(a.position, a0.position);
        let mut max_other: f64 = 0.0;
        let mut min_dz = f64::INFINITY;
        let mut min_other_to_b = f64::INFINITY;
        for o in &snap.objects {
            if o.id == a.id {
                continue;
            }
            if let Some(o0) = self.initial.object(&o.id) {
                max_other = max_other.max(dist_xy(o.position, o0.position));
                min_dz = min_dz.min(o.position[2] - o0.position[2]);
            }
            if o.id != b.id {
                min_other_to_b = min_other_to_b.min(dist_xy(o.position, b.position));
            }
        }
        let d_ab = dist_xy(a.position, b.position);
        let near_thr = norm_xy(b.half_extents) + norm_xy(a.half_extents) + NEAR_MARGIN;
        let moved = disp_a > MOVED_XY;
        let moved_most = disp_a > max_other;
        let near = d_ab < near_thr;
        let closest = d_ab < min_other_to_b + CLOSEST_TOLERANCE;
        let not_dropped = min_dz > DROP_DZ;
        let ok = moved && moved_most && near && closest && not_dropped;
        (
            ok,
            vec![
                Predicate::new(names[0], moved, Some(disp_a), Some(MOVED_XY)),
                Predicate::new(names[1], moved_most, Some(disp_a - max_other), Some(0.0)),
                Predicate::new(names[2], near, Some(d_ab), Some(near_thr)),
                Predicate::new(
                    names[3],
                    closest,
                    Some(d_ab - min_other_to_b),
                    Some(CLOSEST_TOLERANCE),
                ),
                Predicate::new(names[4], not_dropped, Some(min_dz), Some(DROP_DZ)),
            ],
        )
    }

    fn put(&self, snap: &TaskSnapshot, into: bool) -> (bool, Vec<Predicate>) {
        let names: [&str; 3] = if into {
            ["xy_in_opening", "above_floor", "gap_to_floor"]
        } else {
            ["xy_on_target", "above_target", "gap_to_target"]
        };
        let tid = self.target.as_deref().unwrap_or_default();
        let (Some(a), Some(b)) = (snap.object(&self.object), snap.object(tid)) else {
            return (false, missing(&names));
        };
        // Put-into measures against the opening and its floor; a solid target (or put-on)
        // against the bounding box and its top.
        let (half_xy, surface, max_gap) = match (into, b.opening) {
            (true, Some(op)) => (norm2(op.half_xy), op.floor_z, INTO_GAP),
            (true, None) => (
                norm_xy(b.half_extents),
                b.position[2] + b.half_extents[2],
                INTO_GAP,
            ),
            (false, _) => (
                norm_xy(b.half_extents),
                b.position[2] + b.half_extents[2],
                ON_GAP,
            ),
        };
        let xy = dist_xy(a.position, b.position);
        let xy_thr = half_xy + XY_MARGIN;
        let gap = a.position[2] - a.half_extents[2] - surface;
        let in_xy = xy <= xy_thr;
        let above = gap > -RESTING_SLOP;
        let close = gap <= max_gap;
        (
            in_xy && above && close,
            vec![
                Predicate::new(names[0], in_xy, Some(xy), Some(xy_thr)),
                Predicate::new(names[1], above, Some(gap), Some(-RESTING_SLOP)),
                Predicate::new(names[2], close, Some(gap), Some(max_gap)),
            ],
        )
    }
}

fn missing(names: &[&str]) -> Vec<Predicate> {
    names
        .iter()
        .map(|n| Predicate::new(n, false, None, None))
        .collect()
}

fn dist_xy(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn norm_xy(h: [f64; 3]) -> f64 {
    (h[0] * h[0] + h[1] * h[1]).sqrt()
}

fn norm2(h: [f64; 2]) -> f64 {
    (h[0] * h[0] + h[1] * h[1]).sqrt()
}
