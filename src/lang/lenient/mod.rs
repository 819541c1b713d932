//! Lenient extraction: raw VLM text in, the Repair program text out, with a record of every
//! repair made on the way (each becomes a `lenient-fix` warning in `vlm-check`).
//!
//! [`extract`] is a pure function. It never panics, whatever the input (invalid UTF-8 made
//! lossy, megabytes, deep nesting), and it runs in a few linear passes: no regular
//! expressions, no rescans from every bracket.
//!
//! # The ladder (cheapest first)
//!
//! 1. **Limits.** Whitespace-only input is [`ExtractError::Empty`]; more than
//!    [`MAX_INPUT_BYTES`] is [`ExtractError::TooLarge`].
//! 2. **Strict JSON.** If the trimmed text is valid JSON, it is the program: [`Form::Json`],
//!    no fixes (a JSON scalar too: the checker rejects it with a better message). Brackets
//!    are counted first (outside strings), so nesting deeper than [`MAX_NESTING`] never
//!    reaches serde_json and ends as [`ExtractError::TooDeep`]. The same strict test is
//!    tried on the content of a code fence before any repair.
//! 3. **Code fences.** Markdown blocks fenced by three or more backticks or tildes are found
//!    (a block left open at the end, as in a cut-off answer, runs to the end). When there are
//!    several, the choice is by rank, and the last of the best rank wins:
//!    tagged `json`/`json5`/`jsonc`/`repair`/`dsl` and looking like a program (mentions
//!    `skill`/`steps`, or has a skill-call line) > tagged > looking like a program > any.
//!    Stripping the fences is a [`FixKind::CodeFence`] fix; text outside the chosen block is
//!    ignored without a further fix. A block tagged `repair`/`dsl` is read as Repair text
//!    when it has a skill-call line and does not start with a bracket.
//! 4. **JSON or DSL.** In the chosen text (the block, or the whole answer):
//!    - bracket regions are scanned: from each `{` or `[` to its matching closer, strings,
//!      escapes and comments respected (a region that never closes runs to the end);
//!    - a region is a *program* when it opens like JSON (`{"`, `{key:`, `[{`, `["`, `{}`,
//!      `[]`) and contains the word `skill` or `steps` as a key or string;
//!    - JSON wins when the text starts with a bracket, leading comments aside (the region
//!      starting there, if it is a program; else the last program region; else, unless
//!      Repair lines follow it (`[Repaired plan]` and skill calls), that first region,
//!      whatever it holds, so that serde_json can say what is wrong) or when any
//!      program region exists (the last one: corrections come last). A region that contains
//!      a marker but opens like prose (`[see below … {"skill": …`) is searched again from
//!      inside. Step objects written one after another without an array (JSON Lines style,
//!      or a bulleted or numbered list: separated only by whitespace, commas and list
//!      markers) are taken together and wrapped in `[` … `]` ([`FixKind::UnbalancedBracket`])
//!      rather than keeping one and losing the rest;
//!    - otherwise DSL, when some line is a skill call `ident(…)` (or `task kind(…)`, or a
//!      listed call `1. ident(…)`). Outside a fence, the maximal run of program-like lines
//!      (calls, comments, blank lines between) with the most calls is kept, the last of
//!      equals; inside a fence, the whole block is kept verbatim. A line that opens like a
//!      call but does not close like one (`retry_grasp(can, lift: 10 cm`) is program-like
//!      too: kept, the parser says what is wrong with it. Call lines outside the kept run are
//!      each a [`FixKind::DroppedCall`] fix, and so is a JSON region holding a marker that
//!      stands on its own line beside the JSON program kept;
//!    - otherwise the last region that opens like JSON, even without a marker (the checker
//!      then says which keys are wrong);
//!    - otherwise [`ExtractError::NoProgram`].
//!
//!    Text dropped around the program is a [`FixKind::Prose`] fix.
//! 5. **Character fixes (JSON only)**, one pass that writes strict JSON: comments (`//`,
//!    `/* */`, `#`) removed; trailing, leading and doubled commas removed; missing commas
//!    inserted between two values or before a key; a missing `:` inserted between a key and
//!    its value; single-quoted and typographically quoted strings rewritten with `"` (inner
//!    `"` escaped, `\'` unescaped); unquoted keys and bare values (`6 cm`) quoted; Python
//!    `True`/`False`/`None` made JSON; numbers JSON refuses (`.5`, `5.`, `+5`, `007`)
//!    rewritten; invalid escapes and raw control characters in strings escaped; mismatched
//!    closers repaired (a missing `}` before `]` inserted, an unmatched
//!    closer removed); non-ASCII spaces made plain.
//!
//!    **Truncation.** When the text ends with brackets open, the answer was cut off. Values
//!    are never invented: the unfinished last element of the *outermost* open array is
//!    dropped (so a step cut anywhere inside, even just before its closing brace, is dropped
//!    whole and never executed half); with no array open, an unfinished last member of the
//!    innermost object (a key without value, a cut string or number) is dropped; then the
//!    open brackets are closed in reverse order. This is one [`FixKind::Truncated`] fix.
//!    Repair text follows the same rule: when the answer ends inside a call (its last line
//!    an unclosed call, no closing fence after it), that call is dropped whole.
//!
//!    The result must parse with serde_json; if it does not, the error is
//!    [`ExtractError::NoProgram`] with serde_json's message and the line and column in the
//!    original answer.
//! 6. **DSL** text is not rewritten except typographic quotes, made ASCII outside comments
//!    ([`FixKind::SmartQuotes`]). Tabs and CRLF stay. Without such a fix the text is a
//!    verbatim slice of the answer starting at [`Extracted::offset`].
//!
//! **Lossy and lossless.** [`FixKind::Truncated`] and [`FixKind::DroppedCall`] lose text
//! the model wrote ([`FixKind::is_lossy`]); their fixes carry it in [`LenientFix::lost`],
//! and `vlm-check` makes them errors. Every other fix only changes how the program is
//! written.
//!
//! Fuzzy skill names are not repaired here: the checker suggests them ("did you mean …").
//!
//! Every fix carries the byte offset in the original answer where it applies, and
//! [`Extracted::raw_offset`] maps any position of the extracted text back to the answer.
//! Of one kind at most [`MAX_FIXES_PER_KIND`] are listed one by one; one more fix of that
//! kind summarises the rest, so that a pathological answer cannot produce a million warnings.
//!
//! # Cost
//!
//! A clean answer costs a bracket count and one serde_json validation; a fenced answer with
//! a fix adds one lexer pass that writes the repaired text (consecutive unchanged tokens are
//! copied as one slice) and a second validation. A 10-step program is a few microseconds.

