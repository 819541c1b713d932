//! A reader that leaves early (`vlamotor skills | head -c1`, a log reader that exited) must
//! not turn into a panic (exit 101): the command ends with its own exit code, quietly.
//!
//! Each test closes the read end of a pipe before the child writes a byte, so every write
//! to that stream fails with EPIPE, deterministically.

use std::process::{Command, ExitStatus, Stdio};

/// Which of the child's output streams have their reader gone before it writes.
#[derive(Clone, Copy)]
struct Closed {
    stdout: bool,
    stderr: bool,
}

/// Run `vlamotor args` with the chosen streams' read ends dropped at once; the exit status
/// and whatever came on the streams left open.
fn run_closed(args: &[&str], closed: Closed) -> (ExitStatus, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_vlamotor"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .env("NO_COLOR", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn vlamotor");
    if closed.stdout {
        drop(child.stdout.take());
    }
    if closed.stderr {
        drop(child.stderr.take());
    }
    let out = child.wait_with_output().expect("wait for vlamotor");
    let mut text = String::from_utf8_lossy(&out.stdout).into_owned();
    text.push_str(&String::from_utf8_lossy(&out.stderr));
    (out.status, text)
}

fn assert_no_panic(status: ExitStatus, text: &str, expected: i32) {
    assert_ne!(status.code(), Some(101), "panicked: {text}");
    assert!(!text.contains("panicked"), "panicked: {text}");
    assert_eq!(status.code(), Some(expected), "{text}");
}

#[test]
fn closed_stdout_ends_quietly_with_the_commands_exit_code() {
    for args in [
        &["skills"][..],
        &["skills", "--format", "json"],
        &["schema"],
        &["explain", "out-of-range"],
    ] {
        let (status, text) = run_closed(
            args,
            Closed {
                stdout: true,
                stderr: false,
            },
        );
        assert_no_panic(status, &text, 0);
        assert!(text.is_empty(), "{args:?} complained on stderr: {text}");
    }
}

#[test]
fn closed_stderr_keeps_the_error_exit_code() {
    // An I/O error is reported on stderr (miette), which nobody reads: still exit 2.
    let (status, text) = run_closed(
        &["check", "no/such/file.repair"],
        Closed {
            stdout: false,
            stderr: true,
        },
    );
    assert_no_panic(status, &text, 2);
}

#[test]
fn closed_stderr_with_findings_keeps_exit_1() {
    // Diagnostics go to stderr; a program that does not parse is still a finding.
    let dir = std::env::temp_dir().join(format!("vlamotor-closed-pipes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch folder");
    let bad = dir.join("bad.repair");
    std::fs::write(&bad, "change_gripper_width(12 cm\n").expect("write program");
    let bad = bad.to_string_lossy().into_owned();
    for args in [&["check", bad.as_str()][..], &["fmt", bad.as_str()]] {
        let (status, text) = run_closed(
            args,
            Closed {
                stdout: false,
                stderr: true,
            },
        );
        assert_no_panic(status, &text, 1);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn both_streams_closed() {
    let (status, text) = run_closed(
        &["check", "no/such/file.repair"],
        Closed {
            stdout: true,
            stderr: true,
        },
    );
    assert_no_panic(status, &text, 2);
}
