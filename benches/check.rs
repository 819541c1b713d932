//! `vlm-check` speed on a typical answer: a 10-step JSON program in a markdown fence with
//! one trailing comma, and the same program as DSL. Target: p50 under 100 µs per program.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

use vlamotor::check::CheckOptions;
use vlamotor::check::vlm::{VlmOptions, vlm_check};
use vlamotor::scene::Scene;
use vlamotor::skills::Registry;

const JSON_ANSWER: &str = r#"Here is the repair program:
```json
{"task": {"kind": "put_on", "object": "coke_can", "target": "blue_plate"},
 "steps": [
  {"step": 1, "skill": "relocalize_object", "arguments": {"object": "coke_can"}},
  {"step": 2, "skill": "recenter_grasp_point", "arguments": {"object": "coke_can"}},
  {"step": 3, "skill": "change_gripper_width", "arguments": {"width": 0.075}},
  {"step": 4, "skill": "move_to_pregrasp", "arguments": {"object": "coke_can", "clearance": 0.1}},
  {"step": 5, "skill": "retry_grasp", "arguments": {"object": "coke_can"}},
  {"step": 6, "skill": "stabilize_grasp", "arguments": {"object": "coke_can"}},
  {"step": 7, "skill": "move_to_preplace", "arguments": {"target": "blue_plate"}},
  {"step": 8, "skill": "place_with_offset", "arguments": {"target": "blue_plate", "dy": -0.01}},
  {"step": 9, "skill": "release_object", "arguments": {}},
  {"step": 10, "skill": "verify_success", "arguments": {"object": "coke_can", "target": "blue_plate", "kind": "put_on"}},
 ]}
```
"#;

const DSL_ANSWER: &str = "task put_on(coke_can, blue_plate)

relocalize_object(coke_can)
recenter_grasp_point(coke_can)
change_gripper_width(7.5 cm)
move_to_pregrasp(coke_can, clearance: 10 cm)
retry_grasp(coke_can)
stabilize_grasp(coke_can)
move_to_preplace(blue_plate)
place_with_offset(blue_plate, dy: -1 cm)
release_object()
verify_success(coke_can, blue_plate, put_on)
";

fn bench(c: &mut Criterion) {
    let registry = Registry::builtin();
    let scene = Scene::from_path(std::path::Path::new(
        "examples/put_on/coke_can_on_plate.scene.json",
    ))
    .expect("example scene");
    let options = VlmOptions {
        check: CheckOptions {
            scene: Some(&scene),
            ..CheckOptions::default()
        },
        strict: false,
    };
    let json = vlm_check(JSON_ANSWER, &registry, &options);
    assert!(
        json.report.ok() && json.report.diagnostics.len() == 2,
        "{:?}",
        json.report.diagnostics
    );
    assert!(vlm_check(DSL_ANSWER, &registry, &options).report.ok());
    c.bench_function("vlm_check/json_fenced_10_steps", |b| {
        b.iter(|| vlm_check(black_box(JSON_ANSWER), &registry, &options))
    });
    c.bench_function("vlm_check/dsl_10_steps", |b| {
        b.iter(|| vlm_check(black_box(DSL_ANSWER), &registry, &options))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
