//! `deploy/kubernetes/test-job.yaml` parses and its parts agree: the Indexed Job's
//! `--shard-count` is its `completions`, its policy address is the policy server's Service,
//! both Jobs mount the one volume, the report waits suspended (tests/python/check_kubernetes.py,
//! with PyYAML). Skips where python3 or PyYAML is missing, unless VLAMOTOR_REQUIRE_PYTHON is
//! set (CI sets it, and installs PyYAML from .ci/requirements.txt).

use std::path::Path;
use std::process::Command;

#[test]
fn the_kubernetes_manifest_parses_and_its_shards_match_its_completions() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let required = std::env::var_os("VLAMOTOR_REQUIRE_PYTHON").is_some();
    let out = match Command::new("python3")
        .arg(root.join("tests/python/check_kubernetes.py"))
        .arg(root.join("deploy/kubernetes/test-job.yaml"))
        .output()
    {
        Ok(out) => out,
        Err(e) => {
            assert!(!required, "python3 is required here: {e}");
            eprintln!("skipping the Kubernetes manifest check: no python3 ({e})");
            return;
        }
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(3) {
        assert!(!required, "PyYAML is required here: {stderr}");
        eprintln!("skipping the Kubernetes manifest check: {stderr}");
        return;
    }
    assert!(out.status.success(), "the manifest check failed:\n{stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        summary["policy"], "openpi://policy-server:8000",
        "{summary}"
    );
    assert_eq!(summary["scripts"], 3, "{summary}");
}
