//! Comparing snapshot bodies: a line matches when it differs at most by one unit of the
//! last written digit of each decimal number, and a mismatch is shown as a unified diff.
//!
//! The tolerance is what lets a snapshot taken on one CPU pass on another: a value just
//! beside a rounding boundary can round either way. Integers (step and operation numbers,
//! waypoint counts) and all other text must match exactly.

use std::ops::Range;

use similar::algorithms::{Capture, Replace, myers};
use similar::{DiffTag, group_diff_ops};

/// Lines of context around each change.
pub const CONTEXT_LINES: usize = 3;

/// A piece of a line: text, or a decimal number as written.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Token<'a> {
    Text(&'a str),
    /// `mantissa × 10^-scale`, exactly as written (`-12.345` is −12345, scale 3).
    Decimal {
        mantissa: i128,
        scale: usize,
    },
}

fn is_word(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_' || b == b'.'
}

/// Split a line into text and decimal numbers. A number starts at a digit (or a `-` before
/// one) that does not continue a word, so `pose2` and `v1.5` stay text.
fn tokens(line: &str) -> Vec<Token<'_>> {
    let bytes = line.as_bytes();
    let mut out = Vec::new();
    let mut text_start = 0;
    let mut i = 0;
    while i < bytes.len() {
        let starts_number = (i == 0 || !is_word(bytes[i - 1]))
            && (bytes[i].is_ascii_digit()
                || (bytes[i] == b'-' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit)));
        if !starts_number {
            i += 1;
            continue;
        }
        let start = i;
        i += 1;
        while i < bytes.len() && bytes[i].is_ascii_digit() {
            i += 1;
        }
        let mut end = i;
        if bytes.get(i) == Some(&b'.') && bytes.get(i + 1).is_some_and(u8::is_ascii_digit) {
            end = i + 1;
            while end < bytes.len() && bytes[end].is_ascii_digit() {
                end += 1;
            }
        }
        i = end;
        let written = &line[start..end];
        let Some((whole, fraction)) = written.split_once('.') else {
            // Integers compare as text.
            continue;
        };
        let Ok(mantissa) = format!("{whole}{fraction}").parse::<i128>() else {
            continue;
        };
        if text_start < start {
            out.push(Token::Text(&line[text_start..start]));
        }
        out.push(Token::Decimal {
            mantissa,
            scale: fraction.len(),
        });
        text_start = end;
    }
    if text_start < bytes.len() {
        out.push(Token::Text(&line[text_start..]));
    }
    out
}

/// Whether two lines match within the tolerance: the same text around the numbers, the
/// same number of decimals, and each decimal within one unit of its last digit.
pub fn lines_match(old: &str, new: &str) -> bool {
    if old == new {
        return true;
    }
    let (a, b) = (tokens(old), tokens(new));
    a.len() == b.len()
        && a.iter().zip(&b).all(|pair| match pair {
            (Token::Text(x), Token::Text(y)) => x == y,
            (
                Token::Decimal {
                    mantissa: m,
                    scale: s,
                },
                Token::Decimal {
                    mantissa: n,
                    scale: t,
                },
            ) => s == t && m.abs_diff(*n) <= 1,
            _ => false,
        })
}

/// A line under the tolerant equality, for the diff algorithm.
#[derive(Debug, Clone, Copy)]
struct Line<'a>(&'a str);

impl PartialEq for Line<'_> {
    fn eq(&self, other: &Self) -> bool {
        lines_match(self.0, other.0)
    }
}

/// Whether two snapshot bodies match within the tolerance, line by line.
pub fn bodies_match(old: &str, new: &str) -> bool {
    let (a, b): (Vec<&str>, Vec<&str>) = (old.lines().collect(), new.lines().collect());
    a.len() == b.len() && a.iter().zip(&b).all(|(x, y)| lines_match(x, y))
}

/// The nearest line at or above `index` that starts a section (`step …`), for the hunk
/// header, so a hunk says which step it is in even when the step line is out of context.
fn section_of<'a>(lines: &[&'a str], index: usize) -> Option<&'a str> {
    lines[..index.min(lines.len())]
        .iter()
        .rev()
        .find(|l| l.starts_with("step "))
        .copied()
}

fn hunk_range(r: &Range<usize>) -> String {
    // Unified diffs count from 1; an empty range names the line before it.
    let start = if r.is_empty() { r.start } else { r.start + 1 };
    format!("{start},{}", r.len())
}

