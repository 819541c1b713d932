//! `vlm-check`: raw model text in, verdict out.
//!
//! The pipeline: [`crate::lang::lenient::extract`] finds the program in prose or fences and
//! repairs lenient JSON (each repair a `lenient-fix` warning, an error under `strict`),
//! the form decides the reader, and the checker runs. Diagnostics of a DSL program that
//! was taken verbatim from the answer point into the answer itself.

use super::checker::{CheckOptions, CheckReport, check_program};
use super::input::read_program_at;
use crate::diag::{Code, Diagnostic, Location, Severity, Span};
use crate::lang::Form;
use crate::lang::lenient::{self, ExtractError};
use crate::skills::Registry;

/// Options of `vlm-check`.
#[derive(Debug, Clone, Copy, Default)]
pub struct VlmOptions<'a> {
    /// What the checker checks against.
    pub check: CheckOptions<'a>,
    /// Lenient repairs are errors, not warnings.
    pub strict: bool,
}

/// The verdict on one model answer.
#[derive(Debug, Clone, PartialEq)]
pub struct VlmReport {
    /// The checker's report, lenient fixes and extraction problems included.
    pub report: CheckReport,
    /// The form the program was found in, if one was found.
    pub form: Option<Form>,
    /// The text the diagnostics' spans point into: the raw answer when the program was taken
    /// from it verbatim, else the repaired program text.
    pub source_text: String,
}

/// Check a raw model answer.
pub fn vlm_check(raw: &str, registry: &Registry, options: &VlmOptions<'_>) -> VlmReport {
    let extracted = match lenient::extract(raw) {
        Ok(e) => e,
        Err(error) => {
            let code = match error {
                ExtractError::TooLarge { .. } | ExtractError::TooDeep { .. } => Code::InputLimit,
                // An empty answer is an empty program, whichever form was asked for.
                ExtractError::Empty => Code::EmptyProgram,
                _ => Code::Json,
            };
            // The problem, and what to do in the model's terms: the re-prompt passes the
            // help to the model, which cannot "ask the model".
            let (problem, help, operator) = error.advice();
            let mut diagnostic = Diagnostic::new(code, problem).help(help);
            if let Some(o) = operator {
                diagnostic = diagnostic.operator_help(o);
            }
            return VlmReport {
                report: CheckReport {
                    diagnostics: vec![diagnostic],
                    program: None,
                },
                form: None,
                source_text: raw.to_string(),
            };
        }
    };
    let severity = if options.strict {
        Severity::Error
    } else {
        Severity::Warning
    };
    let verbatim = raw
        .get(extracted.offset..extracted.offset + extracted.text.len())
        .is_some_and(|slice| slice == extracted.text);
    let mut diagnostics: Vec<Diagnostic> = extracted
        .fixes
        .iter()
        .map(|fix| {
            let location = verbatim.then(|| Location::Span(Span::new(fix.offset, fix.offset)));
            let mut d = Diagnostic::new(Code::LenientFix, fix.message.clone())
                .with_severity(severity)
                .at_opt(location)
                .found(fix.kind.as_str().to_string());
            if fix.kind.is_lossy() {
                // Text the model wrote is not in the program: never `ok`, strict or not.
                // The message quotes what was lost; the help asks for it back.
                d = d.with_severity(Severity::Error).help(match fix.kind {
                    lenient::FixKind::Truncated => {
                        "answer again with the complete program, every step to the end"
                    }
                    _ => {
                        "put every skill call in the program, one per line, with no prose \
                         between them"
                    }
                });
            } else if options.strict {
                // The help goes into the re-prompt, where a flag means nothing.
                d = d
                    .help("answer with the program only, as valid JSON or Repair lines")
                    .operator_help("`--strict` makes every lenient repair an error");
            }
            d
        })
        .collect();
    let form = match extracted.form {
        lenient::Form::Json => Form::Json,
        lenient::Form::Dsl => Form::Dsl,
    };
    let base = if verbatim { extracted.offset } else { 0 };
    let read = read_program_at(&extracted.text, form, base);
    diagnostics.extend(read.diagnostics);
    let report = match read.program {
        Some(program) => check_program(&program, registry, &options.check, diagnostics),
        None => CheckReport {
            diagnostics,
            program: None,
        },
    };
    VlmReport {
        report,
        form: Some(form),
        source_text: if verbatim {
            raw.to_string()
        } else {
            extracted.text
        },
    }
}
