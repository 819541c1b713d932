//! Physics behaviour of `sim::World`: grasping and holding, settling, containers,
//! determinism and saved states.

use nalgebra::{Translation3, Vector3};
use vlamotor::robot::{Ik, IkOptions, Pose, Robot};
use vlamotor::scene::{Scene, SceneObject};
use vlamotor::sim::catalog::object;
use vlamotor::sim::{SimState, World, WorldOptions};

fn scene(objects: Vec<SceneObject>) -> Scene {
    Scene::with_objects(objects)
}

fn catalog(kind: &str, id: &str, xy: [f64; 2]) -> SceneObject {
    object(kind)
        .unwrap_or_else(|| panic!("{kind} in catalog"))
        .scene_object(id, xy, 0.0, 0.0)
}

/// Joints putting the TCP at `p`, pointing down as in the ready pose.
fn top_down(robot: &Robot, seed: &[f64], p: [f64; 3]) -> Vec<f64> {
    let ready = robot.ready_pose();
    let down = robot.fk(&ready).rotation;
    let target = Pose::from_parts(Translation3::new(p[0], p[1], p[2]), down);
    let seed = vlamotor::robot::JointConfig::from_row_slice(seed);
    let sol = Ik::new(robot)
        .solve(&target, &seed, &IkOptions::default())
        .expect("reachable top-down pose");
    sol.joints.as_slice().to_vec()
}

/// Move the arm from its current joints to `q` in `seconds`, linearly in joint space.
fn move_to(world: &mut World, q: &[f64], seconds: f64) {
    let from = world.arm_joints().to_vec();
    let n = (seconds / world.dt()).round() as usize;
    for k in 1..=n {
        let s = k as f64 / n as f64;
        // Smooth start and stop, so the held object is not jerked.
        let s = s * s * (3.0 - 2.0 * s);
        let qk: Vec<f64> = from.iter().zip(q).map(|(a, b)| a + (b - a) * s).collect();
        world.set_arm_target(&qk).expect("valid joints");
        world.step();
    }
}

struct Held {
    /// Displacement of the object relative to the TCP between closing and the end, metres.
    slip: f64,
    /// Height gained by the object, metres.
    lift: f64,
    grasped_at_end: bool,
}

/// Grasp `obj` from above with the TCP at height `grasp_z`, lift 10 cm, hold 1 s. The hand's
/// collision capsule ends 2.3 cm above the TCP, so `grasp_z` is at least the object's top
/// less 2.3 cm (or the hand presses the object into the table).
fn grasp_lift_hold(mut obj: SceneObject, grasp_z: f64) -> Held {
    let xy = [obj.pose.position[0], obj.pose.position[1]];
    obj.id = "thing".into();
    let robot = Robot::panda();
    let mut world = World::new(&scene(vec![obj]), &robot, WorldOptions::default()).unwrap();
    let ready = robot.ready_pose().as_slice().to_vec();
    let above = top_down(&robot, &ready, [xy[0], xy[1], grasp_z + 0.12]);
    let at = top_down(&robot, &above, [xy[0], xy[1], grasp_z]);
    let lifted = top_down(&robot, &at, [xy[0], xy[1], grasp_z + 0.10]);
    world.reset_arm(&above).unwrap();
    world.run_for(0.2);
    move_to(&mut world, &at, 1.0);
    world.set_gripper(0.0).unwrap();
    world.run_for(0.8);
    assert!(
        world.grasped("thing"),
        "both pads should touch after closing"
    );
    let rel = |w: &World| {
        let p = w.object("thing").unwrap().position;
        Vector3::from(p) - w.ee_pose().translation.vector
    };
    let start_rel = rel(&world);
    let start_z = world.object("thing").unwrap().position[2];
    move_to(&mut world, &lifted, 1.0);
    world.run_for(1.0);
    Held {
        slip: (rel(&world) - start_rel).norm(),
        lift: world.object("thing").unwrap().position[2] - start_z,
        grasped_at_end: world.grasped("thing"),
    }
}

#[test]
fn cube_can_and_sphere_are_held_through_a_lift() {
    for (kind, z) in [("cube", 0.03), ("can", 0.10), ("sphere", 0.037)] {
        let h = grasp_lift_hold(catalog(kind, "x", [0.5, 0.0]), z);
        eprintln!(
            "{kind}: slip {:.2} mm, lift {:.1} mm",
            h.slip * 1e3,
            h.lift * 1e3
        );
        assert!(h.grasped_at_end, "{kind} dropped");
        assert!(h.slip <= 0.01, "{kind} slipped {:.1} mm", h.slip * 1e3);
        assert!(h.lift > 0.09, "{kind} rose only {:.1} mm", h.lift * 1e3);
    }
}

