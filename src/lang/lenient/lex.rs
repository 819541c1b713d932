//! The lenient JSON lexer shared by the region scanner and the fixer.
//!
//! Both passes must agree on where strings, comments and brackets are, or the scanner would
//! cut a region at a bracket the fixer considers part of a string. So there is exactly one
//! lexer, and it is forgiving: it never fails, every byte of the input belongs to one token,
//! and every position it reports lies on a UTF-8 character boundary.
//!
//! Decisions that matter for prose (where apostrophes abound):
//! - `"` and the typographic double quotes `“ ” „` always start a string where a token starts.
//! - `'` and the typographic single quotes `‘ ’` start a string only where a token starts;
//!   inside a bare word (`don't`) they are apostrophes. A single-quoted string also ends at
//!   the end of its line when its closing quote is missing, so one stray apostrophe cannot
//!   swallow the rest of the answer.
//! - `//`, `/* */` and `#` start comments outside strings.
//!
//! Tokens are small plain values (a few bytes of kind, three offsets), built once where they
//! are returned: copying a token assembled piecemeal stalled the CPU on every token.

/// Which quote character opened a string token.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Quote {
    /// ASCII `"`: JSON's own.
    Double,
    /// ASCII `'`: Python dict style.
    Single,
    /// `“`, `”` or `„`: a word processor or chat renderer replaced the quotes.
    SmartDouble,
    /// `‘` or `’`.
    SmartSingle,
}

impl Quote {
    /// Byte length of the opening quote (the typographic ones are U+201x: three bytes).
    fn open_len(self) -> usize {
        match self {
            Quote::Double | Quote::Single => 1,
            Quote::SmartDouble | Quote::SmartSingle => 3,
        }
    }
}

/// Which comment syntax a comment token used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum CommentStyle {
    /// `// …` to the end of the line.
    Line,
    /// `/* … */`.
    Block,
    /// `# …` to the end of the line.
    Hash,
}

/// What a token is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Tok {
    /// `{` or `[` (the byte is kept).
    Open(u8),
    /// `}` or `]`.
    Close(u8),
    /// `:`.
    Colon,
    /// `,`.
    Comma,
    /// A quoted string. `close` is the byte length of its closing quote, 0 when the closing
    /// quote is missing (end of input, or end of line for single quotes).
    Str { quote: Quote, close: u8 },
    /// Anything else up to a structural character: a number, `true`, an unquoted key or
    /// value. Trailing whitespace is not part of it.
    Bare,
    /// A comment.
    Comment(CommentStyle),
    /// Whitespace; `plain` is false when it holds a non-ASCII space (no-break space…).
    Space { plain: bool },
}

/// A token with its byte range `start..end` in the text being lexed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Token {
    pub tok: Tok,
    pub start: usize,
    pub end: usize,
    /// Start of the ASCII whitespace before the token (`ws..start`), folded into it because
    /// whitespace is the commonest token of all; equal to `start` when there is none.
    pub ws: usize,
}

impl Token {
    /// For a string: the range between its quotes.
    pub(super) fn body(&self) -> (usize, usize) {
        match self.tok {
            Tok::Str { quote, close } => {
                let a = (self.start + quote.open_len()).min(self.end);
                let b = self.end.saturating_sub(usize::from(close)).max(a);
                (a, b)
            }
            _ => (self.start, self.end),
        }
    }
}

/// Lexes `text[pos..end]`.
pub(super) struct Lexer<'a> {
    text: &'a str,
    pos: usize,
    end: usize,
}

/// Byte length of the UTF-8 character that starts with `b` (1 for a stray continuation byte,
/// which cannot occur in a `&str` at a boundary but keeps the arithmetic total).
pub(super) fn utf8_width(b: u8) -> usize {
    match b {
        0xF0..=0xFF => 4,
        0xE0..=0xEF => 3,
        0xC0..=0xDF => 2,
        _ => 1,
    }
}

/// Whitespace for the lexer: Unicode whitespace plus the zero-width characters that chat
/// front ends leave behind (BOM, zero-width space), which JSON does not allow either.
pub(super) fn is_space(c: char) -> bool {
    c.is_whitespace() || c == '\u{feff}' || c == '\u{200b}'
}

/// The typographic double quotes accepted as string delimiters.
pub(super) fn is_smart_double(c: char) -> bool {
    matches!(c, '\u{201c}' | '\u{201d}' | '\u{201e}')
}

/// The typographic single quotes accepted as string delimiters.
pub(super) fn is_smart_single(c: char) -> bool {
    matches!(c, '\u{2018}' | '\u{2019}')
}

