//! `vlamotor plan`: plan one motion in a scene and print it as JSON.

use std::path::PathBuf;

use clap::Args;
use miette::{Result, miette};
use serde_json::json;

use vlamotor::motion::{CollisionWorld, Planner, PlannerOptions};
use vlamotor::scene::Scene;

use super::output::{Outcome, print_json};
use super::paths::Paths;
use super::robot::{parse_joints, parse_pose};

/// Arguments of `plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// The scene (`*.scene.json`) whose table and objects are the obstacles.
    #[arg(long, value_name = "FILE")]
    pub scene: PathBuf,
    /// Start configuration `j1,..,j7` (default: the scene's robot joints).
    #[arg(long, value_name = "JOINTS", allow_hyphen_values = true)]
    pub from: Option<String>,
    /// Goal: `j1,..,j7` (or `joints:j1,..`), or a tip pose `pose:x,y,z,qx,qy,qz,qw`.
    #[arg(long, value_name = "JOINTS|pose:POSE", allow_hyphen_values = true)]
    pub to: String,
    /// Move the tip along a straight line to the pose goal instead of planning freely.
    #[arg(long)]
    pub linear: bool,
    /// Safety margin, metres.
    #[arg(long, default_value_t = 0.01)]
    pub margin: f64,
    /// Planner seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also print the trajectory sampled every this many seconds.
    #[arg(long, value_name = "SECONDS")]
    pub sample: Option<f64>,
}

/// Run `plan`.
pub fn run(args: PlanArgs) -> Result<Outcome> {
    Paths::new().read("--scene", Some(&args.scene)).check()?;
    if !(args.margin.is_finite() && args.margin >= 0.0) {
        return Err(miette!(
            "--margin {} must be a non-negative length in metres",
            args.margin
        ));
    }
    let scene = Scene::from_path(&args.scene)?;
    let world = CollisionWorld::from_scene(&scene, args.margin).map_err(|e| miette!("{e}"))?;
    let robot = world.robot().clone();
    let start = match &args.from {
        Some(text) => parse_joints(&robot, text, "--from")?,
        None => robot
            .check_joints(&scene.robot.start_joints())
            .map_err(|e| miette!("scene robot.joints: {e}"))?,
    };
    let mut options = PlannerOptions::default();
    options.rrt.seed = args.seed;
    let planner = Planner::new(&world, options);
    let to = args.to.trim();
    let result = if let Some(pose) = to.strip_prefix("pose:") {
        let goal = parse_pose(pose, "--to")?;
        if args.linear {
            planner.move_linear(&start, &goal)
        } else {
            planner.plan_to_pose(&start, &goal)
        }
    } else {
        if args.linear {
            return Err(miette!(
                help = "write --to pose:x,y,z,qx,qy,qz,qw",
                "--linear needs a pose goal"
            ));
        }
        let joints = to.strip_prefix("joints:").unwrap_or(to);
        let goal = parse_joints(&robot, joints, "--to")?;
        planner.plan(&start, &goal)
    };
    match result {
        Ok(path) => {
            let fine = planner.options().rrt.resolution / 4.0;
            let invalid = planner.validate(&path.waypoints, fine);
            let mut out = json!({
                "ok": true,
                "collision_free": invalid.is_none(),
                "validated_resolution_rad": fine,
                "duration_s": path.trajectory.duration(),
                "waypoints": path.waypoints.iter().map(|w| w.as_slice().to_vec()).collect::<Vec<_>>(),
                "waypoint_times_s": path.trajectory.waypoint_times(),
                "stats": path.stats,
                "ignored_pairs": world.ignored(),
            });
            if let Some(dt) = args.sample.filter(|d| d.is_finite() && *d > 0.0) {
                let n = (path.trajectory.duration() / dt).ceil() as usize;
                out["samples"] = json!(
                    (0..=n)
                        .map(|k| {
                            let t = (k as f64 * dt).min(path.trajectory.duration());
                            let p = path.trajectory.sample(t);
                            json!({"t": t, "q": p.q.as_slice(), "qd": p.qd.as_slice()})
                        })
                        .collect::<Vec<_>>()
                );
            }
            print_json(&out)?;
            Ok(if invalid.is_none() {
                Outcome::Ok
            } else {
                Outcome::Findings
            })
        }
        Err(e) => {
            print_json(
                &json!({"ok": false, "error": {"code": e.code(), "message": e.to_string()}}),
            )?;
            Ok(Outcome::Findings)
        }
    }
}
