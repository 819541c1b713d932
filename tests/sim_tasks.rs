//! Task success checkers on hand-built snapshots: each case passes or fails one
//! sub-predicate at its threshold.

use vlamotor::scene::TaskSpec;
use vlamotor::sim::tasks::{Checker, ObjectSnapshot, OpeningSnapshot, TaskSnapshot};
use vlamotor::task::TaskKind;

fn obj(id: &str, p: [f64; 3], half: [f64; 3]) -> ObjectSnapshot {
    ObjectSnapshot {
        id: id.into(),
        position: p,
        half_extents: half,
        opening: None,
        grasped: false,
        robot_contact: false,
        supported: true,
    }
}

fn snap(time: f64, objects: Vec<ObjectSnapshot>) -> TaskSnapshot {
    TaskSnapshot { time, objects }
}

fn task(kind: TaskKind, target: Option<&str>) -> TaskSpec {
    TaskSpec {
        kind,
        object: "a".into(),
        target: target.map(str::to_string),
        instruction: String::new(),
    }
}

const CUBE: [f64; 3] = [0.025, 0.025, 0.025];

#[test]
fn pick_up_needs_five_consecutive_lifted_and_grasped_steps() {
    let start = snap(0.0, vec![obj("a", [0.5, 0.0, 0.025], CUBE)]);
    // (dz, grasped, robot contact, supported, steps, expected success)
    let cases = [
        (0.03, true, true, false, 5, true),
        (0.03, true, true, false, 4, false),
        (0.0201, true, true, false, 5, true),
        (0.0199, true, true, false, 5, false),
        (0.03, false, true, false, 5, true), // balanced on the robot only
        (0.03, false, true, true, 5, false), // also touching another object
        (0.03, false, false, false, 5, false), // flying: no robot contact
    ];
    for (dz, grasped, robot, supported, steps, want) in cases {
        let mut c = Checker::new(&task(TaskKind::PickUp, None), &start).unwrap();
        let mut a = obj("a", [0.5, 0.0, 0.025 + dz], CUBE);
        a.grasped = grasped;
        a.robot_contact = robot;
        a.supported = supported;
        for k in 0..steps {
            c.update(&snap(0.1 * (k + 1) as f64, vec![a.clone()]));
        }
        let r = c.report();
        assert_eq!(
            r.success_final, want,
            "{dz} {grasped} {robot} {supported} {steps}: {r:?}"
        );
        assert_eq!(r.predicate("lifted").unwrap().holds, dz > 0.02);
    }
    // A drop in the middle resets the streak; success_any remembers an earlier success.
    let mut c = Checker::new(&task(TaskKind::PickUp, None), &start).unwrap();
    let mut up = obj("a", [0.5, 0.0, 0.06], CUBE);
    up.grasped = true;
    for _ in 0..5 {
        c.update(&snap(0.1, vec![up.clone()]));
    }
    c.update(&snap(0.6, vec![obj("a", [0.5, 0.0, 0.025], CUBE)]));
    let r = c.report();
    assert!(r.success_any && !r.success_final);
    assert_eq!(r.first_success_time, Some(0.1));
    assert_eq!(r.predicate("lifted_steps").unwrap().value, Some(0.0));
}

fn move_near_case(a_to: [f64; 3], c_to: [f64; 3], c_from: [f64; 3]) -> (bool, Vec<(String, bool)>) {
    let start = snap(
        0.0,
        vec![
            obj("a", [0.4, 0.2, 0.025], CUBE),
            obj("b", [0.5, -0.1, 0.025], CUBE),
            obj("c", c_from, CUBE),
        ],
    );
    let mut checker = Checker::new(&task(TaskKind::MoveTo, Some("b")), &start).unwrap();
    let ok = checker.update(&snap(
        1.0,
        vec![
            obj("a", a_to, CUBE),
            obj("b", [0.5, -0.1, 0.025], CUBE),
            obj("c", c_to, CUBE),
        ],
    ));
    let preds = checker
        .report()
        .predicates
        .iter()
        .map(|p| (p.name.clone(), p.holds))
        .collect();
    (ok, preds)
}

