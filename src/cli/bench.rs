//! `vlamotor bench ...`: IK and planning benchmarks on problem files, render frame times,
//! test selection on synthetic latents (`bench_select`), whole runs in physics
//! (`bench_run`), and policy clients and campaigns (`bench_policy`).

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use miette::{IntoDiagnostic, Result, miette};

use vlamotor::motion::PlannerOptions;
use vlamotor::motion::bench::{
    BenchSummary, PlanProblem, PoseTarget, load_problem, random_ik_problems, run_ik, run_plan,
    tabletop_problems,
};
use vlamotor::robot::{IkOptions, Robot};

use super::Format;
use super::output::{Outcome, errln, outln, print_json};
use super::paths::Paths;

/// Subcommands of `vlamotor bench`.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Inverse kinematics on random reachable poses or a problem file.
    Ik(BenchIkArgs),
    /// Motion planning on a problem file.
    Plan(BenchPlanArgs),
    /// Frame time of the renderer (RGB + depth + segmentation).
    Render(super::render::BenchRenderArgs),
    /// Exact nearest-neighbour search and test selection on random latents.
    Select(super::bench_select::BenchSelectArgs),
    /// Check, ground and simulate a program end to end: wall time per run, real-time factor.
    Run(super::bench_run::BenchRunArgs),
    /// A policy client's overhead per control step: render, encode, round trip, decode.
    Client(super::bench_policy::BenchClientArgs),
    /// Episodes per second over a pool, for each number of parallel workers.
    Episodes(super::bench_policy::BenchEpisodesArgs),
}

/// Arguments of `bench ik`.
#[derive(Debug, Args)]
pub struct BenchIkArgs {
    /// Number of random reachable poses (FK of uniform in-limit configurations).
    #[arg(long, default_value_t = 10_000)]
    pub n: usize,
    /// Seed of the random poses.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// A JSON array of `{"position", "quaternion"}` targets instead of random poses.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["n", "seed"])]
    pub problems: Option<PathBuf>,
    /// Write the random targets to FILE (for anchors on the same problems) and exit.
    #[arg(long, value_name = "FILE")]
    pub write_problems: Option<PathBuf>,
    /// Disable the closed-form Panda solver (damped least squares only).
    #[arg(long)]
    pub numeric_only: bool,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// Arguments of `bench plan`.
#[derive(Debug, Args)]
pub struct BenchPlanArgs {
    /// A JSON array of `{"scene", "start", "goal"}` problems.
    #[arg(long, value_name = "FILE", required_unless_present = "write_problems")]
    pub problems: Option<PathBuf>,
    /// Generate `--n` tabletop pre-grasp problems into FILE and exit.
    #[arg(long, value_name = "FILE")]
    pub write_problems: Option<PathBuf>,
    /// Number of problems to generate.
    #[arg(long, default_value_t = 100)]
    pub n: usize,
    /// Seed of the generator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Safety margin, metres.
    #[arg(long, default_value_t = 0.0)]
    pub margin: f64,
    /// Seed of the planner (RRT sampling and shortcuts).
    #[arg(long, default_value_t = 1)]
    pub planner_seed: u64,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// Most bytes a problems file may have (100 000 problems of a few hundred bytes each).
const MAX_PROBLEMS_BYTES: u64 = 64 << 20;

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = vlamotor::fsio::read_text(path, MAX_PROBLEMS_BYTES)?;
    serde_json::from_str(&text).map_err(|e| miette!("{}: {e}", path.display()))
}

fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).into_diagnostic()?;
    Ok(vlamotor::fsio::write_atomic(
        path,
        (text + "\n").as_bytes(),
    )?)
}

