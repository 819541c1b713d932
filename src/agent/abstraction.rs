//! Failure abstraction: what went wrong in a failed episode, in the four parts of an ICAL
//! abstraction, computed from the simulator's ground truth over the recorded trace.
//!
//! - **Causal relations**: what caused the failure, with the numbers that show it ("the
//!   gripper closed 3.1 cm above the can; the can was never touched").
//! - **State changes**: object, attribute, before, after (moved, tipped over, fell off the
//!   table, left in the hand).
//! - **Subgoal decomposition**: the task's numbered subgoals and which were reached.
//! - **State abstraction**: per object at the end: pose, yaw, upright, held, supported by,
//!   in contact with.
//!
//! Everything is a pure function of the scene, the task and the trace, so an abstraction is
//! deterministic and snapshot-tested. [`Facts`] keeps the measurements the sentences are
//! made from, for planners that act on numbers rather than words. [`Recoverability`] says
//! whether a repair from the final state can mean anything (an object off the table or out
//! of reach cannot be repaired by the arm).

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::campaign::trace::{EpisodeTrace, TraceFrame};
use crate::scene::{Scene, Shape, TaskSpec};
use crate::sim::checks::PANDA_REACH;
use crate::sim::shapes::shape_half_extents;
use crate::task::TaskKind;

/// Version of the [`Abstraction`] format.
pub const ABSTRACTION_FORMAT: u32 = 1;

/// A lift counts once the object's centre is this much above where it started, metres
/// (VLATest's pick-up threshold).
const LIFT: f64 = 0.02;

/// An object tilted more than this from upright is tipped over, radians.
const TIPPED: f64 = 0.5;

/// An object that moved less than this did not move, metres.
const MOVED: f64 = 0.01;

/// The TCP "reached" A when it came this close to A's bounding box (its largest half
/// extent from the centre), metres.
const REACH_MARGIN: f64 = 0.05;

/// Objects beyond this horizontal distance from the base axis are out of the arm's reach
/// for a grasp (a little inside [`PANDA_REACH`], which is measured at table height).
const GRASP_REACH: f64 = PANDA_REACH - 0.05;

/// Gripper commands at or above this open the hand (the episode convention).
const OPEN: f64 = 0.5;

/// What kind of failure a causal relation names. Stable spellings (kebab-case).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum FailureKind {
    /// The gripper never came near the object.
    NeverReached,
    /// The fingers closed without holding the object.
    GraspMissed,
    /// The object was held but never lifted.
    NotLifted,
    /// The object slid or fell out of the grip before it was placed.
    GraspSlipped,
    /// The object was still in the hand at the end of a task that places it.
    NotReleased,
    /// The object was released away from the target.
    PlacementMisaligned,
    /// The object was tipped over.
    KnockedOver,
    /// The object fell off the table.
    FellOffTable,
    /// The object ended beyond the arm's reach.
    OutOfReach,
    /// The arm moved or tipped the target.
    TargetDisturbed,
    /// None of the above explains it: the checker's predicates say what does not hold.
    TaskNotMet,
}

impl FailureKind {
    /// The stable spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            FailureKind::NeverReached => "never-reached",
            FailureKind::GraspMissed => "grasp-missed",
            FailureKind::NotLifted => "not-lifted",
            FailureKind::GraspSlipped => "grasp-slipped",
            FailureKind::NotReleased => "not-released",
            FailureKind::PlacementMisaligned => "placement-misaligned",
            FailureKind::KnockedOver => "knocked-over",
            FailureKind::FellOffTable => "fell-off-table",
            FailureKind::OutOfReach => "out-of-reach",
            FailureKind::TargetDisturbed => "target-disturbed",
            FailureKind::TaskNotMet => "task-not-met",
        }
    }
}

/// One cause of the failure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CausalRelation {
    /// What kind of cause.
    pub kind: FailureKind,
    /// The control step it shows at (0-based), when it has one.
    pub step: Option<usize>,
    /// One sentence with the numbers.
    pub text: String,
}

/// One object attribute that changed over the episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StateChange {
    /// The object's id.
    pub id: String,
    /// Its kind (label).
    pub label: String,
    /// `position`, `upright`, `on_table`, `held`, `yaw`.
    pub attribute: String,
    /// Before the episode.
    pub before: String,
    /// After it.
    pub after: String,
}

