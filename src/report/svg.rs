//! Small, dependency-free SVG plots for the report: axes with ticks and labels, lines with
//! error bars, scatter dots and rings, grouped bars, a legend.
//!
//! Hand-rolled rather than a plotting crate: the report needs four plots, the output must be
//! byte-identical for the same data (coordinates are written with one decimal), and the page
//! must need nothing beside itself. Every plot uses a fixed `viewBox`, so it scales with the
//! page. A non-finite value draws no mark; [`Plot::skipped`] counts them so the caption can
//! say so.

use std::fmt::Write as _;

use super::escape;

/// Colours for series, in order; chosen to stay apart for the common kinds of colour
/// blindness.
pub const PALETTE: [&str; 8] = [
    "#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9", "#8c564b", "#000000",
];

const WIDTH: f64 = 640.0;
const HEIGHT: f64 = 380.0;
const LEFT: f64 = 64.0;
const RIGHT: f64 = 16.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 52.0;

/// What a chart is about: its accessible title and its axes.
#[derive(Debug, Clone, Default)]
pub struct Chart {
    /// The chart's title, read out by screen readers (not drawn).
    pub title: String,
    /// The x axis's label.
    pub x_label: String,
    /// The y axis's label.
    pub y_label: String,
    /// Label x ticks as percentages of fractions.
    pub x_percent: bool,
    /// Label y ticks as percentages of fractions.
    pub y_percent: bool,
    /// Fix the y axis to this range instead of fitting it to the data.
    pub y_range: Option<(f64, f64)>,
    /// The y values are counts: ticks at whole numbers only.
    pub y_counts: bool,
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// Points joined by a line, each with a dot and its error bar.
    Line,
    /// Filled dots, no line.
    Dots,
    /// Open rings drawn around other marks (for highlighting).
    Rings,
}

/// One point of a series.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// The x value.
    pub x: f64,
    /// The y value.
    pub y: f64,
    /// Half the error bar's length (± this); 0 for none.
    pub err: f64,
    /// Text shown on hover; empty for none.
    pub title: String,
}

impl Point {
    /// A point without error bar or hover text.
    pub fn at(x: f64, y: f64) -> Self {
        Point {
            x,
            y,
            err: 0.0,
            title: String::new(),
        }
    }
}

/// A named, coloured set of points.
#[derive(Debug, Clone)]
pub struct Series {
    /// The legend's name for it.
    pub name: String,
    /// Its colour (any CSS colour).
    pub color: String,
    /// How it is drawn.
    pub style: Style,
    /// Its points, in x order for lines.
    pub points: Vec<Point>,
}

/// A named, coloured row of bars, one value per category.
#[derive(Debug, Clone)]
pub struct Bars {
    /// The legend's name for it.
    pub name: String,
    /// Its colour (any CSS colour).
    pub color: String,
    /// One value per category, in the categories' order.
    pub values: Vec<f64>,
}

/// A drawn plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Plot {
    /// The `<svg>` element.
    pub svg: String,
    /// Values that were not drawn because they are not finite.
    pub skipped: usize,
}

