//! Grounding is deterministic: the plan of every example and of every built-in skill is an
//! insta snapshot (core operations, target poses, IK solutions, waypoint counts, timing).

use std::path::Path;

use vlamotor::check::input::detect_form;
use vlamotor::check::{CheckOptions, check_text};
use vlamotor::exec::belief::Belief;
use vlamotor::exec::{Interpreter, KinematicBackend, RunTrace};
use vlamotor::robot::Robot;
use vlamotor::scene::Scene;
use vlamotor::skills::Registry;

fn ground(text: &str, name: &str, scene: &Scene, registry: &Registry) -> RunTrace {
    let options = CheckOptions {
        scene: Some(scene),
        ..CheckOptions::default()
    };
    let report = check_text(text, detect_form(name, text), registry, &options);
    let program = report
        .program
        .unwrap_or_else(|| panic!("{name} does not check: {:#?}", report.diagnostics));
    let robot = Robot::panda();
    let q = nalgebra::DVector::from_row_slice(&scene.robot.start_joints());
    let backend = KinematicBackend::new(
        robot.clone(),
        q,
        Belief::from_scene(scene).objects.into_values().collect(),
    );
    Interpreter::new(registry, scene, robot, backend).run(&program)
}

#[test]
fn every_example_grounds() {
    let registry = Registry::builtin();
    insta::glob!("../examples", "*/*.repair", |path| {
        let dir = path.parent().unwrap();
        let scene_path = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.to_string_lossy().ends_with(".scene.json"))
            .unwrap();
        let scene = Scene::from_path(&scene_path).unwrap();
        let text = std::fs::read_to_string(path).unwrap();
        let trace = ground(&text, &path.display().to_string(), &scene, &registry);
        assert!(
            trace.error.is_none(),
            "{}: {:?}",
            path.display(),
            trace.error
        );
        insta::assert_json_snapshot!(trace);
    });
}

/// A program that exercises each built-in skill, with what it needs before it.
const SKILL_PROGRAMS: &[(&str, &str)] = &[
    ("relocalize_object", "relocalize_object(coke_can)"),
    ("relocalize_target", "relocalize_target(blue_plate)"),
    (
        "recenter_grasp_point",
        "recenter_grasp_point(red_cube)\nmove_to_pregrasp(red_cube)",
    ),
    ("estimate_target_region", "estimate_target_region(basket)"),
    (
        "move_to_pregrasp",
        "move_to_pregrasp(coke_can, clearance: 12 cm)",
    ),
    (
        "move_to_preplace",
        "retry_grasp(red_cube)\nmove_to_preplace(blue_plate)",
    ),
    (
        "adjust_end_effector_pose",
        "adjust_end_effector_pose(dx: 2 cm, dz: -5 cm, dyaw: 20 deg)",
    ),
    (
        "change_approach_direction",
        "change_approach_direction(coke_can, front)\nmove_to_pregrasp(coke_can)",
    ),
    (
        "align_with_object_axis",
        "move_to_pregrasp(red_cube)\nalign_with_object_axis(red_cube)",
    ),
    (
        "align_with_target_axis",
        "retry_grasp(red_cube)\nmove_to_preplace(basket)\nalign_with_target_axis(basket)",
    ),
    ("retry_grasp", "retry_grasp(red_cube, lift: 12 cm)"),
    (
        "change_gripper_width",
        "change_gripper_width(7 cm)\nmove_to_pregrasp(red_cube)",
    ),
    (
        "stabilize_grasp",
        "retry_grasp(red_cube)\nstabilize_grasp(red_cube)",
    ),
    (
        "place_with_offset",
        "retry_grasp(red_cube)\nplace_with_offset(blue_plate, dy: -1 cm)",
    ),
    (
        "release_object",
        "retry_grasp(red_cube)\nplace_with_offset(blue_plate)\nrelease_object()",
    ),
    ("verify_success", "verify_success(red_cube, kind: pick_up)"),
];

#[test]
fn every_builtin_skill_grounds() {
    let registry = Registry::builtin();
    let scene = Scene::from_path(Path::new("tests/corpus/scene.json")).unwrap();
    let names: Vec<&str> = SKILL_PROGRAMS.iter().map(|(n, _)| *n).collect();
    for def in registry.iter() {
        assert!(
            names.contains(&def.name.as_str()),
            "no grounding test for `{}`",
            def.name
        );
    }
    for (name, text) in SKILL_PROGRAMS {
        let trace = ground(text, "skill.repair", &scene, &registry);
        assert!(trace.error.is_none(), "{name}: {:?}", trace.error);
        insta::assert_json_snapshot!(format!("skill_{name}"), trace);
    }
}

#[test]
fn failures_come_back_as_error_signals() {
    let registry = Registry::builtin();
    let scene = Scene::from_path(Path::new("tests/corpus/scene.json")).unwrap();
    // A width narrower than the can makes the grasp land on it.
    let t = ground(
        "change_gripper_width(4 cm)\nretry_grasp(coke_can)\n",
        "p.repair",
        &scene,
        &registry,
    );
    let e = t.error.expect("narrow grasp fails");
    assert_eq!(
        (e.kind.as_str(), e.step),
        ("grasp-missed", 2),
        "{}",
        e.message
    );
    assert!(e.message.contains("6.6 cm wide"), "{}", e.message);
    // The opening as it was when the fingers came down, not after they closed.
    assert!(e.message.contains("open 4.0 cm"), "{}", e.message);
    // A target out of reach has no IK solution.
    let t = ground(
        "adjust_end_effector_pose(dx: 20 cm, dz: 20 cm)\nadjust_end_effector_pose(dx: 20 cm)\nadjust_end_effector_pose(dx: 20 cm)\nadjust_end_effector_pose(dx: 20 cm)\n",
        "p.repair",
        &scene,
        &registry,
    );
    let e = t.error.expect("out of reach fails");
    assert!(
        matches!(e.kind.as_str(), "ik-unreachable" | "no-path"),
        "{e:?}"
    );
    assert_eq!(
        t.steps.last().map(|s| s.status),
        Some(vlamotor::exec::StepStatus::Skipped)
            .filter(|_| e.step < 4)
            .or(Some(vlamotor::exec::StepStatus::Failed))
    );
}
