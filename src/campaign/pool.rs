//! The campaign engine: a generated pool of test cases, and running a policy over it with
//! one record per case.
//!
//! Records are `RUNS/<id>.run.json`, each written atomically as soon as its episode ends,
//! with the episode trace written before it, so an interrupted campaign resumes by running
//! again (a case whose record is there, from the same policy, simulator and scene, is not
//! run again), and a [`Shard`] splits a pool over machines whose record folders merge by
//! copying. `vlamotor test`, `vlamotor demos` and the pipeline all run through
//! [`run_pool`].

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, mpsc};

use serde::Serialize;

use super::episode::{EpisodeError, EpisodeOptions, Policy, default_horizon, run_episode};
use super::generate::{
    GenerateError, GenerateRequest, IndexEntry, IndexParams, PoolIndex, check_request,
    generate_case,
};
use super::record::{
    CAMPAIGN_FILE, CampaignInfo, ErrorRecord, MAX_RECORD_BYTES, RECORD_FORMAT, RunRecord,
    episode_file, error_file, pool_digest, record_file, scene_digest,
};
use crate::fsio::{self, FileError};
use crate::scene::{MAX_SCENE_BYTES, Scene, SceneError};
use crate::task::TaskKind;

/// The name of a pool's index file.
pub const INDEX_FILE: &str = "index.json";

/// Largest index file read (400 000 cases at about 600 bytes each, with room).
pub const MAX_INDEX_BYTES: u64 = 1 << 30;

/// Most shards a pool may be split into.
pub const MAX_SHARDS: usize = 100_000;

/// Why a pool could not be read or run.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum PoolError {
    /// A file could not be read or written.
    #[error(transparent)]
    #[diagnostic(transparent)]
    File(#[from] FileError),
    /// The folder has no index.
    #[error("`{dir}` is not a pool: it has no {INDEX_FILE}")]
    #[diagnostic(
        code(pool::missing),
        help("make one with `vlamotor generate --task all --count N --seed S -o POOL`")
    )]
    NotAPool {
        /// The folder.
        dir: PathBuf,
    },
    /// The index does not parse, or lists something it must not.
    #[error("`{path}`: {problem}")]
    #[diagnostic(
        code(pool::index),
        help(
            "regenerate the pool with `vlamotor generate`; `vlamotor schema --of pool` is the index's format"
        )
    )]
    BadIndex {
        /// The index file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// A scene of the pool does not read, or is not the case the index lists.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Scene(#[from] SceneError),
    /// A scene's task is not the one its index entry names.
    #[error("{scene}: its task is not the one the index lists for case `{case}`")]
    #[diagnostic(
        code(pool::task),
        help("the pool was edited or half replaced: regenerate it with `vlamotor generate`")
    )]
    TaskMismatch {
        /// The scene file.
        scene: PathBuf,
        /// The case id.
        case: String,
    },
    /// A scene of the pool names a robot of its own, which the simulator cannot run.
    #[error("{scene}: {source}")]
    #[diagnostic(
        code(pool::robot),
        help("a pool's cases run on the simulated Panda: remove robot.urdf from the scene")
    )]
    UnsupportedRobot {
        /// The scene file.
        scene: PathBuf,
        /// Why the simulator refuses it.
        source: crate::sim::SimError,
    },
    /// The shard holds no case.
    #[error("shard {shard} of `{dir}` has no cases")]
    #[diagnostic(
        code(pool::shard),
        help("a shard K/N holds the cases i with i mod N = K − 1: use fewer shards")
    )]
    EmptyShard {
        /// `K/N`.
        shard: String,
        /// The pool.
        dir: PathBuf,
    },
    /// The runs folder holds another pool's or another policy's records.
    #[error("`{dir}` holds the records of {theirs}, not of {ours}")]
    #[diagnostic(
        code(pool::foreign_runs),
        help(
            "use another output folder (one per pool and policy), or pass --force to run into it anyway"
        )
    )]
    ForeignRuns {
        /// The runs folder.
        dir: PathBuf,
        /// What it holds.
        theirs: String,
        /// What was asked.
        ours: String,
    },
    /// No policy to run, or workers that are not all the same policy.
    #[error("a run over a pool needs one or more workers of one policy (one name and version)")]
    #[diagnostic(code(pool::policy))]
    NoPolicy,
    /// The folder holds a pool generated with other parameters.
    #[error(
        "`{path}` holds a pool generated with other parameters ({theirs}); refusing to mix two pools"
    )]
    #[diagnostic(
        code(pool::foreign_pool),
        help(
            "use another directory, the same parameters (to resume), or --force to replace the pool"
        )
    )]
    ForeignPool {
        /// The index file.
        path: PathBuf,
        /// The parameters it was generated with.
        theirs: String,
    },
    /// The scenes could not be generated.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Generate(#[from] GenerateError),
}

