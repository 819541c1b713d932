//! Renderings of diagnostics: human (miette), JSON (for tools), prompt (for a VLM).

use std::fmt::Write as _;

use miette::{GraphicalReportHandler, GraphicalTheme, LabeledSpan, MietteDiagnostic, NamedSource};
use serde::Serialize;

use super::{Diagnostic, Location, Severity};

/// The text diagnostics point into, with a name for headers (a path or `<stdin>`).
#[derive(Debug, Clone, Copy)]
pub struct Source<'a> {
    /// File name shown to the user.
    pub name: &'a str,
    /// The exact text whose byte offsets the spans use.
    pub text: &'a str,
}

/// The JSON shape of one diagnostic; field order is stable.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JsonDiagnostic {
    /// Stable code.
    pub code: String,
    /// `error` or `warning`.
    pub severity: Severity,
    /// What is wrong.
    pub message: String,
    /// JSON Pointer for JSON programs, else null.
    pub path: Option<String>,
    /// 1-based line for DSL text, else null.
    pub line: Option<usize>,
    /// 1-based column for DSL text, else null.
    pub column: Option<usize>,
    /// Expected value.
    pub expected: Option<String>,
    /// Found value.
    pub found: Option<String>,
    /// Ranked suggestions.
    pub suggestions: Vec<String>,
    /// What to do, in the program author's terms.
    pub help: Option<String>,
    /// What whoever runs vlamotor can do instead (a flag); absent when there is nothing.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub operator_help: Option<String>,
}

/// Convert one diagnostic to its JSON shape, resolving spans to line/column in `source`.
pub fn to_json(diagnostic: &Diagnostic, source: Option<Source<'_>>) -> JsonDiagnostic {
    let (path, line, column) = match (&diagnostic.location, source) {
        (Some(Location::Pointer(p)), _) => (Some(p.clone()), None, None),
        (Some(Location::Span(span)), Some(src)) => {
            let (l, c) = span.line_column(src.text);
            (None, Some(l), Some(c))
        }
        _ => (None, None, None),
    };
    JsonDiagnostic {
        code: diagnostic.code.as_str().to_string(),
        severity: diagnostic.severity,
        message: diagnostic.message.clone(),
        path,
        line,
        column,
        expected: diagnostic.expected.clone(),
        found: diagnostic.found.clone(),
        suggestions: diagnostic.suggestions.clone(),
        help: diagnostic.help.clone(),
        operator_help: diagnostic.operator_help.clone(),
    }
}

/// Options for the human rendering.
#[derive(Debug, Clone, Copy)]
pub struct HumanOptions {
    /// Use colour and unicode box drawing.
    pub color: bool,
    /// Wrap width in columns.
    pub width: usize,
}

impl Default for HumanOptions {
    fn default() -> Self {
        HumanOptions {
            color: false,
            width: 100,
        }
    }
}

/// Render diagnostics for people through miette's graphical handler.
pub fn render_human(
    diagnostics: &[Diagnostic],
    source: Option<Source<'_>>,
    options: HumanOptions,
) -> String {
    let theme = if options.color {
        GraphicalTheme::unicode()
    } else {
        GraphicalTheme::unicode_nocolor()
    };
    let handler = GraphicalReportHandler::new_themed(theme)
        .with_width(options.width)
        .with_links(false);
    let mut out = String::new();
    for diagnostic in diagnostics {
        let report = to_miette(diagnostic, source);
        // Writing into a String cannot fail; a failing handler would only lose the snippet.
        if handler.render_report(&mut out, report.as_ref()).is_err() {
            let _ = writeln!(out, "{}: {}", diagnostic.code, diagnostic.message);
        }
    }
    out
}

fn to_miette(diagnostic: &Diagnostic, source: Option<Source<'_>>) -> miette::Report {
    let mut message = diagnostic.message.clone();
    if let Some(Location::Pointer(p)) = &diagnostic.location {
        let _ = write!(message, " (at {})", pointer_display(p));
    }
    let mut label_text = match (&diagnostic.expected, &diagnostic.found) {
        (Some(e), Some(f)) => format!("expected {e}, found {f}"),
        (Some(e), None) => format!("expected {e}"),
        (None, Some(f)) => format!("found {f}"),
        (None, None) => String::new(),
    };
    let mut m = MietteDiagnostic::new(message)
        .with_code(diagnostic.code.as_str())
        .with_severity(match diagnostic.severity {
            Severity::Error => miette::Severity::Error,
            Severity::Warning => miette::Severity::Warning,
        });
    let mut help = diagnostic.help.clone();
    if diagnostic.suggestions.len() > 1 {
        let list = diagnostic
            .suggestions
            .iter()
            .map(|s| format!("`{s}`"))
            .collect::<Vec<_>>()
            .join(", ");
        help = Some(match help {
            Some(h) => format!("{h} (candidates: {list})"),
            None => format!("did you mean one of {list}?"),
        });
    }
    // People see both helps: the edit to the program and, after it, the flag.
    help = match (help, &diagnostic.operator_help) {
        (Some(h), Some(o)) => Some(format!("{h}; {o}")),
        (None, Some(o)) => Some(o.clone()),
        (h, None) => h,
    };
    if let Some(h) = help {
        m = m.with_help(h);
    }
    match (&diagnostic.location, source) {
        (Some(Location::Span(span)), Some(src)) => {
            let start = span.start.min(src.text.len());
            let len = span.end.min(src.text.len()).saturating_sub(start);
            if label_text.is_empty() {
                label_text = "here".to_string();
            }
            m = m.with_label(LabeledSpan::new(Some(label_text), start, len));
            miette::Report::new(m)
                .with_source_code(NamedSource::new(src.name, src.text.to_string()))
        }
        _ => {
            if !label_text.is_empty() {
                m.message = format!("{}; {label_text}", m.message);
            }
            miette::Report::new(m)
        }
    }
}

