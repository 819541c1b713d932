//! The interpreter: expand each checked step's body into core operations, evaluate pose
//! expressions against the belief, ground motions into IK and collision-free trajectories,
//! and hand them to a [`Backend`]. It stops at the first failure with an [`ErrorSignal`].

use std::collections::BTreeMap;

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

use super::backend::{Backend, RuntimeIssue};
use super::belief::{Approach, Belief};
use super::feedback::{ErrorKind, ErrorSignal};
use super::geometry;
use super::value::Val;
use crate::check::{CheckedProgram, CheckedStep};
use crate::lang::Form;
use crate::lang::ast::ValueKind;
use crate::lang::decl::{CallExpr, Expr};
use crate::motion::{CollisionWorld, PlanError, Planner, PlannerOptions};
use crate::robot::{Pose, Robot};
use crate::scene::Scene;
use crate::skills::coerce::coerce;
use crate::skills::core::{CoreSig, core};
use crate::skills::{Registry, SkillDef, Type};

/// Safety margin for planning, metres.
pub const PLANNING_MARGIN: f64 = 0.005;

/// How far a planned motion that starts in contact first lifts straight up, metres.
pub const ESCAPE_LIFT: f64 = 0.04;

/// Deepest skill-in-skill expansion (declarations are acyclic; this bounds user files).
const MAX_EXPANSION_DEPTH: usize = 16;

/// One grounded core operation, for the trace and `vlamotor ground`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OpTrace {
    /// The core operation.
    pub op: String,
    /// The skill whose body it came from (differs from the step's skill for nested calls).
    pub from: String,
    /// The TCP target of a motion: position (m) and quaternion [x, y, z, w].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target: Option<PoseOut>,
    /// The joint configuration the motion ends in.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joints: Option<Vec<f64>>,
    /// Waypoints of the planned path.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub waypoints: Option<usize>,
    /// Duration of the timed trajectory, seconds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    /// Gripper opening after the operation, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gripper: Option<f64>,
    /// Other facts (the object located, the approach set…).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// A pose for output, rounded to 0.1 mm and 1e-4 so plans compare stably.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseOut {
    /// Metres.
    pub position: [f64; 3],
    /// [x, y, z, w].
    pub quaternion: [f64; 4],
}

fn round4(v: f64) -> f64 {
    let r = (v * 1e4).round() / 1e4;
    if r == 0.0 { 0.0 } else { r }
}

impl From<&Pose> for PoseOut {
    fn from(p: &Pose) -> PoseOut {
        let t = p.translation.vector;
        let q = p.rotation.into_inner().coords;
        let mut quaternion = [round4(q.x), round4(q.y), round4(q.z), round4(q.w)];
        // q and −q are the same rotation; print the one whose first non-zero printed
        // component (w, then x, y, z) is positive, so a half turn (w ≈ 0) prints one way.
        // Decided after rounding: a w of −3e-6 prints as 0 and must not choose the sign.
        let [x, y, z, w] = quaternion;
        if [w, x, y, z].into_iter().find(|c| *c != 0.0).unwrap_or(1.0) < 0.0 {
            quaternion = quaternion.map(|c| if c == 0.0 { 0.0 } else { -c });
        }
        PoseOut {
            position: [round4(t.x), round4(t.y), round4(t.z)],
            quaternion,
        }
    }
}

/// One step's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepTrace {
    /// The 1-based step.
    pub step: usize,
    /// The skill.
    pub skill: String,
    /// `ok`, `failed`, or `skipped` after an earlier failure.
    pub status: StepStatus,
    /// Time at the end of the step, seconds (simulated in physics; the plan's nominal time
    /// when grounding).
    pub end_time_s: f64,
    /// The grounded operations.
    pub ops: Vec<OpTrace>,
}

/// Outcome of a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum StepStatus {
    /// Every operation succeeded.
    Ok,
    /// An operation failed.
    Failed,
    /// Not run because an earlier step failed.
    Skipped,
}

/// The whole run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunTrace {
    /// Per step.
    pub steps: Vec<StepTrace>,
    /// The first failure, if any.
    pub error: Option<ErrorSignal>,
    /// Simulated seconds.
    pub duration_s: f64,
    /// `check(...)` operations reached, in order: (kind, object, target).
    pub checks: Vec<(String, String, Option<String>)>,
}

