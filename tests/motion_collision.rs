//! Collision queries on hand-built cases, and the closed-form distances against parry.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use vlamotor::motion::convert::parry_distance;
use vlamotor::motion::geometry::{Prim, distance};
use vlamotor::motion::{CollisionWorld, ContactKind, ObstacleShape};
use vlamotor::robot::{Ik, IkOptions, JointConfig, Pose, Robot};

fn tabletop() -> CollisionWorld {
    let mut w = CollisionWorld::new(Robot::panda(), 0.005);
    w.add_box(
        "table",
        Pose::translation(0.4, 0.0, -0.02),
        Vector3::new(0.8, 0.8, 0.02),
    )
    .unwrap();
    w
}

fn down_at(x: f64, y: f64, z: f64) -> Pose {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
    )
}

#[test]
fn ready_pose_is_free_and_base_is_mounted() {
    let w = tabletop();
    let robot = w.robot().clone();
    assert!(w.is_free(&robot.ready_pose()));
    assert_eq!(w.check(&robot.ready_pose()), None);
    let ignored = w.ignored();
    assert!(
        ignored.contains(&("panda_link0".into(), "table".into())),
        "{ignored:?}"
    );
    // Links that move down to the table are checked against it.
    assert!(
        !ignored
            .iter()
            .any(|(l, _)| l == "panda_hand" || l == "panda_link4")
    );
}

#[test]
fn folded_elbow_collides_with_itself() {
    let w = tabletop();
    let q =
        JointConfig::from_row_slice(&[-1.3756, 1.3630, -0.6885, -2.8936, -0.4548, 0.4960, -1.7861]);
    let contacts = w.contacts(&q);
    assert!(!w.is_free(&q));
    assert!(
        contacts.iter().any(|c| c.kind == ContactKind::SelfCollision
            && c.link == "panda_link2"
            && c.other == "panda_hand"),
        "{contacts:?}"
    );
}

#[test]
fn hand_through_the_table_is_reported() {
    let w = tabletop();
    let robot = w.robot().clone();
    let q = Ik::new(&robot)
        .solve(
            &down_at(0.45, 0.0, -0.03),
            &robot.ready_pose(),
            &IkOptions::default(),
        )
        .unwrap()
        .joints;
    let c = w.check(&q).expect("contact");
    assert_eq!(c.other, "table");
    assert_eq!(c.kind, ContactKind::Obstacle);
    assert!(c.link.contains("finger") || c.link == "panda_hand", "{c:?}");
    assert!(c.distance <= 0.0);
    // Just above the table (TCP 5 cm up, pads reach 1 cm below the TCP) is free.
    let q = Ik::new(&robot)
        .solve(
            &down_at(0.45, 0.0, 0.05),
            &robot.ready_pose(),
            &IkOptions::default(),
        )
        .unwrap()
        .joints;
    assert!(w.is_free(&q), "{:?}", w.contacts(&q));
}

#[test]
fn box_at_the_tcp_is_named() {
    let mut w = tabletop();
    let robot = w.robot().clone();
    let tcp = robot.fk(&robot.ready_pose()).translation.vector;
    // A box between the open fingers, tall enough to reach the hand body.
    w.add_box(
        "crate",
        Pose::translation(tcp.x, tcp.y, tcp.z + 0.05),
        Vector3::new(0.02, 0.02, 0.06),
    )
    .unwrap();
    let c = w.check(&robot.ready_pose()).expect("contact");
    assert_eq!(c.other, "crate");
    // Margin makes near misses contacts.
    let mut far = tabletop();
    far.add_box(
        "crate",
        Pose::translation(tcp.x + 0.12, tcp.y, tcp.z),
        Vector3::new(0.02, 0.02, 0.02),
    )
    .unwrap();
    assert!(far.is_free(&robot.ready_pose()));
    far.set_margin(0.2);
    assert!(!far.is_free(&robot.ready_pose()));
}

#[test]
fn held_object_moves_with_the_hand() {
    let mut w = tabletop();
    let robot = w.robot().clone();
    let ik = Ik::new(&robot);
    let q_grasp = ik
        .solve(
            &down_at(0.5, 0.0, 0.03),
            &robot.ready_pose(),
            &IkOptions::default(),
        )
        .unwrap()
        .joints;
    // A 4 cm cube standing on the table between the fingers, gripper closed on it.
    w.add_box(
        "cube",
        Pose::translation(0.5, 0.0, 0.02),
        Vector3::new(0.02, 0.02, 0.02),
    )
    .unwrap();
    w.set_gripper_width(0.04);
    w.attach("cube", &q_grasp).unwrap();
    assert_eq!(w.held(), Some("cube"));
    assert!(w.obstacles().iter().all(|o| o.id != "cube"));
    // Lifted: free. Pushed 3 cm into the table: the cube hits the table.
    let q_up = ik
        .solve(&down_at(0.5, 0.0, 0.2), &q_grasp, &IkOptions::default())
        .unwrap()
        .joints;
    assert!(w.is_free(&q_up), "{:?}", w.contacts(&q_up));
    let q_down = ik
        .solve(&down_at(0.5, 0.0, 0.0), &q_grasp, &IkOptions::default())
        .unwrap()
        .joints;
    let contacts = w.contacts(&q_down);
    assert!(
        contacts
            .iter()
            .any(|c| c.kind == ContactKind::HeldObstacle && c.link == "cube" && c.other == "table"),
        "{contacts:?}"
    );
    // Released up high, it becomes an obstacle where it is.
    assert_eq!(w.detach(&q_up).as_deref(), Some("cube"));
    let cube = w.obstacles().iter().find(|o| o.id == "cube").unwrap();
    assert!(
        (cube.pose.translation.z - 0.19).abs() < 1e-3,
        "{}",
        cube.pose.translation.z
    );
    assert!(w.attach("nothing", &q_up).is_err());
}

