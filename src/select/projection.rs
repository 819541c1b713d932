//! Principal component analysis to two dimensions, for plotting latents.
//!
//! The latents are thousands of rows of hundreds or thousands of dimensions, so the
//! covariance matrix (dim × dim) is never formed: a block of four vectors is iterated through
//! XᵀX (subspace iteration, Rayleigh–Ritz on the block), which costs one pass over the rows
//! per iteration and converges quickly when the top two variances stand apart from the rest.
//! The rows are centred on the fly, not copied. Sequential and seeded, so the same rows
//! give the same coordinates, bit for bit, on every machine.

use miette::Diagnostic;
use thiserror::Error;

use crate::rng::SplitMix64;

/// Vectors iterated together: the two wanted plus two that absorb the next components, so
/// the wanted ones converge at the rate of the gap to the fifth variance, not the third.
const BLOCK: usize = 4;
/// Enough for the wanted axes to converge unless the second and fifth variances are within
/// a few percent of each other, where the plot looks the same whichever way it turns.
const MAX_ITERATIONS: usize = 300;
/// Residual ‖XᵀXv − λv‖ relative to the largest variance at which an axis is converged: far
/// below what a plot shows, and the variances (hence the shares) are then exact to ~1e-12.
const TOLERANCE: f64 = 1e-7;

/// Rows projected onto their first two principal axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Projection2d {
    /// Each row's coordinates on the first and second axis (centred on the rows' mean).
    pub points: Vec<[f64; 2]>,
    /// The share of the total variance each axis explains, in [0, 1].
    pub explained: [f64; 2],
}

/// Rows that cannot be projected.
#[derive(Debug, Error, Diagnostic, PartialEq)]
pub enum ProjectionError {
    /// The row length is 0, or the data is not a whole number of rows.
    #[error("{len} values are not rows of {dim} values each")]
    #[diagnostic(code(select::projection::shape))]
    Shape {
        /// Values given.
        len: usize,
        /// Values per row.
        dim: usize,
    },
    /// Fewer than two rows have no variance to project.
    #[error("a projection needs at least 2 rows, got {rows}")]
    #[diagnostic(code(select::projection::too_few_rows))]
    TooFewRows {
        /// Rows given.
        rows: usize,
    },
    /// A value is NaN or infinite.
    #[error("row {row}, column {column} is {value}, not a finite number")]
    #[diagnostic(code(select::projection::not_finite))]
    NotFinite {
        /// Its row (from 0).
        row: usize,
        /// Its column (from 0).
        column: usize,
        /// The value.
        value: f32,
    },
    /// Every row is the same, so there is no direction to project on.
    #[error("all {rows} rows are identical: there is no variance to project")]
    #[diagnostic(code(select::projection::zero_variance))]
    ZeroVariance {
        /// Rows given.
        rows: usize,
    },
}

