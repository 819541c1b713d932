//! The ladder's decisions after the fences: strict JSON or not, which region or lines are
//! the program, and the packing of the result (see the documentation of [`super`]).

use super::{
    ExtractError, Extracted, FixKind, Fixes, Form, LOST_CHARS, MAX_NESTING, OffsetMap, dsl, lex,
    line_col, region, repair, snippet, trim,
};

/// Whether there is text after the closing fence that starts at `close_at`.
pub(super) fn fence_tail_has_text(raw: &str, close_at: usize, end: usize) -> bool {
    let after_fence = raw
        .get(close_at..end)
        .and_then(|s| s.find('\n'))
        .map_or(end, |k| close_at + k);
    raw.get(after_fence..end)
        .is_some_and(|s| !s.trim().is_empty())
}

/// Step 2: whether `raw[start..end]` is strict JSON. A quick byte scan comes first: it
/// counts nesting, so that text nested deeper than [`MAX_NESTING`] never reaches serde_json
/// (the lenient path then reports [`ExtractError::TooDeep`] by its exact rules), and it
/// spots a comma before a closer, the commonest lenient mark, which serde_json would only
/// find where it is, often at the end (a comment or a single quote makes it fail at once).
pub(super) fn strict(raw: &str, start: usize, end: usize) -> bool {
    let Some(text) = raw.get(start..end) else {
        return false;
    };
    // Only a text that starts with a bracket can nest; a scalar (or prose, which fails at
    // its first character) goes straight to serde_json.
    let nests = matches!(text.as_bytes().first(), Some(b'{' | b'['));
    (!nests || plausibly_strict(text.as_bytes()))
        && serde_json::from_str::<serde::de::IgnoredAny>(text).is_ok()
}

/// Whether JSON text may be strict: its brackets, counted outside `"` strings, stay within
/// [`MAX_NESTING`], and no closer follows a comma. One pass; strings are skipped with a
/// search.
fn plausibly_strict(bytes: &[u8]) -> bool {
    let mut depth = 0usize;
    let mut i = 0;
    loop {
        let rest = bytes.get(i..).unwrap_or(&[]);
        let Some(k) = lex::find_any(rest, [b'"', b'{', b'[', b'}', b']']) else {
            return true;
        };
        i += k;
        match bytes.get(i) {
            Some(b'"') => {
                // Skip the string: to the next unescaped quote.
                i += 1;
                loop {
                    let rest = bytes.get(i..).unwrap_or(&[]);
                    match lex::find_any(rest, [b'"', b'\\']) {
                        Some(k) if rest.get(k) == Some(&b'\\') => i += k + 2,
                        Some(k) => {
                            i += k;
                            break;
                        }
                        None => return true,
                    }
                }
            }
            Some(b'{' | b'[') => {
                depth += 1;
                if depth > MAX_NESTING {
                    return false;
                }
            }
            Some(b'}' | b']') => {
                let before = bytes.get(..i).unwrap_or(&[]);
                if before.iter().rev().find(|b| !b.is_ascii_whitespace()) == Some(&b',') {
                    return false;
                }
                depth = depth.saturating_sub(1);
            }
            Some(_) | None => return true,
        }
        i += 1;
    }
}

