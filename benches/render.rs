//! Frame time of the renderer: RGB + depth + segmentation of the put-on example with the
//! Panda at its ready pose (12 link capsules, 2 finger boxes), from the front camera, at policy and thumbnail sizes.
//! Targets on the 2-core development machine: 224 × 224 under 10 ms, 64 × 64 under 1 ms.

use criterion::{Criterion, criterion_group, criterion_main};

use vlamotor::render::{CameraView, PinholeCamera, RenderOptions, RobotGeometry, World};
use vlamotor::robot::Robot;
use vlamotor::scene::{READY_JOINTS, Scene};

fn render(c: &mut Criterion) {
    let scene: Scene = serde_json::from_str(include_str!(
        "../examples/put_on/coke_can_on_plate.scene.json"
    ))
    .unwrap();
    let arm = RobotGeometry::posed(&Robot::panda(), &READY_JOINTS, 0.08, [0.0; 3]).unwrap();
    let world = World::new(&scene, Some(&arm)).unwrap();
    let mut group = c.benchmark_group("render");
    for (w, h) in [(224, 224), (64, 64)] {
        let camera = PinholeCamera::view(CameraView::Front, &scene, w, h).unwrap();
        for (name, threads) in [("auto threads", 0), ("2 threads", 2), ("1 thread", 1)] {
            let options = RenderOptions {
                threads,
                ..RenderOptions::default()
            };
            group.bench_function(format!("{w}x{h} {name}"), |b| {
                b.iter(|| world.render(&camera, &options).unwrap())
            });
        }
    }
    let camera = PinholeCamera::view(CameraView::Front, &scene, 224, 224).unwrap();
    let frame = world.render(&camera, &RenderOptions::default()).unwrap();
    group.bench_function("224x224 rgb png encode", |b| {
        b.iter(|| frame.rgb.to_png().unwrap())
    });
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
