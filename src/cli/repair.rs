//! `vlamotor repair`, `vlamotor abstract` and `vlamotor report`: the repair loop over the
//! failures of a campaign, the failure abstraction of one case, and summaries of record
//! folders.
//!
//! Repair records are `REPAIRS/<id>.repair.json`, written atomically after the case's
//! program (`<id>.repair`) and demonstrations (`<id>.from-failure.episode.json`,
//! `<id>.from-start.episode.json`), so a record on disk means a finished case: running the
//! same command again skips them (errored cases are tried again), and a kill loses at most
//! the case in flight.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use clap::{Args, ValueEnum};
use miette::{IntoDiagnostic, Result, miette};

use vlamotor::agent::abstraction::Abstraction;
use vlamotor::agent::builtin::BuiltinPlanner;
use vlamotor::agent::openai::{ChatClient, ChatConfig};
use vlamotor::agent::planner::Planner;
use vlamotor::agent::prompts::Prompts;
use vlamotor::agent::repair::{
    Case, DemoMode, RepairOptions, RepairRecord, RepairStatus, abstract_case, failure_file,
    read_repair_folder, repair_case, repair_program_file, repair_record_file,
};
use vlamotor::agent::summary::{RepairsSummary, RunsSummary, summarize_repairs, summarize_runs};
use vlamotor::agent::vlm::{AnswerForm, VlmPlanner};
use vlamotor::campaign::record::{
    CAMPAIGN_FILE, CampaignInfo, MAX_RECORD_BYTES, RunRecord, read_error_folder, read_run_folder,
};
use vlamotor::campaign::trace::EpisodeTrace;
use vlamotor::fsio;

use super::Format;
use super::common::SkillsArgs;
use super::output::{Outcome, mixed_builds, outln, print_json};
use super::progress::Progress;
use vlamotor::campaign::pool::{Shard, is_plain_name, parse_shard};

/// Largest `--ids` file read.
const MAX_IDS_BYTES: u64 = 64 << 20;