/// One subgoal of the task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Subgoal {
    /// 1-based.
    pub index: usize,
    /// What it asks.
    pub text: String,
    /// Whether the episode reached it.
    pub reached: bool,
    /// The first control step at which it was reached.
    pub step: Option<usize>,
}

/// One object at the end of the episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ObjectAbstraction {
    /// The object's id.
    pub id: String,
    /// Its kind.
    pub label: String,
    /// Centre, metres (0.1 mm).
    pub position: [f64; 3],
    /// Heading about z, degrees (0.1°).
    pub yaw_deg: f64,
    /// Standing as placed (tilt below 0.5 rad; always true for spheres).
    pub upright: bool,
    /// Both finger pads hold it.
    pub held: bool,
    /// What it rests on: `table`, another object's id, or `null` (in the air or in the hand).
    pub supported_by: Option<String>,
    /// What touches it: `gripper`, `arm`, the object it rests on.
    pub in_contact_with: Vec<String>,
    /// On the table top's footprint.
    pub on_table: bool,
    /// Within the arm's reach for a grasp.
    pub reachable: bool,
}

/// The fingers closed at a control step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CloseEvent {
    /// The control step of the close command.
    pub step: usize,
    /// TCP minus A's centre when the command came, metres (0.1 mm).
    pub tcp_offset: [f64; 3],
    /// TCP height above A's top, metres (negative: below the top).
    pub above_top: f64,
    /// Whether A was held at some point while the command lasted.
    pub held: bool,
}

/// The measurements the sentences are made of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Facts {
    /// Closest distance of the TCP to A's centre, metres.
    pub closest_approach: f64,
    /// Every close command.
    pub closes: Vec<CloseEvent>,
    /// A pad touched A at some step.
    pub touched: bool,
    /// Both pads held A at some step.
    pub held: bool,
    /// Highest rise of A's centre above its start, metres.
    pub max_lift: f64,
    /// The step at which a held A was lost with the hand still closed.
    pub lost_at: Option<usize>,
    /// The step at which the hand opened while holding A.
    pub released_at: Option<usize>,
    /// A minus B's centre at the release (or at the end), metres.
    pub offset_to_target: Option<[f64; 3]>,
    /// How far B moved, metres.
    pub target_moved: Option<f64>,
    /// The first step at which the arm touched something other than with the pads.
    pub arm_contact_at: Option<usize>,
    /// The TCP position at the end, metres.
    pub final_tcp: [f64; 3],
}

/// Whether a repair from the final state can mean anything.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Recoverability {
    /// `true` when the arm can still do the task from here.
    pub recoverable: bool,
    /// Why not (`null` when recoverable).
    pub reason: Option<String>,
}

/// The abstraction of one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Abstraction {
    /// Must be [`ABSTRACTION_FORMAT`].
    pub format: u32,
    /// The task.
    pub task: TaskSpec,
    /// The task was met at the end.
    pub success: bool,
    /// The main cause (the first of the causal relations).
    pub failure: Option<FailureKind>,
    /// Causes, the main one first.
    pub causal_relations: Vec<CausalRelation>,
    /// What changed.
    pub state_changes: Vec<StateChange>,
    /// The task's subgoals.
    pub subgoals: Vec<Subgoal>,
    /// Every object at the end.
    pub state: Vec<ObjectAbstraction>,
    /// Whether a repair can start from the end.
    pub recoverability: Recoverability,
    /// The measurements.
    pub facts: Facts,
}

fn r4(v: f64) -> f64 {
    let r = (v * 1e4).round() / 1e4;
    if r == 0.0 { 0.0 } else { r }
}

fn cm(v: f64) -> String {
    format!("{:.1} cm", v * 100.0)
}

fn position(f: &TraceFrame, i: usize) -> Vector3<f64> {
    f.object_position(i)
}

fn rotation(f: &TraceFrame, i: usize) -> UnitQuaternion<f64> {
    f.object_rotation(i)
}

fn tcp(f: &TraceFrame) -> Vector3<f64> {
    Vector3::new(f.tcp[0], f.tcp[1], f.tcp[2])
}

/// Tilt of the object's z axis from world z, radians.
fn tilt(f: &TraceFrame, i: usize) -> f64 {
    let z = rotation(f, i) * Vector3::z();
    z.z.clamp(-1.0, 1.0).acos()
}