/// Points, lines with error bars, dots or rings on numeric axes fitted to the data.
pub fn xy_plot(chart: &Chart, series: &[Series]) -> Plot {
    let mut skipped = 0;
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for s in series {
        for p in &s.points {
            if p.x.is_finite() && p.y.is_finite() {
                let err = if p.err.is_finite() { p.err.abs() } else { 0.0 };
                xs.push(p.x);
                ys.push(p.y - err);
                ys.push(p.y + err);
            }
        }
    }
    // A little room around the data, so no mark sits on an axis.
    let x_axis = Axis::fit(&padded(&xs), false, None, false);
    let y_axis = Axis::fit(&padded(&ys), false, chart.y_range, chart.y_counts);
    let mut out = open(chart);
    frame(&mut out, chart, &x_axis, &y_axis);
    for s in series {
        let color = escape(&s.color);
        let mut path = String::new();
        for p in &s.points {
            if !(p.x.is_finite() && p.y.is_finite()) {
                skipped += 1;
                continue;
            }
            let (px, py) = (x_axis.to_px(p.x), y_axis.to_py(p.y));
            if s.style == Style::Line {
                let _ = write!(
                    path,
                    "{}{},{}",
                    if path.is_empty() { "M" } else { " L" },
                    num(px),
                    num(py)
                );
            }
        }
        if !path.is_empty() {
            let _ = write!(
                out,
                r#"<path d="{path}" fill="none" stroke="{color}" stroke-width="2"/>"#
            );
        }
        for p in &s.points {
            if !(p.x.is_finite() && p.y.is_finite()) {
                continue;
            }
            let (px, py) = (x_axis.to_px(p.x), y_axis.to_py(p.y));
            let title = hover(&p.title);
            match s.style {
                Style::Line => {
                    if p.err.is_finite() && p.err != 0.0 {
                        let lo = y_axis.to_py(p.y - p.err.abs());
                        let hi = y_axis.to_py(p.y + p.err.abs());
                        let _ = write!(
                            out,
                            r#"<path d="M{x},{lo} L{x},{hi} M{l},{lo} L{r},{lo} M{l},{hi} L{r},{hi}" stroke="{color}" stroke-width="1.2"/>"#,
                            x = num(px),
                            l = num(px - 4.0),
                            r = num(px + 4.0),
                            lo = num(lo),
                            hi = num(hi),
                        );
                    }
                    let _ = write!(
                        out,
                        r#"<circle cx="{}" cy="{}" r="3.5" fill="{color}">{title}</circle>"#,
                        num(px),
                        num(py)
                    );
                }
                Style::Dots => {
                    let _ = write!(
                        out,
                        r#"<circle cx="{}" cy="{}" r="3" fill="{color}" fill-opacity="0.8">{title}</circle>"#,
                        num(px),
                        num(py)
                    );
                }
                Style::Rings => {
                    let _ = write!(
                        out,
                        r#"<circle cx="{}" cy="{}" r="6" fill="none" stroke="{color}" stroke-width="1.5">{title}</circle>"#,
                        num(px),
                        num(py)
                    );
                }
            }
        }
    }
    let entries: Vec<(&str, &str, Style)> = series
        .iter()
        .map(|s| (s.name.as_str(), s.color.as_str(), s.style))
        .collect();
    legend(&mut out, &entries);
    out.push_str("</svg>");
    Plot { svg: out, skipped }
}

/// Grouped bars: one group per category, one bar per [`Bars`] row, y axis from 0.
pub fn bar_chart(chart: &Chart, categories: &[String], bars: &[Bars]) -> Plot {
    let mut skipped = 0;
    let values: Vec<f64> = bars
        .iter()
        .flat_map(|b| b.values.iter().copied())
        .filter(|v| v.is_finite())
        .collect();
    let y_axis = Axis::fit(&values, true, chart.y_range, chart.y_counts);
    let mut out = open(chart);
    let plot_w = WIDTH - LEFT - RIGHT;
    let group_w = plot_w / categories.len().max(1) as f64;
    let bar_w = group_w * 0.8 / bars.len().max(1) as f64;
    let x_ticks: Vec<(f64, String)> = categories
        .iter()
        .enumerate()
        .map(|(i, c)| (LEFT + group_w * (i as f64 + 0.5), c.clone()))
        .collect();
    frame_with(&mut out, chart, &x_ticks, &y_axis);
    let base = y_axis.to_py(0.0_f64.clamp(y_axis.min, y_axis.max));
    for (b, row) in bars.iter().enumerate() {
        let color = escape(&row.color);
        for (i, category) in categories.iter().enumerate() {
            let Some(&v) = row.values.get(i) else {
                continue;
            };
            if !v.is_finite() {
                skipped += 1;
                continue;
            }
            let x = LEFT + group_w * (i as f64 + 0.1) + bar_w * b as f64;
            let top = y_axis.to_py(v);
            let (y, h) = if top < base {
                (top, base - top)
            } else {
                (base, top - base)
            };
            let label = format!("{category}, {}: {}", row.name, y_axis.label(v));
            let _ = write!(
                out,
                r#"<rect x="{}" y="{}" width="{}" height="{}" fill="{color}">{}</rect>"#,
                num(x),
                num(y),
                num(bar_w * 0.95),
                num(h),
                hover(&label)
            );
        }
    }
    if bars.len() > 1 {
        let entries: Vec<(&str, &str, Style)> = bars
            .iter()
            .map(|b| (b.name.as_str(), b.color.as_str(), Style::Dots))
            .collect();
        legend(&mut out, &entries);
    }
    out.push_str("</svg>");
    Plot { svg: out, skipped }
}

