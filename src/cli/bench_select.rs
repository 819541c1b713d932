//! `vlamotor bench select`: time the exact KNN and the selection at VLA sizes.
//!
//! Generates seeded uniform latents in memory (the training set once, in the
//! requested dtype, so f16 needs half the memory), random actions, and runs
//! [`vlamotor::select::select`], reporting the KNN and the rest separately.
//! `benches/select_numpy.py` runs numpy's brute force on the same sizes.

use std::num::NonZeroUsize;
use std::time::Instant;

use clap::{Args, ValueEnum};
use miette::Result;
use serde::Serialize;

use vlamotor::select::{
    self, Actions, Budget, FeatureData, FeatureMatrix, Request, Strategy, knn, synth,
};

use super::Format;
use super::output::{Outcome, outln, print_json};
use super::select::{ParamArgs, StrategyArg};

/// Arguments of `vlamotor bench select`.
#[derive(Debug, Args)]
pub struct BenchSelectArgs {
    /// Training samples.
    #[arg(long, default_value_t = 100_000)]
    pub n_train: usize,
    /// Candidate tests.
    #[arg(long, default_value_t = 2_000)]
    pub n_cand: usize,
    /// Latent dimension.
    #[arg(long, default_value_t = 4096)]
    pub dim: usize,
    /// Storage type of the latents.
    #[arg(long, value_enum, default_value_t = BenchDtype::F32)]
    pub dtype: BenchDtype,
    /// Discrete actions (this many classes) instead of 7-D vectors.
    #[arg(long, value_name = "CLASSES")]
    pub discrete: Option<u64>,
    /// Test budget: a count or a percentage.
    #[arg(long, default_value = "5%", value_parser = |s: &str| s.parse::<Budget>())]
    pub budget: Budget,
    /// The selection strategy.
    #[arg(long, value_enum, default_value_t = StrategyArg::Vlamotor)]
    pub strategy: StrategyArg,
    /// Seed of the data (and of the random strategy).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: every core).
    #[arg(long)]
    pub threads: Option<NonZeroUsize>,
    /// What to print: a short report, or JSON.
    #[arg(long, value_enum, default_value_t = Format::Human)]
    pub format: Format,
    /// Hyper-parameters of the selection.
    #[command(flatten)]
    pub params: ParamArgs,
}

/// Element type of the synthetic latents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BenchDtype {
    /// Single precision, used in place.
    F32,
    /// Half precision, converted block by block.
    F16,
}

/// Action dimension of the synthetic continuous actions (a 7-D delta end effector + gripper).
const ACTION_DIM: usize = 7;

#[derive(Debug, Serialize)]
struct BenchReport {
    n_train: usize,
    n_cand: usize,
    dim: usize,
    dtype: BenchDtype,
    actions: String,
    threads: usize,
    k_train: usize,
    budget: usize,
    strategy: Strategy,
    timings_ms: BenchTimings,
    knn_gflops: f64,
    selected_head: Vec<usize>,
    load_average: Option<[f64; 3]>,
}

#[derive(Debug, Serialize)]
struct BenchTimings {
    generate: f64,
    check: f64,
    knn: f64,
    uncertainty: f64,
    strategy: f64,
    select_total: f64,
}

/// Most bytes of synthetic features a benchmark may allocate.
const MAX_BENCH_BYTES: u128 = 16 << 30;

