//! Distance-aware test selection (the VLAMotor paper's Algorithm 1) and baselines.
//!
//! From a pool of candidate tests, each with the policy's latent z and its
//! predicted action, choose β tests likely to reveal failures:
//!
//! 1. **Nearest training samples.** For every candidate, its K_T nearest
//!    training samples by cosine distance d = 1 − cos(z_i, z_j), found exactly
//!    ([`knn`]: blocked GEMM on normalised features, bounded heaps,
//!    memory-mapped inputs).
//! 2. **Uncertainty U** ([`uncertainty`]): how much the neighbours' actions,
//!    weighted by exp(−d/τ), disagree with the prediction: p_c'/p_ĉ for
//!    discrete actions, −ln(S + ε) with an exp(−‖â − a‖²/γ) kernel for
//!    continuous ones.
//! 3. **Preliminary set.** D'_s = the β candidates of highest U (ties: lower row).
//! 4. **Redundancy** ([`redundancy`]): R(x) = sum of the distances from x to
//!    its K_R nearest members of D'_s; small R = near-duplicate.
//! 5. **Refinement.** Remove up to ⌊ρ·β⌋ members of D'_s, lowest R first,
//!    keeping for each removed member its nearest remaining neighbour (so a
//!    group of duplicates shrinks but never disappears).
//! 6. **Fill.** Add unselected candidates in U order until |D_s| = β.
//!
//! **Refinement strength.** ρ depends on the budget fraction f = β/N: 0.3 for
//! f ≤ 1 %, 0.1 for f ≥ 10 %, log-linear in between
//! ([`RefineStrength::resolve`]). At small budgets each redundant test wastes a
//! large share of the budget and the fill (ranks β…1.3β) is still among the most
//! uncertain of the pool, so trading a little U for coverage is cheap; at large
//! budgets the fill comes from deep in the ranking, where U is low, and the top
//! set is already spread by its size. The endpoints follow DATIS's two regimes
//! (pool factor 3 and weight 0.3 up to 1 %, 2 and 0.2 above). `--refine-strength`
//! fixes ρ for ablations.
//!
//! Picks are returned in selection order: the kept members of D'_s by U, then
//! the fill by U. Everything is deterministic: same inputs, parameters and seed
//! give the same picks, whatever the thread count.
//!
//! The entry point for in-memory data is [`select`] over two [`Samples`]
//! views; files are opened with [`ArrayFile`]. This module never prints.
//!
//! ```
//! use vlamotor::select::{self, Actions, Budget, FeatureMatrix, Params, Request, Samples, Strategy};
//!
//! // Three training latents with their discrete actions, four candidates with predictions.
//! let train = [1.0f32, 0.0, 0.9, 0.1, 0.0, 1.0];
//! let candidates = [1.0f32, 0.05, 0.1, 1.0, 0.7, 0.7, -1.0, 0.2];
//! let train = Samples {
//!     features: FeatureMatrix::from_f32("train", 2, &train)?,
//!     actions: Actions::classes("train actions", &[0, 0, 1]),
//! };
//! let candidates = Samples {
//!     features: FeatureMatrix::from_f32("candidates", 2, &candidates)?,
//!     actions: Actions::classes("predictions", &[1, 1, 0, 1]),
//! };
//! let request = Request {
//!     strategy: Strategy::Vlamotor,
//!     budget: Budget::Count(2),
//!     params: Params { k_train: 3, ..Params::default() },
//!     seed: 0,
//!     threads: None,
//! };
//! let selection = select::select(&train, &candidates, &request)?;
//! assert_eq!(selection.picks.len(), 2);
//! // Candidate 0 sits among class-0 samples but is predicted class 1: most uncertain.
//! assert_eq!(selection.picks[0].index, 0);
//! # Ok::<(), vlamotor::select::SelectError>(())
//! ```

pub mod actions;
pub mod datis;
pub mod diversity;
pub mod error;
pub mod features;
pub mod knn;
pub mod load;
pub mod npy;
pub mod params;
pub mod projection;
pub mod redundancy;
pub mod report;
pub mod strategy;
pub mod synth;
pub mod topk;
pub mod uncertainty;

use std::num::NonZeroUsize;
use std::time::{Duration, Instant};