fn yaw(f: &TraceFrame, i: usize) -> f64 {
    f.object_yaw(i)
}

/// The abstraction's view of one scene object.
struct Body<'a> {
    id: &'a str,
    label: &'a str,
    shape: &'a Shape,
    index: usize,
}

impl Body<'_> {
    fn half(&self, f: &TraceFrame) -> [f64; 3] {
        shape_half_extents(self.shape, &rotation(f, self.index))
    }

    fn upright(&self, f: &TraceFrame) -> bool {
        matches!(self.shape, Shape::Sphere { .. }) || tilt(f, self.index) < TIPPED
    }

    fn top(&self, f: &TraceFrame) -> f64 {
        position(f, self.index).z + self.half(f)[2]
    }
}

/// Why an abstraction cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error, miette::Diagnostic)]
pub enum AbstractionError {
    /// The trace does not fit the scene.
    #[error("the episode does not fit the scene: {0}")]
    #[diagnostic(
        code(agent::trace_mismatch),
        help("abstract a record with the pool it was run on")
    )]
    Mismatch(String),
}

/// The abstraction of `trace`, an episode of `task` in `scene`; `success` is the checker's
/// final verdict and `failing` the predicates that did not hold at the end.
pub fn abstract_episode(
    scene: &Scene,
    task: &TaskSpec,
    trace: &EpisodeTrace,
    success: bool,
    failing: &[&str],
) -> Result<Abstraction, AbstractionError> {
    let bodies: Vec<Body> = trace
        .objects
        .iter()
        .enumerate()
        .map(|(index, id)| {
            let o = scene
                .object(id)
                .ok_or_else(|| AbstractionError::Mismatch(format!("no object `{id}`")))?;
            Ok(Body {
                id: &o.id,
                label: &o.kind,
                shape: &o.shape,
                index,
            })
        })
        .collect::<Result<_, _>>()?;
    let find = |id: &str| {
        bodies
            .iter()
            .find(|b| b.id == id)
            .ok_or_else(|| AbstractionError::Mismatch(format!("no object `{id}` in the episode")))
    };
    let a = find(&task.object)?;
    let b = task.target.as_deref().map(find).transpose()?;
    let first = trace
        .frames
        .first()
        .ok_or_else(|| AbstractionError::Mismatch("the episode has no frames".to_string()))?;
    let last = trace.frames.last().unwrap_or(first);
    let facts = measure(trace, a, b);
    let state = bodies
        .iter()
        .map(|body| object_state(scene, last, body, &bodies))
        .collect::<Vec<_>>();
    let recoverability = recoverability(&state, a, b);
    let causal_relations = if success {
        Vec::new()
    } else {
        causes(task, trace, &facts, a, b, failing)
    };
    Ok(Abstraction {
        format: ABSTRACTION_FORMAT,
        task: task.clone(),
        success,
        failure: causal_relations.first().map(|c| c.kind),
        causal_relations,
        state_changes: changes(scene, first, last, &bodies),
        subgoals: subgoals(task, trace, &facts, a, b, success),
        state,
        recoverability,
        facts,
    })
}