mod dsl;
mod fence;
mod ladder;
mod lex;
mod region;
mod repair;
#[cfg(test)]
mod tests;

use std::fmt;

use serde::Serialize;

/// Largest answer [`extract`] accepts, in bytes (1 MiB); a repair program is a few kilobytes.
pub const MAX_INPUT_BYTES: usize = 1 << 20;

/// Deepest bracket nesting accepted; a repair program needs four levels.
pub const MAX_NESTING: usize = 64;

/// How many fixes of one kind are listed one by one; the rest are summarised in one more.
pub const MAX_FIXES_PER_KIND: usize = 16;

/// Which form the extracted program is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Form {
    /// Repair DSL text (`*.repair`), one skill call per line.
    Dsl,
    /// JSON (`{"steps": [...]}` or a bare array of steps), strict after the fixes.
    Json,
}

impl Form {
    /// `"dsl"` or `"json"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Form::Dsl => "dsl",
            Form::Json => "json",
        }
    }
}

impl fmt::Display for Form {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What kind of repair the extractor made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FixKind {
    /// Removed markdown code fences (```` ```json ```` … ```` ``` ````).
    CodeFence,
    /// Ignored prose around the program.
    Prose,
    /// Removed a comma before `}` or `]`.
    TrailingComma,
    /// Removed a comma right after `{`/`[` or a doubled comma.
    ExtraComma,
    /// Inserted a comma between two values, or between a value and the next key.
    MissingComma,
    /// Inserted a `:` between a key and its value.
    MissingColon,
    /// Removed a `//`, `/* */` or `#` comment.
    Comment,
    /// Rewrote a single-quoted string with double quotes.
    SingleQuotes,
    /// Replaced typographic quotes (“ ” ‘ ’ „) with ASCII quotes.
    SmartQuotes,
    /// Quoted an unquoted key (`{skill: …}`).
    UnquotedKey,
    /// Quoted a bare value (`{"width": 6 cm}` → `"6 cm"`).
    UnquotedString,
    /// Replaced Python `True`/`False`/`None` with `true`/`false`/`null`.
    PythonLiteral,
    /// Repaired a backslash that is not a JSON escape (`\'`, `\d`).
    InvalidEscape,
    /// Rewrote a number JSON does not accept (`.5`, `5.`, `+5`, `007`).
    NumberFormat,
    /// Escaped a raw line break, tab or other control character inside a string.
    ControlCharacter,
    /// Inserted a missing closer before another closer, removed an unmatched closer, or
    /// wrapped step objects written one after another (no array) in `[` … `]`.
    UnbalancedBracket,
    /// Replaced a non-ASCII space (no-break space, zero-width space…) with a plain space.
    Whitespace,
    /// Closed a cut-off answer: dropped the unfinished last element, closed open brackets.
    /// Lossy: what the answer would have said after the cut is gone.
    Truncated,
    /// Left out a line that looks like a skill call, outside the lines kept as the program.
    /// Lossy: a step the model wrote is not in the program.
    DroppedCall,
}

impl FixKind {
    /// Every kind, in declaration order.
    pub const ALL: [FixKind; 19] = [
        FixKind::CodeFence,
        FixKind::Prose,
        FixKind::TrailingComma,
        FixKind::ExtraComma,
        FixKind::MissingComma,
        FixKind::MissingColon,
        FixKind::Comment,
        FixKind::SingleQuotes,
        FixKind::SmartQuotes,
        FixKind::UnquotedKey,
        FixKind::UnquotedString,
        FixKind::PythonLiteral,
        FixKind::InvalidEscape,
        FixKind::NumberFormat,
        FixKind::ControlCharacter,
        FixKind::UnbalancedBracket,
        FixKind::Whitespace,
        FixKind::Truncated,
        FixKind::DroppedCall,
    ];

