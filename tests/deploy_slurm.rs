//! The Slurm deployment (`deploy/slurm/`) run as a cluster runs it: a single-node Slurm
//! started by the test (its own munged, slurmctld and slurmd, all in a scratch folder) takes
//! a pool from `submit.sh` as a real job array, each task one shard, then the report job;
//! the same submission again resumes every case; and a campaign whose policy server is down
//! fails its tasks, so the report never runs.
//!
//! Skips, saying why, where Slurm or munge is not installed or the test is not root (the
//! daemons run as root), unless VLAMOTOR_REQUIRE_SLURM is set (CI sets it), where that is
//! a failure. One Slurm at a time per machine: the ports are fixed, so a lock file
//! serialises concurrent runs.

mod cli_support;

use std::collections::BTreeSet;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::Value;
use vlamotor::campaign::record::RunRecord;

/// Ports unlikely to clash with a real Slurm (6817/6818) or anything else.
const SLURMCTLD_PORT: u16 = 16817;
const SLURMD_PORT: u16 = 16818;
/// How long one submission may take, queueing included.
const JOB_TIMEOUT: Duration = Duration::from_secs(180);
const TOOLS: [&str; 8] = [
    "munged",
    "slurmctld",
    "slurmd",
    "sbatch",
    "squeue",
    "sinfo",
    "scontrol",
    "scancel",
];

/// `name` on PATH or in the usual sbin folders (not always on a user's PATH).
fn find_tool(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin", "/usr/local/sbin", "/sbin"].map(PathBuf::from))
        .map(|dir| dir.join(name))
        .find(|p| p.is_file())
}

fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status").is_ok_and(|s| {
        s.lines()
            .find_map(|l| l.strip_prefix("Uid:"))
            .and_then(|ids| ids.split_whitespace().next().map(|uid| uid == "0"))
            .unwrap_or(false)
    })
}

/// The Slurm and munge binaries, by name; `None` (the test skips) when some are missing
/// or this is not root, unless Slurm is required.
fn slurm_tools() -> Option<Vec<(&'static str, PathBuf)>> {
    let required = std::env::var_os("VLAMOTOR_REQUIRE_SLURM").is_some();
    let missing: Vec<_> = TOOLS.iter().filter(|t| find_tool(t).is_none()).collect();
    if !missing.is_empty() {
        assert!(
            !required,
            "Slurm is required here (VLAMOTOR_REQUIRE_SLURM) but {missing:?} are missing: \
             install slurm-wlm and munge"
        );
        eprintln!("skipping the Slurm test: {missing:?} not found (install slurm-wlm and munge)");
        return None;
    }
    if !is_root() {
        assert!(
            !required,
            "Slurm is required here (VLAMOTOR_REQUIRE_SLURM) but the test is not root, \
             which its slurmd needs"
        );
        eprintln!("skipping the Slurm test: not root (the test's slurmd runs as root)");
        return None;
    }
    Some(
        TOOLS
            .iter()
            .map(|&t| (t, find_tool(t).expect("found above")))
            .collect(),
    )
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Whether `pid` is a live process (not a zombie) named `name`.
fn is_running(pid: u32, name: &str) -> bool {
    let named =
        std::fs::read_to_string(format!("/proc/{pid}/comm")).is_ok_and(|c| c.trim() == name);
    // The state follows the parenthesised name in /proc/PID/stat.
    let alive = std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
        s.rsplit_once(')')
            .is_some_and(|(_, rest)| !rest.trim_start().starts_with(['Z', 'X']))
    });
    named && alive
}

fn signal(pid: u32, sig: &str) {
    // The shell's `kill`, so no procps is needed.
    let _ = Command::new("sh")
        .args([
            "-c",
            "kill -s \"$0\" \"$1\" 2>/dev/null",
            sig,
            &pid.to_string(),
        ])
        .status();
}