/// Position of the first byte of `hay` equal to one of `needles`.
///
/// Eight bytes at a time with the classic zero-byte test (a SWAR search, no `unsafe`): string
/// bodies are most of a program's bytes, and this is the loop that crosses them.
#[inline(always)]
pub(super) fn find_any<const N: usize>(hay: &[u8], needles: [u8; N]) -> Option<usize> {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    let patterns = needles.map(|n| LO * u64::from(n));
    let mut chunks = hay.chunks_exact(8);
    let mut base = 0;
    for chunk in &mut chunks {
        let Ok(bytes) = <[u8; 8]>::try_from(chunk) else {
            break;
        };
        let x = u64::from_le_bytes(bytes);
        let mut hits = 0u64;
        for p in patterns {
            let z = x ^ p;
            // High bit set in the lowest byte that is zero (higher ones may be false hits,
            // which `trailing_zeros` never looks at).
            hits |= z.wrapping_sub(LO) & !z & HI;
        }
        if hits != 0 {
            return Some(base + (hits.trailing_zeros() / 8) as usize);
        }
        base += 8;
    }
    chunks
        .remainder()
        .iter()
        .position(|b| needles.contains(b))
        .map(|k| base + k)
}

impl<'a> Lexer<'a> {
    /// A lexer over `text[start..end]`; both must be character boundaries of `text`.
    pub(super) fn new(text: &'a str, start: usize, end: usize) -> Self {
        let end = end.min(text.len());
        Lexer {
            text,
            pos: start.min(end),
            end,
        }
    }

    fn byte(&self, i: usize) -> Option<u8> {
        if i < self.end {
            self.text.as_bytes().get(i).copied()
        } else {
            None
        }
    }

    fn char_at(&self, i: usize) -> Option<char> {
        self.text.get(i..self.end)?.chars().next()
    }

    /// Position just after the character starting at `i`, never past the end.
    fn next_boundary(&self, i: usize) -> usize {
        let w = self.byte(i).map_or(1, utf8_width);
        let mut j = (i + w).min(self.end);
        // Defensive: should `j` not be a boundary (it always is in valid UTF-8), walk on.
        while j < self.end && !self.text.is_char_boundary(j) {
            j += 1;
        }
        j
    }

    fn lex_space(&self, start: usize) -> (usize, bool) {
        let mut i = start;
        let mut plain = true;
        loop {
            let rest = self.text.as_bytes().get(i..self.end).unwrap_or(&[]);
            i += rest
                .iter()
                .position(|&b| !matches!(b, b' ' | b'\t' | b'\n' | b'\r'))
                .unwrap_or(rest.len());
            match self.byte(i) {
                Some(b) if b >= 0x80 && self.char_at(i).is_some_and(is_space) => {
                    plain = false;
                    i = self.next_boundary(i);
                }
                _ => return (i, plain),
            }
        }
    }

    /// Lexes a string opened at `start`: its kind and end.
    fn lex_string(&self, start: usize, quote: Quote) -> (Tok, usize) {
        let body_start = (start + quote.open_len()).min(self.end);
        let single = matches!(quote, Quote::Single | Quote::SmartSingle);
        let smart = matches!(quote, Quote::SmartSingle | Quote::SmartDouble);
        let ascii_close = if single { b'\'' } else { b'"' };
        // A single-quoted string stops at the end of its line; typographic quotes start
        // with 0xE2. Searching for a needle that cannot matter is harmless (`\n` in a
        // double-quoted string, say): the match below skips it.
        let needles = match (single, smart) {
            (false, false) => [ascii_close, b'\\', b'\\', b'\\'],
            (true, false) => [ascii_close, b'\\', b'\n', b'\n'],
            (false, true) => [ascii_close, b'\\', 0xE2, 0xE2],
            (true, true) => [ascii_close, b'\\', b'\n', 0xE2],
        };
        let unclosed = |end| (Tok::Str { quote, close: 0 }, end);
        let mut i = body_start;
        loop {
            // Jump to the next byte that can matter; the search is the hot loop of the lexer,
            // and JSON's own strings need only two needles.
            let rest = self.text.as_bytes().get(i..self.end).unwrap_or(&[]);
            let found = if quote == Quote::Double {
                find_any(rest, [b'"', b'\\'])
            } else {
                find_any(rest, needles)
            };
            let Some(k) = found else {
                return unclosed(self.end);
            };
            i += k;
            match self.byte(i) {
                Some(b'\\') => {
                    // Skip the escaped character whole: it may be multi-byte.
                    let next = i + 1;
                    i = if next < self.end {
                        self.next_boundary(next)
                    } else {
                        next
                    };
                }
                // Only searched for in single-quoted strings.
                Some(b'\n') => return unclosed(i),
                Some(0xE2) => {
                    let c = self.char_at(i).unwrap_or('\u{fffd}');
                    let closes = match quote {
                        Quote::SmartDouble => is_smart_double(c),
                        Quote::SmartSingle => is_smart_single(c),
                        _ => false,
                    };
                    let after = self.next_boundary(i);
                    if closes {
                        let close = u8::try_from(after - i).unwrap_or(3);
                        return (Tok::Str { quote, close }, after);
                    }
                    i = after;
                }
                Some(_) => return (Tok::Str { quote, close: 1 }, (i + 1).min(self.end)),
                None => return unclosed(self.end),
            }
        }
    }