    /// The stable kebab-case name, as in `--format json` output.
    pub fn as_str(self) -> &'static str {
        match self {
            FixKind::CodeFence => "code-fence",
            FixKind::Prose => "prose",
            FixKind::TrailingComma => "trailing-comma",
            FixKind::ExtraComma => "extra-comma",
            FixKind::MissingComma => "missing-comma",
            FixKind::MissingColon => "missing-colon",
            FixKind::Comment => "comment",
            FixKind::SingleQuotes => "single-quotes",
            FixKind::SmartQuotes => "smart-quotes",
            FixKind::UnquotedKey => "unquoted-key",
            FixKind::UnquotedString => "unquoted-string",
            FixKind::PythonLiteral => "python-literal",
            FixKind::InvalidEscape => "invalid-escape",
            FixKind::NumberFormat => "number-format",
            FixKind::ControlCharacter => "control-character",
            FixKind::UnbalancedBracket => "unbalanced-bracket",
            FixKind::Whitespace => "whitespace",
            FixKind::Truncated => "truncated",
            FixKind::DroppedCall => "dropped-call",
        }
    }

    /// Whether a repair of this kind loses content the model wrote (a cut-off step, a
    /// skill-call line left out). The rest only change how the program is written
    /// (fences, commas, quotes, prose around it) and lose nothing of it. `vlm-check` makes
    /// lossy repairs errors, whatever `--strict` says: a program that silently lacks a step
    /// must never be `ok`.
    pub fn is_lossy(self) -> bool {
        matches!(self, FixKind::Truncated | FixKind::DroppedCall)
    }

    fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for FixKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One repair the extractor made; each becomes a `lenient-fix` warning for the user.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize)]
pub struct LenientFix {
    /// What kind of repair.
    pub kind: FixKind,
    /// What was done, in the user's terms: "removed a trailing comma before `]`".
    pub message: String,
    /// Byte offset in the original answer where the fix applies (best effort; always at most
    /// the answer's length, and on a character boundary).
    pub offset: usize,
    /// For a lossy repair ([`FixKind::is_lossy`]), the text it dropped, as written in the
    /// answer (shortened to one line of at most [`LOST_CHARS`] characters): quoted back
    /// to the model so that it can restore it. Empty when the lost text is what the answer
    /// would have said after it was cut off.
    pub lost: Option<String>,
}

/// How many characters of dropped text a lossy fix quotes.
pub const LOST_CHARS: usize = 120;

impl fmt::Display for LenientFix {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

/// Maps byte offsets in [`Extracted::text`] back to byte offsets in the original answer.
///
/// Fixes insert, drop and replace characters, so after one the two texts no longer line up;
/// the map keeps one anchor per change and answers in O(log n).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OffsetMap {
    /// (offset in text, offset in raw), both increasing; the first has text offset 0.
    anchors: Vec<(usize, usize)>,
    /// The original answer's length: no answer exceeds it.
    limit: usize,
}

