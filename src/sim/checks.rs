//! Physical plausibility checks of a scene, beyond the format checks of `Scene::problems`.
//!
//! A scene can be well-formed and still odd: two objects in the same place, a can hovering
//! 3 cm above the table, a plate the Panda cannot reach. Most are warnings — the simulator
//! still runs such a scene (objects fall, shallow overlaps get pushed apart) — and two are
//! errors, where a run cannot mean anything: objects interpenetrating deeper than
//! [`DEEP_OVERLAP`] (where they end up is the solver's choice) and an object whose centre is
//! below the table top. [`scene_warnings`] is the one check; `generate` keeps no scene with
//! any, and `check`, `run`, `render`, `ground` and `test` list them (JSON: `scene_warnings`),
//! `run`, `ground` and `test` refusing a scene with an error.
//!
//! *Why here and not in `scene`:* the overlap test needs the simulator's solids (a container
//! is five boxes, so a cube inside a basket is no overlap) and parry's contact query, both of
//! which sit above the scene model.

use serde::Serialize;

use crate::diag::{Code, Severity};

use super::shapes::{Part, object_pose, opening, part_to_parry, parts};
use crate::motion::convert::pose_to_parry;
use crate::scene::{Scene, SceneObject};

/// How far the Panda reaches from its base axis at table height, metres.
pub const PANDA_REACH: f64 = 0.855;

/// A gap or sink of up to this much between an object's bottom and its support is "resting".
pub const REST_TOLERANCE: f64 = 0.005;

/// Interpenetration below this depth is not reported as an overlap (touching objects).
pub const OVERLAP_TOLERANCE: f64 = 0.001;

/// Interpenetration deeper than this is an error: the solver's push-apart decides the start.
pub const DEEP_OVERLAP: f64 = 0.01;

/// What kind of oddity a warning reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WarningKind {
    /// Two objects occupy the same space.
    Overlap,
    /// The object's bottom is above the table and above anything under it.
    Floating,
    /// The object's bottom is below the table top.
    Sunk,
    /// The object stands beyond the table's edge.
    OffTable,
    /// The object is farther from the robot's base axis than the arm reaches.
    OutOfReach,
}

impl WarningKind {
    /// The stable diagnostic code (`vlamotor explain` knows it).
    pub fn code(self) -> Code {
        match self {
            WarningKind::Overlap => Code::SceneOverlap,
            WarningKind::Floating => Code::SceneFloating,
            WarningKind::Sunk => Code::SceneSunk,
            WarningKind::OffTable => Code::SceneOffTable,
            WarningKind::OutOfReach => Code::SceneOutOfReach,
        }
    }
}

/// One warning (or error) about one object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneWarning {
    /// The stable diagnostic code of the kind.
    pub code: Code,
    /// `error` where a run from this scene cannot mean anything, `warning` otherwise.
    pub severity: Severity,
    /// Id of the object concerned (the first of a pair for overlaps).
    pub object: String,
    /// What is odd.
    pub kind: WarningKind,
    /// One sentence for people, naming the objects and the distances.
    pub message: String,
}

impl SceneWarning {
    fn new(object: &str, kind: WarningKind, error: bool, message: String) -> SceneWarning {
        SceneWarning {
            code: kind.code(),
            severity: if error {
                Severity::Error
            } else {
                Severity::Warning
            },
            object: object.to_string(),
            kind,
            message,
        }
    }

    /// Whether a run from the scene cannot mean anything.
    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }
}

