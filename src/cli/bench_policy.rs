//! `vlamotor bench client` and `vlamotor bench episodes`: what testing a policy costs.
//!
//! - `bench client`: the per-step overhead of a policy client on one scene — rendering the
//!   cameras, then encoding, the round trip to the server and decoding ([`Policy::act`]),
//!   every step a request (openpi's `--replan-steps` is forced to 1). The physics does not
//!   step: only the client's share of a control step is timed.
//! - `bench episodes`: episodes per second over a pool for each `--jobs` value, each into a
//!   fresh temporary runs folder (removed afterwards).

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use miette::{IntoDiagnostic, Result, miette};
use serde::Serialize;

use vlamotor::campaign::camera::Cameras;
use vlamotor::campaign::episode::{EpisodeOptions, Observation, proprio};
use vlamotor::campaign::generate::{Profile, generate_case};
use vlamotor::campaign::pool::{Pool, PoolRunOptions, run_pool};
use vlamotor::robot::Robot;
use vlamotor::sim::{World, WorldOptions};
use vlamotor::task::TaskKind;

use super::Format;
use super::output::{Outcome, outln, print_json};
use super::test::PolicyArgs;

/// Arguments of `bench client`.
#[derive(Debug, Args)]
pub struct BenchClientArgs {
    /// The policy and client options, as for `vlamotor test`.
    #[command(flatten)]
    pub policy: PolicyArgs,
    /// Control steps timed (after 5 untimed ones that open connections and warm caches).
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub steps: u32,
    /// Seed of the generated put-on scene the camera looks at.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// Milliseconds: median, 95th percentile and mean.
#[derive(Debug, Clone, Serialize)]
pub struct Millis {
    /// Median.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Mean.
    pub mean: f64,
}

fn millis(mut samples: Vec<f64>) -> Millis {
    samples.sort_by(f64::total_cmp);
    let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
    Millis {
        median: at(0.5),
        p95: at(0.95),
        mean: samples.iter().sum::<f64>() / samples.len() as f64,
    }
}

/// What `bench client` measured.
#[derive(Debug, Serialize)]
pub struct ClientReport {
    /// The policy.
    pub policy: String,
    /// Image size.
    pub image: [u32; 2],
    /// Whether the wrist camera was rendered too.
    pub wrist: bool,
    /// Steps timed.
    pub steps: u32,
    /// Rendering the cameras.
    pub render_ms: Millis,
    /// Encoding, round trip and decoding.
    pub exchange_ms: Millis,
    /// Both.
    pub step_ms: Millis,
}

/// Run `bench client`.
pub fn run_client(args: BenchClientArgs) -> Result<Outcome> {
    let mut policy_args = args.policy.clone();
    policy_args.replan_steps = 1;
    let mut policy = policy_args
        .build(1)?
        .pop()
        .ok_or_else(|| miette!("no policy"))?;
    let request = policy.cameras().ok_or_else(|| {
        miette!(
            "`{}` looks at no camera: there is no client overhead to time",
            policy.name()
        )
    })?;
    let case = generate_case(TaskKind::PutOn, 0, args.seed, Profile::Wide)?;
    let scene = &case.scene;
    let task = scene
        .task
        .clone()
        .ok_or_else(|| miette!("the case has no task"))?;
    let robot = Robot::panda();
    let mut world = World::new(scene, &robot, WorldOptions::default())?;
    world.settle(1.0);
    let cameras = Cameras::new(scene, &robot, &request)?;
    policy.reset(scene, &task);
    let (mut render, mut exchange, mut step) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..args.steps + 5 {
        let t0 = Instant::now();
        let images = cameras.capture(&world)?;
        let t1 = Instant::now();
        let observation = Observation {
            step: i as usize,
            instruction: &task.instruction,
            state: proprio(&world),
            scene,
            world: &world,
            images: Some(&images),
        };
        policy
            .act(&observation)
            .map_err(|e| miette!("step {i}: {e}"))?;
        let t2 = Instant::now();
        if i >= 5 {
            render.push((t1 - t0).as_secs_f64() * 1e3);
            exchange.push((t2 - t1).as_secs_f64() * 1e3);
            step.push((t2 - t0).as_secs_f64() * 1e3);
        }
    }
    let report = ClientReport {
        policy: args.policy.policy.to_string(),
        image: [request.width, request.height],
        wrist: request.wrist,
        steps: args.steps,
        render_ms: millis(render),
        exchange_ms: millis(exchange),
        step_ms: millis(step),
    };
    match args.format {
        Format::Json => print_json(&report)?,
        Format::Human => {
            outln!(
                "{}: {} steps, {}×{} scene camera{}",
                report.policy,
                report.steps,
                report.image[0],
                report.image[1],
                if report.wrist { " + wrist camera" } else { "" }
            );
            for (what, m) in [
                ("render", &report.render_ms),
                ("encode + round trip + decode", &report.exchange_ms),
                ("per step", &report.step_ms),
            ] {
                outln!(
                    "  {what:<30} median {:>7.2} ms  p95 {:>7.2} ms  mean {:>7.2} ms",
                    m.median,
                    m.p95,
                    m.mean
                );
            }
        }
    }
    Ok(Outcome::Ok)
}

/// Arguments of `bench episodes`.
#[derive(Debug, Args)]
pub struct BenchEpisodesArgs {
    /// The pool (from `vlamotor generate`).
    #[arg(value_name = "POOL")]
    pub pool: PathBuf,
    /// The policy and client options, as for `vlamotor test`.
    #[command(flatten)]
    pub policy: PolicyArgs,
    /// Worker counts to time, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2", value_parser = clap::value_parser!(u32).range(1..=64))]
    pub jobs: Vec<u32>,
    /// Control steps per episode (default: each task's).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub horizon: Option<u32>,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// One `--jobs` value's timing.
#[derive(Debug, Serialize)]
pub struct EpisodesTiming {
    /// Workers.
    pub jobs: u32,
    /// Episodes run.
    pub episodes: usize,
    /// Wall time, seconds.
    pub seconds: f64,
    /// Episodes per second.
    pub episodes_per_second: f64,
}

/// Run `bench episodes`.
pub fn run_episodes(args: BenchEpisodesArgs) -> Result<Outcome> {
    let pool = Pool::open(&args.pool)?;
    let options = PoolRunOptions {
        episode: EpisodeOptions {
            horizon: args.horizon.map(|h| h as usize),
            ..EpisodeOptions::default()
        },
        ..PoolRunOptions::default()
    };
    let mut timings = Vec::new();
    for &jobs in &args.jobs {
        let mut policies = args.policy.build(jobs as usize)?;
        let runs = std::env::temp_dir().join(format!(
            "vlamotor-bench-episodes-{}-{jobs}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&runs);
        let start = Instant::now();
        let run = run_pool(&pool, &mut policies, &runs, &options, &mut |_| {});
        let seconds = start.elapsed().as_secs_f64();
        std::fs::remove_dir_all(&runs).into_diagnostic()?;
        let run = run?;
        let episodes = run.records.len();
        timings.push(EpisodesTiming {
            jobs,
            episodes,
            seconds,
            episodes_per_second: episodes as f64 / seconds,
        });
    }
    match args.format {
        Format::Json => print_json(&timings)?,
        Format::Human => {
            outln!("{} on {}", args.policy.policy, args.pool.display());
            for t in &timings {
                outln!(
                    "  --jobs {:<3} {:>5} episodes in {:>7.1} s: {:>6.2} episodes/s",
                    t.jobs,
                    t.episodes,
                    t.seconds,
                    t.episodes_per_second
                );
            }
        }
    }
    Ok(Outcome::Ok)
}