/// One shard of a pool: `index` of `count`, both from 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// K.
    pub index: usize,
    /// N.
    pub count: usize,
}

impl Shard {
    /// The whole pool.
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// Whether the case at position `i` of the pool belongs to this shard.
    pub fn holds(&self, i: usize) -> bool {
        i % self.count == self.index - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Parse `K/N`.
pub fn parse_shard(text: &str) -> Result<Shard, String> {
    let bad = || format!("`{text}` is not a shard: write K/N with 1 ≤ K ≤ N ≤ {MAX_SHARDS}");
    let (k, n) = text.split_once('/').ok_or_else(bad)?;
    let (index, count): (usize, usize) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if index == 0 || index > count || count > MAX_SHARDS {
        return Err(bad());
    }
    Ok(Shard { index, count })
}

/// `--shard`: a fixed `K/N`, or `auto` (from the job array that runs this process).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShardArg {
    /// `K/N`.
    Fixed(Shard),
    /// Read the environment ([`shard_from_env`]).
    Auto,
}

/// Parse `K/N` or `auto`.
pub fn parse_shard_arg(text: &str) -> Result<ShardArg, String> {
    if text == "auto" {
        return Ok(ShardArg::Auto);
    }
    parse_shard(text)
        .map(ShardArg::Fixed)
        .map_err(|e| format!("{e}, or `auto`"))
}

/// The shard a job array gives this process, from the environment `var` reads:
///
/// - Slurm (`sbatch --array=A-B`): task `SLURM_ARRAY_TASK_ID − SLURM_ARRAY_TASK_MIN` of
///   `SLURM_ARRAY_TASK_COUNT` (`count`, when given, must agree);
/// - Kubernetes Indexed Jobs: `JOB_COMPLETION_INDEX` of `count`, which must be given (the
///   Job's `completions`; Kubernetes does not put it in the environment).
pub fn shard_from_env(
    var: impl Fn(&str) -> Option<String>,
    count: Option<usize>,
) -> Result<Shard, String> {
    let number = |name: &str| -> Result<Option<usize>, String> {
        match var(name) {
            None => Ok(None),
            Some(v) => v
                .trim()
                .parse()
                .map(Some)
                .map_err(|_| format!("{name}={v} is not a whole number")),
        }
    };
    let shard = |index: usize, count: usize, source: &str| {
        let shard = Shard {
            index: index + 1,
            count,
        };
        if count == 0 || count > MAX_SHARDS || index >= count {
            return Err(format!(
                "{source} gives task {index} of {count}: the task must be below the count \
                 (at most {MAX_SHARDS})"
            ));
        }
        Ok(shard)
    };
    if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
        let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let index = id.checked_sub(min).ok_or_else(|| {
            format!("SLURM_ARRAY_TASK_ID={id} is below SLURM_ARRAY_TASK_MIN={min}")
        })?;
        let slurm_count = number("SLURM_ARRAY_TASK_COUNT")?;
        let count = match (slurm_count, count) {
            (Some(a), Some(b)) if a != b => {
                return Err(format!(
                    "SLURM_ARRAY_TASK_COUNT={a} but --shard-count {b}: drop --shard-count, or \
                     make the array as large"
                ));
            }
            (Some(n), _) | (None, Some(n)) => n,
            (None, None) => {
                return Err(
                    "SLURM_ARRAY_TASK_ID is set but not SLURM_ARRAY_TASK_COUNT: pass \
                     --shard-count N"
                        .into(),
                );
            }
        };
        return shard(index, count, "Slurm");
    }
    if let Some(index) = number("JOB_COMPLETION_INDEX")? {
        let count = count.ok_or(
            "JOB_COMPLETION_INDEX is set but the number of shards is not: pass --shard-count N \
             (the Job's `completions`; Kubernetes does not put it in the environment)",
        )?;
        return shard(index, count, "Kubernetes");
    }
    Err(
        "--shard auto needs a job array: neither SLURM_ARRAY_TASK_ID (Slurm) nor \
         JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) is set; give --shard K/N instead"
            .into(),
    )
}

