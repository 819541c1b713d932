//! `vlamotor generate`: sample candidate test scenes into a directory.
//!
//! Writes `DIR/<task>_<k:05>.scene.json` and `DIR/index.json`, every file atomically.
//! Cases are made one at a time and streamed to disk, so a pool of 100 000 never sits in
//! memory. A rerun with the same parameters rewrites nothing that is already right (files
//! are compared byte for byte), so an interrupted run resumes by running it again; an index
//! made with other parameters is refused unless `--force`.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use miette::{Result, miette};
use serde::Serialize;

use vlamotor::campaign::pool::{INDEX_FILE, read_index};
use vlamotor::campaign::{
    GENERATOR_VERSION, GenerateRequest, IndexParams, PoolIndex, Profile, check_request,
    generate_case,
};
use vlamotor::fsio;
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
    /// `wide`: VLATest's full ranges; `narrow`: a training-like distribution.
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
    fn tasks(self) -> Vec<TaskKind> {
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
    /// VLATest's ranges: 0–3 distractors, random yaw, lighting ×[1/20, 20], camera ±5 cm, ±5°.
    Wide,
    /// Training-like: 1–2 distractors, upright, default lighting and camera, central region.
    Narrow,
}

impl From<ProfileArg> for Profile {
    fn from(p: ProfileArg) -> Profile {
        match p {
            ProfileArg::Wide => Profile::Wide,
            ProfileArg::Narrow => Profile::Narrow,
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
    let params = IndexParams::of(&request);
    let dir = &args.output;
    std::fs::create_dir_all(dir).map_err(|e| {
        miette!(
            "cannot create the output directory `{}`: {e}",
            dir.display()
        )
    })?;
    let index_path = dir.join(INDEX_FILE);
    let previous = read_index(&index_path)?;
    if let Some(old) = &previous
        && old.params != params
        && !args.force
    {
        return Err(miette!(
            help = "use another directory, the same parameters (to resume), or --force to replace the pool",
            "`{}` holds a pool generated with other parameters ({}); refusing to mix two pools",
            index_path.display(),
            describe(&old.params)
        ));
    }

    // Replacing a pool: its index goes first, so an interrupted run leaves a folder that is
    // not a pool (and is finished by rerunning), never an old index over new cases.
    if previous.as_ref().is_some_and(|old| old.params != params) {
        std::fs::remove_file(&index_path).map_err(|e| {
            miette!(
                "cannot remove the old index `{}`: {e}",
                index_path.display()
            )
        })?;
    }
    let mut cases = Vec::with_capacity(request.tasks.len() * request.count);
    let (mut written, mut unchanged) = (0, 0);
    let mut progress = Progress::new((request.tasks.len() * request.count) as u64, "scenes")?;
    for &task in &request.tasks {
        for k in 0..request.count {
            let case = generate_case(task, k, request.seed, request.profile)?;
            progress.step(&case.id, false);
            if write_if_changed(&dir.join(case.file_name()), &case.to_file_bytes())? {
                written += 1;
            } else {
                unchanged += 1;
            }
            cases.push(case.entry());
        }
    }
    progress.finish();
    // Files of the replaced pool that the new one does not have would pass for cases.
    let mut removed = 0;
    if let Some(old) = &previous
        && old.params != params
    {
        let keep: std::collections::HashSet<&str> = cases.iter().map(|c| c.file.as_str()).collect();
        for entry in &old.cases {
            // Only plain file names: an index is data and must not steer deletes elsewhere.
            let plain = Path::new(&entry.file).file_name() == Some(entry.file.as_ref());
            if plain && entry.file.ends_with(".scene.json") && !keep.contains(entry.file.as_str()) {
                match std::fs::remove_file(dir.join(&entry.file)) {
                    Ok(()) => removed += 1,
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                    Err(e) => {
                        return Err(miette!("cannot remove the old case `{}`: {e}", entry.file));
                    }
                }
            }
        }
    }
    let index = PoolIndex { params, cases };
    let mut text = serde_json::to_string_pretty(&index)
        .map_err(|e| miette!("cannot serialise the index: {e}"))?;
    text.push('\n');
    write_if_changed(&index_path, text.as_bytes())?;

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

/// Write `bytes` to `path` unless it already holds exactly them; whether it wrote.
fn write_if_changed(path: &Path, bytes: &[u8]) -> Result<bool> {
    // Read at most one byte more than the new contents: whatever sits at the name (a huge
    // file, a device) cannot make this read unbounded.
    let same = std::fs::File::open(path).is_ok_and(|file| {
        use std::io::Read;
        let mut old = Vec::with_capacity(bytes.len() + 1);
        file.take(bytes.len() as u64 + 1)
            .read_to_end(&mut old)
            .is_ok_and(|_| old == bytes)
    });
    if same {
        return Ok(false);
    }
    fsio::write_atomic(path, bytes)?;
    Ok(true)
}

fn describe(p: &IndexParams) -> String {
    let tasks: Vec<&str> = p.tasks.iter().map(|t| t.as_str()).collect();
    format!(
        "generator v{}, seed {}, profile {}, count {}, tasks {}",
        p.generator_version,
        p.seed,
        p.profile,
        p.count,
        tasks.join(",")
    )
}
