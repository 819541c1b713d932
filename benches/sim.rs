//! Physics speed: µs per 240 Hz step of a whole-arm tabletop scene (the Panda's 11 link
//! bodies, five objects, the arm moving through them with the gripper closing).

use criterion::{Criterion, criterion_group, criterion_main};
use vlamotor::robot::Robot;
use vlamotor::scene::Scene;
use vlamotor::sim::catalog::object;
use vlamotor::sim::{World, WorldOptions};

fn scene() -> Scene {
    let place = |kind: &str, id: &str, xy: [f64; 2]| {
        object(kind)
            .expect("catalog kind")
            .scene_object(id, xy, 0.3, 0.0)
    };
    Scene::with_objects(vec![
        place("cube", "cube", [0.45, 0.1]),
        place("can", "can", [0.5, -0.12]),
        place("sphere", "ball", [0.35, 0.25]),
        place("bowl", "bowl", [0.6, 0.2]),
        place("basket", "basket", [0.4, -0.35]),
    ])
}

fn bench(c: &mut Criterion) {
    let robot = Robot::panda();
    let s = scene();
    let ready = robot.ready_pose().as_slice().to_vec();
    let mut world = World::new(&s, &robot, WorldOptions::default()).expect("scene builds");
    world.set_gripper(0.02).expect("finite");
    let mut k = 0u64;
    c.bench_function("sim/step_240hz_whole_arm_5_objects", |b| {
        b.iter(|| {
            // A slow joint-space sway over the table: links move and contacts change.
            let t = k as f64 / 240.0;
            let mut q = ready.clone();
            q[0] += 0.4 * (0.5 * t).sin();
            q[1] += 0.5 * (0.3 * t).sin().abs();
            q[3] += 0.3 * (0.3 * t).sin().abs();
            world.set_arm_target(&q).expect("within limits");
            world.step();
            k += 1;
        })
    });
    // Settled scene, arm still: the common case between motions.
    let mut still = World::new(&s, &robot, WorldOptions::default()).expect("scene builds");
    still.settle(2.0);
    c.bench_function("sim/step_240hz_at_rest", |b| b.iter(|| still.step()));
    c.bench_function("sim/world_new", |b| {
        b.iter(|| World::new(&s, &robot, WorldOptions::default()).expect("scene builds"))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