/// A single file name of letters, digits, `_`, `-` and `.`, not starting with a dot.
pub fn is_plain_name(name: &str) -> bool {
    !name.is_empty()
        && !name.starts_with('.')
        && name.len() <= 255
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'))
}

/// Read a pool index; `None` when the file does not exist.
pub fn read_index(path: &Path) -> Result<Option<PoolIndex>, PoolError> {
    if !path.exists() {
        return Ok(None);
    }
    let text = fsio::read_text(path, MAX_INDEX_BYTES)?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| PoolError::BadIndex {
            path: path.to_path_buf(),
            problem: format!("not a vlamotor pool index: {e}"),
        })
}

/// What [`write_pool`] did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoolWritten {
    /// The pool's index, as written.
    pub index: PoolIndex,
    /// Scene files written (new or changed).
    pub written: usize,
    /// Scene files that already held exactly the case.
    pub unchanged: usize,
    /// Scene files of a replaced pool that the new one does not have, removed.
    pub removed: usize,
}

/// Generate the pool `request` describes into `dir`: `DIR/<task>_<k:05>.scene.json` and
/// `DIR/index.json`, every file atomically, `on_case` called with each case id.
///
/// Cases are made one at a time and streamed to disk, so a pool of 100 000 never sits in
/// memory. A rerun with the same parameters rewrites nothing that is already right (files are
/// compared byte for byte), so an interrupted run resumes by running it again; an index made
/// with other parameters is [`PoolError::ForeignPool`] unless `force`, which replaces it.
pub fn write_pool(
    dir: &Path,
    request: &GenerateRequest,
    force: bool,
    on_case: &mut dyn FnMut(&str),
) -> Result<PoolWritten, PoolError> {
    check_request(request)?;
    let params = IndexParams::of(request);
    fsio::create_dir_all(dir)?;
    let index_path = dir.join(INDEX_FILE);
    let previous = read_index(&index_path)?;
    let replacing = previous.as_ref().filter(|old| old.params != params);
    if let Some(old) = replacing {
        if !force {
            return Err(PoolError::ForeignPool {
                path: index_path,
                theirs: old.params.describe(),
            });
        }
        // Replacing a pool: its index goes first, so an interrupted run leaves a folder that
        // is not a pool (and is finished by rerunning), never an old index over new cases.
        fsio::remove_file(&index_path)?;
    }
    let mut cases = Vec::with_capacity(request.tasks.len() * request.count);
    let (mut written, mut unchanged) = (0, 0);
    for &task in &request.tasks {
        for k in 0..request.count {
            let case = generate_case(task, k, request.seed, request.profile)?;
            if fsio::write_if_changed(&dir.join(case.file_name()), &case.to_file_bytes())? {
                written += 1;
            } else {
                unchanged += 1;
            }
            on_case(&case.id);
            cases.push(case.entry());
        }
    }
    // Files of the replaced pool that the new one does not have would pass for cases.
    let mut removed = 0;
    if let Some(old) = replacing {
        let keep: HashSet<&str> = cases.iter().map(|c| c.file.as_str()).collect();
        for entry in &old.cases {
            // Only plain file names: an index is data and must not steer deletes elsewhere.
            if is_plain_name(&entry.file)
                && entry.file.ends_with(".scene.json")
                && !keep.contains(entry.file.as_str())
                && fsio::remove_file(&dir.join(&entry.file))?
            {
                removed += 1;
            }
        }
    }
    let index = PoolIndex { params, cases };
    let mut text = serde_json::to_string_pretty(&index).map_err(|e| PoolError::BadIndex {
        path: index_path.clone(),
        problem: format!("cannot serialise the index: {e}"),
    })?;
    text.push('\n');
    fsio::write_if_changed(&index_path, text.as_bytes())?;
    Ok(PoolWritten {
        index,
        written,
        unchanged,
        removed,
    })
}

