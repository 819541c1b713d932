//! `vlamotor select`: choose the test budget from a candidate pool, on feature files.
//!
//! Reads four arrays (training latents and actions, candidate latents and the
//! policy's predicted actions), runs [`vlamotor::select::select`], writes the
//! picks as JSON (atomically: a temporary file in the same directory, then a
//! rename) and prints a summary. With feature files, a pick's `id` is its row
//! in the candidate file as a decimal string: the same field will carry the
//! test-case id when selection runs on run records, so consumers need not
//! change.

use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use clap::{Args, ValueEnum};
use miette::{IntoDiagnostic, Result};

use vlamotor::campaign::selection::{EvaluationRequest, RunInputs, evaluate};
use vlamotor::fsio;
use vlamotor::select::{
    self, ActionKind, Actions, ArrayFile, Budget, Params, RefineStrength, ReportContext,
    ReportInputs, Request, SelectError, SelectionReport, Strategy,
};

use super::Format;
use super::output::{Outcome, errln, outln, print_json};

/// Arguments of `vlamotor select`, on run records or on feature files.
#[derive(Debug, Args)]
pub struct SelectArgs {
    /// Run records of `vlamotor test` (a folder of `*.run.json` with latents): the candidates
    /// are their first latents and first actions. Needs `--train`.
    #[arg(value_name = "RUNS", requires = "train", conflicts_with_all = ["train_features", "train_actions", "candidates", "predictions", "tensor"])]
    pub runs: Option<PathBuf>,
    /// The training set of the policy under test: a folder with `latents.npy` and
    /// `actions.npy` (`vlamotor train-policy --dataset DIR`).
    #[arg(long, value_name = "DS", requires = "runs", conflicts_with_all = ["train_features", "train_actions", "candidates", "predictions"])]
    pub train: Option<PathBuf>,
    /// Latents of the training samples, [N, dim] (.npy f32/f16/f64, or safetensors).
    #[arg(long, value_name = "FILE", required_unless_present = "runs")]
    pub train_features: Option<PathBuf>,
    /// Actions of the training samples: classes [N] with --discrete, else [N, action_dim].
    #[arg(long, value_name = "FILE", required_unless_present = "runs")]
    pub train_actions: Option<PathBuf>,
    /// Latents of the candidate tests, [M, dim].
    #[arg(long, value_name = "FILE", required_unless_present = "runs")]
    pub candidates: Option<PathBuf>,
    /// The policy's predicted action for each candidate, shaped like the training actions.
    #[arg(long, value_name = "FILE", required_unless_present = "runs")]
    pub predictions: Option<PathBuf>,
    /// Actions are integer classes (discrete uncertainty p_c'/p_ĉ), not vectors.
    #[arg(long)]
    pub discrete: bool,
    /// How many tests to select: a count (100) or a percentage of the pool (5%).
    #[arg(long, value_parser = parse_budget)]
    pub budget: Budget,
    /// The selection strategy.
    #[arg(long, value_enum, default_value_t = StrategyArg::Vlamotor)]
    pub strategy: StrategyArg,
    /// Seed of the random strategy.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write the selection here as JSON.
    #[arg(short, long, value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// What to print on stdout: a summary table, or the selection as JSON.
    #[arg(long, value_enum, default_value_t = Format::Human)]
    pub format: Format,
    /// Tensor to read from safetensors files holding several: NAME for every
    /// input, or ROLE=NAME (train-features, train-actions, candidates, predictions).
    #[arg(long, value_name = "[ROLE=]NAME")]
    pub tensor: Vec<String>,
    /// Worker threads (default: every core).
    #[arg(long)]
    pub threads: Option<NonZeroUsize>,
    /// Hyper-parameters of the selection.
    #[command(flatten)]
    pub params: ParamArgs,
}

