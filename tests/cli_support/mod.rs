//! Shared helpers of the command-line tests: run the binary as a user would, read its JSON,
//! and give each test its own scratch folder.

#![allow(dead_code)]

pub mod chromium;

use std::path::PathBuf;
use std::process::{Command, Output};

/// Run `vlamotor` with `args` from the crate root, colour off.
pub fn vlamotor(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vlamotor"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .expect("run vlamotor")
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

/// A fresh, empty scratch folder for the test `name` of the suite `suite`.
pub fn temp_dir(suite: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vlamotor-{suite}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
