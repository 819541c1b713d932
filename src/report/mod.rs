//! The pipeline's report: `report.json` (the data) and `report.html` (one self-contained page).
//!
//! [`PipelineReport`] is plain data the pipeline fills; [`to_json`] writes it and
//! [`render_html`] turns it and the contact sheets into a page that needs nothing beside it:
//! no network, no external CSS, scripts or fonts; PNGs inlined as data URLs, plots as inline
//! SVG drawn by [`svg`]. Every string from the data is HTML-escaped, since instructions,
//! programs and ids come from files a user did not write. This module never prints and
//! imports nothing of the crate.

mod data;
mod html;
pub mod svg;

pub use data::{
    CurvePoint, Example, FineTuningSection, PipelineReport, ProjectedPoint, RepairSection,
    SelectionSection, StageInfo, Stat, StrategyFigures, TaskBeforeAfter, TaskRepair, TaskSelection,
};
pub use html::render_html;

use miette::Diagnostic;
use thiserror::Error;

/// A report that could not be rendered, naming the image at fault.
#[derive(Debug, Error, Diagnostic, PartialEq, Eq)]
pub enum ReportError {
    /// An example names a contact sheet the images map does not hold.
    #[error("example `{example}` names the image `{name}`, which was not given")]
    #[diagnostic(
        code(report::missing_image),
        help("every `failed_sheet` and `repaired_sheet` must be a key of the images map")
    )]
    MissingImage {
        /// The example's id.
        example: String,
        /// The image name.
        name: String,
    },
    /// The bytes given for an image are not a PNG.
    #[error(
        "the image `{name}` of example `{example}` is not a PNG (its first bytes are not the PNG signature)"
    )]
    #[diagnostic(code(report::not_png))]
    NotPng {
        /// The example's id.
        example: String,
        /// The image name.
        name: String,
    },
}

/// The report as pretty JSON, what the pipeline writes as `report.json`.
///
/// Non-finite numbers become `null` (JSON has no NaN); they read back as NaN.
pub fn to_json(report: &PipelineReport) -> String {
    // The types hold only strings, numbers, booleans, sequences and string-keyed structs, so
    // serialising cannot fail.
    serde_json::to_string_pretty(report).unwrap_or_default()
}

/// `text` safe inside HTML or SVG text and attribute values (quoted with `"` or `'`).
fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Read a report written by [`to_json`].
pub fn from_json(text: &str) -> Result<PipelineReport, serde_json::Error> {
    serde_json::from_str(text)
}

#[cfg(test)]
mod tests;
