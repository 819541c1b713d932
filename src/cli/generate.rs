//! `vlamotor generate`: sample candidate test scenes into a directory.
//!
//! The writing (streamed, atomic, resumable, refusing another pool's folder unless `--force`)
//! is `campaign::pool::write_pool`; this module parses the flags and prints the summary.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use miette::Result;
use serde::Serialize;

use vlamotor::campaign::pool::{INDEX_FILE, write_pool};
use vlamotor::campaign::{GENERATOR_VERSION, GenerateRequest, Profile, check_request};
use vlamotor::task::TaskKind;

use super::Format;
use super::output::{Outcome, outln, print_json};
use super::progress::Progress;

/// Arguments of `vlamotor generate`.
#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// The task to generate scenes for, or `all` for N of each.
    #[arg(long, value_enum)]
    pub task: TaskArg,
    /// Cases per task (1 to 100 000).
    #[arg(long)]
    pub count: usize,
    /// Seed of the pool: the same seed and parameters give byte-identical files.
    #[arg(long)]
    pub seed: u64,
    /// `wide`: VLATest's full ranges; `narrow`: a training-like distribution;
    /// `wide-default-view`: the wide layouts under the default lighting and camera.
    #[arg(long, value_enum, default_value_t = ProfileArg::Wide)]
    pub profile: ProfileArg,
    /// The output directory (created if missing).
    #[arg(short, long, value_name = "DIR")]
    pub output: PathBuf,
    /// Replace a pool generated with other parameters (its old case files are removed).
    #[arg(long)]
    pub force: bool,
    /// What to print on stdout: a summary, or the summary as JSON.
    #[arg(long, value_enum, default_value_t = Format::Human)]
    pub format: Format,
}

/// `--task` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TaskArg {
    /// Pick up A.
    #[value(name = "pick_up")]
    PickUp,
    /// Move A near B.
    #[value(name = "move_to")]
    MoveTo,
    /// Put A on B.
    #[value(name = "put_on")]
    PutOn,
    /// Put A into B.
    #[value(name = "put_into")]
    PutInto,
    /// All four, N each.
    All,
}

impl TaskArg {
    /// The tasks this value names.
    pub fn tasks(self) -> Vec<TaskKind> {
        match self {
            TaskArg::PickUp => vec![TaskKind::PickUp],
            TaskArg::MoveTo => vec![TaskKind::MoveTo],
            TaskArg::PutOn => vec![TaskKind::PutOn],
            TaskArg::PutInto => vec![TaskKind::PutInto],
            TaskArg::All => TaskKind::ALL.to_vec(),
        }
    }
}

/// `--profile` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ProfileArg {
    /// VLATest's ranges: 0–3 distractors, random yaw, lighting ×[1/20, 20] (log-uniform), camera
    /// ±5 cm, ±5°.
    Wide,
    /// Training-like: 1–2 distractors, upright, default lighting and camera, central region.
    Narrow,
    /// The `wide` layouts (the same case for the same seed) with the default lighting and
    /// camera: what the perturbations alone cost.
    WideDefaultView,
}

impl From<ProfileArg> for Profile {
    fn from(p: ProfileArg) -> Profile {
        match p {
            ProfileArg::Wide => Profile::Wide,
            ProfileArg::Narrow => Profile::Narrow,
            ProfileArg::WideDefaultView => Profile::WideDefaultView,
        }
    }
}

/// What `generate` did, for `--format json` and the human summary.
#[derive(Debug, Serialize)]
struct Summary {
    generator_version: u32,
    seed: u64,
    profile: Profile,
    tasks: Vec<TaskKind>,
    count_per_task: usize,
    cases: usize,
    written: usize,
    unchanged: usize,
    removed: usize,
    index: String,
}

/// Run `vlamotor generate`.
pub fn run(args: GenerateArgs) -> Result<Outcome> {
    super::paths::Paths::new()
        .write_dir("--output", Some(&args.output))
        .check()?;
    let request = GenerateRequest {
        tasks: args.task.tasks(),
        count: args.count,
        seed: args.seed,
        profile: args.profile.into(),
    };
    check_request(&request)?;
    let dir = &args.output;
    let mut progress = Progress::new((request.tasks.len() * request.count) as u64, "scenes")?;
    let done = write_pool(dir, &request, args.force, &mut |id| {
        progress.step(id, false)
    })?;
    progress.finish();
    let (written, unchanged, removed) = (done.written, done.unchanged, done.removed);
    let index = done.index;
    let index_path = dir.join(INDEX_FILE);

    let summary = Summary {
        generator_version: GENERATOR_VERSION,
        seed: request.seed,
        profile: request.profile,
        tasks: request.tasks.clone(),
        count_per_task: request.count,
        cases: index.cases.len(),
        written,
        unchanged,
        removed,
        index: index_path.display().to_string(),
    };
    match args.format {
        Format::Json => print_json(&summary)?,
        Format::Human => {
            let tasks: Vec<&str> = summary.tasks.iter().map(|t| t.as_str()).collect();
            outln!(
                "generated {} scenes ({} × {}) in `{}`: {} written, {} unchanged{}",
                summary.cases,
                summary.count_per_task,
                tasks.join(", "),
                dir.display(),
                summary.written,
                summary.unchanged,
                if removed > 0 {
                    format!(", {removed} old removed")
                } else {
                    String::new()
                }
            );
            outln!(
                "profile {}, seed {}, generator v{}; index `{}`",
                summary.profile,
                summary.seed,
                summary.generator_version,
                summary.index
            );
        }
    }
    Ok(Outcome::Ok)
}