pub use actions::{ActionValues, Actions};
pub use error::SelectError;
pub use features::{CheckedFeatures, FeatureData, FeatureMatrix};
pub use knn::{KnnOptions, Neighbors};
pub use load::{ArrayFile, DType};
pub use params::{Budget, Params, RefineStrength};
pub use projection::{Projection2d, ProjectionError, pca_2d};
pub use report::{ActionKind, ReportContext, ReportInputs, SelectionReport};
pub use strategy::{Effective, Pick, Stage, Strategy};

/// Samples with their latents and actions: the training set (actions taken)
/// or the candidate pool (actions the policy predicts).
#[derive(Debug, Clone, Copy)]
pub struct Samples<'a> {
    /// One latent per sample.
    pub features: FeatureMatrix<'a>,
    /// One action per sample, row for row with `features`.
    pub actions: Actions<'a>,
}

/// What to select and how.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Request {
    /// The strategy.
    pub strategy: Strategy,
    /// β, as a count or a share of the pool.
    pub budget: Budget,
    /// Hyper-parameters.
    pub params: Params,
    /// Seed of the random strategy (the others are deterministic without one).
    pub seed: u64,
    /// Worker threads; `None` uses every available core.
    pub threads: Option<NonZeroUsize>,
}

/// Wall-clock time of each phase of [`select`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Timings {
    /// Validating both feature matrices (finite, non-zero rows) and their norms.
    pub check: Duration,
    /// The exact K_T-nearest-neighbour search.
    pub knn: Duration,
    /// U for every candidate.
    pub uncertainty: Duration,
    /// The strategy itself (ranking, redundancy, refinement, fill).
    pub strategy: Duration,
}

/// The selected tests and how they were chosen.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Exactly β distinct picks, in selection order.
    pub picks: Vec<Pick>,
    /// The strategy used.
    pub strategy: Strategy,
    /// β as resolved against the pool.
    pub budget: usize,
    /// Candidates in the pool.
    pub pool: usize,
    /// Parameters as given.
    pub params: Params,
    /// Values derived from them for this budget.
    pub effective: Effective,
    /// Time per phase.
    pub timings: Timings,
}

/// Select `request.budget` tests from `candidates` given `train`.
///
/// Checks everything a user can get wrong before any heavy work: row counts
/// of features against actions, feature and action dimensions, action kinds
/// (classes vs vectors), parameters, K_T against the training set, β against
/// the pool; then every feature row (finite, not all zero).
pub fn select(
    train: &Samples<'_>,
    candidates: &Samples<'_>,
    request: &Request,
) -> Result<Selection, SelectError> {
    let params = &request.params;
    let pool = candidates.features.rows();
    let budget = request.budget.resolve(pool)?;
    let prepared = prepare(train, candidates, params, request.threads)?;
    let start = Instant::now();
    let ranking = strategy::rank_by_uncertainty(&prepared.uncertainty);
    let ctx = strategy::Context {
        candidates: &prepared.candidates,
        uncertainty: &prepared.uncertainty,
        ranking: &ranking,
        budget,
        params,
        seed: request.seed,
        knn: &prepared.options,
    };
    let (picks, effective) = strategy::run(request.strategy, &ctx)?;
    let strategy_time = start.elapsed();

    Ok(Selection {
        picks,
        strategy: request.strategy,
        budget,
        pool,
        params: *params,
        effective,
        timings: Timings {
            strategy: strategy_time,
            ..prepared.timings
        },
    })
}

/// What every candidate scores before a strategy picks: the figures selection ranks by.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateScores {
    /// Mean cosine distance to the candidate's K_T nearest training latents.
    pub distance: Vec<f64>,
    /// The paper's uncertainty U.
    pub uncertainty: Vec<f64>,
}

/// Score every candidate as [`select`] does before choosing: its distance to the training
/// set and its uncertainty U (with the same checks).
pub fn candidate_scores(
    train: &Samples<'_>,
    candidates: &Samples<'_>,
    params: &Params,
    threads: Option<NonZeroUsize>,
) -> Result<CandidateScores, SelectError> {
    let prepared = prepare(train, candidates, params, threads)?;
    let distance = (0..prepared.neighbors.rows())
        .map(|row| {
            let d = prepared.neighbors.distances(row);
            let k = d.len().max(1) as f64;
            d.sum::<f64>() / k
        })
        .collect();
    Ok(CandidateScores {
        distance,
        uncertainty: prepared.uncertainty,
    })
}