/// Run `vlamotor bench select`.
pub fn run(args: BenchSelectArgs) -> Result<Outcome> {
    // Refused before allocating: a typo in a size must not abort on a huge allocation.
    let element = match args.dtype {
        BenchDtype::F32 => 4u128,
        BenchDtype::F16 => 2,
    };
    let bytes = (args.n_train as u128 * element + args.n_cand as u128 * 4) * args.dim as u128;
    if bytes > MAX_BENCH_BYTES || args.n_train == 0 || args.n_cand == 0 || args.dim == 0 {
        return Err(miette::miette!(
            help = "the defaults (100 000 × 4096 training features, 2 000 candidates) take 1.6 GB",
            "--n-train {} --n-cand {} --dim {} asks for {:.1} GB of features; the benchmark \
             allocates at most {} GiB",
            args.n_train,
            args.n_cand,
            args.dim,
            bytes as f64 / 1e9,
            MAX_BENCH_BYTES >> 30
        ));
    }
    let threads = args.threads.unwrap_or_else(knn::default_threads);
    let started = Instant::now();
    let train32;
    let train16;
    let train_data = match args.dtype {
        BenchDtype::F32 => {
            train32 = synth::features(args.n_train, args.dim, args.seed, threads);
            FeatureData::F32(&train32)
        }
        BenchDtype::F16 => {
            train16 = synth::features_f16(args.n_train, args.dim, args.seed, threads);
            FeatureData::F16(&train16)
        }
    };
    let cand = synth::features(args.n_cand, args.dim, args.seed ^ 0xC0FFEE, threads);
    let (train_classes, cand_classes, train_vectors, cand_vectors);
    let (train_actions, cand_actions) = match args.discrete {
        Some(classes) => {
            train_classes = synth::classes(args.n_train, classes, args.seed ^ 1);
            cand_classes = synth::classes(args.n_cand, classes, args.seed ^ 2);
            (
                Actions::classes("train actions", &train_classes),
                Actions::classes("predictions", &cand_classes),
            )
        }
        None => {
            train_vectors = synth::vectors(args.n_train, ACTION_DIM, args.seed ^ 1);
            cand_vectors = synth::vectors(args.n_cand, ACTION_DIM, args.seed ^ 2);
            (
                Actions::vectors("train actions", &train_vectors, ACTION_DIM)?,
                Actions::vectors("predictions", &cand_vectors, ACTION_DIM)?,
            )
        }
    };
    let train = select::Samples {
        features: FeatureMatrix::new("train features", args.dim, train_data)?,
        actions: train_actions,
    };
    let candidates = select::Samples {
        features: FeatureMatrix::from_f32("candidates", args.dim, &cand)?,
        actions: cand_actions,
    };
    let generate = started.elapsed();

    let request = Request {
        strategy: args.strategy.into(),
        budget: args.budget,
        params: args.params.params(),
        seed: args.seed,
        threads: Some(threads),
    };
    let started = Instant::now();
    let selection = select::select(&train, &candidates, &request)?;
    let select_total = started.elapsed();

    let t = &selection.timings;
    let ms = |d: std::time::Duration| (d.as_secs_f64() * 1e6).round() / 1e3;
    let flops = 2.0 * args.n_train as f64 * args.n_cand as f64 * args.dim as f64;
    let report = BenchReport {
        n_train: args.n_train,
        n_cand: args.n_cand,
        dim: args.dim,
        dtype: args.dtype,
        actions: match args.discrete {
            Some(c) => format!("discrete ({c} classes)"),
            None => format!("continuous ({ACTION_DIM}-D)"),
        },
        threads: threads.get(),
        k_train: selection.params.k_train,
        budget: selection.budget,
        strategy: selection.strategy,
        timings_ms: BenchTimings {
            generate: ms(generate),
            check: ms(t.check),
            knn: ms(t.knn),
            uncertainty: ms(t.uncertainty),
            strategy: ms(t.strategy),
            select_total: ms(select_total),
        },
        knn_gflops: (flops / t.knn.as_secs_f64().max(1e-9) / 1e9 * 10.0).round() / 10.0,
        selected_head: selection.picks.iter().take(10).map(|p| p.index).collect(),
        load_average: load_average(),
    };
    match args.format {
        Format::Json => print_json(&report)?,
        Format::Human => {
            let t = &report.timings_ms;
            outln!(
                "exact {}-NN of {} candidates in {} training latents × {} ({:?}, {} threads)",
                report.k_train,
                report.n_cand,
                report.n_train,
                report.dim,
                report.dtype,
                report.threads
            );
            outln!(
                "  knn          {:>10.1} ms  ({} GFLOP/s)",
                t.knn,
                report.knn_gflops
            );
            outln!("  check        {:>10.1} ms", t.check);
            outln!("  uncertainty  {:>10.1} ms", t.uncertainty);
            outln!(
                "  strategy     {:>10.1} ms  ({}, β = {})",
                t.strategy,
                report.strategy,
                report.budget
            );
            outln!("  select total {:>10.1} ms", t.select_total);
            outln!("  (data generation {:.1} ms, not counted)", t.generate);
            if let Some([one, five, fifteen]) = report.load_average {
                outln!("  load average {one:.2} {five:.2} {fifteen:.2}");
            }
        }
    }
    Ok(Outcome::Ok)
}

/// The 1/5/15-minute load averages where the OS reports them (Linux), to note contention.
pub fn load_average() -> Option<[f64; 3]> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut fields = text.split_whitespace().map(|f| f.parse::<f64>().ok());
    Some([fields.next()??, fields.next()??, fields.next()??])
}
