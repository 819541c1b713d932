//! Programs run in physics: every example succeeds in its scene, held objects stay in the
//! hand (or slip out when friction cannot carry them), and variants fail for the right
//! reason with the right error signal.

mod cli_support;

use std::path::Path;

use base64::Engine as _;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use vlamotor::check::input::detect_form;
use vlamotor::check::{CheckOptions, check_text};
use vlamotor::exec::frames::{Filmer, Moment, Viewpoint, frame_samples};
use vlamotor::exec::physics::{SLIP_TOLERANCE, Sample};
use vlamotor::exec::run::{RunOptions, RunReport, run_program, run_program_timed};
use vlamotor::export::mcap::{CameraImage, Compression, Recording};
use vlamotor::render::{CameraView, PinholeCamera, RenderOptions, RgbImage};
use vlamotor::robot::Robot;
use vlamotor::scene::Scene;
use vlamotor::sim::catalog::object;
use vlamotor::skills::Registry;

fn run(text: &str, scene_path: &str) -> RunReport {
    let scene = Scene::from_path(Path::new(scene_path)).unwrap();
    run_in(text, &scene, &RunOptions::default())
}

fn run_in(text: &str, scene: &Scene, run_options: &RunOptions) -> RunReport {
    let registry = Registry::builtin();
    let options = CheckOptions {
        scene: Some(scene),
        ..CheckOptions::default()
    };
    let report = check_text(text, detect_form("p.repair", text), &registry, &options);
    let program = report
        .program
        .unwrap_or_else(|| panic!("does not check: {:#?}", report.diagnostics));
    run_program(&program, scene, &registry, run_options).unwrap()
}

/// A scene with one catalog object, `thing`, on the table in front of the robot.
fn one_object(kind: &str, yaw: f64) -> Scene {
    let thing = object(kind)
        .unwrap_or_else(|| panic!("{kind} in catalog"))
        .scene_object("thing", [0.5, 0.0], yaw, 0.0);
    Scene::with_objects(vec![thing])
}

/// Position of `thing` in the TCP frame at a recorded sample.
fn thing_in_tcp(s: &Sample) -> Vector3<f64> {
    let (_, p, _) = s
        .objects
        .iter()
        .find(|(id, _, _)| id == "thing")
        .expect("thing recorded");
    let [x, y, z, w] = s.ee_quaternion;
    let ee = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
    ee.inverse() * (Vector3::from(*p) - Vector3::from(s.ee_position))
}

fn kind(r: &RunReport) -> Option<&'static str> {
    r.feedback.as_ref().map(|f| f.error_signal.kind.as_str())
}

#[test]
fn every_example_succeeds_in_physics() {
    for (program, scene) in [
        (
            "examples/pick_up/missed_cube.repair",
            "examples/pick_up/cube.scene.json",
        ),
        (
            "examples/move_to/sponge_near_bowl.repair",
            "examples/move_to/sponge_near_bowl.scene.json",
        ),
        (
            "examples/put_on/slipped_can.repair",
            "examples/put_on/coke_can_on_plate.scene.json",
        ),
        (
            "examples/put_into/cube_into_basket.repair",
            "examples/put_into/cube_into_basket.scene.json",
        ),
    ] {
        let r = run(&std::fs::read_to_string(program).unwrap(), scene);
        assert!(r.success, "{program}: {:?}\n{:?}", r.feedback, r.checker);
        let c = r.checker.as_ref().unwrap();
        assert!(
            c.success_final && c.success_any && c.predicates.iter().all(|p| p.holds),
            "{program}: {c:?}"
        );
    }
}

#[test]
fn too_narrow_a_grasp_is_missed() {
    let r = run(
        "task pick_up(coke_can)\nchange_gripper_width(4 cm)\nmove_to_pregrasp(coke_can)\nretry_grasp(coke_can)\n",
        "examples/put_on/coke_can_on_plate.scene.json",
    );
    assert!(!r.success);
    assert_eq!(kind(&r), Some("grasp-missed"), "{:?}", r.feedback);
}