/// The unified diff of `old` and `new` (labelled `old_label` and `new_label`), with
/// [`CONTEXT_LINES`] of context and each hunk headed by the step it is in; `None` when
/// they match within the tolerance.
pub fn unified_diff(old: &str, new: &str, old_label: &str, new_label: &str) -> Option<String> {
    let old_lines: Vec<&str> = old.lines().collect();
    let new_lines: Vec<&str> = new.lines().collect();
    let a: Vec<Line<'_>> = old_lines.iter().map(|l| Line(l)).collect();
    let b: Vec<Line<'_>> = new_lines.iter().map(|l| Line(l)).collect();
    let mut hook = Replace::new(Capture::new());
    // The capture hook cannot fail.
    let Ok(()) = myers::diff(&mut hook, &a, 0..a.len(), &b, 0..b.len());
    let ops = hook.into_inner().into_ops();
    if ops.iter().all(|op| op.tag() == DiffTag::Equal) {
        return None;
    }
    let mut out = format!("--- {old_label}\n+++ {new_label}\n");
    for group in group_diff_ops(ops, CONTEXT_LINES) {
        let (Some(first), Some(last)) = (group.first(), group.last()) else {
            continue;
        };
        let old_range = first.old_range().start..last.old_range().end;
        let new_range = first.new_range().start..last.new_range().end;
        out.push_str(&format!(
            "@@ -{} +{} @@",
            hunk_range(&old_range),
            hunk_range(&new_range)
        ));
        // The step of the first changed line, which the context may not show.
        let changed_at = group
            .iter()
            .find(|op| op.tag() != DiffTag::Equal)
            .map_or(new_range.start, |op| op.new_range().start);
        if let Some(section) = section_of(&new_lines, changed_at + 1) {
            out.push(' ');
            out.push_str(section);
        }
        out.push('\n');
        for op in &group {
            let (tag, old_r, new_r) = op.as_tag_tuple();
            match tag {
                DiffTag::Equal => new_lines[new_r].iter().for_each(|l| {
                    out.push_str(&format!(" {l}\n"));
                }),
                DiffTag::Delete => old_lines[old_r].iter().for_each(|l| {
                    out.push_str(&format!("-{l}\n"));
                }),
                DiffTag::Insert => new_lines[new_r].iter().for_each(|l| {
                    out.push_str(&format!("+{l}\n"));
                }),
                DiffTag::Replace => {
                    old_lines[old_r].iter().for_each(|l| {
                        out.push_str(&format!("-{l}\n"));
                    });
                    new_lines[new_r].iter().for_each(|l| {
                        out.push_str(&format!("+{l}\n"));
                    });
                }
            }
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_last_digit_may_differ_by_one() {
        assert!(lines_match(
            "    tcp position: 500.0, -10.0, 150.0 mm",
            "    tcp position: 500.1, -9.9, 149.9 mm"
        ));
        assert!(lines_match("duration: 0.000 s", "duration: -0.001 s"));
        assert!(!lines_match(
            "    tcp position: 500.0, -10.0, 150.0 mm",
            "    tcp position: 500.2, -10.0, 150.0 mm"
        ));
        // The precision is part of the snapshot.
        assert!(!lines_match(
            "gripper opening: 75.0 mm",
            "gripper opening: 75.00 mm"
        ));
    }

    #[test]
    fn integers_and_words_must_match_exactly() {
        assert!(!lines_match("step 4 wait: ok", "step 5 wait: ok"));
        assert!(!lines_match("    waypoints: 2", "    waypoints: 3"));
        assert!(!lines_match("op 1 move_to", "op 1 move_linear"));
        assert!(!lines_match("pose2 at 1.0", "pose3 at 1.0"));
        // A number glued to a word is text: `v1.5` is not a number.
        assert!(!lines_match("v1.5", "v1.6"));
    }

    #[test]
    fn a_diff_names_the_step_of_each_hunk() {
        let old = "step 1 a: ok\n  op 1 x\n    v: 1.0\n    w: 2.0\n    u: 3.0\n    t: 4.0\nstep 2 b: ok\n  op 1 y\n    d: 0.500 s\n    e: 1\nplan: ok\n";
        let new = old.replace("d: 0.500 s", "d: 0.800 s");
        let diff = unified_diff(old, &new, "a.snap", "a.snap.new").unwrap();
        assert_eq!(
            diff,
            "--- a.snap\n+++ a.snap.new\n@@ -6,6 +6,6 @@ step 2 b: ok\n     t: 4.0\n step 2 b: ok\n   op 1 y\n-    d: 0.500 s\n+    d: 0.800 s\n     e: 1\n plan: ok\n"
        );
        // Within the tolerance there is no diff at all.
        let near = old.replace("v: 1.0", "v: 1.1");
        assert_eq!(unified_diff(old, &near, "a", "b"), None);
        assert!(bodies_match(old, &near));
    }

    #[test]
    fn a_new_snapshot_is_all_insertions() {
        let diff = unified_diff("", "step 1 a: ok\nplan: ok\n", "/dev/null", "a.snap.new").unwrap();
        assert_eq!(
            diff,
            "--- /dev/null\n+++ a.snap.new\n@@ -0,0 +1,2 @@ step 1 a: ok\n+step 1 a: ok\n+plan: ok\n"
        );
    }
}