#[test]
fn a_slippery_cube_slides_out_of_the_grasp() {
    let mut cube = catalog("cube", "x", [0.5, 0.0]);
    cube.friction = 0.02;
    let h = grasp_lift_hold(cube, 0.03);
    eprintln!(
        "slippery: slip {:.2} mm, lift {:.1} mm",
        h.slip * 1e3,
        h.lift * 1e3
    );
    assert!(
        h.slip > 0.01,
        "a μ 0.02 cube should slip, slipped {:.1} mm",
        h.slip * 1e3
    );
}

#[test]
fn a_cube_on_the_table_stays_put() {
    let robot = Robot::panda();
    let s = scene(vec![catalog("cube", "cube", [0.45, 0.1])]);
    let mut world = World::new(&s, &robot, WorldOptions::default()).unwrap();
    let report = world.settle(2.0);
    world.run_for(2.0);
    let p = world.object("cube").unwrap().position;
    let moved = (Vector3::from(p) - Vector3::from(s.objects[0].pose.position)).norm();
    assert!(report.settled, "{report:?}");
    assert!(moved < 0.001, "moved {:.2} mm", moved * 1e3);
    assert!(world.supported("cube") && !world.lifted("cube"));
    assert!(
        world.arm_contacts().is_empty(),
        "{:?}",
        world.arm_contacts()
    );
}

#[test]
fn a_cube_dropped_into_the_basket_stays_inside() {
    let robot = Robot::panda();
    let basket = catalog("basket", "basket", [0.5, 0.0]);
    let mut cube = catalog("cube", "cube", [0.52, 0.01]);
    cube.pose.position[2] = 0.25;
    cube.pose.yaw = 0.4;
    let mut world =
        World::new(&scene(vec![basket, cube]), &robot, WorldOptions::default()).unwrap();
    world.run_for(2.0);
    let c = world.object("cube").unwrap().position;
    let b = world.object("basket").unwrap().position;
    // Inside the walls, resting on the floor (6 mm thick).
    assert!(
        (c[0] - b[0]).abs() < 0.13 - 0.006 && (c[1] - b[1]).abs() < 0.095 - 0.006,
        "{c:?}"
    );
    let floor_top = b[2] - 0.05 + 0.006;
    assert!(
        (c[2] - 0.025 - floor_top).abs() < 0.003,
        "cube bottom {:.4} floor {floor_top:.4}",
        c[2] - 0.025
    );
    let snap = world.task_snapshot();
    let cube_snap = snap.object("cube").unwrap();
    assert!(cube_snap.supported && !cube_snap.grasped);
}

fn busy_scene() -> Scene {
    let mut objects = vec![
        catalog("cube", "cube", [0.45, 0.1]),
        catalog("can", "can", [0.5, -0.12]),
        catalog("sphere", "ball", [0.35, 0.25]),
        catalog("bowl", "bowl", [0.6, 0.2]),
    ];
    objects[0].pose.position[2] += 0.03; // falls a little
    scene(objects)
}

/// Sweep the arm down and sideways through the objects with the gripper closing: contacts,
/// pushes, falls.
fn busy_run(world: &mut World, steps: usize) {
    let robot = Robot::panda();
    let ready = robot.ready_pose().as_slice().to_vec();
    let low = top_down(&robot, &ready, [0.45, -0.05, 0.03]);
    let side = top_down(&robot, &low, [0.45, 0.2, 0.03]);
    world.set_gripper(0.01).unwrap();
    let half = steps / 2;
    for k in 0..steps {
        let (a, b, u) = if k < half {
            (&ready, &low, k as f64 / half as f64)
        } else {
            (&low, &side, (k - half) as f64 / (steps - half) as f64)
        };
        let u = u * u * (3.0 - 2.0 * u);
        let q: Vec<f64> = a.iter().zip(b).map(|(x, y)| x + (y - x) * u).collect();
        world.set_arm_target(&q).unwrap();
        world.step();
    }
}

#[test]
fn the_same_scene_gives_bit_identical_poses() {
    let robot = Robot::panda();
    let s = busy_scene();
    let mut a = World::new(&s, &robot, WorldOptions::default()).unwrap();
    let mut b = World::new(&s, &robot, WorldOptions::default()).unwrap();
    busy_run(&mut a, 480);
    busy_run(&mut b, 480);
    let (sa, sb) = (a.objects(), b.objects());
    for (x, y) in sa.iter().zip(&sb) {
        for k in 0..3 {
            assert_eq!(x.position[k].to_bits(), y.position[k].to_bits(), "{}", x.id);
        }
        for k in 0..4 {
            assert_eq!(x.rotation[k].to_bits(), y.rotation[k].to_bits(), "{}", x.id);
        }
    }
    assert_eq!(a.take_events(), b.take_events());
}

