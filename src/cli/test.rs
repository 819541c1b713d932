//! `vlamotor test`: run a policy on every case of a generated pool, one run record per case.
//!
//! Records are `RUNS/<id>.run.json`, each written atomically as soon as its episode ends, so
//! an interrupted campaign resumes by running the same command again (a case whose record
//! is there, from the same policy and scene, is not run again), and `--shard K/N` (or
//! `auto`, inside a Slurm array or a Kubernetes Indexed Job) splits a pool over machines
//! whose record folders merge by copying. Cases a policy server could not serve are
//! `RUNS/<id>.error.json` and are tried again by the next run.

use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, ValueEnum};
use miette::{Result, miette};

use vlamotor::campaign::client::{
    ActionConvention, ActionFrame, ActionSpace, ClientOptions, ObsKeys, RotationForm,
};
use vlamotor::campaign::episode::{EpisodeOptions, Policy};
use vlamotor::campaign::policies::PolicySpec;
use vlamotor::campaign::pool::{
    CaseDone, Pool, PoolRunOptions, PoolSummary, Shard, ShardArg, parse_shard_arg, run_pool,
    shard_from_env, summarize,
};

use super::Format;
use super::output::{Outcome, errln, mixed_builds, outln, print_json};
use super::paths::Paths;
use super::progress::Progress;

/// Arguments of `vlamotor test`.
#[derive(Debug, Args)]
pub struct TestArgs {
    /// The pool directory written by `vlamotor generate` (it holds `index.json`).
    #[arg(value_name = "POOL")]
    pub pool: PathBuf,
    /// The policy under test and how to talk to it.
    #[command(flatten)]
    pub policy: PolicyArgs,
    /// Where the run records go (created if missing).
    #[arg(short, long, value_name = "RUNS")]
    pub output: PathBuf,
    /// Run only the cases of shard K of N (cases i with i mod N = K − 1), e.g. `3/8`; `auto`
    /// reads the shard from a Slurm job array (`SLURM_ARRAY_TASK_ID`,
    /// `SLURM_ARRAY_TASK_COUNT`) or a Kubernetes Indexed Job (`JOB_COMPLETION_INDEX`, with
    /// `--shard-count`).
    #[arg(long, value_name = "K/N|auto", value_parser = parse_shard_arg, default_value = "1/1")]
    pub shard: ShardArg,
    /// The number of shards, for `--shard auto` in a Kubernetes Indexed Job (its
    /// `completions`).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub shard_count: Option<u32>,
    /// Episodes run in parallel in this process (one policy, or one server connection, per
    /// worker). The records are the same for any number.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub jobs: u32,
    /// Stop after this many cases in a row could not be run (the policy server is gone);
    /// 0 never stops.
    #[arg(long, value_name = "N", default_value_t = 5)]
    pub max_errors: u32,
    /// Control steps per episode (default: 80 to pick up, 120 for the other tasks).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub horizon: Option<u32>,
    /// Run into a folder that holds another pool's or another policy's records.
    #[arg(long)]
    pub force: bool,
    /// What to print on stdout: a summary, or the summary as JSON.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// The policy flags `test` and `demos` share.
#[derive(Debug, Clone, Args)]
pub struct PolicyArgs {
    /// The policy: `expert` (scripted, privileged: an oracle of which cases can be solved),
    /// `learned` (the built-in policy: it perceives the objects' poses; with latents),
    /// `learned-vision` (the built-in policy that looks at the scene camera, with latents),
    /// `openpi://HOST:PORT` (an openpi
    /// websocket server: π0, π0.5…) or `openvla+http://HOST:PORT/act` (OpenVLA's REST
    /// server; `https` too).
    #[arg(long, value_name = "POLICY", default_value = "learned", value_parser = PolicySpec::parse)]
    pub policy: PolicySpec,
    /// Weights of the learned policy (from `vlamotor train-policy`; default: the embedded ones;
    /// `learned-vision` takes the `.safetensors` file, its `.json` configuration beside it).
    #[arg(long, value_name = "FILE")]
    pub weights: Option<PathBuf>,
    /// Server policies: seconds to wait for each answer (connecting included).
    #[arg(long, value_name = "SECONDS", default_value_t = 30.0, value_parser = parse_seconds)]
    pub timeout: f64,
    /// Server policies: retries of a request that failed in a way that may pass (refused or
    /// dropped connection, timeout, HTTP 429/5xx), with backoff.
    #[arg(long, value_name = "N", default_value_t = 3, value_parser = clap::value_parser!(u32).range(0..=20))]
    pub retries: u32,
    /// Server policies: camera image size, `SIDE` or `WIDTHxHEIGHT`.
    #[arg(long, value_name = "SIZE", default_value = "224", value_parser = parse_image_size)]
    pub image_size: (u32, u32),
    /// openpi: observation keys, `libero`, `droid` or a JSON file mapping image,
    /// wrist_image, state, state_layout, joint_position, gripper_position and prompt to keys.
    #[arg(long, value_name = "KEYS", default_value = "libero", value_parser = ObsKeys::from_arg)]
    pub obs_keys: ObsKeys,
    /// openpi: actions of each returned chunk executed before asking again.
    #[arg(long, value_name = "N", default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub replan_steps: u32,
    /// Server policies: the gripper value that means open (1: Bridge/OpenVLA, 0 closed;
    /// 0: 1 closed; -1: LIBERO, +1 closed).
    #[arg(long, value_name = "V", default_value = "1", allow_hyphen_values = true, value_parser = parse_gripper_open)]
    pub gripper_open: i8,
    /// Server policies: the frame of delta actions.
    #[arg(long, value_enum, default_value_t = FrameArg::Base)]
    pub action_frame: FrameArg,
    /// Server policies: how delta actions write the turn, roll/pitch/yaw (Bridge, OpenVLA)
    /// or a rotation vector (robosuite, LIBERO).
    #[arg(long, value_enum, default_value_t = RotationArg::Rpy)]
    pub action_rotation: RotationArg,
    /// Server policies: what an action is, 7-D TCP deltas + gripper, or 7 absolute joint
    /// positions + gripper.
    #[arg(long, value_enum, default_value_t = SpaceArg::DeltaTcp)]
    pub action_space: SpaceArg,
    /// Server policies: factors on the translation and rotation of delta actions,
    /// `T,R` (LIBERO's controller: 0.05,0.5).
    #[arg(long, value_name = "T,R", default_value = "1,1", value_parser = parse_scale)]
    pub action_scale: [f64; 2],
    /// OpenVLA: the dataset whose statistics un-normalise actions (e.g. `bridge_orig`).
    #[arg(long, value_name = "KEY")]
    pub unnorm_key: Option<String>,
}

/// `--action-frame` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FrameArg {
    /// The robot base.
    Base,
    /// The TCP's own axes.
    Tcp,
}