#[test]
fn release_far_from_the_plate_is_misaligned_with_the_offset() {
    let r = run(
        "task put_on(coke_can, blue_plate)\nmove_to_pregrasp(coke_can)\nretry_grasp(coke_can)\nmove_to_preplace(blue_plate, clearance: 2 cm)\nadjust_end_effector_pose(dx: -15 cm)\nrelease_object()\n",
        "examples/put_on/coke_can_on_plate.scene.json",
    );
    assert_eq!(kind(&r), Some("placement-misaligned"), "{:?}", r.feedback);
    let offset = r
        .feedback
        .as_ref()
        .unwrap()
        .state_deviation
        .target_offset
        .unwrap();
    assert!(
        offset[0] < -0.1,
        "the can is about 15 cm short of the plate: {offset:?}"
    );
}

#[test]
fn unreachable_target_is_reported() {
    let r = run(
        "adjust_end_effector_pose(dx: 20 cm, dz: 20 cm)\nadjust_end_effector_pose(dx: 20 cm)\nadjust_end_effector_pose(dx: 20 cm)\n",
        "examples/pick_up/cube.scene.json",
    );
    assert!(
        matches!(kind(&r), Some("ik-unreachable" | "no-path")),
        "{:?}",
        r.feedback
    );
}

#[test]
fn can_cube_and_sphere_are_lifted_10_cm_and_held_1_s_without_slipping() {
    for (kind, yaw) in [("can", 0.0), ("cube", 0.3), ("sphere", 0.0)] {
        let r = run_in(
            "task pick_up(thing)\nmove_to_pregrasp(thing)\nretry_grasp(thing, lift: 10 cm)\nstabilize_grasp(thing, settle: 1 s)\n",
            &one_object(kind, yaw),
            &RunOptions {
                record_period: Some(1.0 / 60.0),
                ..RunOptions::default()
            },
        );
        assert!(r.success, "{kind}: {:?}", r.feedback);
        // The grasp is the lowest the hand goes; the lift starts after its last sample there.
        // From then on the object must stay where the fingers closed on it, against the hand.
        let s = &r.samples;
        let low = s
            .iter()
            .map(|x| x.ee_position[2])
            .fold(f64::INFINITY, f64::min);
        let grasp = s
            .iter()
            .rposition(|x| x.ee_position[2] < low + 5e-4)
            .unwrap();
        let top = s[grasp..]
            .iter()
            .position(|x| x.ee_position[2] > low + 0.0999)
            .map(|i| grasp + i)
            .unwrap_or_else(|| panic!("{kind}: the hand never rose 10 cm"));
        let held = thing_in_tcp(&s[grasp]);
        let slip = s[grasp..]
            .iter()
            .map(|x| (thing_in_tcp(x) - held).norm())
            .fold(0.0, f64::max);
        let z = |x: &Sample| x.objects.iter().find(|o| o.0 == "thing").unwrap().1[2];
        let lift = z(s.last().unwrap()) - z(&s[grasp]);
        let hold = s.last().unwrap().time - s[top].time;
        eprintln!(
            "{kind}: slip {:.2} mm over a {:.1} mm lift and {hold:.2} s held",
            slip * 1e3,
            lift * 1e3
        );
        assert!(
            slip <= SLIP_TOLERANCE,
            "{kind} slipped {:.1} mm",
            slip * 1e3
        );
        assert!(lift > 0.095, "{kind} rose only {:.1} mm", lift * 1e3);
        assert!(hold >= 1.0, "{kind} held only {hold:.2} s");
    }
}

#[test]
fn timings_count_the_steps_the_world_took() {
    // The count comes from the world's step counter, so it agrees with the saved states'
    // `steps` both from the scene's start and from a restored state (whose counter does not
    // start at zero).
    let scene = Scene::from_path(Path::new("examples/pick_up/cube.scene.json")).unwrap();
    let registry = Registry::builtin();
    let text = "task pick_up(red_cube)\nmove_to_pregrasp(red_cube)\n";
    let options = CheckOptions {
        scene: Some(&scene),
        ..CheckOptions::default()
    };
    let program = check_text(text, detect_form("p.repair", text), &registry, &options)
        .program
        .expect("checks");
    let (first, t1) =
        run_program_timed(&program, &scene, &registry, &RunOptions::default()).unwrap();
    assert!(t1.steps > 0);
    assert_eq!(t1.steps, first.final_state.steps);
    let continued = RunOptions {
        from_state: Some(first.final_state.clone()),
        ..RunOptions::default()
    };
    let (second, t2) = run_program_timed(&program, &scene, &registry, &continued).unwrap();
    assert!(t2.steps > 0);
    assert_eq!(t2.steps, second.final_state.steps - first.final_state.steps);
    for t in [t1, t2] {
        assert!(
            (t.steps as f64 - t.simulated_s * 240.0).abs() < 1e-6,
            "{t:?}"
        );
    }
}

