//! Reading a program from text: deciding DSL or JSON, parsing, and JSON errors with positions.

use crate::diag::{Code, Diagnostic, Location, Span};
use crate::lang::json::read_json_program;
use crate::lang::{Form, Program, parse_program_at};

/// Largest program text accepted (1 MiB).
pub const MAX_PROGRAM_BYTES: u64 = 1 << 20;

/// A program read from text, with the diagnostics of reading it.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadProgram {
    /// The program (what could be read of it); `None` when the JSON did not parse at all.
    pub program: Option<Program>,
    /// Syntax, json and schema diagnostics.
    pub diagnostics: Vec<Diagnostic>,
}

/// The form of a file: `.json` is JSON, `.repair` is DSL, otherwise JSON if the text
/// starts with `{` or `[`.
pub fn detect_form(file_name: &str, text: &str) -> Form {
    if file_name.ends_with(".json") {
        Form::Json
    } else if file_name.ends_with(".repair") {
        Form::Dsl
    } else if text.trim_start().starts_with(['{', '[']) {
        Form::Json
    } else {
        Form::Dsl
    }
}

/// Parse program text of a known form.
pub fn read_program(text: &str, form: Form) -> ReadProgram {
    read_program_at(text, form, 0)
}

/// Parse program text that starts at byte `base` of a larger document; spans point into it.
pub fn read_program_at(text: &str, form: Form, base: usize) -> ReadProgram {
    match form {
        Form::Dsl => {
            let parsed = parse_program_at(text, base);
            ReadProgram {
                program: Some(parsed.program),
                diagnostics: parsed.diagnostics,
            }
        }
        Form::Json => match serde_json::from_str::<serde_json::Value>(text) {
            Ok(value) => {
                let (program, diagnostics) = read_json_program(&value);
                ReadProgram {
                    program: Some(program),
                    diagnostics,
                }
            }
            Err(e) => ReadProgram {
                program: None,
                diagnostics: vec![json_error(text, &e, base)],
            },
        },
    }
}

/// A `json` diagnostic at serde's line and column.
pub fn json_error(text: &str, error: &serde_json::Error, base: usize) -> Diagnostic {
    let offset = base + offset_of(text, error.line(), error.column());
    let message = error.to_string();
    // serde appends " at line L column C"; the location carries that already.
    let message = message
        .split(" at line ")
        .next()
        .unwrap_or(&message)
        .to_string();
    // Nesting past the reader's depth is a limit of the input, not a slip in its JSON.
    if message.contains("recursion limit exceeded") {
        return Diagnostic::new(
            Code::InputLimit,
            "the program nests arrays or objects more than 128 deep".to_string(),
        )
        .at(Location::Span(Span::new(offset, offset)))
        .help("a program is a flat list of steps with plain arguments; is this the right file?");
    }
    Diagnostic::new(
        Code::Json,
        format!("the program is not valid JSON: {message}"),
    )
    .at(Location::Span(Span::new(offset, offset)))
    .help("`vlamotor vlm-check` repairs common slips (fences, trailing commas, comments, quotes)")
}

/// Byte offset of a 1-based line and (character) column; clamps to the text.
fn offset_of(text: &str, line: usize, column: usize) -> usize {
    let mut offset = 0;
    for (i, l) in text.split('\n').enumerate() {
        if i + 1 == line {
            let col: usize = l
                .chars()
                .take(column.saturating_sub(1))
                .map(char::len_utf8)
                .sum();
            return (offset + col).min(text.len());
        }
        offset += l.len() + 1;
    }
    text.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deep_nesting_is_an_input_limit() {
        let text = "[".repeat(100_000);
        let read = read_program(&text, Form::Json);
        assert_eq!(
            read.diagnostics[0].code,
            Code::InputLimit,
            "{:?}",
            read.diagnostics
        );
    }

    #[test]
    fn forms_and_json_errors() {
        assert_eq!(detect_form("a.json", "x"), Form::Json);
        assert_eq!(detect_form("a.repair", "{"), Form::Dsl);
        assert_eq!(detect_form("-", "  [{}]"), Form::Json);
        let text = "{\"steps\": [\n  {\"skill\": \"x\",}\n]}";
        let r = read_program(text, Form::Json);
        assert!(r.program.is_none());
        let Some(Location::Span(s)) = &r.diagnostics[0].location else {
            panic!()
        };
        assert_eq!(s.line_column(text).0, 2);
    }
}
