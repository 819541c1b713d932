//! `vlamotor train-policy --model vision`: the image-conditioned policy, trained on the
//! scripted expert's episodes on a pool, each control step filmed by the scene camera at
//! the network's image size as the episode runs.

use miette::{Result, miette};
use serde_json::json;

use vlamotor::campaign::learned::{TrainOptions, training_log_file, write_latent_dataset};
use vlamotor::campaign::pool::Pool;
use vlamotor::campaign::vision::train::{Frame, VisionOptions, expert_frames, latents, train};
use vlamotor::campaign::vision::{Augmentation, POLICY_NAME};
use vlamotor::campaign::vision::{VisionConfig, config_file, write_model};

use super::Format;
use super::output::{Outcome, errln, outln, print_json};
use super::progress::Progress;
use super::train::TrainArgs;

/// Run `vlamotor train-policy --model vision`.
pub fn run(args: TrainArgs) -> Result<Outcome> {
    let Some(pool_dir) = args.pool.as_deref() else {
        return Err(miette!(
            help = "give a POOL: the vision policy learns from the expert's episodes filmed as they run",
            "--model vision trains from a pool only"
        ));
    };
    if !args.data.is_empty() || args.init.is_some() {
        return Err(miette!(
            help = "drop --data and --init, or train `--model state`",
            "--model vision does not take --data or --init yet"
        ));
    }
    if args.output.extension().is_none_or(|e| e != "safetensors") {
        return Err(miette!(
            help = "name it NAME.safetensors; the configuration goes to NAME.json beside it",
            "--model vision writes safetensors weights, not `{}`",
            args.output.display()
        ));
    }
    let config_path = config_file(&args.output);
    let log_path = training_log_file(&args.output);
    super::paths::Paths::new()
        .read_dir("POOL", Some(pool_dir))
        .write_named(
            "--output",
            Some(&args.output),
            "the configuration and the training log go beside the weights",
        )
        .write_named(
            "--output",
            Some(&config_path),
            "the configuration and the training log go beside the weights",
        )
        .write_named(
            "--output",
            Some(&log_path),
            "the configuration and the training log go beside the weights",
        )
        .write_dir("--dataset", args.dataset.as_deref())
        .check()?;
    let vision = VisionOptions {
        config: VisionConfig::standard(),
        augmentation: args.augment.then_some(Augmentation {
            max_shift: 2,
            jitter: 0.1,
        }),
    };
    let pool = Pool::open(pool_dir)?;
    let started = std::time::Instant::now();
    let mut progress = Progress::new(pool.index.cases.len() as u64, "demonstrations")?;
    let mut episodes: Vec<Vec<Frame>> = Vec::new();
    for case in &pool.index.cases {
        let scene = pool.scene(case)?;
        let frames = expert_frames(&scene.scene, &vision.config)
            .map_err(|e| miette!("case {}: {e}", case.id))?;
        progress.step(&case.id, false);
        episodes.extend(frames);
    }
    progress.finish();
    let demo_seconds = started.elapsed().as_secs_f64();
    let sources = [
        json!({"path": pool_dir.display().to_string(), "kind": "pool",
                          "cases": pool.index.cases.len(), "episodes": episodes.len()}),
    ];
    let options = TrainOptions {
        epochs: args.epochs as usize,
        seed: args.seed,
        learning_rate: args.learning_rate,
        validation: args.validation,
        batch: args.batch as usize,
    };
    let human = args.format == Format::Human;
    let (model, report, throughput) = train(&episodes, &options, &vision, &mut |e| {
        if human {
            match e.validation {
                Some(v) => errln!(
                    "epoch {:>4}  train {:.5}  validation {v:.5}",
                    e.epoch,
                    e.train
                ),
                None => errln!("epoch {:>4}  train {:.5}", e.epoch, e.train),
            }
        }
    })?
    .ok_or_else(|| {
        miette!(
            help = "use a larger pool or the narrow profile",
            "no successful episode to learn from"
        )
    })?;
    let version = model.fingerprint()?;
    write_model(&args.output, &model)?;
    let log = json!({
        "weights": version,
        "policy": POLICY_NAME,
        "sources": sources,
        "options": options,
        "vision": vision,
        "report": report,
        "throughput": throughput,
        "frames_per_second": throughput.frames_per_second(),
        "demonstration_seconds": demo_seconds,
    });
    let log_text = serde_json::to_string_pretty(&log).unwrap_or_default();
    vlamotor::fsio::write_atomic(&log_path, format!("{log_text}\n").as_bytes())?;
    if let Some(dir) = args.dataset.as_deref() {
        // The training split only: selection compares a case with what the policy learned.
        let (_, train_ids) = vlamotor::campaign::learned::split_episodes(episodes.len(), &options);
        let mut ids = train_ids;
        ids.sort_unstable();
        let frames: Vec<&Frame> = ids.iter().flat_map(|&i| episodes[i].iter()).collect();
        let values = latents(&model, &frames)?;
        let actions: Vec<f32> = frames.iter().flat_map(|f| f.action).collect();
        write_latent_dataset(dir, &version, model.config().latent, &values, &actions)?;
    }
    let worse = report.worse_than_baseline();
    match args.format {
        Format::Json => print_json(&json!({
            "model": "vision",
            "sources": sources,
            "demonstrations": report.train_episodes + report.validation_episodes,
            "samples": report.train_samples + report.validation_samples,
            "train_episodes": report.train_episodes,
            "validation_episodes": report.validation_episodes,
            "epochs": options.epochs,
            "final_loss": report.epochs.last().map(|e| e.train),
            "final_validation": report.final_validation(),
            "baseline_validation": report.baseline_validation,
            "worse_than_baseline": worse,
            "frames_per_second": throughput.frames_per_second(),
            "version": version,
            "weights": args.output.display().to_string(),
        }))?,
        Format::Human => {
            outln!(
                "trained {POLICY_NAME} on {} frames of {} episodes ({} more held out), {} epochs: \
                 final loss {:.4}, {:.0} frames/s",
                report.train_samples,
                report.train_episodes,
                report.validation_episodes,
                options.epochs,
                report.epochs.last().map_or(f32::NAN, |e| e.train),
                throughput.frames_per_second()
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
                "weights {version} in {} (configuration in {}, losses in {})",
                args.output.display(),
                config_path.display(),
                log_path.display()
            );
        }
    }
    Ok(if worse {
        Outcome::Findings
    } else {
        Outcome::Ok
    })
}
