//! The report as one self-contained HTML page: a section per pipeline part, each with a
//! heading, a paragraph saying what it shows, and its tables and plots, or a sentence saying
//! why it has nothing.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use base64::Engine as _;

use super::svg::{self, Bars, Chart, PALETTE, Plot, Point, Series, Style};
use super::{
    Example, FineTuningSection, PipelineReport, RepairSection, ReportError, SelectionSection, Stat,
    escape,
};

/// The first eight bytes of every PNG file.
const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

const CSS: &str = "\
*{box-sizing:border-box}
body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,sans-serif;line-height:1.45;color:#1d1d1f;background:#fafafa;margin:0}
main{max-width:1100px;margin:0 auto;padding:16px 24px 48px;background:#fff}
h1{font-size:1.7em;margin:.4em 0 .2em}
h2{font-size:1.35em;border-bottom:2px solid #ddd;padding-bottom:.2em;margin-top:1.6em}
h3{font-size:1.1em;margin:1.2em 0 .4em}
nav a{margin-right:1em}
.meta{color:#555}
.quick{background:#ffe9a8;border-radius:4px;padding:0 .4em}
table{border-collapse:collapse;margin:.6em 0}
th,td{border:1px solid #ccc;padding:3px 9px;text-align:left;vertical-align:top}
th{background:#f1f1f1}
td.n{text-align:right;font-variant-numeric:tabular-nums}
.empty{color:#555;font-style:italic;border-left:4px solid #ccc;padding:.3em .8em}
figure{margin:.8em 0}
figcaption{color:#444;font-size:.92em;margin-top:.3em}
.plots{display:flex;flex-wrap:wrap;gap:16px}
.plots figure{flex:1 1 480px;min-width:0}
figure svg{width:100%;max-width:720px;height:auto;display:block}
.example{border:1px solid #ddd;border-radius:6px;padding:8px 16px;margin:1em 0}
.sheets{display:flex;gap:16px}
.sheets figure{flex:1 1 0;min-width:0;margin:0}
.sheets img{width:100%;height:auto;border:1px solid #ccc;display:block}
pre{background:#f5f5f5;border:1px solid #ddd;padding:8px;overflow-x:auto;white-space:pre-wrap}
";

/// Render the report as one self-contained HTML page; `images` maps the examples' contact
/// sheet names to PNG bytes.
///
/// Fails, naming the example and image, when an example's sheet is missing from `images`
/// or its bytes are not a PNG.
pub fn render_html(
    report: &PipelineReport,
    images: &BTreeMap<String, Vec<u8>>,
) -> Result<String, ReportError> {
    let mut out = String::with_capacity(64 * 1024);
    out.push_str(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>vlamotor pipeline report</title>\n<style>\n",
    );
    out.push_str(CSS);
    out.push_str("</style>\n</head>\n<body>\n<main>\n<h1>vlamotor pipeline report</h1>\n");
    let _ = writeln!(
        out,
        "<p class=\"meta\">vlamotor {} · build {}{}</p>",
        escape(&report.vlamotor),
        escape(&report.build),
        if report.quick {
            " · <span class=\"quick\">quick run: reduced sizes, figures are indicative only</span>"
        } else {
            ""
        }
    );
    out.push_str(
        "<nav><a href=\"#overview\">Overview</a><a href=\"#selection\">Selection</a>\
         <a href=\"#repair\">Repair</a><a href=\"#fine-tuning\">Fine-tuning</a>\
         <a href=\"#examples\">Examples</a></nav>\n",
    );
    overview(&mut out, report);
    selection(&mut out, report.selection.as_ref());
    repair(&mut out, report);
    fine_tuning(&mut out, report);
    examples(&mut out, report, images)?;
    out.push_str("</main>\n</body>\n</html>\n");
    Ok(out)
}

fn section_start(out: &mut String, id: &str, heading: &str, explanation: &str) {
    let _ = writeln!(
        out,
        "<section id=\"{id}\">\n<h2>{heading}</h2>\n<p>{explanation}</p>"
    );
}

fn empty(out: &mut String, why: &str) {
    let _ = writeln!(out, "<p class=\"empty\">{}</p>", escape(why));
}

/// A table with a header row; `numeric` marks the right-aligned columns. Cells are text.
fn table(out: &mut String, header: &[&str], numeric: &[bool], rows: &[Vec<String>]) {
    out.push_str("<table>\n<tr>");
    for h in header {
        let _ = write!(out, "<th>{}</th>", escape(h));
    }
    out.push_str("</tr>\n");
    for row in rows {
        out.push_str("<tr>");
        for (i, cell) in row.iter().enumerate() {
            let class = if numeric.get(i).copied().unwrap_or(false) {
                " class=\"n\""
            } else {
                ""
            };
            let _ = write!(out, "<td{class}>{}</td>", escape(cell));
        }
        out.push_str("</tr>\n");
    }
    out.push_str("</table>\n");
}

fn figure(out: &mut String, plot: &Plot, caption: &str) {
    let mut caption = escape(caption);
    if plot.skipped > 0 {
        let _ = write!(
            caption,
            " {} value{} not drawn: not a finite number.",
            plot.skipped,
            if plot.skipped == 1 { " was" } else { "s were" }
        );
    }
    let _ = writeln!(
        out,
        "<figure>\n{}\n<figcaption>{caption}</figcaption>\n</figure>",
        plot.svg
    );
}

/// A fraction as a percentage with one decimal; "n/a" when it is not a number.
fn percent(v: f64) -> String {
    if v.is_finite() {
        format!("{} %", svg::fixed(v * 100.0, 1))
    } else {
        "n/a".to_string()
    }
}

fn mean_std(s: Stat) -> String {
    if s.mean.is_finite() && s.std.is_finite() {
        format!(
            "{} ± {} %",
            svg::fixed(s.mean * 100.0, 1),
            svg::fixed(s.std * 100.0, 1)
        )
    } else {
        format!("{} ± {}", percent(s.mean), percent(s.std))
    }
}

/// `part / whole`, NaN when `whole` is 0 (drawn as nothing, shown as n/a).
fn share(part: usize, whole: usize) -> f64 {
    if whole == 0 {
        f64::NAN
    } else {
        part as f64 / whole as f64
    }
}

fn seconds(s: f64) -> String {
    if !s.is_finite() {
        "n/a".to_string()
    } else if s < 60.0 {
        format!("{} s", svg::fixed(s, 1))
    } else {
        let whole = s.round() as u64;
        format!("{} min {:02} s", whole / 60, whole % 60)
    }
}

fn counts(out: &mut String, header: [&str; 2], rows: &[(String, usize)]) {
    let rows: Vec<Vec<String>> = rows
        .iter()
        .map(|(k, n)| vec![k.clone(), n.to_string()])
        .collect();
    table(out, &header, &[false, true], &rows);
}

fn overview(out: &mut String, report: &PipelineReport) {
    section_start(
        out,
        "overview",
        "Overview",
        "What this run was asked to do and how each stage went: the parameters it ran with, \
         then every stage in order, whether it ran now or its earlier output was reused \
         (resumed), how long it took and what it produced.",
    );
    out.push_str("<h3>Parameters</h3>\n");
    if report.params.is_empty() {
        empty(out, "No parameters were recorded for this run.");
    } else {
        let rows: Vec<Vec<String>> = report
            .params
            .iter()
            .map(|(k, v)| vec![k.clone(), v.clone()])
            .collect();
        table(out, &["parameter", "value"], &[false, false], &rows);
    }
    out.push_str("<h3>Stages</h3>\n");
    if report.stages.is_empty() {
        empty(out, "No stage has run yet.");
    } else {
        let rows: Vec<Vec<String>> = report
            .stages
            .iter()
            .map(|s| {
                vec![
                    s.name.clone(),
                    s.status.clone(),
                    seconds(s.seconds),
                    s.summary.clone(),
                ]
            })
            .collect();
        table(
            out,
            &["stage", "status", "time", "summary"],
            &[false, false, true, false],
            &rows,
        );
    }
    out.push_str("</section>\n");
}

fn selection(out: &mut String, selection: Option<&SelectionSection>) {
    section_start(
        out,
        "selection",
        "Test selection",
        "Running every candidate test is expensive, so a strategy picks a budget of them that \
         are likely to fail. The paper's strategy looks for candidates whose latent lies where \
         the training data disagrees with the policy's prediction; the other strategies are \
         baselines. A higher failure rate means more of the budget found failures; coverage \
         is the share of the pool's kinds of failure the selection reaches.",
    );
    let Some(s) = selection else {
        empty(
            out,
            "Test selection did not run in this report, so there is nothing to compare.",
        );
        out.push_str("</section>\n");
        return;
    };
    let _ = writeln!(
        out,
        "<p>Pool: {} candidates, {} of them failing ({}). Budget: {} tests; strategy figures \
         are the mean ± standard deviation over {} seed{}.</p>",
        s.pool,
        s.pool_failures,
        percent(share(s.pool_failures, s.pool)),
        s.budget,
        s.repeats,
        if s.repeats == 1 { "" } else { "s" }
    );
    out.push_str("<h3>The selection, per task</h3>\n");
    if s.per_task.is_empty() {
        empty(out, "No task had candidates in the pool.");
    } else {
        let rows: Vec<Vec<String>> = s
            .per_task
            .iter()
            .map(|t| {
                vec![
                    t.task.clone(),
                    t.candidates.to_string(),
                    t.selected.to_string(),
                    t.failed.to_string(),
                    percent(share(t.failed, t.selected)),
                ]
            })
            .collect();
        table(
            out,
            &[
                "task",
                "candidates",
                "selected",
                "failed",
                "failure rate of the selected",
            ],
            &[false, true, true, true, true],
            &rows,
        );
    }
    out.push_str("<h3>Strategies at this budget</h3>\n");
    if s.strategies.is_empty() {
        empty(out, "No strategy was compared.");
    } else {
        let rows: Vec<Vec<String>> = s
            .strategies
            .iter()
            .map(|f| {
                vec![
                    f.strategy.clone(),
                    mean_std(f.failure_rate),
                    mean_std(f.coverage),
                ]
            })
            .collect();
        table(
            out,
            &["strategy", "failure rate", "coverage"],
            &[false, true, true],
            &rows,
        );
    }
    out.push_str("<div class=\"plots\">\n");
    if s.curve.is_empty() {
        empty(
            out,
            "No failure-rate curve was computed (a single budget only).",
        );
    } else {
        figure(
            out,
            &curve_plot(s),
            "Failure rate of the selection against the budget, per strategy; error bars are \
             ± one standard deviation over the seeds.",
        );
    }
    if s.projection.is_empty() {
        empty(out, "No latent projection was computed.");
    } else {
        let plot = projection_plot(s);
        let caption = if s.projection_note.is_empty() {
            "The latents in two dimensions: training samples grey, candidates coloured by \
             their test's outcome, selected candidates ringed."
                .to_string()
        } else {
            format!(
                "The latents in two dimensions: training samples grey, candidates coloured by \
                 their test's outcome, selected candidates ringed. {}",
                s.projection_note
            )
        };
        figure(out, &plot, &caption);
    }
    out.push_str("</div>\n</section>\n");
}

fn curve_plot(s: &SelectionSection) -> Plot {
    // Strategies in their first appearance's order, so colours follow the table's order.
    let mut series: Vec<Series> = Vec::new();
    for p in &s.curve {
        let i = match series.iter().position(|x| x.name == p.strategy) {
            Some(i) => i,
            None => {
                series.push(Series {
                    name: p.strategy.clone(),
                    color: PALETTE[series.len() % PALETTE.len()].to_string(),
                    style: Style::Line,
                    points: Vec::new(),
                });
                series.len() - 1
            }
        };
        series[i].points.push(Point {
            x: p.budget as f64,
            y: p.failure_rate.mean,
            err: p.failure_rate.std,
            title: format!(
                "{} at budget {}: {}",
                p.strategy,
                p.budget,
                mean_std(p.failure_rate)
            ),
        });
    }
    for s in &mut series {
        s.points.sort_by(|a, b| a.x.total_cmp(&b.x));
    }
    svg::xy_plot(
        &Chart {
            title: "Failure rate against budget".into(),
            x_label: "budget (tests selected)".into(),
            y_label: "failure rate".into(),
            y_percent: true,
            ..Chart::default()
        },
        &series,
    )
}

fn projection_plot(s: &SelectionSection) -> Plot {
    let mut training = Vec::new();
    let mut failed = Vec::new();
    let mut passed = Vec::new();
    let mut selected = Vec::new();
    for p in &s.projection {
        let at = Point::at(p.x, p.y);
        if p.training {
            training.push(at);
            continue;
        }
        if p.selected {
            selected.push(at.clone());
        }
        if p.failed {
            failed.push(at);
        } else {
            passed.push(at);
        }
    }
    let series = |name: &str, color: &str, style, points| Series {
        name: name.into(),
        color: color.into(),
        style,
        points,
    };
    svg::xy_plot(
        &Chart {
            title: "Latent projection".into(),
            x_label: "first axis".into(),
            y_label: "second axis".into(),
            ..Chart::default()
        },
        &[
            series("training", "#b8b8b8", Style::Dots, training),
            series("candidate, passed", PALETTE[0], Style::Dots, passed),
            series("candidate, failed", PALETTE[1], Style::Dots, failed),
            series("selected", "#000000", Style::Rings, selected),
        ],
    )
}

fn repair(out: &mut String, report: &PipelineReport) {
    section_start(
        out,
        "repair",
        "Repair",
        "Each selected failure was handed to the planner, which wrote a repair program from \
         the failure's abstraction; the program is checked, then simulated from the state \
         the policy left the scene in, and counts as repaired only when the task then \
         succeeds. Some failures cannot be repaired from that state at all (unrecoverable); \
         the repaired share is taken over the others.",
    );
    let Some(r) = report.repair.as_ref() else {
        let why = match &report.selection {
            Some(s) if s.per_task.iter().all(|t| t.failed == 0) => {
                "No failures were selected, so nothing was repaired."
            }
            _ => "The repair stage did not run in this report, so nothing was repaired.",
        };
        empty(out, why);
        out.push_str("</section>\n");
        return;
    };
    if r.cases == 0 {
        empty(out, "No failures were selected, so nothing was repaired.");
        out.push_str("</section>\n");
        return;
    }
    repair_body(out, r);
    out.push_str("</section>\n");
}

fn repair_body(out: &mut String, r: &RepairSection) {
    let share = match r.repaired_share {
        Some(v) => format!("{} of the recoverable cases", percent(v)),
        None => "no case was recoverable".to_string(),
    };
    let _ = writeln!(
        out,
        "<p>Planner: <code>{}</code>. {} cases: {} repaired ({}), {} failed every attempt, \
         {} unrecoverable, {} stopped on an error.</p>",
        escape(&r.planner),
        r.cases,
        r.repaired,
        escape(&share),
        r.failed,
        r.unrecoverable,
        r.errored
    );
    let rows = vec![
        vec!["repaired".to_string(), r.repaired.to_string()],
        vec!["failed every attempt".to_string(), r.failed.to_string()],
        vec!["unrecoverable".to_string(), r.unrecoverable.to_string()],
        vec!["stopped on an error".to_string(), r.errored.to_string()],
        vec!["all cases".to_string(), r.cases.to_string()],
    ];
    table(out, &["outcome", "cases"], &[false, true], &rows);
    if !r.by_task.is_empty() {
        out.push_str("<h3>Per task</h3>\n");
        let rows: Vec<Vec<String>> = r
            .by_task
            .iter()
            .map(|t| {
                vec![
                    t.task.clone(),
                    t.cases.to_string(),
                    t.repaired.to_string(),
                    t.unrecoverable.to_string(),
                ]
            })
            .collect();
        table(
            out,
            &["task", "cases", "repaired", "unrecoverable"],
            &[false, true, true, true],
            &rows,
        );
    }
    out.push_str("<h3>Attempts a repair took</h3>\n");
    if r.attempts.is_empty() {
        empty(
            out,
            "No case was repaired, so there is no attempt count to show.",
        );
    } else {
        let categories: Vec<String> = r.attempts.iter().map(|(k, _)| k.clone()).collect();
        let bars = Bars {
            name: "repaired cases".into(),
            color: PALETTE[2].into(),
            values: r.attempts.iter().map(|(_, n)| *n as f64).collect(),
        };
        let plot = svg::bar_chart(
            &Chart {
                title: "Repaired cases by the attempt that succeeded".into(),
                x_label: "attempt that succeeded".into(),
                y_label: "repaired cases".into(),
                y_counts: true,
                ..Chart::default()
            },
            &categories,
            &[bars],
        );
        out.push_str("<div class=\"plots\">\n");
        figure(
            out,
            &plot,
            "Repaired cases by the attempt that succeeded: the first attempt, or a later one \
             after the planner was shown what went wrong.",
        );
        out.push_str("</div>\n");
    }
    out.push_str("<h3>Error signals of failed attempts</h3>\n");
    if r.by_error_signal.is_empty() {
        empty(out, "No attempt failed with an error signal.");
    } else {
        counts(out, ["error signal", "attempts"], &r.by_error_signal);
    }
    out.push_str("<h3>Why cases were unrecoverable</h3>\n");
    if r.unrecoverable_reasons.is_empty() {
        empty(out, "No case was unrecoverable.");
    } else {
        counts(out, ["reason", "cases"], &r.unrecoverable_reasons);
    }
}

fn fine_tuning(out: &mut String, report: &PipelineReport) {
    section_start(
        out,
        "fine-tuning",
        "Fine-tuning",
        "The policy was trained further on its original successful episodes plus the repaired \
         ones, then both the policy before and the policy after were tested on cases neither \
         had seen. A higher success rate after means the repairs taught it something that \
         carries over.",
    );
    let Some(f) = report.fine_tuning.as_ref() else {
        let why = match &report.repair {
            Some(r) if r.repaired == 0 => {
                "No case was repaired, so there was no repaired data to fine-tune on."
            }
            _ => "Fine-tuning did not run in this report, so there is no before/after comparison.",
        };
        empty(out, why);
        out.push_str("</section>\n");
        return;
    };
    fine_tuning_body(out, f);
    out.push_str("</section>\n");
}

fn fine_tuning_body(out: &mut String, f: &FineTuningSection) {
    let before: usize = f.per_task.iter().map(|t| t.passed_before).sum();
    let after: usize = f.per_task.iter().map(|t| t.passed_after).sum();
    let cases: usize = f.per_task.iter().map(|t| t.cases).sum();
    let _ = writeln!(
        out,
        "<p><code>{}</code> was trained for {} epoch{} on {} original and {} repaired \
         episodes, giving <code>{}</code>. On {} unseen cases it passed {} before ({}) and \
         {} after ({}).</p>",
        escape(&f.policy_before),
        f.epochs,
        if f.epochs == 1 { "" } else { "s" },
        f.original_episodes,
        f.repaired_episodes,
        escape(&f.policy_after),
        f.unseen_cases,
        before,
        percent(share(before, cases)),
        after,
        percent(share(after, cases)),
    );
    if f.per_task.is_empty() {
        empty(
            out,
            "No unseen case was tested, so there is nothing to compare.",
        );
        return;
    }
    let rows: Vec<Vec<String>> = f
        .per_task
        .iter()
        .map(|t| {
            vec![
                t.task.clone(),
                t.cases.to_string(),
                format!(
                    "{} ({})",
                    t.passed_before,
                    percent(share(t.passed_before, t.cases))
                ),
                format!(
                    "{} ({})",
                    t.passed_after,
                    percent(share(t.passed_after, t.cases))
                ),
            ]
        })
        .collect();
    table(
        out,
        &["task", "unseen cases", "passed before", "passed after"],
        &[false, true, true, true],
        &rows,
    );
    let categories: Vec<String> = f.per_task.iter().map(|t| t.task.clone()).collect();
    let bars = [
        Bars {
            name: "before".into(),
            color: "#9a9a9a".into(),
            values: f
                .per_task
                .iter()
                .map(|t| share(t.passed_before, t.cases))
                .collect(),
        },
        Bars {
            name: "after".into(),
            color: PALETTE[0].into(),
            values: f
                .per_task
                .iter()
                .map(|t| share(t.passed_after, t.cases))
                .collect(),
        },
    ];
    let plot = svg::bar_chart(
        &Chart {
            title: "Success rate before and after fine-tuning".into(),
            x_label: "task".into(),
            y_label: "success rate".into(),
            y_percent: true,
            y_range: Some((0.0, 1.0)),
            ..Chart::default()
        },
        &categories,
        &bars,
    );
    out.push_str("<div class=\"plots\">\n");
    figure(
        out,
        &plot,
        "Success rate on the unseen cases per task, before and after fine-tuning.",
    );
    out.push_str("</div>\n");
}

fn examples(
    out: &mut String,
    report: &PipelineReport,
    images: &BTreeMap<String, Vec<u8>>,
) -> Result<(), ReportError> {
    section_start(
        out,
        "examples",
        "Examples",
        "Repaired failures in full: first the causal relations the failure's abstraction \
         found (what went wrong and why), then what the camera saw in the failed episode and \
         in the repaired one, then the repair program that turned one into the other.",
    );
    if report.examples.is_empty() {
        let why = match &report.repair {
            Some(r) if r.repaired == 0 => "No case was repaired, so there is no example to show.",
            None => "Nothing was repaired in this report, so there is no example to show.",
            Some(_) => "No example was recorded in this report.",
        };
        empty(out, why);
    }
    for e in &report.examples {
        example(out, e, images)?;
    }
    out.push_str("</section>\n");
    Ok(())
}

fn example(
    out: &mut String,
    e: &Example,
    images: &BTreeMap<String, Vec<u8>>,
) -> Result<(), ReportError> {
    let failed = data_url(e, &e.failed_sheet, images)?;
    let repaired = data_url(e, &e.repaired_sheet, images)?;
    let _ = writeln!(
        out,
        "<div class=\"example\">\n<h3>{} · {}</h3>\n<p>Instruction: “{}”</p>",
        escape(&e.id),
        escape(&e.task),
        escape(&e.instruction)
    );
    if e.causal_relations.is_empty() {
        empty(out, "The abstraction found no causal relation.");
    } else {
        out.push_str("<p>Causal relations:</p>\n<ul>\n");
        for c in &e.causal_relations {
            let _ = writeln!(out, "<li>{}</li>", escape(c));
        }
        out.push_str("</ul>\n");
    }
    let _ = writeln!(
        out,
        "<div class=\"sheets\">\n\
         <figure><img src=\"{failed}\" alt=\"failed episode of {id}\"><figcaption>failed</figcaption></figure>\n\
         <figure><img src=\"{repaired}\" alt=\"repaired episode of {id}\"><figcaption>repaired</figcaption></figure>\n\
         </div>\n<p>Repair program:</p>\n<pre>{}</pre>\n</div>",
        escape(&e.program),
        id = escape(&e.id),
    );
    Ok(())
}

fn data_url(
    e: &Example,
    name: &str,
    images: &BTreeMap<String, Vec<u8>>,
) -> Result<String, ReportError> {
    let bytes = images.get(name).ok_or_else(|| ReportError::MissingImage {
        example: e.id.clone(),
        name: name.to_string(),
    })?;
    if !bytes.starts_with(&PNG_SIGNATURE) {
        return Err(ReportError::NotPng {
            example: e.id.clone(),
            name: name.to_string(),
        });
    }
    Ok(format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    ))
}
