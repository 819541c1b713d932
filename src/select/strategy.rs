//! The selection strategies: ours and the baselines it must beat.
//!
//! Every strategy sees the same inputs (the candidates' features, their
//! uncertainty U and the U ranking) and returns exactly β distinct picks, so
//! they are interchangeable behind [`Strategy`].

use std::fmt;
use std::str::FromStr;

use serde::Serialize;

use super::error::SelectError;
use super::features::{CheckedFeatures, FeatureMatrix};
use super::knn::{KnnOptions, Neighbors, knn_within};
use super::params::Params;
use super::redundancy::{redundancy, removals};
use super::{datis, diversity};
use crate::rng::SplitMix64;

/// How β tests are chosen from the pool.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Strategy {
    /// Algorithm 1: top-β by U, redundancy refinement within it, fill by U.
    Vlamotor,
    /// Top-β by U, no refinement (the ablation of the refinement).
    Uncertainty,
    /// DATIS-style rank fusion of U and mean neighbour distance over an m·β pool.
    Datis,
    /// Farthest-point sampling in latent space; ignores U.
    Diversity,
    /// Uniformly random, seeded.
    Random,
}

impl Strategy {
    /// Every strategy, ours first.
    pub const ALL: [Strategy; 5] = [
        Strategy::Vlamotor,
        Strategy::Uncertainty,
        Strategy::Datis,
        Strategy::Diversity,
        Strategy::Random,
    ];

    /// The name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Vlamotor => "vlamotor",
            Strategy::Uncertainty => "uncertainty",
            Strategy::Datis => "datis",
            Strategy::Diversity => "diversity",
            Strategy::Random => "random",
        }
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Strategy {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Strategy::ALL
            .into_iter()
            .find(|st| st.name() == s)
            .ok_or_else(|| {
                format!("unknown strategy `{s}` (vlamotor, uncertainty, datis, diversity, random)")
            })
    }
}

/// Which step of a strategy chose a test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Stage {
    /// Kept from the U ranking (D'_s after refinement, or plain top-β).
    Ranked,
    /// Added from the unselected candidates by U to make up β.
    Fill,
    /// Chosen by DATIS's fused rank.
    Fused,
    /// Chosen by farthest-point sampling.
    FarthestPoint,
    /// Drawn at random.
    Sampled,
}

impl Stage {
    /// The name used in JSON (`ranked`, `fill`, `fused`, `farthest-point`, `sampled`).
    pub fn name(self) -> &'static str {
        match self {
            Stage::Ranked => "ranked",
            Stage::Fill => "fill",
            Stage::Fused => "fused",
            Stage::FarthestPoint => "farthest-point",
            Stage::Sampled => "sampled",
        }
    }
}

/// One selected test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pick {
    /// Row of the candidate in the candidate pool.
    pub index: usize,
    /// Its uncertainty U.
    pub uncertainty: f64,
    /// The distance-based score the strategy used, where it used one: R within
    /// D'_s (vlamotor), the mean distance to the pool neighbours (datis), the
    /// distance to the nearest earlier pick (diversity).
    pub redundancy: Option<f64>,
    /// Which step chose it.
    pub stage: Stage,
}

/// The values a strategy derived from the parameters and the budget.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, schemars::JsonSchema)]
pub struct Effective {
    /// ρ, the largest fraction of D'_s the refinement could remove (vlamotor).
    pub refine_strength: Option<f64>,
    /// How many members the refinement removed and the fill replaced (vlamotor).
    pub replaced: Option<usize>,
    /// Neighbours per member inside the set (K_R clamped to the set, or DATIS's min(β, 100)).
    pub k_redundancy: Option<usize>,
    /// Size of the pool the refinement drew on (D'_s, or DATIS's m·β).
    pub pool: Option<usize>,
    /// DATIS's weight w of the redundancy rank.
    pub fusion_weight: Option<f64>,
}