impl Default for OffsetMap {
    /// The identity map.
    fn default() -> Self {
        OffsetMap {
            anchors: vec![(0, 0)],
            limit: usize::MAX,
        }
    }
}

impl OffsetMap {
    /// A map for a text that is, until told otherwise, the slice of the answer starting at
    /// `raw_start`; offsets are clamped to `raw_len`.
    pub fn starting_at(raw_start: usize, raw_len: usize) -> Self {
        OffsetMap {
            anchors: vec![(0, raw_start.min(raw_len))],
            limit: raw_len,
        }
    }

    /// The offset in the original answer of the byte at `text_offset` in the text (for a
    /// character the fixer inserted: the place where it was inserted).
    pub fn raw_offset(&self, text_offset: usize) -> usize {
        let i = self.anchors.partition_point(|a| a.0 <= text_offset);
        let (t, r) = i
            .checked_sub(1)
            .and_then(|k| self.anchors.get(k))
            .copied()
            .unwrap_or((0, 0));
        r.saturating_add(text_offset - t).min(self.limit)
    }

    /// From `text_offset` on, the text continues at `raw_offset`.
    fn mark(&mut self, text_offset: usize, raw_offset: usize) {
        if let Some(last) = self.anchors.last_mut() {
            if last.1.saturating_add(text_offset.saturating_sub(last.0)) == raw_offset {
                return;
            }
            if last.0 == text_offset {
                last.1 = raw_offset;
                return;
            }
        }
        self.anchors.push((text_offset, raw_offset));
    }

    /// The text was cut back to `text_offset`.
    fn cut(&mut self, text_offset: usize) {
        while self.anchors.len() > 1 && self.anchors.last().is_some_and(|a| a.0 > text_offset) {
            self.anchors.pop();
        }
    }
}

/// The program found in an answer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Extracted {
    /// The program text: strict JSON (parses with serde_json) or DSL text.
    pub text: String,
    /// Which form `text` is in.
    pub form: Form,
    /// Every repair made, in order of offset.
    pub fixes: Vec<LenientFix>,
    /// Byte offset in the answer where the program starts. For DSL without a fix, `text` is
    /// exactly `raw[offset..offset + text.len()]`, so line and column map back by adding.
    pub offset: usize,
    /// Maps any offset in `text` back to the answer, fixes or not.
    pub map: OffsetMap,
}

impl Extracted {
    /// The byte offset in the original answer of the byte at `text_offset` in
    /// [`Extracted::text`].
    pub fn raw_offset(&self, text_offset: usize) -> usize {
        self.map.raw_offset(text_offset)
    }

    /// Whether any repair was made (fences and prose included).
    pub fn was_repaired(&self) -> bool {
        !self.fixes.is_empty()
    }
}

/// Why no program could be extracted. The messages tell the user what to do.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ExtractError {
    /// The answer is empty or only whitespace.
    #[error("the answer is empty; ask the model again for the program (JSON or Repair lines)")]
    Empty,
    /// The answer is larger than [`MAX_INPUT_BYTES`].
    #[error(
        "the answer is {bytes} bytes, more than the limit of {max}; a repair program is a few \
         kilobytes, so pass only the model's answer"
    )]
    TooLarge {
        /// Size of the answer.
        bytes: usize,
        /// The limit.
        max: usize,
    },
    /// Brackets are nested deeper than [`MAX_NESTING`].
    #[error(
        "brackets are nested {depth} deep, more than the limit of {max}; a repair program \
         needs about four levels, so ask the model for the plain program"
    )]
    TooDeep {
        /// The depth at which the scan stopped (the limit plus one).
        depth: usize,
        /// The limit.
        max: usize,
    },
    /// No program could be found or repaired.
    #[error("no program found: {reason}")]
    NoProgram {
        /// What was wrong and where (line and column in the answer), and what to do.
        reason: String,
    },
}

impl ExtractError {
    /// The problem and what to do about it, for the model and for whoever runs vlamotor:
    /// `(problem, model_help, operator_help)`. The `Display` text talks to the operator
    /// ("ask the model …"); a re-prompt must talk to the model ("return …") instead.
    pub fn advice(&self) -> (String, String, Option<String>) {
        match self {
            ExtractError::Empty => (
                "the answer is empty".to_string(),
                "answer with the program, as JSON or Repair lines".to_string(),
                None,
            ),
            ExtractError::TooLarge { bytes, max } => (
                format!("the answer is {bytes} bytes, more than the limit of {max}"),
                "a repair program is a few kilobytes: answer with the program only".to_string(),
                Some("pass only the model's answer".to_string()),
            ),
            ExtractError::TooDeep { depth, max } => (
                format!("brackets are nested {depth} deep, more than the limit of {max}"),
                "a repair program needs about four levels: answer with the plain program"
                    .to_string(),
                None,
            ),
            ExtractError::NoProgram { reason } => {
                // Every reason ends with "; ask the model to …" (the ladder writes them so).
                let (problem, ask) = reason
                    .split_once("; ask the model to ")
                    .unwrap_or((reason.as_str(), "return the complete program"));
                (
                    format!("no program found: {problem}"),
                    ask.to_string(),
                    None,
                )
            }
        }
    }
}