/// A generated pool, its index checked: ids unique, ids and file names plain (the index is
/// data, and must not steer reads or writes out of the pool and the runs folder).
#[derive(Debug, Clone)]
pub struct Pool {
    /// The pool's folder.
    pub dir: PathBuf,
    /// Its index.
    pub index: PoolIndex,
}

/// A scene of a pool, read and checked against its index entry.
#[derive(Debug, Clone)]
pub struct PoolScene {
    /// The scene.
    pub scene: Scene,
    /// Digest of its text ([`scene_digest`]).
    pub digest: String,
    /// Its file.
    pub path: PathBuf,
}

impl Pool {
    /// Open the pool in `dir`.
    pub fn open(dir: &Path) -> Result<Pool, PoolError> {
        let path = dir.join(INDEX_FILE);
        let index = read_index(&path)?.ok_or_else(|| PoolError::NotAPool {
            dir: dir.to_path_buf(),
        })?;
        let bad = |problem: String| PoolError::BadIndex {
            path: path.clone(),
            problem,
        };
        let mut ids = HashSet::new();
        for case in &index.cases {
            if !ids.insert(case.id.as_str()) {
                return Err(bad(format!("case id `{}` appears twice", case.id)));
            }
            if !is_plain_name(&case.id) || !is_plain_name(&case.file) {
                return Err(bad(format!(
                    "case `{}` (file `{}`) is not a plain file name",
                    case.id, case.file
                )));
            }
        }
        Ok(Pool {
            dir: dir.to_path_buf(),
            index,
        })
    }

    /// The cases of `shard`, in pool order.
    pub fn shard(&self, shard: Shard) -> Vec<&IndexEntry> {
        self.index
            .cases
            .iter()
            .enumerate()
            .filter(|(i, _)| shard.holds(*i))
            .map(|(_, c)| c)
            .collect()
    }

    /// Read the scene of `case`, checking that its task is the one the index lists.
    pub fn scene(&self, case: &IndexEntry) -> Result<PoolScene, PoolError> {
        let path = self.dir.join(&case.file);
        let text = fsio::read_text(&path, MAX_SCENE_BYTES)?;
        let digest = scene_digest(&text);
        let mut scene = Scene::from_json_str(&text, &path.display().to_string())?;
        scene.resolve_paths(path.parent().unwrap_or(&self.dir));
        if let Some(urdf) = &scene.robot.urdf {
            return Err(PoolError::UnsupportedRobot {
                scene: path,
                source: crate::sim::SimError::UnsupportedRobot { urdf: urdf.clone() },
            });
        }
        let matches = scene.task.as_ref().is_some_and(|t| {
            t.kind == case.task && t.object == case.object && t.target == case.target
        });
        if !matches {
            return Err(PoolError::TaskMismatch {
                scene: path,
                case: case.id.clone(),
            });
        }
        Ok(PoolScene {
            scene,
            digest,
            path,
        })
    }
}

/// Options of [`run_pool`].
#[derive(Debug, Clone)]
pub struct PoolRunOptions {
    /// Which cases to run.
    pub shard: Shard,
    /// The episode options (horizon; `None` picks each task's default).
    pub episode: EpisodeOptions,
    /// Stop once this many cases succeeded (collecting a fixed number of demonstrations).
    pub max_successes: Option<usize>,
    /// Stop once this many cases in a row errored (the policy server is gone).
    pub max_errors: Option<usize>,
    /// Run into a folder that holds another pool's or policy's records.
    pub force: bool,
}

impl Default for PoolRunOptions {
    fn default() -> Self {
        PoolRunOptions {
            shard: Shard::ALL,
            episode: EpisodeOptions::default(),
            max_successes: None,
            max_errors: None,
            force: false,
        }
    }
}

