//! The built-in planner: offline and deterministic, it composes a Repair program from the
//! failure abstraction and the last attempt's feedback.
//!
//! Every program follows the task's subgoals with the skill library: perceive again what
//! may have moved (`relocalize_object`, `relocalize_target`, `estimate_target_region`),
//! get the hand clear of the table if the episode left it low, grasp (`move_to_pregrasp`,
//! `retry_grasp`, `stabilize_grasp`), then place (`move_to_preplace`, `place_with_offset`,
//! `release_object`) and `verify_success`. When the object is still in the hand, the grasp
//! is skipped. What changes between attempts follows the feedback:
//!
//! - a missed or slipped grasp: a narrower opening (the object's width plus 1 cm), a
//!   longer settle, the object perceived again once the hand has opened at the pre-grasp
//!   pose, and for round objects (balls, cans, bottles) a grasp from the side, the hand
//!   moving outward from the base (when the object is far enough from it); a slipped
//!   object still in the hand is set down on the table before the hand lets go of it
//!   (where it is, after that way down was blocked), and its new grasp is chosen for where
//!   it will rest; a grip that slipped while carrying carries higher (20 cm above the
//!   placement), still holding an object held since the episode before letting go of it;
//! - an object between the open fingers at the start (a ball wedged there) is not lifted
//!   along: the approach opens the fingers first, and the object is perceived again there
//!   (the hand lifts first again once that approach could not back out of contact);
//! - an unreachable or blocked approach: the other way in (side or top), higher clearances;
//! - a blocked first lift: a lift that also moves the hand along the base's radial
//!   direction, then none;
//! - an unreachable put-on/into placement: let go low from the pre-place pose, without
//!   `place_with_offset`; a blocked retreat after letting go: a short one;
//! - a collision: higher pre-grasp and pre-place clearances and lift; while grasping a
//!   round object, the other way in; while setting an object down beside its target, a
//!   spot farther out;
//! - a misplaced object: the place offset corrected by the offset the deviation reports;
//! - boxes turned on the table: `align_with_object_axis` before the grasp.

use std::fmt::Write;

use nalgebra::Vector2;

use super::abstraction::ObjectAbstraction;
use super::planner::{AttemptFeedback, PlanContext, Planner, PlannerError, PlannerReply};
use crate::exec::feedback::ErrorKind;
use crate::exec::geometry::MAX_OPENING;
use crate::scene::{Scene, Shape};
use crate::sim::checks::PANDA_REACH;
use crate::task::TaskKind;

/// The built-in planner. It remembers the knobs of its last attempt, so each attempt adds
/// what the latest failure taught to what the earlier ones did.
#[derive(Debug, Clone, Default)]
pub struct BuiltinPlanner {
    last: Option<Knobs>,
    /// The 1-based step of the last program's first lift, if it had one.
    lift_step: Option<usize>,
    /// The 1-based steps of the last program's approach and grasp (`move_to_pregrasp`
    /// through `retry_grasp`), if it grasped.
    grasp_steps: Option<(usize, usize)>,
    /// The 1-based step where the last program's placement began, if it placed.
    place_from: Option<usize>,
    /// The 1-based steps of the last program's releases.
    releases: [Option<usize>; 2],
    /// The 1-based step that set a slipped object down before letting go, if there was one.
    set_down_step: Option<usize>,
}

/// The TCP is lifted clear before a new approach when it starts lower than this above the
/// table, metres.
const LOW_TCP: f64 = 0.15;

/// The first lift after a straight one was blocked, metres: it rises this much while it
/// moves [`LIFT_SHIFT`] along the base's radial direction.
const SHORT_LIFT: f64 = 0.06;

/// How far that lift moves the hand horizontally, metres: outward when the policy left the
/// arm folded near the base, inward when it left it stretched.
const LIFT_SHIFT: f64 = 0.08;

/// Nearer the base axis than this, the arm is folded and the lift moves outward, metres.
const FOLDED: f64 = 0.5;

/// How high above its resting place a held object is let go when the placement is out of
/// reach from higher up, metres (before the place offset's height).
const LOW_PLACE: f64 = 0.02;

/// How far the hand backs up after letting go once a full retreat was blocked, metres.
const SHORT_RETREAT: f64 = 0.02;

/// Gap between the footprints of A and B when A is set down near B, metres (the checker
/// allows 5 cm beyond their half diagonals).
const NEAR_GAP: f64 = 0.025;

/// How much farther from B each collision while setting A down moves the spot, metres.
const NEAR_EXTRA: f64 = 0.015;

/// How high above the table A is let go next to B, metres.
const NEAR_DROP: f64 = 0.01;

/// How far A's bottom clears B's top before A is moved beside B, metres.
const NEAR_CLEARANCE: f64 = 0.025;

/// The gap the interpreter leaves under a placed object (`place_pose`), metres.
const PLACE_GAP: f64 = 0.005;

/// How high above the placement a grip that slipped while carrying carries the object
/// next time, metres.
const CARRY_HIGH: f64 = 0.2;

/// A slipped object held with its bottom higher than this above the table is set down
/// before the hand lets go of it, metres.
const SET_DOWN_ABOVE: f64 = 0.03;

/// How high above the table that object is let go, metres: the straight line down stops
/// this far short so the held object stays outside the planning margin of the table.
const SET_DOWN_GAP: f64 = 0.015;

/// B's top and the height A would rest at on (or in) B, from B's pose at the end.
fn support_of(scene: &Scene, state: &[ObjectAbstraction], b: &str) -> (f64, f64) {
    let z = state
        .iter()
        .find(|s| s.id == b)
        .map_or(0.0, |s| s.position[2]);
    match scene.object(b).map(|o| &o.shape) {
        Some(&Shape::Container { size, wall }) => (z + size[2] / 2.0, z - size[2] / 2.0 + wall),
        Some(shape) => {
            let top = z + shape.half_extents()[2];
            (top, top)
        }
        None => (z, z),
    }
}

fn cm(v: f64) -> String {
    let c = (v * 1000.0).round() / 10.0;
    format!("{} cm", if c == 0.0 { 0.0 } else { c })
}