/// Steps 4 to 6 on the chosen text `raw[cs..ce]` (trimmed, non-empty); `open_end` when
/// that text ends where the answer does (no closing fence after it), so it may be cut off.
pub(super) fn program(
    raw: &str,
    cs: usize,
    ce: usize,
    fenced: bool,
    open_end: bool,
    prefer_dsl: bool,
    mut fixes: Fixes,
) -> Result<Extracted, ExtractError> {
    let text = raw.get(cs..ce).unwrap_or("");
    // A comment before the value (`// the corrected plan`) does not make it prose.
    let first_code = skip_comments(raw, cs, ce);
    if matches!(raw.as_bytes().get(first_code), Some(b'{' | b'[')) {
        // The text starts with a value: repair it at once (the repair pass is also the scan
        // of this first region); only when it is not a program and something follows can a
        // later region replace it.
        let mark = fixes.mark();
        let first = repair::fix_json(raw, cs, ce, false, &mut fixes)?;
        let r = first.region;
        if r.jsonish && r.markers > 0 {
            if r.is_step_object()
                && let Some(run_end) = region::step_run_end(raw, r.end, ce)?
            {
                // One step object after another, with no array around them.
                fixes.restore(mark);
                let wrapped = repair::fix_json(raw, cs, run_end, true, &mut fixes)?;
                return finish_json(raw, wrapped, cs, ce, fixes);
            }
            return finish_json(raw, first, cs, ce, fixes);
        }
        let mut rest = if r.end < ce {
            region::scan_regions(raw, r.end, ce)?
        } else {
            region::Regions::default()
        };
        if r.markers > 0 {
            // It opens like prose but holds a marker: it may have swallowed the program.
            rest.first_swallowing = Some(r);
        }
        if let Some(later) = program_region(raw, &rest, ce)? {
            fixes.restore(mark);
            return json_program(raw, later, cs, ce, fixes);
        }
        if r.end < ce {
            // `[Repaired plan]` followed by skill calls: a bracketed title, not JSON.
            let mut dsl_fixes = fixes.clone();
            dsl_fixes.restore(mark);
            if let Some(found) = dsl_program(raw, cs, ce, fenced, open_end, &mut dsl_fixes) {
                return Ok(found);
            }
        }
        return finish_json(raw, first, cs, ce, fixes);
    }
    if prefer_dsl && let Some(found) = dsl_program(raw, cs, ce, fenced, open_end, &mut fixes) {
        // A block tagged `repair` with skill calls is Repair text, whatever its strings hold.
        return Ok(found);
    }
    let regions = if text.contains(['{', '[']) {
        region::scan_regions(raw, cs, ce)?
    } else {
        region::Regions::default()
    };
    if let Some(r) = program_region(raw, &regions, ce)? {
        return json_program(raw, r, cs, ce, fixes);
    }
    if let Some(found) = dsl_program(raw, cs, ce, fenced, open_end, &mut fixes) {
        return Ok(found);
    }
    if let Some(r) = regions.last_jsonish {
        return json_program(raw, r, cs, ce, fixes);
    }
    Err(ExtractError::NoProgram {
        reason: "the answer has neither a JSON program nor Repair skill calls; ask the model \
                 to return only the program, as JSON ({\"steps\": [...]}) or one skill call \
                 per line"
            .to_string(),
    })
}

/// The first position of `raw[start..end]` that is neither whitespace nor inside a leading
/// `//`, `#` or `/* */` comment.
fn skip_comments(raw: &str, start: usize, end: usize) -> usize {
    let mut pos = start;
    loop {
        let (s, _) = trim(raw, pos, end);
        pos = s;
        let rest = raw.get(pos..end).unwrap_or("");
        let skip = if rest.starts_with("//") || rest.starts_with('#') {
            rest.find('\n').unwrap_or(rest.len())
        } else if let Some(body) = rest.strip_prefix("/*") {
            body.find("*/").map_or(rest.len(), |k| k + 4)
        } else {
            return pos;
        };
        pos += skip;
    }
}

/// The program region among `regions` (which end at `ce`): the last one that opens like JSON
/// and has a marker; failing that, one found again from inside a region that has a marker
/// but opens like prose (a `[see below` that never closed swallowed the program).
fn program_region(
    raw: &str,
    regions: &region::Regions,
    ce: usize,
) -> Result<Option<region::Region>, ExtractError> {
    if regions.last_program.is_some() {
        return Ok(regions.last_program);
    }
    let mut swallowing = regions.first_swallowing;
    // Bounded: each search is linear, and there are at most two.
    for _ in 0..2 {
        let Some(s) = swallowing else { break };
        let again = region::scan_regions(raw, s.start + 1, ce)?;
        if again.last_program.is_some() {
            return Ok(again.last_program);
        }
        swallowing = again.first_swallowing;
    }
    Ok(None)
}