impl SelectArgs {
    /// The library's request these arguments make.
    fn request(&self) -> Request {
        Request {
            strategy: self.strategy.into(),
            budget: self.budget,
            params: self.params.params(),
            seed: self.seed,
            threads: self.threads,
        }
    }
}

/// The hyper-parameters of Algorithm 1 on the command line.
#[derive(Debug, Args)]
pub struct ParamArgs {
    /// Temperature τ of the neighbour weights exp(−d/τ).
    #[arg(long, default_value_t = Params::default().tau)]
    pub tau: f64,
    /// K_T: nearest training samples per candidate.
    #[arg(long, default_value_t = Params::default().k_train)]
    pub k_train: usize,
    /// K_R: nearest neighbours inside the preliminary selection summed into R.
    #[arg(long, default_value_t = Params::default().k_redundancy)]
    pub k_redundancy: usize,
    /// Bandwidth γ of the action kernel exp(−‖â − a‖²/γ) (continuous actions).
    #[arg(long, default_value_t = Params::default().gamma)]
    pub gamma: f64,
    /// ε in U = −ln(S + ε), and the floor of p_ĉ for discrete actions.
    #[arg(long, default_value_t = Params::default().epsilon)]
    pub epsilon: f64,
    /// Largest share of the preliminary selection the refinement may replace:
    /// `auto` (0.3 at budgets ≤ 1 %, 0.1 from 10 %) or a fraction in 0..=1.
    #[arg(long, default_value = "auto", value_parser = parse_refine)]
    pub refine_strength: RefineStrength,
}

impl ParamArgs {
    /// The library's parameters.
    pub fn params(&self) -> Params {
        Params {
            tau: self.tau,
            k_train: self.k_train,
            k_redundancy: self.k_redundancy,
            gamma: self.gamma,
            epsilon: self.epsilon,
            refine: self.refine_strength,
        }
    }
}

/// `--strategy` values (the library's [`Strategy`], with help for clap).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum StrategyArg {
    /// Algorithm 1: uncertainty, then redundancy refinement, then fill.
    Vlamotor,
    /// Top-β by uncertainty, no refinement.
    Uncertainty,
    /// DATIS rank fusion of uncertainty and diversity.
    Datis,
    /// Farthest-point sampling in latent space.
    Diversity,
    /// Seeded uniform sampling.
    Random,
}

impl From<StrategyArg> for Strategy {
    fn from(s: StrategyArg) -> Strategy {
        match s {
            StrategyArg::Vlamotor => Strategy::Vlamotor,
            StrategyArg::Uncertainty => Strategy::Uncertainty,
            StrategyArg::Datis => Strategy::Datis,
            StrategyArg::Diversity => Strategy::Diversity,
            StrategyArg::Random => Strategy::Random,
        }
    }
}

fn parse_budget(s: &str) -> std::result::Result<Budget, String> {
    s.parse()
}

fn parse_refine(s: &str) -> std::result::Result<RefineStrength, String> {
    s.parse()
}

/// The roles a `--tensor ROLE=NAME` may name.
const ROLES: [&str; 4] = [
    "train-features",
    "train-actions",
    "candidates",
    "predictions",
];

/// The tensor name for `role`: its own `ROLE=NAME`, else a plain `NAME`.
fn tensor_for<'a>(tensors: &'a [String], role: &str) -> Option<&'a str> {
    let specific = tensors.iter().find_map(|t| {
        t.split_once('=')
            .filter(|(r, _)| *r == role)
            .map(|(_, name)| name)
    });
    specific.or_else(|| {
        tensors
            .iter()
            .find(|t| t.split_once('=').is_none_or(|(r, _)| !ROLES.contains(&r)))
            .map(String::as_str)
    })
}

