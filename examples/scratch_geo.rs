use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use vlamotor::motion::geometry::*;
fn main() {
    let rot = UnitQuaternion::from_quaternion(Quaternion::new(
        0.021209945730114147,
        0.22770167470104558,
        -0.9693038947159858,
        -0.09028867719091893,
    ));
    let pose = Isometry3::from_parts(
        Translation3::new(
            -0.06810463860673044,
            -0.173421314569656,
            0.29541321949669513,
        ),
        rot,
    );
    let half = Vector3::new(0.01, 0.038652701033574634, 0.01);
    let a = Point3::new(0.0, -0.21946600334720764, -0.23917562428232464);
    let b = Point3::new(0.0, -0.03339816833778856, 0.0);
    let rc = 0.0716484586881787;
    let x = Prim::Box { pose, half };
    let y = Prim::Capsule { a, b, radius: rc };
    println!(
        "ours {} parry {}",
        distance(&x, &y),
        vlamotor::motion::convert::parry_distance(&x, &y)
    );
    let mut best = f64::INFINITY;
    let n = 60;
    for i in 0..=n {
        for j in 0..=n {
            for k in 0..=n {
                let l = Point3::new(
                    half.x * (2.0 * i as f64 / n as f64 - 1.0),
                    half.y * (2.0 * j as f64 / n as f64 - 1.0),
                    half.z * (2.0 * k as f64 / n as f64 - 1.0),
                );
                best = best.min(point_segment_sq(&(pose * l), &a, &b).sqrt());
            }
        }
    }
    println!("brute {}", best - rc);
}
