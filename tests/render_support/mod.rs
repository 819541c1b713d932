//! Shared fixtures of the render tests: the fixed scene and the reference-image check.

#![allow(dead_code)]

use std::path::PathBuf;

use nalgebra::Isometry3;
use vlamotor::render::{RgbImage, RobotGeometry, differing_fraction, link_pose};
use vlamotor::robot::Robot;
use vlamotor::scene::READY_JOINTS;
use vlamotor::scene::Scene;

/// The put-on example scene (can, plate, sponge), parsed from the repository.
pub fn put_on_scene() -> Scene {
    serde_json::from_str(include_str!(
        "../../examples/put_on/coke_can_on_plate.scene.json"
    ))
    .unwrap()
}

/// The put-into example scene (cube, basket).
pub fn put_into_scene() -> Scene {
    serde_json::from_str(include_str!(
        "../../examples/put_into/cube_into_basket.scene.json"
    ))
    .unwrap()
}

/// The embedded Panda at its ready pose, gripper open, base at the origin.
pub fn panda_ready() -> RobotGeometry {
    RobotGeometry::posed(&Robot::panda(), &READY_JOINTS, 0.08, [0.0; 3]).unwrap()
}

/// The Panda hand's pose at the ready configuration (the wrist camera's frame).
pub fn ready_hand() -> Isometry3<f64> {
    link_pose(&Robot::panda(), &READY_JOINTS, 0.08, [0.0; 3], "panda_hand")
        .unwrap()
        .unwrap()
}

/// Pixels may differ by at most this much per channel (out of 255)…
pub const TOLERANCE: u8 = 8;
/// …except this share of them.
pub const MAX_DIFFERING: f64 = 0.01;

/// Compare `image` with the reference `tests/data/render/<name>.png`; with
/// `VLAMOTOR_UPDATE_RENDERS=1`, write the reference instead.
pub fn check_reference(name: &str, image: &RgbImage) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/render")
        .join(format!("{name}.png"));
    if std::env::var_os("VLAMOTOR_UPDATE_RENDERS").is_some_and(|v| v == "1") {
        vlamotor::fsio::write_atomic(&path, &image.to_png().unwrap()).unwrap();
        return;
    }
    let bytes = std::fs::read(&path).unwrap_or_else(|e| {
        panic!(
            "missing reference {}: {e}; run with VLAMOTOR_UPDATE_RENDERS=1 to create it",
            path.display()
        )
    });
    let reference = RgbImage::from_png(&bytes).unwrap();
    let differing = differing_fraction(image, &reference, TOLERANCE);
    if differing > MAX_DIFFERING {
        let actual = std::env::temp_dir().join(format!("vlamotor-render-{name}.png"));
        vlamotor::fsio::write_atomic(&actual, &image.to_png().unwrap()).unwrap();
        panic!(
            "{name}: {:.2} % of pixels differ from {} by more than {TOLERANCE}/255 (allowed {:.2} %); \
             the new image is at {}; if the change is intended, rerun with VLAMOTOR_UPDATE_RENDERS=1",
            differing * 100.0,
            path.display(),
            MAX_DIFFERING * 100.0,
            actual.display()
        );
    }
}