/// A numeric axis: its range (rounded out to its ticks) and tick values.
#[derive(Debug, Clone)]
struct Axis {
    min: f64,
    max: f64,
    ticks: Vec<f64>,
    /// Decimals the tick labels need.
    decimals: usize,
    percent: bool,
    /// The distance between ticks.
    step: f64,
}

impl Axis {
    /// Fit an axis to finite `values` (with `zero` included when asked, or `fixed` as given);
    /// `counts` keeps ticks on whole numbers.
    fn fit(values: &[f64], zero: bool, fixed: Option<(f64, f64)>, counts: bool) -> Axis {
        let (mut lo, mut hi) = match fixed {
            Some((a, b)) if a.is_finite() && b.is_finite() && a < b => (a, b),
            _ => {
                let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                if lo.is_finite() && hi.is_finite() {
                    (lo, hi)
                } else {
                    (0.0, 1.0)
                }
            }
        };
        if zero {
            lo = lo.min(0.0);
            hi = hi.max(0.0);
        }
        if hi - lo < 1e-12 {
            let pad = if lo.abs() > 1e-12 {
                lo.abs() * 0.1
            } else {
                1.0
            };
            lo -= if zero && lo >= 0.0 { 0.0 } else { pad };
            hi += pad;
        }
        let step = nice_step((hi - lo) / 8.0);
        let step = if counts { step.max(1.0) } else { step };
        if fixed.is_none() {
            lo = (lo / step).floor() * step;
            hi = (hi / step).ceil() * step;
        }
        let mut ticks = Vec::new();
        let first = (lo / step).ceil() as i64;
        let last = (hi / step + 1e-9).floor() as i64;
        for k in first..=last {
            ticks.push(k as f64 * step);
        }
        let decimals = (-step.log10().floor()).max(0.0) as usize;
        Axis {
            min: lo,
            max: hi,
            ticks,
            decimals,
            percent: false,
            step,
        }
    }

    fn to_px(&self, v: f64) -> f64 {
        LEFT + (v - self.min) / (self.max - self.min) * (WIDTH - LEFT - RIGHT)
    }

    fn to_py(&self, v: f64) -> f64 {
        HEIGHT - BOTTOM - (v - self.min) / (self.max - self.min) * (HEIGHT - TOP - BOTTOM)
    }

    fn label(&self, v: f64) -> String {
        if self.percent {
            let decimals = (-(self.step * 100.0).log10().floor()).max(0.0) as usize;
            format!("{} %", fixed(v * 100.0, decimals))
        } else {
            fixed(v, self.decimals)
        }
    }
}

/// `values` plus two values 4 % of their range beyond their ends.
fn padded(values: &[f64]) -> Vec<f64> {
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut out = values.to_vec();
    if lo.is_finite() && hi.is_finite() {
        let pad = (hi - lo) * 0.04;
        out.extend([lo - pad, hi + pad]);
    }
    out
}

/// The step of 1, 2 or 5 × 10^k nearest above `raw`.
fn nice_step(raw: f64) -> f64 {
    let raw = if raw.is_finite() && raw > 0.0 {
        raw
    } else {
        1.0
    };
    let magnitude = 10f64.powf(raw.log10().floor());
    let f = raw / magnitude;
    let nice = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    nice * magnitude
}

fn open(chart: &Chart) -> String {
    format!(
        r##"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {} {}" role="img" aria-label="{t}"><title>{t}</title><rect width="{}" height="{}" fill="#fff"/>"##,
        num(WIDTH),
        num(HEIGHT),
        num(WIDTH),
        num(HEIGHT),
        t = escape(&chart.title)
    )
}

fn frame(out: &mut String, chart: &Chart, x: &Axis, y: &Axis) {
    let mut x = x.clone();
    x.percent = chart.x_percent;
    let ticks: Vec<(f64, String)> = x.ticks.iter().map(|&t| (x.to_px(t), x.label(t))).collect();
    frame_with(out, chart, &ticks, y);
}