/// Runs checked programs against a backend.
pub struct Interpreter<'a, B: Backend> {
    registry: &'a Registry,
    scene: &'a Scene,
    robot: Robot,
    /// The belief; public so callers can inspect it after a run.
    pub belief: Belief,
    /// The world.
    pub backend: B,
    options: PlannerOptions,
}

struct Failure {
    kind: ErrorKind,
    message: String,
}

impl From<RuntimeIssue> for Failure {
    fn from(i: RuntimeIssue) -> Failure {
        Failure {
            kind: i.kind,
            message: i.message,
        }
    }
}

fn plan_failure(e: &PlanError, what: &str) -> Failure {
    let kind = match e.code() {
        "ik-unreachable" => ErrorKind::IkUnreachable,
        "collision" => ErrorKind::Collision,
        "no-path" => ErrorKind::NoPath,
        _ => ErrorKind::InvalidState,
    };
    Failure {
        kind,
        message: format!("{what}: {e}"),
    }
}

impl<'a, B: Backend> Interpreter<'a, B> {
    /// An interpreter over `scene` with the belief taken from it.
    pub fn new(registry: &'a Registry, scene: &'a Scene, robot: Robot, backend: B) -> Self {
        Interpreter {
            registry,
            scene,
            robot,
            belief: Belief::from_scene(scene),
            backend,
            options: PlannerOptions::default(),
        }
    }

    /// Run every step; stops at the first failure and marks the rest skipped.
    pub fn run(&mut self, program: &CheckedProgram) -> RunTrace {
        let mut trace = RunTrace {
            steps: Vec::new(),
            error: None,
            duration_s: 0.0,
            checks: Vec::new(),
        };
        for (i, step) in program.steps.iter().enumerate() {
            let mut st = StepTrace {
                step: i + 1,
                skill: step.skill.to_string(),
                status: StepStatus::Skipped,
                end_time_s: 0.0,
                ops: Vec::new(),
            };
            if trace.error.is_none() {
                match self.run_step(step, &mut st.ops, &mut trace.checks) {
                    Ok(()) => st.status = StepStatus::Ok,
                    Err(f) => {
                        st.status = StepStatus::Failed;
                        trace.error = Some(ErrorSignal {
                            kind: f.kind,
                            step: i + 1,
                            message: f.message,
                        });
                    }
                }
            }
            st.end_time_s = round4(self.backend.time());
            trace.steps.push(st);
        }
        trace.duration_s = round4(self.backend.time());
        trace
    }

    fn run_step(
        &mut self,
        step: &CheckedStep,
        ops: &mut Vec<OpTrace>,
        checks: &mut Vec<(String, String, Option<String>)>,
    ) -> Result<(), Failure> {
        let def = self
            .registry
            .get(step.skill.as_str())
            .ok_or_else(|| Failure {
                kind: ErrorKind::InvalidState,
                message: format!("skill `{}` is not in the registry", step.skill),
            })?;
        let mut env: BTreeMap<String, Val> = def
            .params
            .iter()
            .map(|p| (p.name.clone(), Val::Absent))
            .collect();
        for (name, value) in &step.args {
            env.insert(name.clone(), Val::from(value));
        }
        self.run_body(def, &env, ops, checks, 0)
    }

    fn run_body(
        &mut self,
        def: &SkillDef,
        env: &BTreeMap<String, Val>,
        ops: &mut Vec<OpTrace>,
        checks: &mut Vec<(String, String, Option<String>)>,
        depth: usize,
    ) -> Result<(), Failure> {
        if depth > MAX_EXPANSION_DEPTH {
            return Err(Failure {
                kind: ErrorKind::InvalidState,
                message: format!(
                    "skill `{}` expands more than {MAX_EXPANSION_DEPTH} levels deep",
                    def.name
                ),
            });
        }
        for call in &def.body {
            if let Some(sig) = core(&call.name.name) {
                let args = self.eval_args(call, sig, env)?;
                let op = self.perform(def, call, sig, &args, env, checks)?;
                ops.push(op);
            } else if let Some(callee) = self.registry.get(&call.name.name) {
                let callee_env = self.bind_skill_args(call, callee, env)?;
                self.run_body(callee, &callee_env, ops, checks, depth + 1)?;
            } else {
                return Err(Failure {
                    kind: ErrorKind::InvalidState,
                    message: format!(
                        "`{}` in the body of `{}` is neither a core operation nor a skill",
                        call.name.name, def.name
                    ),
                });
            }
        }
        Ok(())
    }

