//! `vlamotor pipeline`: the whole loop into one work folder, and its report.
//!
//! The stages and their folders are `vlamotor::pipeline`'s; this module turns the flags
//! into its options, shows each stage's progress and prints where the report is.

use std::num::NonZeroUsize;
use std::path::PathBuf;

use clap::Args;
use miette::{Result, miette};

use vlamotor::pipeline::{Event, PipelineOptions, STAGES, StageAction, run_pipeline};
use vlamotor::select::Budget;

use super::Format;
use super::common::SkillsArgs;
use super::generate::TaskArg;
use super::output::{Outcome, errln, outln, print_json};
use super::progress::Progress;
use super::repair::PlannerArgs;
use super::test::PolicyArgs;

/// Arguments of `vlamotor pipeline`.
#[derive(Debug, Args)]
pub struct PipelineArgs {
    /// The work folder: one folder per stage, then `report.html` and `report.json`.
    #[arg(short, long, value_name = "WORK")]
    pub output: PathBuf,
    /// Small pools (40 demonstrations, 100 candidates, 100 unseen cases): minutes on two
    /// cores. Without it: 600, 400 and 400.
    #[arg(long)]
    pub quick: bool,
    /// Narrow demonstration cases per task (default: 10 with --quick, else 150).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub train_count: Option<u32>,
    /// Wide candidate cases per task (default: 25 with --quick, else 100).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub pool_count: Option<u32>,
    /// Wide unseen cases per task for the test after fine-tuning (default: as the pool).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub unseen_count: Option<u32>,
    /// Seeds per strategy when the strategies are compared (default: 5 with --quick, else 10).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub repeats: Option<u32>,
    /// The tasks, comma-separated, or `all`.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "all")]
    pub tasks: Vec<TaskArg>,
    /// Seed of the candidate pool (the unseen pool uses SEED + 1).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Tests selected per task: a count or a percentage of the task's candidates.
    #[arg(long, default_value = "25%", value_parser = parse_budget)]
    pub budget: Budget,
    /// Episodes run in parallel in the test stages.
    #[arg(long, value_name = "N", default_value = "1")]
    pub jobs: NonZeroUsize,
    /// A policy server's training set (`latents.npy`, `actions.npy`, `meta.json`), which
    /// selection measures candidates against; the built-in policy's is made from the demos.
    #[arg(long, value_name = "DS")]
    pub train_set: Option<PathBuf>,
    /// Train the built-in policy from scratch on the demonstrations for N epochs instead of
    /// using its embedded weights.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub train_epochs: Option<u32>,
    /// Stop after this stage (e.g. `pool`, to run the `runs` stage as a Slurm array of
    /// `vlamotor test WORK/pool -o WORK/runs`), then run the same command without it.
    #[arg(long, value_name = "STAGE", value_parser = parse_stage)]
    pub stop_after: Option<&'static str>,
    /// Repaired failures shown in full in the report.
    #[arg(long, value_name = "N", default_value_t = 3, value_parser = clap::value_parser!(u32).range(0..=50))]
    pub examples: u32,
    /// The policy under test.
    #[command(flatten)]
    pub policy: PolicyArgs,
    /// Who writes the repairs.
    #[command(flatten)]
    pub planner: PlannerArgs,
    /// Seconds a planner model's request may take.
    #[arg(long, value_name = "S", default_value_t = 120.0)]
    pub planner_timeout: f64,
    /// Retries of a planner model's request after a 429, a 5xx or a timeout.
    #[arg(long, value_name = "N", default_value_t = 3)]
    pub planner_retries: u32,
    /// What to print on stdout when done.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
    #[command(flatten)]
    pub skills: SkillsArgs,
}

fn parse_stage(s: &str) -> std::result::Result<&'static str, String> {
    STAGES
        .iter()
        .find(|stage| **stage == s)
        .copied()
        .ok_or_else(|| format!("`{s}` is not a stage: {}", STAGES.join(", ")))
}

fn parse_budget(s: &str) -> std::result::Result<Budget, String> {
    s.parse()
}

