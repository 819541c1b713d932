//! The scene field `robot.urdf` follows one rule everywhere: it is read relative to the scene
//! file's directory, by every command that builds a robot from a scene, and the simulator
//! refuses it with the reason. Each command runs from the crate root on a scene in a scratch
//! folder whose URDF lies beside it, so a path read relative to the working directory fails.

mod cli_support;

use std::path::{Path, PathBuf};

use cli_support::{stderr, temp_dir, vlamotor};

/// A scratch folder `scenes/` holding the cube scene with `robot.urdf` set to `urdf`, and
/// `robots/arm.urdf` (the Panda's URDF); returns the scene's path.
fn scene_with_urdf(name: &str, urdf: &str) -> PathBuf {
    let dir = temp_dir("scene_paths", name);
    std::fs::create_dir_all(dir.join("scenes")).unwrap();
    std::fs::create_dir_all(dir.join("robots")).unwrap();
    std::fs::copy("assets/panda.urdf", dir.join("robots/arm.urdf")).unwrap();
    let text = std::fs::read_to_string("examples/pick_up/cube.scene.json").unwrap();
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    value["robot"] = serde_json::json!({ "urdf": urdf });
    let scene = dir.join("scenes/cube.scene.json");
    std::fs::write(&scene, value.to_string()).unwrap();
    scene
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

const PROGRAM: &str = "examples/pick_up/missed_cube.repair";

#[test]
fn render_plan_and_ground_read_the_urdf_beside_the_scene() {
    let scene = scene_with_urdf("found", "../robots/arm.urdf");
    let png = scene.with_file_name("out.png");
    let out = vlamotor(&[
        "render",
        "--scene",
        &s(&scene),
        "--width",
        "32",
        "--height",
        "24",
        "-o",
        &s(&png),
    ]);
    assert!(out.status.success(), "render: {}", stderr(&out));
    assert!(png.exists());

    let out = vlamotor(&[
        "plan",
        "--scene",
        &s(&scene),
        "--to",
        "pose:0.5,0,0.2,1,0,0,0",
    ]);
    assert!(out.status.success(), "plan: {}", stderr(&out));

    let out = vlamotor(&["ground", PROGRAM, "--scene", &s(&scene)]);
    assert!(
        out.status.code() == Some(0) || out.status.code() == Some(1),
        "ground: {}",
        stderr(&out)
    );
    let trace: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(trace.is_object(), "{trace}");
}

#[test]
fn every_command_uses_the_urdf_it_names() {
    // A URDF that does not exist beside the scene: a command that ignored the field, or read
    // it relative to the working directory, would not notice.
    let scene = scene_with_urdf("missing", "../robots/none.urdf");
    let png = scene.with_file_name("out.png");
    let runs: [(&str, Vec<String>); 3] = [
        (
            "render",
            vec![
                "render".into(),
                "--scene".into(),
                s(&scene),
                "-o".into(),
                s(&png),
            ],
        ),
        (
            "plan",
            vec![
                "plan".into(),
                "--scene".into(),
                s(&scene),
                "--to".into(),
                "pose:0.5,0,0.2,1,0,0,0".into(),
            ],
        ),
        (
            "ground",
            vec!["ground".into(), PROGRAM.into(), "--scene".into(), s(&scene)],
        ),
    ];
    for (name, args) in runs {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = vlamotor(&args);
        assert_eq!(out.status.code(), Some(2), "{name}: {}", stderr(&out));
        // The message names the path as resolved against the scene's folder (miette wraps
        // long lines, so the folder and the file are looked for separately).
        let err = stderr(&out);
        assert!(err.contains("none.urdf"), "{name} names the path: {err}");
        assert!(err.contains("scene_paths-missing"), "{name}: {err}");
    }
}

#[test]
fn run_refuses_a_scene_with_its_own_robot_and_says_why() {
    let scene = scene_with_urdf("run", "../robots/arm.urdf");
    let out = vlamotor(&["run", PROGRAM, "--scene", &s(&scene)]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(err.contains("cannot be simulated"), "{err}");
    assert!(err.contains("Franka Hand"), "{err}");
    assert!(
        err.contains("arm.urdf") && err.contains("scene_paths-run"),
        "{err}"
    );
}
