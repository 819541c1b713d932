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
use super::rng::SplitMix64;
use super::{datis, diversity};

/// How β tests are chosen from the pool.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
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
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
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