/// Project `rows` (row-major, `dim` values each) onto their first two principal axes.
///
/// Each axis's sign is fixed so its largest component is positive. With `dim == 1`, or
/// when all rows lie on a line, the second coordinate is 0 and explains nothing.
pub fn pca_2d(rows: &[f32], dim: usize) -> Result<Projection2d, ProjectionError> {
    if dim == 0 || !rows.len().is_multiple_of(dim) {
        return Err(ProjectionError::Shape {
            len: rows.len(),
            dim,
        });
    }
    let n = rows.len() / dim;
    if n < 2 {
        return Err(ProjectionError::TooFewRows { rows: n });
    }
    if let Some(i) = rows.iter().position(|v| !v.is_finite()) {
        return Err(ProjectionError::NotFinite {
            row: i / dim,
            column: i % dim,
            value: rows[i],
        });
    }
    let data = Centred::new(rows, dim);
    let total = data.total_variance();
    if total <= 0.0 {
        return Err(ProjectionError::ZeroVariance { rows: n });
    }
    let k = BLOCK.min(dim);
    let mut rng = SplitMix64::new(0x5ca1_ab1e);
    let mut q: Vec<Vec<f64>> = (0..k)
        .map(|_| (0..dim).map(|_| rng.uniform(-1.0, 1.0)).collect())
        .collect();
    orthonormalise(&mut q, &mut rng);
    let mut axes = Vec::new();
    let mut values = Vec::new();
    for _ in 0..MAX_ITERATIONS {
        // z = XᵀX q, b = qᵀ z (the block's Rayleigh quotient), then its eigenvectors.
        let z = data.gram_times(&q);
        let mut b = vec![vec![0.0; k]; k];
        for i in 0..k {
            for j in 0..k {
                b[i][j] = 0.5 * (dot(&q[i], &z[j]) + dot(&q[j], &z[i]));
            }
        }
        let (lambda, w) = symmetric_eigen(b);
        let combine = |basis: &[Vec<f64>], col: usize| -> Vec<f64> {
            let mut out = vec![0.0; dim];
            for (vec, weight) in basis.iter().zip(w.iter().map(|row| row[col])) {
                for (o, x) in out.iter_mut().zip(vec) {
                    *o += weight * x;
                }
            }
            out
        };
        let ritz: Vec<Vec<f64>> = (0..k).map(|c| combine(&q, c)).collect();
        let images: Vec<Vec<f64>> = (0..k).map(|c| combine(&z, c)).collect();
        let scale = lambda[0].max(f64::MIN_POSITIVE);
        let converged = (0..k.min(2)).all(|c| {
            let residual: f64 = images[c]
                .iter()
                .zip(&ritz[c])
                .map(|(a, v)| (a - lambda[c] * v).powi(2))
                .sum::<f64>()
                .sqrt();
            residual <= TOLERANCE * scale
        });
        axes = ritz;
        values = lambda;
        if converged {
            break;
        }
        q = images;
        orthonormalise(&mut q, &mut rng);
    }
    for axis in &mut axes {
        let largest = axis
            .iter()
            .copied()
            .fold(0.0f64, |m, x| if x.abs() > m.abs() { x } else { m });
        if largest < 0.0 {
            axis.iter_mut().for_each(|x| *x = -*x);
        }
    }
    let second = axes.get(1);
    let points = (0..n)
        .map(|i| {
            let x = data.row_dot(i, &axes[0]);
            let y = second.map_or(0.0, |v| data.row_dot(i, v));
            [x, y]
        })
        .collect();
    let share = |v: f64| (v / total).clamp(0.0, 1.0);
    Ok(Projection2d {
        points,
        explained: [share(values[0]), values.get(1).map_or(0.0, |&v| share(v))],
    })
}

/// The rows and their column means; products are taken with the rows centred.
struct Centred<'a> {
    rows: &'a [f32],
    dim: usize,
    mean: Vec<f64>,
}

impl<'a> Centred<'a> {
    fn new(rows: &'a [f32], dim: usize) -> Self {
        let n = rows.len() / dim;
        let mut mean = vec![0.0; dim];
        for row in rows.chunks_exact(dim) {
            for (m, &x) in mean.iter_mut().zip(row) {
                *m += f64::from(x);
            }
        }
        mean.iter_mut().for_each(|m| *m /= n as f64);
        Centred { rows, dim, mean }
    }

    /// The sum of squared distances to the mean: the trace of XᵀX.
    fn total_variance(&self) -> f64 {
        self.rows
            .chunks_exact(self.dim)
            .flat_map(|row| row.iter().zip(&self.mean))
            .map(|(&x, m)| (f64::from(x) - m).powi(2))
            .sum()
    }

    /// (row i − mean) · v.
    fn row_dot(&self, i: usize, v: &[f64]) -> f64 {
        let row = &self.rows[i * self.dim..(i + 1) * self.dim];
        row.iter()
            .zip(&self.mean)
            .zip(v)
            .map(|((&x, m), v)| (f64::from(x) - m) * v)
            .sum()
    }

