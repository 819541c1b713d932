//! `vlamotor train-policy`: train the built-in learned policy by behaviour cloning on the
//! scripted expert's successful episodes on a pool.

use std::path::PathBuf;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use miette::{IntoDiagnostic, Result, miette};
use serde_json::json;

use vlamotor::campaign::episode::EpisodeOptions;
use vlamotor::campaign::learned::{TrainOptions, demonstrate, train, write_dataset};
use vlamotor::fsio;
use vlamotor::scene::Scene;

use super::Format;
use super::generate::{INDEX_FILE, read_index};
use super::output::{Outcome, outln, print_json};

/// Arguments of `vlamotor train-policy`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The pool of training scenes (from `vlamotor generate`, usually `--profile narrow`).
    #[arg(value_name = "POOL")]
    pub pool: PathBuf,
    /// Where to write the weights (JSON).
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    /// Passes over the demonstrations.
    #[arg(long, default_value_t = 40, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub epochs: u32,
    /// Also write the training set as test selection reads it: DIR/latents.npy and
    /// DIR/actions.npy (for `vlamotor select RUNS --train DIR`).
    #[arg(long, value_name = "DIR")]
    pub dataset: Option<PathBuf>,
    /// Seed of the initialisation and the shuffling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// What to print on stdout.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// Run `vlamotor train-policy`.
pub fn run(args: TrainArgs) -> Result<Outcome> {
    let index_path = args.pool.join(INDEX_FILE);
    let index = read_index(&index_path)?.ok_or_else(|| {
        miette!(
            help = "make one with `vlamotor generate --task all --count N --seed S --profile narrow -o POOL`",
            "{} is not a pool: it has no {INDEX_FILE}",
            args.pool.display()
        )
    })?;
    let bar = ProgressBar::new(index.cases.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} demonstrations, {elapsed} (eta {eta})")
            .into_diagnostic()?,
    );
    let mut data = Vec::new();
    let mut used = 0;
    for case in &index.cases {
        let path = args.pool.join(&case.file);
        if std::path::Path::new(&case.file).file_name() != Some(case.file.as_ref()) {
            return Err(miette!(
                "{}: `{}` is not a plain file name",
                index_path.display(),
                case.file
            ));
        }
        let scene = Scene::from_path(&path)?;
        if let Some(pairs) = demonstrate(&scene, &EpisodeOptions::default())
            .map_err(|e| miette!("case {}: {e}", case.id))?
        {
            used += 1;
            data.extend(pairs);
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let options = TrainOptions {
        epochs: args.epochs as usize,
        seed: args.seed,
        ..TrainOptions::default()
    };
    let (weights, loss) = train(&data, &options).ok_or_else(|| {
        miette!(
            help = "use a larger pool, or the narrow profile",
            "the expert solved none of the {} cases: nothing to learn from",
            index.cases.len()
        )
    })?;
    let text = serde_json::to_string(&weights).into_diagnostic()?;
    fsio::write_atomic(&args.output, format!("{text}\n").as_bytes())?;
    if let Some(dir) = &args.dataset {
        write_dataset(dir, &weights, &data)?;
    }
    let summary = json!({
        "cases": index.cases.len(),
        "demonstrations": used,
        "samples": data.len(),
        "epochs": options.epochs,
        "final_loss": loss,
        "version": weights.fingerprint(),
        "weights": args.output.display().to_string(),
    });
    match args.format {
        Format::Json => print_json(&summary)?,
        Format::Human => outln!(
            "trained on {} samples from {} of {} expert episodes ({} epochs, final loss {:.4}); weights {} in {}",
            data.len(),
            used,
            index.cases.len(),
            options.epochs,
            loss,
            weights.fingerprint(),
            args.output.display()
        ),
    }
    Ok(Outcome::Ok)
}
