use nalgebra::Vector3;
use vlamotor::motion::CollisionWorld;
use vlamotor::robot::random::Rng;
use vlamotor::robot::{JointConfig, Pose, Robot};
fn main() {
    let robot = Robot::panda();
    let w0 = CollisionWorld::new(robot.clone(), 0.0);
    let mut w = w0.clone();
    w.add_box(
        "table",
        Pose::translation(0.3, 0.0, -0.025),
        Vector3::new(0.8, 0.6, 0.025),
    )
    .unwrap();
    println!("self pairs {}", w.self_pair_count());
    let mut rng = Rng::new(1);
    let n = 20000;
    let qs: Vec<JointConfig> = (0..n)
        .map(|_| {
            JointConfig::from_iterator(
                7,
                robot.limits().iter().map(|l| rng.uniform(l.lower, l.upper)),
            )
        })
        .collect();
    let free: Vec<JointConfig> = qs.iter().filter(|q| w.is_free(q)).cloned().collect();
    let t = std::time::Instant::now();
    let mut s = 0.0;
    for q in &free {
        s += robot.fk(q).translation.x;
    }
    println!("fk {:?}", t.elapsed() / free.len() as u32);
    let mut frames = Vec::new();
    let t = std::time::Instant::now();
    for q in &free {
        robot.frames_into(q.as_slice(), 0.08, &mut frames);
        s += frames[3].translation.x;
    }
    println!("frames {:?}", t.elapsed() / free.len() as u32);
    let t = std::time::Instant::now();
    for q in &free {
        if w0.is_free(q) {
            s += 1.0;
        }
    }
    println!("self only free {:?}", t.elapsed() / free.len() as u32);
    let t = std::time::Instant::now();
    for q in &free {
        if w.is_free(q) {
            s += 1.0;
        }
    }
    println!("table free {:?} {s}", t.elapsed() / free.len() as u32);
}
