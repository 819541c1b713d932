//! Benchmark problems and runners for `vlamotor bench ik|plan` and the criterion benches.
//!
//! Problem files are JSON arrays. IK: `{"position": [x,y,z], "quaternion": [qx,qy,qz,qw]}`
//! tip targets in the base frame. Planning: `{"scene": SCENE | "path", "start": [7 joints],
//! "goal": [7 joints] | {"position", "quaternion"}}`. Generators are deterministic for a
//! seed, so a problem file can be regenerated instead of committed.

use std::path::Path;
use std::time::Instant;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::collision::CollisionWorld;
use super::planner::{Planner, PlannerOptions};
use crate::rng::SplitMix64 as Rng;
use crate::robot::{Ik, IkOptions, JointConfig, Pose, Robot};
use crate::scene::Scene;

/// A tip pose target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PoseTarget {
    /// Position, metres, base frame.
    pub position: [f64; 3],
    /// Orientation quaternion `[qx, qy, qz, qw]` (normalised on use).
    pub quaternion: [f64; 4],
}

impl PoseTarget {
    /// The pose, or why it is not one (non-finite numbers, zero quaternion).
    pub fn to_pose(&self) -> Result<Pose, String> {
        crate::robot::pose_from_parts(self.position, self.quaternion).map_err(|e| e.to_string())
    }

    /// The target for `pose`.
    pub fn from_pose(pose: &Pose) -> PoseTarget {
        let c = pose.rotation.coords;
        let t = pose.translation.vector;
        PoseTarget {
            position: [t.x, t.y, t.z],
            quaternion: [c.x, c.y, c.z, c.w],
        }
    }
}

/// A planning goal: a configuration or a tip pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(untagged)]
pub enum Goal {
    /// Joint positions.
    Joints(Vec<f64>),
    /// A tip pose.
    Pose(PoseTarget),
}

/// One planning problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanProblem {
    /// The scene, inline or as a path relative to the problem file.
    #[schemars(with = "SceneOrPath")]
    pub scene: serde_json::Value,
    /// Start configuration.
    pub start: Vec<f64>,
    /// Goal.
    pub goal: Goal,
}

/// What a problem's `scene` may hold, for its JSON Schema only (the field stays a
/// `serde_json::Value` because a path is resolved against the problem file later).
#[derive(schemars::JsonSchema)]
#[serde(untagged)]
#[allow(dead_code)] // never built: it only describes the field
enum SceneOrPath {
    /// The scene itself.
    Scene(Box<crate::scene::Scene>),
    /// A scene file, relative to the problem file.
    Path(String),
}

/// Summary of a benchmark run.
#[derive(Debug, Clone, Serialize)]
pub struct BenchSummary {
    /// Problems run.
    pub n: usize,
    /// Problems solved.
    pub solved: usize,
    /// `solved / n`.
    pub success_rate: f64,
    /// Mean time per problem, microseconds (all problems).
    pub mean_us: f64,
    /// Median time per problem, microseconds.
    pub median_us: f64,
    /// 99th percentile, microseconds.
    pub p99_us: f64,
    /// For planning: solved paths that pass the finer validation (the exact capsule model
    /// at a quarter of the planning resolution).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub valid_paths: Option<usize>,
    /// For planning: problems whose direct edge was blocked, so RRT-Connect had to search.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub searched: Option<usize>,
    /// For planning: mean time of one `is_free` check of a uniformly random configuration in
    /// the problems' scenes, microseconds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collision_check_us: Option<f64>,
    /// As `collision_check_us`, over the collision-free configurations only: every pair is
    /// examined, the worst case of the check.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collision_check_free_us: Option<f64>,
    /// Per-problem failure messages (problem index, message), at most 20.
    pub failures: Vec<(usize, String)>,
}

