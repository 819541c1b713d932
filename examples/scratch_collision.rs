use nalgebra::Vector3;
use vlamotor::motion::CollisionWorld;
use vlamotor::robot::random::Rng;
use vlamotor::robot::{JointConfig, Pose, Robot};
fn main() {
    let robot = Robot::panda();
    let mut w = CollisionWorld::new(robot.clone(), 0.0);
    println!("self pairs {}", w.self_pair_count());
    w.add_box(
        "table",
        Pose::translation(0.3, 0.0, -0.025),
        Vector3::new(0.8, 0.6, 0.025),
    )
    .unwrap();
    println!("ignored {:?}", w.ignored());
    println!("ready {:?}", w.contacts(&robot.ready_pose()));
    let mut rng = Rng::new(1);
    let mut selfc = 0;
    let mut free = 0;
    let n = 20000;
    let t = std::time::Instant::now();
    for k in 0..n {
        let q = JointConfig::from_iterator(
            7,
            robot.limits().iter().map(|l| rng.uniform(l.lower, l.upper)),
        );
        let c = w.contacts(&q);
        if c.is_empty() {
            free += 1;
        }
        if c.iter()
            .any(|c| c.kind == vlamotor::motion::ContactKind::SelfCollision)
        {
            selfc += 1;
            if k < 400 {
                println!(
                    "{:?} {:?}",
                    q.as_slice(),
                    c.iter()
                        .filter(|c| c.kind == vlamotor::motion::ContactKind::SelfCollision)
                        .map(|c| (&c.link, &c.other, c.distance))
                        .collect::<Vec<_>>()
                );
            }
        }
    }
    println!("free {free}/{n} self {selfc} in {:?}", t.elapsed());
    let t = std::time::Instant::now();
    let mut f = 0;
    for _ in 0..n {
        let q = JointConfig::from_iterator(
            7,
            robot.limits().iter().map(|l| rng.uniform(l.lower, l.upper)),
        );
        if w.is_free(&q) {
            f += 1;
        }
    }
    println!("is_free {f} {:?} per check", t.elapsed() / n);
}
