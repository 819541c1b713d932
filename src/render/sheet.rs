//! Contact sheets: frames in a grid, each with its caption underneath, as one image.
//!
//! Used to look at a run (or a campaign) at a glance; captions are drawn with the built-in
//! [`super::font`], so no font files are needed.

use super::RenderError;
use super::font::{ADVANCE, LINE_HEIGHT, draw_text, text_width};
use super::image::RgbImage;

/// Largest contact sheet side in pixels.
pub const MAX_SHEET_SIDE: u32 = 16384;

/// Layout of a contact sheet.
#[derive(Debug, Clone, PartialEq)]
pub struct SheetOptions {
    /// Frames per row; `None` picks a near-square grid (⌈√n⌉ columns).
    pub columns: Option<u32>,
    /// Font scale: each font pixel becomes `scale × scale` pixels.
    pub scale: u32,
    /// Caption lines under each frame; longer captions are wrapped, then cut with `...`.
    pub caption_lines: u32,
    /// Space around each cell, pixels.
    pub padding: u32,
    /// Sheet colour.
    pub background: [u8; 3],
    /// Caption colour.
    pub text: [u8; 3],
}

impl Default for SheetOptions {
    fn default() -> Self {
        SheetOptions {
            columns: None,
            scale: 1,
            caption_lines: 2,
            padding: 4,
            background: [255, 255, 255],
            text: [20, 20, 20],
        }
    }
}

/// Compose `frames` (image, caption) into a grid, in order, row by row. Frames of
/// different sizes are centred in cells as large as the largest.
pub fn contact_sheet(
    frames: &[(&RgbImage, &str)],
    options: &SheetOptions,
) -> Result<RgbImage, RenderError> {
    if frames.is_empty() {
        return Err(RenderError::EmptySheet);
    }
    for (k, (frame, _)) in frames.iter().enumerate() {
        if frame.data.len() as u64 != u64::from(frame.width) * u64::from(frame.height) * 3 {
            return Err(RenderError::BadBuffer {
                what: format!("frame {k}"),
                width: frame.width,
                height: frame.height,
                len: frame.data.len(),
            });
        }
    }
    let frame_w = frames.iter().map(|(f, _)| f.width).max().unwrap_or(0);
    let frame_h = frames.iter().map(|(f, _)| f.height).max().unwrap_or(0);
    let Layout {
        columns,
        cell_w,
        cell_h,
        width,
        height,
    } = layout(frames.len(), frame_w, frame_h, options)?;
    let scale = options.scale.clamp(1, 16);
    let chars_per_line = (frame_w / (ADVANCE * scale)).max(1) as usize;
    let pad = u64::from(options.padding);
    let mut sheet = RgbImage::filled(width as u32, height as u32, options.background);
    for (k, (frame, caption)) in frames.iter().enumerate() {
        let (col, row) = (k as u64 % columns, k as u64 / columns);
        let x0 = col * cell_w + pad + (u64::from(frame_w) - u64::from(frame.width)) / 2;
        let y0 = row * cell_h + pad;
        for y in 0..frame.height {
            let src = (y as usize * frame.width as usize) * 3;
            let dst = (((y0 + u64::from(y)) * width + x0) * 3) as usize;
            let len = frame.width as usize * 3;
            sheet.data[dst..dst + len].copy_from_slice(&frame.data[src..src + len]);
        }
        let text_y = y0 + u64::from(frame_h) + u64::from(scale * 2);
        for (i, line) in wrap(caption, chars_per_line, options.caption_lines as usize)
            .iter()
            .enumerate()
        {
            draw_text(
                &mut sheet,
                (col * cell_w + pad) as i64,
                (text_y + i as u64 * u64::from(LINE_HEIGHT * scale)) as i64,
                line,
                scale,
                options.text,
            );
        }
    }
    Ok(sheet)
}

/// The size of the sheet `count` frames of at most `frame_w` × `frame_h` pixels would make,
/// or why it cannot be made (none, or larger than [`MAX_SHEET_SIDE`]): to check before the
/// frames exist.
pub fn sheet_size(
    count: usize,
    frame_w: u32,
    frame_h: u32,
    options: &SheetOptions,
) -> Result<(u32, u32), RenderError> {
    let l = layout(count, frame_w, frame_h, options)?;
    // `layout` bounds both sides by MAX_SHEET_SIDE, a u32.
    Ok((l.width as u32, l.height as u32))
}