fn summarize(
    times: &mut [f64],
    solved: usize,
    failures: Vec<(usize, String)>,
    valid: Option<usize>,
    searched: Option<usize>,
) -> BenchSummary {
    let n = times.len();
    times.sort_by(f64::total_cmp);
    let pick = |q: f64| {
        if n == 0 {
            0.0
        } else {
            times[((n - 1) as f64 * q).round() as usize]
        }
    };
    BenchSummary {
        n,
        solved,
        success_rate: if n == 0 {
            0.0
        } else {
            solved as f64 / n as f64
        },
        mean_us: if n == 0 {
            0.0
        } else {
            times.iter().sum::<f64>() / n as f64
        },
        median_us: pick(0.5),
        p99_us: pick(0.99),
        valid_paths: valid,
        searched,
        collision_check_us: None,
        collision_check_free_us: None,
        failures: failures.into_iter().take(20).collect(),
    }
}

/// `n` reachable tip poses: FK of uniformly random in-limit configurations.
pub fn random_ik_problems(robot: &Robot, n: usize, seed: u64) -> Vec<PoseTarget> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            let q = JointConfig::from_iterator(
                robot.dof(),
                robot.limits().iter().map(|l| rng.uniform(l.lower, l.upper)),
            );
            PoseTarget::from_pose(&robot.fk(&q))
        })
        .collect()
}

/// Solve every target from `seed` (the ready pose by default), timing each solve.
pub fn run_ik(
    robot: &Robot,
    targets: &[Pose],
    seed: &JointConfig,
    options: &IkOptions,
) -> BenchSummary {
    let ik = Ik::new(robot);
    let mut times = Vec::with_capacity(targets.len());
    let mut solved = 0;
    let mut failures = Vec::new();
    for (i, target) in targets.iter().enumerate() {
        let t = Instant::now();
        let result = ik.solve(target, seed, options);
        times.push(t.elapsed().as_secs_f64() * 1e6);
        match result {
            Ok(_) => solved += 1,
            Err(e) => failures.push((i, e.to_string())),
        }
    }
    summarize(&mut times, solved, failures, None, None)
}

/// A loaded planning problem.
pub struct LoadedProblem {
    /// The collision world of its scene.
    pub world: CollisionWorld,
    /// Start configuration.
    pub start: JointConfig,
    /// Goal.
    pub goal: Goal,
}

/// Load a problem's scene (inline or a path relative to `base_dir`) and check its numbers.
pub fn load_problem(
    problem: &PlanProblem,
    index: usize,
    base_dir: &Path,
    margin: f64,
) -> Result<LoadedProblem, String> {
    let scene = match &problem.scene {
        serde_json::Value::String(path) => {
            Scene::from_path(&base_dir.join(path)).map_err(|e| e.to_string())?
        }
        value => {
            let mut scene = Scene::from_json_str(&value.to_string(), &format!("problem {index}"))
                .map_err(|e| e.to_string())?;
            scene.resolve_paths(base_dir);
            scene
        }
    };
    let world = CollisionWorld::from_scene(&scene, margin).map_err(|e| e.to_string())?;
    let start = world
        .robot()
        .check_joints(&problem.start)
        .map_err(|e| format!("start: {e}"))?;
    match &problem.goal {
        Goal::Joints(q) => {
            world
                .robot()
                .check_joints(q)
                .map_err(|e| format!("goal: {e}"))?;
        }
        Goal::Pose(p) => {
            p.to_pose().map_err(|e| format!("goal: {e}"))?;
        }
    }
    Ok(LoadedProblem {
        world,
        start,
        goal: problem.goal.clone(),
    })
}

/// Plan every problem, timing each query and validating each path at a quarter of the
/// planning resolution.
pub fn run_plan(problems: &[LoadedProblem], options: &PlannerOptions) -> BenchSummary {
    let mut times = Vec::with_capacity(problems.len());
    let mut solved = 0;
    let mut valid = 0;
    let mut searched = 0;
    let mut failures = Vec::new();
    for (i, p) in problems.iter().enumerate() {
        let planner = Planner::new(&p.world, options.clone());
        let t = Instant::now();
        let result = match &p.goal {
            Goal::Joints(q) => planner.plan(&p.start, &JointConfig::from_row_slice(q)),
            Goal::Pose(target) => match target.to_pose() {
                Ok(pose) => planner.plan_to_pose(&p.start, &pose),
                Err(e) => {
                    failures.push((i, e));
                    times.push(0.0);
                    continue;
                }
            },
        };
        times.push(t.elapsed().as_secs_f64() * 1e6);
        match result {
            Ok(path) => {
                solved += 1;
                searched += usize::from(path.stats.iterations > 0);
                match planner.validate(&path.waypoints, options.rrt.resolution / 4.0) {
                    None => valid += 1,
                    Some((k, c)) => failures.push((i, invalid_path(k, c.as_ref()))),
                }
            }
            Err(e) => failures.push((i, e.to_string())),
        }
    }
    let mut summary = summarize(&mut times, solved, failures, Some(valid), Some(searched));
    let (all, free) = collision_check_us(problems, 1000);
    summary.collision_check_us = Some(all);
    summary.collision_check_free_us = Some(free);
    summary
}

