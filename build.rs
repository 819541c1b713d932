//! Stamps the build with the commit it was built from, so records tell which build wrote
//! them (`VLAMOTOR_BUILD_ID`: the short commit, `-dirty` when tracked files differ from it,
//! `unknown` outside a git checkout).
//!
//! No `rerun-if-changed` is printed on purpose: Cargo then reruns this script whenever a
//! file of the package changes, which is exactly when the dirty flag may change.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let output = Command::new("git").args(args).output().ok()?;
    output
        .status
        .success()
        .then(|| String::from_utf8_lossy(&output.stdout).trim().to_string())
}

fn main() {
    let id = match git(&["rev-parse", "--short=12", "HEAD"]) {
        Some(commit) if !commit.is_empty() => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty {
                format!("{commit}-dirty")
            } else {
                commit
            }
        }
        _ => "unknown".to_string(),
    };
    println!("cargo:rustc-env=VLAMOTOR_BUILD_ID={id}");
}
