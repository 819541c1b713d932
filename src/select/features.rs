//! Feature matrices: borrowed views over latents, and their validation.
//!
//! A [`FeatureMatrix`] is one row per sample over data in any of four float
//! types, borrowed from a memory map or from the caller's memory; nothing is
//! converted until a block of rows is needed, and then only that block.
//! [`FeatureMatrix::check`] turns it into [`CheckedFeatures`]: every row
//! finite, non-zero and of sane magnitude, with its inverse norm cached, which
//! is all the cosine search needs.

use std::num::NonZeroUsize;
use std::ops::Range;
use std::path::PathBuf;

use half::slice::HalfFloatSliceExt;
use half::{bf16, f16};

use super::error::SelectError;

/// The element data of a feature matrix, row-major.
#[derive(Debug, Clone, Copy)]
pub enum FeatureData<'a> {
    /// Single precision (used directly, without a copy).
    F32(&'a [f32]),
    /// Half precision (converted block by block).
    F16(&'a [f16]),
    /// bfloat16 (converted block by block).
    BF16(&'a [bf16]),
    /// Double precision (converted block by block).
    F64(&'a [f64]),
}

impl FeatureData<'_> {
    fn len(&self) -> usize {
        match self {
            FeatureData::F32(d) => d.len(),
            FeatureData::F16(d) => d.len(),
            FeatureData::BF16(d) => d.len(),
            FeatureData::F64(d) => d.len(),
        }
    }

    /// Write elements `range` as f32 into `out` (same length).
    fn convert(&self, range: Range<usize>, out: &mut [f32]) {
        match self {
            FeatureData::F32(d) => out.copy_from_slice(&d[range]),
            // The slice conversions detect F16C/SIMD once per call, not per value.
            FeatureData::F16(d) => d[range].convert_to_f32_slice(out),
            FeatureData::BF16(d) => d[range].convert_to_f32_slice(out),
            FeatureData::F64(d) => out
                .iter_mut()
                .zip(&d[range])
                .for_each(|(o, &v)| *o = v as f32),
        }
    }
}

/// One feature vector per sample (a policy latent), borrowed.
#[derive(Debug, Clone, Copy)]
pub struct FeatureMatrix<'a> {
    name: &'a str,
    rows: usize,
    dim: usize,
    data: FeatureData<'a>,
}

impl<'a> FeatureMatrix<'a> {
    /// A `rows × dim` view of `data`, where rows = `data.len() / dim`.
    /// `name` is how errors refer to it (a path when it came from a file).
    pub fn new(name: &'a str, dim: usize, data: FeatureData<'a>) -> Result<Self, SelectError> {
        let len = data.len();
        if dim == 0 || len == 0 || !len.is_multiple_of(dim) {
            return Err(SelectError::Array {
                path: PathBuf::from(name),
                problem: format!("{len} feature values do not form rows of {dim}"),
                help: Some("features are a non-empty [samples, dim] array".to_string()),
            });
        }
        Ok(FeatureMatrix {
            name,
            rows: len / dim,
            dim,
            data,
        })
    }

    /// A view of row-major f32 data with rows of `dim` values.
    pub fn from_f32(name: &'a str, dim: usize, data: &'a [f32]) -> Result<Self, SelectError> {
        Self::new(name, dim, FeatureData::F32(data))
    }

    /// How errors name this matrix.
    pub fn name(&self) -> &'a str {
        self.name
    }

    /// Number of samples.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Feature dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The underlying data.
    pub fn data(&self) -> FeatureData<'a> {
        self.data
    }

    /// Rows `rows` as row-major f32: borrowed when stored as f32, else converted into `scratch`.
    pub(crate) fn block_f32<'s>(&self, rows: Range<usize>, scratch: &'s mut Vec<f32>) -> &'s [f32]
    where
        'a: 's,
    {
        let range = rows.start * self.dim..rows.end * self.dim;
        match self.data {
            FeatureData::F32(d) => &d[range],
            other => {
                scratch.resize(range.len(), 0.0);
                other.convert(range, scratch);
                scratch
            }
        }
    }

    /// Validate every row and cache its inverse norm, using up to `threads` threads.
    ///
    /// Errors name the first bad row: non-finite values, an all-zero row (the
    /// cosine is undefined), or a norm beyond [`MAX_NORM`].
    pub fn check(self, threads: NonZeroUsize) -> Result<CheckedFeatures<'a>, SelectError> {
        let chunk = self.rows.div_ceil(threads.get()).max(1);
        let results: Vec<Result<Vec<f32>, SelectError>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..self.rows)
                .step_by(chunk)
                .map(|start| {
                    let end = (start + chunk).min(self.rows);
                    scope.spawn(move || self.inverse_norms(start..end))
                })
                .collect();
            handles.into_iter().map(join).collect()
        });
        let mut inv_norms = Vec::with_capacity(self.rows);
        // Chunks are in row order, so the first error is the first bad row.
        for part in results {
            inv_norms.extend(part?);
        }
        Ok(CheckedFeatures {
            matrix: self,
            inv_norms,
        })
    }

    fn inverse_norms(&self, rows: Range<usize>) -> Result<Vec<f32>, SelectError> {
        let mut scratch = Vec::new();
        let mut out = Vec::with_capacity(rows.len());
        const BLOCK: usize = 256;
        let mut start = rows.start;
        while start < rows.end {
            let end = (start + BLOCK).min(rows.end);
            let block = self.block_f32(start..end, &mut scratch);
            for (i, row) in block.chunks_exact(self.dim).enumerate() {
                out.push(self.inverse_norm(start + i, row)?);
            }
            start = end;
        }
        Ok(out)
    }

    fn inverse_norm(&self, index: usize, row: &[f32]) -> Result<f32, SelectError> {
        // f64 squares of f32 values cannot overflow, so the sum is finite
        // exactly when every value is.
        let mut lanes = [0f64; 8];
        let mut chunks = row.chunks_exact(8);
        for c in &mut chunks {
            for (lane, &v) in lanes.iter_mut().zip(c) {
                *lane += f64::from(v) * f64::from(v);
            }
        }
        let tail: f64 = chunks
            .remainder()
            .iter()
            .map(|&v| f64::from(v) * f64::from(v))
            .sum();
        let sum: f64 = lanes.iter().sum::<f64>() + tail;
        if !sum.is_finite() {
            let (column, value) = row
                .iter()
                .enumerate()
                .find(|(_, v)| !v.is_finite())
                .map_or((0, f64::NAN), |(c, &v)| (c, f64::from(v)));
            return Err(SelectError::NonFinite {
                name: self.name.to_string(),
                row: index,
                column,
                value,
            });
        }
        if sum == 0.0 {
            return Err(SelectError::ZeroRow {
                name: self.name.to_string(),
                row: index,
            });
        }
        let norm = sum.sqrt();
        if norm > MAX_NORM {
            return Err(SelectError::HugeRow {
                name: self.name.to_string(),
                row: index,
                norm,
            });
        }
        Ok((1.0 / norm) as f32)
    }
}