    /// XᵀX v for each v of `block`, with X the centred rows, in one pass over the rows (each
    /// row is centred once, then used for every v).
    fn gram_times(&self, block: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let mut out = vec![vec![0.0; self.dim]; block.len()];
        let mut centred = vec![0.0; self.dim];
        for row in self.rows.chunks_exact(self.dim) {
            for ((c, &x), m) in centred.iter_mut().zip(row).zip(&self.mean) {
                *c = f64::from(x) - m;
            }
            for (v, o) in block.iter().zip(out.iter_mut()) {
                let s = dot(&centred, v);
                for (o, c) in o.iter_mut().zip(&centred) {
                    *o += s * c;
                }
            }
        }
        out
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Gram–Schmidt (twice, for accuracy); a vector that vanishes (the rows span fewer
/// directions than the block) is replaced by a fresh random one.
fn orthonormalise(vs: &mut [Vec<f64>], rng: &mut SplitMix64) {
    for i in 0..vs.len() {
        for _attempt in 0..8 {
            let before = dot(&vs[i], &vs[i]).sqrt();
            for _ in 0..2 {
                for j in 0..i {
                    let p = dot(&vs[i], &vs[j]);
                    let (head, tail) = vs.split_at_mut(i);
                    for (x, y) in tail[0].iter_mut().zip(&head[j]) {
                        *x -= p * y;
                    }
                }
            }
            let norm = dot(&vs[i], &vs[i]).sqrt();
            if norm > 1e-10 * before.max(f64::MIN_POSITIVE) && norm > 0.0 {
                vs[i].iter_mut().for_each(|x| *x /= norm);
                break;
            }
            vs[i].iter_mut().for_each(|x| *x = rng.uniform(-1.0, 1.0));
        }
    }
}

/// Eigenvalues (descending) and eigenvectors (as columns of the returned matrix) of a small
/// symmetric matrix, by cyclic Jacobi rotations.
fn symmetric_eigen(mut a: Vec<Vec<f64>>) -> (Vec<f64>, Vec<Vec<f64>>) {
    let k = a.len();
    let mut v: Vec<Vec<f64>> = (0..k)
        .map(|i| (0..k).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
        .collect();
    for _sweep in 0..64 {
        let off: f64 = (0..k)
            .flat_map(|i| (0..k).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        let norm: f64 = a.iter().flatten().map(|x| x * x).sum();
        if off <= 1e-30 * norm.max(f64::MIN_POSITIVE) {
            break;
        }
        for p in 0..k {
            for r in p + 1..k {
                if a[p][r] == 0.0 {
                    continue;
                }
                let theta = (a[r][r] - a[p][p]) / (2.0 * a[p][r]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (x, y) = (row[p], row[r]);
                    row[p] = c * x - s * y;
                    row[r] = s * x + c * y;
                }
                let (head, tail) = a.split_at_mut(r);
                for (x, y) in head[p].iter_mut().zip(tail[0].iter_mut()) {
                    let (xp, yr) = (*x, *y);
                    *x = c * xp - s * yr;
                    *y = s * xp + c * yr;
                }
                for row in v.iter_mut() {
                    let (x, y) = (row[p], row[r]);
                    row[p] = c * x - s * y;
                    row[r] = s * x + c * y;
                }
            }
        }
    }
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&i, &j| a[j][j].total_cmp(&a[i][i]).then(i.cmp(&j)));
    let values = order.iter().map(|&i| a[i][i]).collect();
    let vectors = (0..k)
        .map(|row| order.iter().map(|&col| v[row][col]).collect())
        .collect();
    (values, vectors)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn a_cross_projects_onto_its_arms() {
        // Arms of length 3 along x and 1 along y, offset: variances 18 and 2 of 20.
        let rows: Vec<f32> = [
            [3.0, 0.0, 0.0],
            [-3.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
        ]
        .iter()
        .flat_map(|r| r.iter().map(|x| x + 5.0))
        .collect();
        let p = pca_2d(&rows, 3).unwrap();
        assert!(close(p.explained[0], 0.9, 1e-9), "{:?}", p.explained);
        assert!(close(p.explained[1], 0.1, 1e-9), "{:?}", p.explained);
        let expected = [[3.0, 0.0], [-3.0, 0.0], [0.0, 1.0], [0.0, -1.0]];
        for (got, want) in p.points.iter().zip(expected) {
            assert!(
                close(got[0], want[0], 1e-6) && close(got[1], want[1], 1e-6),
                "{:?}",
                p.points
            );
        }
    }

    #[test]
    fn it_agrees_with_the_full_covariance_eigendecomposition() {
        let (n, dim) = (300, 12);
        let mut rng = SplitMix64::new(3);
        // Independent columns with decreasing spread, then mixed by a fixed rotation-ish map.
        let raw: Vec<f64> = (0..n * dim)
            .map(|i| rng.uniform(-1.0, 1.0) * (1.0 + (dim - i % dim) as f64))
            .collect();
        let mix: Vec<f64> = (0..dim * dim).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let rows: Vec<f32> = (0..n)
            .flat_map(|r| {
                let raw = &raw;
                let mix = &mix;
                (0..dim).map(move |c| {
                    (0..dim)
                        .map(|j| raw[r * dim + j] * mix[j * dim + c])
                        .sum::<f64>() as f32
                })
            })
            .collect();
        let data = Centred::new(&rows, dim);
        let identity: Vec<Vec<f64>> = (0..dim)
            .map(|c| (0..dim).map(|r| f64::from(u8::from(r == c))).collect())
            .collect();
        let cov = data.gram_times(&identity);
        let (values, _) = symmetric_eigen(cov);
        let total: f64 = values.iter().sum();
        let p = pca_2d(&rows, dim).unwrap();
        assert!(close(total, data.total_variance(), 1e-6 * total));
        assert!(
            close(p.explained[0], values[0] / total, 1e-9),
            "{:?} {values:?}",
            p.explained
        );
        assert!(
            close(p.explained[1], values[1] / total, 1e-9),
            "{:?} {values:?}",
            p.explained
        );
        // The coordinates' variances are the top two eigenvalues.
        let var = |axis: usize| p.points.iter().map(|q| q[axis] * q[axis]).sum::<f64>();
        assert!(close(var(0), values[0], 1e-6 * values[0]));
        assert!(close(var(1), values[1], 1e-6 * values[0]));
        assert_eq!(pca_2d(&rows, dim).unwrap(), p, "deterministic");
    }

    #[test]
    fn collinear_rows_and_one_column_leave_the_second_axis_empty() {
        let rows = [0.0f32, 0.0, 1.0, 2.0, 2.0, 4.0, 3.0, 6.0];
        let p = pca_2d(&rows, 2).unwrap();
        assert!(
            close(p.explained[0], 1.0, 1e-9) && p.explained[1] < 1e-9,
            "{p:?}"
        );
        assert!(p.points.iter().all(|q| q[1].abs() < 1e-6), "{p:?}");
        let p = pca_2d(&[1.0, 2.0, 4.0], 1).unwrap();
        assert_eq!(p.explained, [1.0, 0.0]);
        let xs: Vec<f64> = p.points.iter().map(|q| q[0]).collect();
        assert!(
            close(xs[0], -4.0 / 3.0, 1e-9) && close(xs[2], 5.0 / 3.0, 1e-9),
            "{xs:?}"
        );
        // Two rows in many dimensions: rank 1, still fine.
        let p = pca_2d(&[0.0, 1.0, 2.0, 3.0, 1.0, 1.0, 1.0, 1.0], 4).unwrap();
        assert!(close(p.explained[0], 1.0, 1e-9), "{p:?}");
    }

    #[test]
    fn bad_input_is_a_clear_error() {
        assert_eq!(
            pca_2d(&[1.0, 2.0], 2),
            Err(ProjectionError::TooFewRows { rows: 1 })
        );
        assert_eq!(pca_2d(&[], 3), Err(ProjectionError::TooFewRows { rows: 0 }));
        assert_eq!(
            pca_2d(&[1.0, 2.0, 3.0], 2),
            Err(ProjectionError::Shape { len: 3, dim: 2 })
        );
        assert_eq!(
            pca_2d(&[1.0], 0),
            Err(ProjectionError::Shape { len: 1, dim: 0 })
        );
        let err = pca_2d(&[1.0, 2.0, 3.0, f32::NAN], 2).unwrap_err();
        assert!(
            matches!(
                err,
                ProjectionError::NotFinite {
                    row: 1,
                    column: 1,
                    ..
                }
            ),
            "{err}"
        );
        assert_eq!(
            err.to_string(),
            "row 1, column 1 is NaN, not a finite number"
        );
        assert!(matches!(
            pca_2d(&[f32::INFINITY, 0.0, 1.0, 1.0], 2),
            Err(ProjectionError::NotFinite {
                row: 0,
                column: 0,
                ..
            })
        ));
        assert_eq!(
            pca_2d(&[1.5, 2.0, 1.5, 2.0, 1.5, 2.0], 2),
            Err(ProjectionError::ZeroVariance { rows: 3 })
        );
    }
}