/// Run `vlamotor select`.
pub fn run(args: SelectArgs) -> Result<Outcome> {
    let mapped = "arrays are read from a file by name";
    super::paths::Paths::new()
        .read_dir("RUNS", args.runs.as_deref())
        .read_dir("--train", args.train.as_deref())
        .read_named("--train-features", args.train_features.as_deref(), mapped)
        .read_named("--train-actions", args.train_actions.as_deref(), mapped)
        .read_named("--candidates", args.candidates.as_deref(), mapped)
        .read_named("--predictions", args.predictions.as_deref(), mapped)
        .write("--output", args.output.as_deref())
        .check()?;
    if let (Some(runs), Some(train)) = (&args.runs, &args.train) {
        return run_on_records(&args, runs, train);
    }
    let started = Instant::now();
    let path = |p: &Option<PathBuf>, flag: &str| {
        p.clone()
            .ok_or_else(|| miette::miette!("--{flag} is needed without RUNS"))
    };
    let paths = [
        path(&args.train_features, "train-features")?,
        path(&args.train_actions, "train-actions")?,
        path(&args.candidates, "candidates")?,
        path(&args.predictions, "predictions")?,
    ];
    let open = |path: &Path, role: &str| ArrayFile::open(path, tensor_for(&args.tensor, role));
    let train_file = open(&paths[0], "train-features")?;
    let train_actions_file = open(&paths[1], "train-actions")?;
    let candidates_file = open(&paths[2], "candidates")?;
    let predictions_file = open(&paths[3], "predictions")?;

    let actions = |file: &ArrayFile| -> std::result::Result<OwnedActions, SelectError> {
        if args.discrete {
            file.classes().map(OwnedActions::Classes)
        } else {
            file.vectors()
                .map(|(values, dim)| OwnedActions::Vectors(values, dim))
        }
    };
    let train_actions = actions(&train_actions_file)?;
    let predictions = actions(&predictions_file)?;
    let train = select::Samples {
        features: train_file.features()?,
        actions: train_actions.view(train_actions_file.name())?,
    };
    let candidates = select::Samples {
        features: candidates_file.features()?,
        actions: predictions.view(predictions_file.name())?,
    };
    let load = started.elapsed();

    let request = args.request();
    let selection = select::select(&train, &candidates, &request)?;
    let [train_features, train_actions, candidates, predictions] =
        paths.map(|p| p.display().to_string());
    let inputs = ReportInputs {
        train_features,
        train_actions,
        candidates,
        predictions,
    };
    let report = SelectionReport::new(
        &selection,
        report_context(&args, inputs, None, load, started.elapsed()),
    );
    finish(&args, &report)
}

/// Write and print the report.
fn finish(args: &SelectArgs, report: &SelectionReport) -> Result<Outcome> {
    if let Some(path) = &args.output {
        let mut text = serde_json::to_string_pretty(report).into_diagnostic()?;
        text.push('\n');
        fsio::write_atomic(path, text.as_bytes())?;
    }
    match args.format {
        Format::Json => print_json(report)?,
        Format::Human => print_human(report, args.output.as_deref()),
    }
    Ok(Outcome::Ok)
}

/// `vlamotor select RUNS --train DS`: candidates from run records, training set from DS.
fn run_on_records(args: &SelectArgs, runs: &Path, train: &Path) -> Result<Outcome> {
    let started = Instant::now();
    if args.discrete {
        return Err(miette::miette!(
            "--discrete is for feature files: run records hold 7-D actions"
        ));
    }
    let inputs = RunInputs::load(runs, train)?;
    let (train_samples, candidates) = inputs.samples()?;
    let load = started.elapsed();
    let request = args.request();
    let selection = select::select(&train_samples, &candidates, &request)?;
    let files = ReportInputs {
        train_features: inputs.latents_path.display().to_string(),
        train_actions: inputs.actions_path.display().to_string(),
        candidates: inputs.runs_name.clone(),
        predictions: inputs.runs_name.clone(),
    };
    let ids: Vec<String> = inputs.records.iter().map(|r| r.id.clone()).collect();
    let report = SelectionReport::new(
        &selection,
        report_context(args, files, Some(&ids), load, started.elapsed()),
    );
    finish(args, &report)
}

