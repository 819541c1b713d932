//! The statistics LeRobot keeps per feature (`meta/stats.json`, and per episode in the
//! episode metadata): exact for the numbers, from a subsample of the frames for images.

use std::sync::Arc;

use arrow_array::ArrayRef;
use arrow_array::builder::{Float64Builder, Int64Builder, ListBuilder};
use arrow_schema::{DataType, Field};
use serde_json::{Value, json};

use super::STAT_NAMES;
use crate::export::dataset::{FeatureStats, quantile};
use crate::render::image::RgbImage;

/// Exact statistics of a scalar column kept as `f64` (the index columns: an `f32` would
/// round frame indices past 2²⁴).
#[derive(Debug, Clone, Default)]
pub(super) struct ScalarStats {
    values: Vec<f64>,
}

impl ScalarStats {
    pub(super) fn push(&mut self, v: f64) {
        self.values.push(v);
    }

    pub(super) fn stats(&self) -> Option<FeatureStats> {
        if self.values.is_empty() {
            return None;
        }
        let mut sorted = self.values.clone();
        sorted.sort_by(f64::total_cmp);
        let n = sorted.len() as f64;
        let mean = sorted.iter().sum::<f64>() / n;
        let var = sorted.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        let q = |p| vec![quantile(&sorted, p)];
        Some(FeatureStats {
            min: vec![sorted[0]],
            max: vec![sorted[sorted.len() - 1]],
            mean: vec![mean],
            std: vec![var.sqrt()],
            count: vec![sorted.len() as u64],
            q01: q(0.01),
            q10: q(0.10),
            q50: q(0.50),
            q90: q(0.90),
            q99: q(0.99),
        })
    }
}

/// The frames of an episode of `len` frames whose pixels enter the image statistics:
/// LeRobot's own schedule (`compute_stats.sample_indices`), evenly spaced, all of a short
/// episode, 100 up to ~460 frames, then `len^0.75`, at most 10 000.
pub(super) fn sample_frames(len: usize) -> Vec<usize> {
    if len == 0 {
        return Vec::new();
    }
    let min = len.min(100);
    let n = ((len as f64).powf(0.75) as usize).clamp(min, 10_000.max(min));
    if n == 1 {
        return vec![0];
    }
    // numpy.linspace's arithmetic, then numpy's rounding (half to even).
    let step = (len - 1) as f64 / (n - 1) as f64;
    (0..n)
        .map(|i| ((i as f64 * step).round_ties_even() as usize).min(len - 1))
        .collect()
}

/// Counts of each 8-bit value per RGB channel over sampled frames: exact statistics of the
/// sampled pixels in constant memory, mergeable across episodes.
#[derive(Debug, Clone)]
pub(super) struct PixelHistogram {
    counts: [[u64; 256]; 3],
    frames: u64,
}

impl Default for PixelHistogram {
    fn default() -> PixelHistogram {
        PixelHistogram {
            counts: [[0; 256]; 3],
            frames: 0,
        }
    }
}

impl PixelHistogram {
    /// Add a frame. Like LeRobot, frames of 300 pixels or more a side are strided down to
    /// about 150 first: the statistics barely move, the cost falls with the square.
    pub(super) fn add(&mut self, image: &RgbImage) {
        let (w, h) = (image.width as usize, image.height as usize);
        let step = if w.max(h) < 300 {
            1
        } else {
            (w.max(h) / 150).max(1)
        };
        for y in (0..h).step_by(step) {
            let row = &image.data[y * w * 3..(y + 1) * w * 3];
            for px in row.chunks_exact(3).step_by(step) {
                for (c, &v) in px.iter().enumerate() {
                    self.counts[c][v as usize] += 1;
                }
            }
        }
        self.frames += 1;
    }

    pub(super) fn merge(&mut self, other: &PixelHistogram) {
        for (mine, theirs) in self.counts.iter_mut().zip(&other.counts) {
            for (a, b) in mine.iter_mut().zip(theirs) {
                *a += b;
            }
        }
        self.frames += other.frames;
    }

    /// Per-channel statistics of the pixel values scaled to [0, 1]; `count` is the number of
    /// frames sampled, as LeRobot counts images.
    pub(super) fn stats(&self) -> Option<FeatureStats> {
        if self.frames == 0 {
            return None;
        }
        let mut s = FeatureStats::default();
        for counts in &self.counts {
            let n: u64 = counts.iter().sum();
            if n == 0 {
                return None;
            }
            let values = || {
                counts
                    .iter()
                    .enumerate()
                    .filter(|(_, c)| **c > 0)
                    .map(|(v, c)| (v as f64, *c as f64))
            };
            let mean = values().map(|(v, c)| v * c).sum::<f64>() / n as f64;
            let var = values().map(|(v, c)| c * (v - mean).powi(2)).sum::<f64>() / n as f64;
            let min = values().next().map_or(0.0, |(v, _)| v);
            let max = values().next_back().map_or(0.0, |(v, _)| v);
            // The value at a rank of the sorted pixels, without sorting them.
            let at = |rank: u64| {
                let mut seen = 0;
                for (v, &c) in counts.iter().enumerate() {
                    seen += c;
                    if seen > rank {
                        return v as f64;
                    }
                }
                max
            };
            // numpy's linear interpolation, as dataset::quantile does on sorted values.
            let q = |p: f64| {
                let pos = p * (n - 1) as f64;
                let lo = pos.floor() as u64;
                let (a, b) = (at(lo), at((lo + 1).min(n - 1)));
                (a + (b - a) * (pos - lo as f64)) / 255.0
            };
            s.min.push(min / 255.0);
            s.max.push(max / 255.0);
            s.mean.push(mean / 255.0);
            s.std.push(var.sqrt() / 255.0);
            s.count.push(self.frames);
            s.q01.push(q(0.01));
            s.q10.push(q(0.10));
            s.q50.push(q(0.50));
            s.q90.push(q(0.90));
            s.q99.push(q(0.99));
        }
        Some(s)
    }
}