/// The knobs one attempt turns.
#[derive(Debug, Clone, PartialEq)]
struct Knobs {
    width: Option<f64>,
    side: Option<&'static str>,
    pregrasp_clearance: Option<f64>,
    preplace_clearance: Option<f64>,
    lift: Option<f64>,
    settle: Option<f64>,
    offset: [f64; 3],
    /// Lift the hand clear before anything else when it starts low.
    lift_first: bool,
    /// The most that first lift may rise, metres (set after a straight lift was blocked;
    /// that lift then also moves the hand radially, [`LIFT_SHIFT`]).
    lift_cap: Option<f64>,
    /// Extra gap beside the target for a move-near placement, metres (after the hand or
    /// the object hit something setting it down).
    near_extra: f64,
    /// Let go of an object the hand starts with and grasp it afresh (its grip slipped).
    regrasp: bool,
    /// Put on / into: release just above the target, straight from the pre-place pose.
    low_place: bool,
    /// How far the hand backs up after letting go, metres (`None`: the skill's 10 cm).
    retreat: Option<f64>,
    /// Set a slipped object the hand holds down on the table before letting go of it for
    /// a fresh grasp (off only after that way down was blocked).
    set_down: bool,
    /// Perceive A again once the hand has opened at the pre-grasp pose: it may have come
    /// along with the fingers (a ball wedged between them) or rolled since.
    late_recenter: bool,
    /// When A lies between the open fingers at the start, leave the first lift out and let
    /// the approach open them and back out of contact (off once that approach could not
    /// start).
    open_first: bool,
}

fn horizontal_width(shape: &Shape) -> f64 {
    match *shape {
        Shape::Box { size } | Shape::Container { size, .. } => size[0].min(size[1]),
        Shape::Cylinder { radius, .. } | Shape::Sphere { radius } => 2.0 * radius,
    }
}

/// Round objects slide out of a top grasp (a ball held above its equator, a tall bottle by
/// its top): they are taken from the side after a grasp fails.
fn round(shape: &Shape) -> bool {
    matches!(shape, Shape::Sphere { .. } | Shape::Cylinder { .. })
}

/// Objects nearer the base axis than this leave no room for a hand coming from the side,
/// metres.
const SIDE_REACH: f64 = 0.4;

/// A side grasp holds an object at its centre: lower than this above the table, the hand
/// and wrist would reach into the table, metres.
const SIDE_HEIGHT: f64 = 0.055;

/// The side approach that moves the hand outward from the base towards `position` (the
/// arm stretches instead of folding), or `None` when the object is too near the base.
fn radial_side(position: [f64; 3]) -> Option<&'static str> {
    let radial = Vector2::new(position[0], position[1]);
    let r = radial.norm();
    if r < SIDE_REACH {
        return None;
    }
    // The approach words and the directions the hand moves in (exec::belief::Approach).
    [
        ("front", Vector2::new(1.0, 0.0)),
        ("left", Vector2::new(0.0, -1.0)),
        ("right", Vector2::new(0.0, 1.0)),
    ]
    .into_iter()
    .max_by(|a, b| a.1.dot(&radial).total_cmp(&b.1.dot(&radial)))
    .map(|(w, _)| w)
}

/// Where the last program's phases were, as 1-based steps.
#[derive(Debug, Clone, Copy, Default)]
struct Steps {
    /// Its first lift.
    lift: Option<usize>,
    /// Its approach and grasp, first and last.
    grasp: Option<(usize, usize)>,
    /// Its first placement step.
    place_from: Option<usize>,
    /// Its `release_object` steps (letting go of a slipped grip, and of the placed object).
    releases: [Option<usize>; 2],
    /// The step that set a slipped object down before letting go of it.
    set_down: Option<usize>,
}

