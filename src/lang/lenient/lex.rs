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

/// One token; `start..end` is its byte range in the text being lexed.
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
    /// A quoted string; `body` is the range between the quotes; `closed` is false when the
    /// closing quote is missing (end of input, or end of line for single quotes).
    Str {
        quote: Quote,
        body_start: usize,
        body_end: usize,
        closed: bool,
    },
    /// Anything else up to a structural character: a number, `true`, an unquoted key or
    /// value. Trailing whitespace is not part of it.
    Bare,
    /// A comment.
    Comment(CommentStyle),
    /// Whitespace; `plain` is false when it holds a non-ASCII space (no-break space…).
    Space { plain: bool },
}

/// A token with its byte range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Token {
    pub tok: Tok,
    pub start: usize,
    pub end: usize,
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
        while let Some(b) = self.byte(i) {
            if matches!(b, b' ' | b'\t' | b'\n' | b'\r') {
                i += 1;
            } else if b >= 0x80 {
                match self.char_at(i) {
                    Some(c) if is_space(c) => {
                        plain = false;
                        i = self.next_boundary(i);
                    }
                    _ => break,
                }
            } else {
                break;
            }
        }
        (i, plain)
    }

    fn lex_string(&self, start: usize, quote: Quote) -> Token {
        let body_start = self.next_boundary(start);
        let single = matches!(quote, Quote::Single | Quote::SmartSingle);
        let mut i = body_start;
        while let Some(b) = self.byte(i) {
            match b {
                b'\\' => {
                    // Skip the escaped character whole: it may be multi-byte.
                    let next = i + 1;
                    i = if next < self.end {
                        self.next_boundary(next)
                    } else {
                        next
                    };
                }
                b'\n' if single => {
                    return Token {
                        tok: Tok::Str {
                            quote,
                            body_start,
                            body_end: i,
                            closed: false,
                        },
                        start,
                        end: i,
                    };
                }
                b'"' if matches!(quote, Quote::Double | Quote::SmartDouble) => {
                    return self.closed_string(start, quote, body_start, i, i + 1);
                }
                b'\'' if single => {
                    return self.closed_string(start, quote, body_start, i, i + 1);
                }
                0xE2 => {
                    let c = self.char_at(i).unwrap_or('\u{fffd}');
                    let closes = match quote {
                        Quote::SmartDouble => is_smart_double(c),
                        Quote::SmartSingle => is_smart_single(c),
                        _ => false,
                    };
                    let after = self.next_boundary(i);
                    if closes {
                        return self.closed_string(start, quote, body_start, i, after);
                    }
                    i = after;
                }
                _ if b >= 0x80 => i = self.next_boundary(i),
                _ => i += 1,
            }
        }
        let end = i.min(self.end);
        Token {
            tok: Tok::Str {
                quote,
                body_start,
                body_end: end,
                closed: false,
            },
            start,
            end,
        }
    }

    fn closed_string(
        &self,
        start: usize,
        quote: Quote,
        body_start: usize,
        body_end: usize,
        end: usize,
    ) -> Token {
        Token {
            tok: Tok::Str {
                quote,
                body_start,
                body_end,
                closed: true,
            },
            start,
            end: end.min(self.end),
        }
    }

    /// Whether a bare word stops before the character at `i`.
    fn bare_stops_at(&self, i: usize) -> bool {
        match self.byte(i) {
            None => true,
            Some(b'{' | b'}' | b'[' | b']' | b':' | b',' | b'"' | b'\n' | b'\r' | b'#') => true,
            Some(b'/') => matches!(self.byte(i + 1), Some(b'/' | b'*')),
            Some(0xE2) => self.char_at(i).is_some_and(is_smart_double),
            Some(_) => false,
        }
    }

    fn lex_bare(&self, start: usize) -> usize {
        // The first character is consumed unconditionally so that the lexer always advances.
        let mut i = self.next_boundary(start);
        let mut last_non_space = i;
        while !self.bare_stops_at(i) {
            let is_sp = match self.byte(i) {
                Some(b' ' | b'\t') => true,
                Some(b) if b >= 0x80 => self.char_at(i).is_some_and(is_space),
                _ => false,
            };
            i = self.next_boundary(i);
            if !is_sp {
                last_non_space = i;
            }
        }
        last_non_space
    }
}

impl Iterator for Lexer<'_> {
    type Item = Token;

    fn next(&mut self) -> Option<Token> {
        let start = self.pos;
        let b = self.byte(start)?;
        let simple = |tok, len: usize| Token {
            tok,
            start,
            end: start + len,
        };
        let token = match b {
            b' ' | b'\t' | b'\n' | b'\r' => {
                let (end, plain) = self.lex_space(start);
                Token {
                    tok: Tok::Space { plain },
                    start,
                    end,
                }
            }
            b'{' | b'[' => simple(Tok::Open(b), 1),
            b'}' | b']' => simple(Tok::Close(b), 1),
            b':' => simple(Tok::Colon, 1),
            b',' => simple(Tok::Comma, 1),
            b'"' => self.lex_string(start, Quote::Double),
            b'\'' => self.lex_string(start, Quote::Single),
            b'#' => {
                let end = self.line_end(start);
                Token {
                    tok: Tok::Comment(CommentStyle::Hash),
                    start,
                    end,
                }
            }
            b'/' if self.byte(start + 1) == Some(b'/') => {
                let end = self.line_end(start);
                Token {
                    tok: Tok::Comment(CommentStyle::Line),
                    start,
                    end,
                }
            }
            b'/' if self.byte(start + 1) == Some(b'*') => {
                let end = self
                    .text
                    .get(start + 2..self.end)
                    .and_then(|rest| rest.find("*/"))
                    .map_or(self.end, |k| start + 2 + k + 2);
                Token {
                    tok: Tok::Comment(CommentStyle::Block),
                    start,
                    end,
                }
            }
            _ if b >= 0x80 => match self.char_at(start) {
                Some(c) if is_space(c) => {
                    let (end, plain) = self.lex_space(start);
                    Token {
                        tok: Tok::Space { plain },
                        start,
                        end,
                    }
                }
                Some(c) if is_smart_double(c) => self.lex_string(start, Quote::SmartDouble),
                Some(c) if is_smart_single(c) => self.lex_string(start, Quote::SmartSingle),
                _ => Token {
                    tok: Tok::Bare,
                    start,
                    end: self.lex_bare(start),
                },
            },
            _ => Token {
                tok: Tok::Bare,
                start,
                end: self.lex_bare(start),
            },
        };
        // Every token is non-empty, so the lexer always terminates.
        self.pos = token.end.max(start + 1).min(self.end);
        if self.pos < self.end && !self.text.is_char_boundary(self.pos) {
            self.pos = self.next_boundary(self.pos);
        }
        Some(token)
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
