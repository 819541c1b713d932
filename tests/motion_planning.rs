//! Planning and timing: paths are collision-free at a finer resolution than planned, lines are
//! straight, trajectories respect the limits, and everything is deterministic.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use vlamotor::motion::bench::{PlanProblem, load_problem, run_plan};
use vlamotor::motion::{CollisionWorld, Planner, PlannerOptions, Trajectory};
use vlamotor::rng::SplitMix64 as Rng;
use vlamotor::robot::{Ik, IkOptions, JointConfig, Pose, Robot};

fn down_at(x: f64, y: f64, z: f64) -> Pose {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
    )
}

/// A table with a tall wall between the left and the right of the workspace.
fn walled() -> CollisionWorld {
    let mut w = CollisionWorld::new(Robot::panda(), 0.01);
    w.add_box(
        "table",
        Pose::translation(0.35, 0.0, -0.025),
        Vector3::new(0.65, 0.8, 0.025),
    )
    .unwrap();
    w.add_box(
        "wall",
        Pose::translation(0.5, 0.0, 0.25),
        Vector3::new(0.2, 0.01, 0.25),
    )
    .unwrap();
    w
}

fn ik_at(robot: &Robot, pose: &Pose) -> JointConfig {
    Ik::new(robot)
        .solve(pose, &robot.ready_pose(), &IkOptions::default())
        .unwrap()
        .joints
}

#[test]
fn path_around_a_wall_is_valid_at_finer_resolution_and_deterministic() {
    let w = walled();
    let robot = w.robot().clone();
    let start = ik_at(&robot, &down_at(0.5, 0.25, 0.15));
    let goal = ik_at(&robot, &down_at(0.5, -0.25, 0.15));
    assert!(w.is_free(&start) && w.is_free(&goal));
    let planner = Planner::new(&w, PlannerOptions::default());
    let path = planner.plan(&start, &goal).unwrap();
    assert!(
        path.stats.iterations > 0,
        "the direct edge should be blocked by the wall"
    );
    assert_eq!(path.waypoints.first(), Some(&start));
    assert_eq!(path.waypoints.last(), Some(&goal));
    let resolution = planner.options().rrt.resolution;
    assert_eq!(planner.validate(&path.waypoints, resolution / 4.0), None);
    assert_eq!(planner.validate(&path.waypoints, resolution / 10.0), None);
    // Same seed, same path.
    let again = planner.plan(&start, &goal).unwrap();
    assert_eq!(again.waypoints, path.waypoints);
    // The timed motion ends at the goal.
    let end = path.trajectory.sample(path.trajectory.duration());
    assert!((&end.q - &goal).amax() < 1e-12);
}

#[test]
fn pose_goal_ends_at_the_pose() {
    let w = walled();
    let robot = w.robot().clone();
    let start = ik_at(&robot, &down_at(0.5, 0.25, 0.15));
    let target = down_at(0.45, -0.3, 0.12);
    let path = Planner::new(&w, PlannerOptions::default())
        .plan_to_pose(&start, &target)
        .unwrap();
    let reached = robot.fk(path.waypoints.last().unwrap());
    assert!((reached.translation.vector - target.translation.vector).norm() < 1e-4);
    assert!((reached.rotation.inverse() * target.rotation).angle() < 1e-3);
}

