//! `vlamotor robot ...`: kinematics for people debugging a scene.

use std::path::PathBuf;

use clap::{Args, Subcommand};
use miette::{Result, miette};
use serde_json::json;

use vlamotor::motion::bench::PoseTarget;
use vlamotor::robot::{Ik, IkOptions, JointConfig, Pose, Robot};

use super::Format;
use super::output::{Outcome, errln, outln, print_json};

/// Subcommands of `vlamotor robot`.
#[derive(Debug, Subcommand)]
pub enum RobotCommand {
    /// Forward kinematics: the tip (TCP) pose and every link pose for a configuration.
    Fk(FkArgs),
    /// Inverse kinematics: a configuration that puts the tip at a pose.
    Ik(IkArgs),
}

/// Which robot to load.
#[derive(Debug, Args)]
pub struct RobotArgs {
    /// A URDF to use instead of the embedded Franka Panda.
    #[arg(long, value_name = "FILE")]
    pub urdf: Option<PathBuf>,
    /// The tip link of the URDF (default: the Panda's TCP, or the deepest revolute chain).
    #[arg(long, value_name = "LINK")]
    pub tip: Option<String>,
}

impl RobotArgs {
    /// Load the robot.
    pub fn load(&self) -> Result<Robot> {
        match &self.urdf {
            Some(path) => Robot::from_urdf_path(path, self.tip.as_deref()).map_err(|e| {
                miette!(
                    help = "the URDF needs one root link and primitive collision shapes",
                    "{e}"
                )
            }),
            None => match &self.tip {
                Some(tip) => Robot::from_urdf_str(vlamotor::robot::PANDA_URDF, Some(tip))
                    .map_err(|e| miette!("{e}")),
                None => Ok(Robot::panda()),
            },
        }
    }
}

/// Arguments of `robot fk`.
#[derive(Debug, Args)]
pub struct FkArgs {
    /// Joint positions, comma-separated (radians), e.g. `0,-0.785,0,-2.356,0,1.571,0.785`.
    #[arg(long, value_name = "J1,..,JN", allow_hyphen_values = true)]
    pub joints: String,
    /// Gripper opening for the finger link poses, metres.
    #[arg(long, default_value_t = 0.08)]
    pub gripper: f64,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
    #[command(flatten)]
    robot: RobotArgs,
}

/// Arguments of `robot ik`.
#[derive(Debug, Args)]
pub struct IkArgs {
    /// Target tip pose `x,y,z,qx,qy,qz,qw` (metres, quaternion) in the base frame.
    #[arg(long, value_name = "X,Y,Z,QX,QY,QZ,QW", allow_hyphen_values = true)]
    pub pose: String,
    /// The current configuration: the solution nearest to it wins (default: ready pose).
    #[arg(long, value_name = "J1,..,JN", allow_hyphen_values = true)]
    pub seed_joints: Option<String>,
    /// Print up to this many distinct solutions, nearest first.
    #[arg(long, default_value_t = 1)]
    pub solutions: usize,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
    #[command(flatten)]
    robot: RobotArgs,
}

/// Parse a comma-separated list of finite numbers named `what`.
pub fn parse_numbers(text: &str, what: &str) -> Result<Vec<f64>> {
    let mut out = Vec::new();
    for (i, part) in text.split(',').enumerate() {
        let part = part.trim();
        let v: f64 = part.parse().map_err(|_| {
            miette!(
                help = "write plain decimal numbers separated by commas, e.g. 0,-0.785,0",
                "{what}: value {} `{part}` is not a number",
                i + 1
            )
        })?;
        if !v.is_finite() {
            return Err(miette!(
                "{what}: value {} is {v}, which is not a finite number",
                i + 1
            ));
        }
        out.push(v);
    }
    Ok(out)
}

/// Parse and check a joint list for `robot`.
pub fn parse_joints(robot: &Robot, text: &str, what: &str) -> Result<JointConfig> {
    let values = parse_numbers(text, what)?;
    robot.check_joints(&values).map_err(|e| {
        miette!(
            help = format!("joints in order: {}", robot.joint_names().join(", ")),
            "{what}: {e}"
        )
    })
}

/// Parse `x,y,z,qx,qy,qz,qw`.
pub fn parse_pose(text: &str, what: &str) -> Result<Pose> {
    let v = parse_numbers(text, what)?;
    if v.len() != 7 {
        return Err(miette!(
            help = "a pose is x,y,z,qx,qy,qz,qw: position in metres, then a unit quaternion",
            "{what}: expected 7 numbers, found {}",
            v.len()
        ));
    }
    PoseTarget {
        position: [v[0], v[1], v[2]],
        quaternion: [v[3], v[4], v[5], v[6]],
    }
    .to_pose()
    .map_err(|e| {
        miette!(
            help = "give finite numbers and a quaternion that is not zero, e.g. 0.4,0,0.3,1,0,0,0 (any non-zero length is normalised)",
            "{what}: {e}"
        )
    })
}

