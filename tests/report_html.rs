//! The pipeline report opened in headless Chromium as a user would: a realistic report with
//! every section filled, its console silent, every section present and non-empty in the DOM,
//! every contact sheet decoded, and a 1280 × 2000 screenshot that shows something.
//!
//! Skips, loudly, without Chromium unless `VLAMOTOR_REQUIRE_CHROMIUM` is set (CI sets it).

#[path = "cli_support/chromium.rs"]
mod chromium;

use std::collections::BTreeMap;

use chromium::Chromium;
use vlamotor::report::{
    self, CurvePoint, Example, FineTuningSection, PipelineReport, ProjectedPoint, RepairSection,
    SelectionSection, StageInfo, Stat, StrategyFigures, TaskBeforeAfter, TaskRepair, TaskSelection,
};
use vlamotor::rng::SplitMix64;

const SECTIONS: [&str; 5] = ["overview", "selection", "repair", "fine-tuning", "examples"];

/// A contact sheet: four frames of a table, a cube and the gripper; in the repaired one the
/// cube rises with the gripper, in the failed one it stays on the table.
fn contact_sheet(lifted: bool) -> Vec<u8> {
    let (w, h, frames) = (480u32, 150u32, 4u32);
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    for y in 0..h {
        for x in 0..w {
            let frame = x / (w / frames);
            let fx = x % (w / frames);
            let t = frame as f64 / (frames - 1) as f64;
            let gripper_y = 30.0 + 50.0 * (1.0 - (2.0 * t - 1.0).abs());
            let cube_y = if lifted && frame == frames - 1 {
                gripper_y + 18.0
            } else {
                96.0
            };
            let mut c = if y > 110 {
                [150, 120, 90] // table
            } else {
                [200, 220, 240 - (y as u8 / 4)] // wall
            };
            if (50..74).contains(&fx) && (y as f64) >= cube_y && (y as f64) < cube_y + 14.0 {
                c = [210, 40, 40];
            }
            if (54..70).contains(&fx) && (y as f64) >= gripper_y && (y as f64) < gripper_y + 16.0 {
                c = [60, 60, 70];
            }
            if fx == 0 {
                c = [255, 255, 255]; // frame separator
            }
            let i = ((y * w + x) * 3) as usize;
            rgb[i..i + 3].copy_from_slice(&c);
        }
    }
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().unwrap();
    writer.write_image_data(&rgb).unwrap();
    writer.finish().unwrap();
    bytes
}

fn stat(mean: f64, std: f64) -> Stat {
    Stat { mean, std }
}

/// Latents of training samples and candidates, projected with the report's own PCA.
fn projection() -> (Vec<ProjectedPoint>, String) {
    let (train, cands, dim) = (240, 120, 16);
    let mut rng = SplitMix64::new(11);
    let mut rows = Vec::new();
    for i in 0..train + cands {
        // Candidates drift away from the training cloud along two directions.
        let drift = if i >= train { 2.5 } else { 0.0 };
        for d in 0..dim {
            let spread = 3.0 / (1.0 + d as f64);
            let shift = if d < 2 { drift } else { 0.0 };
            rows.push((rng.uniform(-1.0, 1.0) * spread + shift) as f32);
        }
    }
    let p = vlamotor::select::pca_2d(&rows, dim).unwrap();
    let points = p
        .points
        .iter()
        .enumerate()
        .map(|(i, q)| {
            let candidate = i >= train;
            let failed = candidate && (q[0] + q[1] > 1.5 || i % 7 == 0);
            ProjectedPoint {
                x: q[0],
                y: q[1],
                training: !candidate,
                failed,
                selected: candidate && (failed && i % 2 == 0 || i % 11 == 0),
            }
        })
        .collect();
    let note = format!(
        "PCA of the latents; axes explain {:.0} % and {:.0} %.",
        p.explained[0] * 100.0,
        p.explained[1] * 100.0
    );
    (points, note)
}