#[test]
fn linear_motion_is_straight_and_stops_at_the_table() {
    let w = walled();
    let robot = w.robot().clone();
    let start = ik_at(&robot, &down_at(0.45, 0.25, 0.25));
    let planner = Planner::new(&w, PlannerOptions::default());
    let goal = down_at(0.45, 0.25, 0.1);
    let path = planner.move_linear(&start, &goal).unwrap();
    for q in &path.waypoints {
        let p = robot.fk(q).translation.vector;
        assert!(
            (p.x - 0.45).abs() < 1e-3 && (p.y - 0.25).abs() < 1e-3,
            "{p}"
        );
    }
    let last = robot.fk(path.waypoints.last().unwrap());
    assert!((last.translation.vector - goal.translation.vector).norm() < 1e-4);
    // Between the (thinned) waypoints the timed motion stays within 2 mm of the line.
    let traj = &path.trajectory;
    for k in 0..=200 {
        let q = traj.sample(traj.duration() * k as f64 / 200.0).q;
        let p = robot.fk(&q).translation.vector;
        assert!((p.x - 0.45).hypot(p.y - 0.25) < 2e-3, "off the line at {p}");
    }
    assert!(
        path.waypoints.len() < 10,
        "{} waypoints",
        path.waypoints.len()
    );
    assert!(planner.validate(&path.waypoints, 0.005).is_none());
    // Straight down into the table: refused with the contact named.
    let err = planner
        .move_linear(&start, &down_at(0.45, 0.25, -0.05))
        .unwrap_err();
    assert_eq!(err.code(), "collision", "{err}");
    assert!(err.to_string().contains("table"), "{err}");
}

#[test]
fn start_in_collision_and_bad_input_are_errors() {
    let w = walled();
    let robot = w.robot().clone();
    let planner = Planner::new(&w, PlannerOptions::default());
    let inside = ik_at(&robot, &down_at(0.5, 0.0, 0.2));
    let err = planner.plan(&inside, &robot.ready_pose()).unwrap_err();
    assert_eq!(err.code(), "collision");
    let nan = JointConfig::from_row_slice(&[f64::NAN, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0]);
    assert_eq!(
        planner.plan(&nan, &robot.ready_pose()).unwrap_err().code(),
        "bad-input"
    );
    let far = Isometry3::translation(3.0, 0.0, 0.5);
    assert_eq!(
        planner
            .plan_to_pose(&robot.ready_pose(), &far)
            .unwrap_err()
            .code(),
        "ik-unreachable"
    );
}

#[test]
fn shipped_tabletop_problems_load_and_plan() {
    let text = std::fs::read_to_string("benches/problems/tabletop_plan.json").unwrap();
    let problems: Vec<PlanProblem> = serde_json::from_str(&text).unwrap();
    assert_eq!(problems.len(), 100);
    let loaded: Vec<_> = problems
        .iter()
        .take(12)
        .enumerate()
        .map(|(i, p)| load_problem(p, i, std::path::Path::new("benches/problems"), 0.0).unwrap())
        .collect();
    let summary = run_plan(&loaded, &PlannerOptions::default());
    assert_eq!(summary.solved, 12, "{:?}", summary.failures);
    assert_eq!(summary.valid_paths, Some(12));
}

#[test]
fn problems_whose_shortcuts_clipped_the_wall_are_valid_everywhere() {
    // Problems 34 and 53 ended with a finger through the wall's edge between two samples of
    // a shortcut edge spaced by joint angle; certified edges keep every configuration free.
    let text = std::fs::read_to_string("benches/problems/tabletop_plan.json").unwrap();
    let problems: Vec<PlanProblem> = serde_json::from_str(&text).unwrap();
    let loaded: Vec<_> = [34, 53]
        .iter()
        .map(|&i| {
            load_problem(
                &problems[i],
                i,
                std::path::Path::new("benches/problems"),
                0.0,
            )
            .unwrap()
        })
        .collect();
    let options = PlannerOptions::default();
    let summary = run_plan(&loaded, &options);
    assert_eq!(summary.valid_paths, Some(2), "{:?}", summary.failures);
    for p in &loaded {
        let planner = Planner::new(&p.world, options.clone());
        let goal = match &p.goal {
            vlamotor::motion::bench::Goal::Pose(t) => t.to_pose().unwrap(),
            vlamotor::motion::bench::Goal::Joints(_) => unreachable!("pose goals"),
        };
        let path = planner.plan_to_pose(&p.start, &goal).unwrap();
        let resolution = options.rrt.resolution;
        assert_eq!(planner.validate(&path.waypoints, resolution / 40.0), None);
    }
}