#[test]
fn move_near_checks_each_sub_predicate() {
    // Near threshold: ‖B_half_xy‖ + ‖A_half_xy‖ + 0.05 = 2 · 0.035355 + 0.05 = 0.12071.
    let thr = 2.0 * (2.0f64 * 0.025 * 0.025).sqrt() + 0.05;
    let c_far = [0.2, -0.4, 0.025];
    let failing = |preds: &[(String, bool)]| -> Vec<String> {
        preds.iter().filter(|p| !p.1).map(|p| p.0.clone()).collect()
    };
    // Success: A ends 10 cm from B.
    let (ok, p) = move_near_case([0.5, 0.0, 0.025], c_far, c_far);
    assert!(ok, "{p:?}");
    // Just outside the near threshold.
    let (ok, p) = move_near_case([0.5, -0.1 + thr + 0.001, 0.025], c_far, c_far);
    assert!(!ok);
    assert_eq!(failing(&p), vec!["near_target"]);
    // Just inside.
    let (ok, _) = move_near_case([0.5, -0.1 + thr - 0.001, 0.025], c_far, c_far);
    assert!(ok);
    // Another object closer to B than A (beyond the 1 cm tolerance).
    let c_close = [0.5, -0.04, 0.025];
    let (ok, p) = move_near_case([0.5, 0.0, 0.025], c_close, c_close);
    assert!(!ok);
    assert_eq!(failing(&p), vec!["closest_to_target"]);
    // Within the tolerance it still counts as closest.
    let c_tie = [0.5, -0.1 - 0.105, 0.025];
    let (ok, _) = move_near_case([0.5, 0.0, 0.025], c_tie, c_tie);
    assert!(ok);
    // Another object moved more than A.
    let (ok, p) = move_near_case([0.5, 0.0, 0.025], [0.2, 0.4, 0.025], [0.2, -0.4, 0.025]);
    assert!(!ok);
    assert_eq!(failing(&p), vec!["moved_most"]);
    // Another object fell (dz < −0.02).
    let c_high = [0.2, -0.4, 0.1];
    let (ok, p) = move_near_case([0.5, 0.0, 0.025], [0.2, -0.4, 0.07], c_high);
    assert!(!ok);
    assert_eq!(failing(&p), vec!["others_not_dropped"]);
    // A barely moved (2.9 cm) although it is near B.
    let start = snap(
        0.0,
        vec![
            obj("a", [0.5, 0.0, 0.025], CUBE),
            obj("b", [0.5, -0.1, 0.025], CUBE),
        ],
    );
    let mut c = Checker::new(&task(TaskKind::MoveTo, Some("b")), &start).unwrap();
    assert!(!c.update(&snap(
        1.0,
        vec![
            obj("a", [0.5, -0.029, 0.025], CUBE),
            obj("b", [0.5, -0.1, 0.025], CUBE)
        ],
    )));
    assert!(!c.report().predicate("moved").unwrap().holds);
}

fn put_case(kind: TaskKind, a: [f64; 3], b: ObjectSnapshot) -> Vec<(String, bool)> {
    let start = snap(0.0, vec![obj("a", [0.3, 0.3, 0.025], CUBE), b.clone()]);
    let mut c = Checker::new(&task(kind, Some("b")), &start).unwrap();
    let ok = c.update(&snap(1.0, vec![obj("a", a, CUBE), b]));
    let preds: Vec<(String, bool)> = c
        .report()
        .predicates
        .iter()
        .map(|p| (p.name.clone(), p.holds))
        .collect();
    assert_eq!(ok, preds.iter().all(|p| p.1));
    preds
}

