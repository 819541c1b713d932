//! Forward kinematics, Jacobian and IK of the embedded Panda.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use vlamotor::rng::SplitMix64 as Rng;
use vlamotor::robot::{Ik, IkError, IkOptions, JointConfig, Robot};

fn random_config(robot: &Robot, rng: &mut Rng) -> JointConfig {
    JointConfig::from_iterator(
        robot.dof(),
        robot.limits().iter().map(|l| rng.uniform(l.lower, l.upper)),
    )
}

#[test]
fn ready_pose_tcp_matches_reference() {
    let robot = Robot::panda();
    let tcp = robot.fk(&robot.ready_pose());
    let p = tcp.translation.vector;
    assert!((p - Vector3::new(0.3069, 0.0, 0.4869)).norm() < 1e-4, "{p}");
    // Gripper points straight down in the ready pose.
    let z = tcp.rotation * Vector3::z();
    assert!((z - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-6, "{z}");
}

#[test]
fn panda_has_seven_joints_and_reference_limits() {
    let robot = Robot::panda();
    assert_eq!(robot.dof(), 7);
    assert!(robot.analytic().is_some());
    let l = robot.limits();
    assert_eq!((l[3].lower, l[3].upper), (-3.0718, -0.0698));
    assert_eq!((l[5].lower, l[5].upper), (-0.0175, 3.7525));
    assert_eq!(l[0].velocity, 2.175);
    assert_eq!(l[6].velocity, 2.61);
    assert_eq!(l[1].acceleration, 7.5);
}

#[test]
fn jacobian_matches_finite_differences() {
    let robot = Robot::panda();
    let mut rng = Rng::new(3);
    for _ in 0..200 {
        let q = random_config(&robot, &mut rng);
        let j = robot.jacobian(&q);
        let base = robot.fk(&q);
        let h = 1e-6;
        for i in 0..7 {
            let mut qh = q.clone();
            qh[i] += h;
            let moved = robot.fk(&qh);
            let dp = (moved.translation.vector - base.translation.vector) / h;
            let dr = (moved.rotation * base.rotation.inverse()).scaled_axis() / h;
            for r in 0..3 {
                assert!((j[(r, i)] - dp[r]).abs() < 1e-4, "lin {r},{i}");
                assert!((j[(r + 3, i)] - dr[r]).abs() < 1e-4, "ang {r},{i}");
            }
        }
    }
}

#[test]
fn ik_round_trip_on_thousands_of_random_configurations() {
    let robot = Robot::panda();
    let ik = Ik::new(&robot);
    let options = IkOptions::default();
    let mut rng = Rng::new(11);
    let seed = robot.ready_pose();
    let n = 2000;
    let mut solved = 0;
    for _ in 0..n {
        let q = random_config(&robot, &mut rng);
        let target = robot.fk(&q);
        if let Ok(s) = ik.solve(&target, &seed, &options) {
            let reached = robot.fk(&s.joints);
            assert!((reached.translation.vector - target.translation.vector).norm() <= 1e-4);
            assert!((reached.rotation.inverse() * target.rotation).angle() <= 1e-3);
            assert!(robot.within_limits(s.joints.as_slice(), 1e-12));
            solved += 1;
        }
    }
    assert!(solved as f64 >= 0.999 * n as f64, "solved {solved}/{n}");
}

#[test]
fn ik_from_the_solution_itself_stays_there() {
    let robot = Robot::panda();
    let ik = Ik::new(&robot);
    let mut rng = Rng::new(5);
    for _ in 0..200 {
        let q = random_config(&robot, &mut rng);
        let s = ik.solve(&robot.fk(&q), &q, &IkOptions::default()).unwrap();
        assert!(s.distance_to_seed < 1e-3, "{}", s.distance_to_seed);
    }
}

#[test]
fn numeric_solver_alone_solves_most_poses() {
    let robot = Robot::panda();
    let ik = Ik::new(&robot);
    let options = IkOptions {
        use_analytic: false,
        ..IkOptions::default()
    };
    let mut rng = Rng::new(8);
    let seed = robot.ready_pose();
    let mut solved = 0;
    for _ in 0..120 {
        let q = random_config(&robot, &mut rng);
        if ik.solve(&robot.fk(&q), &seed, &options).is_ok() {
            solved += 1;
        }
    }
    assert!(solved >= 116, "numeric solved {solved}/120");
}

#[test]
fn unreachable_pose_reports_residual() {
    let robot = Robot::panda();
    let target =
        Isometry3::from_parts(Translation3::new(2.0, 0.0, 0.5), UnitQuaternion::identity());
    let options = IkOptions {
        restarts: 4,
        ..IkOptions::default()
    };
    match Ik::new(&robot).solve(&target, &robot.ready_pose(), &options) {
        Err(e @ IkError::Unreachable { residual }) => {
            assert_eq!(e.code(), "ik-unreachable");
            assert!(residual.position > 0.5, "{residual:?}");
        }
        other => panic!("expected unreachable, got {other:?}"),
    }
}

#[test]
fn nan_target_and_bad_seed_are_errors() {
    let robot = Robot::panda();
    let ik = Ik::new(&robot);
    let bad = Isometry3::from_parts(
        Translation3::new(f64::NAN, 0.0, 0.5),
        UnitQuaternion::identity(),
    );
    assert!(matches!(
        ik.solve(&bad, &robot.ready_pose(), &IkOptions::default()),
        Err(IkError::BadTarget)
    ));
    let good = robot.fk(&robot.ready_pose());
    let short = JointConfig::from_row_slice(&[0.0; 3]);
    assert!(matches!(
        ik.solve(&good, &short, &IkOptions::default()),
        Err(IkError::BadSeed(_))
    ));
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        rng_seed: proptest::test_runner::RngSeed::Fixed(7),
        ..ProptestConfig::default()
    })]
    #[test]
    fn analytic_solutions_satisfy_fk(seed in any::<u64>()) {
        let robot = Robot::panda();
        let analytic = robot.analytic().unwrap();
        let mut rng = Rng::new(seed);
        let q = random_config(&robot, &mut rng);
        let target = robot.fk(&q);
        let mut out = Vec::new();
        analytic.solve(&target, q[6], q[0], &mut out);
        // The generating configuration is one of the closed-form branches.
        let nearest = out.iter().map(|s| {
            s.iter().zip(q.iter()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
        }).fold(f64::INFINITY, f64::min);
        prop_assert!(nearest < 1e-6, "nearest branch {nearest}, {} solutions", out.len());
        for s in &out {
            let reached = robot.fk(&JointConfig::from_row_slice(s));
            prop_assert!((reached.translation.vector - target.translation.vector).norm() < 1e-9);
            prop_assert!((reached.rotation.inverse() * target.rotation).angle() < 1e-8);
        }
    }
}
