//! Repair (DSL) text: which lines look like a program, which block of them to keep, and the
//! one character repair done on DSL text (typographic quotes to ASCII).
//!
//! The DSL is never rewritten otherwise: the parser reports its errors at exact positions,
//! and an extractor that "helped" would move or hide them.

use super::lex::{is_smart_double, is_smart_single, is_space};
use super::{FixKind, Fixes, OffsetMap};

/// What one line of text is, for deciding whether it belongs to a program.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Line {
    /// Empty or whitespace only.
    Blank,
    /// A `#` or `//` comment.
    Comment,
    /// A skill call `ident(…)` or a header `task kind(…)`, possibly after a list marker
    /// (`1.`, `-`): kept verbatim so the parser can point at the marker.
    Call,
    /// A line that opens like a call (`ident(` or `task kind(`) but does not close like one:
    /// cut off (`retry_grasp(coke_can`), or with text after the call. It belongs to the
    /// program, so the parser says what is wrong with it; prose it is not, because dropping
    /// it would lose a step without a word.
    BrokenCall,
    /// Anything else: prose.
    Other,
}

/// Strips a list marker (`1.`, `2)`, `-`, `*`, `+`, `•`) and the space after it.
fn strip_list_marker(t: &str) -> &str {
    let digits = t.bytes().take_while(u8::is_ascii_digit).count();
    let after = if digits > 0 {
        match t.as_bytes().get(digits) {
            Some(b'.' | b')') => t.get(digits + 1..),
            _ => None,
        }
    } else {
        t.strip_prefix(['-', '*', '+', '•'])
    };
    match after {
        Some(rest) if rest.starts_with([' ', '\t']) => rest.trim_start(),
        _ => t,
    }
}

/// Length of the identifier at the start of `s` (`[A-Za-z_][A-Za-z0-9_]*`), 0 if none.
fn ident_len(s: &str) -> usize {
    let b = s.as_bytes();
    match b.first() {
        Some(c) if c.is_ascii_alphabetic() || *c == b'_' => b
            .iter()
            .take_while(|c| c.is_ascii_alphanumeric() || **c == b'_')
            .count(),
        _ => 0,
    }
}

/// The part of a line before its trailing comment (`#` or `//` outside a string).
fn code_part(s: &str) -> &str {
    let mut in_str = false;
    let mut escaped = false;
    let mut prev_slash = false;
    for (i, c) in s.char_indices() {
        if in_str {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' || is_smart_double(c) {
                in_str = false;
            }
            continue;
        }
        if c == '"' || is_smart_double(c) {
            in_str = true;
        } else if c == '#' {
            return s.get(..i).unwrap_or(s);
        } else if c == '/' && prev_slash {
            return s.get(..i.saturating_sub(1)).unwrap_or(s);
        }
        prev_slash = c == '/';
    }
    s
}

/// Classifies one line (without its `\n`).
pub(super) fn classify(line: &str) -> Line {
    let t = line.trim_matches(is_space);
    if t.is_empty() {
        return Line::Blank;
    }
    if t.starts_with('#') || t.starts_with("//") {
        return Line::Comment;
    }
    let t = strip_list_marker(t);
    let n = ident_len(t);
    if n == 0 {
        return Line::Other;
    }
    let mut rest = t.get(n..).unwrap_or("");
    if t.get(..n) == Some("task") && rest.starts_with([' ', '\t']) {
        rest = rest.trim_start();
        let m = ident_len(rest);
        if m == 0 {
            return Line::Other;
        }
        rest = rest.get(m..).unwrap_or("");
    }
    if !rest.starts_with('(') {
        return Line::Other;
    }
    let code = code_part(rest).trim_end_matches(is_space);
    let code = code.strip_suffix([';', ',']).unwrap_or(code).trim_end();
    if code.ends_with(')') {
        Line::Call
    } else {
        Line::BrokenCall
    }
}

/// Whether any line of `text` is a skill call.
pub(super) fn has_program_line(text: &str) -> bool {
    text.lines().any(|l| classify(l) == Line::Call)
}

/// How many dropped call lines a [`Block`] keeps one by one; the rest are only counted
/// (the fixes that report them are capped anyway).
const MAX_DROPPED_LISTED: usize = super::MAX_FIXES_PER_KIND + 1;

/// A block of consecutive program lines chosen from prose.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct Block {
    /// First non-space character of the block's first line.
    pub start: usize,
    /// End of the last non-blank line, trailing spaces excluded.
    pub end: usize,
    /// Skill calls in the block (broken ones included).
    pub calls: usize,
    /// Lines outside the block that look like skill calls (whole or broken), which are not
    /// part of the program: `(start, end)` of each, trimmed, the first
    /// [`MAX_DROPPED_LISTED`] of them.
    pub dropped: Vec<(usize, usize)>,
    /// How many such lines there are in all.
    pub dropped_count: usize,
}