/// Count of errors and warnings.
pub fn counts(diagnostics: &[Diagnostic]) -> (usize, usize) {
    let errors = diagnostics.iter().filter(|d| d.is_error()).count();
    (errors, diagnostics.len() - errors)
}

/// Render the compact re-prompt text for a VLM: a count line, one line per diagnostic,
/// and the instruction to answer with the complete corrected program.
pub fn render_prompt(diagnostics: &[Diagnostic], source: Option<Source<'_>>) -> String {
    let (errors, warnings) = counts(diagnostics);
    let mut out = String::new();
    if errors == 0 {
        let _ = writeln!(
            out,
            "The program is valid ({warnings} warning{}).",
            plural(warnings)
        );
    } else {
        let _ = writeln!(
            out,
            "The program has {errors} error{} and {warnings} warning{}:",
            plural(errors),
            plural(warnings)
        );
    }
    // Lenient repairs matter to the pipeline, not to the model's next answer: one line.
    let (fixes, rest): (Vec<&Diagnostic>, Vec<&Diagnostic>) = diagnostics
        .iter()
        .partition(|d| d.code == super::Code::LenientFix && !d.is_error());
    let mut n = 0;
    if !fixes.is_empty() {
        n += 1;
        let mut kinds: Vec<String> = fixes.iter().filter_map(|d| d.found.clone()).collect();
        kinds.dedup();
        let _ = writeln!(
            out,
            "{n}. [lenient-fix] the answer needed {} repair{} ({}); answer with the program only next time",
            fixes.len(),
            plural(fixes.len()),
            kinds.join(", ")
        );
    }
    for d in rest {
        n += 1;
        let j = to_json(d, source);
        let mut line = format!("{n}. [{}] {}", j.code, j.message);
        match (&j.path, j.line, j.column) {
            (Some(p), _, _) => {
                let _ = write!(line, " (at {})", pointer_display(p));
            }
            (None, Some(l), Some(c)) => {
                let _ = write!(line, " (line {l}, column {c})");
            }
            _ => {}
        }
        if let Some(e) = &j.expected {
            let _ = write!(line, "; expected {e}");
        }
        if let Some(f) = &j.found {
            let _ = write!(line, ", found {f}");
        }
        if let Some(h) = &j.help {
            let _ = write!(line, ". {h}");
        }
        if !j.suggestions.is_empty()
            && !j
                .help
                .as_deref()
                .is_some_and(|h| h.contains("did you mean"))
        {
            let list: Vec<String> = j.suggestions.iter().map(|s| format!("`{s}`")).collect();
            let _ = write!(line, ". Did you mean {}?", list.join(" or "));
        }
        let _ = writeln!(out, "{line}");
    }
    if errors > 0 {
        out.push_str("Fix every error. Return the complete corrected program only.\n");
    }
    out
}

/// A JSON Pointer for reading: the empty pointer is the document root.
fn pointer_display(pointer: &str) -> &str {
    if pointer.is_empty() {
        "the root"
    } else {
        pointer
    }
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diag::{Code, Span};

    #[test]
    fn json_resolves_line_and_column() {
        let text = "relocalize_object(can)\nchange_gripper_width(12 cm)\n";
        let d = Diagnostic::new(Code::OutOfRange, "too wide")
            .at(Location::Span(Span::new(44, 49)))
            .expected("0 m..0.08 m")
            .found("0.12 m");
        let j = to_json(
            &d,
            Some(Source {
                name: "p.repair",
                text,
            }),
        );
        assert_eq!((j.line, j.column), (Some(2), Some(22)));
        assert_eq!(j.path, None);
        let human = render_human(
            std::slice::from_ref(&d),
            Some(Source {
                name: "p.repair",
                text,
            }),
            HumanOptions::default(),
        );
        assert!(human.contains("out-of-range"), "{human}");
        assert!(
            human.contains("expected 0 m..0.08 m, found 0.12 m"),
            "{human}"
        );
        let prompt = render_prompt(
            &[d],
            Some(Source {
                name: "p.repair",
                text,
            }),
        );
        assert!(prompt.starts_with("The program has 1 error and 0 warnings:"));
        assert!(prompt.contains("(line 2, column 22)"));
        assert!(prompt.ends_with("Return the complete corrected program only.\n"));
    }
}
