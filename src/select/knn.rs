//! Exact cosine k-nearest-neighbour search by blocked matrix products.
//!
//! Queries are normalised block by block (a small copy); reference rows are
//! used in place (a memory-mapped f32 training set is never copied; f16/bf16
//! blocks are converted into a per-thread scratch). For each query block the
//! reference is cut into row blocks that worker threads pull from a shared
//! counter: a single-threaded GEMM (faer) gives `Q̂ · Rᵀ`, each column is scaled
//! by the reference row's inverse norm, and each query row keeps its best k
//! in a bounded heap, so nothing is sorted but the final k. Ties in similarity
//! go to the lower reference index, so the result does not depend on the
//! number of threads (block sizes change the GEMM's shapes, which can move a
//! similarity by a rounding step, never more).

use std::num::NonZeroUsize;
use std::sync::atomic::{AtomicUsize, Ordering};

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use super::error::SelectError;
use super::features::{CheckedFeatures, join};
use super::topk::{Neighbor, TopK};

/// How the search is cut up; the result does not depend on the thread count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KnnOptions {
    /// Worker threads.
    pub threads: NonZeroUsize,
    /// Query rows normalised and searched together.
    pub query_block: usize,
    /// Reference rows per unit of work.
    pub reference_block: usize,
}

impl Default for KnnOptions {
    fn default() -> Self {
        KnnOptions {
            threads: default_threads(),
            query_block: 2048,
            reference_block: 2048,
        }
    }
}

/// The machine's available parallelism (1 when unknown).
pub fn default_threads() -> NonZeroUsize {
    std::thread::available_parallelism().unwrap_or(NonZeroUsize::MIN)
}

/// The k nearest reference rows of every query row, best first.
#[derive(Debug, Clone, PartialEq)]
pub struct Neighbors {
    k: usize,
    index: Vec<u32>,
    similarity: Vec<f32>,
}

impl Neighbors {
    /// Neighbour lists built by hand, for tests of what consumes them.
    #[cfg(test)]
    pub(crate) fn from_parts(k: usize, index: Vec<u32>, similarity: Vec<f32>) -> Self {
        assert_eq!(index.len(), similarity.len());
        Neighbors {
            k,
            index,
            similarity,
        }
    }

    /// Neighbours per query.
    pub fn k(&self) -> usize {
        self.k
    }

    /// Number of queries.
    pub fn rows(&self) -> usize {
        self.index.len().checked_div(self.k).unwrap_or(0)
    }

    /// Reference rows of the neighbours of query `row`, nearest first.
    pub fn indices(&self, row: usize) -> &[u32] {
        &self.index[row * self.k..(row + 1) * self.k]
    }

    /// Cosine similarities of the neighbours of query `row`, nearest first.
    pub fn similarities(&self, row: usize) -> &[f32] {
        &self.similarity[row * self.k..(row + 1) * self.k]
    }

    /// Cosine distances `1 − cos`, clamped to `[0, 2]` against rounding.
    pub fn distances(&self, row: usize) -> impl ExactSizeIterator<Item = f64> + '_ {
        self.similarities(row)
            .iter()
            .map(|&s| (1.0 - f64::from(s)).clamp(0.0, 2.0))
    }
}

/// The `k` nearest rows of `reference` for every row of `query`.
pub fn knn(
    query: &CheckedFeatures<'_>,
    reference: &CheckedFeatures<'_>,
    k: usize,
    options: &KnnOptions,
) -> Result<Neighbors, SelectError> {
    if query.dim() != reference.dim() {
        return Err(SelectError::DimMismatch {
            what: "feature dimension",
            first: query.matrix().name().to_string(),
            first_dim: query.dim(),
            second: reference.matrix().name().to_string(),
            second_dim: reference.dim(),
        });
    }
    if k > reference.rows() {
        return Err(SelectError::Param {
            name: "k-train",
            value: k.to_string(),
            reason: format!(
                "asks for more neighbours than {} has rows ({})",
                reference.matrix().name(),
                reference.rows()
            ),
        });
    }
    check_index_range(reference)?;
    Ok(search(query, reference, k, false, options))
}