/// Collects fixes, capping each kind at [`MAX_FIXES_PER_KIND`] listed entries.
#[derive(Debug, Default, Clone)]
struct Fixes {
    list: Vec<LenientFix>,
    counts: [usize; FixKind::ALL.len()],
    first_unlisted: [usize; FixKind::ALL.len()],
}

impl Fixes {
    /// Records a fix; `message` is only built when the fix is listed.
    fn push(&mut self, kind: FixKind, offset: usize, message: impl FnOnce() -> String) {
        self.push_lossy(kind, offset, String::new, message);
    }

    /// Records a fix with the text it dropped (kept only for a lossy kind); `lost` and
    /// `message` are only built when the fix is listed.
    fn push_lossy(
        &mut self,
        kind: FixKind,
        offset: usize,
        lost: impl FnOnce() -> String,
        message: impl FnOnce() -> String,
    ) {
        let i = kind.index();
        let Some(count) = self.counts.get_mut(i) else {
            return;
        };
        *count += 1;
        if *count <= MAX_FIXES_PER_KIND {
            self.list.push(LenientFix {
                kind,
                message: message(),
                offset,
                lost: kind.is_lossy().then(lost),
            });
        } else if *count == MAX_FIXES_PER_KIND + 1
            && let Some(first) = self.first_unlisted.get_mut(i)
        {
            *first = offset;
        }
    }

    /// A point to go back to with [`Fixes::restore`].
    fn mark(&self) -> FixesMark {
        FixesMark {
            len: self.list.len(),
            counts: self.counts,
            first_unlisted: self.first_unlisted,
        }
    }

    /// Forgets every fix recorded since `mark` (a speculative repair was not used).
    fn restore(&mut self, mark: FixesMark) {
        self.list.truncate(mark.len);
        self.counts = mark.counts;
        self.first_unlisted = mark.first_unlisted;
    }

    /// Forgets the character fixes at or after `offset` (their text was dropped). Fixes of
    /// one pass arrive in offset order, so the unlisted ones are dropped when the first of
    /// them lies after `offset`.
    fn forget_from(&mut self, offset: usize) {
        let counts = &mut self.counts;
        let first_unlisted = &self.first_unlisted;
        self.list.retain(|f| {
            let keep = f.offset < offset || matches!(f.kind, FixKind::CodeFence | FixKind::Prose);
            if !keep && let Some(c) = counts.get_mut(f.kind.index()) {
                *c = c.saturating_sub(1);
            }
            keep
        });
        for (c, first) in counts.iter_mut().zip(first_unlisted) {
            if *c > MAX_FIXES_PER_KIND && *first >= offset {
                *c = MAX_FIXES_PER_KIND;
            }
        }
    }

    /// The fixes in offset order, with one summary per capped kind.
    fn finish(mut self, raw_len: usize) -> Vec<LenientFix> {
        for kind in FixKind::ALL {
            let i = kind.index();
            let count = self.counts.get(i).copied().unwrap_or(0);
            if count > MAX_FIXES_PER_KIND {
                let more = count - MAX_FIXES_PER_KIND;
                self.list.push(LenientFix {
                    kind,
                    message: format!(
                        "{more} more `{kind}` repair{} like the ones above, not listed one by one",
                        if more == 1 { "" } else { "s" }
                    ),
                    offset: self.first_unlisted.get(i).copied().unwrap_or(0),
                    // Still lossy: the summary stands for text that was dropped.
                    lost: kind.is_lossy().then(String::new),
                });
            }
        }
        for f in &mut self.list {
            f.offset = f.offset.min(raw_len);
        }
        self.list.sort_by_key(|f| f.offset);
        self.list
    }
}

/// What [`Fixes::mark`] saves.
#[derive(Debug, Clone, Copy)]
struct FixesMark {
    len: usize,
    counts: [usize; FixKind::ALL.len()],
    first_unlisted: [usize; FixKind::ALL.len()],
}