/// Stop the daemons whose pid files are in `dir`, those that run: TERM, then KILL.
fn stop_daemons(dir: &Path) {
    let running: Vec<(u32, &str)> = DAEMONS
        .iter()
        .filter_map(|&name| {
            let pid = std::fs::read_to_string(dir.join(format!("{name}.pid"))).ok()?;
            let pid = pid.trim().parse().ok()?;
            is_running(pid, name).then_some((pid, name))
        })
        .collect();
    for &(pid, _) in &running {
        signal(pid, "TERM");
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    while running.iter().any(|&(pid, name)| is_running(pid, name)) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    for &(pid, name) in &running {
        if is_running(pid, name) {
            signal(pid, "KILL");
        }
    }
}

/// The name of a cluster's scratch folder (in the temp folder) starts so.
const SCRATCH_PREFIX: &str = "vlamotor-slurm-";

/// The daemons of a cluster, each with its pid file `NAME.pid` in the cluster's folder.
const DAEMONS: [&str; 3] = ["slurmd", "slurmctld", "munged"];

/// A single-node Slurm of this test; dropping it cancels its jobs, stops its daemons (by
/// their pid files) and removes its folder, also when the test failed.
struct Cluster {
    tools: Vec<(&'static str, PathBuf)>,
    conf: PathBuf,
    // Dropped after the daemons are stopped (fields drop after `drop` runs): the folder,
    // then the lock.
    dir: tempfile::TempDir,
    _lock: File,
}

impl Cluster {
    fn start(tools: Vec<(&'static str, PathBuf)>) -> Cluster {
        let mut lock = File::options()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(std::env::temp_dir().join("vlamotor-slurm-test.lock"))
            .expect("open the lock file");
        lock.lock().expect("lock the lock file");
        // A run that was killed before it could stop its daemons left its folder's name here.
        let mut previous = String::new();
        let _ = lock.read_to_string(&mut previous);
        let previous =
            PathBuf::from(previous.trim_matches(|c: char| c.is_whitespace() || c == '\0'));
        let ours = previous.parent() == Some(std::env::temp_dir().as_path())
            && previous
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(SCRATCH_PREFIX));
        if ours && previous.is_dir() {
            stop_daemons(&previous);
            let _ = std::fs::remove_dir_all(&previous);
        }

        let dir = tempfile::Builder::new()
            .prefix(SCRATCH_PREFIX)
            .tempdir()
            .expect("scratch folder");
        // munged wants the folder of its socket open to all.
        std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
        lock.set_len(0).unwrap();
        lock.seek(SeekFrom::Start(0)).unwrap();
        lock.write_all(dir.path().display().to_string().as_bytes())
            .unwrap();
        let cluster = Cluster {
            tools,
            conf: dir.path().join("slurm.conf"),
            dir,
            _lock: lock,
        };
        cluster.start_munged();
        cluster.write_conf();
        for daemon in ["slurmctld", "slurmd"] {
            let out = cluster.command(daemon).output().unwrap();
            assert!(
                out.status.success(),
                "{daemon} did not start: {}{}",
                text(&out.stderr),
                cluster.logs()
            );
        }
        cluster.wait_for_idle_node();
        cluster
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    fn tool(&self, name: &str) -> &Path {
        &self.tools.iter().find(|(t, _)| *t == name).unwrap().1
    }

    /// A Slurm command of this cluster.
    fn command(&self, name: &str) -> Command {
        self.program(self.tool(name))
    }

    /// `program` run against this cluster, none of the caller's Slurm settings passed on.
    fn program(&self, program: &Path) -> Command {
        let mut command = Command::new(program);
        for (key, _) in std::env::vars_os() {
            let key_text = key.to_string_lossy();
            if key_text.starts_with("SLURM_") || key_text.starts_with("SBATCH_") {
                command.env_remove(&key);
            }
        }
        command.env("SLURM_CONF", &self.conf);
        command
    }

    fn run(&self, name: &str, args: &[&str]) -> String {
        let out = self.command(name).args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{name} {args:?}: {}",
            text(&out.stderr)
        );
        text(&out.stdout)
    }

    /// munged with a key, socket and files of its own, so a system munge is left alone.
    fn start_munged(&self) {
        let mut key = [0u8; 128];
        File::open("/dev/urandom")
            .and_then(|mut f| f.read_exact(&mut key))
            .expect("read /dev/urandom");
        File::options()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(self.path("munge.key"))
            .and_then(|mut f| f.write_all(&key))
            .expect("write the munge key");
        let arg = |flag: &str, name: &str| format!("--{flag}={}", self.path(name).display());
        let out = Command::new(self.tool("munged"))
            .arg("--force")
            .args([
                arg("socket", "munge.sock"),
                arg("key-file", "munge.key"),
                arg("log-file", "munged.log"),
                arg("pid-file", "munged.pid"),
                arg("seed-file", "munged.seed"),
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "munged did not start: {}{}",
            text(&out.stderr),
            self.logs()
        );
    }

    fn write_conf(&self) {
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .expect("the host name")
            .trim()
            .split('.')
            .next()
            .unwrap()
            .to_string();
        let p = |name: &str| self.path(name).display().to_string();
        for sub in ["state", "spool"] {
            std::fs::create_dir(self.path(sub)).unwrap();
        }
        let conf = format!(
            "ClusterName=vlamotortest\n\
             SlurmctldHost={host}(127.0.0.1)\n\
             SlurmctldPort={SLURMCTLD_PORT}\n\
             SlurmdPort={SLURMD_PORT}\n\
             SlurmUser=root\n\
             SlurmdUser=root\n\
             AuthType=auth/munge\n\
             CredType=cred/munge\n\
             AuthInfo=socket={socket}\n\
             ProctrackType=proctrack/linuxproc\n\
             TaskPlugin=task/none\n\
             SelectType=select/cons_tres\n\
             SelectTypeParameters=CR_CPU\n\
             MpiDefault=none\n\
             JobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\n\
             JobCompType=jobcomp/none\n\
             ReturnToService=2\n\
             StateSaveLocation={state}\n\
             SlurmdSpoolDir={spool}\n\
             SlurmctldPidFile={ctld_pid}\n\
             SlurmdPidFile={slurmd_pid}\n\
             SlurmctldLogFile={ctld_log}\n\
             SlurmdLogFile={slurmd_log}\n\
             NodeName={host} NodeAddr=127.0.0.1 CPUs=2 RealMemory=4000 State=UNKNOWN\n\
             PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
            socket = p("munge.sock"),
            state = p("state"),
            spool = p("spool"),
            ctld_pid = p("slurmctld.pid"),
            slurmd_pid = p("slurmd.pid"),
            ctld_log = p("slurmctld.log"),
            slurmd_log = p("slurmd.log"),
        );
        std::fs::write(&self.conf, conf).unwrap();
    }

    fn wait_for_idle_node(&self) {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let out = self.command("sinfo").args(["-h", "-o", "%T"]).output();
            if out.as_ref().is_ok_and(|o| text(&o.stdout).trim() == "idle") {
                return;
            }
            assert!(
                Instant::now() < deadline,
                "the node did not become idle: {:?}{}",
                out.map(|o| text(&o.stdout) + &text(&o.stderr)),
                self.logs()
            );
            std::thread::sleep(Duration::from_millis(250));
        }
    }

    /// The daemons' logs, for failure messages.
    fn logs(&self) -> String {
        let mut all = String::new();
        for name in ["munged.log", "slurmctld.log", "slurmd.log"] {
            let log = std::fs::read_to_string(self.path(name)).unwrap_or_default();
            let tail: Vec<_> = log.lines().rev().take(20).collect();
            all += &format!("\n--- {name} (last lines)\n");
            for line in tail.into_iter().rev() {
                all += line;
                all.push('\n');
            }
        }
        all
    }

    /// Wait until no job of this cluster is pending or running.
    fn wait_for_jobs(&self, what: &str) {
        let deadline = Instant::now() + JOB_TIMEOUT;
        loop {
            let queue = self.run("squeue", &["-h", "-o", "%i %T %R"]);
            if queue.trim().is_empty() {
                return;
            }
            assert!(
                Instant::now() < deadline,
                "{what}: jobs still queued after {JOB_TIMEOUT:?}:\n{queue}{}",
                self.logs()
            );
            std::thread::sleep(Duration::from_millis(250));
        }
    }

    /// `(array task id, state)` of each job of `job` (every task, for an array).
    fn states(&self, job: &str) -> Vec<(Option<usize>, String)> {
        let field = |line: &str, key: &str| {
            line.split_whitespace()
                .find_map(|w| w.strip_prefix(key))
                .map(str::to_string)
        };
        let mut states: Vec<_> = self
            .run("scontrol", &["show", "job", "-o", job])
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| {
                (
                    field(l, "ArrayTaskId=").and_then(|t| t.parse().ok()),
                    field(l, "JobState=").unwrap_or_default(),
                )
            })
            .collect();
        states.sort();
        states
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        if let Ok(out) = self.command("squeue").args(["-h", "-o", "%A"]).output() {
            let jobs: Vec<_> = text(&out.stdout)
                .split_whitespace()
                .map(str::to_string)
                .collect();
            if !jobs.is_empty() {
                let _ = self.command("scancel").args(&jobs).status();
                std::thread::sleep(Duration::from_secs(1));
            }
        }
        stop_daemons(self.dir.path());
    }
}

/// What `submit.sh` queued.
struct Submitted {
    array: String,
    report: String,
}

/// `deploy/slurm/submit.sh POOL RUNS N` with `policy` and `vlamotor test` flags `args`,
/// waited for.
fn submit(
    cluster: &Cluster,
    pool: &Path,
    runs: &Path,
    n: usize,
    policy: &str,
    args: &str,
) -> Submitted {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/slurm/submit.sh");
    let out = cluster
        .program(&script)
        .arg(pool)
        .arg(runs)
        .arg(n.to_string())
        .env("VLAMOTOR", env!("CARGO_BIN_EXE_vlamotor"))
        .env("POLICY", policy)
        .env("VLAMOTOR_ARGS", args)
        // The test's node has two CPUs: run two tasks at once.
        .env("SBATCH_ARGS", "--cpus-per-task=1")
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    let stdout = text(&out.stdout);
    assert!(
        out.status.success(),
        "submit.sh failed: {stdout}{}",
        text(&out.stderr)
    );
    let id = |key: &str| {
        stdout
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .unwrap_or_else(|| panic!("no {key} in the output of submit.sh: {stdout}"))
            .to_string()
    };
    let submitted = Submitted {
        array: id("array_job="),
        report: id("report_job="),
    };
    cluster.wait_for_jobs(&format!("{policy} into {}", runs.display()));
    submitted
}

/// The files of `dir` whose names end in `suffix`, by name.
fn files(dir: &Path, suffix: &str) -> Vec<(String, String)> {
    let mut out: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.ends_with(suffix)
                .then(|| (name, std::fs::read_to_string(e.path()).unwrap()))
        })
        .collect();
    out.sort();
    out
}