/// Every warning for `scene`, objects in file order, overlaps after the per-object warnings.
pub fn scene_warnings(scene: &Scene) -> Vec<SceneWarning> {
    let mut out = Vec::new();
    for (i, obj) in scene.objects.iter().enumerate() {
        if !finite(obj) {
            continue; // Scene::problems reports it.
        }
        support_warning(scene, i, &mut out);
        reach_warning(scene, obj, &mut out);
    }
    for i in 0..scene.objects.len() {
        for j in i + 1..scene.objects.len() {
            let (a, b) = (&scene.objects[i], &scene.objects[j]);
            if !finite(a) || !finite(b) {
                continue;
            }
            let depth = penetration(a, b);
            if depth > OVERLAP_TOLERANCE {
                let deep = depth > DEEP_OVERLAP;
                let consequence = if deep {
                    "where they end up is the solver's choice"
                } else {
                    "the simulator will push them apart"
                };
                out.push(SceneWarning::new(
                    &a.id,
                    WarningKind::Overlap,
                    deep,
                    format!(
                        "`{}` and `{}` overlap by {:.1} cm; {consequence}",
                        a.id,
                        b.id,
                        depth * 100.0
                    ),
                ));
            }
        }
    }
    out
}

fn finite(o: &SceneObject) -> bool {
    o.pose.position.iter().all(|v| v.is_finite())
        && o.pose.yaw.is_finite()
        && o.shape
            .half_extents()
            .iter()
            .all(|v| v.is_finite() && *v > 0.0)
}

/// Whether the point (x, y) lies within the footprint of `o` shrunk by nothing, in o's frame.
fn inside_footprint(o: &SceneObject, x: f64, y: f64, half: [f64; 2]) -> bool {
    let (s, c) = o.pose.yaw.sin_cos();
    let dx = x - o.pose.position[0];
    let dy = y - o.pose.position[1];
    let lx = c * dx + s * dy;
    let ly = -s * dx + c * dy;
    match o.shape {
        crate::scene::Shape::Cylinder { radius, .. } | crate::scene::Shape::Sphere { radius } => {
            lx * lx + ly * ly <= radius * radius
        }
        _ => lx.abs() <= half[0] && ly.abs() <= half[1],
    }
}

fn support_warning(scene: &Scene, i: usize, out: &mut Vec<SceneWarning>) {
    let obj = &scene.objects[i];
    let [x, y, z] = obj.pose.position;
    let bottom = z - obj.shape.half_extents()[2];
    let t = &scene.table;
    let on_table_xy =
        (x - t.center[0]).abs() <= t.size[0] / 2.0 && (y - t.center[1]).abs() <= t.size[1] / 2.0;
    if !on_table_xy {
        out.push(SceneWarning::new(
            &obj.id,
            WarningKind::OffTable,
            false,
            format!(
                "`{}` at ({x:.3}, {y:.3}) m is beyond the table's edge and will fall",
                obj.id
            ),
        ));
        return;
    }
    if obj.fixed {
        return; // Fixed obstacles (shelves, walls) may hang anywhere.
    }
    let mut supports = vec![t.top_z];
    for (j, other) in scene.objects.iter().enumerate() {
        if j == i || !finite(other) {
            continue;
        }
        let oh = other.shape.half_extents();
        let top = other.pose.position[2] + oh[2];
        if inside_footprint(other, x, y, [oh[0], oh[1]]) {
            supports.push(top);
        }
        if let Some((inner, floor)) = opening(&other.shape)
            && inside_footprint(other, x, y, inner)
        {
            supports.push(other.pose.position[2] + floor);
        }
    }
    if supports
        .iter()
        .any(|s| (bottom - s).abs() <= REST_TOLERANCE)
    {
        return;
    }
    if bottom < t.top_z - REST_TOLERANCE {
        let under = z < t.top_z;
        out.push(SceneWarning::new(
            &obj.id,
            WarningKind::Sunk,
            under,
            format!(
                "`{}` reaches {:.1} cm below the table top{}; its position z should be {:.3} m",
                obj.id,
                (t.top_z - bottom) * 100.0,
                if under { ", its centre under it" } else { "" },
                t.top_z + obj.shape.half_extents()[2]
            ),
        ));
        return;
    }
    // The highest support below the bottom is what it would fall onto.
    let below = supports
        .iter()
        .copied()
        .filter(|s| *s <= bottom + REST_TOLERANCE)
        .fold(t.top_z, f64::max);
    out.push(SceneWarning::new(
        &obj.id,
        WarningKind::Floating,
        false,
        format!(
            "`{}` floats {:.1} cm above what is under it and will drop when the simulation starts",
            obj.id,
            (bottom - below) * 100.0
        ),
    ));
}