    fn bind_skill_args(
        &mut self,
        call: &CallExpr,
        callee: &SkillDef,
        env: &BTreeMap<String, Val>,
    ) -> Result<BTreeMap<String, Val>, Failure> {
        let mut out: BTreeMap<String, Val> = callee
            .params
            .iter()
            .map(|p| {
                (
                    p.name.clone(),
                    p.default.as_ref().map_or(Val::Absent, Val::from),
                )
            })
            .collect();
        let mut positional = 0;
        for arg in &call.args {
            let param = match &arg.name {
                Some(n) => callee.param(&n.name),
                None => {
                    positional += 1;
                    callee.params.get(positional - 1)
                }
            };
            let Some(param) = param else { continue };
            let v = self.eval(&arg.expr, &param.ty, env)?;
            out.insert(param.name.clone(), v);
        }
        Ok(out)
    }

    fn eval_args(
        &mut self,
        call: &CallExpr,
        sig: &CoreSig,
        env: &BTreeMap<String, Val>,
    ) -> Result<Vec<Val>, Failure> {
        let mut out = vec![Val::Absent; sig.params.len()];
        let mut positional = 0;
        for arg in &call.args {
            let index = match &arg.name {
                Some(n) => sig.params.iter().position(|p| p.name == n.name),
                None => {
                    positional += 1;
                    Some(positional - 1)
                }
            };
            let Some(index) = index.filter(|i| *i < sig.params.len()) else {
                continue;
            };
            out[index] = self.eval(&arg.expr, &sig.params[index].ty.to_type(), env)?;
        }
        Ok(out)
    }

    fn eval(
        &mut self,
        expr: &Expr,
        expected: &Type,
        env: &BTreeMap<String, Val>,
    ) -> Result<Val, Failure> {
        match expr {
            Expr::Value(v) => match &v.kind {
                ValueKind::Ident(name) => Ok(match env.get(name) {
                    Some(val) => val.clone(),
                    None => match expected {
                        Type::Task => name
                            .parse()
                            .map(Val::Task)
                            .unwrap_or(Val::Word(name.clone())),
                        _ => Val::Word(name.clone()),
                    },
                }),
                _ => coerce(v, expected, Form::Dsl, "literal")
                    .map(|t| Val::from(&t))
                    .map_err(|d| Failure {
                        kind: ErrorKind::InvalidState,
                        message: d.message,
                    }),
            },
            Expr::Call(call) => {
                let Some(sig) = core(&call.name.name) else {
                    return Err(Failure {
                        kind: ErrorKind::InvalidState,
                        message: format!("`{}` is not a pose function", call.name.name),
                    });
                };
                let args = self.eval_args(call, sig, env)?;
                self.pose_function(sig.name, &args)
            }
        }
    }

    fn object(&self, v: &Val) -> Result<super::belief::ObjectBelief, Failure> {
        let id = v.object().ok_or_else(|| Failure {
            kind: ErrorKind::InvalidState,
            message: "an object argument is missing".to_string(),
        })?;
        self.belief.objects.get(id).cloned().ok_or_else(|| Failure {
            kind: ErrorKind::InvalidState,
            message: format!("`{id}` is not an object of the scene"),
        })
    }

