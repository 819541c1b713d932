//! `vlamotor train-policy`: train (or fine-tune) the built-in learned policy by behaviour
//! cloning, on the scripted expert's episodes on a pool, or on episodes already recorded
//! or exported (`--data`: demos, runs and repairs folders, LeRobot, RLDS and JSONL
//! datasets). `--model vision` trains the image-conditioned policy instead, on the expert's
//! episodes on a pool, filmed by the scene camera as they run.

use std::path::{Path, PathBuf};

use clap::Args;
use miette::{Result, miette};
use serde_json::json;

use vlamotor::campaign::episode::{EpisodeOptions, run_episode};
use vlamotor::campaign::expert::ScriptedExpert;
use vlamotor::campaign::learned::{
    Sample, TrainOptions, TrainReport, TrainingLog, train_episodes, training_log_file,
    write_trained,
};
use vlamotor::campaign::pool::Pool;
use vlamotor::export::convert::{builtin_spec, dataset_episode, samples};
use vlamotor::export::dataset::{KeyMap, Provenance};
use vlamotor::export::source::SourceEpisode;
use vlamotor::export::training_episodes;

use super::Format;
use super::output::{Outcome, errln, outln, print_json};
use super::progress::Progress;
use vlamotor::campaign::policies::read_weights;

/// Arguments of `vlamotor train-policy`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// A pool of training scenes (from `vlamotor generate`, usually `--profile narrow`):
    /// the scripted expert is run on each and its successful episodes are learned.
    #[arg(value_name = "POOL", required_unless_present = "data")]
    pub pool: Option<PathBuf>,
    /// Episodes to learn from: a folder of `vlamotor demos`, `test` or `repair`, or a
    /// dataset of `vlamotor export` (LeRobot, RLDS, JSONL). Repeat to merge.
    #[arg(long, value_name = "SOURCE")]
    pub data: Vec<PathBuf>,
    /// Continue from these weights (fine-tuning) instead of a fresh initialisation; `builtin`
    /// names the embedded weights.
    #[arg(long, value_name = "WEIGHTS")]
    pub init: Option<PathBuf>,
    /// Where to write the weights (JSON); the losses per epoch go beside them, in
    /// `NAME.training.json`.
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    /// Passes over the demonstrations.
    #[arg(long, default_value_t = 40, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub epochs: u32,
    /// Adam's step size (fine-tuning usually wants a smaller one than the default).
    #[arg(long, default_value_t = 2e-3, value_parser = parse_rate)]
    pub learning_rate: f32,
    /// Share of the episodes held out for validation (whole episodes, never single frames).
    #[arg(long, default_value_t = 0.1, value_parser = parse_share)]
    pub validation: f32,
    /// Also write the training set as test selection reads it: DIR/latents.npy and
    /// DIR/actions.npy (for `vlamotor select RUNS --train DIR`).
    #[arg(long, value_name = "DIR")]
    pub dataset: Option<PathBuf>,
    /// Seed of the initialisation, the validation split and the shuffling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Samples per Adam step.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=4096))]
    pub batch: u32,
    /// Which policy to train: `state` (`--policy learned`, weights in JSON) or `vision`
    /// (`--policy learned-vision`: `-o NAME.safetensors`, its configuration in `NAME.json`;
    /// from a POOL only).
    #[arg(long, value_enum, default_value_t)]
    pub model: Model,
    /// Vision: augment the training images (shifts of up to 2 pixels, ±10 % brightness,
    /// ±5 % per channel).
    #[arg(long)]
    pub augment: bool,
    /// Keep every N-th frame of each episode in `--dataset` (1: all of them): a smaller
    /// training set for selection to search, as the embedded vision policy's is.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub dataset_stride: u32,
    /// Vision: the architecture, a JSON file as `NAME.json` beside trained weights holds it;
    /// the fields it leaves out are the standard architecture's (64 × 64 images), so
    /// `{"crop": 0.5, "keypoint_weight": 2}` is a whole file.
    #[arg(long, value_name = "JSON")]
    pub vision_config: Option<PathBuf>,
    /// Vision: push the expert's executed actions off its path by up to this share of a
    /// full step per axis, so the demonstrations show recoveries (the labels stay the
    /// expert's own actions; 0 for clean demonstrations).
    #[arg(long, default_value_t = 0.0, value_parser = parse_noise)]
    pub demo_noise: f32,
    /// What to print on stdout.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// The policy `train-policy` trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Model {
    /// The state-based MLP (`learned`).
    #[default]
    State,
    /// The image-conditioned network (`learned-vision`).
    Vision,
}

