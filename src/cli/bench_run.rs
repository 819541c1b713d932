//! `vlamotor bench run`: wall time of a whole run — check, ground and simulate a program —
//! and how much faster than real time its physics is.
//!
//! The default workload is `benches/programs/pick_and_place.repair` (ten steps) in
//! `examples/put_on/coke_can_on_plate.scene.json`, both embedded, so the figure in the
//! README can be reproduced from an installed binary; `benches/run.rs` times the same run
//! with criterion.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Args;
use miette::{Result, miette};
use serde::Serialize;

use vlamotor::check::input::{MAX_PROGRAM_BYTES, detect_form};
use vlamotor::check::{CheckOptions, check_text};
use vlamotor::diag::render::{Source, render_human};
use vlamotor::exec::run::{RunOptions, RunReport, RunTimings, run_program_timed};
use vlamotor::fsio::read_text;
use vlamotor::scene::Scene;

use super::Format;
use super::common::{SkillsArgs, human_options};
use super::output::{Outcome, err, outln, print_json};
use super::paths::Paths;

/// The embedded default program.
const DEFAULT_PROGRAM: &str = include_str!("../../benches/programs/pick_and_place.repair");
/// Its name in reports (the path in the repository).
const DEFAULT_PROGRAM_NAME: &str = "benches/programs/pick_and_place.repair";
/// The embedded default scene.
const DEFAULT_SCENE: &str = include_str!("../../examples/put_on/coke_can_on_plate.scene.json");
/// Its name in reports.
const DEFAULT_SCENE_NAME: &str = "examples/put_on/coke_can_on_plate.scene.json";

/// Most timed runs one invocation may ask for (each takes tens of milliseconds in a release
/// build, so this is several minutes).
const MAX_REPETITIONS: u32 = 10_000;

/// `--repetitions`: one message for every bad value, a huge one included (clap's ranged
/// parser says only "number too large to fit in target type" for those).
fn parse_repetitions(text: &str) -> std::result::Result<u32, String> {
    match text.trim().parse::<u64>() {
        Ok(n) if n >= 1 && n <= u64::from(MAX_REPETITIONS) => {
            u32::try_from(n).map_err(|e| e.to_string())
        }
        _ => Err(format!(
            "must be a whole number from 1 to {MAX_REPETITIONS}"
        )),
    }
}

/// Arguments of `vlamotor bench run`.
#[derive(Debug, Args)]
pub struct BenchRunArgs {
    /// The program (default: the embedded 10-step pick-and-place).
    #[arg(value_name = "PROGRAM")]
    pub program: Option<PathBuf>,
    /// The scene (default: the embedded put-on example).
    #[arg(long, value_name = "SCENE")]
    pub scene: Option<PathBuf>,
    /// Timed runs (after one untimed warm-up run), 1 to 10000.
    // Bounded here because the per-run lists are allocated up front: an unbounded count
    // overflowed the allocation instead of being a usage error.
    #[arg(long, default_value_t = 20, value_parser = parse_repetitions)]
    pub repetitions: u32,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
    #[command(flatten)]
    pub skills: SkillsArgs,
}

/// Median, 90th percentile and extremes of a sample, milliseconds.
#[derive(Debug, Clone, Copy, Serialize)]
struct Spread {
    median: f64,
    p90: f64,
    min: f64,
    max: f64,
}