fn measure(trace: &EpisodeTrace, a: &Body, b: Option<&Body>) -> Facts {
    let frames = &trace.frames;
    let start = position(&frames[0], a.index);
    let mut facts = Facts {
        closest_approach: f64::INFINITY,
        closes: Vec::new(),
        touched: false,
        held: false,
        max_lift: 0.0,
        lost_at: None,
        released_at: None,
        offset_to_target: None,
        target_moved: None,
        arm_contact_at: None,
        final_tcp: [0.0; 3],
    };
    let mut open = true;
    for (k, f) in frames.iter().enumerate() {
        let p = position(f, a.index);
        facts.closest_approach = facts.closest_approach.min((tcp(f) - p).norm());
        let held = f.grasped.contains(&a.index);
        facts.touched |= f.pad_contacts.contains(&a.index);
        facts.held |= held;
        facts.max_lift = facts.max_lift.max(p.z - start.z);
        if facts.arm_contact_at.is_none() && !f.arm_contacts.is_empty() {
            facts.arm_contact_at = Some(k);
        }
        if let Some(c) = facts.closes.last_mut()
            && !open
        {
            c.held |= held;
        }
        if k > 0 && !open && !held && frames[k - 1].grasped.contains(&a.index) {
            facts.lost_at.get_or_insert(k);
        }
        let Some(action) = trace.actions.get(k) else {
            break;
        };
        let opens = action.gripper >= OPEN;
        if open && !opens {
            let d = tcp(f) - p;
            facts.closes.push(CloseEvent {
                step: k,
                tcp_offset: [r4(d.x), r4(d.y), r4(d.z)],
                above_top: r4(tcp(f).z - a.top(f)),
                held: false,
            });
        }
        if !open && opens && held {
            facts.released_at.get_or_insert(k);
            if let Some(b) = b {
                let d = p - position(f, b.index);
                facts.offset_to_target = Some([r4(d.x), r4(d.y), r4(d.z)]);
            }
        }
        open = opens;
    }
    let last = &frames[frames.len() - 1];
    facts.final_tcp = [last.tcp[0], last.tcp[1], last.tcp[2]].map(r4);
    if let Some(b) = b {
        if facts.offset_to_target.is_none() {
            let d = position(last, a.index) - position(last, b.index);
            facts.offset_to_target = Some([r4(d.x), r4(d.y), r4(d.z)]);
        }
        facts.target_moved = Some(r4((position(last, b.index)
            - position(&frames[0], b.index))
        .norm()));
    }
    facts.closest_approach = r4(facts.closest_approach);
    facts.max_lift = r4(facts.max_lift);
    facts
}

fn object_state(scene: &Scene, f: &TraceFrame, body: &Body, all: &[Body]) -> ObjectAbstraction {
    let p = position(f, body.index);
    let half = body.half(f);
    let bottom = p.z - half[2];
    let table = &scene.table;
    let on_table = (p.x - table.center[0]).abs() <= table.size[0] / 2.0
        && (p.y - table.center[1]).abs() <= table.size[1] / 2.0
        && bottom > table.top_z - 0.02;
    let held = f.grasped.contains(&body.index);
    let support = all
        .iter()
        .filter(|o| o.index != body.index)
        .find(|o| {
            let q = position(f, o.index);
            let h = o.half(f);
            let inside = (p.x - q.x).abs() <= h[0] && (p.y - q.y).abs() <= h[1];
            // A container holds what sits on its floor, a solid what sits on its top.
            let surface = match o.shape {
                Shape::Container { wall, .. } => q.z - h[2] + wall,
                _ => q.z + h[2],
            };
            inside && (bottom - surface).abs() < 0.015
        })
        .map(|o| o.id.to_string())
        .or_else(|| ((bottom - table.top_z).abs() < 0.01).then(|| "table".to_string()));
    let mut in_contact_with = Vec::new();
    if f.pad_contacts.contains(&body.index) {
        in_contact_with.push("gripper".to_string());
    }
    if f.arm_contacts.contains(&body.index) {
        in_contact_with.push("arm".to_string());
    }
    if let Some(s) = &support {
        in_contact_with.push(s.clone());
    }
    ObjectAbstraction {
        id: body.id.to_string(),
        label: body.label.to_string(),
        position: [r4(p.x), r4(p.y), r4(p.z)],
        yaw_deg: (yaw(f, body.index).to_degrees() * 10.0).round() / 10.0,
        upright: body.upright(f),
        held,
        supported_by: if held { None } else { support },
        in_contact_with,
        on_table,
        reachable: Vector3::new(p.x, p.y, 0.0).norm() <= GRASP_REACH,
    }
}

fn recoverability(state: &[ObjectAbstraction], a: &Body, b: Option<&Body>) -> Recoverability {
    let mut reasons = Vec::new();
    for (body, role) in std::iter::once((a, "object")).chain(b.map(|b| (b, "target"))) {
        let Some(s) = state.iter().find(|s| s.id == body.id) else {
            continue;
        };
        if !s.on_table {
            reasons.push(format!("the {role} `{}` fell off the table", s.id));
        } else if !s.reachable {
            reasons.push(format!(
                "the {role} `{}` is {} from the base axis, beyond the arm's reach",
                s.id,
                cm(Vector3::new(s.position[0], s.position[1], 0.0).norm())
            ));
        } else if !s.upright {
            reasons.push(format!(
                "the {role} `{}` lies on its side, and no skill of the library sets an object upright",
                s.id
            ));
        }
    }
    Recoverability {
        recoverable: reasons.is_empty(),
        reason: (!reasons.is_empty()).then(|| reasons.join("; ")),
    }
}