/// Grid of a sheet, pixels.
struct Layout {
    columns: u64,
    cell_w: u64,
    cell_h: u64,
    width: u64,
    height: u64,
}

fn layout(
    count: usize,
    frame_w: u32,
    frame_h: u32,
    options: &SheetOptions,
) -> Result<Layout, RenderError> {
    if count == 0 {
        return Err(RenderError::EmptySheet);
    }
    let n = count as u64;
    let columns = u64::from(
        options
            .columns
            .unwrap_or_else(|| (n as f64).sqrt().ceil() as u32)
            .max(1),
    )
    .min(n);
    let rows = n.div_ceil(columns);
    let scale = options.scale.clamp(1, 16);
    let caption_h = options.caption_lines * LINE_HEIGHT * scale;
    let pad = u64::from(options.padding);
    let cell_w = u64::from(frame_w).max(u64::from(text_width("...", scale))) + 2 * pad;
    let cell_h = u64::from(frame_h) + u64::from(caption_h) + 2 * pad + u64::from(scale * 2);
    let (width, height) = (columns * cell_w, rows * cell_h);
    if width > u64::from(MAX_SHEET_SIDE) || height > u64::from(MAX_SHEET_SIDE) {
        return Err(RenderError::SheetTooLarge {
            width,
            height,
            max: MAX_SHEET_SIDE,
        });
    }
    Ok(Layout {
        columns,
        cell_w,
        cell_h,
        width,
        height,
    })
}

/// Greedy word wrap to `width` characters and at most `lines` lines; words longer than a
/// line are split, and text that does not fit ends in `...`.
fn wrap(text: &str, width: usize, lines: usize) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    let mut current = String::new();
    for word in text.split_whitespace() {
        let mut word: Vec<char> = word.chars().collect();
        loop {
            let used = current.chars().count();
            let sep = usize::from(used > 0);
            if used + sep + word.len() <= width {
                if sep == 1 {
                    current.push(' ');
                }
                current.extend(word.iter());
                break;
            }
            if used > 0 {
                out.push(std::mem::take(&mut current));
                continue;
            }
            let rest = word.split_off(width);
            out.push(word.iter().collect());
            word = rest;
        }
    }
    if !current.is_empty() {
        out.push(current);
    }
    if out.len() > lines {
        out.truncate(lines);
        if let Some(last) = out.last_mut() {
            let keep = width.saturating_sub(3);
            *last = last.chars().take(keep).collect::<String>() + "...";
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps_words_splits_long_ones_and_ellipsizes() {
        assert_eq!(
            wrap("put the can on the plate", 10, 3),
            ["put the", "can on the", "plate"]
        );
        assert_eq!(wrap("abcdefghijkl", 5, 3), ["abcde", "fghij", "kl"]);
        assert_eq!(wrap("one two three four", 7, 2), ["one two", "thre..."]);
        assert!(wrap("", 5, 2).is_empty());
    }

    #[test]
    fn grid_size_and_frames_in_place() {
        let a = RgbImage::filled(30, 20, [200, 0, 0]);
        let b = RgbImage::filled(20, 20, [0, 0, 200]);
        let sheet = contact_sheet(
            &[(&a, "first"), (&b, "second"), (&a, "third")],
            &SheetOptions::default(),
        )
        .unwrap();
        // ⌈√3⌉ = 2 columns, 2 rows.
        let cell_w = 30 + 8;
        let cell_h = 20 + 18 + 8 + 2;
        assert_eq!((sheet.width, sheet.height), (2 * cell_w, 2 * cell_h));
        assert_eq!(sheet.pixel(4, 4), [200, 0, 0]);
        assert_eq!(
            sheet.pixel(cell_w + 4 + 5, 4),
            [0, 0, 200],
            "narrow frame centred"
        );
        // Caption ink under the first frame.
        let ink = (0..cell_w)
            .flat_map(|x| (26..40).map(move |y| (x, y)))
            .filter(|&(x, y)| sheet.pixel(x, y) == [20, 20, 20])
            .count();
        assert!(ink > 10);
        assert!(matches!(
            contact_sheet(&[], &SheetOptions::default()),
            Err(RenderError::EmptySheet)
        ));
        let broken = RgbImage {
            width: 10,
            height: 10,
            data: vec![0; 5],
        };
        assert!(matches!(
            contact_sheet(&[(&broken, "x")], &SheetOptions::default()),
            Err(RenderError::BadBuffer { .. })
        ));
    }
}
