//! A whole run, end to end and on one thread: check the 10-step pick-and-place
//! `benches/programs/pick_and_place.repair`, then ground it (IK, planning) and simulate it
//! in rapier from a freshly built and settled world, as `vlamotor run` does.
//! Target (the issue): under 300 ms wall per run, physics at least 100× real time.

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};

use vlamotor::check::input::detect_form;
use vlamotor::check::{CheckOptions, check_text};
use vlamotor::exec::run::{RunOptions, run_program, run_program_timed};
use vlamotor::scene::Scene;
use vlamotor::skills::Registry;

const PROGRAM: &str = "benches/programs/pick_and_place.repair";
const SCENE: &str = "examples/put_on/coke_can_on_plate.scene.json";

fn bench(c: &mut Criterion) {
    let registry = Registry::builtin();
    let scene = Scene::from_path(Path::new(SCENE)).expect("example scene");
    let text = std::fs::read_to_string(PROGRAM).expect("bench program");
    let options = CheckOptions {
        scene: Some(&scene),
        ..CheckOptions::default()
    };
    let form = detect_form(PROGRAM, &text);
    let program = check_text(&text, form, &registry, &options)
        .program
        .expect("the bench program checks");
    // The workload must be a successful run, or the figure would time a failure.
    let (report, timings) = run_program_timed(&program, &scene, &registry, &RunOptions::default())
        .expect("the scene builds");
    assert!(report.success, "{:?}", report.feedback);
    assert_eq!(report.steps.len(), 10);
    eprintln!(
        "run: {:.2} s simulated in {} steps; one run: physics {:.1} ms ({:.0}× real time), ground {:.1} ms",
        timings.simulated_s,
        timings.steps,
        timings.physics_wall().as_secs_f64() * 1e3,
        timings.real_time_factor().unwrap_or(f64::NAN),
        timings.ground.as_secs_f64() * 1e3,
    );

    let mut group = c.benchmark_group("run");
    // A run takes tens of milliseconds: 20 samples over 10 s keep the bench under a minute.
    group.sample_size(20);
    group.measurement_time(Duration::from_secs(10));
    group.bench_function("check_ground_simulate_pick_and_place_10_steps", |b| {
        b.iter(|| {
            let program = check_text(black_box(&text), form, &registry, &options)
                .program
                .expect("checks");
            run_program(&program, &scene, &registry, &RunOptions::default()).expect("runs")
        })
    });
    group.bench_function("ground_simulate_only", |b| {
        b.iter(|| run_program(&program, &scene, &registry, &RunOptions::default()).expect("runs"))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
