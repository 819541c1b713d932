//! Image buffers (RGB, depth, instance ids) and their PNG encodings.
//!
//! Buffers are row-major, top row first, with no padding. PNG encoding is separate from
//! rendering so a caller that only needs pixels (a policy, a test) never pays for it.

use std::io::Cursor;

use super::RenderError;

/// An 8-bit sRGB image, 3 bytes per pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width · height · 3` bytes, R G B per pixel.
    pub data: Vec<u8>,
}

/// Z-depth in metres along the optical axis (not the distance along the ray), as `f32`.
/// Pixels that see only the background hold [`DepthImage::NO_HIT`] (0), the convention of
/// depth sensors and of 16-bit depth PNGs.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width · height` depths in metres.
    pub data: Vec<f32>,
}

/// Instance ids per pixel: 0 background, 1 table, 2 robot, 3 + i scene object i
/// (see [`super::InstanceMap`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SegImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width · height` instance ids.
    pub data: Vec<u16>,
}

impl RgbImage {
    /// An image filled with one colour.
    pub fn filled(width: u32, height: u32, rgb: [u8; 3]) -> RgbImage {
        let n = width as usize * height as usize;
        RgbImage {
            width,
            height,
            data: rgb.iter().copied().cycle().take(n * 3).collect(),
        }
    }

    /// The pixel at column `x`, row `y`. Panics outside the image, like slice indexing.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Set the pixel at column `x`, row `y`; outside the image does nothing.
    pub fn put(&mut self, x: i64, y: i64, rgb: [u8; 3]) {
        if x < 0 || y < 0 || x >= i64::from(self.width) || y >= i64::from(self.height) {
            return;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        self.data[i..i + 3].copy_from_slice(&rgb);
    }

    /// Encode as an 8-bit RGB PNG.
    pub fn to_png(&self) -> Result<Vec<u8>, RenderError> {
        encode(
            self.width,
            self.height,
            png::ColorType::Rgb,
            png::BitDepth::Eight,
            None,
            &self.data,
        )
    }

    /// Decode an 8-bit RGB or RGBA PNG (alpha dropped), e.g. a reference image.
    pub fn from_png(bytes: &[u8]) -> Result<RgbImage, RenderError> {
        let mut decoder = png::Decoder::new(Cursor::new(bytes));
        decoder.set_transformations(png::Transformations::EXPAND);
        let mut reader = decoder.read_info().map_err(png_error)?;
        let size = reader
            .output_buffer_size()
            .ok_or_else(|| RenderError::Png("image too large to decode".into()))?;
        let mut buf = vec![0; size];
        let info = reader.next_frame(&mut buf).map_err(png_error)?;
        if info.bit_depth != png::BitDepth::Eight {
            return Err(RenderError::Png(format!(
                "expected an 8-bit PNG, found {:?}",
                info.bit_depth
            )));
        }
        let channels = match info.color_type {
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            other => {
                return Err(RenderError::Png(format!(
                    "expected an RGB PNG, found {other:?}"
                )));
            }
        };
        let data = buf[..info.buffer_size()]
            .chunks_exact(channels)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        Ok(RgbImage {
            width: info.width,
            height: info.height,
            data,
        })
    }
}

impl DepthImage {
    /// The value of pixels that hit nothing.
    pub const NO_HIT: f32 = 0.0;

    /// Depth in metres at column `x`, row `y` (0 = background). Panics outside the image.
    pub fn at(&self, x: u32, y: u32) -> f32 {
        self.data[y as usize * self.width as usize + x as usize]
    }

    /// Encode as a 16-bit greyscale PNG in millimetres (rounded; 0 = background; depths
    /// beyond 65.535 m saturate), the format of most RGB-D datasets.
    pub fn to_png_mm(&self) -> Result<Vec<u8>, RenderError> {
        let bytes: Vec<u8> = self
            .data
            .iter()
            .flat_map(|&d| {
                let mm = (f64::from(d) * 1000.0).round().clamp(0.0, 65535.0) as u16;
                mm.to_be_bytes()
            })
            .collect();
        encode(
            self.width,
            self.height,
            png::ColorType::Grayscale,
            png::BitDepth::Sixteen,
            None,
            &bytes,
        )
    }
}

impl SegImage {
    /// Instance id at column `x`, row `y`. Panics outside the image.
    pub fn at(&self, x: u32, y: u32) -> u16 {
        self.data[y as usize * self.width as usize + x as usize]
    }

