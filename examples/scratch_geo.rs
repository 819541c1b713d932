use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use vlamotor::motion::geometry::*;
fn main() {
    let rot = UnitQuaternion::from_quaternion(Quaternion::new(
        0.10697076079271771,
        0.9942621668028142,
        0.0,
        0.0,
    ));
    let pose = Isometry3::from_parts(
        Translation3::new(0.2747516631042829, 0.22129141180188755, 0.0),
        rot,
    );
    let a = Point3::new(0.0, 0.1439286232825142, -0.2714965940881034);
    let b = Point3::new(-0.3220885671668913, 0.2986812565103103, 0.0);
    let (r, hh) = (0.14861643084410356, 0.18678571795290164);
    let x = Prim::Capsule { a, b, radius: 0.01 };
    let y = Prim::Cylinder {
        pose,
        radius: r,
        half_height: hh,
    };
    println!(
        "ours {} parry {}",
        distance(&x, &y),
        vlamotor::motion::convert::parry_distance(&x, &y)
    );
    let mut best = f64::INFINITY;
    for i in 0..=100000 {
        let t = i as f64 / 100000.0;
        let p = a + (b - a) * t;
        let l = pose.inverse_transform_point(&p).coords;
        let dr = (l.x.hypot(l.y) - r).max(0.0);
        let dz = (l.z.abs() - hh).max(0.0);
        best = best.min(dr.hypot(dz));
    }
    println!("brute {}", best - 0.01);
}