/// Why a planned path failed re-validation, as a sentence.
fn invalid_path(segment: usize, contact: Option<&super::collision::Contact>) -> String {
    match contact {
        Some(c) => format!("the path is not valid on segment {segment}: {c}"),
        None => format!(
            "the path is not valid on segment {segment} (between the re-checked configurations)"
        ),
    }
}

/// Mean microseconds of one collision check of a random configuration, over `per_scene`
/// configurations in each problem's scene: (all configurations, collision-free ones only).
pub fn collision_check_us(problems: &[LoadedProblem], per_scene: usize) -> (f64, f64) {
    let mut rng = Rng::new(99);
    let mut total = 0.0;
    let mut count = 0usize;
    let mut free = 0usize;
    let (mut free_total, mut free_count) = (0.0, 0usize);
    for p in problems {
        let robot = p.world.robot();
        let qs: Vec<JointConfig> = (0..per_scene)
            .map(|_| {
                JointConfig::from_iterator(
                    robot.dof(),
                    robot.limits().iter().map(|l| rng.uniform(l.lower, l.upper)),
                )
            })
            .collect();
        let t = Instant::now();
        for q in &qs {
            free += usize::from(p.world.is_free(q));
        }
        total += t.elapsed().as_secs_f64() * 1e6;
        count += qs.len();
        let free_qs: Vec<&JointConfig> = qs.iter().filter(|q| p.world.is_free(q)).collect();
        let t = Instant::now();
        for q in &free_qs {
            free += usize::from(p.world.is_free(q));
        }
        free_total += t.elapsed().as_secs_f64() * 1e6;
        free_count += free_qs.len();
    }
    // `free` keeps the checks from being optimised away.
    std::hint::black_box(free);
    let mean = |t: f64, n: usize| if n == 0 { 0.0 } else { t / n as f64 };
    (mean(total, count), mean(free_total, free_count))
}

/// Clearance the generator demands of every start and goal configuration, metres, so the
/// problems stay feasible for planning margins up to this value.
pub const GENERATOR_MARGIN: f64 = 0.01;

