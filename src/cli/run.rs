//! `vlamotor run`: a program in physics, with the task verdict and feedback.

use std::path::PathBuf;

use clap::Args;
use miette::{IntoDiagnostic, Result, miette};

use vlamotor::check::CheckOptions;
use vlamotor::exec::run::{RunOptions, run_program};
use vlamotor::fsio::{read_text, write_atomic};
use vlamotor::scene::Scene;
use vlamotor::sim::SimState;

use super::Format;
use super::common::{SkillsArgs, load_checked_program};
use super::output::{Outcome, outln, print_json};

/// Arguments of `vlamotor run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The program (`.repair` or `.json`).
    #[arg(value_name = "PROGRAM")]
    pub program: PathBuf,
    /// The scene it runs in.
    #[arg(long, value_name = "SCENE")]
    pub scene: PathBuf,
    /// Start from a saved simulator state (the end of a failed episode) instead of the scene.
    #[arg(long, value_name = "STATE")]
    pub from_state: Option<PathBuf>,
    /// Write the simulator state at the end, to continue from with `--from-state`.
    #[arg(long, value_name = "FILE")]
    pub save_state: Option<PathBuf>,
    /// Record the run as MCAP (Foxglove schemas, JSON messages: /tf, /joint_states, /gripper, /steps).
    #[arg(long, value_name = "OUT.mcap")]
    pub record: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
    #[command(flatten)]
    pub skills: SkillsArgs,
}

/// Run `vlamotor run`: check (a program that fails `check` does not run), simulate, judge.
pub fn run(args: RunArgs) -> Result<Outcome> {
    let (registry, _) = args.skills.load()?;
    let scene = Scene::from_path(&args.scene)?;
    let from_state = match &args.from_state {
        Some(p) => {
            let t = read_text(p, 16 << 20)?;
            Some(
                SimState::from_json_str(&t)
                    .map_err(|e| miette!("{}: not a simulator state: {e}", p.display()))?,
            )
        }
        None => None,
    };
    let options = CheckOptions {
        scene: Some(&scene),
        task: None,
        holding: None,
    };
    let program = load_checked_program(&args.program, &registry, &options)?;
    let record_period = args.record.as_ref().map(|_| 1.0 / 30.0);
    let run = run_program(
        &program,
        &scene,
        &registry,
        &RunOptions {
            from_state,
            record_period,
        },
    )?;
    if let Some(path) = &args.record {
        let names: Vec<String> = vlamotor::robot::Robot::panda()
            .joint_names()
            .iter()
            .map(|s| s.to_string())
            .collect();
        vlamotor::export::mcap::write(path, &run.samples, &run.steps, &names)?;
    }
    if let Some(path) = &args.save_state {
        write_atomic(path, run.final_state.to_json_string().as_bytes())?;
    }
    match args.format {
        Format::Json => print_json(&run)?,
        Format::Human => {
            for s in &run.steps {
                outln!("{:>3}. {:<28} {:?}", s.step, s.skill, s.status);
            }
            if let Some(c) = &run.checker {
                outln!(
                    "task {} of {}: final {}, any {}",
                    c.kind,
                    c.object,
                    c.success_final,
                    c.success_any
                );
                for p in &c.predicates {
                    outln!(
                        "    {:<22} {}{}",
                        p.name,
                        p.holds,
                        p.value.map(|v| format!(" ({v:.4})")).unwrap_or_default()
                    );
                }
            }
            match &run.feedback {
                None => outln!("success in {:.2} s of simulated time", run.duration_s),
                Some(f) => {
                    outln!(
                        "{} at step {}: {}",
                        f.error_signal.kind.as_str(),
                        f.error_signal.step,
                        f.error_signal.message
                    );
                    outln!(
                        "state: {}",
                        serde_json::to_string(&f.state_deviation).into_diagnostic()?
                    );
                }
            }
        }
    }
    Ok(if run.success {
        Outcome::Ok
    } else {
        Outcome::Findings
    })
}
