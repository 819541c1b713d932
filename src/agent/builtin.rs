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
//!   longer settle, and for round objects (balls, cans, bottles) a grasp from the side, the
//!   hand moving outward from the base (when the object is far enough from it);
//! - an unreachable or blocked approach: the other way in (side or top), higher clearances;
//! - a collision: higher pre-grasp and pre-place clearances and lift;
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
}

/// The TCP is lifted clear before a new approach when it starts lower than this above the
/// table, metres.
const LOW_TCP: f64 = 0.15;

/// Gap between the footprints of A and B when A is set down near B, metres (the checker
/// allows 5 cm beyond their half diagonals).
const NEAR_GAP: f64 = 0.025;

/// How high above the table A is let go next to B, metres.
const NEAR_DROP: f64 = 0.01;

/// How far A's bottom clears B's top before A is moved beside B, metres.
const NEAR_CLEARANCE: f64 = 0.025;

/// The gap the interpreter leaves under a placed object (`place_pose`), metres.
const PLACE_GAP: f64 = 0.005;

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
    /// Let go of an object the hand starts with and grasp it afresh (its grip slipped).
    regrasp: bool,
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

/// The knobs for this attempt: the last attempt's (or the defaults), changed by what the
/// latest failure taught.
fn knobs(
    last: Option<&Knobs>,
    previous: Option<&AttemptFeedback>,
    lift_step: Option<usize>,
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
            regrasp: false,
        },
    };
    let Some(signal) = previous.and_then(|p| p.error_signal.as_ref()) else {
        return k;
    };
    let deviation = previous.and_then(|p| p.state_deviation.as_ref());
    if lift_step == Some(signal.step) {
        // The way up was blocked (out of the workspace, a singularity): start without it.
        k.lift_first = false;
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
            k.regrasp = true;
            k.width = Some(narrow);
            k.settle = Some(1.0);
            if side.is_some() {
                k.side = side;
            }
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
        ErrorKind::Collision => {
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
fn near_spot(scene: &Scene, state: &[ObjectAbstraction], a: &str, b: &str) -> Option<Vector2<f64>> {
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
        let distance = reach(a, d)? + reach(b, d)? + NEAR_GAP;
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
        let k = knobs(
            self.last.as_ref(),
            context.previous,
            self.lift_step,
            &object.shape,
            [
                a_state.position[0],
                a_state.position[1],
                a_state.position[2] - context.scene.table.top_z,
            ],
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
        let tcp_height = context.abstraction.facts.final_tcp[2] - context.scene.table.top_z;
        self.lift_step = None;
        if holding && k.regrasp {
            // The grip the episode left slipped: let go (the hand backs up) and grasp anew.
            let _ = writeln!(p, "release_object()");
            holding = false;
        } else if tcp_height < LOW_TCP && k.lift_first {
            // Clear of the table (and of what the hand may press on) first: a straight line
            // up starts from contact, where a planned motion would refuse to start.
            let lift = (LOW_TCP - tcp_height + 0.05).min(0.2);
            self.lift_step = Some(p.lines().filter(|l| is_step(l)).count() + 1);
            let _ = writeln!(p, "adjust_end_effector_pose(dz: {})", cm(lift));
        }
        if !holding {
            let _ = writeln!(p, "recenter_grasp_point({a})");
            if let Some(side) = k.side {
                let _ = writeln!(p, "change_approach_direction({a}, {side})");
            }
            if let Some(w) = k.width {
                let _ = writeln!(p, "change_gripper_width({})", cm(w));
            }
            match k.pregrasp_clearance {
                Some(c) => writeln!(p, "move_to_pregrasp({a}, clearance: {})", cm(c)),
                None => writeln!(p, "move_to_pregrasp({a})"),
            }
            .ok();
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
        match (task.kind, &task.target) {
            (TaskKind::PickUp, _) | (_, None) => {
                let _ = writeln!(p, "verify_success({a}, kind: pick_up)");
            }
            (TaskKind::MoveTo, Some(b)) => {
                let shift = near_spot(context.scene, state, a, b).ok_or_else(|| {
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
                let down = (clearance + support - table + PLACE_GAP - NEAR_DROP).clamp(0.0, 0.2);
                let _ = writeln!(p, "adjust_end_effector_pose(dz: -{})", cm(down));
                let _ = writeln!(p, "release_object()");
                let _ = writeln!(p, "verify_success({a}, {b}, move_to)");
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
                let _ = writeln!(p, "release_object()");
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