fn not_lifted(a: &Body, facts: &Facts) -> CausalRelation {
    CausalRelation {
        kind: FailureKind::NotLifted,
        step: None,
        text: format!(
            "the {} was held but lifted only {} (a lift needs {})",
            a.label,
            cm(facts.max_lift),
            cm(LIFT)
        ),
    }
}

fn causes(
    task: &TaskSpec,
    trace: &EpisodeTrace,
    facts: &Facts,
    a: &Body,
    b: Option<&Body>,
    failing: &[&str],
) -> Vec<CausalRelation> {
    let frames = &trace.frames;
    let last = &frames[frames.len() - 1];
    let held_at_end = last.grasped.contains(&a.index);
    let mut out = Vec::new();
    let reach = a.half(&frames[0]).iter().fold(0.0_f64, |m, v| m.max(*v)) + REACH_MARGIN;
    let target_name = b.map_or("target", |b| b.label);
    // Closing the hand near A is a grasp that missed, however far above it closed.
    let closed_near = facts
        .closes
        .iter()
        .any(|c| Vector3::from(c.tcp_offset).norm() <= reach + 0.05);
    let main = if facts.closest_approach > reach && !facts.touched && !closed_near {
        CausalRelation {
            kind: FailureKind::NeverReached,
            step: None,
            text: format!(
                "the gripper came no closer than {} to the {}; the {} was never touched",
                cm(facts.closest_approach),
                a.label,
                a.label
            ),
        }
    } else if !facts.held {
        match facts.closes.first() {
            Some(c) => {
                let lateral = Vector3::new(c.tcp_offset[0], c.tcp_offset[1], 0.0).norm();
                let mut where_ = Vec::new();
                if c.above_top > 0.0 {
                    where_.push(format!("{} above", cm(c.above_top)));
                }
                if lateral > 0.01 {
                    where_.push(format!("{} beside the centre of", cm(lateral)));
                }
                if where_.is_empty() {
                    where_.push("around".to_string());
                }
                CausalRelation {
                    kind: FailureKind::GraspMissed,
                    step: Some(c.step),
                    text: format!(
                        "the gripper closed {} the {}; the {} was {}",
                        where_.join(" and "),
                        a.label,
                        a.label,
                        if facts.touched {
                            "touched by one finger but never held"
                        } else {
                            "never touched"
                        }
                    ),
                }
            }
            None => CausalRelation {
                kind: FailureKind::GraspMissed,
                step: None,
                text: format!(
                    "the gripper came within {} of the {} but never closed on it",
                    cm(facts.closest_approach),
                    a.label
                ),
            },
        }
    } else if facts.max_lift < LIFT && !held_at_end && facts.lost_at.is_none() {
        not_lifted(a, facts)
    } else if let (Some(k), None) = (facts.lost_at, facts.released_at) {
        CausalRelation {
            kind: FailureKind::GraspSlipped,
            step: Some(k),
            text: format!(
                "the {} slid out of the closed grip at step {k}, after rising {}",
                a.label,
                cm(facts.max_lift)
            ),
        }
    } else if task.kind == TaskKind::PickUp {
        if facts.max_lift < LIFT {
            not_lifted(a, facts)
        } else {
            let (kind, text) = match facts.released_at {
                Some(k) => (
                    FailureKind::GraspSlipped,
                    format!(
                        "the hand opened at step {k} and let the {} go after lifting it {}",
                        a.label,
                        cm(facts.max_lift)
                    ),
                ),
                None => (
                    FailureKind::TaskNotMet,
                    format!(
                        "the {} was lifted {} but the task checker is not met: {} do not hold",
                        a.label,
                        cm(facts.max_lift),
                        failing.join(", ")
                    ),
                ),
            };
            CausalRelation {
                kind,
                step: facts.released_at,
                text,
            }
        }
    } else if held_at_end {
        let d = facts.offset_to_target.unwrap_or([0.0; 3]);
        CausalRelation {
            kind: FailureKind::NotReleased,
            step: None,
            text: format!(
                "the {} was still in the hand at the end, {} from the {} (horizontally)",
                a.label,
                cm(Vector3::new(d[0], d[1], 0.0).norm()),
                target_name
            ),
        }
    } else {
        let d = facts.offset_to_target.unwrap_or([0.0; 3]);
        let lateral = Vector3::new(d[0], d[1], 0.0).norm();
        match facts.released_at {
            Some(k) => CausalRelation {
                kind: FailureKind::PlacementMisaligned,
                step: Some(k),
                text: format!(
                    "the {} was released {} from the {}'s centre (dx {}, dy {}, dz {})",
                    a.label,
                    cm(lateral),
                    target_name,
                    cm(d[0]),
                    cm(d[1]),
                    cm(d[2])
                ),
            },
            None => CausalRelation {
                kind: FailureKind::TaskNotMet,
                step: None,
                text: format!(
                    "the {} ended {} from the {}'s centre; {} do not hold",
                    a.label,
                    cm(lateral),
                    target_name,
                    failing.join(", ")
                ),
            },
        }
    };
    out.push(main);
    let first = &frames[0];
    if a.upright(first) && !a.upright(last) {
        let k = frames.iter().position(|f| !a.upright(f));
        out.push(CausalRelation {
            kind: FailureKind::KnockedOver,
            step: k,
            text: format!("the {} was tipped over", a.label),
        });
    }
    if let Some(b) = b {
        let moved = facts.target_moved.unwrap_or(0.0);
        if moved > 0.02 || (b.upright(first) && !b.upright(last)) {
            out.push(CausalRelation {
                kind: FailureKind::TargetDisturbed,
                step: facts.arm_contact_at,
                text: format!(
                    "the {} was pushed {}{}",
                    b.label,
                    cm(moved),
                    if b.upright(last) {
                        ""
                    } else {
                        " and tipped over"
                    }
                ),
            });
        }
    }
    out
}

