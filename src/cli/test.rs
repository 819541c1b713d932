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

use vlamotor::campaign::episode::{EpisodeOptions, Policy};
use vlamotor::campaign::expert::ScriptedExpert;
use vlamotor::campaign::learned::{LearnedPolicy, Weights, builtin_weights};
use vlamotor::campaign::pool::{Pool, PoolRunOptions, Shard, parse_shard, run_pool, summarize};
use vlamotor::fsio;

use super::Format;
use super::output::{Outcome, outln, print_json};

/// Largest weights file read.
const MAX_WEIGHTS_BYTES: u64 = 64 << 20;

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
    /// Run into a folder that holds another pool's or another policy's records.
    #[arg(long)]
    pub force: bool,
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

/// Run `vlamotor test`.
pub fn run(args: TestArgs) -> Result<Outcome> {
    let pool = Pool::open(&args.pool)?;
    let mut policy = make_policy(args.policy, args.weights.as_deref())?;
    let options = PoolRunOptions {
        shard: args.shard,
        episode: EpisodeOptions {
            horizon: args.horizon.map(|h| h as usize),
            ..EpisodeOptions::default()
        },
        max_successes: None,
        force: args.force,
    };
    let bar = ProgressBar::new(pool.shard(args.shard).len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} cases, {elapsed} (eta {eta}) {msg}")
            .into_diagnostic()?,
    );
    let run = run_pool(
        &pool,
        policy.as_mut(),
        &args.output,
        &options,
        &mut |done| {
            if !done.resumed {
                bar.set_message(format!(
                    "{} {}",
                    done.record.id,
                    if done.record.success_final {
                        "ok"
                    } else {
                        "failed"
                    }
                ));
            }
            bar.inc(1);
        },
    )?;
    bar.finish_and_clear();
    let summary = summarize(policy.name(), args.shard, &run);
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

/// The policy `--policy` names (`--weights` for the learned one).
pub fn make_policy(which: PolicyArg, weights: Option<&Path>) -> Result<Box<dyn Policy>> {
    Ok(match which {
        PolicyArg::Expert => Box::new(ScriptedExpert::default()),
        PolicyArg::Learned => {
            let (weights, origin) = match weights {
                Some(path) => (read_weights(path)?, path.display().to_string()),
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
    })
}

/// Read a weights file written by `vlamotor train-policy`.
pub fn read_weights(path: &Path) -> Result<Weights> {
    let text = fsio::read_text(path, MAX_WEIGHTS_BYTES)?;
    serde_json::from_str(&text).map_err(|e| miette!("{}: not policy weights: {e}", path.display()))
}