/// One statistic of `s` by its `stats.json` name (`count` excluded).
fn stat<'a>(s: &'a FeatureStats, name: &str) -> &'a [f64] {
    match name {
        "min" => &s.min,
        "max" => &s.max,
        "mean" => &s.mean,
        "std" => &s.std,
        "q01" => &s.q01,
        "q10" => &s.q10,
        "q50" => &s.q50,
        "q90" => &s.q90,
        _ => &s.q99,
    }
}

/// LeRobot's count is one number for the whole feature, shaped `[1]`.
fn count(s: &FeatureStats) -> u64 {
    s.count.first().copied().unwrap_or(0)
}

/// A feature's statistics as `stats.json` holds them: vectors as lists, images per channel
/// shaped `[3][1][1]` (LeRobot's channel-first broadcast shape).
pub(super) fn to_json(s: &FeatureStats, image: bool) -> Value {
    let mut out = serde_json::Map::new();
    for name in STAT_NAMES {
        let value = if name == "count" {
            json!([count(s)])
        } else if image {
            json!(stat(s, name).iter().map(|v| [[*v]]).collect::<Vec<_>>())
        } else {
            json!(stat(s, name))
        };
        out.insert(name.to_string(), value);
    }
    Value::Object(out)
}

/// The arrow type of the per-episode column of one statistic: `list<double>` (images:
/// nested three deep, `[3][1][1]`), `list<int64>` for `count`, as pyarrow types the lists
/// LeRobot writes.
pub(super) fn column_type(name: &str, image: bool) -> DataType {
    let list = |t: DataType| DataType::List(Arc::new(Field::new_list_field(t, true)));
    if name == "count" {
        list(DataType::Int64)
    } else if image {
        list(list(list(DataType::Float64)))
    } else {
        list(DataType::Float64)
    }
}

/// The per-episode column of statistic `name` over the episodes' stats of one feature.
pub(super) fn column<'a>(
    name: &str,
    image: bool,
    rows: impl Iterator<Item = Option<&'a FeatureStats>>,
) -> ArrayRef {
    if name == "count" {
        let mut b = ListBuilder::new(Int64Builder::new());
        for s in rows {
            match s {
                Some(s) => {
                    b.values().append_value(count(s) as i64);
                    b.append(true);
                }
                None => b.append(false),
            }
        }
        Arc::new(b.finish())
    } else if image {
        let mut b = ListBuilder::new(ListBuilder::new(ListBuilder::new(Float64Builder::new())));
        for s in rows {
            match s {
                Some(s) => {
                    for &v in stat(s, name) {
                        let pixel = b.values().values();
                        pixel.values().append_value(v);
                        pixel.append(true);
                        b.values().append(true);
                    }
                    b.append(true);
                }
                None => b.append(false),
            }
        }
        Arc::new(b.finish())
    } else {
        let mut b = ListBuilder::new(Float64Builder::new());
        for s in rows {
            match s {
                Some(s) => {
                    b.values().append_slice(stat(s, name));
                    b.append(true);
                }
                None => b.append(false),
            }
        }
        Arc::new(b.finish())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sampling_schedule_is_lerobots() {
        assert_eq!(sample_frames(1), vec![0]);
        assert_eq!(sample_frames(5), vec![0, 1, 2, 3, 4]);
        assert_eq!(sample_frames(300).len(), 100);
        assert_eq!(sample_frames(1000).len(), 177);
        let s = sample_frames(1000);
        assert_eq!((s[0], s[176]), (0, 999));
    }

    #[test]
    fn pixel_statistics_are_exact() {
        let mut h = PixelHistogram::default();
        let mut img = RgbImage::filled(2, 2, [0, 255, 51]);
        img.put(0, 0, [255, 255, 51]);
        h.add(&img);
        let s = h.stats().unwrap();
        assert_eq!(s.min, vec![0.0, 1.0, 0.2]);
        assert_eq!(s.max, vec![1.0, 1.0, 0.2]);
        assert!((s.mean[0] - 0.25).abs() < 1e-12);
        assert!((s.std[0] - (0.1875f64).sqrt()).abs() < 1e-12);
        // numpy: np.quantile([0, 0, 0, 1], 0.9) = 0.7
        assert!((s.q90[0] - 0.7).abs() < 1e-12);
        assert_eq!(s.count, vec![1, 1, 1]);
        let json = to_json(&s, true);
        assert_eq!(json["mean"][1], json!([[1.0]]));
        assert_eq!(json["count"], json!([1]));
    }
}