/// Records a [`FixKind::Prose`] fix when `start..end` is not all of `cs..ce`.
fn note_prose(fixes: &mut Fixes, cs: usize, ce: usize, start: usize, end: usize, what: &str) {
    let before = start > cs;
    let after = end < ce;
    if !before && !after {
        return;
    }
    let place = match (before, after) {
        (true, true) => "before and after",
        (true, false) => "before",
        _ => "after",
    };
    let at = if before { cs } else { end };
    fixes.push(FixKind::Prose, at, || {
        format!("ignored the text {place} the {what}")
    });
}

fn json_program(
    raw: &str,
    r: region::Region,
    cs: usize,
    ce: usize,
    mut fixes: Fixes,
) -> Result<Extracted, ExtractError> {
    // A run of step objects (one per line, no array) is wrapped in an array.
    let wrap = r.run_len > 1;
    let start = if wrap { r.run_start } else { r.start };
    let fixed = repair::fix_json(raw, start, r.end, wrap, &mut fixes)?;
    finish_json(raw, fixed, cs, ce, fixes)
}

/// Validates repaired JSON and packs it, noting the prose around it in `cs..ce`.
fn finish_json(
    raw: &str,
    fixed: repair::Fixed,
    cs: usize,
    ce: usize,
    mut fixes: Fixes,
) -> Result<Extracted, ExtractError> {
    let r = fixed.region;
    note_prose(&mut fixes, cs, ce, r.start, r.end, "JSON program");
    note_dropped_json(raw, cs, r.start, &mut fixes)?;
    note_dropped_json(raw, r.end, ce, &mut fixes)?;
    if let Err(e) = serde_json::from_str::<serde::de::IgnoredAny>(&fixed.text) {
        let at = fixed
            .map
            .raw_offset(text_offset_of(&fixed.text, e.line(), e.column()));
        let (line, col) = line_col(raw, at);
        let full = e.to_string();
        let suffix = format!(" at line {} column {}", e.line(), e.column());
        let msg = full.strip_suffix(&suffix).unwrap_or(&full);
        return Err(ExtractError::NoProgram {
            reason: format!(
                "the JSON could not be repaired: {msg} at line {line}, column {col} of the \
                 answer; ask the model to return the complete program as valid JSON"
            ),
        });
    }
    Ok(Extracted {
        text: fixed.text,
        form: Form::Json,
        fixes: fixes.finish(raw.len()),
        // Where the first character of the text comes from (a leading comment skipped).
        offset: fixed.map.raw_offset(0),
        map: fixed.map,
    })
}

/// Records a lossy [`FixKind::DroppedCall`] for every region of `raw[start..end]` (text
/// beside the program that was kept) that looks like program content: opens like JSON and
/// holds a `skill` or `steps` key. The same rule as for Repair lines: a step the model
/// wrote outside the part kept is lost, and the re-prompt quotes it.
fn note_dropped_json(
    raw: &str,
    start: usize,
    end: usize,
    fixes: &mut Fixes,
) -> Result<(), ExtractError> {
    let mut pos = start;
    let bytes = raw.as_bytes();
    // One linear pass, as in `region::scan_regions`: the search resumes behind each region.
    while pos < end {
        let Some(at) = bytes
            .get(pos..end)
            .and_then(|b| b.iter().position(|&c| c == b'{' || c == b'['))
            .map(|k| pos + k)
        else {
            break;
        };
        let r = region::scan_region(raw, at, end)?;
        // Like a Repair line, it must stand on its own line (after a list marker at most):
        // a step quoted in the middle of a sentence is prose.
        let line_start = raw
            .get(..at)
            .and_then(|b| b.rfind('\n'))
            .map_or(0, |k| k + 1);
        let own_line = raw.get(line_start..at).is_some_and(region::separator_line);
        if r.jsonish && r.markers > 0 && own_line {
            let text = raw.get(r.start..r.end).unwrap_or("");
            let (line, _) = line_col(raw, r.start);
            fixes.push_lossy(
                FixKind::DroppedCall,
                r.start,
                || snippet(text, LOST_CHARS),
                || {
                    format!(
                        "left out `{}` (line {line}), which looks like part of a program but \
                         is separated from the program by prose",
                        snippet(text, LOST_CHARS)
                    )
                },
            );
        }
        pos = r.end.max(at + 1);
    }
    Ok(())
}