/// The largest row norm accepted. Dot products are taken against unit-length
/// queries, so partial sums stay below the reference row's norm; this bound
/// keeps them far from f32 overflow while excluding no real latent.
pub const MAX_NORM: f64 = 1e30;

/// Join a scoped thread, re-raising its panic (which would be a bug, not bad input).
pub(crate) fn join<T>(handle: std::thread::ScopedJoinHandle<'_, T>) -> T {
    match handle.join() {
        Ok(value) => value,
        Err(panic) => std::panic::resume_unwind(panic),
    }
}

/// A feature matrix whose rows are all valid for cosine distance.
#[derive(Debug, Clone)]
pub struct CheckedFeatures<'a> {
    matrix: FeatureMatrix<'a>,
    inv_norms: Vec<f32>,
}

impl<'a> CheckedFeatures<'a> {
    /// The validated matrix.
    pub fn matrix(&self) -> &FeatureMatrix<'a> {
        &self.matrix
    }

    /// Number of samples.
    pub fn rows(&self) -> usize {
        self.matrix.rows
    }

    /// Feature dimension.
    pub fn dim(&self) -> usize {
        self.matrix.dim
    }

    /// 1 / ‖row‖ for every row.
    pub fn inv_norms(&self) -> &[f32] {
        &self.inv_norms
    }

    /// Rows `rows`, each scaled to unit length, as row-major f32 into `out`.
    pub(crate) fn normalized_block(&self, rows: Range<usize>, out: &mut Vec<f32>) {
        let dim = self.matrix.dim;
        out.resize(rows.len() * dim, 0.0);
        let range = rows.start * dim..rows.end * dim;
        self.matrix.data.convert(range, out);
        for (row, &inv) in out.chunks_exact_mut(dim).zip(&self.inv_norms[rows]) {
            row.iter_mut().for_each(|v| *v *= inv);
        }
    }

    /// The given rows, unit length, gathered into a new row-major f32 buffer.
    pub(crate) fn gather_normalized(&self, rows: &[usize]) -> Vec<f32> {
        let dim = self.matrix.dim;
        let mut out = vec![0f32; rows.len() * dim];
        let mut one = Vec::new();
        for (dst, &r) in out.chunks_exact_mut(dim).zip(rows) {
            self.normalized_block(r..r + 1, &mut one);
            dst.copy_from_slice(&one);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn threads(n: usize) -> NonZeroUsize {
        NonZeroUsize::new(n).unwrap()
    }

    #[test]
    fn inverse_norms_are_cached() {
        let data = [3.0f32, 4.0, 0.0, 2.0, 2.0, 0.0];
        let m = FeatureMatrix::from_f32("x", 2, &data).unwrap();
        let c = m.check(threads(2)).unwrap();
        assert_eq!(c.inv_norms(), &[0.2, 0.5, 0.5]);
        let near = |a: &[f32], b: &[f32]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-7)
        };
        let mut out = Vec::new();
        c.normalized_block(0..1, &mut out);
        assert!(near(&out, &[0.6, 0.8]), "{out:?}");
        let gathered = c.gather_normalized(&[2, 0]);
        assert!(near(&gathered, &[1.0, 0.0, 0.6, 0.8]), "{gathered:?}");
    }

    #[test]
    fn bad_rows_are_named() {
        let data = [1.0f32, 0.0, 0.0, 0.0, f32::NAN, 1.0];
        let m = FeatureMatrix::from_f32("train.npy", 2, &data).unwrap();
        // Row 1 is zero and row 2 holds NaN: the first bad row is reported,
        // however the rows are split among threads.
        for t in 1..4 {
            let err = m.check(threads(t)).unwrap_err();
            assert!(matches!(err, SelectError::ZeroRow { row: 1, .. }), "{err}");
        }
        let data = [1.0f32, 0.0, 1.0, f32::INFINITY];
        let err = FeatureMatrix::from_f32("c.npy", 2, &data)
            .unwrap()
            .check(threads(1))
            .unwrap_err();
        assert!(
            matches!(
                err,
                SelectError::NonFinite {
                    row: 1,
                    column: 1,
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().starts_with("c.npy, row 1"), "{err}");
        let data = [1e31f32, 0.0];
        let err = FeatureMatrix::from_f32("c.npy", 2, &data)
            .unwrap()
            .check(threads(1))
            .unwrap_err();
        assert!(matches!(err, SelectError::HugeRow { row: 0, .. }), "{err}");
    }

    #[test]
    fn shapes_must_divide() {
        assert!(FeatureMatrix::from_f32("x", 3, &[1.0; 4]).is_err());
        assert!(FeatureMatrix::from_f32("x", 0, &[1.0; 4]).is_err());
        assert!(FeatureMatrix::from_f32("x", 2, &[]).is_err());
    }

    #[test]
    fn half_precision_converts_per_block() {
        let data: Vec<f16> = [1.0f32, 2.0, 2.0]
            .iter()
            .map(|&v| f16::from_f32(v))
            .collect();
        let m = FeatureMatrix::new("h", 3, FeatureData::F16(&data)).unwrap();
        let c = m.check(threads(1)).unwrap();
        assert!((c.inv_norms()[0] - 1.0 / 3.0).abs() < 1e-7);
        let mut scratch = Vec::new();
        assert_eq!(m.block_f32(0..1, &mut scratch), &[1.0, 2.0, 2.0]);
    }
}
