//! Shared helpers of the command-line tests: run the binary as a user would, read its JSON,
//! and give each test its own scratch folder.

#![allow(dead_code)]

pub mod chromium;

use std::path::PathBuf;
use std::process::{Command, Output, Stdio};

/// Run `vlamotor` with `args` from the crate root, colour off.
pub fn vlamotor(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vlamotor"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .expect("run vlamotor")
}

/// [`vlamotor`] with `input` on standard input. A command that refuses its arguments may
/// exit without reading it: the closed pipe is not the test's failure.
pub fn vlamotor_stdin(args: &[&str], input: &[u8]) -> Output {
    use std::io::Write;
    let mut child = Command::new(env!("CARGO_BIN_EXE_vlamotor"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .env("NO_COLOR", "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn vlamotor");
    if let Some(mut stdin) = child.stdin.take() {
        let _ = stdin.write_all(input);
    }
    child.wait_with_output().expect("wait for vlamotor")
}

/// The path of `examples/NAME`, as an argument.
pub fn example(name: &str) -> String {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples")
        .join(name)
        .display()
        .to_string()
}

/// Its stdout as JSON (the panic shows both streams when it is not).
pub fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not JSON ({e}): {}\nstderr: {}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    })
}

/// Run with `args` (which ask for `--format json`); it must succeed; its stdout parsed.
pub fn json_ok(args: &[&str]) -> serde_json::Value {
    let out = vlamotor(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    json(&out)
}

/// Its stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Its stderr on one line: miette wraps long messages at 80 columns behind `|` margins,
/// which would split the words a test looks for.
pub fn stderr_line(o: &Output) -> String {
    stderr(o)
        .split_whitespace()
        .filter(|w| *w != "|")
        .collect::<Vec<_>>()
        .join(" ")
}

/// `vlamotor generate --task TASK --count COUNT --seed SEED --profile PROFILE -o POOL`
/// (`wide` is the command's own default), which must succeed; the pool's path as an argument.
pub fn generate_pool(
    pool: &std::path::Path,
    task: &str,
    count: usize,
    seed: u64,
    profile: &str,
) -> String {
    let path = pool.display().to_string();
    let (count, seed) = (count.to_string(), seed.to_string());
    let out = vlamotor(&[
        "generate",
        "--task",
        task,
        "--count",
        &count,
        "--seed",
        &seed,
        "--profile",
        profile,
        "-o",
        &path,
    ]);
    assert!(out.status.success(), "generate: {}", stderr(&out));
    path
}

/// A fresh, empty scratch folder for the test `name` of the suite `suite`.
pub fn temp_dir(suite: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vlamotor-{suite}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// How many files in `dir` have names ending in `suffix` (`.run.json`, `.repair.json`…).
pub fn count_files(dir: &std::path::Path, suffix: &str) -> usize {
    std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("list {}: {e}", dir.display()))
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.file_name().to_string_lossy().ends_with(suffix))
        })
        .count()
}

/// An MCAP recording's messages as topic, log time and data, whatever its chunk compression:
/// what two recordings of one run must agree on.
pub fn mcap_messages(bytes: &[u8]) -> Vec<(String, u64, Vec<u8>)> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time, m.data.into_owned())
        })
        .collect()
}
