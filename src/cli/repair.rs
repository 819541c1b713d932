//! `vlamotor repair`, `vlamotor abstract` and `vlamotor report`: the repair loop over the
//! failures of a campaign, the failure abstraction of one case, and summaries of record
//! folders.
//!
//! The folder loop (records, resume, atomic writes) is `agent::folder`; this module builds
//! the planner from the flags and prints.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use clap::{Args, ValueEnum};
use miette::{Result, miette};

use vlamotor::agent::abstraction::Abstraction;
use vlamotor::agent::builtin::BuiltinPlanner;
use vlamotor::agent::folder::{failures_to_repair, read_ids, read_trace, repair_failures};
use vlamotor::agent::openai::{ChatClient, ChatConfig};
use vlamotor::agent::planner::Planner;
use vlamotor::agent::prompts::Prompts;
use vlamotor::agent::repair::{
    Case, DemoMode, RepairOptions, RepairStatus, abstract_case, read_repair_folder,
};
use vlamotor::agent::summary::{RepairsSummary, RunsSummary, summarize_repairs, summarize_runs};
use vlamotor::agent::vlm::{AnswerForm, VlmPlanner};
use vlamotor::campaign::record::{
    CAMPAIGN_FILE, CampaignInfo, MAX_RECORD_BYTES, RunRecord, read_error_folder, read_run_folder,
};
use vlamotor::fsio;

use super::Format;
use super::common::SkillsArgs;
use super::output::{Outcome, mixed_builds, outln, print_json};
use super::progress::Progress;
use vlamotor::campaign::pool::{Shard, parse_shard};

/// Arguments of `vlamotor repair`.
#[derive(Debug, Args)]
pub struct RepairArgs {
    /// The runs folder written by `vlamotor test` (records and episode traces).
    #[arg(value_name = "RUNS")]
    pub runs: PathBuf,
    /// Repair only these cases: a JSON list of ids, or the output of `vlamotor select`.
    #[arg(long, value_name = "FILE")]
    pub ids: Option<PathBuf>,
    /// Who writes the programs, and how it is reached.
    #[command(flatten)]
    pub planner: PlannerArgs,
    /// Seconds a model request may take.
    #[arg(long, value_name = "S", default_value_t = 120.0)]
    pub timeout: f64,
    /// Retries of a request after a 429, a 5xx or a timeout.
    #[arg(long, value_name = "N", default_value_t = 3)]
    pub retries: u32,
    /// Programs run per case at most.
    #[arg(long, value_name = "N", default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=20))]
    pub max_attempts: u32,
    /// Corrections asked per attempt when an answer does not check.
    #[arg(long, value_name = "N", default_value_t = 2, value_parser = clap::value_parser!(u32).range(0..=10))]
    pub max_fixes: u32,
    /// Who writes the failure abstraction the planner gets: the simulator's ground truth,
    /// or the planner's model from the image and the ground-truth facts (validated against
    /// the abstraction's schema; the ground truth when it does not validate).
    #[arg(long, value_enum, default_value_t = AbstractionArg::GroundTruth)]
    pub abstraction: AbstractionArg,
    /// Which demonstrations a repaired case keeps.
    #[arg(long, value_enum, default_value_t = DemosArg::FromFailure)]
    pub demos: DemosArg,
    /// Where the repair records go (created if missing).
    #[arg(short, long, value_name = "REPAIRS")]
    pub output: PathBuf,
    /// Only the failures of shard K of N (i mod N = K − 1 over the sorted failures).
    #[arg(long, value_name = "K/N", value_parser = parse_shard, default_value = "1/1")]
    pub shard: Shard,
    /// What to print on stdout.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
    #[command(flatten)]
    pub skills: SkillsArgs,
}

/// The planner flags `repair` and `pipeline` share.
#[derive(Debug, Args)]
pub struct PlannerArgs {
    /// Who writes the programs: `builtin` (offline) or `openai:MODEL` (any
    /// OpenAI-compatible chat-completions server, see `--base-url`).
    #[arg(long, default_value = "builtin")]
    pub planner: String,
    /// The server of an `openai:` planner (OpenAI, vLLM, Ollama, SGLang…).
    #[arg(long, value_name = "URL", default_value = "https://api.openai.com/v1")]
    pub base_url: String,
    /// The environment variable that holds the API key (sent as a bearer token; never
    /// written anywhere). Unset is fine for servers without keys.
    #[arg(long, value_name = "NAME", default_value = "OPENAI_API_KEY")]
    pub api_key_env: String,
    /// How the model answers: JSON under the strict schema, or `.repair` text.
    #[arg(long, value_enum, default_value_t = AnswerArg::Json)]
    pub answer: AnswerArg,
    /// Prompt templates that take the place of the embedded ones (`system.md`,
    /// `repair.md`, `answer_json.md`, `answer_dsl.md`).
    #[arg(long, value_name = "DIR")]
    pub prompts: Option<PathBuf>,
    /// Most model requests for the whole run; cases left when it is spent are `errored`.
    #[arg(long, value_name = "N")]
    pub max_requests: Option<u32>,
}