#[test]
fn low_friction_object_slips() {
    // 0.125 kg weighs 1.23 N; two pads at 20 N with μ 1.1 × 0.02 carry at most 0.88 N, so
    // the cube slides out of the fingers as soon as the lift starts.
    let r = run(
        "task pick_up(red_cube)\nmove_to_pregrasp(red_cube)\nretry_grasp(red_cube)\nstabilize_grasp(red_cube, settle: 2 s)\n",
        "tests/data/run/slippery_cube.scene.json",
    );
    let f = r.feedback.as_ref().expect("the run fails");
    eprintln!("{:?}", f.error_signal);
    assert_eq!(kind(&r), Some("grasp-slipped"), "{f:?}");
    assert_eq!(
        f.error_signal.step, 2,
        "during the lift of retry_grasp: {f:?}"
    );
}

#[test]
fn motion_is_routed_around_an_obstacle() {
    // Problem 17 of benches/problems/tabletop_plan.json: the straight joint move is blocked.
    let r = run(
        "task pick_up(target)\nmove_to_pregrasp(target)\nretry_grasp(target)\n",
        "tests/data/run/pregrasp_behind_obstacles.scene.json",
    );
    assert!(r.success, "{:?} {:?}", r.feedback, r.steps);
    let pregrasp = &r.steps[0].ops[1];
    assert!(
        pregrasp.waypoints.unwrap_or(0) > 2,
        "the planner had to go around: {pregrasp:?}"
    );
}

