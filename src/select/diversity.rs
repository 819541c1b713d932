//! The diversity-only baseline: farthest-point sampling in latent space.
//!
//! The first pick is the candidate farthest (in cosine distance) from the
//! mean direction of the pool, its most atypical member; each next pick is
//! the candidate whose distance to its nearest earlier pick is largest (ties:
//! lower row). U is ignored. Each step is one pass of dot products over the
//! pool, done on the stored rows (no normalised copy of the pool is made).

use std::ops::Range;

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use super::error::SelectError;
use super::features::{CheckedFeatures, join};
use super::strategy::{Context, Pick, Stage};

pub(crate) fn select(ctx: &Context<'_, '_>) -> Result<Vec<Pick>, SelectError> {
    let candidates = ctx.candidates;
    let n = candidates.rows();
    let threads = ctx.knn.threads.get();
    let mean = mean_direction(candidates);
    let first = match mean {
        Some(direction) => argmin(&similarities(candidates, &direction, threads)),
        // Directions that cancel exactly leave no "atypical" member: start at row 0.
        None => 0,
    };
    let mut nearest = vec![f64::INFINITY; n];
    let mut chosen = vec![false; n];
    let mut picks = Vec::with_capacity(ctx.budget);
    let mut next = first;
    let mut query = Vec::new();
    for step in 0..ctx.budget {
        let redundancy = (step > 0).then_some(nearest[next]);
        picks.push(ctx.pick(next, redundancy, Stage::FarthestPoint));
        chosen[next] = true;
        if step + 1 == ctx.budget {
            break;
        }
        candidates.normalized_block(next..next + 1, &mut query);
        for (d, s) in nearest
            .iter_mut()
            .zip(similarities(candidates, &query, threads))
        {
            *d = d.min((1.0 - f64::from(s)).clamp(0.0, 2.0));
        }
        next = (0..n)
            .filter(|&i| !chosen[i])
            .fold(None, |best: Option<usize>, i| match best {
                Some(b) if nearest[b] >= nearest[i] => Some(b),
                _ => Some(i),
            })
            .unwrap_or(0);
    }
    Ok(picks)
}

/// The normalised mean of the normalised rows; `None` if it is the zero vector.
fn mean_direction(candidates: &CheckedFeatures<'_>) -> Option<Vec<f32>> {
    let dim = candidates.dim();
    let mut sum = vec![0f64; dim];
    let mut block = Vec::new();
    for start in (0..candidates.rows()).step_by(BLOCK) {
        let end = (start + BLOCK).min(candidates.rows());
        candidates.normalized_block(start..end, &mut block);
        for row in block.chunks_exact(dim) {
            sum.iter_mut()
                .zip(row)
                .for_each(|(s, &v)| *s += f64::from(v));
        }
    }
    let norm = sum.iter().map(|v| v * v).sum::<f64>().sqrt();
    (norm > 0.0).then(|| sum.iter().map(|&v| (v / norm) as f32).collect())
}

const BLOCK: usize = 1024;

/// Cosine similarity of every row of `candidates` to the unit vector `query`.
fn similarities(candidates: &CheckedFeatures<'_>, query: &[f32], threads: usize) -> Vec<f32> {
    let n = candidates.rows();
    let chunk = n.div_ceil(threads.max(1)).max(1);
    let parts: Vec<Vec<f32>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..n)
            .step_by(chunk)
            .map(|start| {
                scope.spawn(move || dots(candidates, query, start..(start + chunk).min(n)))
            })
            .collect();
        handles.into_iter().map(join).collect()
    });
    parts.concat()
}

fn dots(candidates: &CheckedFeatures<'_>, query: &[f32], rows: Range<usize>) -> Vec<f32> {
    let dim = candidates.dim();
    let q = MatRef::from_column_major_slice(query, dim, 1);
    let mut out = vec![0f32; rows.len()];
    let mut scratch = Vec::new();
    for start in rows.clone().step_by(BLOCK) {
        let end = (start + BLOCK).min(rows.end);
        let block = candidates.matrix().block_f32(start..end, &mut scratch);
        let a = MatRef::from_row_major_slice(block, end - start, dim);
        let dst = &mut out[start - rows.start..end - rows.start];
        matmul(
            MatMut::from_column_major_slice_mut(dst, end - start, 1),
            Accum::Replace,
            a,
            q,
            1.0f32,
            Par::Seq,
        );
        for (s, &inv) in dst.iter_mut().zip(&candidates.inv_norms()[start..end]) {
            *s *= inv;
        }
    }
    out
}

/// The first row with the smallest value.
fn argmin(values: &[f32]) -> usize {
    values
        .iter()
        .enumerate()
        .fold(
            (0, f32::INFINITY),
            |(bi, bv), (i, &v)| if v < bv { (i, v) } else { (bi, bv) },
        )
        .0
}