fn fixture() -> (PipelineReport, BTreeMap<String, Vec<u8>>) {
    let tasks = ["pick_up", "move_near", "put_on", "put_into"];
    let strategies = [
        ("vlamotor", 0.62, 0.81),
        ("datis", 0.48, 0.70),
        ("uncertainty", 0.51, 0.55),
        ("random", 0.27, 0.62),
    ];
    let mut curve = Vec::new();
    for (k, (name, rate, _)) in strategies.iter().enumerate() {
        for (j, budget) in [10usize, 20, 40, 80].iter().enumerate() {
            curve.push(CurvePoint {
                strategy: name.to_string(),
                budget: *budget,
                failure_rate: stat(rate - 0.03 * j as f64, 0.02 + 0.01 * k as f64),
            });
        }
    }
    let (projection, projection_note) = projection();
    let examples = (0..2)
        .map(|i| Example {
            id: format!("pick_up-00{i}"),
            task: "pick_up".into(),
            instruction: format!("pick up the red cube <{i}> & lift it"),
            causal_relations: vec![
                "the gripper closed 3 cm above the cube".into(),
                "so the cube was never grasped".into(),
            ],
            program: "move_above(red_cube, 10 cm)\ngrasp(red_cube)\nlift(15 cm)\n# <script>alert(1)</script>".into(),
            failed_sheet: format!("{i}-failed.png"),
            repaired_sheet: format!("{i}-repaired.png"),
        })
        .collect();
    let mut images = BTreeMap::new();
    for i in 0..2 {
        images.insert(format!("{i}-failed.png"), contact_sheet(false));
        images.insert(format!("{i}-repaired.png"), contact_sheet(true));
    }
    let report = PipelineReport {
        vlamotor: "0.1.0".into(),
        build: "d324a4e 2026-12-18".into(),
        quick: false,
        params: vec![
            ("policy".into(), "scripted-noisy".into()),
            ("planner".into(), "oracle".into()),
            ("seed".into(), "7".into()),
            ("tasks".into(), tasks.join(", ")),
            ("budget".into(), "40".into()),
            ("pool".into(), "400 candidates, 240 training samples".into()),
        ],
        stages: [
            "generate",
            "test",
            "select",
            "repair",
            "export",
            "fine-tune",
            "retest",
        ]
        .iter()
        .enumerate()
        .map(|(i, s)| StageInfo {
            name: s.to_string(),
            status: if i < 2 { "resumed" } else { "ran" }.into(),
            seconds: if i < 2 {
                0.0
            } else {
                3.5 * i as f64 + 40.0 * (i == 5) as u8 as f64
            },
            summary: format!("stage {s} produced its output"),
        })
        .collect(),
        selection: Some(SelectionSection {
            pool: 400,
            pool_failures: 96,
            budget: 40,
            repeats: 5,
            per_task: tasks
                .iter()
                .enumerate()
                .map(|(i, t)| TaskSelection {
                    task: t.to_string(),
                    candidates: 100,
                    selected: 10,
                    failed: 4 + i,
                })
                .collect(),
            strategies: strategies
                .iter()
                .map(|(name, rate, cov)| StrategyFigures {
                    strategy: name.to_string(),
                    failure_rate: stat(*rate, 0.04),
                    coverage: stat(*cov, 0.05),
                })
                .collect(),
            curve,
            projection,
            projection_note,
        }),
        repair: Some(RepairSection {
            planner: "oracle".into(),
            cases: 26,
            repaired: 19,
            failed: 3,
            unrecoverable: 3,
            errored: 1,
            repaired_share: Some(19.0 / 23.0),
            attempts: vec![("1".into(), 12), ("2".into(), 5), ("3".into(), 2)],
            by_error_signal: vec![("grasp_failed".into(), 6), ("collision".into(), 2)],
            unrecoverable_reasons: vec![("object fell off the table".into(), 3)],
            by_task: tasks
                .iter()
                .map(|t| TaskRepair {
                    task: t.to_string(),
                    cases: 6,
                    repaired: 5,
                    unrecoverable: 1,
                })
                .collect(),
        }),
        fine_tuning: Some(FineTuningSection {
            unseen_cases: 200,
            policy_before: "scripted-noisy".into(),
            policy_after: "scripted-noisy+repairs".into(),
            original_episodes: 300,
            repaired_episodes: 19,
            epochs: 3,
            per_task: tasks
                .iter()
                .enumerate()
                .map(|(i, t)| TaskBeforeAfter {
                    task: t.to_string(),
                    cases: 50,
                    passed_before: 30 + i,
                    passed_after: 38 + 2 * i,
                })
                .collect(),
        }),
        examples,
    };
    (report, images)
}