/// Run `vlamotor pipeline`.
pub fn run(args: PipelineArgs) -> Result<Outcome> {
    if args.policy.weights.is_some() {
        return Err(miette!(
            help = "the pipeline uses the embedded weights, or trains its own with --train-epochs",
            "--weights is not a pipeline flag"
        ));
    }
    super::paths::Paths::new()
        .write_dir("-o", Some(&args.output))
        .read_dir("--train-set", args.train_set.as_deref())
        .read_dir("--prompts", args.planner.prompts.as_deref())
        .read_dirs("--skills", &args.skills.dirs)
        .check()?;
    let (registry, _) = args.skills.load()?;
    let mut planner = args
        .planner
        .build(args.planner_timeout, args.planner_retries)?;
    let mut options = PipelineOptions::new(args.quick);
    options.seed = args.seed;
    let sizes = &mut options.sizes;
    if let Some(n) = args.train_count {
        sizes.train_per_task = n as usize;
    }
    if let Some(n) = args.pool_count {
        sizes.pool_per_task = n as usize;
        sizes.unseen_per_task = n as usize;
    }
    if let Some(n) = args.unseen_count {
        sizes.unseen_per_task = n as usize;
    }
    if let Some(n) = args.repeats {
        sizes.repeats = n;
    }
    let mut tasks = Vec::new();
    for t in &args.tasks {
        for task in t.tasks() {
            if !tasks.contains(&task) {
                tasks.push(task);
            }
        }
    }
    options.tasks = tasks;
    options.budget = args.budget;
    options.policy = args.policy.policy.clone();
    options.client = args.policy.client_options();
    options.train_set = args.train_set.clone();
    options.train_epochs = args.train_epochs.map(|n| n as usize);
    options.jobs = args.jobs;
    options.examples = args.examples as usize;
    options.stop_after = args.stop_after;

    let mut progress: Option<Progress> = None;
    let mut failure: Option<miette::Report> = None;
    let outcome = run_pipeline(
        &args.output,
        &options,
        planner.as_mut(),
        &registry,
        &mut |event| match event {
            Event::Stage {
                name,
                action,
                total,
            } => {
                if let Some(p) = progress.take() {
                    p.finish();
                }
                let what = STAGES.iter().find(|s| **s == name).copied().unwrap_or("");
                match action {
                    StageAction::Skip => {}
                    StageAction::Run => errln!("{what}: running"),
                    StageAction::Continue => errln!("{what}: continuing an interrupted run"),
                    StageAction::Rerun => errln!(
                        "{what}: made with other parameters or inputs; emptied and run again"
                    ),
                }
                if let Some(total) = total {
                    match Progress::new(total, what) {
                        Ok(p) => progress = Some(p),
                        Err(e) => failure = Some(e),
                    }
                }
            }
            Event::Step { label, bad } => {
                if let Some(p) = progress.as_mut() {
                    p.step(label, bad);
                }
            }
            Event::Done { record, kept } => {
                if let Some(p) = progress.take() {
                    p.finish();
                }
                if kept {
                    errln!("{}: kept ({})", record.stage, record.summary);
                } else {
                    errln!(
                        "{}: {} ({:.1} s)",
                        record.stage,
                        record.summary,
                        record.seconds
                    );
                }
            }
        },
    );
    if let Some(p) = progress.take() {
        p.finish();
    }
    if let Some(e) = failure {
        return Err(e);
    }
    let outcome = outcome?;
    match args.format {
        Format::Json => print_json(&serde_json::json!({
            "report": outcome.report.as_ref().map(|r| r.html.display().to_string()),
            "json": outcome.report.as_ref().map(|r| r.json.display().to_string()),
            "stages": outcome.stages.iter().map(|(r, a)| serde_json::json!({
                "stage": r.stage,
                "ran": *a != StageAction::Skip,
                "seconds": r.seconds,
                "summary": r.summary,
            })).collect::<Vec<_>>(),
        }))?,
        Format::Human => {
            let ran = outcome
                .stages
                .iter()
                .filter(|(_, a)| *a != StageAction::Skip)
                .count();
            let report = match &outcome.report {
                Some(r) => format!("report in {}", r.html.display()),
                None => "stopped before the report (--stop-after)".to_string(),
            };
            outln!(
                "{} stages ({} run now, {} already complete); {report}",
                outcome.stages.len(),
                ran,
                outcome.stages.len() - ran,
            );
        }
    }
    Ok(Outcome::Ok)
}
