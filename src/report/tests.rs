use std::collections::BTreeMap;

use super::*;

fn png(rgb: [u8; 3]) -> Vec<u8> {
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, 2, 2);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().unwrap();
    writer.write_image_data(&rgb.repeat(4)).unwrap();
    writer.finish().unwrap();
    bytes
}

fn images() -> BTreeMap<String, Vec<u8>> {
    BTreeMap::from([
        ("a-failed.png".to_string(), png([200, 40, 40])),
        ("a-repaired.png".to_string(), png([40, 200, 40])),
    ])
}

fn stat(mean: f64, std: f64) -> Stat {
    Stat { mean, std }
}

fn report() -> PipelineReport {
    PipelineReport {
        vlamotor: "0.1.0".into(),
        build: "abc123".into(),
        quick: true,
        params: vec![
            ("policy".into(), "scripted".into()),
            ("seed".into(), "7".into()),
        ],
        stages: vec![StageInfo {
            name: "generate".into(),
            status: "ran".into(),
            seconds: 1.25,
            summary: "40 scenes".into(),
        }],
        selection: Some(SelectionSection {
            pool: 40,
            pool_failures: 10,
            budget: 8,
            repeats: 3,
            per_task: vec![TaskSelection {
                task: "pick_up".into(),
                candidates: 20,
                selected: 4,
                failed: 2,
            }],
            strategies: vec![StrategyFigures {
                strategy: "vlamotor".into(),
                failure_rate: stat(0.5, 0.1),
                coverage: stat(0.75, 0.05),
            }],
            curve: vec![
                CurvePoint {
                    strategy: "vlamotor".into(),
                    budget: 4,
                    failure_rate: stat(0.6, 0.1),
                },
                CurvePoint {
                    strategy: "vlamotor".into(),
                    budget: 8,
                    failure_rate: stat(0.5, 0.1),
                },
            ],
            projection: vec![
                ProjectedPoint {
                    x: 0.0,
                    y: 1.0,
                    training: true,
                    failed: false,
                    selected: false,
                },
                ProjectedPoint {
                    x: 1.0,
                    y: 0.5,
                    training: false,
                    failed: true,
                    selected: true,
                },
                ProjectedPoint {
                    x: -1.0,
                    y: 0.0,
                    training: false,
                    failed: false,
                    selected: false,
                },
            ],
            projection_note: "PCA of the latents; axes explain 41 % and 22 %".into(),
        }),
        repair: Some(RepairSection {
            planner: "oracle".into(),
            cases: 2,
            repaired: 1,
            failed: 0,
            unrecoverable: 1,
            errored: 0,
            repaired_share: Some(1.0),
            attempts: vec![("1".into(), 1)],
            by_error_signal: vec![("grasp_lost".into(), 1)],
            unrecoverable_reasons: vec![("object fell off the table".into(), 1)],
            by_task: vec![TaskRepair {
                task: "pick_up".into(),
                cases: 2,
                repaired: 1,
                unrecoverable: 1,
            }],
        }),
        fine_tuning: Some(FineTuningSection {
            unseen_cases: 10,
            policy_before: "base".into(),
            policy_after: "tuned".into(),
            original_episodes: 30,
            repaired_episodes: 1,
            epochs: 2,
            per_task: vec![TaskBeforeAfter {
                task: "pick_up".into(),
                cases: 10,
                passed_before: 4,
                passed_after: 6,
            }],
        }),
        examples: vec![Example {
            id: "case-1".into(),
            task: "pick_up".into(),
            instruction: "pick up the red cube".into(),
            causal_relations: vec!["the gripper closed before reaching the cube".into()],
            program: "pick(red_cube)".into(),
            failed_sheet: "a-failed.png".into(),
            repaired_sheet: "a-repaired.png".into(),
        }],
    }
}

/// The text between `<section id="ID">` and its `</section>`.
fn section<'a>(html: &'a str, id: &str) -> &'a str {
    let start = html
        .find(&format!("<section id=\"{id}\">"))
        .unwrap_or_else(|| panic!("no section {id}"));
    let end = html[start..].find("</section>").unwrap() + start;
    &html[start..end]
}

#[test]
fn every_section_is_rendered_with_its_content() {
    let html = render_html(&report(), &images()).unwrap();
    for id in ["overview", "selection", "repair", "fine-tuning", "examples"] {
        let s = section(&html, id);
        assert!(s.contains("<h2>") && s.contains("<p>"), "{id}: {s}");
        assert!(!s.contains("class=\"empty\""), "{id} says it is empty: {s}");
    }
    assert!(section(&html, "overview").contains("<td>scripted</td>"));
    assert!(section(&html, "overview").contains("1.2 s"));
    let sel = section(&html, "selection");
    assert_eq!(sel.matches("<svg").count(), 2, "curve and projection");
    assert!(sel.contains("50.0 ± 10.0 %"), "{sel}");
    assert!(sel.contains("axes explain 41 %"));
    assert!(section(&html, "repair").contains("100.0 % of the recoverable cases"));
    assert_eq!(section(&html, "repair").matches("<svg").count(), 1);
    assert_eq!(section(&html, "fine-tuning").matches("<svg").count(), 1);
    let ex = section(&html, "examples");
    assert_eq!(ex.matches("src=\"data:image/png;base64,").count(), 2);
    // Relations above the pictures, the program under them.
    let relation = ex.find("gripper closed").unwrap();
    let picture = ex.find("<img").unwrap();
    let program = ex.find("<pre>pick(red_cube)</pre>").unwrap();
    assert!(relation < picture && picture < program);
    assert!(ex.contains("<figcaption>failed</figcaption>"));
    assert!(ex.contains("<figcaption>repaired</figcaption>"));
    // Self-contained: no address but the SVG namespace, no script, no linked resource.
    let addresses = html.replace("xmlns=\"http://www.w3.org/2000/svg\"", "");
    assert!(!addresses.contains("http:") && !addresses.contains("https:"));
    assert!(!html.contains("<script") && !html.contains("<link") && !html.contains("url("));
}