impl Spread {
    fn of(mut ms: Vec<f64>) -> Spread {
        ms.sort_by(f64::total_cmp);
        let at = |q: f64| {
            // Nearest rank: the smallest value with at least q of the sample at or below it.
            let rank = (q * ms.len() as f64).ceil() as usize;
            ms.get(rank.saturating_sub(1)).copied().unwrap_or(f64::NAN)
        };
        Spread {
            median: at(0.5),
            p90: at(0.9),
            min: ms.first().copied().unwrap_or(f64::NAN),
            max: ms.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// Per-phase medians, milliseconds.
#[derive(Debug, Serialize)]
struct Phases {
    check: f64,
    build_world: f64,
    settle: f64,
    ground: f64,
    physics: f64,
}

/// How the run was kept to one core, and the evidence.
#[derive(Debug, Serialize)]
struct Threading {
    /// OS threads in the process after the runs (Linux `/proc/self/status`); a thread pool
    /// started by anything on the run's path would still be alive and counted here.
    threads_after: Option<u32>,
    /// CPUs the process may run on (`Cpus_allowed_list`); pin with `taskset -c N`.
    cpus_allowed: Option<String>,
    /// One sentence for people.
    note: String,
}

#[derive(Debug, Serialize)]
struct BenchRunReport {
    program: String,
    scene: String,
    program_steps: usize,
    success: bool,
    repetitions: u32,
    /// Check + build the world + settle + ground + simulate, per run.
    wall_ms: Spread,
    phases_median_ms: Phases,
    simulated_s: f64,
    physics_steps: u64,
    physics_us_per_step: f64,
    /// Simulated seconds per wall second of physics (settling and executing), from the
    /// median physics time; `real_time_factor_p90` from the 90th-percentile one.
    real_time_factor: f64,
    real_time_factor_p90: f64,
    /// Every timed run simulated the same steps and ended with the same report.
    deterministic: bool,
    threading: Threading,
    load_average: Option<[f64; 3]>,
}

/// One run: check, then ground and simulate; the check's wall time and the run's.
fn once(
    text: &str,
    name: &str,
    scene: &Scene,
    registry: &vlamotor::skills::Registry,
) -> Result<(Duration, RunReport, RunTimings)> {
    let started = Instant::now();
    let options = CheckOptions {
        scene: Some(scene),
        ..CheckOptions::default()
    };
    let report = check_text(text, detect_form(name, text), registry, &options);
    let check = started.elapsed();
    let Some(program) = report.program else {
        err!(
            "{}",
            render_human(
                &report.diagnostics,
                Some(Source { name, text }),
                human_options()
            )
        );
        return Err(miette!("{name} does not check, so it cannot be run"));
    };
    let (run, timings) = run_program_timed(&program, scene, registry, &RunOptions::default())?;
    Ok((check, run, timings))
}

/// Run `vlamotor bench run`.
pub fn run(args: BenchRunArgs) -> Result<Outcome> {
    Paths::new()
        .read("--program", args.program.as_deref())
        .read("--scene", args.scene.as_deref())
        .read_dirs("--skills", &args.skills.dirs)
        .check()?;
    let (registry, _) = args.skills.load()?;
    let (text, program_name) = match &args.program {
        Some(p) => (read_text(p, MAX_PROGRAM_BYTES)?, p.display().to_string()),
        None => (
            DEFAULT_PROGRAM.to_string(),
            DEFAULT_PROGRAM_NAME.to_string(),
        ),
    };
    let (scene, scene_name) = match &args.scene {
        Some(p) => (Scene::from_path(p)?, p.display().to_string()),
        None => (
            // The same validation as a scene file, so an edited example cannot slip past it.
            Scene::from_json_str(DEFAULT_SCENE, DEFAULT_SCENE_NAME)?,
            DEFAULT_SCENE_NAME.to_string(),
        ),
    };
    // Warm-up: the first run pays for page faults and cold caches, not for vlamotor.
    let (_, first, _) = once(&text, &program_name, &scene, &registry)?;
    let repetitions = args.repetitions as usize;
    let mut wall = Vec::with_capacity(repetitions);
    let mut phases: [Vec<f64>; 5] = Default::default();
    let mut physics_wall = Vec::with_capacity(repetitions);
    let mut deterministic = true;
    let mut last = None;
    for _ in 0..args.repetitions {
        let started = Instant::now();
        let (check, run, timings) = once(&text, &program_name, &scene, &registry)?;
        wall.push(ms(started.elapsed()));
        for (list, d) in phases.iter_mut().zip([
            check,
            timings.build,
            timings.settle,
            timings.ground,
            timings.physics,
        ]) {
            list.push(ms(d));
        }
        physics_wall.push(timings.physics_wall().as_secs_f64());
        deterministic &= run == first;
        last = Some((run, timings));
    }
    let Some((run, timings)) = last else {
        return Err(miette!("--repetitions must be at least 1"));
    };
    let [check, build, settle, ground, physics] = phases.map(|p| Spread::of(p).median);
    let physics_spread = Spread::of(physics_wall);
    let threads_after = proc_status("Threads").and_then(|t| t.parse().ok());
    let cpus_allowed = proc_status("Cpus_allowed_list");
    let note = match threads_after {
        Some(1) => "single-threaded: rapier is built without its parallel feature and nothing \
                    on this path starts threads (faer and rayon serve `select` only); the \
                    process had 1 thread after the runs"
            .to_string(),
        Some(n) => format!("the process had {n} threads after the runs"),
        None => "thread count unavailable on this OS".to_string(),
    };
    let report = BenchRunReport {
        program: program_name,
        scene: scene_name,
        program_steps: run.steps.len(),
        success: run.success,
        repetitions: args.repetitions,
        wall_ms: Spread::of(wall),
        phases_median_ms: Phases {
            check,
            build_world: build,
            settle,
            ground,
            physics,
        },
        simulated_s: round(timings.simulated_s, 1e4),
        physics_steps: timings.steps,
        physics_us_per_step: round(
            physics_spread.median * 1e6 / timings.steps.max(1) as f64,
            1e3,
        ),
        real_time_factor: round(timings.simulated_s / physics_spread.median, 10.0),
        real_time_factor_p90: round(timings.simulated_s / physics_spread.p90, 10.0),
        deterministic,
        threading: Threading {
            threads_after,
            cpus_allowed,
            note,
        },
        load_average: super::bench_select::load_average(),
    };
    match args.format {
        Format::Json => print_json(&report)?,
        Format::Human => print_human(&report, run.feedback.as_ref()),
    }
    Ok(if report.success && report.deterministic {
        Outcome::Ok
    } else {
        Outcome::Findings
    })
}

fn print_human(r: &BenchRunReport, feedback: Option<&vlamotor::exec::run::Feedback>) {
    outln!(
        "run {} in {} ({} steps, {}): {} timed runs after one warm-up",
        r.program,
        r.scene,
        r.program_steps,
        if r.success { "success" } else { "failed" },
        r.repetitions
    );
    outln!(
        "  wall per run     median {:.1} ms, p90 {:.1} ms, min {:.1} ms, max {:.1} ms",
        r.wall_ms.median,
        r.wall_ms.p90,
        r.wall_ms.min,
        r.wall_ms.max
    );
    let p = &r.phases_median_ms;
    outln!(
        "  phases (median)  check {:.2} ms, world {:.2} ms, settle {:.1} ms, ground {:.1} ms, physics {:.1} ms",
        p.check,
        p.build_world,
        p.settle,
        p.ground,
        p.physics
    );
    outln!(
        "  simulated        {:.2} s in {} physics steps at 240 Hz ({:.1} µs per step)",
        r.simulated_s,
        r.physics_steps,
        r.physics_us_per_step
    );
    outln!(
        "  real-time factor {:.0}× (simulated time / physics wall time; {:.0}× at p90)",
        r.real_time_factor,
        r.real_time_factor_p90
    );
    if !r.deterministic {
        outln!("  the timed runs did not all end with the same report");
    }
    if let Some(f) = feedback {
        outln!(
            "  {} at step {}: {}",
            f.error_signal.kind.as_str(),
            f.error_signal.step,
            f.error_signal.message
        );
    }
    outln!("  {}", r.threading.note);
    if let Some(cpus) = &r.threading.cpus_allowed {
        outln!("  CPUs allowed: {cpus} (pin to one with `taskset -c N`)");
    }
    if let Some([one, five, fifteen]) = r.load_average {
        outln!("  load average {one:.2} {five:.2} {fifteen:.2}");
    }
}

fn ms(d: Duration) -> f64 {
    round(d.as_secs_f64() * 1e3, 1e3)
}

fn round(v: f64, scale: f64) -> f64 {
    (v * scale).round() / scale
}

/// A field of `/proc/self/status` (Linux), trimmed.
fn proc_status(field: &str) -> Option<String> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    text.lines().find_map(|line| {
        let (key, value) = line.split_once(':')?;
        (key == field).then(|| value.trim().to_string())
    })
}
