use nalgebra::Point3;
use vlamotor::motion::convert::parry_distance;
use vlamotor::motion::geometry::*;
fn main() {
    let (a1, b1, r1) = (
        Point3::new(0.2578500454506441, 0.0, 0.26844589895605236),
        Point3::new(
            -0.06264827523486836,
            -0.15119368904195596,
            0.25024567477261067,
        ),
        0.05631254368658782,
    );
    let (a2, b2, r2) = (
        Point3::new(
            -0.1231616042256782,
            -0.2531282066977062,
            0.12409941822446922,
        ),
        Point3::new(0.0, 0.06123728253752533, -0.37389495102266795),
        0.047866221567837555,
    );
    let x = Prim::Capsule {
        a: a1,
        b: b1,
        radius: r1,
    };
    let y = Prim::Capsule {
        a: a2,
        b: b2,
        radius: r2,
    };
    let mut best = f64::INFINITY;
    for i in 0..=3000 {
        for j in 0..=3000 {
            let p = a1 + (b1 - a1) * (i as f64 / 3000.0);
            let q = a2 + (b2 - a2) * (j as f64 / 3000.0);
            best = best.min((p - q).norm());
        }
    }
    println!(
        "ours {} parry {} brute {}",
        distance(&x, &y),
        parry_distance(&x, &y),
        best - r1 - r2
    );
}