/// The part of [`select`] every strategy shares: checks, the neighbour search, U.
struct Prepared<'a> {
    candidates: CheckedFeatures<'a>,
    neighbors: Neighbors,
    uncertainty: Vec<f64>,
    options: KnnOptions,
    timings: Timings,
}

/// Checks everything a user can get wrong before any heavy work: row counts
/// of features against actions, feature and action dimensions, action kinds
/// (classes vs vectors), parameters, K_T against the training set; then every feature
/// row (finite, not all zero). Then the neighbours and U.
fn prepare<'a>(
    train: &Samples<'a>,
    candidates: &Samples<'a>,
    params: &Params,
    threads: Option<NonZeroUsize>,
) -> Result<Prepared<'a>, SelectError> {
    params.validate()?;
    same_rows(train)?;
    same_rows(candidates)?;
    if train.features.dim() != candidates.features.dim() {
        return Err(SelectError::DimMismatch {
            what: "feature dimension",
            first: train.features.name().to_string(),
            first_dim: train.features.dim(),
            second: candidates.features.name().to_string(),
            second_dim: candidates.features.dim(),
        });
    }
    same_action_kind(&train.actions, &candidates.actions)?;
    if params.k_train > train.features.rows() {
        return Err(SelectError::Param {
            name: "k-train",
            value: params.k_train.to_string(),
            reason: format!(
                "asks for more neighbours than the training set ({}) has samples ({})",
                train.features.name(),
                train.features.rows()
            ),
        });
    }
    let threads = threads.unwrap_or_else(knn::default_threads);
    let options = KnnOptions {
        threads,
        ..KnnOptions::default()
    };

    let start = Instant::now();
    let train_checked = train.features.check(threads)?;
    let candidates_checked = candidates.features.check(threads)?;
    let check = start.elapsed();

    let start = Instant::now();
    let neighbors = knn::knn(
        &candidates_checked,
        &train_checked,
        params.k_train,
        &options,
    )?;
    let knn_time = start.elapsed();

    let start = Instant::now();
    let uncertainty =
        uncertainty::uncertainties(&neighbors, &train.actions, &candidates.actions, params);
    let uncertainty_time = start.elapsed();
    Ok(Prepared {
        candidates: candidates_checked,
        neighbors,
        uncertainty,
        options,
        timings: Timings {
            check,
            knn: knn_time,
            uncertainty: uncertainty_time,
            strategy: Duration::ZERO,
        },
    })
}

fn same_rows(samples: &Samples<'_>) -> Result<(), SelectError> {
    if samples.features.rows() == samples.actions.rows() {
        return Ok(());
    }
    Err(SelectError::RowMismatch {
        first: samples.features.name().to_string(),
        first_rows: samples.features.rows(),
        second: samples.actions.name().to_string(),
        second_rows: samples.actions.rows(),
    })
}

fn same_action_kind(train: &Actions<'_>, predictions: &Actions<'_>) -> Result<(), SelectError> {
    match (train.values(), predictions.values()) {
        (ActionValues::Classes(_), ActionValues::Classes(_)) => Ok(()),
        (ActionValues::Vectors { dim: a, .. }, ActionValues::Vectors { dim: b, .. }) if a == b => {
            Ok(())
        }
        (ActionValues::Vectors { dim: a, .. }, ActionValues::Vectors { dim: b, .. }) => {
            Err(SelectError::DimMismatch {
                what: "action dimension",
                first: train.name().to_string(),
                first_dim: a,
                second: predictions.name().to_string(),
                second_dim: b,
            })
        }
        _ => Err(SelectError::Array {
            path: predictions.name().into(),
            problem: format!(
                "the predictions are {} but the training actions ({}) are {}",
                kind(predictions),
                train.name(),
                kind(train)
            ),
            help: Some("both must be classes (--discrete) or both action vectors".to_string()),
        }),
    }
}

fn kind(actions: &Actions<'_>) -> &'static str {
    if actions.is_discrete() {
        "classes"
    } else {
        "action vectors"
    }
}