/// What [`run_pool`] reports after each case.
#[derive(Debug, Clone, Copy)]
pub enum CaseDone<'a> {
    /// The case was run and recorded.
    Ran(&'a RunRecord),
    /// The case was resumed from an earlier record rather than run.
    Resumed(&'a RunRecord),
    /// The case could not be run.
    Errored(&'a ErrorRecord),
}

/// The records of a run over a pool.
#[derive(Debug, Clone)]
pub struct PoolRun {
    /// One per case of the shard run or resumed, pool order (all of them unless stopped
    /// early or errored).
    pub records: Vec<RunRecord>,
    /// How many were resumed.
    pub resumed: usize,
    /// The cases that could not be run, pool order.
    pub errored: Vec<ErrorRecord>,
    /// Why the run stopped before the end of the shard, when it did because of errors.
    pub stopped: Option<String>,
}

/// One case's outcome, from a worker.
// One value per case, moved once through a channel: boxing would buy nothing.
#[allow(clippy::large_enum_variant)]
enum Outcome {
    Record(RunRecord, bool),
    Error(ErrorRecord),
}

/// What the workers share: when to stop.
#[derive(Default)]
struct Progress {
    successes: usize,
    errors_in_a_row: usize,
    stopped: Option<String>,
    fatal: bool,
}

/// Run the policies on every case of `options.shard` of `pool`, writing records (and their
/// traces) into `out`; `on_case` is called after each case (progress), in the order the
/// cases finish.
///
/// `policies` holds one policy per worker: with more than one, episodes run in parallel
/// (one server connection per worker for a client). They must be the same policy (name and
/// version). Episodes are independent and deterministic per case, so the records do not
/// depend on how many workers ran them.
///
/// A case that cannot be run — its policy failed to answer, its scene does not read or
/// cannot be simulated — is written as an [`ErrorRecord`] and the run goes on; only a
/// record that cannot be written stops it with an error.
pub fn run_pool(
    pool: &Pool,
    policies: &mut [Box<dyn Policy + Send>],
    out: &Path,
    options: &PoolRunOptions,
    on_case: &mut dyn FnMut(CaseDone<'_>),
) -> Result<PoolRun, PoolError> {
    let cases = pool.shard(options.shard);
    if cases.is_empty() {
        return Err(PoolError::EmptyShard {
            shard: options.shard.to_string(),
            dir: pool.dir.clone(),
        });
    }
    let (name, version) = match policies.first() {
        Some(p) => (p.name().to_string(), p.version().to_string()),
        None => return Err(PoolError::NoPolicy),
    };
    if policies
        .iter()
        .any(|p| p.name() != name || p.version() != version)
    {
        return Err(PoolError::NoPolicy);
    }
    std::fs::create_dir_all(out).map_err(|source| FileError::Io {
        action: "create the folder",
        path: out.to_path_buf(),
        source,
    })?;
    let info = CampaignInfo {
        format: RECORD_FORMAT,
        pool: pool.dir.display().to_string(),
        pool_cases: pool.index.cases.len(),
        policy: name,
        policy_version: version,
        pool_digest: Some(pool_digest(&pool.index)),
    };
    if !options.force {
        check_owner(out, &info)?;
    }
    let info_text = serde_json::to_string_pretty(&info).unwrap_or_default();
    let campaign = Campaign {
        pool,
        out,
        options,
        info_text,
        info_written: std::sync::Once::new(),
        next: AtomicUsize::new(0),
        progress: Mutex::new(Progress::default()),
    };
    let mut records = Vec::with_capacity(cases.len());
    let mut errored = Vec::new();
    let mut resumed = 0;
    let mut fatal = None;
    std::thread::scope(|scope| {
        let (sender, receiver) = mpsc::channel();
        for policy in policies.iter_mut() {
            let sender = sender.clone();
            let campaign = &campaign;
            let cases = &cases;
            scope.spawn(move || campaign.work(cases, policy.as_mut(), &sender));
        }
        drop(sender);
        for (i, outcome) in receiver {
            match outcome {
                Ok(Outcome::Record(record, was_resumed)) => {
                    resumed += usize::from(was_resumed);
                    on_case(if was_resumed {
                        CaseDone::Resumed(&record)
                    } else {
                        CaseDone::Ran(&record)
                    });
                    records.push((i, record));
                }
                Ok(Outcome::Error(error)) => {
                    on_case(CaseDone::Errored(&error));
                    errored.push((i, error));
                }
                Err(e) => {
                    fatal.get_or_insert(e);
                }
            }
        }
    });
    if let Some(e) = fatal {
        return Err(e);
    }
    records.sort_by_key(|(i, _)| *i);
    errored.sort_by_key(|(i, _)| *i);
    let stopped = campaign.progress.into_inner().map_or(None, |p| p.stopped);
    Ok(PoolRun {
        records: records.into_iter().map(|(_, r)| r).collect(),
        resumed,
        errored: errored.into_iter().map(|(_, e)| e).collect(),
        stopped,
    })
}

/// A run over a pool, shared by its workers.
struct Campaign<'a> {
    pool: &'a Pool,
    out: &'a Path,
    options: &'a PoolRunOptions,
    info_text: String,
    // Written with the first record, so a pool refused halfway leaves the folder untouched.
    info_written: std::sync::Once,
    next: AtomicUsize,
    progress: Mutex<Progress>,
}

impl Campaign<'_> {
    /// Take cases until none is left or the run stops, sending each outcome.
    fn work(
        &self,
        cases: &[&IndexEntry],
        policy: &mut dyn Policy,
        sender: &mpsc::Sender<(usize, Result<Outcome, PoolError>)>,
    ) {
        loop {
            if self.should_stop() {
                return;
            }
            let i = self.next.fetch_add(1, Ordering::SeqCst);
            let Some(case) = cases.get(i) else {
                return;
            };
            let outcome = self.case(case, policy);
            self.note(&outcome, policy);
            if sender.send((i, outcome)).is_err() {
                return;
            }
        }
    }

    fn should_stop(&self) -> bool {
        let Ok(p) = self.progress.lock() else {
            return true;
        };
        p.fatal
            || p.stopped.is_some()
            || self.options.max_successes.is_some_and(|m| p.successes >= m)
    }

    /// Count an outcome towards the stopping rules.
    fn note(&self, outcome: &Result<Outcome, PoolError>, policy: &dyn Policy) {
        let Ok(mut p) = self.progress.lock() else {
            return;
        };
        match outcome {
            Ok(Outcome::Record(record, _)) => {
                p.errors_in_a_row = 0;
                p.successes += usize::from(record.success_final);
            }
            Ok(Outcome::Error(error)) => {
                p.errors_in_a_row += 1;
                if let Some(max) = self.options.max_errors
                    && p.errors_in_a_row >= max
                    && p.stopped.is_none()
                {
                    p.stopped = Some(format!(
                        "stopped after {max} errored cases in a row: policy `{}` is not \
                         answering (last: {})",
                        policy.name(),
                        error.reason
                    ));
                }
            }
            Err(_) => p.fatal = true,
        }
    }

    /// Resume, run or error one case.
    fn case(&self, case: &IndexEntry, policy: &mut dyn Policy) -> Result<Outcome, PoolError> {
        let path = self.out.join(record_file(&case.id));
        let error_path = self.out.join(error_file(&case.id));
        let (name, version) = (policy.name().to_string(), policy.version().to_string());
        let errored = |kind: &str, step: Option<usize>, reason: String| {
            let error = ErrorRecord {
                format: RECORD_FORMAT,
                id: case.id.clone(),
                scene: case.file.clone(),
                task: case.task,
                policy: name.clone(),
                policy_version: version.clone(),
                kind: kind.to_string(),
                step,
                reason,
                vlamotor: crate::build_info::VERSION.to_string(),
                build: crate::build_info::BUILD_ID.to_string(),
            };
            self.write_info()?;
            let text = serde_json::to_string_pretty(&error).unwrap_or_default();
            fsio::write_atomic(&error_path, format!("{text}\n").as_bytes())?;
            Ok::<_, PoolError>(Outcome::Error(error))
        };
        // A scene that does not read or is not its index's case means the pool itself is
        // broken (or tampered with): that stops the run, unlike a scene that reads but
        // cannot be simulated.
        let scene = self.pool.scene(case)?;
        let horizon = self
            .options
            .episode
            .horizon
            .unwrap_or_else(|| default_horizon(case.task));
        if let Some(done) = finished(self.out, &path, policy, &scene.digest, horizon) {
            return Ok(Outcome::Record(done, true));
        }
        let episode = match run_episode(&scene.scene, policy, &self.options.episode) {
            Ok(episode) => episode,
            Err(EpisodeError::Policy { step, message }) => {
                return errored("policy", Some(step), message);
            }
            Err(e) => return errored("simulator", None, e.to_string()),
        };
        let record = RunRecord::new(
            &case.id,
            &case.file,
            &scene.digest,
            &case.instruction,
            &episode,
        );
        self.write_info()?;
        // The trace first: a record on disk always has its trace beside it.
        fsio::write_atomic(
            &self.out.join(episode_file(&case.id)),
            episode.trace.to_json_string().as_bytes(),
        )?;
        let text = serde_json::to_string_pretty(&record).unwrap_or_default();
        fsio::write_atomic(&path, format!("{text}\n").as_bytes())?;
        if error_path.exists() {
            std::fs::remove_file(&error_path).map_err(|source| FileError::Io {
                action: "remove the case's old error record",
                path: error_path.clone(),
                source,
            })?;
        }
        Ok(Outcome::Record(record, false))
    }

    /// Write `campaign.json` once, before the first record.
    fn write_info(&self) -> Result<(), PoolError> {
        let mut result = Ok(());
        self.info_written.call_once(|| {
            result = fsio::write_atomic(
                &self.out.join(CAMPAIGN_FILE),
                format!("{}\n", self.info_text).as_bytes(),
            )
            .map_err(PoolError::from);
        });
        result
    }
}

/// Refuse a runs folder whose `campaign.json` names another pool or policy (a folder
/// without one, or one from before pools were digested, is taken as it is).
fn check_owner(out: &Path, ours: &CampaignInfo) -> Result<(), PoolError> {
    let Ok(text) = fsio::read_text(&out.join(CAMPAIGN_FILE), 1 << 20) else {
        return Ok(());
    };
    let Ok(theirs) = serde_json::from_str::<CampaignInfo>(&text) else {
        return Ok(());
    };
    let describe = |i: &CampaignInfo| {
        format!(
            "policy `{}` version {} on pool `{}` ({} cases)",
            i.policy, i.policy_version, i.pool, i.pool_cases
        )
    };
    let other_pool =
        matches!((&theirs.pool_digest, &ours.pool_digest), (Some(a), Some(b)) if a != b);
    if other_pool || theirs.policy != ours.policy || theirs.policy_version != ours.policy_version {
        return Err(PoolError::ForeignRuns {
            dir: out.to_path_buf(),
            theirs: describe(&theirs),
            ours: describe(ours),
        });
    }
    Ok(())
}

/// The record at `path`, if it is a finished run of this policy, for this many steps, on
/// the scene with this digest, with its episode trace in `runs`.
fn finished(
    runs: &Path,
    path: &Path,
    policy: &dyn Policy,
    digest: &str,
    horizon: usize,
) -> Option<RunRecord> {
    let text = fsio::read_text(path, MAX_RECORD_BYTES).ok()?;
    RunRecord::from_json_str(&text).ok().filter(|r| {
        // Records from before traces were kept cannot be repaired: run them again.
        r.episode.as_ref().is_some_and(|e| *e == episode_file(&r.id) && runs.join(e).is_file())
            && r.policy == policy.name()
            && r.sim_version == crate::sim::SIM_VERSION
            && r.policy_version == policy.version()
            && r.scene_digest == digest
            && r.steps == horizon
            // Records from before the TCP path was kept cannot be scored for coverage.
            && (r.steps == 0 || !r.tcp_path.is_empty())
    })
}

/// Per task: cases run and how many succeeded.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TaskTally {
    /// The task.
    pub task: String,
    /// Cases run.
    pub cases: usize,
    /// Succeeded at the final step.
    pub success_final: usize,
    /// Succeeded at some step.
    pub success_any: usize,
}