/// The log of array task `task` of `job`.
fn task_log(runs: &Path, job: &str, task: usize) -> String {
    let path = runs.join("logs").join(format!("test-{job}_{task}.out"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every array task ran its own shard: the log names its task and the summary its shard,
/// with the cases that shard holds (`resumed` of them found finished).
fn assert_shards_ran(runs: &Path, job: &str, ids: &[String], n: usize, resumed: bool) {
    for task in 0..n {
        let log = task_log(runs, job, task);
        let cases = (0..ids.len()).filter(|i| i % n == task).count();
        let resumed = if resumed { cases } else { 0 };
        for expected in [
            format!("task {task} of {n} "),
            format!("\"shard\": \"{}/{n}\"", task + 1),
            format!("\"cases\": {cases},"),
            format!("\"resumed\": {resumed},"),
            format!("vlamotor-test: shard {}/{n} done", task + 1),
        ] {
            assert!(
                log.contains(&expected),
                "task {task}: no `{expected}` in its log:\n{log}"
            );
        }
    }
}

#[test]
fn a_pool_runs_as_a_slurm_job_array_resumes_and_an_unserved_one_fails() {
    let Some(tools) = slurm_tools() else {
        return;
    };
    let started = Instant::now();
    let cluster = Cluster::start(tools);
    let up = started.elapsed();

    let pool = cluster.path("pool");
    cli_support::generate_pool(&pool, "all", 2, 7, "narrow");
    let index: Value =
        serde_json::from_str(&std::fs::read_to_string(pool.join("index.json")).unwrap()).unwrap();
    let ids: Vec<String> = index["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["id"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(ids.len(), 8);

    // Four shards of two cases, a short horizon for a debug build.
    let runs = cluster.path("runs");
    let n = 4;
    let job = submit(&cluster, &pool, &runs, n, "expert", "--horizon 10");
    let tasks: Vec<_> = (0..n).map(|t| (Some(t), "COMPLETED".to_string())).collect();
    assert_eq!(cluster.states(&job.array), tasks, "{}", cluster.logs());
    assert_eq!(
        cluster.states(&job.report),
        [(None, "COMPLETED".to_string())]
    );
    assert_shards_ran(&runs, &job.array, &ids, n, false);

    // Exactly one record per case, and no errored case.
    let records = files(&runs, ".run.json");
    let mut recorded = BTreeSet::new();
    for (name, text) in &records {
        let record = RunRecord::from_json_str(text).unwrap();
        assert_eq!(*name, format!("{}.run.json", record.id));
        assert!(recorded.insert(record.id.clone()), "{} twice", record.id);
    }
    assert_eq!(recorded, ids.iter().cloned().collect::<BTreeSet<_>>());
    assert!(files(&runs, ".error.json").is_empty());

    // The report job's JSON: every case done.
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(runs.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["cases"], ids.len(), "{report}");
    assert_eq!(report["done"], report["cases"], "{report}");
    assert_eq!(report["errored"], 0, "{report}");
    let human = std::fs::read_to_string(runs.join("report.txt")).unwrap();
    assert!(human.contains("8 of 8 cases done"), "{human}");
    let report_log =
        std::fs::read_to_string(runs.join("logs").join(format!("report-{}.out", job.report)))
            .unwrap();
    assert!(report_log.contains("8 of 8 cases done"), "{report_log}");

    // The same submission again (a resubmitted campaign) finds every case finished.
    let again = submit(&cluster, &pool, &runs, n, "expert", "--horizon 10");
    assert_eq!(cluster.states(&again.array), tasks);
    assert_eq!(
        cluster.states(&again.report),
        [(None, "COMPLETED".to_string())]
    );
    assert_shards_ran(&runs, &again.array, &ids, n, true);
    assert_eq!(files(&runs, ".run.json"), records, "records were rewritten");

    // A policy server that is not there: every case errors, every task fails, and the
    // report is cancelled rather than run on a folder with holes.
    let closed = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("openvla+http://{}/act", closed.local_addr().unwrap());
    drop(closed);
    let down = cluster.path("runs-down");
    let failed = submit(
        &cluster,
        &pool,
        &down,
        2,
        &url,
        "--horizon 10 --retries 0 --timeout 1",
    );
    let tasks: Vec<_> = (0..2).map(|t| (Some(t), "FAILED".to_string())).collect();
    assert_eq!(cluster.states(&failed.array), tasks);
    assert_eq!(
        cluster.states(&failed.report),
        [(None, "CANCELLED".to_string())]
    );
    for task in 0..2 {
        let log = task_log(&down, &failed.array, task);
        let expected = format!("shard {}/2 incomplete: 4 cases errored", task + 1);
        assert!(log.contains(&expected), "no `{expected}` in:\n{log}");
    }
    assert!(files(&down, ".run.json").is_empty());
    assert_eq!(files(&down, ".error.json").len(), ids.len());
    assert!(!down.join("report.json").exists());

    eprintln!(
        "Slurm test: cluster up in {:.1} s, three submissions done in {:.1} s",
        up.as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
}
