//! Seeded synthetic data for benchmarks and tests: same seed, same numbers,
//! whatever the thread count.

use std::num::NonZeroUsize;

use half::f16;

use super::features::join;
use crate::rng::SplitMix64;

/// `rows × dim` features uniform in `[−1, 1)`, row-major, filled by up to
/// `threads` threads. Row r draws from its own stream (seed mixed with r), so
/// the values do not depend on how rows are split.
pub fn features(rows: usize, dim: usize, seed: u64, threads: NonZeroUsize) -> Vec<f32> {
    fill(rows, dim, seed, threads, |v| v)
}

/// [`features`] rounded to half precision, generated without an f32 copy.
pub fn features_f16(rows: usize, dim: usize, seed: u64, threads: NonZeroUsize) -> Vec<f16> {
    fill(rows, dim, seed, threads, f16::from_f32)
}

fn fill<T: Copy + Default + Send>(
    rows: usize,
    dim: usize,
    seed: u64,
    threads: NonZeroUsize,
    convert: fn(f32) -> T,
) -> Vec<T> {
    let mut data = vec![T::default(); rows * dim];
    if data.is_empty() {
        return data;
    }
    let per_thread = rows.div_ceil(threads.get()).max(1) * dim;
    std::thread::scope(|scope| {
        let handles: Vec<_> = data
            .chunks_mut(per_thread)
            .enumerate()
            .map(|(chunk, part)| {
                scope.spawn(move || {
                    let first_row = chunk * per_thread / dim;
                    for (i, row) in part.chunks_exact_mut(dim).enumerate() {
                        let mut rng = SplitMix64::new(row_seed(seed, first_row + i));
                        row.iter_mut()
                            .for_each(|v| *v = convert(rng.next_f32() * 2.0 - 1.0));
                    }
                })
            })
            .collect();
        handles.into_iter().for_each(join);
    });
    data
}

/// `rows` class ids uniform in `0..classes`.
pub fn classes(rows: usize, classes: u64, seed: u64) -> Vec<i64> {
    let mut rng = SplitMix64::new(seed);
    (0..rows).map(|_| rng.next_below(classes) as i64).collect()
}

/// `rows × dim` action values uniform in `[−1, 1)`.
pub fn vectors(rows: usize, dim: usize, seed: u64) -> Vec<f32> {
    let mut rng = SplitMix64::new(seed);
    (0..rows * dim)
        .map(|_| rng.next_f32() * 2.0 - 1.0)
        .collect()
}

fn row_seed(seed: u64, row: usize) -> u64 {
    // One SplitMix64 step decorrelates neighbouring rows' seeds.
    SplitMix64::new(seed ^ (row as u64).wrapping_mul(0xD1B5_4A32_D192_ED03)).next_u64()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thread_count_does_not_change_the_data() {
        let one = features(37, 5, 11, NonZeroUsize::MIN);
        let three = features(37, 5, 11, NonZeroUsize::new(3).unwrap());
        assert_eq!(one, three);
        assert!(one.iter().all(|v| (-1.0..1.0).contains(v)));
        assert_ne!(one, features(37, 5, 12, NonZeroUsize::MIN));
        assert!(features(0, 5, 1, NonZeroUsize::MIN).is_empty());
        let half = features_f16(37, 5, 11, NonZeroUsize::new(2).unwrap());
        assert!(half.iter().zip(&one).all(|(h, &f)| *h == f16::from_f32(f)));
    }
}