/// `--action-rotation` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RotationArg {
    /// Roll, pitch, yaw.
    Rpy,
    /// Axis times angle.
    AxisAngle,
}

/// `--action-space` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SpaceArg {
    /// TCP translation, roll/pitch/yaw deltas, gripper.
    DeltaTcp,
    /// Absolute joint positions, gripper.
    JointPositions,
}

impl PolicyArgs {
    /// The client options these flags give.
    pub fn client_options(&self) -> ClientOptions {
        ClientOptions {
            timeout: Duration::from_secs_f64(self.timeout),
            retries: self.retries,
            image_width: self.image_size.0,
            image_height: self.image_size.1,
            keys: self.obs_keys.clone(),
            replan_steps: self.replan_steps as usize,
            convention: ActionConvention {
                space: match self.action_space {
                    SpaceArg::DeltaTcp => ActionSpace::DeltaTcp,
                    SpaceArg::JointPositions => ActionSpace::JointPositions,
                },
                frame: match self.action_frame {
                    FrameArg::Base => ActionFrame::Base,
                    FrameArg::Tcp => ActionFrame::Tcp,
                },
                rotation: match self.action_rotation {
                    RotationArg::Rpy => RotationForm::Rpy,
                    RotationArg::AxisAngle => RotationForm::AxisAngle,
                },
                gripper_open: self.gripper_open,
                scale: self.action_scale,
            },
            unnorm_key: self.unnorm_key.clone(),
        }
    }

    /// `workers` copies of the policy (one connection each for a server).
    pub fn build(&self, workers: usize) -> Result<Vec<Box<dyn Policy + Send>>> {
        let client = self.client_options();
        (0..workers.max(1))
            .map(|_| Ok(self.policy.build(self.weights.as_deref(), &client)?))
            .collect()
    }
}

fn parse_seconds(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(s) if s.is_finite() && s > 0.0 && s <= 86_400.0 => Ok(s),
        _ => Err(format!("`{text}` is not a number of seconds in (0, 86400]")),
    }
}

/// `SIDE` or `WIDTHxHEIGHT`, each side 1 to 1024.
pub fn parse_image_size(text: &str) -> Result<(u32, u32), String> {
    let bad = || format!("`{text}` is not an image size: write 224 or 320x240 (sides 1 to 1024)");
    let side = |t: &str| match t.trim().parse::<u32>() {
        Ok(n) if (1..=1024).contains(&n) => Ok(n),
        _ => Err(bad()),
    };
    match text.split_once(['x', 'X']) {
        Some((w, h)) => Ok((side(w)?, side(h)?)),
        None => side(text).map(|s| (s, s)),
    }
}

fn parse_gripper_open(text: &str) -> Result<i8, String> {
    match text.trim() {
        "1" => Ok(1),
        "0" => Ok(0),
        "-1" => Ok(-1),
        _ => Err(format!("`{text}` is not 1, 0 or -1")),
    }
}