fn pose_json(p: &Pose) -> serde_json::Value {
    let t = p.translation.vector;
    let q = p.rotation.coords;
    let (r, pi, y) = p.rotation.euler_angles();
    json!({"position": [t.x, t.y, t.z], "quaternion": [q.x, q.y, q.z, q.w], "rpy": [r, pi, y]})
}

fn fk(args: FkArgs) -> Result<Outcome> {
    let robot = args.robot.load()?;
    let q = parse_joints(&robot, &args.joints, "--joints")?;
    if !args.gripper.is_finite() || args.gripper < 0.0 {
        return Err(miette!(
            "--gripper {} must be a non-negative width in metres",
            args.gripper
        ));
    }
    let tip = robot.fk(&q);
    let links = robot.link_poses(&q, args.gripper);
    match args.format {
        Format::Json => print_json(&json!({
            "robot": robot.chain().robot_name,
            "joints": q.as_slice(),
            "tip_link": robot.chain().tip_link,
            "tip": pose_json(&tip),
            "links": links.iter().map(|(n, p)| {
                let mut v = pose_json(p);
                v["name"] = json!(n);
                v
            }).collect::<Vec<_>>(),
        }))?,
        Format::Human => {
            let t = tip.translation.vector;
            let q = tip.rotation.coords;
            let (r, p, y) = tip.rotation.euler_angles();
            outln!("{} at {}", robot.chain().tip_link, robot.chain().robot_name);
            outln!("  position    {:>9.4} {:>9.4} {:>9.4} m", t.x, t.y, t.z);
            outln!(
                "  quaternion  {:>9.4} {:>9.4} {:>9.4} {:>9.4} (x y z w)",
                q.x,
                q.y,
                q.z,
                q.w
            );
            outln!("  rpy         {:>9.4} {:>9.4} {:>9.4} rad", r, p, y);
            outln!("links:");
            for (name, pose) in &links {
                let t = pose.translation.vector;
                outln!("  {name:<20} {:>9.4} {:>9.4} {:>9.4}", t.x, t.y, t.z);
            }
        }
    }
    Ok(Outcome::Ok)
}

fn ik(args: IkArgs) -> Result<Outcome> {
    let robot = args.robot.load()?;
    let target = parse_pose(&args.pose, "--pose")?;
    let seed = match &args.seed_joints {
        Some(text) => parse_joints(&robot, text, "--seed-joints")?,
        None => robot.ready_pose(),
    };
    let result =
        Ik::new(&robot).solutions(&target, &seed, &IkOptions::default(), args.solutions.max(1));
    match result {
        Ok(solutions) => {
            match args.format {
                Format::Json => print_json(&json!({
                    "ok": true,
                    "solutions": solutions.iter().map(|s| json!({
                        "joints": s.joints.as_slice(),
                        "position_error": s.position_error,
                        "orientation_error": s.orientation_error,
                        "distance_to_seed": s.distance_to_seed,
                        "method": s.method,
                    })).collect::<Vec<_>>(),
                }))?,
                Format::Human => {
                    for s in &solutions {
                        let j: Vec<String> = s.joints.iter().map(|v| format!("{v:.4}")).collect();
                        outln!("joints {}", j.join(","));
                        outln!(
                            "  error {:.2e} m, {:.2e} rad; {:.3} rad from the seed ({:?})",
                            s.position_error,
                            s.orientation_error,
                            s.distance_to_seed,
                            s.method
                        );
                    }
                }
            }
            Ok(Outcome::Ok)
        }
        Err(e) => {
            match args.format {
                Format::Json => print_json(&json!({
                    "ok": false,
                    "error": {"code": e.code(), "message": e.to_string(),
                              "residual": match &e { vlamotor::robot::IkError::Unreachable { residual } => json!(residual), _ => json!(null) }},
                }))?,
                Format::Human => errln!("error[{}]: {e}", e.code()),
            }
            Ok(Outcome::Findings)
        }
    }
}

/// Run one `robot` subcommand.
pub fn run(command: RobotCommand) -> Result<Outcome> {
    match command {
        RobotCommand::Fk(args) => fk(args),
        RobotCommand::Ik(args) => ik(args),
    }
}