fn reach_warning(scene: &Scene, obj: &SceneObject, out: &mut Vec<SceneWarning>) {
    if obj.fixed {
        return;
    }
    let base = scene.robot.base;
    let d = ((obj.pose.position[0] - base[0]).powi(2) + (obj.pose.position[1] - base[1]).powi(2))
        .sqrt();
    if d > PANDA_REACH {
        out.push(SceneWarning::new(
            &obj.id,
            WarningKind::OutOfReach,
            false,
            format!(
                "`{}` is {d:.3} m from the robot's base axis, beyond the Panda's reach of {PANDA_REACH} m",
                obj.id
            ),
        ));
    }
}

/// Deepest interpenetration between any part of `a` and any part of `b`, metres (0 if apart).
fn penetration(a: &SceneObject, b: &SceneObject) -> f64 {
    let pa = object_pose(a.pose.position, a.pose.yaw);
    let pb = object_pose(b.pose.position, b.pose.yaw);
    // Cheap reject on bounding spheres before asking parry.
    let ra = norm(a.shape.half_extents());
    let rb = norm(b.shape.half_extents());
    if (pa.translation.vector - pb.translation.vector).norm() > ra + rb {
        return 0.0;
    }
    let mut deepest: f64 = 0.0;
    for part_a in parts(&a.shape) {
        for part_b in parts(&b.shape) {
            deepest = deepest.max(part_penetration(&pa, &part_a, &pb, &part_b));
        }
    }
    deepest
}

