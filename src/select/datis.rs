//! The DATIS baseline (ISSTA 2024, code `DATIS-24/DATIS`): rank fusion of
//! uncertainty and diversity over an enlarged pool.
//!
//! Take the m·β most uncertain candidates (m = 3 for budgets of at most 1 %
//! of the pool, else 2); give each the mean distance to its min(β, 100)
//! nearest pool members; order by (1 − w)·rank(U) + w·rank(R) with w = 0.3
//! (≤ 1 %) or 0.2, where rank 0 is the most uncertain and the most isolated;
//! take the first β. The 1 % test is on integers (100·β ≤ N), never float
//! equality. DATIS's own uncertainty (weights exp(−d²/0.1)) is replaced by our
//! U, so that the comparison isolates the refinement.

use super::error::SelectError;
use super::strategy::{Context, Effective, Pick, Stage};

/// DATIS's cap on the neighbours per pool member.
const MAX_NEIGHBOURS: usize = 100;

pub(crate) fn select(ctx: &Context<'_, '_>) -> Result<(Vec<Pick>, Effective), SelectError> {
    let beta = ctx.budget;
    let n = ctx.ranking.len();
    let small = beta.saturating_mul(100) <= n;
    let (m, w) = if small { (3, 0.3) } else { (2, 0.2) };
    let pool_size = beta.saturating_mul(m).min(n);
    let pool = &ctx.ranking[..pool_size];
    let mut effective = Effective {
        pool: Some(pool_size),
        fusion_weight: Some(w),
        ..Effective::default()
    };
    if pool_size < 2 {
        let picks = pool
            .iter()
            .map(|&i| ctx.pick(i, None, Stage::Fused))
            .collect();
        return Ok((picks, effective));
    }
    let k = beta.min(MAX_NEIGHBOURS).min(pool_size - 1);
    effective.k_redundancy = Some(k);
    let within = ctx.neighbours_within(pool, k)?;
    let spread: Vec<f64> = (0..pool_size)
        .map(|row| within.distances(row).sum::<f64>() / k as f64)
        .collect();
    let fused = fuse(&spread, w);
    let picks = fused
        .into_iter()
        .take(beta)
        .map(|p| ctx.pick(pool[p], Some(spread[p]), Stage::Fused))
        .collect();
    Ok((picks, effective))
}

/// Pool positions (already in U order) by fused rank, best first.
///
/// rank(U) is the position itself; rank(R) orders by spread descending (ties
/// by position). Equal fused scores go to the more uncertain member.
pub(crate) fn fuse(spread: &[f64], w: f64) -> Vec<usize> {
    let n = spread.len();
    let mut by_spread: Vec<usize> = (0..n).collect();
    by_spread.sort_by(|&a, &b| spread[b].total_cmp(&spread[a]).then(a.cmp(&b)));
    let mut rank_r = vec![0usize; n];
    for (rank, &p) in by_spread.iter().enumerate() {
        rank_r[p] = rank;
    }
    let score = |p: usize| (1.0 - w) * p as f64 + w * rank_r[p] as f64;
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| score(a).total_cmp(&score(b)).then(a.cmp(&b)));
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fusion_by_hand() {
        // Positions 0..4 are U ranks 0..4. Spreads give R ranks 3, 0, 4, 1, 2.
        let spread = [0.2, 0.9, 0.1, 0.8, 0.5];
        // w = 0.3: scores 0.7·p + 0.3·rank_r =
        //   0: 0.9, 1: 0.7, 2: 2.6, 3: 2.4, 4: 3.4.
        assert_eq!(fuse(&spread, 0.3), vec![1, 0, 3, 2, 4]);
        // w = 0 is the U ranking; w = 1 the spread ranking.
        assert_eq!(fuse(&spread, 0.0), vec![0, 1, 2, 3, 4]);
        assert_eq!(fuse(&spread, 1.0), vec![1, 3, 4, 0, 2]);
    }

    #[test]
    fn equal_scores_go_to_the_more_uncertain() {
        // w = 0.5: position 0 with R rank 1 and position 1 with R rank 0 both score 0.5.
        assert_eq!(fuse(&[0.1, 0.2], 0.5), vec![0, 1]);
    }
}