/// The `k` nearest other rows of `set` for every row of `set` (a row is never
/// its own neighbour). `k` is at most `rows − 1`.
pub fn knn_within(
    set: &CheckedFeatures<'_>,
    k: usize,
    options: &KnnOptions,
) -> Result<Neighbors, SelectError> {
    if k >= set.rows() {
        return Err(SelectError::Param {
            name: "k-redundancy",
            value: k.to_string(),
            reason: format!("needs at least {} rows, found {}", k + 1, set.rows()),
        });
    }
    check_index_range(set)?;
    Ok(search(set, set, k, true, options))
}

fn check_index_range(reference: &CheckedFeatures<'_>) -> Result<(), SelectError> {
    if u32::try_from(reference.rows()).is_err() {
        return Err(SelectError::Array {
            path: reference.matrix().name().into(),
            problem: format!(
                "{} rows is more than the 2³² a search supports",
                reference.rows()
            ),
            help: Some("split the training set".to_string()),
        });
    }
    Ok(())
}

fn search(
    query: &CheckedFeatures<'_>,
    reference: &CheckedFeatures<'_>,
    k: usize,
    exclude_self: bool,
    options: &KnnOptions,
) -> Neighbors {
    let nq = query.rows();
    let nr = reference.rows();
    let dim = query.dim();
    let mut index = vec![0u32; nq * k];
    let mut similarity = vec![0f32; nq * k];
    if k == 0 || nq == 0 {
        return Neighbors {
            k,
            index,
            similarity,
        };
    }
    let qb = options.query_block.max(1);
    let rb = options.reference_block.max(1);
    let blocks = nr.div_ceil(rb);
    let workers = options.threads.get().min(blocks).max(1);
    let mut qbuf = Vec::new();
    for q0 in (0..nq).step_by(qb) {
        let q1 = (q0 + qb).min(nq);
        let mq = q1 - q0;
        query.normalized_block(q0..q1, &mut qbuf);
        let qblock = MatRef::from_row_major_slice(&qbuf, mq, dim);
        let next = AtomicUsize::new(0);
        let work = || {
            let mut heaps: Vec<TopK> = (0..mq).map(|_| TopK::new(k)).collect();
            let mut product = vec![0f32; mq * rb.min(nr)];
            let mut scratch = Vec::new();
            loop {
                let b = next.fetch_add(1, Ordering::Relaxed);
                if b >= blocks {
                    break;
                }
                let r0 = b * rb;
                let r1 = (r0 + rb).min(nr);
                let nb = r1 - r0;
                let rblock = reference.matrix().block_f32(r0..r1, &mut scratch);
                let rmat = MatRef::from_row_major_slice(rblock, nb, dim);
                let out = MatMut::from_row_major_slice_mut(&mut product[..mq * nb], mq, nb);
                matmul(
                    out,
                    Accum::Replace,
                    qblock,
                    rmat.transpose(),
                    1.0f32,
                    Par::Seq,
                );
                let inv = &reference.inv_norms()[r0..r1];
                for (i, heap) in heaps.iter_mut().enumerate() {
                    let skip = if exclude_self {
                        (q0 + i).wrapping_sub(r0)
                    } else {
                        usize::MAX
                    };
                    scan(heap, &product[i * nb..(i + 1) * nb], inv, r0, skip);
                }
            }
            heaps
        };
        let mut parts: Vec<Vec<TopK>> = if workers == 1 {
            vec![work()]
        } else {
            std::thread::scope(|scope| {
                let handles: Vec<_> = (0..workers).map(|_| scope.spawn(work)).collect();
                handles.into_iter().map(join).collect()
            })
        };
        let mut merged = parts.swap_remove(0);
        for part in parts {
            for (heap, other) in merged.iter_mut().zip(part) {
                heap.merge(other);
            }
        }
        for (i, heap) in merged.into_iter().enumerate() {
            let row = (q0 + i) * k;
            for (j, n) in heap.into_sorted().into_iter().enumerate() {
                index[row + j] = n.index;
                similarity[row + j] = n.similarity;
            }
        }
    }
    Neighbors {
        k,
        index,
        similarity,
    }
}

