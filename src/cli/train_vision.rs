//! `vlamotor train-policy --model vision`: the image-conditioned policy, trained on the
//! scripted expert's episodes on a pool, each control step filmed by the scene camera at
//! the network's image size as the episode runs.

use miette::{Result, miette};
use serde_json::json;

use vlamotor::campaign::learned::{training_log_file, write_latent_dataset};
use vlamotor::campaign::pool::Pool;
use vlamotor::campaign::vision::train::{
    Frame, VisionOptions, demonstrations, latents, localisation, train,
};
use vlamotor::campaign::vision::{Augmentation, POLICY_NAME};
use vlamotor::campaign::vision::{VisionConfig, config_file, write_model};

use super::Format;
use super::output::{Outcome, outln, print_json};
use super::progress::Progress;
use super::train::{TrainArgs, print_epoch, report_summary};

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
    let config = match args.vision_config.as_deref() {
        Some(path) => {
            let text = vlamotor::fsio::read_text(path, 1 << 20)?;
            let config: VisionConfig = serde_json::from_str(&text).map_err(|e| {
                miette!(
                    help = "write it as the NAME.json beside trained weights is written",
                    "{}: not a vision configuration: {e}",
                    path.display()
                )
            })?;
            config
                .validate()
                .map_err(|e| miette!("{}: {e}", path.display()))?;
            config
        }
        None => VisionConfig::standard(),
    };
    let vision = VisionOptions {
        config,
        augmentation: args.augment.then_some(Augmentation {
            max_shift: 2,
            jitter: 0.1,
        }),
    };
    let pool = Pool::open(pool_dir)?;
    let started = std::time::Instant::now();
    let scenes = pool
        .index
        .cases
        .iter()
        .map(|case| pool.scene(case).map(|s| s.scene))
        .collect::<Result<Vec<_>, _>>()?;
    let mut progress = Progress::new(scenes.len() as u64, "demonstrations")?;
    let noise = (args.demo_noise > 0.0).then_some(f64::from(args.demo_noise));
    let ids: Vec<&str> = pool.index.cases.iter().map(|c| c.id.as_str()).collect();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let episodes: Vec<Vec<Frame>> = demonstrations(
        &scenes,
        &vision.config,
        noise,
        args.seed,
        threads,
        &mut |i| progress.step(ids[i], false),
    )
    .map_err(|(i, e)| miette!("case {}: {e}", ids[i]))?
    .into_iter()
    .flatten()
    .collect();
    progress.finish();
    let demo_seconds = started.elapsed().as_secs_f64();
    let sources = [
        json!({"path": pool_dir.display().to_string(), "kind": "pool",
                          "cases": pool.index.cases.len(), "episodes": episodes.len()}),
    ];
    let options = args.options();
    let human = args.format == Format::Human;
    let (model, report, throughput) = train(&episodes, &options, &vision, &mut |e| {
        if human {
            print_epoch(e);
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
    let (held, _) = vlamotor::campaign::learned::split_episodes(episodes.len(), &options);
    let held_episodes: Vec<&[Frame]> = held.iter().map(|&i| episodes[i].as_slice()).collect();
    let found = localisation(&model, &held_episodes)?;
    let log = json!({
        "validation_localisation_error_m": found.map(|l| l.object_m),
        "validation_localisation": found,
        "demo_noise": args.demo_noise,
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
        let frames: Vec<&Frame> = ids
            .iter()
            .flat_map(|&i| episodes[i].iter().step_by(args.dataset_stride as usize))
            .collect();
        let values = latents(&model, &frames)?;
        let actions: Vec<f32> = frames.iter().flat_map(|f| f.action).collect();
        write_latent_dataset(dir, &version, model.config().latent, &values, &actions)?;
    }
    let worse = report.worse_than_baseline();
    match args.format {
        Format::Json => {
            let mut summary = report_summary(&sources, &report, &options, &args.output);
            summary.insert("model".into(), json!("vision"));
            summary.insert(
                "validation_localisation_error_m".into(),
                json!(found.map(|l| l.object_m)),
            );
            summary.insert("validation_localisation".into(), json!(found));
            summary.insert(
                "frames_per_second".into(),
                json!(throughput.frames_per_second()),
            );
            summary.insert("version".into(), json!(version));
            print_json(&summary)?
        }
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
            if let Some(l) = found {
                outln!(
                    "held-out episodes: the object is placed {:.1} cm from where it is, on average \
                     ({:.1} cm on first frames)",
                    100.0 * l.object_m,
                    100.0 * l.object_first_frame_m
                );
                if let (Some(object), Some(first)) =
                    (l.keypoint_object_px, l.keypoint_object_first_frame_px)
                {
                    let hand = l
                        .keypoint_hand_px
                        .map_or(String::new(), |h| format!(", the hand's {h:.1} px from it"));
                    outln!(
                        "held-out episodes: the object's keypoint lands {object:.1} px from it \
                         ({first:.1} px on first frames){hand}"
                    );
                }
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