/// What the report says beyond the selection: the arguments as given, the inputs, timings.
fn report_context<'a>(
    args: &SelectArgs,
    inputs: ReportInputs,
    ids: Option<&'a [String]>,
    load: Duration,
    total: Duration,
) -> ReportContext<'a> {
    ReportContext {
        actions: if args.discrete {
            ActionKind::Discrete
        } else {
            ActionKind::Continuous
        },
        budget: args.budget.to_string(),
        seed: args.seed,
        inputs,
        ids,
        load,
        total,
    }
}

/// Arguments of `vlamotor select-eval`.
#[derive(Debug, Args)]
pub struct SelectEvalArgs {
    /// Run records of a pool where every candidate has been run (`vlamotor test`).
    #[arg(value_name = "RUNS")]
    pub runs: PathBuf,
    /// The policy's training set (`vlamotor train-policy --dataset DIR`).
    #[arg(long, value_name = "DS")]
    pub train: PathBuf,
    /// How many tests each strategy selects: a count or a percentage of the pool.
    #[arg(long, value_parser = parse_budget)]
    pub budget: Budget,
    /// The strategies to compare, comma-separated, or `all`.
    #[arg(long, default_value = "all", value_parser = parse_strategies)]
    pub strategies: StrategyList,
    /// Repeats per strategy (seeds 0..R; only `random` differs between them).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub repeats: u32,
    /// Worker threads (default: every core).
    #[arg(long)]
    pub threads: Option<NonZeroUsize>,
    /// Hyper-parameters of the selection.
    #[command(flatten)]
    pub params: ParamArgs,
    /// What to print on stdout: a table, or the comparison as JSON.
    #[arg(long, value_enum, default_value_t = Format::Human)]
    pub format: Format,
}

/// Strategies named on the command line.
#[derive(Debug, Clone)]
pub struct StrategyList(pub Vec<Strategy>);

fn parse_strategies(text: &str) -> std::result::Result<StrategyList, String> {
    let all = [
        Strategy::Vlamotor,
        Strategy::Uncertainty,
        Strategy::Datis,
        Strategy::Diversity,
        Strategy::Random,
    ];
    if text.trim() == "all" {
        return Ok(StrategyList(all.to_vec()));
    }
    let mut out = Vec::new();
    for name in text.split(',') {
        let name = name.trim();
        let s = StrategyArg::from_str(name, true).map_err(|_| {
            format!(
                "`{name}` is not a strategy: vlamotor, uncertainty, datis, diversity, random or all"
            )
        })?;
        out.push(Strategy::from(s));
    }
    Ok(StrategyList(out))
}

/// Run `vlamotor select-eval`: every strategy at the budget, scored by the pool's outcomes.
pub fn eval(args: SelectEvalArgs) -> Result<Outcome> {
    let (runs, train) = (Some(args.runs.as_path()), Some(args.train.as_path()));
    super::paths::Paths::new()
        .read_dir("RUNS", runs)
        .read_dir("--train", train)
        .check()?;
    let inputs = RunInputs::load(&args.runs, &args.train)?;
    let evaluation = evaluate(
        &inputs,
        &EvaluationRequest {
            strategies: args.strategies.0.clone(),
            budget: args.budget,
            repeats: args.repeats,
            params: args.params.params(),
            threads: args.threads,
        },
    )?;
    let (records, budget, rows) = (&inputs.records, evaluation.budget, &evaluation.strategies);
    let pool_failures = records.iter().filter(|r| !r.success_final).count();
    match args.format {
        Format::Json => print_json(&evaluation)?,
        Format::Human => {
            outln!(
                "{} candidates ({:.1} % fail), budget {budget}, {} repeats; coverage v{}",
                records.len(),
                100.0 * pool_failures as f64 / records.len() as f64,
                args.repeats,
                evaluation.coverage_version
            );
            outln!(
                "{:<12} {:>14} {:>14} {:>14}",
                "strategy",
                "failure rate",
                "coverage",
                "failure kinds"
            );
            for r in rows {
                outln!(
                    "{:<12} {:>8.3} ±{:.3} {:>8.3} ±{:.3} {:>8.1} ±{:.1}",
                    r.strategy.to_string(),
                    r.failure_rate.mean,
                    r.failure_rate.std,
                    r.coverage.mean,
                    r.coverage.std,
                    r.failure_kinds.mean,
                    r.failure_kinds.std
                );
            }
            if let Some(p) = evaluation.failure_prediction {
                outln!(
                    "failure prediction (AUROC): distance to training {:.3}, uncertainty U {:.3}",
                    p.distance_auroc,
                    p.uncertainty_auroc
                );
            }
        }
    }
    Ok(Outcome::Ok)
}