/// Arguments of `vlamotor repair`.
#[derive(Debug, Args)]
pub struct RepairArgs {
    /// The runs folder written by `vlamotor test` (records and episode traces).
    #[arg(value_name = "RUNS")]
    pub runs: PathBuf,
    /// Repair only these cases: a JSON list of ids, or the output of `vlamotor select`.
    #[arg(long, value_name = "FILE")]
    pub ids: Option<PathBuf>,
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
    /// Seconds a model request may take.
    #[arg(long, value_name = "S", default_value_t = 120.0)]
    pub timeout: f64,
    /// Retries of a request after a 429, a 5xx or a timeout.
    #[arg(long, value_name = "N", default_value_t = 3)]
    pub retries: u32,
    /// Most model requests for the whole run; cases left when it is spent are `errored`.
    #[arg(long, value_name = "N")]
    pub max_requests: Option<u32>,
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

fn planner(args: &RepairArgs) -> Result<Box<dyn Planner>> {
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
    if !(args.timeout.is_finite() && args.timeout > 0.0 && args.timeout <= 3600.0) {
        return Err(miette!(
            help = "give seconds in (0, 3600]",
            "--timeout {} is not a timeout",
            args.timeout
        ));
    }
    let mut config = ChatConfig::new(args.base_url.clone(), model.to_string());
    config.api_key = std::env::var(&args.api_key_env)
        .ok()
        .filter(|k| !k.is_empty());
    config.timeout = Duration::from_secs_f64(args.timeout);
    config.max_retries = args.retries;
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

/// The ids in an `--ids` file: a JSON list of strings, or `vlamotor select`'s output
/// (`{"selected": [{"id": …}, …]}`).
fn read_ids(path: &Path) -> Result<Vec<String>> {
    let text = fsio::read_text(path, MAX_IDS_BYTES)?;
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| miette!("{}: not JSON: {e}", path.display()))?;
    let list = match &value {
        serde_json::Value::Array(items) => items.clone(),
        serde_json::Value::Object(o) => match o.get("selected") {
            Some(serde_json::Value::Array(items)) => items.clone(),
            _ => Vec::new(),
        },
        _ => Vec::new(),
    };
    let ids: Option<Vec<String>> = list
        .iter()
        .map(|v| match v {
            serde_json::Value::String(s) => Some(s.clone()),
            serde_json::Value::Object(o) => o.get("id")?.as_str().map(str::to_string),
            _ => None,
        })
        .collect();
    match ids {
        Some(ids) if !ids.is_empty() || list.is_empty() => Ok(ids),
        _ => Err(miette!(
            help = "give a JSON list of case ids, or the output of `vlamotor select -o FILE`",
            "{}: no list of case ids",
            path.display()
        )),
    }
}

/// A case's trace, with a message that says what to do when it is missing.
fn read_trace(runs: &Path, record: &RunRecord) -> Result<EpisodeTrace> {
    let Some(file) = &record.episode else {
        return Err(miette!(
            help = "run `vlamotor test` again on the pool with this runs folder: records without traces are run anew",
            "run record `{}` was written before episode traces were kept, so a repair has no state to start from",
            record.id
        ));
    };
    if !is_plain_name(file) {
        return Err(miette!(
            "run record `{}`: `{file}` is not a plain file name",
            record.id
        ));
    }
    EpisodeTrace::read(&runs.join(file)).map_err(|e| {
        miette!(
            help = "run `vlamotor test` again with this runs folder to write it",
            "run record `{}`: its episode trace: {e}",
            record.id
        )
    })
}

/// The finished record of case `id` in `dir`, if any, made by this planner for this very
/// run record.
fn finished(dir: &Path, record: &RunRecord, planner: &str) -> Option<RepairRecord> {
    let text = fsio::read_text(&dir.join(repair_record_file(&record.id)), MAX_RECORD_BYTES).ok()?;
    RepairRecord::from_json_str(&text).ok().filter(|r| {
        r.status != RepairStatus::Errored
            && r.planner == planner
            && r.sim_version == vlamotor::sim::SIM_VERSION
            && r.scene_digest == record.scene_digest
            && r.policy_version == record.policy_version
    })
}

/// Run `vlamotor repair`.
pub fn run(args: RepairArgs) -> Result<Outcome> {
    super::paths::Paths::new()
        .read_dir("RUNS", Some(&args.runs))
        .read("--ids", args.ids.as_deref())
        .read_dir("--prompts", args.prompts.as_deref())
        .read_dirs("--skills", &args.skills.dirs)
        .write_dir("--output", Some(&args.output))
        .check()?;
    let (registry, _) = args.skills.load()?;
    let mut planner = planner(&args)?;
    let mut records = read_run_folder(&args.runs)?;
    if records.is_empty() {
        return Err(miette!(
            help = "make them with `vlamotor test POOL --policy learned -o RUNS`",
            "{} holds no run records",
            args.runs.display()
        ));
    }
    if let Some(path) = &args.ids {
        let ids = read_ids(path)?;
        let known: std::collections::HashSet<&str> =
            records.iter().map(|r| r.id.as_str()).collect();
        if let Some(missing) = ids.iter().find(|id| !known.contains(id.as_str())) {
            return Err(miette!(
                help = "select from the same runs folder",
                "{}: case `{missing}` has no record in {}",
                path.display(),
                args.runs.display()
            ));
        }
        let wanted: std::collections::HashSet<String> = ids.into_iter().collect();
        records.retain(|r| wanted.contains(&r.id));
    }
    let failures: Vec<RunRecord> = records
        .into_iter()
        .filter(|r| !r.success_final)
        .enumerate()
        .filter(|(i, _)| i % args.shard.count == args.shard.index - 1)
        .map(|(_, r)| r)
        .collect();
    // Every case must be repairable before any runs: an old record is refused, not skipped.
    if let Some(old) = failures.iter().find(|r| r.episode.is_none()) {
        read_trace(&args.runs, old)?;
    }
    std::fs::create_dir_all(&args.output)
        .map_err(|e| miette!("cannot create {}: {e}", args.output.display()))?;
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
    if options.model_abstraction && args.planner == "builtin" {
        return Err(miette!(
            help = "use `--abstraction vlm` with `--planner openai:MODEL`",
            "the built-in planner has no model to write an abstraction"
        ));
    }
    let mut progress = Progress::new(failures.len() as u64, "failures")?;
    let name = planner.name();
    let mut done = Vec::with_capacity(failures.len());
    let mut resumed = 0;
    for record in &failures {
        if let Some(r) = finished(&args.output, record, &name) {
            resumed += 1;
            progress.step(&format!("{} resumed", r.id), false);
            done.push(r);
            continue;
        }
        let trace = read_trace(&args.runs, record)?;
        let case = Case {
            scene: &trace.scene,
            record,
            trace: &trace,
        };
        let out = repair_case(&case, &record.scene, planner.as_mut(), &registry, &options)?;
        // The failed episode first, so a from-failure demonstration on disk can always be
        // joined to it.
        if out
            .record
            .demos
            .iter()
            .any(|d| d.origin == DemoMode::FromFailure)
        {
            fsio::write_atomic(
                &args.output.join(failure_file(&record.id)),
                trace.to_json_string().as_bytes(),
            )?;
        }
        for ((_, t), demo) in out.traces.iter().zip(&out.record.demos) {
            fsio::write_atomic(&args.output.join(&demo.file), t.to_json_string().as_bytes())?;
        }
        if let Some(program) = &out.record.program {
            fsio::write_atomic(
                &args.output.join(repair_program_file(&record.id)),
                program.as_bytes(),
            )?;
        }
        let text = serde_json::to_string_pretty(&out.record).into_diagnostic()?;
        fsio::write_atomic(
            &args.output.join(repair_record_file(&record.id)),
            format!("{text}\n").as_bytes(),
        )?;
        progress.step(
            &format!("{} {}", record.id, out.record.status.as_str()),
            out.record.status == RepairStatus::Errored,
        );
        done.push(out.record);
    }
    progress.finish();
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