#[test]
fn a_recording_reads_back_as_mcap() {
    let registry = Registry::builtin();
    let scene = Scene::from_path(Path::new("examples/pick_up/cube.scene.json")).unwrap();
    let text = "task pick_up(red_cube)\nmove_to_pregrasp(red_cube)\nretry_grasp(red_cube)\n";
    let report = check_text(
        text,
        detect_form("p.repair", text),
        &registry,
        &CheckOptions {
            scene: Some(&scene),
            ..CheckOptions::default()
        },
    );
    let program = report.program.unwrap();
    let r = run_program(
        &program,
        &scene,
        &registry,
        &RunOptions {
            record_period: Some(1.0 / 30.0),
            ..RunOptions::default()
        },
    )
    .unwrap();
    assert!(r.samples.len() > 30, "{}", r.samples.len());
    // Three camera frames, rendered from samples as `vlamotor run --record` does.
    let camera = PinholeCamera::view(CameraView::Front, &scene, 48, 32).unwrap();
    let filmer = Filmer::new(
        &scene,
        Some(Robot::panda()),
        Viewpoint::Fixed(camera),
        RenderOptions::default(),
    );
    let images: Vec<CameraImage> = frame_samples(&r.samples, 1.0)
        .into_iter()
        .take(3)
        .map(|s| CameraImage {
            time: s.time,
            png: filmer
                .frame(&Moment::from_sample(s))
                .unwrap()
                .rgb
                .to_png()
                .unwrap(),
            camera_pose: ([1.3, 0.0, 0.8], [0.0, 0.0, 0.0, 1.0]),
        })
        .collect();
    assert_eq!(images.len(), 3);
    let robot = Robot::panda();
    let recording = Recording {
        samples: &r.samples,
        steps: &r.steps,
        scene: &scene,
        robot: &robot,
        images: &images,
        camera_frame: "camera",
    };
    let bytes = vlamotor::export::mcap::encode(&recording, Compression::None).unwrap();
    let zstd = vlamotor::export::mcap::encode(&recording, Compression::Zstd).unwrap();
    assert!(zstd.len() < bytes.len(), "{} ≥ {}", zstd.len(), bytes.len());
    assert!(
        cli_support::mcap_messages(&zstd) == cli_support::mcap_messages(&bytes),
        "zstd changed the messages"
    );
    let mut topics = std::collections::BTreeMap::<String, usize>::new();
    let mut last_time = 0;
    let mut camera_poses = 0;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        *topics.entry(message.channel.topic.clone()).or_default() += 1;
        assert!(message.log_time >= last_time, "messages are in time order");
        last_time = message.log_time;
        let v: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
        match message.channel.topic.as_str() {
            "/tf" => {
                let frames: Vec<&str> = v["transforms"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|t| t["child_frame_id"].as_str().unwrap())
                    .collect();
                if frames == ["camera"] {
                    // The camera's pose, at an image's time.
                    camera_poses += 1;
                    assert_eq!(v["transforms"][0]["translation"]["x"], 1.3);
                } else {
                    assert!(frames.contains(&"end_effector") && frames.contains(&"red_cube"));
                    for link in &robot.chain().links {
                        assert!(frames.contains(&link.name.as_str()), "{}", link.name);
                    }
                }
            }
            "/camera/image" => {
                let schema = message.channel.schema.as_ref().unwrap();
                assert_eq!(schema.name, "foxglove.CompressedImage");
                assert_eq!(v["format"], "png");
                let png = base64::engine::general_purpose::STANDARD
                    .decode(v["data"].as_str().unwrap())
                    .unwrap();
                let image = RgbImage::from_png(&png).unwrap();
                assert_eq!((image.width, image.height), (48, 32));
            }
            "/steps" => {
                // Stamped at the step's end, which the report also gives.
                let step = v["step"].as_u64().unwrap() as usize;
                let end = r.steps[step - 1].end_time_s;
                assert!((message.log_time as f64 * 1e-9 - end).abs() < 1e-6);
            }
            _ => {}
        }
    }
    assert_eq!(topics["/tf"], r.samples.len() + images.len());
    assert_eq!(camera_poses, images.len());
    assert_eq!(topics["/joint_states"], r.samples.len());
    assert_eq!(topics["/camera/image"], 3);
    assert_eq!(topics["/steps"], 2);
    assert_eq!(topics["/scene"], 1);
    python_checks_recordings(&bytes, &zstd, &scene, &robot, r.samples.len());
}

/// The Python `mcap` reader (what Foxglove users script with) reads the plain and the zstd
/// recording alike: a link tree to `world` at every sample, and a scene of the table, every
/// object and the arm. CI installs it (`.ci/requirements.txt`) and sets
/// `VLAMOTOR_REQUIRE_PYTHON`, so there a missing reader fails the test instead of skipping it.
fn python_checks_recordings(
    plain: &[u8],
    zstd: &[u8],
    scene: &Scene,
    robot: &Robot,
    samples: usize,
) {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("plain.mcap"), dir.path().join("zstd.mcap"));
    std::fs::write(&a, plain).unwrap();
    std::fs::write(&b, zstd).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_mcap.py");
    let required = std::env::var_os("VLAMOTOR_REQUIRE_PYTHON").is_some();
    let out = match std::process::Command::new("python3")
        .arg(&script)
        .args([&a, &b])
        .output()
    {
        Ok(out) => out,
        Err(e) => {
            assert!(!required, "python3 is required here: {e}");
            eprintln!("skipping the Python mcap check: no python3 ({e})");
            return;
        }
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(3) {
        assert!(
            !required,
            "the Python mcap reader is required here: {stderr}"
        );
        eprintln!("skipping the Python mcap check: {stderr}");
        return;
    }
    assert!(
        out.status.success(),
        "the Python mcap check failed:\n{stderr}"
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["tf_samples"], samples);
    // The links hang in their URDF parents, the root in `world`.
    let links = &robot.chain().links;
    let frames = &summary["frames"];
    for link in links {
        let parent = link.parent.map_or("world", |p| links[p].name.as_str());
        assert_eq!(frames[&link.name], parent, "{}", link.name);
    }
    assert_eq!(frames["panda_leftfinger"], "panda_hand");
    let entities = &summary["entities"];
    assert_eq!(entities["table"]["frame_id"], "world");
    assert_eq!(entities["table"]["cubes"], 1);
    for object in &scene.objects {
        let entity = &entities[format!("object/{}", object.id)];
        assert_eq!(entity["frame_id"], object.id.as_str());
        assert_eq!(entity["frame_locked"], true);
    }
    // Every link with collision shapes, capsules as a cylinder and two spheres.
    let shaped: std::collections::BTreeSet<usize> =
        robot.geometry().iter().map(|g| g.link).collect();
    assert!(shaped.len() >= 9, "{shaped:?}");
    for &k in &shaped {
        let entity = &entities[format!("robot/{}", links[k].name)];
        assert_eq!(entity["frame_id"], links[k].name.as_str());
        assert_eq!(entity["frame_locked"], true);
    }
    assert!(entities["robot/panda_link1"]["cylinders"].as_u64() >= Some(1));
    assert!(entities["robot/panda_link1"]["spheres"].as_u64() >= Some(2));
    assert_eq!(
        entities.as_object().unwrap().len(),
        1 + scene.objects.len() + shaped.len()
    );
}