#[test]
fn the_report_opens_in_chromium_with_every_section_and_image() {
    let Some(chromium) =
        Chromium::require("the_report_opens_in_chromium_with_every_section_and_image")
    else {
        return;
    };
    let (report, images) = fixture();
    let html = report::render_html(&report, &images).unwrap();
    assert!(
        !html.contains("<script"),
        "the report itself carries no script"
    );
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("report.html");
    std::fs::write(&page, &html).unwrap();
    let probed = dir.path().join("probed.html");
    std::fs::write(&probed, chromium::with_image_probe(&html)).unwrap();

    let run = chromium.dump_dom(&probed, dir.path());
    assert!(
        run.console.is_empty(),
        "console messages: {:#?}",
        run.console
    );
    let dom = &run.stdout;
    for id in SECTIONS {
        let text = chromium::section_text(dom, id)
            .unwrap_or_else(|| panic!("no section `{id}` in the DOM"));
        assert!(text.len() > 200, "section `{id}` is nearly empty: {text}");
    }
    assert_eq!(chromium::loaded_images(dom), Some((4, 4)), "images");
    // The program's `<script>` is text in a `<pre>`, not an element.
    assert!(
        dom.contains("# &lt;script&gt;alert(1)&lt;/script&gt;</pre>"),
        "program"
    );
    assert!(!dom.contains("<script>alert"), "program");

    let shot = dir.path().join("report.png");
    let run = chromium.screenshot(&page, &shot, 1280, 2000, dir.path());
    assert!(
        run.console.is_empty(),
        "console messages: {:#?}",
        run.console
    );
    let picture = chromium::inspect_png(&shot);
    assert_eq!((picture.width, picture.height), (1280, 2000));
    assert!(picture.colours > 200, "{picture:?}");
    assert!(picture.inked > 0.05, "{picture:?}");
    // Keep the page to look at when asked to.
    if let Some(out) = std::env::var_os("VLAMOTOR_REPORT_KEEP") {
        let out = std::path::Path::new(&out);
        std::fs::create_dir_all(out).unwrap();
        std::fs::copy(&page, out.join("report.html")).unwrap();
        std::fs::copy(&shot, out.join("report.png")).unwrap();
    }
}

#[test]
fn the_browser_checks_can_fail() {
    let Some(chromium) = Chromium::require("the_browser_checks_can_fail") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("broken.html");
    let html = "<!DOCTYPE html><html><body><section id=\"overview\"></section>\
                <img src=\"data:image/png;base64,iVBORw0KGgoAAAA\">\
                <script>console.error('boom'); notAFunction();</script></body></html>";
    std::fs::write(&page, chromium::with_image_probe(html)).unwrap();
    let run = chromium.dump_dom(&page, dir.path());
    assert_eq!(run.console.len(), 2, "{:#?}", run.console);
    assert!(run.console[0].contains("\"boom\""), "{:#?}", run.console);
    assert!(
        run.console[1].contains("Uncaught ReferenceError"),
        "{:#?}",
        run.console
    );
    assert_eq!(chromium::loaded_images(&run.stdout), Some((0, 1)));
    assert_eq!(
        chromium::section_text(&run.stdout, "overview").as_deref(),
        Some("")
    );
    assert_eq!(chromium::section_text(&run.stdout, "selection"), None);
}
