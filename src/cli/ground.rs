//! `vlamotor ground`: the deterministic grounded plan of a program in a scene.

use std::path::PathBuf;

use clap::Args;
use miette::{Result, miette};

use vlamotor::exec::belief::Belief;
use vlamotor::exec::{Interpreter, KinematicBackend};
use vlamotor::robot::Robot;
use vlamotor::scene::Scene;

use super::common::{SkillsArgs, load_checked_program};
use super::output::{Outcome, print_json};
use super::paths::Paths;

/// Arguments of `vlamotor ground`.
#[derive(Debug, Args)]
pub struct GroundArgs {
    /// The program (`.repair` or `.json`).
    #[arg(value_name = "PROGRAM")]
    pub program: PathBuf,
    /// The scene it runs in.
    #[arg(long, value_name = "SCENE")]
    pub scene: PathBuf,
    /// The object the hand holds at the start.
    #[arg(long, value_name = "OBJECT")]
    pub holding: Option<String>,
    #[command(flatten)]
    pub skills: SkillsArgs,
}

/// Run `vlamotor ground`: check, then plan every step kinematically and print the plan as JSON.
pub fn run(args: GroundArgs) -> Result<Outcome> {
    Paths::new()
        .read("PROGRAM", Some(&args.program))
        .read("--scene", Some(&args.scene))
        .read_dirs("--skills", &args.skills.dirs)
        .check()?;
    let (registry, _) = args.skills.load()?;
    let scene = Scene::from_path(&args.scene)?;
    let origin = args.scene.display().to_string();
    // `ground` prints JSON only: its findings go into the trace's `scene_warnings`, and on
    // stderr too, since people read what it refuses.
    let found = super::scene_checks::findings(&scene, &origin, super::Format::Human);
    super::scene_checks::refuse_errors(&found, &origin)?;
    let options = vlamotor::check::CheckOptions {
        scene: Some(&scene),
        task: None,
        holding: args.holding.as_deref(),
    };
    let program = load_checked_program(&args.program, &registry, &options)?;
    if args.holding.is_some() {
        return Err(miette!(
            "--holding is checked, but grounding from a held object needs a saved simulator state"
        ));
    }
    let robot = Robot::for_scene(&scene).map_err(|e| {
        miette!(
            help = "the scene's robot.urdf is read relative to the scene file",
            "{e}"
        )
    })?;
    let q = nalgebra::DVector::from_row_slice(&scene.robot.start_joints());
    let objects = Belief::from_scene(&scene).objects.into_values().collect();
    let backend = KinematicBackend::new(robot.clone(), q, objects);
    let mut interpreter = Interpreter::new(&registry, &scene, robot, backend);
    let trace = interpreter.run(&program);
    let mut value = serde_json::to_value(&trace).map_err(|e| miette!("{e}"))?;
    if let Some(map) = value.as_object_mut() {
        map.insert(
            "scene_warnings".into(),
            super::scene_checks::to_json(&found),
        );
    }
    print_json(&value)?;
    Ok(if trace.error.is_some() {
        Outcome::Findings
    } else {
        Outcome::Ok
    })
}