fn parse_scale(text: &str) -> Result<[f64; 2], String> {
    let bad = || format!("`{text}` is not T,R: two positive numbers, e.g. 0.05,0.5");
    let (t, r) = text.split_once(',').ok_or_else(bad)?;
    let value = |v: &str| match v.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(bad()),
    };
    Ok([value(t)?, value(r)?])
}

/// The shard `--shard` and `--shard-count` name.
pub fn resolve_shard(shard: ShardArg, count: Option<u32>) -> Result<Shard> {
    match shard {
        ShardArg::Fixed(s) => {
            if count.is_some_and(|n| n as usize != s.count) {
                return Err(miette!(
                    "--shard-count goes with --shard auto, not with --shard K/N"
                ));
            }
            Ok(s)
        }
        ShardArg::Auto => shard_from_env(|k| std::env::var(k).ok(), count.map(|n| n as usize))
            .map_err(|e| miette!(code = "pool::shard", "{e}")),
    }
}

/// Run `vlamotor test`.
pub fn run(args: TestArgs) -> Result<Outcome> {
    Paths::new()
        .read_dir("POOL", Some(&args.pool))
        .read_named(
            "--weights",
            args.policy.weights.as_deref(),
            "each of the --jobs workers reads it",
        )
        .write_dir("--output", Some(&args.output))
        .check()?;
    let pool = Pool::open(&args.pool)?;
    let shard = resolve_shard(args.shard, args.shard_count)?;
    // Every case's scene is checked before any runs: a pool with a scene no run can mean
    // anything from is refused as a whole, and the findings go into the summary.
    let mut found = Vec::new();
    for case in pool.shard(shard) {
        let scene = pool.scene(case)?;
        let origin = scene.path.display().to_string();
        let findings = super::scene_checks::findings(&scene.scene, &origin, args.format);
        super::scene_checks::refuse_errors(&findings, &origin)?;
        for w in findings {
            let mut v = serde_json::to_value(&w).unwrap_or_default();
            v["case"] = serde_json::json!(case.id);
            found.push(v);
        }
    }
    let mut policies = args.policy.build(args.jobs as usize)?;
    let options = PoolRunOptions {
        shard,
        episode: EpisodeOptions {
            horizon: args.horizon.map(|h| h as usize),
            ..EpisodeOptions::default()
        },
        max_successes: None,
        max_errors: (args.max_errors > 0).then_some(args.max_errors as usize),
        force: args.force,
    };
    let mut progress = Progress::new(pool.shard(shard).len() as u64, "cases")?;
    let run = run_pool(
        &pool,
        &mut policies,
        &args.output,
        &options,
        &mut |done| match done {
            CaseDone::Ran(r) => progress.step(
                &format!("{} {}", r.id, if r.success_final { "ok" } else { "failed" }),
                false,
            ),
            CaseDone::Resumed(r) => progress.step(&format!("{} resumed", r.id), false),
            CaseDone::Errored(e) => progress.step(&format!("{} errored: {}", e.id, e.reason), true),
        },
    )?;
    progress.finish();
    let name = policies.first().map_or("", |p| p.name());
    let summary = summarize(name, shard, &run);
    match args.format {
        Format::Json => {
            let mut value = serde_json::to_value(&summary).map_err(|e| miette!("{e}"))?;
            if let Some(map) = value.as_object_mut() {
                map.insert("scene_warnings".into(), serde_json::Value::Array(found));
            }
            print_json(&value)?
        }
        Format::Human => print_summary(&summary, &args.output),
    }
    if let Some(why) = &summary.stopped {
        return Err(miette!(
            code = "pool::stopped",
            help = "start the policy server (or fix what the errors say) and run the same command \
                    again: finished cases are kept, errored ones are tried again",
            "{why}"
        ));
    }
    Ok(
        if summary.success_final == summary.cases && summary.errored == 0 {
            Outcome::Ok
        } else {
            Outcome::Findings
        },
    )
}

fn print_summary(summary: &PoolSummary, output: &std::path::Path) {
    outln!(
        "{} on {} cases (shard {}; {} resumed from earlier records): {} succeed at the final step",
        summary.policy,
        summary.cases,
        summary.shard,
        summary.resumed,
        summary.success_final
    );
    for t in &summary.tasks {
        outln!(
            "  {:<10} {:>5} cases  final {:>5}  any {:>5}",
            t.task,
            t.cases,
            t.success_final,
            t.success_any
        );
    }
    for (failure, n) in &summary.failures {
        outln!("  failed: {failure:<24} {n}");
    }
    if summary.errored > 0 {
        outln!(
            "  errored: {} cases could not be run (not failures; the next run tries them again)",
            summary.errored
        );
    }
    if let Some(warning) = mixed_builds(&summary.builds) {
        errln!("warning: {}: {warning}", output.display());
    }
    outln!("records in {}", output.display());
}
