//! `vlamotor test` against real policy servers started on 127.0.0.1 by the test: an openpi
//! websocket server using openpi-client's msgpack-numpy codec, and an OpenVLA-style
//! FastAPI/uvicorn server using json-numpy (both in `tests/python/`, each with a dummy
//! policy that checks what it receives and logs it). Servers that fail — an error frame, an
//! `"error"` body, replies past the timeout, a server killed mid-campaign — give `errored`
//! cases, never failures, and a rerun picks them up.
//!
//! Python and its packages are needed; without them the tests skip, unless
//! `VLAMOTOR_REQUIRE_PYTHON` is set (as CI does).

mod cli_support;

use std::io::{BufRead, BufReader};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use cli_support::{json, stderr, vlamotor};

fn temp_dir(name: &str) -> PathBuf {
    cli_support::temp_dir("servers", name)
}

/// Whether the Python side can run; panics when it must and cannot.
fn python_ready() -> bool {
    let required = std::env::var_os("VLAMOTOR_REQUIRE_PYTHON").is_some();
    let probe = Command::new("python3")
        .args([
            "-c",
            "import websockets, openpi_client.msgpack_numpy, fastapi, uvicorn, json_numpy",
        ])
        .output();
    let why = match probe {
        Ok(out) if out.status.success() => return true,
        Ok(out) => String::from_utf8_lossy(&out.stderr).into_owned(),
        Err(e) => e.to_string(),
    };
    assert!(
        !required,
        "the reference policy servers need Python packages: {why}"
    );
    eprintln!("skipping: the reference policy servers need Python packages: {why}");
    false
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A reference server; killed when dropped.
struct Server {
    child: Child,
    log: PathBuf,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Server {
    fn start(script: &str, port: u16, log: &Path, extra: &[&str]) -> Server {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/python")
            .join(script);
        let child = Command::new("python3")
            .arg(path)
            .args(["--port", &port.to_string(), "--log"])
            .arg(log)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start the reference server");
        let mut server = Server {
            child,
            log: log.to_path_buf(),
        };
        // Keep reading stdout so the server never blocks on a full pipe.
        if let Some(stdout) = server.child.stdout.take() {
            std::thread::spawn(move || for _ in BufReader::new(stdout).lines() {});
        }
        let deadline = Instant::now() + Duration::from_secs(30);
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(
                Instant::now() < deadline,
                "{script} did not start listening"
            );
            if let Ok(Some(status)) = server.child.try_wait() {
                panic!("{script} exited at start: {status}");
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        server
    }

    fn openpi(port: u16, log: &Path, extra: &[&str]) -> Server {
        Server::start("openpi_server.py", port, log, extra)
    }

    fn openvla(port: u16, log: &Path, extra: &[&str]) -> Server {
        Server::start("openvla_server.py", port, log, extra)
    }

    /// The requests the server logged.
    fn requests(&self) -> Vec<Value> {
        std::fs::read_to_string(&self.log)
            .unwrap_or_default()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    }

    /// Wait for the server to exit on its own (a `--die-after` server).
    fn wait_exit(&mut self) {
        let deadline = Instant::now() + Duration::from_secs(30);
        while self.child.try_wait().unwrap().is_none() {
            assert!(Instant::now() < deadline, "the server did not exit");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

/// A narrow pick-up pool of `count` cases in `dir/pool`.
fn pool(dir: &Path, count: usize) -> String {
    cli_support::generate_pool(&dir.join("pool"), "pick_up", count, 11, "narrow")
}

fn test(pool: &str, runs: &Path, policy: &str, extra: &[&str]) -> Output {
    let runs = runs.display().to_string();
    let mut args = vec![
        "test",
        pool,
        "--policy",
        policy,
        "-o",
        &runs,
        "--horizon",
        "3",
        "--format",
        "json",
    ];
    args.extend_from_slice(extra);
    vlamotor(&args)
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn files_ending(dir: &Path, suffix: &str) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.to_string_lossy().ends_with(suffix))
        .collect();
    files.sort();
    files
}

fn report(runs: &Path) -> Value {
    let out = vlamotor(&["report", &runs.display().to_string(), "--format", "json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    json(&out)
}

#[test]
fn an_openpi_server_gets_images_state_and_prompt_and_its_chunks_drive_the_arm() {
    if !python_ready() {
        return;
    }
    let dir = temp_dir("openpi-ok");
    let pool = pool(&dir, 2);
    let port = free_port();
    let server = Server::openpi(port, &dir.join("requests.jsonl"), &["--mode", "latent"]);
    let runs = dir.join("runs");
    let policy = format!("openpi://127.0.0.1:{port}");
    let out = test(&pool, &runs, &policy, &["--replan-steps", "2"]);
    assert!(matches!(out.status.code(), Some(0 | 1)), "{}", stderr(&out));
    let summary = json(&out);
    assert_eq!(summary["cases"], 2);
    assert_eq!(summary["errored"], 0);

    // Three steps, two actions per chunk: two requests per episode.
    let requests = server.requests();
    assert_eq!(requests.len(), 4, "{requests:?}");
    let records = files_ending(&runs, ".run.json");
    assert_eq!(records.len(), 2);
    let instructions: Vec<String> = records
        .iter()
        .map(|p| read_json(p)["instruction"].as_str().unwrap().to_string())
        .collect();
    for r in &requests {
        assert_eq!(
            r["keys"],
            serde_json::json!([
                "observation/image",
                "observation/state",
                "observation/wrist_image",
                "prompt"
            ])
        );
        assert_eq!(r["image"], serde_json::json!(["uint8", [224, 224, 3]]));
        assert_eq!(
            r["wrist_image"],
            serde_json::json!(["uint8", [224, 224, 3]])
        );
        assert_eq!(r["state_dtype"], "float32");
        assert!(instructions.contains(&r["prompt"].as_str().unwrap().to_string()));
        let mean = r["image_mean"].as_f64().unwrap();
        assert!(
            mean > 5.0 && mean < 250.0,
            "a rendered scene, not a blank: {mean}"
        );
    }
    // The second request of an episode sees the hand 2 cm lower (LIBERO state: z third).
    let z = |r: &Value| r["state"][2].as_f64().unwrap();
    let drop = z(&requests[0]) - z(&requests[1]);
    assert!((drop - 0.02).abs() < 0.005, "the TCP went down {drop} m");

    for path in &records {
        let record = read_json(path);
        assert_eq!(record["policy"], "openpi");
        let first = &record["first_action"];
        assert!((first["delta"][2].as_f64().unwrap() + 0.01).abs() < 1e-6);
        assert_eq!(first["gripper"], 1.0);
        assert_eq!(record["first_latent"].as_array().unwrap().len(), 16);
        assert!(record["build"].as_str().is_some_and(|b| !b.is_empty()));
    }
}

#[test]
fn server_errors_are_errored_cases_not_failures_and_are_retried() {
    if !python_ready() {
        return;
    }
    let dir = temp_dir("openpi-errors");
    let pool = pool(&dir, 2);
    let runs = dir.join("runs");
    let port = free_port();
    let policy = format!("openpi://127.0.0.1:{port}");

    // A traceback in a text frame.
    {
        let _server = Server::openpi(port, &dir.join("error.jsonl"), &["--mode", "error"]);
        let out = test(&pool, &runs, &policy, &[]);
        assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
        // Not a terminal: progress comes as plain lines, one for each errored case.
        let log = stderr(&out);
        assert!(
            log.contains("[1/2 cases, ") && log.contains("[2/2 cases, "),
            "{log}"
        );
        assert!(log.contains("pick_up_00000 errored: openpi://"), "{log}");
        let summary = json(&out);
        assert_eq!(summary["errored"], 2);
        assert_eq!(summary["cases"], 0, "no run records for errored cases");
        let errors = files_ending(&runs, ".error.json");
        assert_eq!(errors.len(), 2);
        let error = read_json(&errors[0]);
        assert_eq!(error["kind"], "policy");
        assert_eq!(error["step"], 0);
        let reason = error["reason"].as_str().unwrap();
        assert!(reason.contains(&policy), "{reason}");
        assert!(
            reason.contains("RuntimeError: the dummy policy was told to fail"),
            "{reason}"
        );
        let r = report(&runs);
        assert_eq!(
            (r["errored"].clone(), r["failed"].clone()),
            (2.into(), 0.into())
        );
    }

    // Replies past the timeout.
    {
        let _server = Server::openpi(port, &dir.join("slow.jsonl"), &["--mode", "slow"]);
        let out = test(
            &pool,
            &runs,
            &policy,
            &["--timeout", "0.5", "--retries", "0"],
        );
        assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
        let error = read_json(&files_ending(&runs, ".error.json")[0]);
        assert!(
            error["reason"]
                .as_str()
                .unwrap()
                .contains("no answer within"),
            "{error}"
        );
    }

    // A reply without the action's seven values is malformed.
    {
        let _server = Server::openpi(port, &dir.join("bad.jsonl"), &["--mode", "bad-actions"]);
        let out = test(&pool, &runs, &policy, &[]);
        assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
        let error = read_json(&files_ending(&runs, ".error.json")[0]);
        assert!(
            error["reason"].as_str().unwrap().contains("malformed"),
            "{error}"
        );
    }

    // A working server: both cases run, and their error records go.
    let _server = Server::openpi(port, &dir.join("ok.jsonl"), &[]);
    let out = test(&pool, &runs, &policy, &[]);
    assert!(matches!(out.status.code(), Some(0 | 1)), "{}", stderr(&out));
    assert_eq!(json(&out)["errored"], 0);
    assert!(files_ending(&runs, ".error.json").is_empty());
    let r = report(&runs);
    assert_eq!(r["done"], 2);
    assert_eq!(r["errored"], 0);
}

#[test]
fn a_server_killed_mid_campaign_costs_a_rerun_and_nothing_else() {
    if !python_ready() {
        return;
    }
    let dir = temp_dir("openpi-killed");
    let pool = pool(&dir, 4);
    let runs = dir.join("runs");
    let port = free_port();
    let policy = format!("openpi://127.0.0.1:{port}");

    // One request per episode; the server dies after answering two.
    let mut dying = Server::openpi(port, &dir.join("dying.jsonl"), &["--die-after", "2"]);
    let out = test(&pool, &runs, &policy, &["--retries", "1"]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let summary = json(&out);
    assert_eq!(
        (summary["cases"].clone(), summary["errored"].clone()),
        (2.into(), 2.into())
    );
    dying.wait_exit();
    let error = read_json(&files_ending(&runs, ".error.json")[0]);
    assert!(
        error["reason"].as_str().unwrap().contains(&policy),
        "{error}"
    );

    // With nobody listening, --max-errors stops the campaign and names the server.
    let out = test(
        &pool,
        &runs,
        &policy,
        &["--retries", "0", "--max-errors", "1"],
    );
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(err.contains(&format!("127.0.0.1:{port}")), "{err}");

    // Restarted: the two finished cases are resumed, the two errored ones run, once each.
    let server = Server::openpi(port, &dir.join("restarted.jsonl"), &[]);
    let out = test(&pool, &runs, &policy, &[]);
    assert!(matches!(out.status.code(), Some(0 | 1)), "{}", stderr(&out));
    let summary = json(&out);
    assert_eq!(summary["cases"], 4);
    assert_eq!(summary["resumed"], 2);
    assert_eq!(summary["errored"], 0);
    assert_eq!(server.requests().len(), 2);
    assert_eq!(files_ending(&runs, ".run.json").len(), 4);
    assert!(files_ending(&runs, ".error.json").is_empty());
}

#[test]
fn an_openvla_server_gets_the_image_and_instruction_and_its_error_body_is_an_error() {
    if !python_ready() {
        return;
    }
    let dir = temp_dir("openvla");
    let pool = pool(&dir, 2);
    let port = free_port();
    let policy = format!("openvla+http://127.0.0.1:{port}/act");
    let runs = dir.join("runs");
    {
        let server = Server::openvla(port, &dir.join("ok.jsonl"), &[]);
        let out = test(&pool, &runs, &policy, &["--unnorm-key", "bridge_orig"]);
        assert!(matches!(out.status.code(), Some(0 | 1)), "{}", stderr(&out));
        let summary = json(&out);
        assert_eq!(
            (summary["cases"].clone(), summary["errored"].clone()),
            (2.into(), 0.into())
        );
        let requests = server.requests();
        assert_eq!(requests.len(), 6, "one request per control step");
        for r in &requests {
            assert_eq!(
                r["keys"],
                serde_json::json!(["image", "instruction", "unnorm_key"])
            );
            assert_eq!(r["image"], serde_json::json!(["uint8", [224, 224, 3]]));
            assert_eq!(r["unnorm_key"], "bridge_orig");
        }
        for path in files_ending(&runs, ".run.json") {
            let record = read_json(&path);
            assert_eq!(record["policy"], "openvla");
            assert!((record["first_action"]["delta"][2].as_f64().unwrap() + 0.01).abs() < 1e-9);
        }
    }
    for (mode, expected) in [("error", "answered \"error\""), ("short", "malformed")] {
        let runs = dir.join(format!("runs-{mode}"));
        let _server = Server::openvla(port, &dir.join(format!("{mode}.jsonl")), &["--mode", mode]);
        let out = test(&pool, &runs, &policy, &["--retries", "0"]);
        assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
        assert_eq!(json(&out)["errored"], 2);
        let error = read_json(&files_ending(&runs, ".error.json")[0]);
        assert!(
            error["reason"].as_str().unwrap().contains(expected),
            "{error}"
        );
    }
    // Past the timeout.
    let runs = dir.join("runs-slow");
    let _server = Server::openvla(port, &dir.join("slow.jsonl"), &["--mode", "slow"]);
    let out = test(
        &pool,
        &runs,
        &policy,
        &["--retries", "0", "--timeout", "0.5"],
    );
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let error = read_json(&files_ending(&runs, ".error.json")[0]);
    assert!(
        error["reason"]
            .as_str()
            .unwrap()
            .contains("no answer within"),
        "{error}"
    );
}

#[test]
fn a_server_that_is_not_there_at_the_start_is_a_clear_error() {
    let dir = temp_dir("nobody");
    let pool = pool(&dir, 1);
    let port = free_port();
    let out = test(
        &pool,
        &dir.join("runs"),
        &format!("openpi://127.0.0.1:{port}"),
        &["--retries", "0"],
    );
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(err.contains(&format!("openpi://127.0.0.1:{port}")), "{err}");
    assert!(err.contains("start the policy server"), "{err}");
    assert!(!dir.join("runs").exists(), "nothing written");
}