#[test]
fn arm_contacts_are_reported_as_events() {
    let robot = Robot::panda();
    let mut world = World::new(&busy_scene(), &robot, WorldOptions::default()).unwrap();
    busy_run(&mut world, 480);
    let events = world.take_events();
    assert!(
        events
            .iter()
            .any(|e| e.started && e.contact.other != "table"),
        "the sweep should hit an object: {events:?}"
    );
    assert!(world.take_events().is_empty(), "events are drained");
}

#[test]
fn a_saved_state_round_trips_and_continues() {
    let robot = Robot::panda();
    let s = busy_scene();
    let mut world = World::new(&s, &robot, WorldOptions::default()).unwrap();
    busy_run(&mut world, 240);
    let state = world.snapshot();
    let json = state.to_json_string();
    let back = SimState::from_json_str(&json).unwrap();
    assert_eq!(back, state);
    let restored = World::from_state(&s, &robot, WorldOptions::default(), &back).unwrap();
    let again = restored.snapshot();
    assert_eq!(
        (again.time, again.steps, &again.arm_joints),
        (state.time, state.steps, &state.arm_joints)
    );
    assert_eq!(again.gripper, state.gripper);
    for (x, y) in again.objects.iter().zip(&state.objects) {
        // f32 storage and quaternion renormalisation: equal to a few ulps.
        let d = (Vector3::from(x.position) - Vector3::from(y.position)).norm();
        assert!(d < 1e-6 && (x.yaw - y.yaw).abs() < 1e-5, "{x:?} vs {y:?}");
    }
    assert_eq!(restored.time(), world.time());
    let mut restored = restored;
    restored.run_for(0.5);
    world.run_for(0.5);
    // Not bit-identical (rapier's contact cache is not saved), but the same physics.
    for (x, y) in world.objects().iter().zip(restored.objects()) {
        let d = (Vector3::from(x.position) - Vector3::from(y.position)).norm();
        assert!(d < 0.005, "{} differs by {d}", x.id);
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let robot = Robot::panda();
    let s = busy_scene();
    let mut world = World::new(&s, &robot, WorldOptions::default()).unwrap();
    assert!(world.set_arm_target(&[f64::NAN; 7]).is_err());
    assert!(world.set_arm_target(&[0.0; 3]).is_err());
    assert!(
        world
            .set_arm_target(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
            .is_err()
    );
    assert!(world.set_gripper(f64::INFINITY).is_err());
    world.set_gripper(5.0).unwrap(); // clamped to 8 cm
    world.run_for(f64::NAN);
    world.run_for(-1.0);
    assert_eq!(world.settle(f64::NAN).time, 0.0);
    assert!(world.object("nope").is_none());
    assert_eq!(world.fingers_touching("nope"), (false, false));
    let mut state = world.snapshot();
    state.objects[0].position[0] = f64::NAN;
    assert!(World::from_state(&s, &robot, WorldOptions::default(), &state).is_err());
    let mut state = world.snapshot();
    state.objects[0].id = "ghost".into();
    assert!(World::from_state(&s, &robot, WorldOptions::default(), &state).is_err());
    let bad = WorldOptions {
        rate_hz: f64::NAN,
        ..WorldOptions::default()
    };
    assert!(World::new(&s, &robot, bad).is_err());
    let mut invalid = s.clone();
    invalid.objects[0].mass = -1.0;
    assert!(World::new(&invalid, &robot, WorldOptions::default()).is_err());
}

#[test]
fn a_rolled_ball_keeps_its_bounding_box() {
    let robot = Robot::panda();
    let s = scene(vec![catalog("sphere", "ball", [0.5, 0.1])]);
    let world = World::new(&s, &robot, WorldOptions::default()).unwrap();
    let mut state = world.snapshot();
    // Turned 45° about x, as after rolling an eighth of a turn.
    let h = std::f64::consts::FRAC_PI_8;
    state.objects[0].rotation = [h.sin(), 0.0, 0.0, h.cos()];
    let world = World::from_state(&s, &robot, WorldOptions::default(), &state).unwrap();
    let snap = world.task_snapshot();
    let ball = snap.object("ball").unwrap();
    for v in ball.half_extents {
        assert!((v - 0.03).abs() < 1e-6, "{:?}", ball.half_extents);
    }
}
