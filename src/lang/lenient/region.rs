//! Bracket regions in prose: where each `{…}`/`[…]` starts and ends, and what it looks like.
//!
//! The scanner walks the tokens of [`super::lex::Lexer`] with the same bracket rule as the
//! repair pass ([`super::repair`]), so the region it cuts out is exactly the value the
//! repair closes: a closer pops the innermost matching opener (implicitly closing anything
//! opened after it); a closer that matches no open bracket is ignored.

use super::lex::{Lexer, Tok, Token};
use super::{ExtractError, MAX_NESTING};

/// A top-level bracket region: from a `{` or `[` to its matching closer (or the end).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Region {
    /// Position of the opening bracket.
    pub start: usize,
    /// Position just after the closing bracket, or the end of the text when unclosed.
    pub end: usize,
    /// How many `skill` / `steps` words (keys or strings) it contains; counting stops once
    /// the region is sure to be taken for a program, so only `> 0` is meaningful.
    pub markers: usize,
    /// Whether it opens like JSON: `{"…`, `{key:`, `[{`, `["…`, `[]`, `{}`.
    pub jsonish: bool,
    /// Its opening bracket.
    pub open: u8,
    /// Whether one of its markers is `steps` (a whole program, not one step).
    pub has_steps: bool,
    /// Start of the run of step objects this one ends (see [`Region::is_step_object`]):
    /// its own start when it stands alone.
    pub run_start: usize,
    /// How many step objects that run holds.
    pub run_len: usize,
}

impl Region {
    /// A lone step object, `{"step": …, "skill": …}`: models that write one per line
    /// (JSON Lines style) leave out the array, and such a run is wrapped in one.
    pub(super) fn is_step_object(&self) -> bool {
        self.open == b'{' && self.jsonish && self.markers > 0 && !self.has_steps
    }
}

/// Whether a line between two step objects is only a separator: empty, commas, or a list
/// marker (`-`, `*`, `+`, `•`, `1.`, `2)`), as in a bulleted or numbered list of steps.
pub(super) fn separator_line(line: &str) -> bool {
    let t = line.trim().trim_matches(',').trim();
    let digits = t.bytes().take_while(u8::is_ascii_digit).count();
    t.is_empty()
        || matches!(t, "-" | "*" | "+" | "•")
        || (digits > 0 && digits + 1 == t.len() && (t.ends_with('.') || t.ends_with(')')))
}

/// Whether `raw[a..b]` only separates two objects of a run (see [`separator_line`]).
fn clean_gap(raw: &str, a: usize, b: usize) -> bool {
    raw.get(a..b)
        .is_some_and(|g| g.split('\n').all(separator_line))
}

/// The end of the run of step objects that follows `from` (only separators between them),
/// if there is at least one.
pub(super) fn step_run_end(
    raw: &str,
    from: usize,
    end: usize,
) -> Result<Option<usize>, ExtractError> {
    let bytes = raw.as_bytes();
    let mut pos = from;
    let mut run_end = None;
    while pos < end {
        let Some(next) = bytes
            .get(pos..end)
            .and_then(|b| b.iter().position(|&c| c == b'{'))
            .map(|k| pos + k)
        else {
            break;
        };
        if !clean_gap(raw, pos, next) {
            break;
        }
        let r = scan_region(raw, next, end)?;
        if !r.is_step_object() {
            break;
        }
        run_end = Some(r.end);
        pos = r.end;
    }
    Ok(run_end)
}

/// Whether `word`, trimmed, is `target` (ASCII case ignored when `fold`). Runs on every
/// string and bare word, so it trims only words that start or end with a space.
pub(super) fn is_word(word: &str, target: &str, fold: bool) -> bool {
    let padded = |b: Option<&u8>| b.is_some_and(|b| b.is_ascii_whitespace() || *b >= 0x80);
    let bytes = word.as_bytes();
    let w = if word.len() > target.len() && (padded(bytes.first()) || padded(bytes.last())) {
        word.trim()
    } else {
        word
    };
    if fold {
        w.eq_ignore_ascii_case(target)
    } else {
        w == target
    }
}

/// Whether a key or string is one of the words that mark a Repair program.
fn is_marker(word: &str) -> bool {
    is_word(word, "skill", true) || is_word(word, "steps", true)
}

/// The closer's opener.
pub(super) fn opener_of(close: u8) -> u8 {
    if close == b'}' { b'{' } else { b'[' }
}

/// The opener's closer.
pub(super) fn closer_of(open: u8) -> u8 {
    if open == b'{' { b'}' } else { b']' }
}

/// Tracks what a region looks like while its tokens go by: its markers, and whether it
/// opens like JSON. Shared by the scanner and the fixer so that both judge alike.
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct Shape {
    markers: usize,
    /// How many of the markers are `steps`.
    steps: usize,
    /// The opening bracket of the region.
    open: u8,
    /// The first significant token inside the region, once seen.
    first: Option<Tok>,
    jsonish: Option<bool>,
    /// Nothing more can change what the region is taken for (a program with `steps`, or
    /// an array with a marker): the rest of its tokens need not be looked at.
    settled: bool,
}