fn part_penetration(pa: &crate::robot::Pose, a: &Part, pb: &crate::robot::Pose, b: &Part) -> f64 {
    let (la, sa) = part_to_parry(a);
    let (lb, sb) = part_to_parry(b);
    let wa = pose_to_parry(pa) * la;
    let wb = pose_to_parry(pb) * lb;
    match parry3d::query::contact(&wa, sa.as_ref(), &wb, sb.as_ref(), 0.0) {
        Ok(Some(c)) if c.dist < 0.0 => -c.dist as f64,
        _ => 0.0,
    }
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::catalog::object;

    fn scene(objects: Vec<SceneObject>) -> Scene {
        Scene::with_objects(objects)
    }

    fn kinds(s: &Scene) -> Vec<(String, WarningKind)> {
        scene_warnings(s)
            .into_iter()
            .map(|w| (w.object, w.kind))
            .collect()
    }

    #[test]
    fn a_tidy_scene_has_no_warnings() {
        let cube = object("cube")
            .unwrap()
            .scene_object("cube", [0.4, 0.1], 0.3, 0.0);
        let can = object("can")
            .unwrap()
            .scene_object("can", [0.5, -0.1], 0.0, 0.0);
        let basket = object("basket")
            .unwrap()
            .scene_object("basket", [0.3, -0.3], 0.0, 0.0);
        assert_eq!(kinds(&scene(vec![cube, can, basket])), vec![]);
    }

    #[test]
    fn stacked_and_contained_objects_are_supported() {
        let plate = object("plate")
            .unwrap()
            .scene_object("plate", [0.4, 0.0], 0.0, 0.0);
        let cube = object("cube")
            .unwrap()
            .scene_object("cube", [0.42, 0.01], 0.0, 0.02);
        let bowl = object("bowl")
            .unwrap()
            .scene_object("bowl", [0.4, 0.3], 0.0, 0.0);
        // A ball resting on the bowl's floor (8 mm thick).
        let ball = object("sphere")
            .unwrap()
            .scene_object("ball", [0.4, 0.3], 0.0, 0.008);
        assert_eq!(kinds(&scene(vec![plate, cube, bowl, ball])), vec![]);
    }

    #[test]
    fn overlap_floating_sunk_off_table_and_reach_are_reported() {
        let a = object("cube")
            .unwrap()
            .scene_object("a", [0.4, 0.0], 0.0, 0.0);
        let b = object("cube")
            .unwrap()
            .scene_object("b", [0.42, 0.0], 0.0, 0.0);
        let mut high = object("can")
            .unwrap()
            .scene_object("high", [0.3, 0.3], 0.0, 0.0);
        high.pose.position[2] += 0.03;
        let mut low = object("can")
            .unwrap()
            .scene_object("low", [0.3, -0.3], 0.0, 0.0);
        low.pose.position[2] -= 0.02;
        let off = object("cube")
            .unwrap()
            .scene_object("off", [1.2, 0.0], 0.0, 0.0);
        let far = object("cube")
            .unwrap()
            .scene_object("far", [0.6, 0.7], 0.0, 0.0);
        let k = kinds(&scene(vec![a, b, high, low, off, far]));
        assert!(k.contains(&("a".into(), WarningKind::Overlap)), "{k:?}");
        assert!(k.contains(&("high".into(), WarningKind::Floating)), "{k:?}");
        assert!(k.contains(&("low".into(), WarningKind::Sunk)), "{k:?}");
        assert!(k.contains(&("off".into(), WarningKind::OffTable)), "{k:?}");
        assert!(
            k.contains(&("far".into(), WarningKind::OutOfReach)),
            "{k:?}"
        );
        assert_eq!(k.len(), 6, "{k:?}"); // off is also out of reach
        let msg = &scene_warnings(&scene(vec![
            object("cube")
                .unwrap()
                .scene_object("a", [0.4, 0.0], 0.0, 0.0),
            object("cube")
                .unwrap()
                .scene_object("b", [0.42, 0.0], 0.0, 0.0),
        ]))[0]
            .message;
        assert!(msg.contains("`a` and `b` overlap by 3.0 cm"), "{msg}");
    }

    #[test]
    fn deep_overlaps_and_objects_under_the_table_are_errors() {
        let severity = |objects: Vec<SceneObject>| -> Vec<(WarningKind, Severity)> {
            scene_warnings(&scene(objects))
                .into_iter()
                .map(|w| (w.kind, w.severity))
                .collect()
        };
        let cube = |id: &str, x: f64| object("cube").unwrap().scene_object(id, [x, 0.0], 0.0, 0.0);
        // 3 cm into a 5 cm cube: deep. 5 mm: shallow.
        assert_eq!(
            severity(vec![cube("a", 0.4), cube("b", 0.42)]),
            vec![(WarningKind::Overlap, Severity::Error)]
        );
        assert_eq!(
            severity(vec![cube("a", 0.4), cube("b", 0.445)]),
            vec![(WarningKind::Overlap, Severity::Warning)]
        );
        let mut low = cube("low", 0.4);
        low.pose.position[2] -= 0.02; // centre still above the top
        assert_eq!(
            severity(vec![low.clone()]),
            vec![(WarningKind::Sunk, Severity::Warning)]
        );
        low.pose.position[2] = -0.01; // centre under the top
        assert_eq!(
            severity(vec![low]),
            vec![(WarningKind::Sunk, Severity::Error)]
        );
        for w in scene_warnings(&scene(vec![cube("a", 0.4), cube("b", 0.42)])) {
            assert_eq!(w.code, Code::SceneOverlap);
            assert!(w.is_error());
        }
    }

    #[test]
    fn nan_positions_do_not_panic() {
        let mut a = object("cube")
            .unwrap()
            .scene_object("a", [0.4, 0.0], 0.0, 0.0);
        a.pose.position[0] = f64::NAN;
        let b = object("cube")
            .unwrap()
            .scene_object("b", [0.4, 0.0], 0.0, 0.0);
        assert_eq!(kinds(&scene(vec![a, b])), vec![]);
    }
}