/// The error signal and the state deviation go to the model together: for every kind a run
/// can end with, they must not contradict each other (`Feedback::contradiction`).
#[test]
fn error_signals_agree_with_the_state_deviation() {
    let plate = "examples/put_on/coke_can_on_plate.scene.json";
    let cases: [(&str, &str, &[&str]); 8] = [
        // The fingers land on the can: the hand must not be left holding it.
        (
            "task pick_up(coke_can)\nchange_gripper_width(4 cm)\nmove_to_pregrasp(coke_can)\nretry_grasp(coke_can)\n",
            plate,
            &["grasp-missed"],
        ),
        (
            "task put_on(coke_can, blue_plate)\nchange_gripper_width(4 cm)\nmove_to_pregrasp(coke_can)\nretry_grasp(coke_can)\n",
            plate,
            &["grasp-missed"],
        ),
        // Released 15 cm short of the plate.
        (
            "task put_on(coke_can, blue_plate)\nmove_to_pregrasp(coke_can)\nretry_grasp(coke_can)\nmove_to_preplace(blue_plate, clearance: 2 cm)\nadjust_end_effector_pose(dx: -15 cm)\nrelease_object()\n",
            plate,
            &["placement-misaligned"],
        ),
        // Never grasps: nothing was placed, so not misaligned.
        (
            "task put_on(coke_can, blue_plate)\nrelocalize_object(coke_can)\n",
            plate,
            &["task-not-met"],
        ),
        (
            "task put_on(coke_can, blue_plate)\nmove_to_pregrasp(coke_can)\n",
            plate,
            &["task-not-met"],
        ),
        // Carried to the plate but never released: still in the hand.
        (
            "task put_on(coke_can, blue_plate)\nmove_to_pregrasp(coke_can)\nretry_grasp(coke_can)\nmove_to_preplace(blue_plate)\n",
            plate,
            &["task-not-met"],
        ),
        (
            "task pick_up(red_cube)\nmove_to_pregrasp(red_cube)\nretry_grasp(red_cube)\nstabilize_grasp(red_cube, settle: 2 s)\n",
            "tests/data/run/slippery_cube.scene.json",
            &["grasp-slipped"],
        ),
        (
            "adjust_end_effector_pose(dx: 20 cm, dz: 20 cm)\nadjust_end_effector_pose(dx: 20 cm)\nadjust_end_effector_pose(dx: 20 cm)\n",
            "examples/pick_up/cube.scene.json",
            &["ik-unreachable", "no-path"],
        ),
    ];
    for (program, scene, kinds) in cases {
        let r = run(program, scene);
        let f = r
            .feedback
            .as_ref()
            .unwrap_or_else(|| panic!("{program}: the run should fail"));
        assert!(
            kinds.contains(&f.error_signal.kind.as_str()),
            "{program}: {:?}",
            f.error_signal
        );
        assert_eq!(f.contradiction(), None, "{program}: {f:?}");
        if f.error_signal.kind.as_str() == "grasp-missed" {
            assert!(!f.state_deviation.grasped, "{program}: {f:?}");
        }
    }
}