/// What every strategy works from.
pub(crate) struct Context<'c, 'a> {
    pub candidates: &'c CheckedFeatures<'a>,
    pub uncertainty: &'c [f64],
    /// Candidate rows by U, most uncertain first (ties: lower row first).
    pub ranking: &'c [usize],
    pub budget: usize,
    pub params: &'c Params,
    pub seed: u64,
    pub knn: &'c KnnOptions,
}

impl Context<'_, '_> {
    pub(crate) fn pick(&self, index: usize, redundancy: Option<f64>, stage: Stage) -> Pick {
        Pick {
            index,
            uncertainty: self.uncertainty[index],
            redundancy,
            stage,
        }
    }

    /// Neighbours of each of `rows` among the others, in local indices.
    pub(crate) fn neighbours_within(
        &self,
        rows: &[usize],
        k: usize,
    ) -> Result<Neighbors, SelectError> {
        let gathered = self.candidates.gather_normalized(rows);
        let set = FeatureMatrix::from_f32(
            self.candidates.matrix().name(),
            self.candidates.dim(),
            &gathered,
        )?
        .check(self.knn.threads)?;
        knn_within(&set, k, self.knn)
    }
}

/// Candidate rows by U, descending; equal U in row order.
pub fn rank_by_uncertainty(uncertainty: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..uncertainty.len()).collect();
    order.sort_by(|&a, &b| uncertainty[b].total_cmp(&uncertainty[a]).then(a.cmp(&b)));
    order
}

/// Run `strategy`.
pub(crate) fn run(
    strategy: Strategy,
    ctx: &Context<'_, '_>,
) -> Result<(Vec<Pick>, Effective), SelectError> {
    match strategy {
        Strategy::Vlamotor => vlamotor(ctx),
        Strategy::Uncertainty => Ok((top_uncertainty(ctx), Effective::default())),
        Strategy::Datis => datis::select(ctx),
        Strategy::Diversity => diversity::select(ctx).map(|p| (p, Effective::default())),
        Strategy::Random => Ok((random(ctx), Effective::default())),
    }
}

fn top_uncertainty(ctx: &Context<'_, '_>) -> Vec<Pick> {
    ctx.ranking[..ctx.budget]
        .iter()
        .map(|&i| ctx.pick(i, None, Stage::Ranked))
        .collect()
}

fn random(ctx: &Context<'_, '_>) -> Vec<Pick> {
    SplitMix64::new(ctx.seed)
        .sample(ctx.ranking.len(), ctx.budget)
        .into_iter()
        .map(|i| ctx.pick(i, None, Stage::Sampled))
        .collect()
}