    fn pose_function(&mut self, name: &str, args: &[Val]) -> Result<Val, Failure> {
        let arg = |i: usize| args.get(i).cloned().unwrap_or(Val::Absent);
        let scalar = |i: usize| arg(i).scalar().unwrap_or(0.0);
        let pose = |i: usize| {
            arg(i).pose().ok_or_else(|| Failure {
                kind: ErrorKind::InvalidState,
                message: format!("`{name}` needs a pose"),
            })
        };
        Ok(match name {
            "pose_of" => Val::Pose(self.object(&arg(0))?.pose()),
            "grasp_pose" => {
                let o = self.object(&arg(0))?;
                Val::Pose(geometry::grasp_pose(&o, &self.belief))
            }
            "place_pose" => {
                let t = self.object(&arg(0))?;
                Val::Pose(
                    geometry::place_pose(&t, &self.belief).ok_or_else(|| Failure {
                        kind: ErrorKind::InvalidState,
                        message: format!("there is nothing in the hand to place on `{}`", t.id),
                    })?,
                )
            }
            "opening" => {
                let o = self.object(&arg(0))?;
                Val::Length(geometry::opening(&o, &self.belief))
            }
            "approach_dir" => {
                let o = self.object(&arg(0))?;
                Val::Word(self.belief.grasp(&o.id).approach.as_str().to_string())
            }
            "above" => {
                let mut p = pose(0)?;
                p.translation.vector.z += scalar(1);
                Val::Pose(p)
            }
            "offset" => {
                let mut p = pose(0)?;
                p.translation.vector += Vector3::new(scalar(1), scalar(2), scalar(3));
                Val::Pose(p)
            }
            "rotate" => {
                let p = pose(0)?;
                Val::Pose(p * UnitQuaternion::from_euler_angles(scalar(1), scalar(2), scalar(3)))
            }
            "current" => Val::Pose(self.robot.fk(&self.backend.joints())),
            "aligned" => {
                let p = pose(0)?;
                let o = self.object(&arg(1))?;
                Val::Pose(geometry::aligned(&p, &o))
            }
            "approach" => {
                let mut p = pose(0)?;
                let dir = arg(1)
                    .word()
                    .and_then(Approach::from_word)
                    .unwrap_or(Approach::Top);
                p.translation.vector -= dir.vector() * scalar(2);
                Val::Pose(p)
            }
            other => {
                return Err(Failure {
                    kind: ErrorKind::InvalidState,
                    message: format!("`{other}` is not a pose function"),
                });
            }
        })
    }

    /// The collision world of the current belief, with the held object attached.
    fn collision_world(&self, ignore: &[String]) -> Result<CollisionWorld, Failure> {
        let mut scene = self.scene.clone();
        for o in &mut scene.objects {
            if let Some(b) = self.belief.objects.get(&o.id) {
                o.pose.position = [b.position.x, b.position.y, b.position.z];
                o.pose.yaw = b.yaw;
            }
        }
        let mut world =
            CollisionWorld::from_scene_with(self.robot.clone(), &scene, PLANNING_MARGIN).map_err(
                |e| Failure {
                    kind: ErrorKind::InvalidState,
                    message: format!("cannot build the collision world: {e}"),
                },
            )?;
        for id in ignore {
            world.remove(id);
        }
        world.set_gripper_width(self.backend.gripper_width());
        if let Some((held, _)) = &self.belief.held
            && !ignore.contains(held)
        {
            let q = self.backend.joints();
            let _ = world.attach(held, &q);
        }
        Ok(world)
    }

    /// A planned motion cannot start in contact (the hand resting on what it let go, a held
    /// object on the table): move [`ESCAPE_LIFT`] out of it first (the first straight line of
    /// those below that works), ignoring what the start touches, as a controller backs out of
    /// contact before it plans. The joints to plan from: the moved ones, or `start` when it
    /// touches nothing or no line works (the planner then reports the contact).
    fn escape_contact(
        &mut self,
        start: crate::robot::JointConfig,
        op: &mut OpTrace,
    ) -> Result<crate::robot::JointConfig, Failure> {
        let world = self.collision_world(&[])?;
        let touching: Vec<String> = world
            .contacts(&start)
            .into_iter()
            .map(|c| c.other)
            .collect();
        if touching.is_empty() {
            return Ok(start);
        }
        let free = self.collision_world(&touching)?;
        let here = self.robot.fk(&start);
        // Straight up first; when the arm is folded near the base or stretched out, that
        // line may leave the workspace, so back out along the hand's own axis, or rise
        // while moving out from the base or in towards it.
        let back = here.rotation * -Vector3::z();
        let radial = Vector3::new(here.translation.x, here.translation.y, 0.0)
            .try_normalize(1e-6)
            .unwrap_or_else(Vector3::x);
        let ways = [
            Vector3::z(),
            back,
            (Vector3::z() + radial).normalize(),
            (Vector3::z() - radial).normalize(),
        ];
        let planner = Planner::new(&free, self.options.clone());
        let Some(path) = ways.iter().find_map(|way| {
            let mut to = here;
            to.translation.vector += way * ESCAPE_LIFT;
            planner.move_linear(&start, &to).ok()
        }) else {
            return Ok(start);
        };
        self.backend.follow(&path.trajectory)?;
        self.refresh_held();
        op.note = Some(format!(
            "backed {:.0} cm out of contact with {} first",
            ESCAPE_LIFT * 100.0,
            touching.join(", ")
        ));
        Ok(self.backend.joints())
    }