/// `--answer` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AnswerArg {
    /// JSON under the strict schema of the program form.
    Json,
    /// `.repair` text.
    Dsl,
}

/// `--abstraction` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AbstractionArg {
    /// Computed from the simulator's ground truth.
    GroundTruth,
    /// Written by the planner's model (`openai:` planners).
    Vlm,
}

/// `--demos` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DemosArg {
    /// The repair from the failure's final state.
    FromFailure,
    /// The successful program replayed from the scene's start.
    FromStart,
    /// Both.
    Both,
}

impl PlannerArgs {
    /// The planner these flags name; a model's requests take at most `timeout` seconds
    /// and are retried `retries` times.
    pub fn build(&self, timeout: f64, retries: u32) -> Result<Box<dyn Planner>> {
        planner(self, timeout, retries)
    }
}

fn planner(args: &PlannerArgs, timeout: f64, retries: u32) -> Result<Box<dyn Planner>> {
    if args.planner == "builtin" {
        return Ok(Box::new(BuiltinPlanner::default()));
    }
    let Some(model) = args
        .planner
        .strip_prefix("openai:")
        .filter(|m| !m.is_empty())
    else {
        return Err(miette!(
            help = "use `--planner builtin` or `--planner openai:MODEL` with `--base-url URL`",
            "`{}` is not a planner",
            args.planner
        ));
    };
    if !(timeout.is_finite() && timeout > 0.0 && timeout <= 3600.0) {
        return Err(miette!(
            help = "give seconds in (0, 3600]",
            "--timeout {timeout} is not a timeout"
        ));
    }
    let mut config = ChatConfig::new(args.base_url.clone(), model.to_string());
    config.api_key = std::env::var(&args.api_key_env)
        .ok()
        .filter(|k| !k.is_empty());
    config.timeout = Duration::from_secs_f64(timeout);
    config.max_retries = retries;
    config.max_requests = args.max_requests;
    config.temperature = Some(0.0);
    let client = ChatClient::new(config).map_err(|e| miette!("{e}"))?;
    let prompts = match &args.prompts {
        Some(dir) => Prompts::with_dir(dir)?,
        None => Prompts::default(),
    };
    let answer = match args.answer {
        AnswerArg::Json => AnswerForm::Json,
        AnswerArg::Dsl => AnswerForm::Dsl,
    };
    Ok(Box::new(VlmPlanner::new(client, prompts, answer)))
}

/// Run `vlamotor repair`.
pub fn run(args: RepairArgs) -> Result<Outcome> {
    super::paths::Paths::new()
        .read_dir("RUNS", Some(&args.runs))
        .read("--ids", args.ids.as_deref())
        .read_dir("--prompts", args.planner.prompts.as_deref())
        .read_dirs("--skills", &args.skills.dirs)
        .write_dir("--output", Some(&args.output))
        .check()?;
    let (registry, _) = args.skills.load()?;
    let mut planner = args.planner.build(args.timeout, args.retries)?;
    let ids = args.ids.as_deref().map(read_ids).transpose()?;
    let failures = failures_to_repair(&args.runs, ids.as_deref(), args.shard)?;
    let options = RepairOptions {
        max_attempts: args.max_attempts as usize,
        max_fixes: args.max_fixes as usize,
        demos: match args.demos {
            DemosArg::FromFailure => DemoMode::FromFailure,
            DemosArg::FromStart => DemoMode::FromStart,
            DemosArg::Both => DemoMode::Both,
        },
        model_abstraction: args.abstraction == AbstractionArg::Vlm,
    };
    if options.model_abstraction && args.planner.planner == "builtin" {
        return Err(miette!(
            help = "use `--abstraction vlm` with `--planner openai:MODEL`",
            "the built-in planner has no model to write an abstraction"
        ));
    }
    let mut progress = Progress::new(failures.len() as u64, "failures")?;
    let run = repair_failures(
        &args.runs,
        &failures,
        &args.output,
        planner.as_mut(),
        &registry,
        &options,
        &mut |r, resumed| {
            if resumed {
                progress.step(&format!("{} resumed", r.id), false);
            } else {
                progress.step(
                    &format!("{} {}", r.id, r.status.as_str()),
                    r.status == RepairStatus::Errored,
                );
            }
        },
    )?;
    progress.finish();
    let (name, resumed, done) = (run.planner, run.resumed, run.records);
    let summary = summarize_repairs(&done);
    match args.format {
        Format::Json => print_json(&serde_json::json!({
            "planner": name,
            "resumed": resumed,
            "summary": summary,
        }))?,
        Format::Human => {
            outln!(
                "{name} on {} failures ({resumed} resumed from earlier records)",
                summary.cases
            );
            print_repairs(&summary);
            outln!("records in {}", args.output.display());
        }
    }
    Ok(if summary.failed + summary.errored == 0 {
        Outcome::Ok
    } else {
        Outcome::Findings
    })
}