fn changes(
    scene: &Scene,
    first: &TraceFrame,
    last: &TraceFrame,
    bodies: &[Body],
) -> Vec<StateChange> {
    let mut out = Vec::new();
    let fmt_p = |p: Vector3<f64>| format!("({:.3}, {:.3}, {:.3}) m", p.x, p.y, p.z);
    for body in bodies {
        let change = |attribute: &str, before: String, after: String| StateChange {
            id: body.id.to_string(),
            label: body.label.to_string(),
            attribute: attribute.to_string(),
            before,
            after,
        };
        let (p0, p1) = (position(first, body.index), position(last, body.index));
        if (p1 - p0).norm() >= MOVED {
            out.push(change("position", fmt_p(p0), fmt_p(p1)));
        }
        if body.upright(first) != body.upright(last) {
            out.push(change(
                "upright",
                body.upright(first).to_string(),
                body.upright(last).to_string(),
            ));
        }
        let table = &scene.table;
        let on = |p: Vector3<f64>| {
            (p.x - table.center[0]).abs() <= table.size[0] / 2.0
                && (p.y - table.center[1]).abs() <= table.size[1] / 2.0
                && p.z > table.top_z - 0.02
        };
        if on(p0) && !on(p1) {
            out.push(change("on_table", "true".into(), "false".into()));
        }
        let (h0, h1) = (
            first.grasped.contains(&body.index),
            last.grasped.contains(&body.index),
        );
        if h0 != h1 {
            out.push(change("held", h0.to_string(), h1.to_string()));
        }
        if !matches!(body.shape, Shape::Sphere { .. } | Shape::Cylinder { .. }) {
            let dyaw = (yaw(last, body.index) - yaw(first, body.index) + std::f64::consts::PI)
                .rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            if dyaw.abs().to_degrees() > 10.0 {
                out.push(change(
                    "yaw",
                    format!("{:.0}°", yaw(first, body.index).to_degrees()),
                    format!("{:.0}°", yaw(last, body.index).to_degrees()),
                ));
            }
        }
    }
    out
}