/// Algorithm 1: D'_s = top-β by U; remove redundant members (see
/// [`super::redundancy`]) up to ⌊ρ·β⌋ with ρ from the budget; fill by U.
fn vlamotor(ctx: &Context<'_, '_>) -> Result<(Vec<Pick>, Effective), SelectError> {
    let beta = ctx.budget;
    let pool = ctx.ranking.len();
    let preliminary = &ctx.ranking[..beta];
    let rho = ctx.params.refine.resolve(beta, pool);
    let mut effective = Effective {
        refine_strength: Some(rho),
        replaced: Some(0),
        pool: Some(beta),
        ..Effective::default()
    };
    if beta < 2 {
        // A single test has no redundancy to measure.
        return Ok((top_uncertainty(ctx), effective));
    }
    let k = ctx.params.k_redundancy.min(beta - 1);
    let within = ctx.neighbours_within(preliminary, k)?;
    let r = redundancy(&within);
    let u: Vec<f64> = preliminary.iter().map(|&i| ctx.uncertainty[i]).collect();
    // The fill can only replace what the rest of the pool can supply. The tiny
    // slack keeps ρ·β = 30 from flooring to 29 through rounding.
    let quota = ((rho * beta as f64 + 1e-9).floor() as usize).min(pool - beta);
    let removed = removals(&within, &r, &u, quota);
    let mut picks: Vec<Pick> = preliminary
        .iter()
        .zip(&removed)
        .zip(&r)
        .filter(|((_, gone), _)| !**gone)
        .map(|((&i, _), &ri)| ctx.pick(i, Some(ri), Stage::Ranked))
        .collect();
    let replaced = beta - picks.len();
    picks.extend(
        ctx.ranking[beta..beta + replaced]
            .iter()
            .map(|&i| ctx.pick(i, None, Stage::Fill)),
    );
    effective.k_redundancy = Some(k);
    effective.replaced = Some(replaced);
    Ok((picks, effective))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::select::features::FeatureMatrix;
    use crate::select::params::RefineStrength;
    use std::num::NonZeroUsize;

    /// Run `strategy` on 2-D candidates with the given U.
    fn run_on(
        points: &[f32],
        u: &[f64],
        budget: usize,
        params: Params,
        strategy: Strategy,
    ) -> (Vec<Pick>, Effective) {
        let m = FeatureMatrix::from_f32("c", 2, points).unwrap();
        let checked = m.check(NonZeroUsize::MIN).unwrap();
        let ranking = rank_by_uncertainty(u);
        let knn = KnnOptions::default();
        let ctx = Context {
            candidates: &checked,
            uncertainty: u,
            ranking: &ranking,
            budget,
            params: &params,
            seed: 7,
            knn: &knn,
        };
        run(strategy, &ctx).unwrap()
    }

    fn indices(picks: &[Pick]) -> Vec<usize> {
        picks.iter().map(|p| p.index).collect()
    }

    // A duplicate pair at the top of the ranking, then four distinct directions.
    const POINTS: [f32; 12] = [1.0, 0.0, 1.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, -1.0, 1.0, 1.0];
    const U: [f64; 6] = [0.9, 0.8, 0.7, 0.6, 0.5, 0.4];

    fn params(k_redundancy: usize, rho: f64) -> Params {
        Params {
            k_redundancy,
            refine: RefineStrength::Fixed(rho),
            ..Params::default()
        }
    }

    #[test]
    fn refinement_replaces_redundant_members_by_the_next_in_u_order() {
        // D'_s = 0, 1, 2, 3 with R (K_R = 1) = 0, 0, 1, 1. ρ = 0.5 → quota 2:
        // 1 goes (duplicate of 0, less uncertain), then 3 (R ties with 2, lower U).
        let (picks, eff) = run_on(&POINTS, &U, 4, params(1, 0.5), Strategy::Vlamotor);
        assert_eq!(indices(&picks), vec![0, 2, 4, 5]);
        let stages: Vec<Stage> = picks.iter().map(|p| p.stage).collect();
        assert_eq!(
            stages,
            vec![Stage::Ranked, Stage::Ranked, Stage::Fill, Stage::Fill]
        );
        assert_eq!(picks[0].redundancy, Some(0.0));
        assert_eq!(picks[1].redundancy, Some(1.0));
        assert_eq!(picks[2].redundancy, None);
        assert_eq!(picks[2].uncertainty, 0.5);
        assert_eq!(eff.replaced, Some(2));
        assert_eq!(eff.k_redundancy, Some(1));
        // ρ = 0.25 → quota 1: only the duplicate is replaced.
        let (picks, _) = run_on(&POINTS, &U, 4, params(1, 0.25), Strategy::Vlamotor);
        assert_eq!(indices(&picks), vec![0, 2, 3, 4]);
        // ρ = 0: plain top-β.
        let (picks, _) = run_on(&POINTS, &U, 4, params(1, 0.0), Strategy::Vlamotor);
        assert_eq!(indices(&picks), vec![0, 1, 2, 3]);
    }

    #[test]
    fn refinement_cannot_replace_more_than_the_pool_can_fill() {
        // β = 5 of 6: one spare candidate, so at most one replacement.
        let (picks, eff) = run_on(&POINTS, &U, 5, params(1, 1.0), Strategy::Vlamotor);
        assert_eq!(eff.replaced, Some(1));
        assert_eq!(indices(&picks), vec![0, 2, 3, 4, 5]);
        // β = pool: nothing to fill with, top-β unchanged.
        let (picks, _) = run_on(&POINTS, &U, 6, params(3, 1.0), Strategy::Vlamotor);
        assert_eq!(indices(&picks), vec![0, 1, 2, 3, 4, 5]);
        // K_R larger than |D'_s| − 1 is clamped.
        let (_, eff) = run_on(&POINTS, &U, 3, params(10, 0.5), Strategy::Vlamotor);
        assert_eq!(eff.k_redundancy, Some(2));
    }

    #[test]
    fn uncertainty_only_is_top_beta() {
        let (picks, _) = run_on(&POINTS, &U, 3, Params::default(), Strategy::Uncertainty);
        assert_eq!(indices(&picks), vec![0, 1, 2]);
    }

    #[test]
    fn farthest_point_sampling_by_hand() {
        // Mean direction ≈ (0.63, 0.77): (−1, 0) is the most atypical; then
        // (1, 0) at distance 2; then (0, 1) at 1 from both; last the near-copy.
        let pts = [1.0f32, 0.0, 0.98, 0.2, 0.0, 1.0, -1.0, 0.0];
        let u = [0.0; 4];
        let (picks, _) = run_on(&pts, &u, 4, Params::default(), Strategy::Diversity);
        assert_eq!(indices(&picks), vec![3, 0, 2, 1]);
        assert_eq!(picks[0].redundancy, None);
        assert!((picks[1].redundancy.unwrap() - 2.0).abs() < 1e-6);
        assert!((picks[2].redundancy.unwrap() - 1.0).abs() < 1e-6);
        assert!(picks[3].redundancy.unwrap() < 0.03);
    }

    #[test]
    fn datis_fuses_over_an_enlarged_pool() {
        // β = 2 of 6 is above 1 %: pool 2·β = 4 (rows 0..4 by U), w = 0.2.
        let (picks, eff) = run_on(&POINTS, &U, 2, Params::default(), Strategy::Datis);
        assert_eq!(eff.pool, Some(4));
        assert_eq!(eff.fusion_weight, Some(0.2));
        assert_eq!(eff.k_redundancy, Some(2));
        // Mean distance to 2 nearest pool members: 0 → (0, 1) = 0.5, 1 → 0.5,
        // 2 → 1, 3 → 1.5. R ranks: 3, 2, 0, 1 → ranks r = [2, 3, 1, 0].
        // Scores 0.8·p + 0.2·r: 0.4, 1.4, 1.8, 2.4 → 0 then 1.
        assert_eq!(indices(&picks), vec![0, 1]);
        assert!((picks[0].redundancy.unwrap() - 0.5).abs() < 1e-6);
    }

    #[test]
    fn random_is_seeded_and_distinct() {
        let (a, _) = run_on(&POINTS, &U, 4, Params::default(), Strategy::Random);
        let (b, _) = run_on(&POINTS, &U, 4, Params::default(), Strategy::Random);
        assert_eq!(a, b);
        let mut idx = indices(&a);
        idx.sort_unstable();
        idx.dedup();
        assert_eq!(idx.len(), 4);
        assert!(a.iter().all(|p| p.stage == Stage::Sampled));
    }

    #[test]
    fn ranking_is_by_uncertainty_then_row() {
        assert_eq!(rank_by_uncertainty(&[0.5, 2.0, 0.5, 3.0]), vec![3, 1, 0, 2]);
    }

    #[test]
    fn names_round_trip() {
        for s in Strategy::ALL {
            assert_eq!(s.name().parse::<Strategy>(), Ok(s));
        }
        assert!("farthest".parse::<Strategy>().is_err());
    }
}