fn print_repairs(s: &RepairsSummary) {
    outln!(
        "  repaired {}  failed {}  unrecoverable {}  errored {}{}",
        s.repaired,
        s.failed,
        s.unrecoverable,
        s.errored,
        s.repaired_share
            .map(|v| format!("  ({:.1} % of the recoverable)", v * 100.0))
            .unwrap_or_default()
    );
    outln!(
        "  replayed in the policy's action space: {} of {} repaired; {} demonstrations",
        s.replayed,
        s.repaired,
        s.demos
    );
    if let Some(t) = s.seconds_per_repaired {
        outln!("  {t:.2} s per repaired case");
    }
    let attempts: Vec<String> = s
        .attempts
        .iter()
        .map(|(k, v)| format!("{k}: {v}"))
        .collect();
    outln!("  attempts to repair: {}", attempts.join(", "));
    for (task, t) in &s.by_task {
        outln!(
            "  {task:<10} {:>5} cases  repaired {:>5}  unrecoverable {:>5}",
            t.cases,
            t.repaired,
            t.unrecoverable
        );
    }
    for (kind, t) in &s.by_failure {
        outln!(
            "  failure {kind:<22} {:>5} cases  repaired {:>5}  unrecoverable {:>5}",
            t.cases,
            t.repaired,
            t.unrecoverable
        );
    }
    for (signal, n) in &s.by_error_signal {
        outln!("  attempt error {signal:<22} {n}");
    }
    if let Some((p, c)) = s.tokens {
        outln!("  tokens: {p} prompt, {c} completion");
    }
}

/// Arguments of `vlamotor abstract`.
#[derive(Debug, Args)]
pub struct AbstractArgs {
    /// A run record (`RUNS/<id>.run.json`); its episode trace is read from beside it.
    #[arg(value_name = "RECORD")]
    pub record: PathBuf,
    /// What to print.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// Run `vlamotor abstract`.
pub fn run_abstract(args: AbstractArgs) -> Result<Outcome> {
    let why = "its episode trace is read from beside it";
    super::paths::Paths::new()
        .read_named("RECORD", Some(&args.record), why)
        .check()?;
    let text = fsio::read_text(&args.record, MAX_RECORD_BYTES)?;
    let record = RunRecord::from_json_str(&text)
        .map_err(|e| miette!("{}: not a run record: {e}", args.record.display()))?;
    let dir = args
        .record
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let trace = read_trace(dir, &record)?;
    let abstraction: Abstraction = abstract_case(&Case {
        scene: &trace.scene,
        record: &record,
        trace: &trace,
    })?;
    match args.format {
        Format::Json => print_json(&abstraction)?,
        Format::Human => super::output::out!("{}", abstraction.to_text()),
    }
    Ok(if abstraction.success {
        Outcome::Ok
    } else {
        Outcome::Findings
    })
}

/// Arguments of `vlamotor report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// A runs folder (`vlamotor test`) or a repairs folder (`vlamotor repair`).
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
    /// What to print.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// Run `vlamotor report`.
pub fn run_report(args: ReportArgs) -> Result<Outcome> {
    super::paths::Paths::new()
        .read_dir("DIR", Some(&args.dir))
        .check()?;
    let repairs = read_repair_folder(&args.dir)?;
    let runs = std::fs::read_dir(&args.dir)
        .map_err(|e| miette!("cannot read {}: {e}", args.dir.display()))?
        .flatten()
        .any(|e| {
            let name = e.file_name();
            let name = name.to_string_lossy();
            name.ends_with(".run.json") || name.ends_with(".error.json")
        });
    if !repairs.is_empty() {
        let summary = summarize_repairs(&repairs);
        match args.format {
            Format::Json => print_json(&summary)?,
            Format::Human => {
                outln!("{}: {} repair records", args.dir.display(), summary.cases);
                print_repairs(&summary);
            }
        }
        return Ok(Outcome::Ok);
    }
    if !runs {
        return Err(miette!(
            help = "give the -o folder of `vlamotor test` or `vlamotor repair`",
            "{} holds neither run records nor repair records",
            args.dir.display()
        ));
    }
    let records = read_run_folder(&args.dir)?;
    let info: Option<CampaignInfo> = fsio::read_text(&args.dir.join(CAMPAIGN_FILE), 1 << 20)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let errors = read_error_folder(&args.dir)?;
    let summary: RunsSummary =
        summarize_runs(&records, &errors, info.as_ref().map(|i| i.pool_cases));
    match args.format {
        Format::Json => print_json(&summary)?,
        Format::Human => {
            outln!(
                "{}: {} of {} cases done, {} passed, {} failed, {} errored",
                args.dir.display(),
                summary.done,
                summary.cases,
                summary.passed,
                summary.failed,
                summary.errored
            );
            let by_task: BTreeMap<_, _> = summary.by_task.iter().collect();
            for (task, t) in by_task {
                outln!("  {task:<10} {:>5} done  {:>5} passed", t.done, t.passed);
            }
            for (failure, n) in &summary.by_failure {
                outln!("  failed: {failure:<24} {n}");
            }
            if let Some(warning) = mixed_builds(&summary.builds) {
                outln!("  warning: {warning}");
            }
        }
    }
    Ok(Outcome::Ok)
}