    /// Objects a motion's target expression refers to: the ones it may touch at the end.
    fn involved(call: &CallExpr, env: &BTreeMap<String, Val>, out: &mut Vec<String>) {
        for arg in &call.args {
            match &arg.expr {
                Expr::Call(c) => Self::involved(c, env, out),
                Expr::Value(v) => {
                    if let ValueKind::Ident(n) = &v.kind
                        && let Some(Val::Object(o)) = env.get(n)
                    {
                        out.push(o.clone());
                    }
                }
            }
        }
    }

    fn perform(
        &mut self,
        def: &SkillDef,
        call: &CallExpr,
        sig: &CoreSig,
        args: &[Val],
        env: &BTreeMap<String, Val>,
        checks: &mut Vec<(String, String, Option<String>)>,
    ) -> Result<OpTrace, Failure> {
        let mut op = OpTrace {
            op: sig.name.to_string(),
            from: def.name.to_string(),
            target: None,
            joints: None,
            waypoints: None,
            duration_s: None,
            gripper: None,
            note: None,
        };
        let arg = |i: usize| args.get(i).cloned().unwrap_or(Val::Absent);
        match sig.name {
            "locate" | "estimate_region" => {
                let o = self.object(&arg(0))?;
                if let Some((position, yaw)) = self.backend.locate(&o.id)
                    && let Some(b) = self.belief.objects.get_mut(&o.id)
                {
                    b.position = position;
                    b.yaw = yaw;
                    op.note = Some(format!(
                        "{} at ({:.3}, {:.3}, {:.3})",
                        o.id, position.x, position.y, position.z
                    ));
                }
            }
            "set_grasp_point" => {
                let o = self.object(&arg(0))?;
                self.belief.grasps.entry(o.id.clone()).or_default().point = Vector3::zeros();
                op.note = Some(format!("grasp point of {} at its centre", o.id));
            }
            "set_approach" => {
                let o = self.object(&arg(0))?;
                let dir = arg(1)
                    .word()
                    .and_then(Approach::from_word)
                    .unwrap_or(Approach::Top);
                self.belief.grasps.entry(o.id.clone()).or_default().approach = dir;
                op.note = Some(format!("approach {} from {}", o.id, dir.as_str()));
            }
            "set_opening" => {
                let w = arg(0).scalar().unwrap_or(geometry::MAX_OPENING);
                self.belief.next_opening = Some(w);
                op.gripper = Some(round4(w));
            }
            "set_place_offset" => {
                let t = self.object(&arg(0))?;
                let v = Vector3::new(
                    arg(1).scalar().unwrap_or(0.0),
                    arg(2).scalar().unwrap_or(0.0),
                    arg(3).scalar().unwrap_or(0.0),
                );
                self.belief.place_offsets.insert(t.id.clone(), v);
            }
            "move_to" | "move_linear" => {
                let target = arg(0).pose().ok_or_else(|| Failure {
                    kind: ErrorKind::InvalidState,
                    message: format!("`{}` needs a pose", sig.name),
                })?;
                op.target = Some(PoseOut::from(&target));
                let start = self.backend.joints();
                let linear = sig.name == "move_linear";
                let mut ignore = Vec::new();
                if linear {
                    // Approach and retreat lines end in contact with what they aim at, and may
                    // start in contact with what they leave.
                    if let Some(Expr::Call(c)) = call.args.first().map(|a| &a.expr) {
                        Self::involved(c, env, &mut ignore);
                    }
                    let world = self.collision_world(&[])?;
                    ignore.extend(world.contacts(&start).into_iter().map(|c| c.other));
                }
                let mut start = start;
                if !linear {
                    start = self.escape_contact(start, &mut op)?;
                }
                let world = self.collision_world(&ignore)?;
                let planner = Planner::new(&world, self.options.clone());
                let what = if linear {
                    "the straight-line motion"
                } else {
                    "the motion"
                };
                let path = if linear {
                    planner.move_linear(&start, &target)
                } else {
                    planner.plan_to_pose(&start, &target)
                }
                .map_err(|e| {
                    plan_failure(
                        &e,
                        &format!("{what} of `{}` to {}", def.name, describe_pose(&target)),
                    )
                })?;
                op.waypoints = Some(path.waypoints.len());
                op.duration_s = Some(round4(path.trajectory.duration()));
                op.joints = path
                    .waypoints
                    .last()
                    .map(|q| q.iter().map(|v| round4(*v)).collect());
                self.backend.follow(&path.trajectory)?;
                self.refresh_held();
            }
            "set_gripper" => {
                self.backend
                    .set_gripper(arg(0).scalar().unwrap_or(geometry::MAX_OPENING));
                op.gripper = Some(round4(self.backend.gripper_width()));
            }
            "open_gripper" => {
                self.backend.open_gripper();
                if let Some((id, _)) = self.belief.held.take()
                    && let Some((position, yaw)) = self.backend.locate(&id)
                    && let Some(b) = self.belief.objects.get_mut(&id)
                {
                    b.position = position;
                    b.yaw = yaw;
                    op.note = Some(format!("released {id}"));
                }
                op.gripper = Some(round4(self.backend.gripper_width()));
            }
            "close_gripper" => {
                op.gripper = Some(round4(self.backend.close_gripper()));
            }
            "grasp" => {
                let o = self.object(&arg(0))?;
                // After a grasp the next approach opens to the object's own width again.
                self.belief.next_opening = None;
                self.backend.grasp(&o)?;
                let tcp = self.robot.fk(&self.backend.joints());
                self.belief.held = Some((o.id.clone(), o.pose().inv_mul(&tcp)));
                op.gripper = Some(round4(self.backend.gripper_width()));
                op.note = Some(format!("holding {}", o.id));
            }
            "wait" => {
                let seconds = arg(0).scalar().unwrap_or(0.0);
                self.backend.wait(seconds);
                op.duration_s = Some(round4(seconds));
            }
            "check" => {
                let kind = match arg(0) {
                    Val::Task(t) => t.as_str().to_string(),
                    other => format!("{other:?}"),
                };
                let object = arg(1).object().unwrap_or("").to_string();
                let target = arg(2).object().map(str::to_string);
                op.note = Some(format!("check {kind}"));
                checks.push((kind, object, target));
            }
            other => {
                return Err(Failure {
                    kind: ErrorKind::InvalidState,
                    message: format!("core operation `{other}` has no implementation"),
                });
            }
        }
        Ok(op)
    }

