//! The one-pass repair that turns lenient JSON into strict JSON.
//!
//! A small state machine over the tokens of [`super::lex::Lexer`] (one frame per open
//! bracket) writes the output as it goes. Commas and whitespace are held back until the next
//! token shows whether the comma was trailing (dropped) or a comma was missing (inserted
//! before the whitespace). Text that needs no change is copied in long slices. Anything the
//! machine cannot repair without inventing a value is written as it is, so that serde_json,
//! which validates the result, names the real problem at the right place.

use super::lex::{CommentStyle, Lexer, Quote, Tok, Token};
use super::region::{Region, Shape, closer_of, is_word, opener_of};
use super::{ExtractError, FixKind, Fixes, LOST_CHARS, MAX_NESTING, OffsetMap, line_col, snippet};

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

/// One open container.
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

/// The repair pass's state.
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
    #[inline(always)]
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
    #[inline(always)]
    fn emit_raw(&mut self, a: usize, b: usize) {
        if self.span.0 < self.span.1 && self.span.1 == a {
            self.span.1 = b;
        } else {
            self.start_span(a, b);
        }
    }

    fn start_span(&mut self, a: usize, b: usize) {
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
        let mut i = 0;
        while let Some(&(a, b, plain)) = self.pending_ws.get(i) {
            if plain {
                self.emit_raw(a, b);
            } else {
                let s = self.raw.get(a..b).unwrap_or("");
                self.out_at(a)
                    .extend(s.chars().map(|c| if c.is_ascii() { c } else { ' ' }));
            }
            i += 1;
        }
        self.pending_ws.clear();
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
            // List markers (`-`, `1.`) between the objects of a wrapped run.
            Tok::Bare if self.wrapped && self.stack.len() == 1 => {}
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
        if self.stack.is_empty() {
            // Whitespace before the root (after a leading comment) is not part of the text.
            self.pending_ws.clear();
        } else {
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
                } else if let Some(number) = normalize_number(word) {
                    self.fixes.push(FixKind::NumberFormat, t.start, || {
                        format!("rewrote the number `{word}` as `{number}`")
                    });
                    self.emit_synth(&number, t.start);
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
        let end = self.end;
        // What was dropped, as the model wrote it, for the re-prompt to quote.
        let lost = move || {
            dropped
                .and_then(|(pos, _)| raw.get(pos..end))
                .map_or(String::new(), |t| snippet(t.trim(), LOST_CHARS))
        };
        self.fixes.push_lossy(FixKind::Truncated, at, lost, || {
            let mut msg = String::from("the answer was cut off: ");
            match dropped {
                Some((pos, what)) => {
                    let (line, _) = line_col(raw, pos);
                    let text = raw.get(pos..end).unwrap_or("").trim();
                    msg.push_str(&format!(
                        "dropped the unfinished last {what} (from line {line}), `{}`, and \
                         closed `{closers}`",
                        snippet(text, LOST_CHARS)
                    ));
                }
                None => msg.push_str(&format!(
                    "closed `{closers}`; whatever was to follow is missing"
                )),
            }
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

/// A number JSON does not accept but a model may write (`.5`, `5.`, `+5`, `007`), in JSON's
/// spelling; `None` for anything else (hexadecimal, `NaN`… stay bare values).
fn normalize_number(word: &str) -> Option<String> {
    let (neg, rest) = match word.as_bytes().first() {
        Some(b'-') => (true, word.get(1..)?),
        Some(b'+') => (false, word.get(1..)?),
        _ => (false, word),
    };
    let (mantissa, exponent) = match rest.find(['e', 'E']) {
        Some(k) => (rest.get(..k)?, Some(rest.get(k + 1..)?)),
        None => (rest, None),
    };
    let (int, frac) = match mantissa.split_once('.') {
        Some((i, f)) => (i, f),
        None => (mantissa, ""),
    };
    let all_digits = |s: &str| s.bytes().all(|b| b.is_ascii_digit());
    if (int.is_empty() && frac.is_empty()) || !all_digits(int) || !all_digits(frac) {
        return None;
    }
    let mut out = String::with_capacity(word.len() + 1);
    if neg {
        out.push('-');
    }
    let int = int.trim_start_matches('0');
    out.push_str(if int.is_empty() { "0" } else { int });
    if !frac.is_empty() {
        out.push('.');
        out.push_str(frac);
    }
    if let Some(e) = exponent {
        let digits = e.strip_prefix(['+', '-']).unwrap_or(e);
        if digits.is_empty() || !all_digits(digits) {
            return None;
        }
        out.push('e');
        out.push_str(e);
    }
    (is_json_number(&out) && out != word).then_some(out)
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
