//! Every command that reads a scene checks its plausibility with the one library check
//! (`sim::checks::scene_warnings`): objects inside each other, floating, sunk, off the table
//! and out of reach are warnings (listed on stderr for people, in `scene_warnings` in JSON);
//! a deep overlap or an object under the table is an error that `run`, `ground` and `test`
//! refuse and that fails `check`.

mod cli_support;

use std::path::{Path, PathBuf};

use cli_support::{json, stderr, temp_dir, vlamotor};
use serde_json::{Value, json};

const PROGRAM: &str = "examples/pick_up/missed_cube.repair";

fn cube(id: &str, position: [f64; 3]) -> Value {
    json!({"id": id, "kind": "cube", "shape": {"box": {"size": [0.05, 0.05, 0.05]}},
           "pose": {"position": position}, "color": [0.5, 0.5, 0.5], "mass": 0.1, "friction": 0.8})
}

/// The pick-up example's scene with `extra` objects added, written into a scratch folder.
fn scene_with(name: &str, extra: Vec<Value>) -> PathBuf {
    let dir = temp_dir("scene_checks", name);
    let text = std::fs::read_to_string("examples/pick_up/cube.scene.json").unwrap();
    let mut value: Value = serde_json::from_str(&text).unwrap();
    value["objects"].as_array_mut().unwrap().extend(extra);
    let path = dir.join("scene.scene.json");
    std::fs::write(&path, value.to_string()).unwrap();
    path
}

/// One object per kind of warning, none of them an error.
fn every_warning() -> Vec<Value> {
    vec![
        // A few mm into the red cube at (0.5, 0, 0.025), turned 0.3 rad: a shallow overlap.
        cube("touching", [0.5, 0.052, 0.025]),
        cube("floating", [0.3, -0.3, 0.06]),
        cube("sunk", [0.3, 0.3, 0.01]),
        cube("off_table", [0.5, 0.9, 0.025]),
        cube("far", [0.4, -0.77, 0.025]),
    ]
}

const CODES: [&str; 5] = [
    "scene-overlap",
    "scene-floating",
    "scene-sunk",
    "scene-off-table",
    "scene-out-of-reach",
];

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn codes(v: &Value) -> Vec<(String, String)> {
    v["scene_warnings"]
        .as_array()
        .unwrap_or_else(|| panic!("no scene_warnings in {v}"))
        .iter()
        .map(|w| {
            (
                w["code"].as_str().unwrap().to_string(),
                w["severity"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

fn assert_every_warning(name: &str, found: &[(String, String)]) {
    for code in CODES {
        assert!(
            found.iter().any(|(c, sev)| c == code && sev == "warning"),
            "{name}: {code} missing in {found:?}"
        );
    }
    assert!(
        found.iter().all(|(_, sev)| sev == "warning"),
        "{name}: {found:?}"
    );
}

#[test]
fn check_render_ground_and_run_list_every_warning() {
    let scene = scene_with("warnings", every_warning());
    let png = s(&scene.with_file_name("x.png"));
    let commands: [(&str, Vec<&str>); 4] = [
        ("check", vec!["check", PROGRAM, "--scene"]),
        (
            "render",
            vec![
                "render", "-o", &png, "--width", "32", "--height", "24", "--scene",
            ],
        ),
        ("ground", vec!["ground", PROGRAM, "--scene"]),
        ("run", vec!["run", PROGRAM, "--scene"]),
    ];
    let path = s(&scene);
    for (name, mut args) in commands {
        args.push(&path);
        // Human: one line per finding on stderr, with its code.
        let out = vlamotor(&args);
        let err = stderr(&out);
        assert!(
            matches!(out.status.code(), Some(0) | Some(1)),
            "{name}: {err}"
        );
        for code in CODES {
            assert!(err.contains(&format!("warning[{code}]")), "{name}: {err}");
        }
        // JSON: the same findings in `scene_warnings` (`ground` prints JSON only).
        if name != "ground" {
            args.extend(["--format", "json"]);
        }
        let out = vlamotor(&args);
        assert_every_warning(name, &codes(&json(&out)));
    }
}

#[test]
fn a_deep_overlap_or_an_object_under_the_table_is_refused() {
    let deep = scene_with("deep", vec![cube("inside", [0.51, 0.0, 0.025])]);
    let under = scene_with("under", vec![cube("under", [0.3, 0.3, -0.01])]);
    for (scene, code) in [(&deep, "scene-overlap"), (&under, "scene-sunk")] {
        let path = s(scene);
        for args in [
            vec!["run", PROGRAM, "--scene", &path],
            vec!["ground", PROGRAM, "--scene", &path],
        ] {
            let out = vlamotor(&args);
            assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
            let err = stderr(&out);
            assert!(
                err.contains("cannot mean anything") && err.contains(code),
                "{err}"
            );
            assert!(out.stdout.is_empty(), "{args:?}");
        }
        // `check` lists it as an error and fails; `render` still draws it.
        let out = vlamotor(&["check", PROGRAM, "--scene", &path, "--format", "json"]);
        assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
        let v = json(&out);
        assert_eq!(v["ok"], json!(false));
        assert!(
            codes(&v).contains(&(code.to_string(), "error".to_string())),
            "{v}"
        );
        let out = vlamotor(&["check", PROGRAM, "--scene", &path]);
        assert_eq!(out.status.code(), Some(1));
        assert!(stderr(&out).contains(&format!("error[{code}]")));
        let png = s(&scene.with_file_name("x.png"));
        let out = vlamotor(&[
            "render", "--scene", &path, "-o", &png, "--width", "32", "--height", "24",
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
    }
}

#[test]
fn test_refuses_a_pool_with_a_meaningless_scene_before_running() {
    let dir = temp_dir("scene_checks", "pool");
    let pool = dir.join("pool");
    cli_support::generate_pool(&pool, "pick_up", 1, 3, "wide");
    let scene = std::fs::read_dir(&pool)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.to_string_lossy().ends_with(".scene.json"))
        .expect("a scene in the pool");
    let mut value: Value = serde_json::from_str(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    value["objects"][0]["pose"]["position"][2] = json!(-0.05);
    std::fs::write(&scene, value.to_string()).unwrap();
    let runs = s(&dir.join("runs"));
    let out = vlamotor(&["test", &s(&pool), "--policy", "expert", "-o", &runs]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("error[scene-sunk]") && err.contains("cannot mean anything"),
        "{err}"
    );
    assert!(!dir.join("runs").exists() || std::fs::read_dir(&runs).unwrap().next().is_none());
}
