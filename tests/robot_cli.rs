//! The `robot`, `plan` and `bench` commands, run as a user would.

use std::process::Command;

fn vlamotor(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_vlamotor"))
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .expect("run vlamotor");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

const READY: &str = "0,-0.7853981634,0,-2.3561944902,0,1.5707963268,0.7853981634";

#[test]
fn fk_json_gives_the_reference_tcp() {
    let (code, out, err) = vlamotor(&["robot", "fk", "--joints", READY, "--format", "json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let p = &v["tip"]["position"];
    assert!((p[0].as_f64().unwrap() - 0.3069).abs() < 1e-4);
    assert!((p[2].as_f64().unwrap() - 0.4869).abs() < 1e-4);
    assert_eq!(v["tip_link"], "panda_hand_tcp");
    assert!(v["links"].as_array().unwrap().len() >= 12);
}

#[test]
fn ik_solves_and_reports_unreachable_poses() {
    let (code, out, _) = vlamotor(&[
        "robot",
        "ik",
        "--pose",
        "0.4,0.1,0.3,1,0,0,0",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["ok"], true);
    assert_eq!(v["solutions"][0]["joints"].as_array().unwrap().len(), 7);
    let (code, out, _) = vlamotor(&[
        "robot",
        "ik",
        "--pose",
        "2,0,0.3,1,0,0,0",
        "--format",
        "json",
    ]);
    assert_eq!(code, 1);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["error"]["code"], "ik-unreachable");
    assert!(v["error"]["residual"]["position"].as_f64().unwrap() > 0.5);
}

#[test]
fn a_huge_quaternion_is_normalised_not_overflowed() {
    // 1e200 squared overflows: a naive norm is infinite and the rotation collapses to zero.
    let (code, out, err) = vlamotor(&[
        "robot",
        "ik",
        "--pose",
        "0.4,0.1,0.3,1e200,1e200,0,0",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let solution = &v["solutions"][0];
    assert!(solution["orientation_error"].as_f64().unwrap() < 1e-6);
    let joints: Vec<String> = solution["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j.as_f64().unwrap().to_string())
        .collect();
    // The joints found reach the pose asked for: (0.7071, 0.7071, 0, 0) up to sign.
    let (code, out, err) = vlamotor(&[
        "robot",
        "fk",
        "--joints",
        &joints.join(","),
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let p: Vec<f64> = v["tip"]["position"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    for (got, want) in p.iter().zip([0.4, 0.1, 0.3]) {
        assert!((got - want).abs() < 1e-4, "{p:?}");
    }
    let q: Vec<f64> = v["tip"]["quaternion"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let dot = (q[0] * h + q[1] * h).abs();
    assert!((dot - 1.0).abs() < 1e-4, "{q:?}");
}

#[test]
fn poses_that_name_no_orientation_are_refused_everywhere() {
    let dir = std::env::temp_dir().join(format!("vlamotor-badpose-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("empty.scene.json");
    std::fs::write(&scene, r#"{"format": 1, "objects": []}"#).unwrap();
    let scene = scene.to_str().unwrap();
    for pose in [
        "0.4,0.1,0.3,0,0,0,0",
        "0.4,0.1,0.3,1e-12,0,0,0",
        "0.4,0.1,0.3,nan,0,0,1",
        "0.4,0.1,0.3,0,inf,0,1",
        "0.4,0.1,0.3,0,0,-inf,0",
    ] {
        let (code, _, err) = vlamotor(&["robot", "ik", "--pose", pose]);
        assert_eq!(code, 2, "ik {pose}: {err}");
        assert!(err.contains("--pose") && !err.contains("panicked"), "{err}");
        let to = format!("pose:{pose}");
        let (code, out, err) = vlamotor(&["plan", "--scene", scene, "--to", &to]);
        assert_eq!(code, 2, "plan {pose}: {err}\n{out}");
        assert!(err.contains("--to") && !err.contains("panicked"), "{err}");
    }
}

#[test]
fn bad_input_is_a_usage_error_not_a_panic() {
    for args in [
        vec!["robot", "fk", "--joints", "0,nan,0,0,0,0,0"],
        vec!["robot", "fk", "--joints", "0,0,0"],
        vec!["robot", "fk", "--joints", "0,0,0,0,0,0,0"], // joint 4 limit is [-3.07, -0.07]
        vec!["robot", "ik", "--pose", "0.4,0.1,0.3,0,0,0,0"],
        vec!["robot", "ik", "--pose", "0.4,0.1,inf,1,0,0,0"],
        vec![
            "robot",
            "fk",
            "--joints",
            READY,
            "--urdf",
            "/nonexistent.urdf",
        ],
    ] {
        let (code, _, err) = vlamotor(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn plan_prints_a_collision_free_path() {
    let dir = std::env::temp_dir().join(format!("vlamotor-plan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("wall.scene.json");
    std::fs::write(
        &scene,
        r#"{"format": 1, "objects": [
            {"id": "wall", "kind": "wall", "fixed": true, "shape": {"box": {"size": [0.4, 0.02, 0.5]}},
             "pose": {"position": [0.5, 0.0, 0.25]}}]}"#,
    )
    .unwrap();
    let scene = scene.to_str().unwrap();
    let (code, out, err) = vlamotor(&[
        "plan",
        "--scene",
        scene,
        "--to",
        "pose:0.45,-0.3,0.15,1,0,0,0",
    ]);
    assert_eq!(code, 0, "{err}\n{out}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["collision_free"], true);
    assert!(v["duration_s"].as_f64().unwrap() > 0.0);
    assert!(v["waypoints"].as_array().unwrap().len() >= 2);
    // Through the wall's middle: the goal pose itself collides.
    let (code, out, _) = vlamotor(&["plan", "--scene", scene, "--to", "pose:0.5,0.0,0.3,1,0,0,0"]);
    assert_eq!(code, 1);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["error"]["code"], "collision");
}

#[test]
fn bench_ik_json_has_the_summary_fields() {
    let (code, out, err) = vlamotor(&["bench", "ik", "--n", "200", "--format", "json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for key in ["success_rate", "mean_us", "median_us", "n"] {
        assert!(v.get(key).is_some(), "{key}");
    }
    assert_eq!(v["n"], 200);
}