/// The knobs for this attempt: the last attempt's (or the defaults), changed by what the
/// latest failure taught.
fn knobs(
    last: Option<&Knobs>,
    previous: Option<&AttemptFeedback>,
    steps: Steps,
    shape: &Shape,
    // A's centre, its height counted from the table top.
    position: [f64; 3],
    kind: TaskKind,
) -> Knobs {
    let mut k = match (last, previous) {
        (Some(last), Some(_)) => last.clone(),
        _ => Knobs {
            width: None,
            side: None,
            pregrasp_clearance: None,
            preplace_clearance: None,
            lift: None,
            settle: None,
            offset: [0.0, 0.0, if kind == TaskKind::PutInto { 0.04 } else { 0.0 }],
            lift_first: true,
            lift_cap: None,
            near_extra: 0.0,
            regrasp: false,
            low_place: false,
            retreat: None,
            set_down: true,
            late_recenter: false,
            open_first: true,
        },
    };
    let Some(signal) = previous.and_then(|p| p.error_signal.as_ref()) else {
        return k;
    };
    let deviation = previous.and_then(|p| p.state_deviation.as_ref());
    if steps.lift == Some(signal.step) {
        // The way up was blocked (out of the workspace, a singularity: the policy left the
        // arm folded or stretched). A lift that also unfolds (or folds) the arm still
        // leaves contact, which a planned motion cannot start from; only when that was
        // blocked too start without it.
        match k.lift_cap {
            None => k.lift_cap = Some(SHORT_LIFT),
            Some(_) => k.lift_first = false,
        }
        return k;
    }
    if steps.set_down.is_some() && steps.set_down == Some(signal.step) {
        // Something lies under the held object: let go where it is, as before.
        k.set_down = false;
        return k;
    }
    let side = if round(shape) && position[2] >= SIDE_HEIGHT {
        radial_side(position)
    } else {
        None
    };
    let narrow = (horizontal_width(shape) + 0.01).min(MAX_OPENING);
    match signal.kind {
        ErrorKind::GraspMissed | ErrorKind::GraspSlipped | ErrorKind::ObjectDropped => {
            let carrying = signal.kind != ErrorKind::GraspMissed
                && steps.place_from.is_some_and(|s| signal.step >= s);
            let carried_low = k.preplace_clearance.is_none_or(|c| c < CARRY_HIGH);
            if carrying {
                // The grip gave way while the hand carried the object over: carry it
                // higher, where the planned motion sweeps less close to the table.
                k.preplace_clearance = Some(k.preplace_clearance.unwrap_or(0.0).max(CARRY_HIGH));
                if steps.grasp.is_none() && carried_low {
                    // Held since the episode: carried high, it may well stay in the hand,
                    // and letting go and grasping anew is left for when it does not.
                    return k;
                }
            }
            k.regrasp = true;
            k.late_recenter = true;
            k.width = Some(narrow);
            k.settle = Some(1.0);
            if side.is_some() {
                k.side = side;
            }
        }
        ErrorKind::IkUnreachable | ErrorKind::NoPath | ErrorKind::Collision
            if steps.releases.contains(&Some(signal.step)) =>
        {
            // Backing up after letting go left the workspace (the hand let go high or far
            // out) or touched something: back up less.
            k.retreat = Some(SHORT_RETREAT);
        }
        ErrorKind::IkUnreachable | ErrorKind::NoPath
            if matches!(kind, TaskKind::PutOn | TaskKind::PutInto)
                && steps.place_from.is_some_and(|s| signal.step >= s) =>
        {
            // The way to the placement was out of reach (a tall object held high over a far
            // target): come in low and let go there, without the higher pose
            // `place_with_offset` passes through.
            k.low_place = true;
        }
        ErrorKind::IkUnreachable | ErrorKind::NoPath => {
            // Another way in: from the side if the last one came from the top, else the top.
            k.side = match k.side {
                Some(_) => None,
                None => side,
            };
            k.pregrasp_clearance = Some(0.12);
            k.preplace_clearance = Some(0.15);
        }
        ErrorKind::Collision
            if kind == TaskKind::MoveTo && steps.place_from.is_some_and(|s| signal.step >= s) =>
        {
            // Setting A down beside B, the hand or A touched B or a neighbour: farther out
            // (the checker allows 5 cm beyond the half diagonals; the spot keeps 2.5 cm).
            k.near_extra = (k.near_extra + NEAR_EXTRA).min(2.0 * NEAR_EXTRA);
        }
        ErrorKind::Collision => {
            // The hand touched the object itself or a neighbour on its way to the grasp
            // (a tall bottle's rim, the palm against a can): round objects can be taken
            // the other way in, as after a blocked approach.
            let grasping = steps
                .grasp
                .is_some_and(|(a, b)| (a..=b).contains(&signal.step));
            if steps.grasp.is_some_and(|(a, _)| a == signal.step) {
                // The approach could not back out of contact by itself: lift first.
                k.open_first = false;
            }
            if grasping && side.is_some() {
                k.side = match k.side {
                    Some(_) => None,
                    None => side,
                };
            }
            k.pregrasp_clearance = Some(0.12);
            k.preplace_clearance = Some(0.15);
            k.lift = Some(0.15);
            if kind == TaskKind::PutInto {
                k.offset[2] += 0.02;
            }
        }
        ErrorKind::PlacementMisaligned | ErrorKind::TaskNotMet | ErrorKind::InvalidState => {
            if let Some(d) = deviation.and_then(|d| d.target_offset) {
                // Where the object ended minus where it should be: shift the placement back.
                k.offset[0] = (k.offset[0] - d[0]).clamp(-0.1, 0.1);
                k.offset[1] = (k.offset[1] - d[1]).clamp(-0.1, 0.1);
            }
            k.settle = Some(1.0);
            if kind == TaskKind::PickUp {
                k.lift = Some(0.15);
            }
        }
    }
    k
}

/// Where to set A down next to B: the direction (of eight around B) whose spot is farthest
/// from every other object, on the table and in reach.
fn near_spot(
    scene: &Scene,
    state: &[ObjectAbstraction],
    a: &str,
    b: &str,
    extra: f64,
) -> Option<Vector2<f64>> {
    let half_diag = |id: &str| {
        scene.object(id).map(|o| {
            let h = o.shape.half_extents();
            Vector2::new(h[0], h[1]).norm()
        })
    };
    // How far an object reaches from its centre along horizontal direction `d` (its
    // footprint turned by its yaw), which keeps "near" as near as the footprints allow.
    let reach = |id: &str, d: Vector2<f64>| {
        let o = scene.object(id)?;
        let yaw = state.iter().find(|s| s.id == id)?.yaw_deg.to_radians();
        let h = o.shape.half_extents();
        let (c, s) = (yaw.cos(), yaw.sin());
        let along_x = (d.x * c + d.y * s).abs();
        let along_y = (-d.x * s + d.y * c).abs();
        Some(match o.shape {
            Shape::Cylinder { radius, .. } | Shape::Sphere { radius } => radius,
            _ => h[0] * along_x + h[1] * along_y,
        })
    };
    let bpos = state.iter().find(|s| s.id == b)?.position;
    let centre = Vector2::new(bpos[0], bpos[1]);
    let table = &scene.table;
    let mut best: Option<(f64, Vector2<f64>)> = None;
    for k in 0..8 {
        let angle = std::f64::consts::PI * (1.0 + k as f64 / 4.0);
        let d = Vector2::new(angle.cos(), angle.sin());
        let distance = reach(a, d)? + reach(b, d)? + NEAR_GAP + extra;
        let spot = centre + d * distance;
        let on_table = (spot.x - table.center[0]).abs() < table.size[0] / 2.0 - 0.05
            && (spot.y - table.center[1]).abs() < table.size[1] / 2.0 - 0.05;
        if !on_table || spot.norm() > PANDA_REACH - 0.1 || spot.norm() < 0.25 {
            continue;
        }
        let clearance = state
            .iter()
            .filter(|s| s.id != a && s.id != b)
            .map(|s| {
                (Vector2::new(s.position[0], s.position[1]) - spot).norm()
                    - half_diag(&s.id).unwrap_or(0.0)
            })
            .fold(f64::INFINITY, f64::min);
        if best.is_none_or(|(c, _)| clearance > c + 1e-9) {
            best = Some((clearance, spot));
        }
    }
    best.map(|(_, s)| s - centre)
}

/// Whether a program line is a step (not the task line, a comment or blank).
fn is_step(line: &str) -> bool {
    let l = line.trim();
    !l.is_empty() && !l.starts_with('#') && !l.starts_with("task ")
}

