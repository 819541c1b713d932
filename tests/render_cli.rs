//! `vlamotor render` and `vlamotor bench render` run as a user runs them.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use vlamotor::render::RgbImage;

fn vlamotor(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vlamotor"))
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .expect("run vlamotor")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("vlamotor-render-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn example(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples")
        .join(name)
        .display()
        .to_string()
}

fn png_header(path: &Path) -> (u32, u32, u8, u8) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    (be(16), be(20), bytes[24], bytes[25])
}

#[test]
fn writes_rgb_depth_seg_and_ids() {
    let dir = temp_dir("all");
    let p = |n: &str| dir.join(n).display().to_string();
    let out = vlamotor(&[
        "render",
        "--scene",
        &example("put_on/coke_can_on_plate.scene.json"),
        "--width",
        "80",
        "--height",
        "60",
        "-o",
        &p("rgb.png"),
        "--depth",
        &p("depth.png"),
        "--seg",
        &p("seg.png"),
        "--seg-ids",
        &p("ids.json"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.stdout.is_empty(), "human mode prints no data");
    let rgb = RgbImage::from_png(&std::fs::read(dir.join("rgb.png")).unwrap()).unwrap();
    assert_eq!((rgb.width, rgb.height), (80, 60));
    // 16-bit greyscale depth, indexed-colour segmentation.
    assert_eq!(png_header(&dir.join("depth.png")), (80, 60, 16, 0));
    assert_eq!(png_header(&dir.join("seg.png")), (80, 60, 8, 3));
    let ids: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("ids.json")).unwrap()).unwrap();
    assert_eq!(ids[1]["kind"], "table");
    assert_eq!(ids[3]["object"], "coke_can");
    assert_eq!(ids[3]["id"], 3);
    assert_eq!(ids[5]["object"], "sponge");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn perturbation_seed_is_reproducible_and_reported() {
    let dir = temp_dir("perturb");
    let run = |name: &str, seed: &str| {
        let path = dir.join(name);
        let out = vlamotor(&[
            "render",
            "--scene",
            &example("pick_up/cube.scene.json"),
            "--camera",
            "front",
            "--width",
            "48",
            "--height",
            "48",
            "-o",
            &path.display().to_string(),
            "--perturb-seed",
            seed,
            "--format",
            "json",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        (std::fs::read(path).unwrap(), summary)
    };
    let (a, summary) = run("a.png", "11");
    let (b, _) = run("b.png", "11");
    let (c, _) = run("c.png", "12");
    assert_eq!(a, b);
    assert_ne!(a, c);
    let scale = summary["perturbation"]["lighting_scale"].as_f64().unwrap();
    assert!((0.05..=20.0).contains(&scale));
    assert_eq!(summary["width"], 48);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_camera_is_a_usage_error_with_a_message() {
    let dir = temp_dir("bad");
    let scene = dir.join("bad.scene.json");
    let text = std::fs::read_to_string(example("pick_up/cube.scene.json")).unwrap();
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    value["camera"] = serde_json::json!({"position": [1.0, 0.0, 1.0], "look_at": [1.0, 0.0, 1.0]});
    std::fs::write(&scene, value.to_string()).unwrap();
    let out_png = dir.join("x.png").display().to_string();
    let out = vlamotor(&[
        "render",
        "--scene",
        &scene.display().to_string(),
        "-o",
        &out_png,
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    // The scene loader or the renderer refuses it, naming the field either way.
    assert!(
        stderr.contains("look_at") || stderr.contains("looks at its own position"),
        "{stderr}"
    );
    assert!(!dir.join("x.png").exists(), "no image for a bad camera");

    let out = vlamotor(&[
        "render",
        "--scene",
        &example("pick_up/cube.scene.json"),
        "--width",
        "0",
        "-o",
        &out_png,
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("at least 1"));

    let out = vlamotor(&[
        "render",
        "--scene",
        &example("pick_up/cube.scene.json"),
        "--camera",
        "top",
        "--height",
        "5000",
        "-o",
        &out_png,
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("at most 4096"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn looking_at_nothing_warns_but_succeeds() {
    let dir = temp_dir("nothing");
    let scene = dir.join("up.scene.json");
    let text = std::fs::read_to_string(example("pick_up/cube.scene.json")).unwrap();
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    value["camera"] = serde_json::json!({"position": [0.3, 0.0, 1.0], "look_at": [0.3, 0.0, 2.0],
                                         "width": 32, "height": 32});
    std::fs::write(&scene, value.to_string()).unwrap();
    let out_png = dir.join("x.png");
    let out = vlamotor(&[
        "render",
        "--scene",
        &scene.display().to_string(),
        "-o",
        &out_png.display().to_string(),
    ]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("sees neither the table"));
    assert_eq!(png_header(&out_png).0, 32, "the scene camera's size");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bench_render_reports_times() {
    let out = vlamotor(&[
        "bench",
        "render",
        "--width",
        "32",
        "--height",
        "32",
        "--iterations",
        "3",
        "--format",
        "json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["frames"], 3);
    assert!(v["median_ms"].as_f64().unwrap() > 0.0);
}
