//! `vlamotor render` and `vlamotor bench render` run as a user runs them.

mod cli_support;

use std::path::{Path, PathBuf};
use std::process::Command;

use cli_support::{example, json_ok, vlamotor};

use vlamotor::render::RgbImage;

fn temp_dir(name: &str) -> PathBuf {
    cli_support::temp_dir("render-cli", name)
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
        let summary = json_ok(&[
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
    let v = json_ok(&[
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
    assert_eq!(v["frames"], 3);
    assert!(v["median_ms"].as_f64().unwrap() > 0.0);
}

#[test]
fn a_run_is_filmed_recorded_and_summed_up_in_a_contact_sheet() {
    let dir = temp_dir("run");
    let p = |n: &str| dir.join(n).display().to_string();
    let report = json_ok(&[
        "run",
        &example("pick_up/missed_cube.repair"),
        "--scene",
        &example("pick_up/cube.scene.json"),
        "--width",
        "64",
        "--height",
        "48",
        "--frame-rate",
        "5",
        "--frames",
        &p("frames"),
        "--sheet",
        &p("sheet.png"),
        "--record",
        &p("run.mcap"),
        "--save-state",
        &p("end.json"),
        "--format",
        "json",
    ]);
    let steps = report["steps"].as_array().unwrap();
    let duration = report["duration_s"].as_f64().unwrap();

    // Frames: one per 0.2 s of the run, each a 64 × 48 RGB PNG, listed with its time.
    let index: Vec<serde_json::Value> =
        serde_json::from_slice(&std::fs::read(dir.join("frames/frames.json")).unwrap()).unwrap();
    let expected = (duration / 0.2).floor() as usize + 1;
    assert!(
        index.len().abs_diff(expected) <= 1,
        "{} frames for {duration} s",
        index.len()
    );
    for (k, entry) in index.iter().enumerate() {
        let file = entry["file"].as_str().unwrap();
        assert_eq!(file, format!("frame_{k:05}.png"));
        assert_eq!(png_header(&dir.join("frames").join(file)), (64, 48, 8, 2));
    }
    // The arm moves between the first and the last frame.
    let first =
        RgbImage::from_png(&std::fs::read(dir.join("frames/frame_00000.png")).unwrap()).unwrap();
    let last_name = index.last().unwrap()["file"].as_str().unwrap();
    let last =
        RgbImage::from_png(&std::fs::read(dir.join("frames").join(last_name)).unwrap()).unwrap();
    assert!(vlamotor::render::differing_fraction(&first, &last, 10) > 0.01);

    // The contact sheet: start, every step's end, final; four columns.
    let cells = steps.len() + 2;
    let (w, h, _, _) = png_header(&dir.join("sheet.png"));
    let rows = cells.div_ceil(4) as u32;
    assert!((4 * 64..4 * 64 + 4 * 20).contains(&w), "{w}");
    assert!(
        (rows * 48..rows * (48 + 40)).contains(&h),
        "{h} for {rows} rows"
    );

    // The recording carries the same frames as foxglove.CompressedImage.
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let images = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/camera/image")
        .count();
    assert_eq!(images, index.len());
    // With images, the chunks are zstd unless `--compression none` says otherwise.
    assert_eq!(chunk_compressions(&bytes), ["zstd"]);
    python_reads_images(&dir.join("run.mcap"), index.len());

    // `render --state` draws the end of the run: the cube is no longer where it started.
    let summary = json_ok(&[
        "render",
        "--scene",
        &example("pick_up/cube.scene.json"),
        "--state",
        &p("end.json"),
        "--width",
        "64",
        "--height",
        "48",
        "-o",
        &p("end.png"),
        "--format",
        "json",
    ]);
    assert!((summary["time_s"].as_f64().unwrap() - duration).abs() < 0.01);
    let end = RgbImage::from_png(&std::fs::read(dir.join("end.png")).unwrap()).unwrap();
    assert!(vlamotor::render::differing_fraction(&last, &end, 10) < 0.02);
    assert!(vlamotor::render::differing_fraction(&first, &end, 10) > 0.01);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The compressions of a recording's chunks, each named once.
fn chunk_compressions(bytes: &[u8]) -> Vec<String> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let names: std::collections::BTreeSet<String> = summary
        .chunk_indexes
        .iter()
        .map(|c| c.compression.clone())
        .collect();
    names.into_iter().collect()
}

#[test]
fn run_compresses_recordings_as_asked() {
    let dir = temp_dir("compression");
    let record = |name: &str, extra: &[&str]| {
        let path = dir.join(name);
        let mut args = vec![
            "run",
            "examples/pick_up/missed_cube.repair",
            "--scene",
            "examples/pick_up/cube.scene.json",
            "--record",
            path.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let out = vlamotor(&args);
        // Whatever the verdict (0 or 1), the recording is written.
        assert!(
            out.status.code().is_some_and(|c| c < 2),
            "{extra:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::read(path).unwrap()
    };
    let plain = record("plain.mcap", &["--no-images"]);
    let zstd = record("zstd.mcap", &["--no-images", "--compression", "zstd"]);
    let images = record(
        "none.mcap",
        &["--width", "32", "--height", "24", "--compression", "none"],
    );
    assert_eq!(
        chunk_compressions(&plain),
        [""],
        "no images: uncompressed by default"
    );
    assert_eq!(chunk_compressions(&zstd), ["zstd"]);
    assert_eq!(chunk_compressions(&images), [""]);
    assert!(
        zstd.len() * 3 < plain.len(),
        "{} vs {}",
        zstd.len(),
        plain.len()
    );
    assert!(
        cli_support::mcap_messages(&zstd) == cli_support::mcap_messages(&plain),
        "zstd changed the messages"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The Python `mcap` reader (what Foxglove users script with) finds the images and decodes
/// them as PNG. CI installs it (`.ci/requirements.txt`) and sets `VLAMOTOR_REQUIRE_PYTHON`,
/// so there a missing reader fails the test instead of skipping it.
fn python_reads_images(path: &Path, expected: usize) {
    let script = r#"
import sys, json, base64
from mcap.reader import make_reader
n = 0
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(topics=["/camera/image"]):
        assert schema.name == "foxglove.CompressedImage", schema.name
        body = json.loads(message.data)
        assert body["format"] == "png"
        assert base64.b64decode(body["data"])[:8] == b"\x89PNG\r\n\x1a\n"
        n += 1
print(n)
"#;
    let out = Command::new("python3")
        .args(["-c", script, &path.display().to_string()])
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let n: usize = String::from_utf8_lossy(&o.stdout).trim().parse().unwrap();
            assert_eq!(n, expected);
        }
        other => {
            let why = match other {
                Ok(o) => String::from_utf8_lossy(&o.stderr).into_owned(),
                Err(e) => e.to_string(),
            };
            assert!(
                std::env::var_os("VLAMOTOR_REQUIRE_PYTHON").is_none(),
                "the Python mcap reader is required here: {why}"
            );
            eprintln!("skipping the Python mcap reader check: {why}");
        }
    }
}

#[test]
fn bad_frame_options_are_usage_errors() {
    let dir = temp_dir("badframes");
    let p = |n: &str| dir.join(n).display().to_string();
    let run = |extra: &[&str]| {
        let mut args = vec![
            "run",
            "--scene",
            "examples/pick_up/cube.scene.json",
            "examples/pick_up/missed_cube.repair",
        ];
        args.extend_from_slice(extra);
        vlamotor(&args)
    };
    let frames = p("f");
    for (extra, needle) in [
        (
            vec!["--frames", frames.as_str(), "--frame-rate", "0"],
            "frame rate",
        ),
        (
            vec!["--frames", frames.as_str(), "--frame-rate", "NaN"],
            "frame rate",
        ),
        (
            vec!["--frames", frames.as_str(), "--width", "0"],
            "at least 1",
        ),
        (vec!["--no-images"], "--record"),
        (vec!["--compression", "zstd"], "--record"),
        (
            vec!["--record", frames.as_str(), "--compression", "lz4"],
            "possible values: none, zstd",
        ),
    ] {
        let out = run(&extra);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{extra:?}: {stderr}");
        assert!(stderr.contains(needle), "{extra:?}: {stderr}");
    }
    assert!(
        !dir.join("f").exists(),
        "nothing is written on a usage error"
    );
    let out = vlamotor(&[
        "render",
        "--scene",
        "examples/pick_up/cube.scene.json",
        "--camera",
        "wrist",
        "--no-robot",
        "-o",
        &p("w.png"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("rides on the robot"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_wrist_camera_films_a_run_and_renders_a_scene() {
    let dir = temp_dir("wrist");
    let p = |n: &str| dir.join(n).display().to_string();
    let scene = example("pick_up/cube.scene.json");
    for camera in ["front", "wrist"] {
        let out = vlamotor(&[
            "run",
            &example("pick_up/missed_cube.repair"),
            "--scene",
            &scene,
            "--camera",
            camera,
            "--width",
            "48",
            "--height",
            "32",
            "--frames",
            &p(camera),
        ]);
        assert!(
            out.status.success(),
            "{camera}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let frame = |camera: &str, k: usize| {
        RgbImage::from_png(
            &std::fs::read(dir.join(camera).join(format!("frame_{k:05}.png"))).unwrap(),
        )
        .unwrap()
    };
    // The wrist view differs from the front view, and moves with the hand between frames.
    assert!(vlamotor::render::differing_fraction(&frame("front", 0), &frame("wrist", 0), 10) > 0.2);
    assert!(
        vlamotor::render::differing_fraction(&frame("wrist", 0), &frame("wrist", 20), 10) > 0.05
    );
    // `render --camera wrist` with a perturbation reports only the lighting it applied.
    let summary = json_ok(&[
        "render",
        "--scene",
        &scene,
        "--camera",
        "wrist",
        "--perturb-seed",
        "3",
        "-o",
        &p("w.png"),
        "--format",
        "json",
    ]);
    assert_eq!(
        summary["perturbation"]["camera"]["shift"],
        serde_json::json!([0.0, 0.0, 0.0])
    );
    assert_ne!(summary["perturbation"]["lighting_scale"], 1.0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn picture_problems_are_found_before_the_run_or_do_not_lose_it() {
    let dir = temp_dir("pictures");
    let p = |n: &str| dir.join(n).display().to_string();
    let scene = example("pick_up/cube.scene.json");
    let program = example("pick_up/missed_cube.repair");
    // A sheet wider than the limit is refused before anything runs or is written.
    let out = vlamotor(&[
        "run",
        &program,
        "--scene",
        &scene,
        "--width",
        "4096",
        "--height",
        "8",
        "--sheet",
        &p("sheet.png"),
        "--save-state",
        &p("end.json"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("contact sheet"), "{stderr}");
    assert!(!dir.join("end.json").exists(), "refused before the run");

    // Frames written into a folder that held a longer run's frames replace them.
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    std::fs::write(frames.join("frame_99999.png"), b"old").unwrap();
    std::fs::write(frames.join("notes.txt"), b"mine").unwrap();
    let report = json_ok(&[
        "run",
        &program,
        "--scene",
        &scene,
        "--width",
        "32",
        "--height",
        "24",
        "--frames",
        &p("frames"),
        "--save-state",
        &p("end.json"),
        "--format",
        "json",
    ]);
    assert!(report["steps"].is_array());
    assert!(
        !frames.join("frame_99999.png").exists(),
        "stale frame removed"
    );
    assert!(
        frames.join("notes.txt").exists(),
        "other files are left alone"
    );
    assert!(frames.join("frame_00000.png").exists());

    // A state from another scene is refused with a reason.
    let out = vlamotor(&[
        "render",
        "--scene",
        &example("put_on/coke_can_on_plate.scene.json"),
        "--state",
        &p("end.json"),
        "-o",
        &p("x.png"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("scene it was saved from"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn outputs_are_checked_before_any_work() {
    let dir = temp_dir("outputs");
    let missing = dir.join("nodir");
    let file = |n: &str| missing.join(n).display().to_string();
    for args in [
        vec![
            "run",
            "--scene",
            "examples/pick_up/cube.scene.json",
            "examples/pick_up/missed_cube.repair",
            "--record",
        ],
        vec![
            "render",
            "--scene",
            "examples/pick_up/cube.scene.json",
            "-o",
        ],
    ] {
        let target = file("x.out");
        let mut all = args.clone();
        all.push(&target);
        let out = vlamotor(&all);
        assert_eq!(out.status.code(), Some(2), "{all:?}");
        let err = cli_support::stderr_line(&out);
        assert!(err.contains("does not exist"), "{all:?}: {err}");
        // Refused before the run: no physics summary was printed.
        assert!(out.stdout.is_empty(), "{all:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
