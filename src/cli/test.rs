//! `vlamotor test`: run a policy on every case of a generated pool, one run record per case.
//!
//! Records are `RUNS/<id>.run.json`, each written atomically as soon as its episode ends, so
//! an interrupted campaign resumes by running the same command again (a case whose record
//! is there, from the same policy and scene, is not run again), and `--shard K/N` splits a
//! pool over machines whose record folders merge by copying.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use miette::{IntoDiagnostic, Result, miette};
use serde::Serialize;

use vlamotor::campaign::episode::{EpisodeOptions, Policy, default_horizon, run_episode};
use vlamotor::campaign::expert::ScriptedExpert;
use vlamotor::campaign::learned::{LearnedPolicy, builtin_weights};
use vlamotor::campaign::record::{
    CAMPAIGN_FILE, CampaignInfo, MAX_RECORD_BYTES, RECORD_FORMAT, RunRecord, episode_file,
    record_file, scene_digest,
};
use vlamotor::fsio;
use vlamotor::scene::{MAX_SCENE_BYTES, Scene};
use vlamotor::task::TaskKind;

use super::Format;
use super::generate::{INDEX_FILE, read_index};
use super::output::{Outcome, outln, print_json};

/// Largest weights file read.
const MAX_WEIGHTS_BYTES: u64 = 64 << 20;

/// Most shards a pool may be split into.
const MAX_SHARDS: usize = 100_000;

/// Arguments of `vlamotor test`.
#[derive(Debug, Args)]
pub struct TestArgs {
    /// The pool directory written by `vlamotor generate` (it holds `index.json`).
    #[arg(value_name = "POOL")]
    pub pool: PathBuf,
    /// The policy to test.
    #[arg(long, value_enum)]
    pub policy: PolicyArg,
    /// Weights of the learned policy (from `vlamotor train-policy`; default: the embedded ones).
    #[arg(long, value_name = "FILE")]
    pub weights: Option<PathBuf>,
    /// Where the run records go (created if missing).
    #[arg(short, long, value_name = "RUNS")]
    pub output: PathBuf,
    /// Run only the cases of shard K of N (cases i with i mod N = K − 1), e.g. `3/8`.
    #[arg(long, value_name = "K/N", value_parser = parse_shard, default_value = "1/1")]
    pub shard: Shard,
    /// Control steps per episode (default: 80 to pick up, 120 for the other tasks).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub horizon: Option<u32>,
    /// What to print on stdout: a summary, or the summary as JSON.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// `--policy` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PolicyArg {
    /// The scripted expert: privileged (it reads object poses from the simulator), an
    /// oracle that tells which generated cases can be solved at all.
    Expert,
    /// The built-in learned policy (embedded weights, or `--weights`), with latents.
    Learned,
}

/// One shard of a pool: `index` of `count`, both from 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// K.
    pub index: usize,
    /// N.
    pub count: usize,
}

/// Parse `K/N`.
pub fn parse_shard(text: &str) -> Result<Shard, String> {
    let bad = || format!("`{text}` is not a shard: write K/N with 1 ≤ K ≤ N ≤ {MAX_SHARDS}");
    let (k, n) = text.split_once('/').ok_or_else(bad)?;
    let (index, count): (usize, usize) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if index == 0 || index > count || count > MAX_SHARDS {
        return Err(bad());
    }
    Ok(Shard { index, count })
}

/// Per task: cases run and how many succeeded.
#[derive(Debug, Default, Serialize)]
struct TaskSummary {
    task: String,
    cases: usize,
    success_final: usize,
    success_any: usize,
}

/// What `vlamotor test` prints.
#[derive(Debug, Serialize)]
struct Summary {
    policy: String,
    shard: String,
    cases: usize,
    resumed: usize,
    success_final: usize,
    tasks: Vec<TaskSummary>,
    failures: std::collections::BTreeMap<String, usize>,
}