/// Gripper-down orientation with the fingers across yaw `yaw`.
fn down(yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

/// `n` tabletop pre-grasp problems. The target object stands on one side of the table among
/// distractor boxes; a fixed wall separates it from the other side, and a shelf (a plank on
/// two boards) stands beside it half of the time. The start is the ready pose (one problem in
/// three) or a pre-grasp pose on the other side of the wall, so most motions must pass over
/// or around it. The goal is the gripper 8 cm above the target's top, pointing down, across
/// the object's yaw. Problems whose start or goal has no IK solution with
/// [`GENERATOR_MARGIN`] of clearance are redrawn, so every problem is feasible.
pub fn tabletop_problems(n: usize, seed: u64) -> Vec<PlanProblem> {
    let robot = Robot::panda();
    let ik = Ik::new(&robot);
    let ready = robot.ready_pose();
    let mut rng = Rng::new(seed);
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let mut objects = Vec::new();
        let side = if rng.next_f64() < 0.5 { 1.0 } else { -1.0 };
        let target_yaw = rng.uniform(-0.8, 0.8);
        let (tx, ty) = (rng.uniform(0.35, 0.65), side * rng.uniform(0.15, 0.4));
        let cylinder = rng.next_f64() < 0.4;
        let height = rng.uniform(0.04, 0.14);
        let target_shape = if cylinder {
            serde_json::json!({"cylinder": {"radius": rng.uniform(0.025, 0.04), "height": height}})
        } else {
            let s = rng.uniform(0.04, 0.07);
            serde_json::json!({"box": {"size": [s, rng.uniform(0.04, 0.07), height]}})
        };
        objects.push(serde_json::json!({
            "id": "target", "kind": if cylinder { "can" } else { "box" }, "shape": target_shape,
            "pose": {"position": [tx, ty, height / 2.0], "yaw": target_yaw}, "mass": 0.2
        }));
        // Distractors at least 12 cm from the target and 8 cm from the wall.
        let count = 1 + rng.below(3);
        let mut placed = 0;
        while placed < count {
            let (x, y) = (rng.uniform(0.3, 0.75), rng.uniform(-0.45, 0.45));
            if (x - tx).hypot(y - ty) < 0.12 || y.abs() < 0.08 {
                continue;
            }
            let (sx, sy, sz) = (
                rng.uniform(0.04, 0.12),
                rng.uniform(0.04, 0.12),
                rng.uniform(0.04, 0.25),
            );
            objects.push(serde_json::json!({
                "id": format!("box{placed}"), "kind": "box",
                "shape": {"box": {"size": [sx, sy, sz]}},
                "pose": {"position": [x, y, sz / 2.0], "yaw": rng.uniform(-3.1, 3.1)}, "mass": 0.3
            }));
            placed += 1;
        }
        // The dividing wall along x at y = 0.
        let wall_h = rng.uniform(0.3, 0.6);
        let wall_len = rng.uniform(0.25, 0.5);
        objects.push(serde_json::json!({
            "id": "wall", "kind": "wall", "fixed": true,
            "shape": {"box": {"size": [wall_len, 0.02, wall_h]}},
            "pose": {"position": [rng.uniform(0.45, 0.6), 0.0, wall_h / 2.0]}
        }));
        // Sometimes a shelf beside the target, further out.
        if rng.next_f64() < 0.5 {
            let (sx, sy) = (
                tx + rng.uniform(-0.05, 0.1),
                ty + side * rng.uniform(0.22, 0.3),
            );
            let top = rng.uniform(0.25, 0.4);
            objects.push(serde_json::json!({
                "id": "shelf_top", "kind": "shelf", "fixed": true,
                "shape": {"box": {"size": [0.3, 0.25, 0.02]}},
                "pose": {"position": [sx, sy, top]}
            }));
            for (k, dx) in [-0.14, 0.14].iter().enumerate() {
                objects.push(serde_json::json!({
                    "id": format!("shelf_side{k}"), "kind": "shelf", "fixed": true,
                    "shape": {"box": {"size": [0.02, 0.25, top]}},
                    "pose": {"position": [sx + dx, sy, top / 2.0]}
                }));
            }
        }
        let scene = serde_json::json!({"format": 1, "objects": objects});
        let Ok(parsed) = Scene::from_json_str(&scene.to_string(), "generated") else {
            continue;
        };
        let Ok(world) = CollisionWorld::from_scene(&parsed, GENERATOR_MARGIN) else {
            continue;
        };
        let free_solution = |pose: &Pose| {
            ik.solutions(pose, &ready, &IkOptions::default(), 8)
                .ok()
                .and_then(|s| s.into_iter().map(|s| s.joints).find(|q| world.is_free(q)))
        };
        let goal =
            Isometry3::from_parts(Translation3::new(tx, ty, height + 0.08), down(target_yaw));
        if free_solution(&goal).is_none() {
            continue;
        }
        let start = if rng.next_f64() < 1.0 / 3.0 {
            ready.clone()
        } else {
            let (x, y, z) = (
                rng.uniform(0.35, 0.65),
                -side * rng.uniform(0.15, 0.4),
                rng.uniform(0.1, 0.3),
            );
            match free_solution(&Isometry3::from_parts(
                Translation3::new(x, y, z),
                down(rng.uniform(-1.0, 1.0)),
            )) {
                Some(q) => q,
                None => continue,
            }
        };
        if !world.is_free(&start) {
            continue;
        }
        out.push(PlanProblem {
            scene,
            start: start.iter().copied().collect(),
            goal: Goal::Pose(PoseTarget::from_pose(&goal)),
        });
    }
    out
}