#[test]
fn text_from_the_data_is_escaped() {
    let mut r = report();
    r.examples[0].program = "<script>alert(1)</script>\nplace(a, \"b\")".into();
    r.examples[0].id = "<img src=x onerror=alert(1)>".into();
    r.examples[0].instruction = "pick & <b>place</b>".into();
    r.params.push(("<x>".into(), "'quoted'".into()));
    r.stages[0].summary = "</td></tr></table><script>".into();
    if let Some(s) = r.selection.as_mut() {
        s.strategies[0].strategy = "<svg onload=alert(1)>".into();
    }
    let html = render_html(&r, &images()).unwrap();
    assert!(!html.contains("<script"), "{html}");
    assert!(!html.contains("<img src=x"));
    assert!(!html.contains("<svg onload"));
    assert!(html.contains("&lt;script&gt;alert(1)&lt;/script&gt;\nplace(a, &quot;b&quot;)"));
    assert!(html.contains("pick &amp; &lt;b&gt;place&lt;/b&gt;"));
    assert!(html.contains("&#39;quoted&#39;"));
}

#[test]
fn a_missing_or_non_png_image_is_an_error_naming_it() {
    let mut r = report();
    r.examples[0].repaired_sheet = "nowhere.png".into();
    assert_eq!(
        render_html(&r, &images()),
        Err(ReportError::MissingImage {
            example: "case-1".into(),
            name: "nowhere.png".into()
        })
    );
    let mut imgs = images();
    imgs.insert("a-failed.png".into(), b"GIF89a not a png".to_vec());
    let err = render_html(&report(), &imgs).unwrap_err();
    assert_eq!(
        err,
        ReportError::NotPng {
            example: "case-1".into(),
            name: "a-failed.png".into()
        }
    );
    assert!(err.to_string().contains("a-failed.png"), "{err}");
}

#[test]
fn non_finite_figures_draw_nothing_and_say_so() {
    let mut r = report();
    r.stages[0].seconds = f64::NAN;
    if let Some(s) = r.selection.as_mut() {
        s.curve[1].failure_rate = stat(f64::NAN, 0.1);
        s.strategies[0].coverage = stat(f64::INFINITY, f64::NAN);
        s.projection[0].x = f64::NAN;
    }
    if let Some(f) = r.fine_tuning.as_mut() {
        f.per_task.push(TaskBeforeAfter {
            task: "push".into(),
            cases: 0,
            passed_before: 0,
            passed_after: 0,
        });
    }
    let html = render_html(&r, &images()).unwrap();
    assert!(!html.contains("NaN") && !html.contains("inf"), "{html}");
    let sel = section(&html, "selection");
    assert_eq!(
        sel.matches("1 value was not drawn: not a finite number.")
            .count(),
        2,
        "{sel}"
    );
    assert!(sel.contains("n/a ± n/a"));
    assert!(section(&html, "fine-tuning").contains("2 values were not drawn"));
}

#[test]
fn an_empty_section_says_why() {
    let mut r = report();
    r.selection.as_mut().unwrap().per_task[0].failed = 0;
    r.repair = None;
    r.fine_tuning = None;
    r.examples.clear();
    let html = render_html(&r, &BTreeMap::new()).unwrap();
    assert!(
        section(&html, "repair").contains("No failures were selected, so nothing was repaired.")
    );
    assert!(section(&html, "fine-tuning").contains("Fine-tuning did not run"));
    assert!(section(&html, "examples").contains("Nothing was repaired"));

    let mut r = report();
    if let Some(rep) = r.repair.as_mut() {
        rep.repaired = 0;
        rep.attempts.clear();
    }
    r.fine_tuning = None;
    r.examples.clear();
    let html = render_html(&r, &BTreeMap::new()).unwrap();
    assert!(section(&html, "repair").contains("no attempt count"));
    assert!(
        section(&html, "fine-tuning")
            .contains("No case was repaired, so there was no repaired data")
    );
    assert!(section(&html, "examples").contains("No case was repaired, so there is no example"));

    let empty = PipelineReport {
        params: vec![],
        stages: vec![],
        selection: None,
        ..r
    };
    let html = render_html(&empty, &BTreeMap::new()).unwrap();
    for id in ["overview", "selection", "repair", "fine-tuning", "examples"] {
        assert!(section(&html, id).contains("class=\"empty\""), "{id}");
    }
}

#[test]
fn json_round_trips_even_with_non_finite_numbers() {
    let r = report();
    let text = to_json(&r);
    assert_eq!(from_json(&text).unwrap(), r);
    assert!(
        text.contains("\n  \"vlamotor\": \"0.1.0\""),
        "pretty: {text}"
    );

    let mut r = report();
    r.stages[0].seconds = f64::NAN;
    if let Some(s) = r.selection.as_mut() {
        s.curve[0].failure_rate = stat(f64::INFINITY, f64::NAN);
    }
    let back = from_json(&to_json(&r)).unwrap();
    assert!(back.stages[0].seconds.is_nan());
    let rate = back.selection.unwrap().curve[0].failure_rate;
    assert!(rate.mean.is_nan() && rate.std.is_nan());
}