/// Run `vlamotor test`.
pub fn run(args: TestArgs) -> Result<Outcome> {
    let index_path = args.pool.join(INDEX_FILE);
    let index = read_index(&index_path)?.ok_or_else(|| {
        miette!(
            help = "make one with `vlamotor generate --task all --count N --seed S -o POOL`",
            "{} is not a pool: it has no {INDEX_FILE}",
            args.pool.display()
        )
    })?;
    std::fs::create_dir_all(&args.output)
        .map_err(|e| miette!("cannot create {}: {e}", args.output.display()))?;
    let cases: Vec<_> = index
        .cases
        .iter()
        .enumerate()
        .filter(|(i, _)| i % args.shard.count == args.shard.index - 1)
        .map(|(_, c)| c)
        .collect();
    let mut policy: Box<dyn Policy> = match args.policy {
        PolicyArg::Expert => Box::new(ScriptedExpert::default()),
        PolicyArg::Learned => {
            let (weights, origin) = match args.weights.as_deref() {
                Some(path) => {
                    let text = fsio::read_text(path, MAX_WEIGHTS_BYTES)?;
                    let weights = serde_json::from_str(&text)
                        .map_err(|e| miette!("{}: not policy weights: {e}", path.display()))?;
                    (weights, path.display().to_string())
                }
                None => (
                    builtin_weights().map_err(|e| miette!("the embedded policy weights: {e}"))?,
                    "the embedded weights".to_string(),
                ),
            };
            Box::new(
                LearnedPolicy::new(weights)
                    .map_err(|e| miette!("{origin}: bad policy weights: {e}"))?,
            )
        }
    };
    let options = EpisodeOptions {
        horizon: args.horizon.map(|h| h as usize),
        ..EpisodeOptions::default()
    };
    let bar = ProgressBar::new(cases.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} cases, {elapsed} (eta {eta}) {msg}")
            .into_diagnostic()?,
    );
    let mut records = Vec::with_capacity(cases.len());
    let mut resumed = 0;
    if cases.is_empty() {
        return Err(miette!(
            help = "a shard K/N holds the cases i with i mod N = K − 1: use fewer shards",
            "shard {}/{} of {} has no cases",
            args.shard.index,
            args.shard.count,
            args.pool.display()
        ));
    }
    let mut ids = std::collections::HashSet::new();
    if let Some(case) = index.cases.iter().find(|c| !ids.insert(c.id.as_str())) {
        return Err(miette!(
            help = "regenerate the pool with `vlamotor generate`",
            "{}: case id `{}` appears twice",
            index_path.display(),
            case.id
        ));
    }
    // The index is data: its ids and file names must not steer reads or writes out of the
    // pool and the runs folder. Checked for every case before any runs.
    if let Some(case) = cases
        .iter()
        .find(|c| !is_plain_name(&c.id) || !is_plain_name(&c.file))
    {
        return Err(miette!(
            help = "regenerate the pool with `vlamotor generate`",
            "{}: case `{}` (file `{}`) is not a plain file name",
            index_path.display(),
            case.id,
            case.file
        ));
    }
    let info = CampaignInfo {
        format: RECORD_FORMAT,
        pool: args.pool.display().to_string(),
        pool_cases: index.cases.len(),
        policy: policy.name().to_string(),
        policy_version: policy.version().to_string(),
    };
    let info_text = serde_json::to_string_pretty(&info).into_diagnostic()?;
    // Written with the first record, so a pool refused halfway leaves the folder untouched.
    let mut info_written = false;
    for case in cases {
        let path = args.output.join(record_file(&case.id));
        let scene_path = args.pool.join(&case.file);
        let text = fsio::read_text(&scene_path, MAX_SCENE_BYTES)?;
        let digest = scene_digest(&text);
        let scene = Scene::from_json_str(&text, &scene_path.display().to_string())?;
        // The scene is what runs: its task must be the one the index lists.
        let task = scene
            .task
            .as_ref()
            .filter(|t| {
                t.kind == case.task && t.object == case.object && t.target == case.target
            })
            .ok_or_else(|| {
                miette!(
                    help = "the pool was edited or half replaced: regenerate it with `vlamotor generate`",
                    "{}: its task is not the one {} lists for case `{}`",
                    scene_path.display(),
                    index_path.display(),
                    case.id
                )
            })?;
        let instruction = task.instruction.clone();
        let horizon = options
            .horizon
            .unwrap_or_else(|| default_horizon(task.kind));
        if let Some(done) = finished(&args.output, &path, policy.as_ref(), &digest, horizon) {
            resumed += 1;
            records.push(done);
            bar.inc(1);
            continue;
        }
        let episode = run_episode(&scene, policy.as_mut(), &options)
            .map_err(|e| miette!("case {} ({}): {e}", case.id, scene_path.display()))?;
        let record = RunRecord::new(&case.id, &case.file, &digest, &instruction, &episode);
        if !info_written {
            fsio::write_atomic(
                &args.output.join(CAMPAIGN_FILE),
                format!("{info_text}\n").as_bytes(),
            )?;
            info_written = true;
        }
        // The trace first: a record on disk always has its trace beside it.
        fsio::write_atomic(
            &args.output.join(episode_file(&case.id)),
            episode.trace.to_json_string().as_bytes(),
        )?;
        let text = serde_json::to_string_pretty(&record).into_diagnostic()?;
        fsio::write_atomic(&path, format!("{text}\n").as_bytes())?;
        bar.set_message(format!(
            "{} {}",
            case.id,
            if record.success_final { "ok" } else { "failed" }
        ));
        records.push(record);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let summary = summarize(policy.name(), args.shard, resumed, &records);
    match args.format {
        Format::Json => print_json(&summary)?,
        Format::Human => {
            outln!(
                "{} on {} cases (shard {}; {} resumed from earlier records): {} succeed at the final step",
                summary.policy,
                summary.cases,
                summary.shard,
                summary.resumed,
                summary.success_final
            );
            for t in &summary.tasks {
                outln!(
                    "  {:<10} {:>5} cases  final {:>5}  any {:>5}",
                    t.task,
                    t.cases,
                    t.success_final,
                    t.success_any
                );
            }
            for (failure, n) in &summary.failures {
                outln!("  failed: {failure:<24} {n}");
            }
            outln!("records in {}", args.output.display());
        }
    }
    Ok(if summary.success_final == summary.cases {
        Outcome::Ok
    } else {
        Outcome::Findings
    })
}