/// Offer one query row's similarities to a reference block to its heap.
#[inline]
fn scan(heap: &mut TopK, dots: &[f32], inv_norms: &[f32], base: usize, skip: usize) {
    let mut threshold = heap.threshold();
    for (j, (&dot, &inv)) in dots.iter().zip(inv_norms).enumerate() {
        let similarity = dot * inv;
        // Equal similarities still go to the heap: the lower index may win.
        if similarity >= threshold && j != skip {
            heap.offer(Neighbor {
                // The caller checked that reference indices fit in u32.
                index: (base + j) as u32,
                similarity,
            });
            threshold = heap.threshold();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;
    use crate::select::features::FeatureMatrix;
    use proptest::prelude::*;

    fn options(threads: usize, qb: usize, rb: usize) -> KnnOptions {
        KnnOptions {
            threads: NonZeroUsize::new(threads).unwrap(),
            query_block: qb,
            reference_block: rb,
        }
    }

    /// The reference answer: every similarity in f64, fully sorted.
    fn brute_force(
        q: &[f32],
        r: &[f32],
        dim: usize,
        k: usize,
        exclude_self: bool,
    ) -> Vec<Vec<(u32, f64)>> {
        let norm = |v: &[f32]| v.iter().map(|&x| f64::from(x).powi(2)).sum::<f64>().sqrt();
        q.chunks(dim)
            .enumerate()
            .map(|(qi, qv)| {
                let mut all: Vec<(u32, f64)> = r
                    .chunks(dim)
                    .enumerate()
                    .filter(|(ri, _)| !(exclude_self && *ri == qi))
                    .map(|(ri, rv)| {
                        let dot: f64 = qv
                            .iter()
                            .zip(rv)
                            .map(|(&a, &b)| f64::from(a) * f64::from(b))
                            .sum();
                        (ri as u32, dot / (norm(qv) * norm(rv)))
                    })
                    .collect();
                all.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
                all.truncate(k);
                all
            })
            .collect()
    }

    fn random(rows: usize, dim: usize, seed: u64) -> Vec<f32> {
        let mut rng = SplitMix64::new(seed);
        (0..rows * dim)
            .map(|_| rng.next_f32() * 2.0 - 1.0)
            .collect()
    }

    fn check<'a>(name: &'a str, data: &'a [f32], dim: usize) -> CheckedFeatures<'a> {
        FeatureMatrix::from_f32(name, dim, data)
            .unwrap()
            .check(NonZeroUsize::MIN)
            .unwrap()
    }

    #[test]
    fn agrees_with_brute_force_on_random_data() {
        let dim = 37;
        let q = random(23, dim, 1);
        let r = random(301, dim, 2);
        let expected = brute_force(&q, &r, dim, 7, false);
        for opts in [options(1, 2048, 2048), options(3, 5, 17), options(2, 1, 1)] {
            let got = knn(&check("q", &q, dim), &check("r", &r, dim), 7, &opts).unwrap();
            for (row, exp) in expected.iter().enumerate() {
                for (j, &(idx, sim)) in exp.iter().enumerate() {
                    let gs = f64::from(got.similarities(row)[j]);
                    assert!((gs - sim).abs() < 1e-5, "row {row} rank {j}: {gs} vs {sim}");
                    // Random data have no near ties, so the indices agree exactly.
                    assert_eq!(got.indices(row)[j], idx, "row {row} rank {j}");
                }
            }
        }
    }

    #[test]
    fn exact_ties_go_to_the_lower_index_whatever_the_split() {
        // Integer data and unit-norm (power-of-two) queries make every product
        // exact, so equal similarities are bitwise equal: a real tie.
        let dim = 4;
        let q = [1.0f32, 1.0, 1.0, 1.0, 1.0, -1.0, 1.0, -1.0];
        let base = [
            [1.0f32, 2.0, 0.0, 1.0],
            [2.0, 0.0, 1.0, 1.0],
            [0.0, 0.0, 3.0, 1.0],
        ];
        // Nine rows: three copies of each, interleaved.
        let r: Vec<f32> = (0..9).flat_map(|i| base[i % 3]).collect();
        let expected = brute_force(&q, &r, dim, 9, false);
        for opts in [options(1, 64, 64), options(2, 1, 2), options(4, 2, 1)] {
            let got = knn(&check("q", &q, dim), &check("r", &r, dim), 9, &opts).unwrap();
            for (row, exp) in expected.iter().enumerate() {
                let idx: Vec<u32> = exp.iter().map(|e| e.0).collect();
                assert_eq!(got.indices(row), idx.as_slice());
            }
        }
        assert_eq!(
            knn(
                &check("q", &q, dim),
                &check("r", &r, dim),
                3,
                &options(2, 1, 2)
            )
            .unwrap()
            .indices(0),
            // Rows 0 and 1 (and their copies 3, 4, …) are equally near the first query.
            &[0, 1, 3]
        );
    }

    #[test]
    fn within_a_set_a_row_is_not_its_own_neighbour() {
        let dim = 5;
        let s = random(40, dim, 9);
        let expected = brute_force(&s, &s, dim, 4, true);
        let got = knn_within(&check("s", &s, dim), 4, &options(2, 7, 3)).unwrap();
        for (row, exp) in expected.iter().enumerate() {
            let idx: Vec<u32> = exp.iter().map(|e| e.0).collect();
            assert_eq!(got.indices(row), idx.as_slice());
            assert!(!got.indices(row).contains(&(row as u32)));
        }
        // Exact duplicates: the copy is found at distance 0, not the row itself.
        let dup = [1.0f32, 0.0, 1.0, 0.0, 0.0, 1.0];
        let got = knn_within(&check("d", &dup, 2), 1, &options(1, 8, 8)).unwrap();
        assert_eq!(got.indices(0), &[1]);
        assert_eq!(got.indices(1), &[0]);
        assert_eq!(got.distances(0).next(), Some(0.0));
        assert!(knn_within(&check("d", &dup, 2), 3, &options(1, 8, 8)).is_err());
    }

    #[test]
    fn half_precision_references_are_searched_without_an_f32_copy() {
        let dim = 8;
        let q = random(5, dim, 3);
        let r: Vec<half::f16> = random(50, dim, 4)
            .iter()
            .map(|&v| half::f16::from_f32(v))
            .collect();
        let r32: Vec<f32> = r.iter().map(|v| v.to_f32()).collect();
        let rm = FeatureMatrix::new("r16", dim, crate::select::features::FeatureData::F16(&r))
            .unwrap()
            .check(NonZeroUsize::MIN)
            .unwrap();
        let got = knn(&check("q", &q, dim), &rm, 3, &options(2, 2, 7)).unwrap();
        let want = knn(
            &check("q", &q, dim),
            &check("r", &r32, dim),
            3,
            &options(1, 64, 64),
        )
        .unwrap();
        assert_eq!(got.indices(0), want.indices(0));
    }

    #[test]
    fn mismatched_inputs_are_errors() {
        let a = random(3, 4, 1);
        let b = random(3, 5, 1);
        assert!(matches!(
            knn(
                &check("a", &a, 4),
                &check("b", &b, 5),
                1,
                &KnnOptions::default()
            ),
            Err(SelectError::DimMismatch { .. })
        ));
        assert!(
            knn(
                &check("a", &a, 4),
                &check("a", &a, 4),
                4,
                &KnnOptions::default()
            )
            .is_err()
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        #[test]
        fn agrees_with_brute_force_on_small_integer_data(
            seed in any::<u64>(),
            nr in 1usize..40,
            k in 1usize..8,
            threads in 1usize..4,
            rb in 1usize..16,
        ) {
            // Small integers with repeats give many exact ties.
            let dim = 3;
            let mut rng = SplitMix64::new(seed);
            let mut row = || -> [f32; 3] {
                loop {
                    let v = [0, 1, 2].map(|_| (rng.next_below(3) as f32) - 1.0);
                    if v.iter().any(|&x| x != 0.0) { return v; }
                }
            };
            let r: Vec<f32> = (0..nr).flat_map(|_| row()).collect();
            let q: Vec<f32> = (0..5).flat_map(|_| row()).collect();
            let k = k.min(nr);
            let got = knn(&check("q", &q, dim), &check("r", &r, dim), k, &options(threads, 2, rb)).unwrap();
            let again = knn(&check("q", &q, dim), &check("r", &r, dim), k, &options(1, 2, rb)).unwrap();
            // The thread count never changes the answer, not even by a rounding step.
            prop_assert_eq!(&got, &again);
            let expected = brute_force(&q, &r, dim, k, false);
            for (row, exp) in expected.iter().enumerate() {
                for (j, &(_, sim)) in exp.iter().enumerate() {
                    prop_assert!((f64::from(got.similarities(row)[j]) - sim).abs() < 1e-6);
                }
                // Equal similarities are listed by ascending index.
                let (idx, sims) = (got.indices(row), got.similarities(row));
                for j in 1..k {
                    prop_assert!(sims[j - 1] > sims[j] || (sims[j - 1] == sims[j] && idx[j - 1] < idx[j]));
                }
            }
        }
    }
}
