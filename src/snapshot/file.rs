//! insta's `.snap` file format: a YAML header between two `---` lines, then the body, LF
//! line endings, one trailing newline. Written the way insta writes it, so `cargo insta
//! review` and `cargo insta accept` work on vlamotor's `.snap.new` files too.

use std::path::Path;

use crate::fsio::{FileError, read_text, write_atomic};

/// Largest snapshot file read (16 MiB: a 1000-step plan is well under 1 MiB).
pub const MAX_SNAPSHOT_BYTES: u64 = 16 << 20;

/// The header keys vlamotor writes, in insta's order (insta reads `source`, `description`
/// and `expression` and ignores keys it does not know).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// The program, relative to the snapshot's folder.
    pub source: String,
    /// What the snapshot holds and at which precision.
    pub description: String,
    /// What produced the body (`grounded plan`, `physics outcome`).
    pub expression: String,
}

/// A YAML scalar in double quotes: a JSON string is one (JSON's escapes are YAML's).
fn yaml_string(s: &str) -> String {
    serde_json::Value::String(s.to_string()).to_string()
}

/// The whole file: header, then `body` with CRLF turned into LF, trailing blank lines
/// dropped (insta trims them when it compares) and one final newline.
pub fn render(header: &Header, body: &str) -> String {
    format!(
        "---\nsource: {}\ndescription: {}\nexpression: {}\n---\n{}\n",
        yaml_string(&header.source),
        yaml_string(&header.description),
        yaml_string(&header.expression),
        normalize(body)
    )
}

/// The body as insta compares it: LF line endings, no trailing whitespace at the end.
pub fn normalize(body: &str) -> String {
    body.replace("\r\n", "\n").trim_end().to_string()
}

/// The body of a `.snap` file's text, normalised; `None` when the text is not in the
/// format (no header between `---` lines).
pub fn body_of(text: &str) -> Option<String> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text.split_inclusive('\n');
    if lines.next()?.trim_end() != "---" {
        return None;
    }
    let mut offset = text.find('\n')? + 1;
    for line in lines {
        offset += line.len();
        if line.trim_end() == "---" {
            return Some(normalize(&text[offset..]));
        }
    }
    None
}

/// What is on disk at a snapshot path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Stored {
    /// No file there.
    Missing,
    /// A snapshot with this (normalised) body.
    Body(String),
    /// A file that is not in insta's format.
    Malformed,
}

/// Read the snapshot at `path`.
pub fn read(path: &Path) -> Result<Stored, FileError> {
    if !path.exists() {
        return Ok(Stored::Missing);
    }
    let text = read_text(path, MAX_SNAPSHOT_BYTES)?;
    Ok(body_of(&text).map_or(Stored::Malformed, Stored::Body))
}

/// Write a snapshot atomically, creating its folder.
pub fn write(path: &Path, header: &Header, body: &str) -> Result<(), FileError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| FileError::Io {
            action: "create the snapshot folder",
            path: dir.to_path_buf(),
            source,
        })?;
    }
    write_atomic(path, render(header, body).as_bytes())
}

/// Remove a file that may not be there.
pub fn remove_if_present(path: &Path) -> Result<(), FileError> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(source) => Err(FileError::Io {
            action: "remove",
            path: path.to_path_buf(),
            source,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Header {
        Header {
            source: "../a \"b\".repair".into(),
            description: "plan: 0.1 mm".into(),
            expression: "grounded plan".into(),
        }
    }

    #[test]
    fn a_rendered_file_reads_back() {
        let text = render(&header(), "step 1 a: ok\r\nplan: ok\n\n\n");
        assert_eq!(
            text,
            "---\nsource: \"../a \\\"b\\\".repair\"\ndescription: \"plan: 0.1 mm\"\nexpression: \"grounded plan\"\n---\nstep 1 a: ok\nplan: ok\n"
        );
        assert_eq!(body_of(&text).as_deref(), Some("step 1 a: ok\nplan: ok"));
    }

    #[test]
    fn text_without_a_header_is_not_a_snapshot() {
        assert_eq!(body_of("step 1 a: ok\n"), None);
        assert_eq!(body_of("---\nsource: x\n"), None);
        assert_eq!(
            body_of("---\r\nsource: x\r\n---\r\nbody\r\n").as_deref(),
            Some("body")
        );
    }
}