fn subgoals(
    task: &TaskSpec,
    trace: &EpisodeTrace,
    facts: &Facts,
    a: &Body,
    b: Option<&Body>,
    success: bool,
) -> Vec<Subgoal> {
    let frames = &trace.frames;
    let start = position(&frames[0], a.index);
    let reach = a.half(&frames[0]).iter().fold(0.0_f64, |m, v| m.max(*v)) + REACH_MARGIN;
    let first_step = |p: &dyn Fn(&TraceFrame) -> bool| frames.iter().position(p);
    let reached_at = first_step(&|f| (tcp(f) - position(f, a.index)).norm() <= reach);
    let held_at = first_step(&|f| f.grasped.contains(&a.index));
    let lifted_at =
        first_step(&|f| f.grasped.contains(&a.index) && position(f, a.index).z - start.z >= LIFT);
    let mut goals = vec![
        (format!("move the gripper to the {}", a.label), reached_at),
        (format!("grasp the {}", a.label), held_at),
        (format!("lift the {}", a.label), lifted_at),
    ];
    if let Some(b) = b {
        let over_at = first_step(&|f| {
            let (p, q) = (position(f, a.index), position(f, b.index));
            let h = b.half(f);
            f.grasped.contains(&a.index)
                && (p.x - q.x).abs() <= h[0] + 0.02
                && (p.y - q.y).abs() <= h[1] + 0.02
        });
        let (carry, place) = match task.kind {
            TaskKind::MoveTo => (
                format!("carry the {} next to the {}", a.label, b.label),
                format!("set the {} down near the {} and let go", a.label, b.label),
            ),
            TaskKind::PutInto => (
                format!("carry the {} over the {}'s opening", a.label, b.label),
                format!("lower the {} into the {} and let go", a.label, b.label),
            ),
            _ => (
                format!("carry the {} over the {}", a.label, b.label),
                format!("set the {} on the {} and let go", a.label, b.label),
            ),
        };
        let carried = if task.kind == TaskKind::MoveTo {
            facts.released_at.filter(|_| success).or(over_at)
        } else {
            over_at
        };
        goals.push((carry, carried));
        goals.push((
            place,
            if success {
                facts.released_at.or(Some(frames.len() - 1))
            } else {
                None
            },
        ));
    }
    goals
        .into_iter()
        .enumerate()
        .map(|(i, (text, step))| Subgoal {
            index: i + 1,
            text,
            reached: step.is_some(),
            step,
        })
        .collect()
}

impl Abstraction {
    /// The abstraction as text for people and prompts: the four parts, numbered.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let t = &self.task;
        let _ = writeln!(
            s,
            "Task: {} `{}`{} (\"{}\"): {}",
            t.kind.as_str(),
            t.object,
            t.target
                .as_deref()
                .map(|b| format!(" → `{b}`"))
                .unwrap_or_default(),
            t.instruction,
            if self.success { "succeeded" } else { "failed" }
        );
        let _ = writeln!(s, "Causal relations:");
        if self.causal_relations.is_empty() {
            let _ = writeln!(s, "  (none: the task was met)");
        }
        for c in &self.causal_relations {
            let at = c.step.map(|k| format!(" (step {k})")).unwrap_or_default();
            let _ = writeln!(s, "  - [{}]{at} {}", c.kind.as_str(), c.text);
        }
        let _ = writeln!(s, "State changes:");
        if self.state_changes.is_empty() {
            let _ = writeln!(s, "  (none)");
        }
        for c in &self.state_changes {
            let _ = writeln!(
                s,
                "  - {} ({}): {} {} → {}",
                c.id, c.label, c.attribute, c.before, c.after
            );
        }
        let _ = writeln!(s, "Subgoals:");
        for g in &self.subgoals {
            let _ = writeln!(
                s,
                "  {}. {} — {}",
                g.index,
                g.text,
                match g.step {
                    Some(k) => format!("reached at step {k}"),
                    None => "not reached".to_string(),
                }
            );
        }
        let _ = writeln!(s, "State:");
        for o in &self.state {
            let _ = writeln!(
                s,
                "  - {} ({}): at ({:.3}, {:.3}, {:.3}) m, yaw {:.1}°, {}{}, supported by {}{}",
                o.id,
                o.label,
                o.position[0],
                o.position[1],
                o.position[2],
                o.yaw_deg,
                if o.upright { "upright" } else { "tipped over" },
                if o.held { ", held" } else { "" },
                o.supported_by.as_deref().unwrap_or("nothing"),
                if o.reachable { "" } else { ", out of reach" },
            );
        }
        if let Some(reason) = &self.recoverability.reason {
            let _ = writeln!(s, "Unrecoverable: {reason}");
        }
        s
    }
}

