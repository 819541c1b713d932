//! Collision checking and planning on the shipped tabletop problems: `cargo bench --bench plan`.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;
use vlamotor::motion::bench::{Goal, LoadedProblem, PlanProblem, load_problem};
use vlamotor::motion::{Planner, PlannerOptions};
use vlamotor::rng::SplitMix64 as Rng;
use vlamotor::robot::JointConfig;

fn problems() -> Vec<LoadedProblem> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/problems/tabletop_plan.json");
    let text = std::fs::read_to_string(&path).expect("benches/problems/tabletop_plan.json");
    let problems: Vec<PlanProblem> = serde_json::from_str(&text).expect("problem file");
    let base = path.parent().unwrap_or(Path::new("."));
    problems
        .iter()
        .enumerate()
        .filter_map(|(i, p)| load_problem(p, i, base, 0.0).ok())
        .collect()
}

fn bench_plan(c: &mut Criterion) {
    let loaded = problems();
    let world = &loaded[0].world;
    let robot = world.robot();
    let mut rng = Rng::new(3);
    let configs: Vec<JointConfig> = (0..1024)
        .map(|_| {
            JointConfig::from_iterator(
                7,
                robot.limits().iter().map(|l| rng.uniform(l.lower, l.upper)),
            )
        })
        .collect();
    let free: Vec<JointConfig> = configs
        .iter()
        .filter(|q| world.is_free(q))
        .cloned()
        .collect();
    let mut i = 0;
    c.bench_function("collision_check_random", |b| {
        b.iter(|| {
            i = (i + 1) % configs.len();
            black_box(world.is_free(&configs[i]))
        })
    });
    c.bench_function("collision_check_free", |b| {
        b.iter(|| {
            i = (i + 1) % free.len();
            black_box(world.is_free(&free[i]))
        })
    });
    let options = PlannerOptions::default();
    let mut k = 0;
    c.bench_function("plan_tabletop_pregrasp", |b| {
        b.iter(|| {
            k = (k + 1) % loaded.len();
            let p = &loaded[k];
            let planner = Planner::new(&p.world, options.clone());
            let result = match &p.goal {
                Goal::Joints(q) => planner.plan(&p.start, &JointConfig::from_row_slice(q)),
                Goal::Pose(t) => planner.plan_to_pose(&p.start, &t.to_pose().expect("pose")),
            };
            black_box(result.is_ok())
        })
    });
}

criterion_group!(benches, bench_plan);
criterion_main!(benches);