/// Actions read from a file, owned (they are small next to the features).
enum OwnedActions {
    Classes(Vec<i64>),
    Vectors(Vec<f32>, usize),
}

impl OwnedActions {
    fn view<'a>(&'a self, name: &'a str) -> std::result::Result<Actions<'a>, SelectError> {
        match self {
            OwnedActions::Classes(c) => Ok(Actions::classes(name, c)),
            OwnedActions::Vectors(v, dim) => Actions::vectors(name, v, *dim),
        }
    }
}

/// Rows of the human summary before it points to the JSON file.
const HUMAN_ROWS: usize = 20;

fn print_human(report: &SelectionReport, output: Option<&Path>) {
    let share = 100.0 * report.budget as f64 / report.pool as f64;
    outln!(
        "selected {} of {} candidates ({share:.1} %) with strategy {}",
        report.budget,
        report.pool,
        report.strategy
    );
    let e = &report.effective;
    if let (Some(rho), Some(replaced)) = (e.refine_strength, e.replaced) {
        outln!(
            "refinement: strength {rho:.2}, {replaced} of the preliminary selection replaced by the fill"
        );
    }
    if let (Some(pool), Some(w)) = (e.pool, e.fusion_weight) {
        outln!("fusion: pool {pool}, redundancy weight {w}");
    }
    let t = &report.timings_ms;
    outln!(
        "time: load {:.0} ms, check {:.0} ms, nearest neighbours {:.0} ms, uncertainty {:.0} ms, strategy {:.0} ms",
        t.load,
        t.check,
        t.knn,
        t.uncertainty,
        t.strategy
    );
    outln!();
    outln!(
        "{:>5}  {:>14}  {:>12}  {:>11}  stage",
        "rank",
        "id",
        "uncertainty",
        "redundancy"
    );
    for (rank, s) in report.selected.iter().take(HUMAN_ROWS).enumerate() {
        let r = s
            .redundancy
            .map_or_else(|| "-".to_string(), |r| format!("{r:.4}"));
        outln!(
            "{:>5}  {:>14}  {:>12.4}  {:>11}  {}",
            rank + 1,
            s.id,
            s.uncertainty,
            r,
            s.stage.name()
        );
    }
    let more = report.selected.len().saturating_sub(HUMAN_ROWS);
    if more > 0 {
        match output {
            Some(path) => outln!("  … {more} more in {}", path.display()),
            None => outln!("  … {more} more (write them all with -o FILE)"),
        }
    }
    if let Some(path) = output {
        errln!("wrote {}", path.display());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tensor_names_by_role_then_plain() {
        let t = vec!["candidates=cand".to_string(), "feats".to_string()];
        assert_eq!(tensor_for(&t, "candidates"), Some("cand"));
        assert_eq!(tensor_for(&t, "train-features"), Some("feats"));
        let t = vec!["a=b".to_string()];
        // Not a role: the whole string is a tensor name.
        assert_eq!(tensor_for(&t, "predictions"), Some("a=b"));
        assert_eq!(tensor_for(&[], "predictions"), None);
    }
}