/// Finds the maximal runs of program-like lines (calls whole or broken, comments, and blank
/// lines between them) in `raw[start..end]` and keeps the run with the most skill calls;
/// among equals the last (a model that corrects itself writes the correction last).
pub(super) fn find_block(raw: &str, start: usize, end: usize) -> Option<Block> {
    let mut best: Option<Block> = None;
    // Every call-like line, to say afterwards which ones the chosen block leaves out.
    let mut calls_at: Vec<(usize, usize)> = Vec::new();
    // The run being built: (start, end, calls).
    let mut run: Option<(usize, usize, usize)> = None;
    let mut pos = start;
    let close = |run: &mut Option<(usize, usize, usize)>, best: &mut Option<Block>| {
        if let Some((s, e, calls)) = run.take()
            && calls > 0
            && best.as_ref().is_none_or(|b| calls >= b.calls)
        {
            *best = Some(Block {
                start: s,
                end: e,
                calls,
                dropped: Vec::new(),
                dropped_count: 0,
            });
        }
    };
    while pos < end {
        let line_end = raw
            .get(pos..end)
            .and_then(|rest| rest.find('\n'))
            .map_or(end, |k| pos + k);
        let line = raw.get(pos..line_end).unwrap_or("");
        match classify(line) {
            Line::Blank => {}
            Line::Other => close(&mut run, &mut best),
            kind @ (Line::Comment | Line::Call | Line::BrokenCall) => {
                let lead = line.len() - line.trim_start_matches(is_space).len();
                let trail = line.len() - line.trim_end_matches(is_space).len();
                let (s, e) = (pos + lead, line_end - trail);
                let is_call = usize::from(kind != Line::Comment);
                if is_call == 1 {
                    calls_at.push((s, e));
                }
                run = Some(match run {
                    Some((rs, _, c)) => (rs, e, c + is_call),
                    None => (s, e, is_call),
                });
            }
        }
        pos = line_end + 1;
    }
    close(&mut run, &mut best);
    best.map(|b| {
        let outside: Vec<(usize, usize)> = calls_at
            .into_iter()
            .filter(|&(s, _)| s < b.start || s >= b.end)
            .collect();
        Block {
            dropped_count: outside.len(),
            dropped: outside.into_iter().take(MAX_DROPPED_LISTED).collect(),
            ..b
        }
    })
}

/// Replaces typographic quotes in DSL text with ASCII ones, outside comments: `“ ” „` become
/// `"`; `‘ ’` become `'` outside strings only (inside a string they are apostrophes).
/// Returns `None` when the text has none, so that the caller keeps a verbatim slice.
pub(super) fn normalize_quotes(
    raw: &str,
    start: usize,
    end: usize,
    fixes: &mut Fixes,
) -> Option<(String, OffsetMap)> {
    let text = raw.get(start..end)?;
    if !text.contains(['\u{201c}', '\u{201d}', '\u{201e}', '\u{2018}', '\u{2019}']) {
        return None;
    }
    let mut out = String::with_capacity(text.len());
    let mut map = OffsetMap::starting_at(start, raw.len());
    let (mut in_str, mut in_comment, mut escaped, mut prev_slash) = (false, false, false, false);
    let mut changed = false;
    for (i, c) in text.char_indices() {
        let at = start + i;
        if c == '\n' {
            (in_str, in_comment, escaped, prev_slash) = (false, false, false, false);
            out.push(c);
            continue;
        }
        let replacement = if in_comment {
            None
        } else if in_str {
            if escaped {
                escaped = false;
                None
            } else if c == '\\' {
                escaped = true;
                None
            } else if c == '"' {
                in_str = false;
                None
            } else if is_smart_double(c) {
                in_str = false;
                Some('"')
            } else {
                None
            }
        } else if c == '#' || (c == '/' && prev_slash) {
            in_comment = true;
            None
        } else if c == '"' {
            in_str = true;
            None
        } else if is_smart_double(c) {
            in_str = true;
            Some('"')
        } else if is_smart_single(c) {
            Some('\'')
        } else {
            None
        };
        prev_slash = c == '/';
        match replacement {
            Some(r) => {
                changed = true;
                map.mark(out.len(), at);
                out.push(r);
                map.mark(out.len(), at + c.len_utf8());
                fixes.push(FixKind::SmartQuotes, at, || {
                    format!("replaced the typographic quote `{c}` with `{r}`")
                });
            }
            None => out.push(c),
        }
    }
    changed.then_some((out, map))
}