impl Shape {
    /// Observes token `t`; `depth` is the number of brackets open before it. Runs on every
    /// token, so the common case (a short word, the opening already judged) is kept cheap.
    #[inline]
    pub(super) fn see(&mut self, raw: &str, t: &Token, depth: usize) {
        if self.settled {
            return;
        }
        if matches!(t.tok, Tok::Str { .. } | Tok::Bare) {
            let (a, b) = t.body();
            if b - a >= 5
                && let Some(w) = raw.get(a..b)
                && is_marker(w)
            {
                self.markers += 1;
                if is_word(w, "steps", true) {
                    self.steps += 1;
                }
            }
        }
        if self.jsonish.is_none() {
            self.judge_opening(t, depth);
        }
        self.settled =
            self.jsonish.is_some() && self.markers > 0 && (self.steps > 0 || self.open == b'[');
    }

    /// Decides `jsonish` from the first tokens inside the region.
    fn judge_opening(&mut self, t: &Token, depth: usize) {
        if depth == 0 {
            if let Tok::Open(b) = t.tok {
                self.open = b;
            }
            return;
        }
        if matches!(t.tok, Tok::Space { .. } | Tok::Comment(_)) {
            return;
        }
        match self.first {
            None => {
                self.jsonish = match t.tok {
                    Tok::Str { .. } | Tok::Open(_) | Tok::Close(_) => Some(true),
                    // `{key: …`: decided by the next token.
                    Tok::Bare if self.open == b'{' => None,
                    _ => Some(false),
                };
                self.first = Some(t.tok);
            }
            Some(_) => self.jsonish = Some(t.tok == Tok::Colon),
        }
    }

    pub(super) fn region(&self, start: usize, end: usize) -> Region {
        Region {
            start,
            end,
            markers: self.markers,
            jsonish: self.jsonish.unwrap_or(false),
            open: self.open,
            has_steps: self.steps > 0,
            run_start: start,
            run_len: 1,
        }
    }
}

/// Scans the region opened by the bracket at `start` (which must be `{` or `[`).
///
/// Errors with [`ExtractError::TooDeep`] as soon as the nesting passes [`MAX_NESTING`]: the
/// scan stops there, so adversarial input cannot make it slow.
pub(super) fn scan_region(raw: &str, start: usize, end: usize) -> Result<Region, ExtractError> {
    let mut stack: Vec<u8> = Vec::with_capacity(8);
    let mut shape = Shape::default();
    for t in Lexer::new(raw, start, end) {
        shape.see(raw, &t, stack.len());
        match t.tok {
            Tok::Open(b) => {
                stack.push(b);
                if stack.len() > MAX_NESTING {
                    return Err(ExtractError::TooDeep {
                        depth: stack.len(),
                        max: MAX_NESTING,
                    });
                }
            }
            Tok::Close(b) => {
                let want = opener_of(b);
                if let Some(k) = stack.iter().rposition(|&o| o == want) {
                    stack.truncate(k);
                    if stack.is_empty() {
                        return Ok(shape.region(start, t.end));
                    }
                }
            }
            _ => {}
        }
    }
    Ok(shape.region(start, end))
}

/// What a scan of prose found: the regions the choice rule may pick, without storing them all.
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct Regions {
    /// The first region of all (used when the text itself starts with a bracket).
    pub first: Option<Region>,
    /// The last region that opens like JSON and contains a marker.
    pub last_program: Option<Region>,
    /// The first region that contains a marker but does not open like JSON (a prose bracket
    /// such as `[see below` that swallowed the program).
    pub first_swallowing: Option<Region>,
    /// The last region that opens like JSON, marker or not.
    pub last_jsonish: Option<Region>,
}

/// Scans `raw[start..end]` for top-level bracket regions, in one linear pass: after a region
/// ends, the search resumes behind it, never inside it.
pub(super) fn scan_regions(raw: &str, start: usize, end: usize) -> Result<Regions, ExtractError> {
    let mut found = Regions::default();
    let bytes = raw.as_bytes();
    let mut i = start;
    let mut prev: Option<Region> = None;
    while i < end {
        let Some(rel) = bytes
            .get(i..end)
            .and_then(|b| b.iter().position(|&c| c == b'{' || c == b'['))
        else {
            break;
        };
        let at = i + rel;
        let mut r = scan_region(raw, at, end)?;
        if let Some(p) = prev
            && r.is_step_object()
            && p.is_step_object()
            && clean_gap(raw, p.end, r.start)
        {
            r.run_start = p.run_start;
            r.run_len = p.run_len + 1;
        }
        prev = Some(r);
        found.first.get_or_insert(r);
        if r.jsonish {
            found.last_jsonish = Some(r);
            if r.markers > 0 {
                found.last_program = Some(r);
            }
        } else if r.markers > 0 && found.first_swallowing.is_none() {
            found.first_swallowing = Some(r);
        }
        i = r.end.max(at + 1);
    }
    Ok(found)
}