/// Grid, y ticks, x ticks at given pixel positions, and the axis labels.
fn frame_with(out: &mut String, chart: &Chart, x_ticks: &[(f64, String)], y: &Axis) {
    let mut y = y.clone();
    y.percent = chart.y_percent;
    let (x0, x1) = (LEFT, WIDTH - RIGHT);
    let (y0, y1) = (HEIGHT - BOTTOM, TOP);
    out.push_str(r##"<g font-family="system-ui,sans-serif" font-size="13" fill="#333">"##);
    for &t in &y.ticks {
        let py = y.to_py(t);
        let _ = write!(
            out,
            r##"<path d="M{},{p} L{},{p}" stroke="#e3e3e3"/><text x="{}" y="{}" text-anchor="end">{}</text>"##,
            num(x0),
            num(x1),
            num(x0 - 6.0),
            num(py + 4.0),
            escape(&y.label(t)),
            p = num(py),
        );
    }
    for (px, label) in x_ticks {
        let _ = write!(
            out,
            r##"<path d="M{p},{} L{p},{}" stroke="#333"/><text x="{p}" y="{}" text-anchor="middle">{}</text>"##,
            num(y0),
            num(y0 + 5.0),
            num(y0 + 18.0),
            escape(label),
            p = num(*px),
        );
    }
    let _ = write!(
        out,
        r##"<path d="M{x0},{y1} L{x0},{y0} L{x1},{y0}" fill="none" stroke="#333"/><text x="{}" y="{}" text-anchor="middle">{}</text><text transform="translate({},{}) rotate(-90)" text-anchor="middle">{}</text></g>"##,
        num((x0 + x1) / 2.0),
        num(HEIGHT - 12.0),
        escape(&chart.x_label),
        num(16.0),
        num((y0 + y1) / 2.0),
        escape(&chart.y_label),
        x0 = num(x0),
        x1 = num(x1),
        y0 = num(y0),
        y1 = num(y1),
    );
}

/// One row of legend entries above the plot area.
fn legend(out: &mut String, entries: &[(&str, &str, Style)]) {
    out.push_str(r##"<g font-family="system-ui,sans-serif" font-size="13" fill="#333">"##);
    let mut x = LEFT;
    for (name, color, style) in entries {
        let color = escape(color);
        let mark = match style {
            Style::Line => format!(
                r#"<path d="M{},18 L{},18" stroke="{color}" stroke-width="2"/><circle cx="{}" cy="18" r="3.5" fill="{color}"/>"#,
                num(x),
                num(x + 18.0),
                num(x + 9.0)
            ),
            Style::Dots => format!(
                r#"<circle cx="{}" cy="18" r="4" fill="{color}"/>"#,
                num(x + 9.0)
            ),
            Style::Rings => format!(
                r#"<circle cx="{}" cy="18" r="6" fill="none" stroke="{color}" stroke-width="1.5"/>"#,
                num(x + 9.0)
            ),
        };
        let _ = write!(
            out,
            r#"{mark}<text x="{}" y="22">{}</text>"#,
            num(x + 24.0),
            escape(name)
        );
        // About 7 px per character at 12 px; good enough to keep entries apart.
        x += 24.0 + 7.0 * name.chars().count() as f64 + 16.0;
    }
    out.push_str("</g>");
}

/// Hover text as an SVG `<title>` child; nothing when empty.
fn hover(text: &str) -> String {
    if text.is_empty() {
        String::new()
    } else {
        format!("<title>{}</title>", escape(text))
    }
}

/// A coordinate with one decimal, never `-0.0`.
fn num(v: f64) -> String {
    fixed(v, 1)
}

/// `v` with `decimals` decimals, never a negative zero.
pub(super) fn fixed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(name: &str, points: &[(f64, f64, f64)]) -> Series {
        Series {
            name: name.into(),
            color: PALETTE[0].into(),
            style: Style::Line,
            points: points
                .iter()
                .map(|&(x, y, err)| Point {
                    x,
                    y,
                    err,
                    title: format!("{name} at {x}"),
                })
                .collect(),
        }
    }

    fn close_to(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    fn chart() -> Chart {
        Chart {
            title: "failure rate".into(),
            x_label: "budget".into(),
            y_label: "failure rate".into(),
            y_percent: true,
            ..Chart::default()
        }
    }

    #[test]
    fn non_finite_values_draw_no_mark_and_are_counted() {
        let s = line(
            "a",
            &[
                (10.0, 0.2, 0.05),
                (20.0, f64::NAN, 0.1),
                (f64::INFINITY, 0.3, 0.0),
                (40.0, 0.4, f64::NAN),
            ],
        );
        let plot = xy_plot(&chart(), &[s]);
        assert_eq!(plot.skipped, 2);
        assert!(!plot.svg.contains("NaN"), "{}", plot.svg);
        assert!(!plot.svg.contains("inf"), "{}", plot.svg);
        // Two dots drawn, one error bar (the NaN error draws none).
        assert_eq!(plot.svg.matches(r#"r="3.5""#).count(), 3, "2 dots + legend");
        assert_eq!(plot.svg.matches(" M").count(), 2, "{}", plot.svg);

        let bars = Bars {
            name: "before".into(),
            color: PALETTE[1].into(),
            values: vec![0.5, f64::NAN, f64::NEG_INFINITY],
        };
        let cats = ["a".to_string(), "b".into(), "c".into()];
        let plot = bar_chart(&chart(), &cats, &[bars]);
        assert_eq!(plot.skipped, 2);
        assert_eq!(plot.svg.matches("<rect").count(), 2, "background + one bar");
        assert!(!plot.svg.contains("NaN") && !plot.svg.contains("inf"));
    }

    #[test]
    fn nothing_finite_still_gives_a_well_formed_plot() {
        let plot = xy_plot(&chart(), &[line("a", &[(f64::NAN, f64::NAN, 0.0)])]);
        assert_eq!(plot.skipped, 1);
        assert!(plot.svg.starts_with("<svg") && plot.svg.ends_with("</svg>"));
        let plot = xy_plot(&chart(), &[]);
        assert!(plot.svg.ends_with("</svg>"));
        assert!(!plot.svg.contains("NaN"));
    }

    #[test]
    fn text_in_plots_is_escaped() {
        let mut s = line("<b>&", &[(1.0, 1.0, 0.0)]);
        s.color = "\"><script>".into();
        let plot = xy_plot(&chart(), &[s]);
        assert!(!plot.svg.contains("<b>") && !plot.svg.contains("<script>"));
        assert!(plot.svg.contains("&lt;b&gt;&amp;"));
    }

    #[test]
    fn ticks_are_round_numbers_covering_the_data() {
        let axis = Axis::fit(&[0.13, 0.87], false, None, false);
        let labels: Vec<String> = axis.ticks.iter().map(|&t| axis.label(t)).collect();
        assert_eq!(
            labels,
            [
                "0.1", "0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9"
            ]
        );
        assert!(
            close_to(axis.min, 0.1) && close_to(axis.max, 0.9),
            "{axis:?}"
        );
        let axis = Axis::fit(&[5.0, 5.0], true, None, false);
        assert!(axis.min <= 0.0 && axis.max >= 5.0);
        let axis = Axis::fit(&[0.0, 1.0], true, None, true);
        let labels: Vec<String> = axis.ticks.iter().map(|&t| axis.label(t)).collect();
        assert_eq!(labels, ["0", "1"], "counts tick on whole numbers");
        assert_eq!(fixed(-0.04, 1), "0.0");
        assert_eq!(fixed(-0.06, 1), "-0.1");
    }

    #[test]
    fn the_same_data_gives_the_same_bytes() {
        let s = [
            line("vlamotor", &[(10.0, 0.6, 0.05), (20.0, 0.55, 0.04)]),
            line("random", &[(10.0, 0.3, 0.1), (20.0, 0.31, 0.08)]),
        ];
        assert_eq!(xy_plot(&chart(), &s), xy_plot(&chart(), &s));
    }

    #[test]
    fn a_small_line_plot() {
        let mut random = line("random", &[(10.0, 0.3, 0.1), (20.0, 0.35, 0.05)]);
        random.color = PALETTE[1].into();
        let s = [
            line("vlamotor", &[(10.0, 0.6, 0.05), (20.0, 0.5, 0.0)]),
            random,
        ];
        insta::assert_snapshot!(xy_plot(&chart(), &s).svg.replace("><", ">\n<"));
    }
}
