//! `vlamotor demos` (the original data: the expert's episodes on a pool, in the episode
//! form repairs use) and `vlamotor export` (episodes and datasets into one training
//! dataset: LeRobot v3.0, RLDS or JSONL).

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use miette::{IntoDiagnostic, Result, miette};

use vlamotor::campaign::client::ClientOptions;
use vlamotor::campaign::episode::EpisodeOptions;
use vlamotor::campaign::policies::PolicySpec;
use vlamotor::campaign::pool::{
    CaseDone, Pool, PoolRunOptions, Shard, parse_shard, run_pool, summarize,
};
use vlamotor::export::convert::{CAMERA_NAMES, builtin_spec};
use vlamotor::export::dataset::{CameraSpec, KeyMap};
use vlamotor::export::{DatasetFormat, ExportOptions, export};
use vlamotor::fsio;

use super::Format;
use super::output::{Outcome, outln, print_json};
use super::progress::Progress;

/// Largest `--keys` file read.
const MAX_KEYS_BYTES: u64 = 1 << 20;
/// Largest side of an exported camera frame.
const MAX_IMAGE_SIDE: u32 = 1024;

/// Arguments of `vlamotor demos`.
#[derive(Debug, Args)]
pub struct DemosArgs {
    /// The pool (from `vlamotor generate`).
    #[arg(value_name = "POOL")]
    pub pool: PathBuf,
    /// Where the episodes go: one run record and one episode trace per case (its
    /// successes are the demonstrations).
    #[arg(short, long, value_name = "DEMOS")]
    pub output: PathBuf,
    /// Who demonstrates: `expert`, `learned`, or a policy server (`openpi://HOST:PORT`,
    /// `openvla+http://HOST:PORT/act`, with the default client options of `vlamotor test`).
    #[arg(long, value_name = "POLICY", default_value = "expert", value_parser = PolicySpec::parse)]
    pub policy: PolicySpec,
    /// Weights of the learned policy, when it demonstrates.
    #[arg(long, value_name = "FILE")]
    pub weights: Option<PathBuf>,
    /// Run only the cases of shard K of N.
    #[arg(long, value_name = "K/N", value_parser = parse_shard, default_value = "1/1")]
    pub shard: Shard,
    /// Run into a folder that holds another pool's or another policy's records.
    #[arg(long)]
    pub force: bool,
    /// Stop once this many episodes succeeded (a fixed number of demonstrations).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub limit: Option<u64>,
    /// What to print.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// Run `vlamotor demos`.
pub fn run_demos(args: DemosArgs) -> Result<Outcome> {
    super::paths::Paths::new()
        .read_dir("POOL", Some(&args.pool))
        .read("--weights", args.weights.as_deref())
        .write_dir("--output", Some(&args.output))
        .check()?;
    let pool = Pool::open(&args.pool)?;
    let policy = args
        .policy
        .build(args.weights.as_deref(), &ClientOptions::default())?;
    let name = policy.name().to_string();
    let mut progress = Progress::new(pool.shard(args.shard).len() as u64, "episodes")?;
    let options = PoolRunOptions {
        shard: args.shard,
        episode: EpisodeOptions::default(),
        max_successes: args.limit.map(|n| n as usize),
        max_errors: Some(5),
        force: args.force,
    };
    let run = run_pool(
        &pool,
        &mut [policy],
        &args.output,
        &options,
        &mut |done| match done {
            CaseDone::Ran(r) | CaseDone::Resumed(r) => progress.step(&r.id, false),
            CaseDone::Errored(e) => progress.step(&format!("{} errored: {}", e.id, e.reason), true),
        },
    )?;
    progress.finish();
    let summary = summarize(&name, args.shard, &run);
    if let Some(why) = &summary.stopped {
        return Err(miette!(code = "pool::stopped", "{why}"));
    }
    match args.format {
        Format::Json => print_json(&summary)?,
        Format::Human => outln!(
            "{} demonstrations: {} of {} episodes succeeded ({} resumed); in {}",
            summary.policy,
            summary.success_final,
            summary.cases,
            summary.resumed,
            args.output.display()
        ),
    }
    Ok(if summary.success_final == 0 {
        Outcome::Findings
    } else {
        Outcome::Ok
    })
}

/// `--format` of `vlamotor export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DatasetFormatArg {
    /// LeRobot v3.0 (parquet, PNG frames embedded).
    Lerobot,
    /// RLDS TFRecord shards, as OpenVLA and Octo read them through TFDS.
    Rlds,
    /// One JSON line per step, PNG files beside them.
    Jsonl,
}