impl BuiltinPlanner {
    /// Write a `release_object` step and remember where it is.
    fn release(&mut self, p: &mut String, k: &Knobs) {
        let step = p.lines().filter(|l| is_step(l)).count() + 1;
        if let Some(slot) = self.releases.iter_mut().find(|s| s.is_none()) {
            *slot = Some(step);
        }
        let _ = match k.retreat {
            Some(r) => writeln!(p, "release_object(retreat: {})", cm(r)),
            None => writeln!(p, "release_object()"),
        };
    }

    /// The program for this attempt.
    pub fn compose(&mut self, context: &PlanContext<'_>) -> Result<String, PlannerError> {
        let task = context.task;
        let a = task.object.as_str();
        let object = context
            .scene
            .object(a)
            .ok_or_else(|| PlannerError::GaveUp(format!("the scene has no object `{a}`")))?;
        let state = &context.abstraction.state;
        let a_state = state
            .iter()
            .find(|s| s.id == a)
            .ok_or_else(|| PlannerError::GaveUp(format!("`{a}` is not in the abstraction")))?;
        // Its centre's height above the table where it will be grasped: an object in the
        // hand is grasped anew only once it was let go and rests on the table.
        let mut grasp_height = a_state.position[2] - context.scene.table.top_z;
        if context.holding == Some(a) {
            grasp_height = grasp_height.min(object.shape.half_extents()[2]);
        }
        let k = knobs(
            self.last.as_ref(),
            context.previous,
            Steps {
                lift: self.lift_step,
                grasp: self.grasp_steps,
                place_from: self.place_from,
                releases: self.releases,
                set_down: self.set_down_step,
            },
            &object.shape,
            [a_state.position[0], a_state.position[1], grasp_height],
            task.kind,
        );
        self.last = Some(k.clone());
        let mut p = String::new();
        let _ = writeln!(
            p,
            "# Built-in repair, attempt {}: {}",
            context.attempt,
            context
                .abstraction
                .causal_relations
                .first()
                .map_or("the task was not met", |c| c.text.as_str())
        );
        let _ = match &task.target {
            Some(b) => writeln!(p, "task {}({a}, {b})", task.kind.as_str()),
            None => writeln!(p, "task {}({a})", task.kind.as_str()),
        };
        let _ = writeln!(p);
        let _ = writeln!(p, "relocalize_object({a})");
        if let Some(b) = &task.target {
            if task.kind == TaskKind::PutInto || task.kind == TaskKind::PutOn {
                let _ = writeln!(p, "estimate_target_region({b})");
            } else {
                let _ = writeln!(p, "relocalize_target({b})");
            }
        }
        let mut holding = context.holding == Some(a);
        // A in the open hand's fingers (a ball wedged between them) would come along with a
        // lift: `move_to_pregrasp` opens the fingers first and backs out of contact itself.
        let touched = !holding && a_state.in_contact_with.iter().any(|c| c == "gripper");
        let tcp_height = context.abstraction.facts.final_tcp[2] - context.scene.table.top_z;
        self.lift_step = None;
        self.grasp_steps = None;
        self.place_from = None;
        self.releases = [None; 2];
        self.set_down_step = None;
        if holding && k.regrasp {
            // The grip the episode left slipped: let go (the hand backs up) and grasp anew.
            // Let go from high up and the object falls, rolls or tips: set it down first.
            let bottom =
                a_state.position[2] - context.scene.table.top_z - object.shape.half_extents()[2];
            if k.set_down && bottom > SET_DOWN_ABOVE {
                self.set_down_step = Some(p.lines().filter(|l| is_step(l)).count() + 1);
                let _ = writeln!(
                    p,
                    "adjust_end_effector_pose(dz: -{})",
                    cm((bottom - SET_DOWN_GAP).min(0.2))
                );
            }
            self.release(&mut p, &k);
            holding = false;
        } else if tcp_height < LOW_TCP && k.lift_first && !(touched && k.open_first) {
            // Clear of the table (and of what the hand may press on) first: a straight line
            // up starts from contact, where a planned motion would refuse to start.
            let lift = (LOW_TCP - tcp_height + 0.05)
                .min(0.2)
                .min(k.lift_cap.unwrap_or(f64::INFINITY));
            self.lift_step = Some(p.lines().filter(|l| is_step(l)).count() + 1);
            let tcp = context.abstraction.facts.final_tcp;
            let radial = Vector2::new(tcp[0], tcp[1]);
            match radial.try_normalize(1e-6) {
                Some(u) if k.lift_cap.is_some() => {
                    let shift = u * if radial.norm() < FOLDED {
                        LIFT_SHIFT
                    } else {
                        -LIFT_SHIFT
                    };
                    let _ = writeln!(
                        p,
                        "adjust_end_effector_pose(dx: {}, dy: {}, dz: {})",
                        cm(shift.x),
                        cm(shift.y),
                        cm(lift)
                    );
                }
                _ => {
                    let _ = writeln!(p, "adjust_end_effector_pose(dz: {})", cm(lift));
                }
            }
        }
        if !holding {
            let _ = writeln!(p, "recenter_grasp_point({a})");
            if let Some(side) = k.side {
                let _ = writeln!(p, "change_approach_direction({a}, {side})");
            }
            if let Some(w) = k.width {
                let _ = writeln!(p, "change_gripper_width({})", cm(w));
            }
            let first = p.lines().filter(|l| is_step(l)).count() + 1;
            match k.pregrasp_clearance {
                Some(c) => writeln!(p, "move_to_pregrasp({a}, clearance: {})", cm(c)),
                None => writeln!(p, "move_to_pregrasp({a})"),
            }
            .ok();
            if k.late_recenter || touched {
                let _ = writeln!(p, "recenter_grasp_point({a})");
            }
            let turned = matches!(object.shape, Shape::Box { .. })
                && (a_state.yaw_deg.rem_euclid(90.0)).min(90.0 - a_state.yaw_deg.rem_euclid(90.0))
                    > 10.0;
            if turned && k.side.is_none() {
                let _ = writeln!(p, "align_with_object_axis({a})");
            }
            match k.lift {
                Some(l) => writeln!(p, "retry_grasp({a}, lift: {})", cm(l)),
                None => writeln!(p, "retry_grasp({a})"),
            }
            .ok();
            self.grasp_steps = Some((first, p.lines().filter(|l| is_step(l)).count()));
        } else if task.kind == TaskKind::PickUp {
            let _ = writeln!(
                p,
                "adjust_end_effector_pose(dz: {})",
                cm(k.lift.unwrap_or(0.1))
            );
        }
        match k.settle {
            Some(s) => writeln!(p, "stabilize_grasp({a}, settle: {s} s)"),
            None => writeln!(p, "stabilize_grasp({a})"),
        }
        .ok();
        if task.target.is_some() && task.kind != TaskKind::PickUp {
            self.place_from = Some(p.lines().filter(|l| is_step(l)).count() + 1);
        }
        match (task.kind, &task.target) {
            (TaskKind::PickUp, _) | (_, None) => {
                let _ = writeln!(p, "verify_success({a}, kind: pick_up)");
            }
            (TaskKind::MoveTo, Some(b)) => {
                let shift =
                    near_spot(context.scene, state, a, b, k.near_extra).ok_or_else(|| {
                        PlannerError::GaveUp(format!("no free spot next to `{b}` on the table"))
                    })?;
                // Lift A clear of B's top, then beside B lower it to just above the table.
                // The pre-place height counts from where A would rest on or in B.
                let (top, support) = support_of(context.scene, state, b);
                let table = context.scene.table.top_z;
                let clearance = k
                    .preplace_clearance
                    .unwrap_or(top - support + NEAR_CLEARANCE)
                    .clamp(0.02, 0.3);
                let _ = writeln!(p, "move_to_preplace({b}, clearance: {})", cm(clearance));
                // In steps of at most 20 cm, the skill's range.
                let shift = shift + Vector2::new(k.offset[0], k.offset[1]);
                let pieces = (shift.abs().max() / 0.2).ceil().max(1.0);
                for _ in 0..pieces as usize {
                    let _ = writeln!(
                        p,
                        "adjust_end_effector_pose(dx: {}, dy: {})",
                        cm(shift.x / pieces),
                        cm(shift.y / pieces)
                    );
                }
                // In steps of at most 20 cm too: a pre-place pose high above a tall B may be
                // farther above the table than one step reaches.
                let down = (clearance + support - table + PLACE_GAP - NEAR_DROP).max(0.0);
                let pieces = (down / 0.2).ceil().max(1.0);
                for _ in 0..pieces as usize {
                    let _ = writeln!(p, "adjust_end_effector_pose(dz: -{})", cm(down / pieces));
                }
                self.release(&mut p, &k);
                let _ = writeln!(p, "verify_success({a}, {b}, move_to)");
            }
            (kind, Some(b)) if k.low_place => {
                let _ = writeln!(
                    p,
                    "move_to_preplace({b}, clearance: {})",
                    cm(LOW_PLACE + k.offset[2].max(0.0))
                );
                self.release(&mut p, &k);
                let _ = writeln!(p, "verify_success({a}, {b}, {})", kind.as_str());
            }
            (kind, Some(b)) => {
                match k.preplace_clearance {
                    Some(c) => writeln!(p, "move_to_preplace({b}, clearance: {})", cm(c)),
                    None => writeln!(p, "move_to_preplace({b})"),
                }
                .ok();
                let [dx, dy, dz] = k.offset;
                let mut args = Vec::new();
                for (name, v) in [("dx", dx), ("dy", dy), ("dz", dz)] {
                    if v.abs() >= 5e-4 {
                        args.push(format!("{name}: {}", cm(v)));
                    }
                }
                if args.is_empty() {
                    let _ = writeln!(p, "place_with_offset({b})");
                } else {
                    let _ = writeln!(p, "place_with_offset({b}, {})", args.join(", "));
                }
                self.release(&mut p, &k);
                let _ = writeln!(p, "verify_success({a}, {b}, {})", kind.as_str());
            }
        }
        Ok(p)
    }
}