#[test]
fn container_walls_collide_but_inside_is_free() {
    let mut w = CollisionWorld::new(Robot::panda(), 0.0);
    let robot = w.robot().clone();
    let ik = Ik::new(&robot);
    w.add_container(
        "bin",
        Pose::translation(0.5, 0.0, 0.05),
        Vector3::new(0.3, 0.3, 0.1),
        0.01,
    )
    .unwrap();
    // Fingers down into the middle of the bin: free.
    let q = ik
        .solve(
            &down_at(0.5, 0.0, 0.06),
            &robot.ready_pose(),
            &IkOptions::default(),
        )
        .unwrap()
        .joints;
    assert!(w.is_free(&q), "{:?}", w.contacts(&q));
    // Over the wall: contact with the bin.
    let q = ik
        .solve(
            &down_at(0.5, 0.145, 0.06),
            &robot.ready_pose(),
            &IkOptions::default(),
        )
        .unwrap()
        .joints;
    assert_eq!(w.check(&q).map(|c| c.other), Some("bin".to_string()));
}

#[test]
fn bad_shapes_are_rejected() {
    let mut w = CollisionWorld::new(Robot::panda(), 0.0);
    assert!(
        w.add_box("b", Pose::identity(), Vector3::new(f64::NAN, 0.1, 0.1))
            .is_err()
    );
    assert!(w.add_sphere("s", Point3::new(0.0, 0.0, 0.0), -1.0).is_err());
    assert!(
        w.add(
            "c",
            ObstacleShape::Cylinder {
                radius: 0.1,
                half_height: 0.0
            },
            Pose::identity()
        )
        .is_err()
    );
}

fn arb_point() -> impl Strategy<Value = Point3<f64>> {
    (-0.4..0.4f64, -0.4..0.4f64, -0.4..0.4f64).prop_map(|(x, y, z)| Point3::new(x, y, z))
}

fn arb_pose() -> impl Strategy<Value = Pose> {
    (arb_point(), -3.0..3.0f64, -1.5..1.5f64, -3.0..3.0f64).prop_map(|(p, r, pi, y)| {
        Isometry3::from_parts(
            Translation3::from(p.coords),
            UnitQuaternion::from_euler_angles(r, pi, y),
        )
    })
}

/// Capsules, spheres and boxes. Cylinders are left out: parry's cylinder distances are off by
/// millimetres for thin cylinders; ours is checked against brute force in the unit tests.
fn arb_prim() -> impl Strategy<Value = Prim> {
    prop_oneof![
        (arb_point(), arb_point(), 0.01..0.1f64).prop_map(|(a, b, radius)| Prim::Capsule {
            a,
            b,
            radius
        }),
        (arb_point(), 0.01..0.1f64).prop_map(|(a, radius)| Prim::Capsule { a, b: a, radius }),
        (arb_pose(), 0.01..0.2f64, 0.01..0.2f64, 0.01..0.2f64).prop_map(|(pose, x, y, z)| {
            Prim::Box {
                pose,
                half: Vector3::new(x, y, z),
            }
        }),
        (arb_pose(), 0.01..0.15f64, 0.01..0.2f64).prop_map(|(pose, radius, half_height)| {
            Prim::Cylinder {
                pose,
                radius,
                half_height,
            }
        }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 2000,
        rng_seed: proptest::test_runner::RngSeed::Fixed(7),
        ..ProptestConfig::default()
    })]
    #[test]
    fn closed_form_distances_match_parry(x in arb_prim(), y in arb_prim()) {
        let ours = distance(&x, &y);
        let theirs = parry_distance(&x, &y);
        // parry works in f32 and reports 0 on overlap; ours goes negative for capsules.
        // parry's f32 GJK stops early (errors up to 6 % of the distance were seen on
        // capsule pairs where ours matched brute force), hence the loose tolerance: this test
        // guards against gross errors such as a wrong frame or axis.
        if theirs > 2e-3 {
            prop_assert!((ours - theirs).abs() < 2e-3 + 0.1 * theirs, "ours {ours} parry {theirs}");
        } else {
            prop_assert!(ours < 2e-3, "ours {ours} parry {theirs}");
        }
    }
}

#[test]
fn overlap_is_a_contact_even_at_margin_zero() {
    // A finger pad buried inside a box has distance 0; at margin 0 that must still collide
    // (found by the OMPL anchor's cross-check: it did not).
    let robot = Robot::panda();
    let tcp = robot.fk(&robot.ready_pose()).translation.vector;
    let mut w = CollisionWorld::new(robot.clone(), 0.0);
    // A 8 mm cube inside one finger pad at the ready pose, clear of the rest of the arm.
    w.add_box(
        "inside",
        Pose::translation(tcp.x, tcp.y + 0.045, tcp.z),
        Vector3::new(0.004, 0.004, 0.004),
    )
    .unwrap();
    let contacts = w.contacts(&robot.ready_pose());
    assert!(!w.is_free(&robot.ready_pose()), "{contacts:?}");
    assert!(contacts.iter().any(|c| c.other == "inside"));
}