/// Arguments of `vlamotor export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Folders of `vlamotor repair`, `demos` or `test` (their successful episodes), and
    /// datasets of `vlamotor export` to merge in.
    #[arg(value_name = "SOURCES", required = true)]
    pub sources: Vec<PathBuf>,
    /// The dataset format.
    #[arg(long, value_enum)]
    pub format: DatasetFormatArg,
    /// The dataset folder (written under a temporary name, renamed when complete).
    #[arg(short, long, value_name = "OUT")]
    pub output: PathBuf,
    /// Frames per second: the control rate (10) or an integer fraction of it.
    #[arg(long, default_value_t = 10.0)]
    pub fps: f64,
    /// Key names: `lerobot` (observation.state, action, observation.images.front…),
    /// `openpi` (state, actions, image, wrist_image), or a JSON file of
    /// {"state", "environment_state", "action", "cameras": {"front": …, "wrist": …}}.
    #[arg(
        long,
        default_value = "lerobot",
        value_name = "lerobot|openpi|FILE.json"
    )]
    pub keys: String,
    /// Cameras to render, comma-separated: `front` (the scene's camera), `wrist`; `none`
    /// for no images.
    #[arg(long, default_value = "front,wrist")]
    pub cameras: String,
    /// Size of the camera frames, WIDTHxHEIGHT.
    #[arg(long, default_value = "224x224", value_parser = parse_size)]
    pub image_size: (u32, u32),
    /// The dataset's name (LeRobot repo id, RLDS shard names).
    #[arg(long, default_value = "vlamotor")]
    pub name: String,
    /// Export a from-failure repair without the failed episode before it.
    #[arg(long)]
    pub repair_segment_only: bool,
    /// Replace an existing output folder.
    #[arg(long)]
    pub force: bool,
    /// What to print about the export.
    #[arg(long = "print", value_enum, default_value_t)]
    pub print: Format,
}

fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let bad = || {
        format!(
            "`{text}` is not a size: write WIDTHxHEIGHT, e.g. 224x224 (at most {MAX_IMAGE_SIDE})"
        )
    };
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    );
    if w == 0 || h == 0 || w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE {
        return Err(bad());
    }
    Ok((w, h))
}

fn key_map(text: &str) -> Result<KeyMap> {
    let keys = match text {
        "lerobot" => KeyMap::lerobot(),
        "openpi" => KeyMap::openpi(),
        file => {
            let path = PathBuf::from(file);
            let body = fsio::read_text(&path, MAX_KEYS_BYTES)?;
            serde_json::from_str(&body).map_err(|e| {
                miette!(
                    help = r#"write {"state": "...", "environment_state": "...", "action": "...", "cameras": {"front": "...", "wrist": "..."}}"#,
                    "{}: not a key map: {e}",
                    path.display()
                )
            })?
        }
    };
    keys.validate().map_err(|e| miette!("--keys {text}: {e}"))?;
    Ok(keys)
}

/// Run `vlamotor export`.
pub fn run_export(args: ExportArgs) -> Result<Outcome> {
    super::paths::Paths::new()
        .read_dirs("SOURCES", &args.sources)
        .write_dir("--output", Some(&args.output))
        .check()?;
    let keys = key_map(&args.keys)?;
    let (width, height) = args.image_size;
    let mut cameras = Vec::new();
    if args.cameras.trim() != "none" {
        for name in args.cameras.split(',').map(str::trim) {
            if !CAMERA_NAMES.contains(&name) {
                return Err(miette!(
                    "--cameras: no camera `{name}`: choose from {}, or `none`",
                    CAMERA_NAMES.join(", ")
                ));
            }
            if cameras.iter().any(|c: &CameraSpec| c.name == name) {
                return Err(miette!("--cameras: `{name}` is named twice"));
            }
            if keys.camera(name).is_none() {
                return Err(miette!("--keys {}: no key for camera `{name}`", args.keys));
            }
            cameras.push(CameraSpec {
                name: name.to_string(),
                width,
                height,
            });
        }
    }
    if !(args.fps.is_finite() && args.fps > 0.0) {
        return Err(miette!("--fps {} is not a positive rate", args.fps));
    }
    let format = match args.format {
        DatasetFormatArg::Lerobot => DatasetFormat::Lerobot,
        DatasetFormatArg::Rlds => DatasetFormat::Rlds,
        DatasetFormatArg::Jsonl => DatasetFormat::Jsonl,
    };
    let options = ExportOptions {
        format,
        spec: builtin_spec(&args.name, args.fps, cameras, keys),
        repair_segment_only: args.repair_segment_only,
        replace: args.force,
    };
    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{spinner} {pos} episodes exported, {elapsed} {msg}")
            .into_diagnostic()?,
    );
    let report = export(&args.sources, &args.output, &options, &mut |episode| {
        bar.set_message(episode.provenance.case_id.clone());
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    match args.print {
        Format::Json => print_json(&report)?,
        Format::Human => {
            outln!(
                "{} dataset in {}: {} episodes, {} frames, {} tasks, {} data files",
                report.format,
                report.output.display(),
                report.summary.episodes,
                report.summary.frames,
                report.summary.tasks,
                report.summary.files
            );
            for (kind, n) in &report.by_kind {
                outln!("  {kind:<10} {n:>6} episodes");
            }
            for s in &report.sources {
                outln!("  from {} ({}): {}", s.path.display(), s.kind, s.episodes);
            }
        }
    }
    Ok(Outcome::Ok)
}