impl TrainArgs {
    /// The optimisation's options, as the flags give them.
    pub fn options(&self) -> TrainOptions {
        TrainOptions {
            epochs: self.epochs as usize,
            seed: self.seed,
            learning_rate: self.learning_rate,
            validation: self.validation,
            batch: self.batch as usize,
        }
    }
}

/// The `--format json` summary both models print: sources, counts, losses, where the
/// weights went.
pub fn report_summary(
    sources: &[serde_json::Value],
    report: &TrainReport,
    options: &TrainOptions,
    output: &Path,
) -> serde_json::Map<String, serde_json::Value> {
    let summary = json!({
        "sources": sources,
        "demonstrations": report.train_episodes + report.validation_episodes,
        "samples": report.train_samples + report.validation_samples,
        "train_episodes": report.train_episodes,
        "validation_episodes": report.validation_episodes,
        "epochs": options.epochs,
        "final_loss": report.epochs.last().map(|e| e.train),
        "final_validation": report.final_validation(),
        "baseline_validation": report.baseline_validation,
        "worse_than_baseline": report.worse_than_baseline(),
        "weights": output.display().to_string(),
    });
    match summary {
        serde_json::Value::Object(map) => map,
        _ => serde_json::Map::new(),
    }
}

/// One epoch's losses on stderr, as training goes.
pub fn print_epoch(e: &vlamotor::campaign::learned::EpochLoss) {
    match e.validation {
        Some(v) => errln!(
            "epoch {:>4}  train {:.5}  validation {v:.5}",
            e.epoch,
            e.train
        ),
        None => errln!("epoch {:>4}  train {:.5}", e.epoch, e.train),
    }
}

fn parse_noise(text: &str) -> Result<f32, String> {
    match text.parse::<f32>() {
        Ok(v) if (0.0..=1.0).contains(&v) => Ok(v),
        _ => Err(format!("`{text}` is not a share of a step from 0 to 1")),
    }
}

fn parse_rate(text: &str) -> Result<f32, String> {
    match text.parse::<f32>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1.0 => Ok(v),
        _ => Err(format!("`{text}` is not a step size in (0, 1]")),
    }
}

fn parse_share(text: &str) -> Result<f32, String> {
    match text.parse::<f32>() {
        Ok(v) if (0.0..=0.9).contains(&v) => Ok(v),
        _ => Err(format!("`{text}` is not a share from 0 to 0.9")),
    }
}

/// The expert's successful episodes on `pool`, as training samples.
fn expert_episodes(pool_dir: &Path) -> Result<(Vec<Vec<Sample>>, usize)> {
    let pool = Pool::open(pool_dir)?;
    let mut progress = Progress::new(pool.index.cases.len() as u64, "demonstrations")?;
    let spec = builtin_spec("training", 10.0, Vec::new(), KeyMap::lerobot());
    let mut episodes = Vec::new();
    for case in &pool.index.cases {
        let scene = pool.scene(case)?;
        let episode = run_episode(
            &scene.scene,
            &mut ScriptedExpert::default(),
            &EpisodeOptions::default(),
        )
        .map_err(|e| miette!("case {}: {e}", case.id))?;
        progress.step(&case.id, false);
        // A failed demonstration would teach the failure.
        if !episode.report.success_final {
            continue;
        }
        let source = SourceEpisode {
            trace: episode.trace,
            provenance: Provenance {
                kind: "original".into(),
                case_id: case.id.clone(),
                scene_digest: scene.digest,
                policy: Some("expert".into()),
                planner: None,
                attempt: None,
                origin: None,
            },
        };
        episodes.push(samples(&dataset_episode(&source, None, &spec)?)?);
    }
    progress.finish();
    Ok((episodes, pool.index.cases.len()))
}