impl Planner for BuiltinPlanner {
    fn name(&self) -> String {
        "builtin".to_string()
    }

    fn plan(&mut self, context: &PlanContext<'_>) -> Result<PlannerReply, PlannerError> {
        if context.previous.is_none() {
            self.last = None;
        }
        self.compose(context).map(PlannerReply::offline)
    }

    fn fix(
        &mut self,
        _context: &PlanContext<'_>,
        diagnostics: &str,
    ) -> Result<PlannerReply, PlannerError> {
        // Its programs are built from the live registry's skills; one that does not check
        // means the registry was overridden in a way it cannot follow.
        Err(PlannerError::GaveUp(format!(
            "its program does not check against these skills:\n{diagnostics}"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exec::feedback::ErrorSignal;

    fn failed(kind: ErrorKind, step: usize) -> AttemptFeedback {
        AttemptFeedback {
            program: String::new(),
            diagnostics: None,
            error_signal: Some(ErrorSignal {
                kind,
                step,
                message: String::new(),
            }),
            state_deviation: None,
        }
    }

    fn lift_at(step: usize) -> Steps {
        Steps {
            lift: Some(step),
            ..Steps::default()
        }
    }

    const CAN: Shape = Shape::Cylinder {
        radius: 0.033,
        height: 0.12,
    };

    #[test]
    fn a_blocked_lift_is_shortened_then_dropped() {
        let first = knobs(
            None,
            None,
            Steps::default(),
            &CAN,
            [0.5, 0.0, 0.06],
            TaskKind::PickUp,
        );
        assert!(first.lift_first && first.lift_cap.is_none());
        let blocked = failed(ErrorKind::IkUnreachable, 3);
        let second = knobs(
            Some(&first),
            Some(&blocked),
            lift_at(3),
            &CAN,
            [0.5, 0.0, 0.06],
            TaskKind::PickUp,
        );
        assert!(second.lift_first);
        assert_eq!(second.lift_cap, Some(SHORT_LIFT));
        let third = knobs(
            Some(&second),
            Some(&blocked),
            lift_at(3),
            &CAN,
            [0.5, 0.0, 0.06],
            TaskKind::PickUp,
        );
        assert!(!third.lift_first);
    }

    #[test]
    fn a_collision_while_grasping_a_round_object_turns_the_approach() {
        let first = knobs(
            None,
            None,
            Steps::default(),
            &CAN,
            [0.5, 0.0, 0.06],
            TaskKind::PickUp,
        );
        let hit = failed(ErrorKind::Collision, 6);
        let args = |last: &Knobs, grasp: Option<(usize, usize)>, shape: &Shape| {
            knobs(
                Some(last),
                Some(&hit),
                Steps {
                    grasp,
                    ..Steps::default()
                },
                shape,
                [0.5, 0.0, 0.06],
                TaskKind::PickUp,
            )
        };
        // Hit during the grasp: from the side (outward from the base), then back to the top.
        let second = args(&first, Some((5, 6)), &CAN);
        assert_eq!(second.side, Some("front"));
        assert_eq!(args(&second, Some((5, 6)), &CAN).side, None);
        // Hit elsewhere (carrying it), or a box: the approach stays.
        assert_eq!(args(&first, Some((3, 4)), &CAN).side, None);
        let cube = Shape::Box {
            size: [0.05, 0.05, 0.05],
        };
        assert_eq!(args(&first, Some((5, 6)), &cube).side, None);
        // Higher clearances either way.
        assert_eq!(
            args(&first, Some((3, 4)), &CAN).pregrasp_clearance,
            Some(0.12)
        );
    }

    #[test]
    fn an_unreachable_placement_is_made_low_and_leaves_the_grasp_alone() {
        let bottle = Shape::Cylinder {
            radius: 0.03,
            height: 0.21,
        };
        let at = [0.6, 0.2, 0.105];
        let first = knobs(None, None, Steps::default(), &bottle, at, TaskKind::PutInto);
        let steps = Steps {
            grasp: Some((4, 5)),
            place_from: Some(7),
            ..Steps::default()
        };
        let placing = failed(ErrorKind::IkUnreachable, 8);
        let second = knobs(
            Some(&first),
            Some(&placing),
            steps,
            &bottle,
            at,
            TaskKind::PutInto,
        );
        assert!(second.low_place);
        assert_eq!((second.side, second.pregrasp_clearance), (None, None));
        // Unreachable on the way to the grasp: another way in, not a low placement.
        let grasping = failed(ErrorKind::IkUnreachable, 5);
        let other = knobs(
            Some(&first),
            Some(&grasping),
            steps,
            &bottle,
            at,
            TaskKind::PutInto,
        );
        assert!(!other.low_place);
        assert_eq!(other.side, Some("front"));
        // Beside the target (move near) there is no `place_with_offset` to leave out.
        let near = knobs(
            Some(&first),
            Some(&placing),
            steps,
            &bottle,
            at,
            TaskKind::MoveTo,
        );
        assert!(!near.low_place);
        assert_eq!(near.preplace_clearance, Some(0.15));
    }

    #[test]
    fn a_collision_setting_an_object_down_beside_the_target_moves_the_spot_out() {
        let cube = Shape::Box {
            size: [0.05, 0.05, 0.05],
        };
        let at = [0.5, 0.0, 0.025];
        let steps = Steps {
            grasp: Some((4, 5)),
            place_from: Some(7),
            ..Steps::default()
        };
        let first = knobs(None, None, Steps::default(), &cube, at, TaskKind::MoveTo);
        assert_eq!(first.near_extra, 0.0);
        let hit = failed(ErrorKind::Collision, 10);
        let second = knobs(Some(&first), Some(&hit), steps, &cube, at, TaskKind::MoveTo);
        assert_eq!(second.near_extra, NEAR_EXTRA);
        let third = knobs(
            Some(&second),
            Some(&hit),
            steps,
            &cube,
            at,
            TaskKind::MoveTo,
        );
        let fourth = knobs(Some(&third), Some(&hit), steps, &cube, at, TaskKind::MoveTo);
        // At most 3 cm farther: still within what the checker calls near.
        assert_eq!(fourth.near_extra, 2.0 * NEAR_EXTRA);
        // A collision on the way to the grasp keeps the spot.
        let grasping = failed(ErrorKind::Collision, 5);
        let other = knobs(
            Some(&first),
            Some(&grasping),
            steps,
            &cube,
            at,
            TaskKind::MoveTo,
        );
        assert_eq!(other.near_extra, 0.0);
    }

    #[test]
    fn a_blocked_retreat_after_letting_go_is_made_short() {
        let at = [0.6, 0.2, 0.06];
        let first = knobs(None, None, Steps::default(), &CAN, at, TaskKind::PutInto);
        assert_eq!(first.retreat, None);
        let steps = Steps {
            grasp: Some((5, 6)),
            place_from: Some(8),
            releases: [Some(3), Some(10)],
            ..Steps::default()
        };
        for step in [3, 10] {
            let blocked = failed(ErrorKind::IkUnreachable, step);
            let next = knobs(
                Some(&first),
                Some(&blocked),
                steps,
                &CAN,
                at,
                TaskKind::PutInto,
            );
            assert_eq!(next.retreat, Some(SHORT_RETREAT));
            // Not taken for an unreachable placement.
            assert!(!next.low_place);
        }
        let placing = failed(ErrorKind::IkUnreachable, 9);
        let next = knobs(
            Some(&first),
            Some(&placing),
            steps,
            &CAN,
            at,
            TaskKind::PutInto,
        );
        assert_eq!((next.retreat, next.low_place), (None, true));
    }

    #[test]
    fn a_blocked_set_down_lets_go_where_the_object_is() {
        let at = [0.4, -0.3, 0.18];
        let first = knobs(None, None, Steps::default(), &CAN, at, TaskKind::MoveTo);
        assert!(first.set_down && !first.late_recenter);
        let slipped = failed(ErrorKind::GraspSlipped, 4);
        let second = knobs(
            Some(&first),
            Some(&slipped),
            Steps::default(),
            &CAN,
            at,
            TaskKind::MoveTo,
        );
        assert!(second.regrasp && second.set_down);
        // A missed or slipped grasp also looks at the object again at the pre-grasp pose.
        assert!(second.late_recenter);
        let steps = Steps {
            set_down: Some(3),
            releases: [Some(4), Some(12)],
            ..Steps::default()
        };
        let blocked = failed(ErrorKind::Collision, 3);
        let third = knobs(
            Some(&second),
            Some(&blocked),
            steps,
            &CAN,
            at,
            TaskKind::MoveTo,
        );
        assert!(!third.set_down);
        // Nothing else changes: the collision was the way down, not the approach.
        assert_eq!(
            Knobs {
                set_down: true,
                ..third
            },
            second
        );
    }

    fn object(id: &str, shape: serde_json::Value, at: [f64; 3]) -> crate::scene::SceneObject {
        serde_json::from_value(serde_json::json!({
            "id": id, "kind": id, "shape": shape, "pose": {"position": at}
        }))
        .unwrap()
    }

    fn state(id: &str, at: [f64; 3], held: bool, touching: &[&str]) -> serde_json::Value {
        serde_json::json!({
            "id": id, "label": id, "position": at, "yaw_deg": 0.0, "upright": true,
            "held": held, "supported_by": null, "in_contact_with": touching,
            "on_table": true, "reachable": true
        })
    }

    /// The built-in planner's programs for `a` ending as `a_state`, with `tcp` where the
    /// episode left the hand and a bowl as the target: the first, and the second after the
    /// first's grip slipped at the step `slip_at` finds in it.
    fn programs(
        a: crate::scene::SceneObject,
        a_state: serde_json::Value,
        tcp: [f64; 3],
        kind: TaskKind,
        slip_at: impl Fn(&[&str]) -> usize,
    ) -> (String, String) {
        let bowl = object(
            "bowl",
            serde_json::json!({"container": {"size": [0.16, 0.16, 0.06], "wall": 0.008}}),
            [0.6, -0.2, 0.03],
        );
        let task = crate::scene::TaskSpec {
            kind,
            object: a.id.clone(),
            target: Some("bowl".to_string()),
            instruction: String::new(),
        };
        let holding = a_state["held"].as_bool() == Some(true);
        let abstraction: super::super::abstraction::Abstraction =
            serde_json::from_value(serde_json::json!({
                "format": super::super::abstraction::ABSTRACTION_FORMAT,
                "task": task, "success": false, "failure": "grasp-slipped",
                "causal_relations": [], "state_changes": [], "subgoals": [],
                "state": [a_state, state("bowl", [0.6, -0.2, 0.03], false, &["table"])],
                "recoverability": {"recoverable": true, "reason": null},
                "facts": {
                    "closest_approach": 0.0, "closes": [], "touched": true, "held": holding,
                    "max_lift": 0.0, "lost_at": null, "released_at": null,
                    "offset_to_target": null, "target_moved": null, "arm_contact_at": null,
                    "final_tcp": tcp
                }
            }))
            .unwrap();
        let id = a.id.clone();
        let scene = Scene::with_objects(vec![a, bowl]);
        let registry = crate::skills::Registry::builtin();
        let mut planner = BuiltinPlanner::default();
        let context = |previous| PlanContext {
            scene: &scene,
            task: &task,
            registry: &registry,
            abstraction: &abstraction,
            holding: holding.then_some(id.as_str()),
            image_png: None,
            attempt: 1,
            previous,
        };
        let first = planner.compose(&context(None)).unwrap();
        let slipped = failed(ErrorKind::GraspSlipped, slip_at(&steps_of(&first)));
        let second = planner.compose(&context(Some(&slipped))).unwrap();
        (first, second)
    }

    /// The 1-based step of the first line starting with `prefix`.
    fn step_of(steps: &[&str], prefix: &str) -> usize {
        steps.iter().position(|l| l.starts_with(prefix)).unwrap() + 1
    }

    /// The second program for a held `a` whose grip slipped as the first re-squeezed it.
    fn after_a_slip(
        a: crate::scene::SceneObject,
        a_state: serde_json::Value,
        tcp: [f64; 3],
    ) -> String {
        programs(a, a_state, tcp, TaskKind::PutInto, |s| {
            step_of(s, "stabilize_grasp")
        })
        .1
    }

    /// The first program for `a` ending as `a_state`.
    fn first_program(
        a: crate::scene::SceneObject,
        a_state: serde_json::Value,
        tcp: [f64; 3],
    ) -> String {
        programs(a, a_state, tcp, TaskKind::PutInto, |_| 1).0
    }

    fn steps_of(program: &str) -> Vec<&str> {
        program.lines().filter(|l| is_step(l)).collect()
    }

    #[test]
    fn a_slipped_object_held_high_is_set_down_before_the_hand_lets_go() {
        let can = serde_json::json!({"cylinder": {"radius": 0.033, "height": 0.122}});
        let high = [0.4, -0.3, 0.18];
        let program = after_a_slip(
            object("can", can.clone(), [0.4, -0.3, 0.061]),
            state("can", high, true, &["gripper"]),
            [0.4, -0.3, 0.23],
        );
        let steps = steps_of(&program);
        // Its bottom is 11.9 cm up: down to 1.5 cm above the table, then let go.
        let down = steps
            .iter()
            .position(|l| *l == "adjust_end_effector_pose(dz: -10.4 cm)")
            .unwrap();
        assert_eq!(steps[down + 1], "release_object()");
        // Held just above the table, it is let go where it is.
        let low = after_a_slip(
            object("can", can, [0.4, -0.3, 0.061]),
            state("can", [0.4, -0.3, 0.08], true, &["gripper"]),
            [0.4, -0.3, 0.13],
        );
        let steps = steps_of(&low);
        let release = steps.iter().position(|l| *l == "release_object()").unwrap();
        assert!(!steps[release - 1].starts_with("adjust_end_effector_pose"));
    }

    #[test]
    fn a_ball_between_the_open_fingers_is_not_lifted_along_and_is_looked_at_again() {
        let ball = || {
            object(
                "sphere",
                serde_json::json!({"sphere": {"radius": 0.03}}),
                [0.55, 0.25, 0.03],
            )
        };
        let wedged = first_program(
            ball(),
            state("sphere", [0.55, 0.25, 0.023], false, &["gripper", "table"]),
            [0.55, 0.25, 0.028],
        );
        let steps = steps_of(&wedged);
        assert!(
            !steps
                .iter()
                .any(|l| l.starts_with("adjust_end_effector_pose"))
        );
        let pregrasp = steps
            .iter()
            .position(|l| l.starts_with("move_to_pregrasp"))
            .unwrap();
        assert_eq!(steps[pregrasp + 1], "recenter_grasp_point(sphere)");
        // Lying free with the hand low, the hand is lifted first and the grasp aims where
        // the ball was seen before the approach.
        let free = first_program(
            ball(),
            state("sphere", [0.55, 0.25, 0.03], false, &["table"]),
            [0.55, 0.25, 0.028],
        );
        let steps = steps_of(&free);
        assert!(steps[2].starts_with("adjust_end_effector_pose(dz:"));
        let pregrasp = steps
            .iter()
            .position(|l| l.starts_with("move_to_pregrasp"))
            .unwrap();
        assert!(steps[pregrasp + 1].starts_with("retry_grasp"));
    }

    #[test]
    fn a_grip_that_slips_while_carrying_carries_higher_and_a_held_one_first_stays_in_hand() {
        let at = [0.5, 0.1, 0.06];
        let first = knobs(None, None, Steps::default(), &CAN, at, TaskKind::PutOn);
        let carrying = failed(ErrorKind::GraspSlipped, 5);
        // Held since the episode (the program grasped nothing): carried high, still held.
        let held = Steps {
            place_from: Some(4),
            ..Steps::default()
        };
        let second = knobs(
            Some(&first),
            Some(&carrying),
            held,
            &CAN,
            at,
            TaskKind::PutOn,
        );
        assert_eq!(second.preplace_clearance, Some(CARRY_HIGH));
        assert!(!second.regrasp && !second.late_recenter);
        // Slipping again up there: let go and grasp anew, still carried high.
        let third = knobs(
            Some(&second),
            Some(&carrying),
            held,
            &CAN,
            at,
            TaskKind::PutOn,
        );
        assert!(third.regrasp && third.late_recenter);
        assert_eq!(third.preplace_clearance, Some(CARRY_HIGH));
        // Grasped by the program: the grasp is made anew at once, and carried high.
        let grasped = Steps {
            grasp: Some((3, 4)),
            place_from: Some(6),
            ..Steps::default()
        };
        let carrying = failed(ErrorKind::GraspSlipped, 6);
        let next = knobs(
            Some(&first),
            Some(&carrying),
            grasped,
            &CAN,
            at,
            TaskKind::PutOn,
        );
        assert!(next.regrasp);
        assert_eq!(next.preplace_clearance, Some(CARRY_HIGH));
        // Slipping in the lift, before the carry: the carry keeps its height.
        let lifting = failed(ErrorKind::GraspSlipped, 4);
        let next = knobs(
            Some(&first),
            Some(&lifting),
            grasped,
            &CAN,
            at,
            TaskKind::PutOn,
        );
        assert!(next.regrasp);
        assert_eq!(next.preplace_clearance, None);
    }

    #[test]
    fn an_approach_that_cannot_start_in_contact_lifts_first_next_time() {
        let ball = Shape::Sphere { radius: 0.03 };
        let at = [0.3, 0.2, 0.03];
        let first = knobs(None, None, Steps::default(), &ball, at, TaskKind::MoveTo);
        assert!(first.open_first);
        let steps = Steps {
            grasp: Some((4, 6)),
            ..Steps::default()
        };
        let stuck = failed(ErrorKind::Collision, 4);
        let second = knobs(
            Some(&first),
            Some(&stuck),
            steps,
            &ball,
            at,
            TaskKind::MoveTo,
        );
        assert!(!second.open_first);
        // A collision later in the grasp leaves it.
        let later = failed(ErrorKind::Collision, 6);
        let other = knobs(
            Some(&first),
            Some(&later),
            steps,
            &ball,
            at,
            TaskKind::MoveTo,
        );
        assert!(other.open_first);
    }

    #[test]
    fn a_held_ball_is_grasped_anew_from_where_it_will_rest() {
        let ball = object(
            "sphere",
            serde_json::json!({"sphere": {"radius": 0.03}}),
            [0.5, 0.0, 0.03],
        );
        // Held 10 cm up, far enough out for a side grasp at that height; let go, it rests
        // with its centre 3 cm up, too low for one: the grasp comes from the top.
        let program = after_a_slip(
            ball,
            state("sphere", [0.5, 0.0, 0.13], true, &["gripper"]),
            [0.5, 0.0, 0.15],
        );
        assert!(program.contains("retry_grasp(sphere)"));
        assert!(!program.contains("change_approach_direction"));
    }

    #[test]
    fn a_high_carry_beside_the_target_comes_down_in_steps_the_skill_reaches() {
        let cube = object(
            "cube",
            serde_json::json!({"box": {"size": [0.05, 0.05, 0.05]}}),
            [0.45, 0.1, 0.025],
        );
        let (first, second) = programs(
            cube,
            state("cube", [0.45, 0.1, 0.025], false, &["table"]),
            [0.45, 0.1, 0.2],
            TaskKind::MoveTo,
            |s| step_of(s, "move_to_preplace"),
        );
        let downs = |p: &str| -> Vec<f64> {
            steps_of(p)
                .iter()
                .filter_map(|l| l.strip_prefix("adjust_end_effector_pose(dz: -"))
                .filter_map(|v| v.strip_suffix(" cm)")?.parse().ok())
                .collect()
        };
        assert_eq!(downs(&first).len(), 1);
        assert!(second.contains("move_to_preplace(bowl, clearance: 20 cm)"));
        // 20 cm above where the cube would rest in the bowl, down to 1 cm above the table.
        let second = downs(&second);
        assert_eq!(second.len(), 2);
        assert!(second.iter().all(|d| *d <= 20.0));
        assert!((second.iter().sum::<f64>() - 20.3).abs() < 0.15);
    }
}
