//! Markdown code fences: find every block, choose the one that holds the program.
//!
//! A fence is a line that starts (after indentation) with three or more backticks or tildes;
//! the first word after it is the tag. The block closes at a line made only of the same
//! character, at least as many; a line that ends with three or more backticks after some code
//! (`]```) closes it too, since models write that. A block still open at the end of the text
//! (a truncated answer) runs to the end.

use super::dsl;

/// One fenced block; `start..end` is its content, fences excluded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Block {
    /// Position of the opening fence.
    pub fence_at: usize,
    /// Start of the content (the line after the opening fence).
    pub start: usize,
    /// End of the content (the start of the closing fence).
    pub end: usize,
    /// Whether a closing fence was found.
    pub closed: bool,
    /// The tag says the block is a program: `json`, `json5`, `jsonc`, `repair` or `dsl`.
    pub tagged: bool,
    /// The tag says the program is Repair text: `repair` or `dsl`.
    pub dsl_tag: bool,
}

/// Tags that name a program block.
fn is_program_tag(tag: &str) -> bool {
    ["json", "json5", "jsonc", "repair", "dsl"]
        .iter()
        .any(|t| tag.eq_ignore_ascii_case(t))
}

/// Tags that name Repair text.
fn is_dsl_tag(tag: &str) -> bool {
    tag.eq_ignore_ascii_case("repair") || tag.eq_ignore_ascii_case("dsl")
}

/// An opening fence: (fence character, run length, tag).
fn opener(line: &str) -> Option<(u8, usize, &str)> {
    let t = line.trim_start();
    let ch = *t.as_bytes().first()?;
    if ch != b'`' && ch != b'~' {
        return None;
    }
    let n = t.bytes().take_while(|&b| b == ch).count();
    if n < 3 {
        return None;
    }
    let info = t.get(n..).unwrap_or("").trim();
    // CommonMark: a backtick fence's info string has no backtick (```x``` is inline code).
    if ch == b'`' && info.contains('`') {
        return None;
    }
    let tag = info.split_whitespace().next().unwrap_or("");
    Some((ch, n, tag))
}

/// Whether `line` closes a fence of `n` times `ch`.
fn is_closer(line: &str, ch: u8, n: usize) -> bool {
    let t = line.trim_start();
    if t.as_bytes().first() != Some(&ch) {
        return false;
    }
    let t = t.trim_end();
    t.len() >= n && t.bytes().all(|b| b == ch)
}

/// A backtick fence at the end of a line of code: the position where the fence starts.
fn trailing_fence(line: &str) -> Option<usize> {
    let t = line.trim_end();
    let k = t.bytes().rev().take_while(|&b| b == b'`').count();
    if k < 3 {
        return None;
    }
    let at = t.len() - k;
    let before = t.get(..at)?;
    if before.trim().is_empty() {
        None
    } else {
        Some(at)
    }
}

/// Finds every fenced block in `raw[start..end]`, in one pass over the lines.
pub(super) fn find_blocks(raw: &str, start: usize, end: usize) -> Vec<Block> {
    let mut blocks = Vec::new();
    let text = raw.get(start..end).unwrap_or("");
    if !text.contains("```") && !text.contains("~~~") {
        return blocks;
    }
    // (fence char, run length, fence position, content start, tag)
    let mut open: Option<(u8, usize, usize, usize, &str)> = None;
    let mut pos = start;
    while pos < end {
        let line_end = raw
            .get(pos..end)
            .and_then(|rest| rest.find('\n'))
            .map_or(end, |k| pos + k);
        let line = raw.get(pos..line_end).unwrap_or("");
        let next = (line_end + 1).min(end);
        match open {
            None => {
                if let Some((ch, n, tag)) = opener(line) {
                    open = Some((ch, n, pos, next, tag));
                }
            }
            Some((ch, n, fence_at, content, tag)) => {
                let close_at = if is_closer(line, ch, n) {
                    Some(pos)
                } else if ch == b'`' {
                    trailing_fence(line).map(|k| pos + k)
                } else {
                    None
                };
                if let Some(close_at) = close_at {
                    blocks.push(Block {
                        fence_at,
                        start: content,
                        end: close_at.max(content),
                        closed: true,
                        tagged: is_program_tag(tag),
                        dsl_tag: is_dsl_tag(tag),
                    });
                    open = None;
                }
            }
        }
        pos = line_end + 1;
    }
    if let Some((_, _, fence_at, content, tag)) = open {
        blocks.push(Block {
            fence_at,
            start: content,
            end: end.max(content),
            closed: false,
            tagged: is_program_tag(tag),
            dsl_tag: is_dsl_tag(tag),
        });
    }
    blocks
}

/// Whether a block's content looks like a program: it mentions `skill` or `steps` (JSON), or
/// one of its lines is a skill call (Repair).
fn looks_like_program(raw: &str, b: &Block) -> bool {
    let text = raw.get(b.start..b.end).unwrap_or("");
    text.contains("skill") || text.contains("steps") || dsl::has_program_line(text)
}

/// Chooses the block holding the program, by rank then position: a block tagged as a program
/// that looks like one, then one tagged as a program, then one that looks like a program,
/// then any; among equals the last wins (a model that shows a program and then its
/// correction puts the correction last). Blocks with only whitespace are never chosen.
pub(super) fn choose(raw: &str, blocks: &[Block]) -> Option<usize> {
    let non_empty = |b: &Block| !raw.get(b.start..b.end).unwrap_or("").trim().is_empty();
    let candidates = blocks.iter().filter(|b| non_empty(b)).count();
    let mut best: Option<(u8, usize)> = None;
    for (i, b) in blocks.iter().enumerate() {
        if !non_empty(b) {
            continue;
        }
        let looks = candidates > 1 && looks_like_program(raw, b);
        let rank = u8::from(b.tagged) * 2 + u8::from(looks);
        if best.is_none_or(|(r, _)| rank >= r) {
            best = Some((rank, i));
        }
    }
    best.map(|(_, i)| i)
}