#[test]
fn put_on_thresholds() {
    // A plate of radius 12 cm, 2 cm thick: half extents (0.12, 0.12, 0.01), top at 0.02.
    let plate = obj("b", [0.5, 0.0, 0.01], [0.12, 0.12, 0.01]);
    let r = (2.0f64 * 0.12 * 0.12).sqrt() + 0.003;
    let holds = |a: [f64; 3]| -> Vec<bool> {
        put_case(TaskKind::PutOn, a, plate.clone())
            .into_iter()
            .map(|p| p.1)
            .collect()
    };
    // Resting on top (gap 0), and sunk 1 mm into it (contact slop).
    assert_eq!(holds([0.5, 0.0, 0.045]), vec![true, true, true]);
    assert_eq!(holds([0.5, 0.0, 0.044]), vec![true, true, true]);
    // Beside it: xy beyond ‖B_half_xy‖ + 0.003.
    assert_eq!(
        holds([0.5 + r + 0.001, 0.0, 0.045]),
        vec![false, true, true]
    );
    assert_eq!(holds([0.5 + r - 0.001, 0.0, 0.045]), vec![true, true, true]);
    // Held 2.1 cm above it, or 2 cm: the gap threshold.
    assert_eq!(holds([0.5, 0.0, 0.045 + 0.021]), vec![true, true, false]);
    assert_eq!(holds([0.5, 0.0, 0.045 + 0.0199]), vec![true, true, true]);
    // Below the top (through the plate, or on the table beside a raised plate).
    assert_eq!(holds([0.5, 0.0, 0.03]), vec![true, false, true]);
}

#[test]
fn put_into_measures_against_the_opening_and_floor() {
    // A basket 26 × 19 × 10 cm, 6 mm walls, standing on the table: floor top at 0.006.
    let mut basket = obj("b", [0.5, 0.0, 0.05], [0.13, 0.095, 0.05]);
    basket.opening = Some(OpeningSnapshot {
        half_xy: [0.124, 0.089],
        floor_z: 0.006,
    });
    let r = (0.124f64 * 0.124 + 0.089 * 0.089).sqrt() + 0.003;
    let holds = |a: [f64; 3]| -> Vec<bool> {
        put_case(TaskKind::PutInto, a, basket.clone())
            .into_iter()
            .map(|p| p.1)
            .collect()
    };
    assert_eq!(holds([0.5, 0.0, 0.031]), vec![true, true, true]); // on the floor
    assert_eq!(holds([0.5, 0.0, 0.031 + 0.059]), vec![true, true, true]); // on something inside
    assert_eq!(holds([0.5, 0.0, 0.031 + 0.061]), vec![true, true, false]); // above the rim
    assert_eq!(
        holds([0.5 + r + 0.001, 0.0, 0.031]),
        vec![false, true, true]
    );
    assert_eq!(holds([0.5, 0.0, 0.02]), vec![true, false, true]); // under the floor
    // A solid target falls back to its top face.
    let solid = obj("b", [0.5, 0.0, 0.05], [0.13, 0.095, 0.05]);
    let p = put_case(TaskKind::PutInto, [0.5, 0.0, 0.125], solid);
    assert!(p.iter().all(|p| p.1), "{p:?}");
}

#[test]
fn checkers_reject_bad_tasks_and_survive_missing_objects() {
    let start = snap(0.0, vec![obj("a", [0.5, 0.0, 0.025], CUBE)]);
    assert!(Checker::new(&task(TaskKind::PutOn, None), &start).is_err());
    assert!(Checker::new(&task(TaskKind::PutOn, Some("zz")), &start).is_err());
    let mut other = task(TaskKind::PickUp, None);
    other.object = "zz".into();
    assert!(Checker::new(&other, &start).is_err());
    let mut c = Checker::new(&task(TaskKind::PickUp, None), &start).unwrap();
    assert!(!c.update(&snap(0.1, vec![])));
    assert!(c.report().predicates.iter().all(|p| !p.holds));
    // Reports serialise (NaN values are dropped, not written as invalid JSON).
    let mut nan = obj("a", [0.5, 0.0, f64::NAN], CUBE);
    nan.grasped = true;
    c.update(&snap(0.2, vec![nan]));
    let json = serde_json::to_string(c.report()).unwrap();
    assert!(json.contains("\"success_any\":false"), "{json}");
}