/// A single file name of letters, digits, `_`, `-` and `.`, not starting with a dot.
pub fn is_plain_name(name: &str) -> bool {
    !name.is_empty()
        && !name.starts_with('.')
        && name.len() <= 255
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'))
}

/// The record at `path`, if it is a finished run of this policy, for this many steps, on
/// the scene with this digest, with its episode trace in `runs`.
fn finished(
    runs: &Path,
    path: &Path,
    policy: &dyn Policy,
    digest: &str,
    horizon: usize,
) -> Option<RunRecord> {
    let text = fsio::read_text(path, MAX_RECORD_BYTES).ok()?;
    RunRecord::from_json_str(&text).ok().filter(|r| {
        // Records from before traces were kept cannot be repaired: run them again.
        r.episode.as_ref().is_some_and(|e| *e == episode_file(&r.id) && runs.join(e).is_file())
            &&
        r.policy == policy.name()
            && r.sim_version == vlamotor::sim::SIM_VERSION
            && r.policy_version == policy.version()
            && r.scene_digest == digest
            && r.steps == horizon
            // Records from before the TCP path was kept cannot be scored for coverage.
            && (r.steps == 0 || !r.tcp_path.is_empty())
    })
}

fn summarize(policy: &str, shard: Shard, resumed: usize, records: &[RunRecord]) -> Summary {
    let tasks = [
        TaskKind::PickUp,
        TaskKind::MoveTo,
        TaskKind::PutOn,
        TaskKind::PutInto,
    ]
    .into_iter()
    .filter_map(|kind| {
        let of: Vec<&RunRecord> = records.iter().filter(|r| r.task == kind).collect();
        (!of.is_empty()).then(|| TaskSummary {
            task: kind.as_str().to_string(),
            cases: of.len(),
            success_final: of.iter().filter(|r| r.success_final).count(),
            success_any: of.iter().filter(|r| r.success_any).count(),
        })
    })
    .collect();
    let mut failures = std::collections::BTreeMap::new();
    for r in records {
        if let Some(f) = &r.failure {
            *failures
                .entry(format!("{}: {f}", r.task.as_str()))
                .or_insert(0) += 1;
        }
    }
    Summary {
        policy: policy.to_string(),
        shard: format!("{}/{}", shard.index, shard.count),
        cases: records.len(),
        resumed,
        success_final: records.iter().filter(|r| r.success_final).count(),
        tasks,
        failures,
    }
}