/// The four parts of an abstraction as a model writes them (`--abstraction vlm`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelParts {
    /// Causes, the main one first.
    pub causal_relations: Vec<CausalRelation>,
    /// What changed.
    pub state_changes: Vec<StateChange>,
    /// The task's subgoals.
    pub subgoals: Vec<Subgoal>,
    /// Every object at the end.
    pub state: Vec<ObjectAbstraction>,
}

/// The strict JSON Schema of [`ModelParts`] for `scene` (object ids as enums), in the form
/// OpenAI structured outputs accept: every object closed, every property required, optional
/// values as `["T", "null"]`.
pub fn model_parts_schema(scene: &Scene) -> serde_json::Value {
    use serde_json::json;
    let ids: Vec<&str> = scene.object_ids().collect();
    let kinds = [
        FailureKind::NeverReached,
        FailureKind::GraspMissed,
        FailureKind::NotLifted,
        FailureKind::GraspSlipped,
        FailureKind::NotReleased,
        FailureKind::PlacementMisaligned,
        FailureKind::KnockedOver,
        FailureKind::FellOffTable,
        FailureKind::OutOfReach,
        FailureKind::TargetDisturbed,
        FailureKind::TaskNotMet,
    ]
    .map(FailureKind::as_str);
    let object = |properties: serde_json::Value| {
        let required: Vec<String> = properties
            .as_object()
            .map(|o| o.keys().cloned().collect())
            .unwrap_or_default();
        json!({"type": "object", "additionalProperties": false,
               "properties": properties, "required": required})
    };
    let list = |items: serde_json::Value| json!({"type": "array", "items": items});
    object(json!({
        "causal_relations": list(object(json!({
            "kind": {"type": "string", "enum": kinds},
            "step": {"type": ["integer", "null"], "minimum": 0},
            "text": {"type": "string"},
        }))),
        "state_changes": list(object(json!({
            "id": {"type": "string", "enum": ids},
            "label": {"type": "string"},
            "attribute": {"type": "string", "enum": ["position", "upright", "on_table", "held", "yaw"]},
            "before": {"type": "string"},
            "after": {"type": "string"},
        }))),
        "subgoals": list(object(json!({
            "index": {"type": "integer", "minimum": 1},
            "text": {"type": "string"},
            "reached": {"type": "boolean"},
            "step": {"type": ["integer", "null"], "minimum": 0},
        }))),
        "state": list(object(json!({
            "id": {"type": "string", "enum": ids},
            "label": {"type": "string"},
            "position": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
            "yaw_deg": {"type": "number"},
            "upright": {"type": "boolean"},
            "held": {"type": "boolean"},
            "supported_by": {"type": ["string", "null"]},
            "in_contact_with": list(json!({"type": "string"})),
            "on_table": {"type": "boolean"},
            "reachable": {"type": "boolean"},
        }))),
    }))
}

impl Abstraction {
    /// This (ground-truth) abstraction with its four parts replaced by a model's answer,
    /// after checking the answer against the schema's rules and the scene: the JSON shape,
    /// known object ids, finite numbers, at least one cause of a failure. The facts and the
    /// recoverability stay the simulator's.
    pub fn with_model_parts(&self, answer: &str, scene: &Scene) -> Result<Abstraction, String> {
        let text = crate::lang::lenient::extract(answer)
            .map(|e| e.text)
            .map_err(|e| e.to_string())?;
        let parts: ModelParts = serde_json::from_str(&text).map_err(|e| e.to_string())?;
        let known = |id: &str| scene.object(id).is_some();
        if let Some(s) = parts.state.iter().find(|s| !known(&s.id)) {
            return Err(format!("`{}` is not an object of the scene", s.id));
        }
        if let Some(c) = parts.state_changes.iter().find(|c| !known(&c.id)) {
            return Err(format!("`{}` is not an object of the scene", c.id));
        }
        if parts
            .state
            .iter()
            .any(|s| !s.position.iter().chain([&s.yaw_deg]).all(|v| v.is_finite()))
        {
            return Err("a position or yaw is not a finite number".to_string());
        }
        if !self.success && parts.causal_relations.is_empty() {
            return Err("a failure needs at least one causal relation".to_string());
        }
        Ok(Abstraction {
            failure: parts.causal_relations.first().map(|c| c.kind),
            causal_relations: parts.causal_relations,
            state_changes: parts.state_changes,
            subgoals: parts.subgoals,
            state: parts.state,
            ..self.clone()
        })
    }
}
