//! Bracket regions in prose, and the one-pass fixer that turns lenient JSON into strict JSON.
//!
//! Both walk the tokens of [`super::lex::Lexer`] with the same bracket rule, so the region
//! the scanner cuts out is exactly the value the fixer closes:
//! a closer pops the innermost matching opener (implicitly closing anything opened after it);
//! a closer that matches no open bracket is ignored.

use super::lex::{CommentStyle, Lexer, Quote, Tok, Token};
use super::{ExtractError, FixKind, Fixes, MAX_NESTING, OffsetMap, line_col, snippet};

/// A top-level bracket region: from a `{` or `[` to its matching closer (or the end).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Region {
    /// Position of the opening bracket.
    pub start: usize,
    /// Position just after the closing bracket, or the end of the text when unclosed.
    pub end: usize,
    /// How many `skill` / `steps` words (keys or strings) it contains.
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

/// Whether `raw[a..b]` holds only whitespace and commas (what separates a run of objects).
fn clean_gap(raw: &str, a: usize, b: usize) -> bool {
    raw.get(a..b)
        .is_some_and(|g| g.bytes().all(|c| c.is_ascii_whitespace() || c == b','))
}

/// The end of the run of step objects that follows `from` (only whitespace and commas
/// between them), if there is at least one.
pub(super) fn step_run_end(
    raw: &str,
    from: usize,
    end: usize,
) -> Result<Option<usize>, ExtractError> {
    let bytes = raw.as_bytes();
    let mut pos = from;
    let mut run_end = None;
    while pos < end {
        let skip = bytes
            .get(pos..end)
            .and_then(|b| {
                b.iter()
                    .position(|c| !(c.is_ascii_whitespace() || *c == b','))
            })
            .unwrap_or(0);
        pos += skip;
        if bytes.get(pos) != Some(&b'{') {
            break;
        }
        let r = scan_region(raw, pos, end)?;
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
fn is_word(word: &str, target: &str, fold: bool) -> bool {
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
fn opener_of(close: u8) -> u8 {
    if close == b'}' { b'{' } else { b'[' }
}

/// The opener's closer.
fn closer_of(open: u8) -> u8 {
    if open == b'{' { b'}' } else { b']' }
}

/// Tracks what a region looks like while its tokens go by: its markers, and whether it
/// opens like JSON. Shared by the scanner and the fixer so that both judge alike.
#[derive(Debug, Default, Clone, Copy)]
struct Shape {
    markers: usize,
    /// How many of the markers are `steps`.
    steps: usize,
    /// The opening bracket of the region.
    open: u8,
    /// The first significant token inside the region, once seen.
    first: Option<Tok>,
    jsonish: Option<bool>,
}

impl Shape {
    /// Observes token `t`; `depth` is the number of brackets open before it. Runs on every
    /// token, so the common case (a short word, the opening already judged) is kept cheap.
    #[inline]
    fn see(&mut self, raw: &str, t: &Token, depth: usize) {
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

    fn region(&self, start: usize, end: usize) -> Region {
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

/// Parser state of one open container.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum St {
    /// Just after the opening bracket.
    First,
    /// After a comma (held back in `pending_comma`).
    AfterComma,
    /// Object: after a key, expecting `:`.
    Colon,
    /// Object: after `:`, expecting a value. Array or object: a child container is open.
    Value,
    /// After a complete element, expecting `,` or the closer.
    Next,
}

#[derive(Debug, Clone, Copy)]
struct Frame {
    open: u8,
    st: St,
    /// Output length before the current element (its comma included), to drop it.
    elem_out: usize,
    /// Where the current element starts in the raw text.
    elem_raw: usize,
    /// Object: the last key was `steps`.
    key_is_steps: bool,
    /// Array: it is the root or the value of `steps`, so its elements are steps.
    holds_steps: bool,
}

/// What a value-like token becomes in the current container.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Slot {
    Key,
    Value,
}

/// The fixer's result: strict JSON text (not yet validated), its offset map, and the region
/// of the raw text it came from.
pub(super) struct Fixed {
    pub text: String,
    pub map: OffsetMap,
    pub region: Region,
}

struct Fixer<'a, 'f> {
    raw: &'a str,
    end: usize,
    out: String,
    map: OffsetMap,
    stack: Vec<Frame>,
    pending_comma: Option<usize>,
    /// Raw text emitted unchanged but not yet copied into `out` (see `emit_raw`).
    span: (usize, usize),
    /// Whitespace held back until the next token: raw ranges, and whether each is plain.
    pending_ws: Vec<(usize, usize, bool)>,
    shape: Shape,
    region_end: usize,
    /// The last significant token was a scalar that the end of the input may have cut.
    partial_last: bool,
    done: bool,
    /// The output is wrapped in an array of the fixer's own (a run of step objects).
    wrapped: bool,
    /// How many objects were completed inside that array.
    wrapped_count: usize,
    fixes: &'f mut Fixes,
}

/// Rewrites the bracket region `raw[start..end]` as strict JSON in one pass, recording every
/// repair in `fixes`; with `wrap`, the region is a run of step objects and is put in an
/// array. The result is validated by the caller.
pub(super) fn fix_json(
    raw: &str,
    start: usize,
    end: usize,
    wrap: bool,
    fixes: &mut Fixes,
) -> Result<Fixed, ExtractError> {
    let mut f = Fixer {
        raw,
        end,
        out: String::with_capacity(end.saturating_sub(start) + 16),
        map: OffsetMap::starting_at(start, raw.len()),
        stack: Vec::with_capacity(8),
        pending_comma: None,
        span: (start, start),
        pending_ws: Vec::new(),
        shape: Shape::default(),
        region_end: end,
        partial_last: false,
        done: false,
        wrapped: wrap,
        wrapped_count: 0,
        fixes,
    };
    if wrap {
        // The array the run of objects should have been in; it is closed in `finish`.
        f.emit_synth("[", start);
        f.stack.push(Frame {
            open: b'[',
            st: St::First,
            elem_out: f.out_len(),
            elem_raw: start,
            key_is_steps: false,
            holds_steps: true,
        });
    }
    for t in Lexer::new(raw, start, end) {
        f.shape.see(raw, &t, f.stack.len());
        f.token(t)?;
        if f.done {
            // The value that started at `start` is complete: what follows is not part of it.
            f.region_end = t.end;
            break;
        }
    }
    f.finish();
    f.materialize();
    if wrap {
        let count = f.wrapped_count;
        f.fixes.push(FixKind::UnbalancedBracket, start, || {
            format!("wrapped the {count} step objects in `[` … `]` (they were not in an array)")
        });
    }
    let region = f.shape.region(start, f.region_end);
    Ok(Fixed {
        text: f.out,
        map: f.map,
        region,
    })
}

impl Fixer<'_, '_> {
    /// Length of the output, the raw span not yet copied included.
    fn out_len(&self) -> usize {
        self.out.len() + (self.span.1 - self.span.0)
    }

    /// Copies the pending raw span into the output.
    fn materialize(&mut self) {
        let (a, b) = self.span;
        if a < b {
            let s = self.raw.get(a..b).unwrap_or("");
            self.out.push_str(s);
        }
        self.span = (b, b);
    }

    /// Emits `raw[a..b]` unchanged. Consecutive raw pieces are only recorded as one span and
    /// copied when something else must be written: an answer without fixes is copied once.
    #[inline]
    fn emit_raw(&mut self, a: usize, b: usize) {
        if self.span.0 < self.span.1 && self.span.1 == a {
            self.span.1 = b;
            return;
        }
        self.materialize();
        self.map.mark(self.out.len(), a);
        self.span = (a, b);
    }

    /// Emits text of the fixer's own, standing for the raw text at `raw_at`.
    fn emit_synth(&mut self, s: &str, raw_at: usize) {
        self.materialize();
        self.map.mark(self.out.len(), raw_at);
        self.out.push_str(s);
    }

    /// The output, for writing into directly (everything pending copied first).
    fn out_at(&mut self, raw_at: usize) -> &mut String {
        self.materialize();
        self.map.mark(self.out.len(), raw_at);
        &mut self.out
    }

    /// Emits the held-back comma and whitespace before a token at `at`; `insert_comma`
    /// inserts a missing comma right after the previous element, before the whitespace.
    fn flush(&mut self, at: usize, insert_comma: bool) {
        if let Some(c) = self.pending_comma.take() {
            self.emit_raw(c, c + 1);
        } else if insert_comma {
            self.emit_synth(",", at);
        }
        self.flush_ws();
    }

    fn flush_ws(&mut self) {
        if self.pending_ws.is_empty() {
            return;
        }
        // Taken out and put back, so that its allocation is reused for every token.
        let mut ws = std::mem::take(&mut self.pending_ws);
        for &(a, b, plain) in &ws {
            if plain {
                self.emit_raw(a, b);
            } else {
                let s = self.raw.get(a..b).unwrap_or("");
                self.out_at(a)
                    .extend(s.chars().map(|c| if c.is_ascii() { c } else { ' ' }));
            }
        }
        ws.clear();
        self.pending_ws = ws;
    }

    fn token(&mut self, t: Token) -> Result<(), ExtractError> {
        if t.ws < t.start {
            self.pending_ws.push((t.ws, t.start, true));
        }
        match t.tok {
            Tok::Space { plain } => {
                self.pending_ws.push((t.start, t.end, plain));
                if !plain {
                    self.fixes.push(FixKind::Whitespace, t.start, || {
                        "replaced a non-ASCII space with a plain space".to_string()
                    });
                }
                return Ok(());
            }
            Tok::Comment(style) => {
                self.fixes.push(FixKind::Comment, t.start, || {
                    let what = match style {
                        CommentStyle::Line => "`//`",
                        CommentStyle::Block => "`/* */`",
                        CommentStyle::Hash => "`#`",
                    };
                    format!("removed a {what} comment (JSON has no comments)")
                });
                return Ok(());
            }
            _ => {}
        }
        self.partial_last = false;
        match t.tok {
            Tok::Open(b) => self.on_open(t, b)?,
            Tok::Close(b) => self.on_close(t, b),
            Tok::Colon => self.on_colon(t),
            Tok::Comma => self.on_comma(t),
            Tok::Str { quote, close } => {
                let (a, b) = t.body();
                self.on_string(t, quote, a, b, close > 0);
            }
            Tok::Bare => self.on_bare(t),
            Tok::Space { .. } | Tok::Comment(_) => {}
        }
        Ok(())
    }

    /// Decides where a value-like token goes and emits what must precede it.
    fn place(&mut self, t: Token, is_container: bool) -> Slot {
        let Some(top) = self.stack.last().copied() else {
            return Slot::Value;
        };
        let obj = top.open == b'{';
        match top.st {
            St::First | St::AfterComma | St::Next => {
                let insert = top.st == St::Next;
                if insert {
                    let token = self.raw.get(t.start..t.end).unwrap_or("");
                    self.fixes.push(FixKind::MissingComma, t.start, || {
                        format!("inserted a missing comma before {}", snippet(token, 24))
                    });
                }
                let elem_out = self.out_len();
                if let Some(f) = self.stack.last_mut() {
                    f.elem_out = elem_out;
                    f.elem_raw = t.start;
                }
                self.flush(t.start, insert);
                if obj && !is_container {
                    Slot::Key
                } else {
                    // A container where a key belongs is emitted as is: serde_json then
                    // reports "key must be a string" at the right place.
                    Slot::Value
                }
            }
            St::Colon => {
                // `{"skill" "x"}`: the colon is missing.
                self.flush(t.start, false);
                self.fixes.push(FixKind::MissingColon, t.start, || {
                    "inserted a missing `:` between a key and its value".to_string()
                });
                self.emit_synth(":", t.start);
                if let Some(f) = self.stack.last_mut() {
                    f.st = St::Value;
                }
                Slot::Value
            }
            St::Value => {
                self.flush(t.start, false);
                Slot::Value
            }
        }
    }

    /// Marks the top container's current element complete.
    fn value_done(&mut self) {
        if let Some(f) = self.stack.last_mut() {
            f.st = St::Next;
        } else {
            self.done = true;
        }
    }

    fn on_open(&mut self, t: Token, b: u8) -> Result<(), ExtractError> {
        let holds_steps = match self.stack.last() {
            None => true,
            Some(p) => b == b'[' && p.open == b'{' && p.key_is_steps,
        };
        if !self.stack.is_empty() {
            self.place(t, true);
            if let Some(p) = self.stack.last_mut() {
                p.st = St::Value;
            }
        }
        self.emit_raw(t.start, t.end);
        self.stack.push(Frame {
            open: b,
            st: St::First,
            elem_out: self.out_len(),
            elem_raw: t.end,
            key_is_steps: false,
            holds_steps,
        });
        if self.stack.len() > MAX_NESTING {
            return Err(ExtractError::TooDeep {
                depth: self.stack.len(),
                max: MAX_NESTING,
            });
        }
        Ok(())
    }

    /// Closes the top container with `closer` (raw when `raw_at` is the closer's own
    /// position and `synth` is false).
    fn close_top(&mut self, raw_at: usize, synth: bool) {
        let Some(top) = self.stack.last().copied() else {
            return;
        };
        let closer = closer_of(top.open);
        if top.st == St::AfterComma && self.pending_comma.is_some() {
            let c = self.pending_comma.take().unwrap_or(raw_at);
            self.fixes.push(FixKind::TrailingComma, c, || {
                format!("removed a trailing comma before `{}`", closer as char)
            });
        }
        self.flush_ws();
        if synth {
            let s = if closer == b'}' { "}" } else { "]" };
            self.emit_synth(s, raw_at);
        } else {
            self.emit_raw(raw_at, raw_at + 1);
        }
        self.stack.pop();
        if self.wrapped && self.stack.len() == 1 {
            self.wrapped_count += 1;
        }
        self.value_done();
    }

    fn on_close(&mut self, t: Token, b: u8) {
        let want = opener_of(b);
        let Some(k) = self.stack.iter().rposition(|f| f.open == want) else {
            self.fixes.push(FixKind::UnbalancedBracket, t.start, || {
                format!("removed an unmatched `{}`", b as char)
            });
            return;
        };
        while self.stack.len() > k + 1 {
            let missing = self.stack.last().map_or(b'}', |f| closer_of(f.open));
            self.fixes.push(FixKind::UnbalancedBracket, t.start, || {
                format!(
                    "inserted a missing `{}` before `{}`",
                    missing as char, b as char
                )
            });
            self.close_top(t.start, true);
        }
        self.close_top(t.start, false);
    }

    fn on_colon(&mut self, t: Token) {
        let colon_expected = self.stack.last().is_some_and(|f| f.st == St::Colon);
        self.flush(t.start, false);
        // An unexpected colon is kept, so that serde_json names the real problem.
        self.emit_raw(t.start, t.end);
        if colon_expected && let Some(f) = self.stack.last_mut() {
            f.st = St::Value;
        }
    }

    fn on_comma(&mut self, t: Token) {
        let Some(top) = self.stack.last().copied() else {
            return;
        };
        match top.st {
            St::Next => {
                self.pending_comma = Some(t.start);
                if let Some(f) = self.stack.last_mut() {
                    f.st = St::AfterComma;
                }
            }
            St::First => {
                let open = top.open as char;
                self.fixes.push(FixKind::ExtraComma, t.start, || {
                    format!("removed a comma right after `{open}`")
                });
            }
            St::AfterComma => {
                self.fixes.push(FixKind::ExtraComma, t.start, || {
                    "removed a doubled comma".to_string()
                });
            }
            St::Colon | St::Value => {
                // `"a": ,`: a value is missing; inventing one is not a repair.
                self.flush(t.start, false);
                self.emit_raw(t.start, t.end);
            }
        }
    }

    fn on_string(
        &mut self,
        t: Token,
        quote: Quote,
        body_start: usize,
        body_end: usize,
        closed: bool,
    ) {
        let slot = self.place(t, false);
        let raw = self.raw;
        let body = raw.get(body_start..body_end).unwrap_or("");
        let cut_at_eof = !closed && t.end >= self.end;
        match quote {
            Quote::Double => {
                if closed && simple_body(body) {
                    self.emit_raw(t.start, t.end);
                } else {
                    self.emit_synth("\"", t.start);
                    self.materialize();
                    self.map.mark(self.out.len(), body_start);
                    write_body(&mut self.out, body, body_start, true, self.fixes);
                    self.emit_synth("\"", body_end);
                }
            }
            Quote::Single | Quote::SmartSingle | Quote::SmartDouble => {
                let (kind, what) = match quote {
                    Quote::Single => (FixKind::SingleQuotes, "single quotes"),
                    Quote::SmartSingle => (FixKind::SmartQuotes, "typographic single quotes"),
                    _ => (FixKind::SmartQuotes, "typographic quotes"),
                };
                if !cut_at_eof {
                    let token = raw.get(t.start..t.end).unwrap_or("");
                    self.fixes.push(kind, t.start, || {
                        let tail = if closed {
                            ""
                        } else {
                            "; its closing quote was missing at the end of the line"
                        };
                        format!(
                            "replaced the {what} around {} with double quotes{tail}",
                            snippet(token, 24)
                        )
                    });
                }
                self.emit_synth("\"", t.start);
                self.materialize();
                self.map.mark(self.out.len(), body_start);
                write_body(&mut self.out, body, body_start, false, self.fixes);
                self.emit_synth("\"", body_end);
            }
        }
        match slot {
            Slot::Key => {
                let steps = is_word(body, "steps", false);
                if let Some(f) = self.stack.last_mut() {
                    f.st = St::Colon;
                    f.key_is_steps = steps;
                }
            }
            Slot::Value => self.value_done(),
        }
        if !closed {
            self.partial_last = true;
        }
    }

    fn on_bare(&mut self, t: Token) {
        let slot = self.place(t, false);
        let raw = self.raw;
        let word = raw.get(t.start..t.end).unwrap_or("");
        match slot {
            Slot::Key => {
                self.fixes.push(FixKind::UnquotedKey, t.start, || {
                    format!("added quotes around the key `{}`", snippet(word, 24))
                });
                self.emit_quoted(word, t.start);
                let steps = word == "steps";
                if let Some(f) = self.stack.last_mut() {
                    f.st = St::Colon;
                    f.key_is_steps = steps;
                }
                self.partial_last = true;
            }
            Slot::Value => {
                let python = match word {
                    "True" => Some("true"),
                    "False" => Some("false"),
                    "None" => Some("null"),
                    _ => None,
                };
                if matches!(word, "true" | "false" | "null") {
                    self.emit_raw(t.start, t.end);
                } else if let Some(js) = python {
                    self.fixes.push(FixKind::PythonLiteral, t.start, || {
                        format!("replaced Python `{word}` with JSON `{js}`")
                    });
                    self.emit_synth(js, t.start);
                } else if is_json_number(word) {
                    self.emit_raw(t.start, t.end);
                    self.partial_last = true;
                } else {
                    self.fixes.push(FixKind::UnquotedString, t.start, || {
                        format!("added quotes around the bare value `{}`", snippet(word, 24))
                    });
                    self.emit_quoted(word, t.start);
                    self.partial_last = true;
                }
                self.value_done();
            }
        }
    }

    fn emit_quoted(&mut self, word: &str, at: usize) {
        self.emit_synth("\"", at);
        let out = self.out_at(at);
        // A bare word has no escapes: a backslash in it is a literal backslash.
        for c in word.chars() {
            push_escaped(out, c);
        }
        self.emit_synth("\"", at + word.len());
    }

    /// Closes what the end of the input left open, dropping a cut element rather than
    /// inventing values for it (see the module documentation of `lenient`).
    fn finish(&mut self) {
        if self.done || self.stack.is_empty() {
            return;
        }
        if self.wrapped
            && self.stack.len() == 1
            && !self.partial_last
            && self.stack.first().is_some_and(|f| f.st != St::Value)
        {
            // The wrapping array is all that is open: nothing was cut, close it quietly.
            self.pending_comma = None;
            self.pending_ws.clear();
            self.stack.clear();
            self.emit_synth("]", self.end);
            self.done = true;
            return;
        }
        let n = self.stack.len();
        // The outermost array whose last element is unfinished: a step cut anywhere inside
        // is dropped whole, so no half step is ever executed.
        let drop_at = (0..n).find(|&i| {
            self.stack
                .get(i)
                .is_some_and(|f| f.open == b'[' && (i + 1 < n || self.partial_last))
        });
        let mut dropped: Option<(usize, &'static str)> = None;
        if let Some(i) = drop_at {
            if let Some(f) = self.stack.get(i).copied() {
                self.cut_output(f.elem_out);
                self.stack.truncate(i + 1);
                dropped = Some((f.elem_raw, if f.holds_steps { "step" } else { "element" }));
            }
        } else if let Some(f) = self.stack.last().copied()
            && f.open == b'{'
            && (self.partial_last || matches!(f.st, St::Colon | St::Value))
        {
            self.cut_output(f.elem_out);
            dropped = Some((f.elem_raw, "key and value"));
        }
        self.pending_comma = None;
        self.pending_ws.clear();
        let mut closers = String::new();
        while let Some(f) = self.stack.pop() {
            closers.push(closer_of(f.open) as char);
        }
        self.emit_synth(&closers, self.end);
        self.done = true;
        let at = dropped.map_or(self.end, |d| d.0);
        // Repairs inside the dropped element are moot: the user never sees that text.
        self.fixes.forget_from(at);
        let raw = self.raw;
        self.fixes.push(FixKind::Truncated, at, || {
            let mut msg = String::from("the answer looks cut off at the end: ");
            if let Some((pos, what)) = dropped {
                let (line, _) = line_col(raw, pos);
                msg.push_str(&format!(
                    "dropped the unfinished last {what} (from line {line}) and "
                ));
            }
            msg.push_str(&format!("closed `{closers}`"));
            msg
        });
    }

    fn cut_output(&mut self, at: usize) {
        self.materialize();
        // `at` is a length the output had earlier, so it is a character boundary.
        if self.out.is_char_boundary(at) {
            self.out.truncate(at);
        }
        self.map.cut(at);
    }
}

/// Whether a double-quoted string body can be copied verbatim: no raw control characters
/// and only valid escapes.
fn simple_body(body: &str) -> bool {
    let b = body.as_bytes();
    let mut i = 0;
    while let Some(&c) = b.get(i) {
        if c < 0x20 {
            return false;
        }
        if c == b'\\' {
            match b.get(i + 1) {
                Some(b'"' | b'\\' | b'/' | b'b' | b'f' | b'n' | b'r' | b't') => i += 2,
                Some(b'u') if hex4(b.get(i + 2..i + 6)) => i += 6,
                _ => return false,
            }
        } else {
            i += 1;
        }
    }
    true
}

fn hex4(b: Option<&[u8]>) -> bool {
    b.is_some_and(|h| h.len() == 4 && h.iter().all(u8::is_ascii_hexdigit))
}

/// Writes a character into a JSON string body, escaping what JSON requires.
fn push_escaped(out: &mut String, c: char) {
    match c {
        '"' => out.push_str("\\\""),
        '\\' => out.push_str("\\\\"),
        '\n' => out.push_str("\\n"),
        '\r' => out.push_str("\\r"),
        '\t' => out.push_str("\\t"),
        c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
        c => out.push(c),
    }
}

/// Writes a string body as a strict JSON string body: keeps valid escapes, turns `\'` into
/// `'`, doubles the backslash of an invalid escape, escapes raw control characters and (for
/// bodies that were not delimited by `"`) inner double quotes.
fn write_body(
    out: &mut String,
    body: &str,
    body_start: usize,
    was_double: bool,
    fixes: &mut Fixes,
) {
    let bytes = body.as_bytes();
    let mut chars = body.char_indices().peekable();
    while let Some((i, c)) = chars.next() {
        match c {
            '\\' => match chars.peek().map(|&(_, n)| n) {
                Some(n @ ('"' | '\\' | '/' | 'b' | 'f' | 'n' | 'r' | 't')) => {
                    out.push('\\');
                    out.push(n);
                    chars.next();
                }
                Some('u') if hex4(bytes.get(i + 2..i + 6)) => {
                    out.push('\\');
                }
                Some('\'') => {
                    out.push('\'');
                    chars.next();
                    if was_double {
                        fixes.push(FixKind::InvalidEscape, body_start + i, || {
                            "replaced `\\'` (not a JSON escape) with `'`".to_string()
                        });
                    }
                }
                next => {
                    out.push_str("\\\\");
                    fixes.push(FixKind::InvalidEscape, body_start + i, || match next {
                        Some(n) => {
                            format!("kept `\\{n}` as a literal backslash (not a JSON escape)")
                        }
                        None => "kept a trailing backslash as a literal backslash".to_string(),
                    });
                }
            },
            '"' => out.push_str("\\\""),
            c if (c as u32) < 0x20 => {
                push_escaped(out, c);
                fixes.push(FixKind::ControlCharacter, body_start + i, || {
                    let what = match c {
                        '\n' => "a raw line break".to_string(),
                        '\t' => "a raw tab".to_string(),
                        '\r' => "a raw carriage return".to_string(),
                        c => format!("the control character U+{:04X}", c as u32),
                    };
                    format!("escaped {what} inside a string")
                });
            }
            c => out.push(c),
        }
    }
}

/// JSON's number grammar: `-?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)?`.
pub(super) fn is_json_number(s: &str) -> bool {
    let b = s.as_bytes();
    let mut i = 0;
    if b.first() == Some(&b'-') {
        i += 1;
    }
    let digits = |i: &mut usize| {
        let s0 = *i;
        while b.get(*i).is_some_and(u8::is_ascii_digit) {
            *i += 1;
        }
        *i - s0
    };
    match b.get(i) {
        Some(b'0') => i += 1,
        Some(b'1'..=b'9') => {
            digits(&mut i);
        }
        _ => return false,
    }
    if b.get(i) == Some(&b'.') {
        i += 1;
        if digits(&mut i) == 0 {
            return false;
        }
    }
    if matches!(b.get(i), Some(b'e' | b'E')) {
        i += 1;
        if matches!(b.get(i), Some(b'+' | b'-')) {
            i += 1;
        }
        if digits(&mut i) == 0 {
            return false;
        }
    }
    i == b.len()
}