    /// Encode for people and tools at once: an indexed-colour PNG whose pixel *indices*
    /// are the instance ids and whose palette gives each id its colour (`palette[id]`).
    /// With more than 256 ids an indexed PNG cannot hold them, so the image is written as
    /// plain RGB in the palette colours instead.
    pub fn to_png(&self, palette: &[[u8; 3]]) -> Result<Vec<u8>, RenderError> {
        let max_id = self.data.iter().copied().max().unwrap_or(0) as usize;
        let colour = |id: u16| palette.get(id as usize).copied().unwrap_or([255, 255, 255]);
        if max_id < 256 && palette.len() <= 256 {
            let mut plte: Vec<u8> = palette.iter().flatten().copied().collect();
            // The palette must cover every index that occurs.
            while plte.len() < (max_id + 1) * 3 {
                plte.extend_from_slice(&[255, 255, 255]);
            }
            let indices: Vec<u8> = self.data.iter().map(|&id| id as u8).collect();
            encode(
                self.width,
                self.height,
                png::ColorType::Indexed,
                png::BitDepth::Eight,
                Some(plte),
                &indices,
            )
        } else {
            let rgb: Vec<u8> = self.data.iter().flat_map(|&id| colour(id)).collect();
            encode(
                self.width,
                self.height,
                png::ColorType::Rgb,
                png::BitDepth::Eight,
                None,
                &rgb,
            )
        }
    }
}

fn encode(
    width: u32,
    height: u32,
    color: png::ColorType,
    depth: png::BitDepth,
    palette: Option<Vec<u8>>,
    data: &[u8],
) -> Result<Vec<u8>, RenderError> {
    let mut out = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut out, width, height);
        encoder.set_color(color);
        encoder.set_depth(depth);
        if let Some(p) = palette {
            encoder.set_palette(p);
        }
        let mut writer = encoder.write_header().map_err(png_error)?;
        writer.write_image_data(data).map_err(png_error)?;
        writer.finish().map_err(png_error)?;
    }
    Ok(out)
}

fn png_error(e: impl std::fmt::Display) -> RenderError {
    RenderError::Png(e.to_string())
}

/// Compare two images as the snapshot tests do: the fraction of pixels whose largest
/// channel difference exceeds `tolerance` (0–255). Images of different sizes differ
/// everywhere (1.0).
pub fn differing_fraction(a: &RgbImage, b: &RgbImage, tolerance: u8) -> f64 {
    if a.width != b.width || a.height != b.height || a.data.is_empty() {
        return 1.0;
    }
    let differing = a
        .data
        .chunks_exact(3)
        .zip(b.data.chunks_exact(3))
        .filter(|(p, q)| {
            p.iter()
                .zip(q.iter())
                .any(|(x, y)| x.abs_diff(*y) > tolerance)
        })
        .count();
    differing as f64 / (a.width as f64 * a.height as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgb_png_round_trip() {
        let mut img = RgbImage::filled(5, 3, [10, 20, 30]);
        img.put(4, 2, [255, 0, 7]);
        img.put(9, 9, [1, 1, 1]);
        let back = RgbImage::from_png(&img.to_png().unwrap()).unwrap();
        assert_eq!(back, img);
        assert_eq!(differing_fraction(&img, &back, 0), 0.0);
    }

    #[test]
    fn depth_png_is_16_bit_millimetres() {
        let d = DepthImage {
            width: 2,
            height: 1,
            data: vec![1.2345, 0.0],
        };
        let bytes = d.to_png_mm().unwrap();
        let mut reader = png::Decoder::new(Cursor::new(&bytes[..]))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.bit_depth, png::BitDepth::Sixteen);
        assert_eq!(u16::from_be_bytes([buf[0], buf[1]]), 1235);
        assert_eq!(u16::from_be_bytes([buf[2], buf[3]]), 0);
    }

    #[test]
    fn seg_png_indices_are_ids() {
        let s = SegImage {
            width: 3,
            height: 1,
            data: vec![0, 1, 4],
        };
        let bytes = s.to_png(&[[0, 0, 0], [9, 9, 9]]).unwrap();
        let mut reader = png::Decoder::new(Cursor::new(&bytes[..]))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Indexed);
        assert_eq!(&buf[..3], &[0, 1, 4]);
    }
}