fn report(what: &str, summary: &BenchSummary, format: Format) -> Result<Outcome> {
    match format {
        Format::Json => print_json(summary)?,
        Format::Human => {
            outln!(
                "{what}: {}/{} solved ({:.2} %), mean {:.1} µs, median {:.1} µs, p99 {:.1} µs",
                summary.solved,
                summary.n,
                summary.success_rate * 100.0,
                summary.mean_us,
                summary.median_us,
                summary.p99_us
            );
            if let Some(v) = summary.valid_paths {
                outln!(
                    "  {v}/{} paths valid under the exact capsule model at 1/4 resolution",
                    summary.solved
                );
            }
            if let Some(c) = summary.collision_check_us {
                outln!(
                    "  one collision check: {c:.2} µs (random configurations), {:.2} µs (collision-free ones)",
                    summary.collision_check_free_us.unwrap_or(0.0)
                );
            }
            if let Some(s) = summary.searched {
                outln!("  {s} problems needed a search (direct edge blocked)");
            }
            for (i, f) in &summary.failures {
                outln!("  problem {i}: {f}");
            }
        }
    }
    let valid = summary.valid_paths.is_none_or(|v| v == summary.solved);
    Ok(if summary.solved == summary.n && valid {
        Outcome::Ok
    } else {
        Outcome::Findings
    })
}

fn ik(args: BenchIkArgs) -> Result<Outcome> {
    Paths::new()
        .read("--problems", args.problems.as_deref())
        .write("--write-problems", args.write_problems.as_deref())
        .check()?;
    let robot = Robot::panda();
    let targets = match &args.problems {
        Some(path) => read_json::<Vec<PoseTarget>>(path)?,
        None => random_ik_problems(&robot, args.n, args.seed),
    };
    if let Some(path) = &args.write_problems {
        write_json(path, &targets)?;
        errln!("wrote {} targets to {}", targets.len(), path.display());
        return Ok(Outcome::Ok);
    }
    let poses = targets
        .iter()
        .enumerate()
        .map(|(i, t)| t.to_pose().map_err(|e| miette!("problem {i}: {e}")))
        .collect::<Result<Vec<_>>>()?;
    let options = IkOptions {
        use_analytic: !args.numeric_only,
        ..IkOptions::default()
    };
    let summary = run_ik(&robot, &poses, &robot.ready_pose(), &options);
    report("ik", &summary, args.format)
}

fn plan(args: BenchPlanArgs) -> Result<Outcome> {
    Paths::new()
        .read("--problems", args.problems.as_deref())
        .write("--write-problems", args.write_problems.as_deref())
        .check()?;
    if let Some(path) = &args.write_problems {
        let problems = tabletop_problems(args.n, args.seed);
        write_json(path, &problems)?;
        errln!("wrote {} problems to {}", problems.len(), path.display());
        return Ok(Outcome::Ok);
    }
    let Some(path) = &args.problems else {
        return Err(miette!(
            "give --problems FILE (or --write-problems FILE to generate)"
        ));
    };
    if !(args.margin.is_finite() && args.margin >= 0.0) {
        return Err(miette!(
            "--margin {} must be a non-negative length in metres",
            args.margin
        ));
    }
    let problems: Vec<PlanProblem> = read_json(path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let loaded = problems
        .iter()
        .enumerate()
        .map(|(i, p)| {
            load_problem(p, i, base, args.margin).map_err(|e| miette!("problem {i}: {e}"))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut options = PlannerOptions::default();
    options.rrt.seed = args.planner_seed;
    let summary = run_plan(&loaded, &options);
    report("plan", &summary, args.format)
}

/// Run one `bench` subcommand.
pub fn run(command: BenchCommand) -> Result<Outcome> {
    match command {
        BenchCommand::Ik(args) => ik(args),
        BenchCommand::Plan(args) => plan(args),
        BenchCommand::Render(args) => super::render::bench(args),
        BenchCommand::Select(args) => super::bench_select::run(args),
        BenchCommand::Run(args) => super::bench_run::run(args),
        BenchCommand::Client(args) => super::bench_policy::run_client(args),
        BenchCommand::Episodes(args) => super::bench_policy::run_episodes(args),
    }
}