/// Byte offset of serde_json's 1-based line and column (its column counts bytes, and points
/// at the offending byte, or just past the end for "EOF while parsing").
fn text_offset_of(text: &str, line: usize, column: usize) -> usize {
    let mut start = 0;
    for _ in 1..line {
        match text.get(start..).and_then(|s| s.find('\n')) {
            Some(k) => start += k + 1,
            None => break,
        }
    }
    let mut at = (start + column.saturating_sub(1)).min(text.len());
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    at
}

/// The one rule for answers cut off, in Repair text: when the program's last line is an
/// unfinished call and the answer ends there (`at_end`), that call is dropped whole, as a
/// JSON step cut anywhere is, and the [`FixKind::Truncated`] fix quotes it. Returns the new
/// end of the program text.
fn drop_cut_call(raw: &str, start: usize, end: usize, at_end: bool, fixes: &mut Fixes) -> usize {
    if !at_end {
        return end;
    }
    let text = raw.get(start..end).unwrap_or("");
    let line_start = text.rfind('\n').map_or(start, |k| start + k + 1);
    let line = raw.get(line_start..end).unwrap_or("");
    if dsl::classify(line) != dsl::Line::BrokenCall || code_closes(line) {
        return end;
    }
    let (n, _) = line_col(raw, line_start);
    let kept = raw.get(start..line_start).unwrap_or("");
    let new_end = start + kept.trim_end_matches(lex::is_space).len();
    let line = line.trim_matches(lex::is_space);
    fixes.push_lossy(
        FixKind::Truncated,
        line_start,
        || snippet(line, LOST_CHARS),
        || {
            format!(
                "the answer was cut off: dropped the unfinished last call (line {n}), `{}`",
                snippet(line, LOST_CHARS)
            )
        },
    );
    new_end
}

/// Whether a broken call line has all its parentheses closed: then it is not cut off but
/// has text after the call (`retry_grasp(can) now`), which the parser should point at.
fn code_closes(line: &str) -> bool {
    let mut depth = 0i64;
    let mut in_str = false;
    let mut escaped = false;
    for c in line.chars() {
        if in_str {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_str = false;
            }
            continue;
        }
        match c {
            '"' => in_str = true,
            '(' => depth += 1,
            ')' => depth -= 1,
            _ => {}
        }
    }
    depth <= 0 && !in_str
}

fn dsl_program(
    raw: &str,
    cs: usize,
    ce: usize,
    fenced: bool,
    open_end: bool,
    fixes: &mut Fixes,
) -> Option<Extracted> {
    let (start, end) = if fenced {
        if !dsl::has_program_line(raw.get(cs..ce)?) {
            return None;
        }
        (cs, ce)
    } else {
        let block = dsl::find_block(raw, cs, ce)?;
        note_prose(fixes, cs, ce, block.start, block.end, "Repair lines");
        // Call lines outside the block are steps the model wrote that the program lacks:
        // each is a lossy repair, quoted so that the re-prompt can ask for it back.
        let more = block.dropped_count.saturating_sub(block.dropped.len());
        for &(s, e) in block.dropped.iter().chain(
            // Unlisted lines still count (the fixes summarise them), at the last position.
            std::iter::repeat_n(block.dropped.last().unwrap_or(&(cs, cs)), more),
        ) {
            let line = raw.get(s..e).unwrap_or("");
            let (n, _) = line_col(raw, s);
            let lost = || snippet(line, LOST_CHARS);
            fixes.push_lossy(FixKind::DroppedCall, s, lost, || {
                format!(
                    "left out line {n}, `{}`, which looks like a skill call but is separated \
                     from the program by prose",
                    snippet(line, LOST_CHARS)
                )
            });
        }
        (block.start, block.end)
    };
    let end = drop_cut_call(raw, start, end, open_end && end >= ce, fixes);
    let (text, map) = match dsl::normalize_quotes(raw, start, end, fixes) {
        Some(changed) => changed,
        None => (
            raw.get(start..end)?.to_string(),
            OffsetMap::starting_at(start, raw.len()),
        ),
    };
    Some(Extracted {
        text,
        form: Form::Dsl,
        fixes: std::mem::take(fixes).finish(raw.len()),
        offset: start,
        map,
    })
}
