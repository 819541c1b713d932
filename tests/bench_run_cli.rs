//! `vlamotor bench run` works and reports sane fields. No timing is asserted: test machines
//! are shared and debug builds are slow; the figures are in the README.

use std::process::Command;

#[test]
fn bench_run_reports_a_successful_single_threaded_run() {
    let o = Command::new(env!("CARGO_BIN_EXE_vlamotor"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["bench", "run", "--repetitions", "2", "--format", "json"])
        .env("NO_COLOR", "1")
        .output()
        .expect("run vlamotor");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON on stdout");
    assert_eq!(v["program"], "benches/programs/pick_and_place.repair");
    assert_eq!(v["program_steps"], 10);
    assert_eq!(v["success"], true);
    assert_eq!(v["repetitions"], 2);
    assert_eq!(v["deterministic"], true);
    let num = |key: &str| {
        v.pointer(key)
            .and_then(serde_json::Value::as_f64)
            .unwrap_or_else(|| panic!("{key} is not a number: {v}"))
    };
    let (median, p90, min, max) = (
        num("/wall_ms/median"),
        num("/wall_ms/p90"),
        num("/wall_ms/min"),
        num("/wall_ms/max"),
    );
    assert!(
        0.0 < min && min <= median && median <= p90 && p90 <= max,
        "{v}"
    );
    // Settling (up to 1 s) plus ten steps of motion: several simulated seconds at 240 Hz.
    let simulated = num("/simulated_s");
    assert!((3.0..60.0).contains(&simulated), "{simulated}");
    let steps = num("/physics_steps");
    assert!(
        (steps - simulated * 240.0).abs() <= 1.0,
        "{steps} vs {simulated}"
    );
    assert!(num("/real_time_factor") > 0.0 && num("/physics_us_per_step") > 0.0);
    let phases = ["check", "build_world", "settle", "ground", "physics"];
    let sum: f64 = phases
        .iter()
        .map(|p| num(&format!("/phases_median_ms/{p}")))
        .sum();
    assert!(
        sum > 0.0 && sum <= max * 1.05 + 1.0,
        "phases {sum} ms vs run {max} ms"
    );
    assert!(v["threading"]["note"].is_string());
    if cfg!(target_os = "linux") {
        assert_eq!(v["threading"]["threads_after"], 1, "{}", v["threading"]);
    }
}

#[test]
fn bench_run_refuses_zero_repetitions() {
    let o = Command::new(env!("CARGO_BIN_EXE_vlamotor"))
        .args(["bench", "run", "--repetitions", "0"])
        .output()
        .expect("run vlamotor");
    assert_eq!(o.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("from 1 to 10000"), "{stderr}");
}

#[test]
fn bench_run_refuses_a_huge_repetition_count_as_a_usage_error() {
    // Used to reach `Vec::with_capacity` and abort with a capacity overflow.
    for count in [
        "18446744073709551615",
        "10001",
        "99999999999999999999999",
        "-3",
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_vlamotor"))
            .args(["bench", "run", &format!("--repetitions={count}")])
            .env("NO_COLOR", "1")
            .output()
            .expect("run vlamotor");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{count}: {stderr}");
        assert!(
            stderr.contains("--repetitions") && stderr.contains("from 1 to 10000"),
            "{count}: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{count}: {stderr}");
    }
}