/// A summary of a run over a pool.
#[derive(Debug, Clone, Serialize)]
pub struct PoolSummary {
    /// The policy's name.
    pub policy: String,
    /// `K/N`.
    pub shard: String,
    /// Cases run or resumed.
    pub cases: usize,
    /// Resumed from earlier records.
    pub resumed: usize,
    /// Succeeded at the final step.
    pub success_final: usize,
    /// Could not be run (see [`ErrorRecord`]); the next run tries them again.
    pub errored: usize,
    /// Why the run stopped early, when it did.
    pub stopped: Option<String>,
    /// Per task, in task order.
    pub tasks: Vec<TaskTally>,
    /// `task: failure` → cases.
    pub failures: BTreeMap<String, usize>,
    /// Builds that wrote the records ([`crate::build_info::BUILD_ID`]; `unknown` for records that do
    /// not say) → records. More than one means the folder mixes builds.
    pub builds: BTreeMap<String, usize>,
}

/// Summarise `run` of `policy` over `shard`.
pub fn summarize(policy: &str, shard: Shard, run: &PoolRun) -> PoolSummary {
    let records = &run.records;
    let tasks = [
        TaskKind::PickUp,
        TaskKind::MoveTo,
        TaskKind::PutOn,
        TaskKind::PutInto,
    ]
    .into_iter()
    .filter_map(|kind| {
        let of: Vec<&RunRecord> = records.iter().filter(|r| r.task == kind).collect();
        (!of.is_empty()).then(|| TaskTally {
            task: kind.as_str().to_string(),
            cases: of.len(),
            success_final: of.iter().filter(|r| r.success_final).count(),
            success_any: of.iter().filter(|r| r.success_any).count(),
        })
    })
    .collect();
    let mut failures = BTreeMap::new();
    for r in records {
        if let Some(f) = &r.failure {
            *failures
                .entry(format!("{}: {f}", r.task.as_str()))
                .or_insert(0) += 1;
        }
    }
    PoolSummary {
        policy: policy.to_string(),
        shard: shard.to_string(),
        cases: records.len(),
        resumed: run.resumed,
        success_final: records.iter().filter(|r| r.success_final).count(),
        errored: run.errored.len(),
        stopped: run.stopped.clone(),
        tasks,
        failures,
        builds: builds_of(records),
    }
}

