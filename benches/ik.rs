//! IK and FK speed on the Panda: `cargo bench --bench ik`.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use vlamotor::motion::bench::random_ik_problems;
use vlamotor::robot::{Ik, IkOptions, Robot};

fn bench_ik(c: &mut Criterion) {
    let robot = Robot::panda();
    let ready = robot.ready_pose();
    let targets: Vec<_> = random_ik_problems(&robot, 256, 1)
        .iter()
        .filter_map(|t| t.to_pose().ok())
        .collect();
    let ik = Ik::new(&robot);
    let options = IkOptions::default();
    c.bench_function("fk_tcp", |b| {
        b.iter(|| black_box(robot.fk(black_box(&ready))))
    });
    c.bench_function("jacobian", |b| {
        b.iter(|| black_box(robot.jacobian(black_box(&ready))))
    });
    let mut i = 0;
    c.bench_function("ik_random_pose_from_ready", |b| {
        b.iter(|| {
            i = (i + 1) % targets.len();
            black_box(ik.solve(&targets[i], &ready, &options).ok())
        })
    });
    let numeric = IkOptions {
        use_analytic: false,
        ..IkOptions::default()
    };
    c.bench_function("ik_random_pose_numeric_only", |b| {
        b.iter(|| {
            i = (i + 1) % targets.len();
            black_box(ik.solve(&targets[i], &ready, &numeric).ok())
        })
    });
}

criterion_group!(benches, bench_ik);
criterion_main!(benches);