#[test]
fn a_start_closer_than_the_pad_still_plans() {
    // The interpreter plans from where a motion left the hand: free at the margin, but maybe
    // nearer than the edges' pad (here 0.5–1.5 mm). Such a start is tolerated as the joint-
    // spaced check tolerates it, so the planner does not give up on it.
    let w = walled();
    let robot = w.robot().clone();
    let pad = PlannerOptions::default().rrt.edge_pad;
    let clearance_at = |z: f64| {
        w.clearance(ik_at(&robot, &down_at(0.35, 0.3, z)).as_slice(), 0.05)
            .least()
    };
    let (mut lo, mut hi) = (0.0, 0.3);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if clearance_at(mid) < 0.001 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let start = ik_at(&robot, &down_at(0.35, 0.3, hi));
    let c = w.clearance(start.as_slice(), 0.05).least();
    assert!(c > 0.0005 && c < 0.0015 && c < pad, "clearance {c}");
    let planner = Planner::new(&w, PlannerOptions::default());
    for goal in [down_at(0.35, 0.15, 0.2), down_at(0.5, -0.25, 0.15)] {
        let path = planner.plan_to_pose(&start, &goal).unwrap();
        let resolution = planner.options().rrt.resolution;
        assert_eq!(planner.validate(&path.waypoints, resolution / 4.0), None);
    }
}

#[test]
fn contacts_read_as_sentences() {
    let w = walled();
    let robot = w.robot().clone();
    let through = ik_at(&robot, &down_at(0.5, 0.0, 0.3));
    let contact = w.check(&through).expect("the hand is in the wall");
    let text = contact.to_string();
    assert!(
        text.starts_with("the link `panda_") && text.contains("the obstacle `wall`"),
        "{text}"
    );
    assert!(!text.contains("Contact {"), "{text}");
}

fn check_limits(traj: &Trajectory, robot: &Robot) {
    let limits = robot.limits();
    let n = 1000;
    let mut prev: Option<JointConfig> = None;
    for k in 0..=n {
        let t = traj.duration() * k as f64 / n as f64;
        let p = traj.sample(t);
        for (i, l) in limits.iter().enumerate() {
            assert!(
                p.qd[i].abs() <= l.velocity * (1.0 + 1e-9),
                "joint {i} speed {} at {t}",
                p.qd[i]
            );
            assert!(
                p.qdd[i].abs() <= l.acceleration * (1.0 + 1e-9),
                "joint {i} accel {}",
                p.qdd[i]
            );
        }
        if let Some(prev) = &prev {
            // Positions are continuous: no jump larger than the speed limit allows.
            let dt = traj.duration() / n as f64;
            assert!((&p.q - prev).amax() <= 2.61 * dt * (1.0 + 1e-6) + 1e-12);
        }
        prev = Some(p.q);
    }
    let start = traj.sample(0.0);
    assert!(start.qd.amax() < 1e-12, "starts at rest");
    let end = traj.sample(traj.duration());
    assert!(end.qd.amax() < 1e-9, "ends at rest");
    assert!((&end.q - traj.waypoints().last().unwrap()).amax() < 1e-12);
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 32,
        rng_seed: proptest::test_runner::RngSeed::Fixed(7),
        ..ProptestConfig::default()
    })]
    #[test]
    fn trajectories_respect_velocity_and_acceleration_limits(seed in any::<u64>(), n in 2usize..6) {
        let robot = Robot::panda();
        let mut rng = Rng::new(seed);
        let path: Vec<JointConfig> = (0..n)
            .map(|_| JointConfig::from_iterator(7, robot.limits().iter().map(|l| rng.uniform(l.lower, l.upper))))
            .collect();
        let traj = Trajectory::from_path(&path, robot.limits(), 1.0);
        check_limits(&traj, &robot);
        let times = traj.waypoint_times();
        prop_assert_eq!(times.len(), n);
        for (w, t) in path.iter().zip(&times) {
            prop_assert!((&traj.sample(*t).q - w).amax() < 1e-9);
        }
    }
}