    /// Keep the held object's belief moving with the hand.
    fn refresh_held(&mut self) {
        if let Some((id, tcp_in_object)) = self.belief.held.clone() {
            let tcp = self.robot.fk(&self.backend.joints());
            let object = tcp * tcp_in_object.inverse();
            if let Some(b) = self.belief.objects.get_mut(&id) {
                b.position = object.translation.vector;
                b.yaw = object.rotation.euler_angles().2;
            }
        }
    }
}

fn describe_pose(p: &Pose) -> String {
    let t = p.translation.vector;
    format!("({:.3}, {:.3}, {:.3}) m", t.x, t.y, t.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn a_rotation_prints_one_way_whatever_the_sign_of_its_quaternion() {
        // A half turn about a horizontal axis has w = 0: both signs must print alike.
        let half_turn = UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::new(0.9915, 0.1299, 0.0)),
            std::f64::consts::PI,
        );
        let flipped = UnitQuaternion::new_unchecked(-half_turn.into_inner());
        // And nearly a half turn: w of a few 1e-6, below the printed precision, either sign.
        let nearly = |w: f64| {
            let v = Vector3::new(0.9915, 0.1299, 0.0).normalize() * (1.0 - w * w).sqrt();
            UnitQuaternion::new_normalize(nalgebra::Quaternion::new(w, v.x, v.y, v.z))
        };
        let at0 = Translation3::new(0.0, 0.0, 0.0);
        assert_eq!(
            PoseOut::from(&Pose::from_parts(at0, nearly(-2.6e-6))),
            PoseOut::from(&Pose::from_parts(at0, nearly(2.6e-6)))
        );
        let at = Translation3::new(0.1, 0.2, 0.3);
        let a = PoseOut::from(&Pose::from_parts(at, half_turn));
        let b = PoseOut::from(&Pose::from_parts(at, flipped));
        assert_eq!(a, b);
        assert!(a.quaternion[0] > 0.0, "{:?}", a.quaternion);
        // With w clearly non-zero, w is the positive one.
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.5);
        let q = PoseOut::from(&Pose::from_parts(
            at,
            UnitQuaternion::new_unchecked(-tilt.into_inner()),
        ))
        .quaternion;
        assert!(q[3] > 0.0 && q[0] > 0.0, "{q:?}");
    }
}