/// Run `vlamotor train-policy`.
pub fn run(args: TrainArgs) -> Result<Outcome> {
    if args.model == Model::Vision {
        return super::train_vision::run(args);
    }
    if args.augment || args.demo_noise > 0.0 || args.vision_config.is_some() {
        return Err(miette!(
            help = "add `--model vision`, or drop the option",
            "--augment, --demo-noise and --vision-config are for `--model vision`"
        ));
    }
    let log = training_log_file(&args.output);
    super::paths::Paths::new()
        .read_dir("POOL", args.pool.as_deref())
        .read_dirs("--data", &args.data)
        .read("--init", args.init.as_deref())
        .write_named(
            "--output",
            Some(&args.output),
            "the training log goes beside the weights",
        )
        .write_named(
            "--output",
            Some(&log),
            "the training log goes beside the weights",
        )
        .write_dir("--dataset", args.dataset.as_deref())
        .check()?;
    let init = match args.init.as_deref() {
        None => None,
        Some(p) if p == Path::new("builtin") => Some(
            vlamotor::campaign::learned::builtin_weights()
                .map_err(|e| miette!("the embedded policy weights: {e}"))?,
        ),
        Some(p) => Some(read_weights(p)?),
    };
    if let Some(w) = &init {
        w.validate()
            .map_err(|e| miette!("--init: bad policy weights: {e}"))?;
    }
    let mut episodes = Vec::new();
    let mut sources = Vec::new();
    if let Some(pool) = &args.pool {
        let (from_pool, cases) = expert_episodes(pool)?;
        sources.push(json!({"path": pool.display().to_string(), "kind": "pool",
                            "cases": cases, "episodes": from_pool.len()}));
        episodes.extend(from_pool);
    }
    if !args.data.is_empty() {
        let (from_data, counts) = training_episodes(&args.data)?;
        sources.extend(
            counts
                .iter()
                .map(|c| serde_json::to_value(c).unwrap_or_default()),
        );
        episodes.extend(from_data);
    }
    let options = args.options();
    let human = args.format == Format::Human;
    let report: TrainReport = train_episodes(&episodes, &options, init.as_ref(), &mut |e| {
        if human {
            print_epoch(e);
        }
    })
    .ok_or_else(|| {
        miette!(
            help = "use a larger pool, the narrow profile, or sources with successful episodes",
            "no successful episode to learn from"
        )
    })?;
    let weights = report
        .weights
        .clone()
        .ok_or_else(|| miette!("training returned no weights"))?;
    let init_name = args.init.as_ref().map(|p| p.display().to_string());
    let log = TrainingLog {
        weights: weights.fingerprint(),
        init: init_name,
        sources: &sources,
        options: &options,
        report: &report,
    };
    let strided: Vec<Vec<_>> = episodes
        .iter()
        .map(|e| {
            e.iter()
                .step_by(args.dataset_stride as usize)
                .copied()
                .collect()
        })
        .collect();
    write_trained(
        &args.output,
        &weights,
        &log,
        args.dataset.as_deref().map(|d| (d, strided.as_slice())),
    )?;
    let worse = report.worse_than_baseline();
    match args.format {
        Format::Json => {
            let mut summary = report_summary(&sources, &report, &options, &args.output);
            summary.insert("fine_tuned".into(), json!(report.fine_tuned));
            summary.insert("version".into(), json!(weights.fingerprint()));
            print_json(&summary)?
        }
        Format::Human => {
            outln!(
                "{} on {} samples of {} episodes ({} more held out), {} epochs: final loss {:.4}",
                if report.fine_tuned {
                    "fine-tuned"
                } else {
                    "trained"
                },
                report.train_samples,
                report.train_episodes,
                report.validation_episodes,
                options.epochs,
                report.epochs.last().map_or(f32::NAN, |e| e.train)
            );
            if let (Some(v), Some(b)) = (report.final_validation(), report.baseline_validation) {
                outln!("validation loss {v:.4} (predicting the mean action: {b:.4})");
            }
            if worse {
                outln!(
                    "warning: the policy ends no better on held-out episodes than always predicting the mean action"
                );
            }
            outln!(
                "weights {} in {} (losses in {})",
                weights.fingerprint(),
                args.output.display(),
                training_log_file(&args.output).display()
            );
        }
    }
    Ok(if worse {
        Outcome::Findings
    } else {
        Outcome::Ok
    })
}
