//! Diagnostics: the one model every checker speaks, and its three renderings.
//!
//! A [`Diagnostic`] is data (stable [`Code`], [`Severity`], [`Location`], message,
//! expected/found, suggestions, help); rendering is separate ([`render`]): miette for
//! people, JSON for tools, a compact re-prompt for a VLM. The module sits below the
//! language so the parser, the declaration loader and the checker share it.

mod code;
pub mod render;
mod suggest;

pub use code::{Code, ErrorKind, UnknownCode, explain};
pub use suggest::{did_you_mean, edit_distance};

use serde::Serialize;

/// Byte range `[start, end)` into the text a program or declaration was parsed from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct Span {
    /// First byte.
    pub start: usize,
    /// One past the last byte.
    pub end: usize,
}

impl Span {
    /// A span from byte offsets.
    pub fn new(start: usize, end: usize) -> Span {
        Span { start, end }
    }

    /// The smallest span covering both.
    pub fn join(self, other: Span) -> Span {
        Span::new(self.start.min(other.start), self.end.max(other.end))
    }

    /// 1-based line and column (in characters) of `start` within `text`.
    pub fn line_column(self, text: &str) -> (usize, usize) {
        line_column(text, self.start)
    }
}

/// 1-based line and character column of byte `offset` in `text` (clamped to the text).
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

/// Where a problem is: a span of DSL text or a JSON Pointer into a JSON program.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Location {
    /// Bytes of the DSL (or declaration) text.
    Span(Span),
    /// RFC 6901 pointer into the JSON document, e.g. `/steps/1/arguments/width`.
    Pointer(String),
}

/// How bad a problem is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// The program must not run.
    Error,
    /// The program can run, but something is probably not what was meant.
    Warning,
}

/// One problem found in a program, a declaration or a VLM answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    /// Stable machine-readable kind.
    pub code: Code,
    /// Error or warning.
    pub severity: Severity,
    /// What is wrong, in the user's terms.
    pub message: String,
    /// Where, when known.
    pub location: Option<Location>,
    /// What the declaration or grammar wanted, e.g. `0 m..0.08 m`.
    pub expected: Option<String>,
    /// What was written, e.g. `0.12 m`.
    pub found: Option<String>,
    /// Ranked replacements, best first ("did you mean").
    pub suggestions: Vec<String>,
    /// What to do about it, in the terms of whoever wrote the program (a person or a
    /// model): edits to the program, never command-line flags, because the re-prompt
    /// passes it to a model that can only rewrite its answer.
    pub help: Option<String>,
    /// What the person or pipeline running vlamotor can do instead (a flag to pass, an
    /// option to change). Shown to people and tools; the re-prompt leaves it out.
    pub operator_help: Option<String>,
}

impl Diagnostic {
    /// A diagnostic of `code` with its default severity and a message.
    pub fn new(code: Code, message: impl Into<String>) -> Diagnostic {
        Diagnostic {
            code,
            severity: code.default_severity(),
            message: message.into(),
            location: None,
            expected: None,
            found: None,
            suggestions: Vec::new(),
            help: None,
            operator_help: None,
        }
    }

    /// Set the location.
    pub fn at(mut self, location: Location) -> Diagnostic {
        self.location = Some(location);
        self
    }

    /// Set the location when there is one.
    pub fn at_opt(mut self, location: Option<Location>) -> Diagnostic {
        self.location = location;
        self
    }

    /// Set the expected value.
    pub fn expected(mut self, expected: impl Into<String>) -> Diagnostic {
        self.expected = Some(expected.into());
        self
    }

    /// Set the value found.
    pub fn found(mut self, found: impl Into<String>) -> Diagnostic {
        self.found = Some(found.into());
        self
    }

    /// Set the help line.
    pub fn help(mut self, help: impl Into<String>) -> Diagnostic {
        self.help = Some(help.into());
        self
    }

    /// Set the advice for whoever runs vlamotor (see [`Diagnostic::operator_help`]).
    pub fn operator_help(mut self, help: impl Into<String>) -> Diagnostic {
        self.operator_help = Some(help.into());
        self
    }

    /// Set the suggestions; a single suggestion also becomes the help when none is set.
    pub fn suggest(mut self, suggestions: Vec<String>) -> Diagnostic {
        if self.help.is_none()
            && let [one] = suggestions.as_slice()
        {
            self.help = Some(format!("did you mean `{one}`?"));
        }
        self.suggestions = suggestions;
        self
    }

    /// Override the severity (e.g. `--strict` turns lenient fixes into errors).
    pub fn with_severity(mut self, severity: Severity) -> Diagnostic {
        self.severity = severity;
        self
    }

    /// Whether this is an error.
    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }
}

/// Whether any diagnostic in the list is an error.
pub fn has_errors(diagnostics: &[Diagnostic]) -> bool {
    diagnostics.iter().any(Diagnostic::is_error)
}

/// Order diagnostics by position (spans first by offset, then pointers), keeping the
/// discovery order among equals, so output is stable however the checker walks.
pub fn sort_by_location(diagnostics: &mut [Diagnostic]) {
    fn key(d: &Diagnostic) -> (u8, usize, String) {
        match &d.location {
            Some(Location::Span(s)) => (0, s.start, String::new()),
            Some(Location::Pointer(p)) => (1, pointer_step(p), String::new()),
            None => (2, 0, String::new()),
        }
    }
    diagnostics.sort_by_key(key);
}

/// The step index a pointer refers to (`/steps/3/...` → 3), for ordering.
fn pointer_step(pointer: &str) -> usize {
    pointer
        .split('/')
        .nth(2)
        .and_then(|s| s.parse().ok())
        .map_or(0, |i: usize| i + 1)
}

/// Escape one reference token for a JSON Pointer (RFC 6901).
pub fn pointer_token(token: &str) -> String {
    token.replace('~', "~0").replace('/', "~1")
}