/// Records per build that wrote them (`unknown` when a record does not say).
pub fn builds_of(records: &[RunRecord]) -> BTreeMap<String, usize> {
    let mut builds = BTreeMap::new();
    for r in records {
        let build = match (&r.vlamotor, &r.build) {
            (Some(v), Some(b)) => format!("{v} ({b})"),
            _ => "unknown".to_string(),
        };
        *builds.entry(build).or_insert(0) += 1;
    }
    builds
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_partition() {
        let s = parse_shard("2/3").unwrap();
        assert_eq!(s.to_string(), "2/3");
        assert!(s.holds(1) && s.holds(4) && !s.holds(0));
        for bad in ["0/3", "4/3", "x", "1/0", "1/100001"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn auto_shards_come_from_slurm_or_kubernetes() {
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |name: &str| {
                pairs
                    .iter()
                    .find(|(k, _)| *k == name)
                    .map(|(_, v)| v.to_string())
            }
        };
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_MIN", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ]);
        assert_eq!(
            shard_from_env(slurm, None),
            Ok(Shard { index: 2, count: 3 })
        );
        assert_eq!(
            shard_from_env(slurm, Some(3)),
            Ok(Shard { index: 2, count: 3 })
        );
        assert!(
            shard_from_env(slurm, Some(4))
                .unwrap_err()
                .contains("--shard-count")
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "0")]);
        assert_eq!(
            shard_from_env(k8s, Some(8)),
            Ok(Shard { index: 1, count: 8 })
        );
        assert!(
            shard_from_env(k8s, None)
                .unwrap_err()
                .contains("completions")
        );
        assert!(shard_from_env(env(&[("JOB_COMPLETION_INDEX", "8")]), Some(8)).is_err());
        assert!(shard_from_env(env(&[("JOB_COMPLETION_INDEX", "x")]), Some(8)).is_err());
        assert!(
            shard_from_env(env(&[]), Some(8))
                .unwrap_err()
                .contains("--shard K/N")
        );
        assert_eq!(parse_shard_arg("auto"), Ok(ShardArg::Auto));
        assert_eq!(
            parse_shard_arg("1/2"),
            Ok(ShardArg::Fixed(Shard { index: 1, count: 2 }))
        );
    }

    #[test]
    fn plain_names() {
        assert!(is_plain_name("pick_up_00001.scene.json"));
        for bad in ["", ".hidden", "../x", "a/b", "a b"] {
            assert!(!is_plain_name(bad), "{bad}");
        }
    }

    #[test]
    fn a_folder_without_an_index_is_not_a_pool() {
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(
            Pool::open(dir.path()),
            Err(PoolError::NotAPool { .. })
        ));
        std::fs::write(dir.path().join(INDEX_FILE), "{").unwrap();
        assert!(matches!(
            Pool::open(dir.path()),
            Err(PoolError::BadIndex { .. })
        ));
    }
}
