//! Redundancy inside the preliminary selection D'_s, and its refinement.
//!
//! R(x) = Σ over the K_R nearest neighbours y of x inside D'_s of d(x, y):
//! a small R means x sits among near-duplicates and adds little.
//!
//! The refinement removes up to ⌊ρ·β⌋ members, lowest R first, but never two
//! members of the same tight group: when x is removed, its nearest member
//! still in the set is marked as its representative and cannot be removed
//! afterwards. So every removed test has a kept one among its K_R nearest
//! (no failure mode vanishes), and a pair of duplicates loses one, not both.
//! Members all of whose K_R neighbours were already removed are kept.

use super::knn::Neighbors;

/// R for every member of D'_s, from its neighbours inside D'_s.
pub fn redundancy(within: &Neighbors) -> Vec<f64> {
    (0..within.rows())
        .map(|row| within.distances(row).sum())
        .collect()
}

/// Which members of D'_s to remove (`true` = removed), at most `quota` of them.
///
/// `within` are the neighbours inside D'_s (local indices, self excluded),
/// `r` their redundancies, `u` their uncertainties; among equal R the less
/// uncertain member goes first, then the later one.
pub fn removals(within: &Neighbors, r: &[f64], u: &[f64], quota: usize) -> Vec<bool> {
    let n = r.len();
    let mut removed = vec![false; n];
    let mut protected = vec![false; n];
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| {
        r[a].total_cmp(&r[b])
            .then(u[a].total_cmp(&u[b]))
            .then(b.cmp(&a))
    });
    let mut count = 0;
    for x in order {
        if count == quota {
            break;
        }
        if protected[x] {
            continue;
        }
        let representative = within
            .indices(x)
            .iter()
            .map(|&y| y as usize)
            .find(|&y| !removed[y]);
        if let Some(y) = representative {
            removed[x] = true;
            protected[y] = true;
            count += 1;
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::select::features::FeatureMatrix;
    use crate::select::knn::{KnnOptions, knn_within};

    fn within(points: &[f32], k: usize) -> Neighbors {
        let m = FeatureMatrix::from_f32("d", 2, points).unwrap();
        let c = m.check(std::num::NonZeroUsize::MIN).unwrap();
        knn_within(&c, k, &KnnOptions::default()).unwrap()
    }

    #[test]
    fn r_sums_the_distances_to_the_k_nearest_members() {
        // Unit vectors at 0°, 90°, 180°: d = 1 − cos.
        let pts = [1.0f32, 0.0, 0.0, 1.0, -1.0, 0.0];
        let n = within(&pts, 2);
        let r = redundancy(&n);
        // 0° → 90° (d 1) and 180° (d 2): R = 3; 90° → both at d 1: R = 2.
        assert!((r[0] - 3.0).abs() < 1e-6, "{r:?}");
        assert!((r[1] - 2.0).abs() < 1e-6, "{r:?}");
        assert!((r[2] - 3.0).abs() < 1e-6, "{r:?}");
        let r1 = redundancy(&within(&pts, 1));
        assert!((r1[0] - 1.0).abs() < 1e-6 && (r1[1] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn duplicates_lose_one_member_not_both() {
        // Exact duplicates (0, 1), a near pair (2, 3), a loner (4) nearest to 0.
        let n = Neighbors::from_parts(1, vec![1, 0, 3, 2, 0], vec![1.0, 1.0, 0.99, 0.99, -0.7]);
        let r = redundancy(&n);
        let u = [5.0, 4.0, 3.0, 2.0, 1.0];
        // Of each pair the less uncertain member goes; the loner last.
        assert_eq!(
            removals(&n, &r, &u, 10),
            vec![false, true, false, true, true]
        );
        assert_eq!(
            removals(&n, &r, &u, 2),
            vec![false, true, false, true, false]
        );
        assert_eq!(
            removals(&n, &r, &u, 1),
            vec![false, true, false, false, false]
        );
        assert_eq!(removals(&n, &r, &u, 0), vec![false; 5]);
    }

    #[test]
    fn a_member_whose_neighbours_are_all_gone_stays() {
        // z(0) ↔ y(1) are mutual nearest; x(2)'s only listed neighbour is y.
        // y has the lowest R and goes (z becomes its representative); then x
        // has no kept neighbour to stand for it, so it stays.
        let n = Neighbors::from_parts(1, vec![1, 0, 1], vec![0.9, 0.9, 0.8]);
        let r = redundancy(&n);
        let removed = removals(&n, &r, &[3.0, 1.0, 2.0], 3);
        assert_eq!(removed, vec![false, true, false]);
    }
}