    fn lex_bare(&self, start: usize) -> usize {
        // The first character is consumed unconditionally so that the lexer always advances.
        let mut i = self.next_boundary(start);
        loop {
            let rest = self.text.as_bytes().get(i..self.end).unwrap_or(&[]);
            let Some(k) = rest.iter().position(|&b| {
                matches!(
                    b,
                    b'{' | b'}'
                        | b'['
                        | b']'
                        | b':'
                        | b','
                        | b'"'
                        | b'\n'
                        | b'\r'
                        | b'#'
                        | b'/'
                        | 0xE2
                )
            }) else {
                i = self.end;
                break;
            };
            i += k;
            let stops = match self.byte(i) {
                Some(b'/') => matches!(self.byte(i + 1), Some(b'/' | b'*')),
                Some(0xE2) => self.char_at(i).is_some_and(is_smart_double),
                _ => true,
            };
            if stops {
                break;
            }
            i = self.next_boundary(i);
        }
        // Trailing whitespace belongs to the next token.
        let word = self.text.get(start..i).unwrap_or("");
        match word.trim_end_matches(is_space).len() {
            0 => i,
            n => start + n,
        }
    }
}

impl Iterator for Lexer<'_> {
    type Item = Token;

    fn next(&mut self) -> Option<Token> {
        let ws = self.pos;
        let rest = self.text.as_bytes().get(ws..self.end)?;
        let skip = rest
            .iter()
            .position(|&b| !matches!(b, b' ' | b'\t' | b'\n' | b'\r'))
            .unwrap_or(rest.len());
        let mut start = ws + skip;
        let (tok, end) = match self.byte(start) {
            // Whitespace at the very end stands alone.
            None if skip > 0 => {
                start = ws;
                (Tok::Space { plain: true }, self.end)
            }
            None => return None,
            Some(b @ (b'{' | b'[')) => (Tok::Open(b), start + 1),
            Some(b @ (b'}' | b']')) => (Tok::Close(b), start + 1),
            Some(b':') => (Tok::Colon, start + 1),
            Some(b',') => (Tok::Comma, start + 1),
            Some(b'"') => self.lex_string(start, Quote::Double),
            Some(b'\'') => self.lex_string(start, Quote::Single),
            Some(b'#') => (Tok::Comment(CommentStyle::Hash), self.line_end(start)),
            Some(b'/') if self.byte(start + 1) == Some(b'/') => {
                (Tok::Comment(CommentStyle::Line), self.line_end(start))
            }
            Some(b'/') if self.byte(start + 1) == Some(b'*') => {
                let end = self
                    .text
                    .get(start + 2..self.end)
                    .and_then(|rest| rest.find("*/"))
                    .map_or(self.end, |k| start + 2 + k + 2);
                (Tok::Comment(CommentStyle::Block), end)
            }
            Some(b) if b >= 0x80 => match self.char_at(start) {
                Some(c) if is_space(c) => {
                    // The ASCII whitespace before it joins the space token.
                    start = ws;
                    let (end, plain) = self.lex_space(ws);
                    (Tok::Space { plain }, end)
                }
                Some(c) if is_smart_double(c) => self.lex_string(start, Quote::SmartDouble),
                Some(c) if is_smart_single(c) => self.lex_string(start, Quote::SmartSingle),
                _ => (Tok::Bare, self.lex_bare(start)),
            },
            Some(_) => (Tok::Bare, self.lex_bare(start)),
        };
        // Every token is non-empty, so the lexer always terminates.
        let mut pos = end.max(start + 1).min(self.end);
        if pos < self.end && !self.text.is_char_boundary(pos) {
            pos = self.next_boundary(pos);
        }
        self.pos = pos;
        Some(Token {
            tok,
            start,
            end,
            ws: ws.min(start),
        })
    }
}

impl Lexer<'_> {
    /// End of the line containing `i` (the position of its `\n`, or the end).
    fn line_end(&self, i: usize) -> usize {
        self.text
            .get(i..self.end)
            .and_then(|rest| rest.find('\n'))
            .map_or(self.end, |k| i + k)
    }
}