/// 1-based line and column (in characters) of byte `pos` in `raw`.
fn line_col(raw: &str, pos: usize) -> (usize, usize) {
    let mut pos = pos.min(raw.len());
    while !raw.is_char_boundary(pos) {
        pos -= 1;
    }
    let before = raw.get(..pos).unwrap_or("");
    let line = before.bytes().filter(|&b| b == b'\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |k| k + 1);
    let col = raw.get(line_start..pos).map_or(0, |s| s.chars().count()) + 1;
    (line, col)
}

/// A short, one-line excerpt of `s` for a message.
fn snippet(s: &str, max_chars: usize) -> String {
    let mut out: String = s
        .chars()
        .take(max_chars)
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    if s.chars().nth(max_chars).is_some() {
        out.push('…');
    }
    out
}

/// Trims `raw[start..end]` of whitespace (BOM and zero-width spaces included).
fn trim(raw: &str, start: usize, end: usize) -> (usize, usize) {
    let Some(s) = raw.get(start..end) else {
        return (start, start);
    };
    let lead = s.len() - s.trim_start_matches(lex::is_space).len();
    let t = s.trim_matches(lex::is_space);
    (start + lead, start + lead + t.len())
}

/// Extracts the program from a model's raw answer; see the module documentation for the
/// ladder and its decision rules.
pub fn extract(raw: &str) -> Result<Extracted, ExtractError> {
    if raw.len() > MAX_INPUT_BYTES {
        return Err(ExtractError::TooLarge {
            bytes: raw.len(),
            max: MAX_INPUT_BYTES,
        });
    }
    let (ts, te) = trim(raw, 0, raw.len());
    if ts >= te {
        return Err(ExtractError::Empty);
    }
    if ladder::strict(raw, ts, te) {
        return Ok(Extracted {
            text: raw.get(ts..te).unwrap_or("").to_string(),
            form: Form::Json,
            fixes: Vec::new(),
            offset: ts,
            map: OffsetMap::starting_at(ts, raw.len()),
        });
    }
    let mut fixes = Fixes::default();
    let blocks = fence::find_blocks(raw, ts, te);
    let chosen = fence::choose(raw, &blocks).and_then(|i| blocks.get(i).copied());
    let prefer_dsl = chosen.is_some_and(|b| b.dsl_tag);
    let (cs, ce, fenced) = match chosen {
        Some(b) => {
            let (cs, ce) = trim(raw, b.start, b.end);
            let outside = raw
                .get(ts..b.fence_at)
                .is_some_and(|s| !s.trim().is_empty())
                || (b.closed && ladder::fence_tail_has_text(raw, b.end, te));
            let n = blocks.len();
            fixes.push(FixKind::CodeFence, b.fence_at, || {
                let mut m = String::from("removed the markdown code fence around the program");
                if !b.closed {
                    m.push_str(" (its closing fence was missing)");
                }
                if outside {
                    m.push_str(" and ignored the text outside it");
                }
                if n > 1 {
                    let k = blocks.iter().position(|x| x == &b).map_or(0, |k| k + 1);
                    m.push_str(&format!("; used code block {k} of {n}"));
                }
                m
            });
            (cs, ce, true)
        }
        None => (ts, te, false),
    };
    if cs >= ce {
        return Err(ExtractError::NoProgram {
            reason: EMPTY_BLOCK.to_string(),
        });
    }
    if fenced
        && raw
            .as_bytes()
            .get(cs)
            .is_some_and(|&b| b == b'{' || b == b'[')
        && ladder::strict(raw, cs, ce)
    {
        // The most common answer of all: valid JSON in a fence.
        return Ok(Extracted {
            text: raw.get(cs..ce).unwrap_or("").to_string(),
            form: Form::Json,
            fixes: fixes.finish(raw.len()),
            offset: cs,
            map: OffsetMap::starting_at(cs, raw.len()),
        });
    }
    let open_end = chosen.is_none_or(|b| !b.closed);
    let found = ladder::program(raw, cs, ce, fenced, open_end, prefer_dsl, fixes);
    if !fenced && !blocks.is_empty() && matches!(found, Err(ExtractError::NoProgram { .. })) {
        // Every code block was empty, and nothing outside them is a program either.
        return Err(ExtractError::NoProgram {
            reason: EMPTY_BLOCK.to_string(),
        });
    }
    found
}

const EMPTY_BLOCK: &str =
    "the code block is empty; ask the model to put the complete program in it";
