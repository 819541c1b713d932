//! Invariants of every selection strategy on random data, and the API's input checks.

use std::num::NonZeroUsize;

use proptest::prelude::*;
use vlamotor::select::{
    self, Actions, Budget, FeatureMatrix, Params, RefineStrength, Request, Samples, SelectError,
    Strategy, synth,
};

struct Data {
    dim: usize,
    train: Vec<f32>,
    cand: Vec<f32>,
    train_classes: Vec<i64>,
    cand_classes: Vec<i64>,
    train_vectors: Vec<f32>,
    cand_vectors: Vec<f32>,
}

impl Data {
    fn new(n_train: usize, n_cand: usize, dim: usize, seed: u64, duplicates: bool) -> Data {
        let one = NonZeroUsize::MIN;
        let mut cand = synth::features(n_cand, dim, seed ^ 7, one);
        if duplicates {
            // Copy the first rows over later ones: exact ties in distance and U.
            for r in (n_cand / 2)..n_cand {
                let src = (r % 3) * dim;
                cand.copy_within(src..src + dim, r * dim);
            }
        }
        Data {
            dim,
            train: synth::features(n_train, dim, seed, one),
            cand,
            train_classes: synth::classes(n_train, 4, seed ^ 1),
            cand_classes: synth::classes(n_cand, 4, seed ^ 2),
            train_vectors: synth::vectors(n_train, 3, seed ^ 3),
            cand_vectors: synth::vectors(n_cand, 3, seed ^ 4),
        }
    }

    fn samples(&self, discrete: bool) -> (Samples<'_>, Samples<'_>) {
        let (ta, ca) = if discrete {
            (
                Actions::classes("train actions", &self.train_classes),
                Actions::classes("predictions", &self.cand_classes),
            )
        } else {
            (
                Actions::vectors("train actions", &self.train_vectors, 3).unwrap(),
                Actions::vectors("predictions", &self.cand_vectors, 3).unwrap(),
            )
        };
        (
            Samples {
                features: FeatureMatrix::from_f32("train", self.dim, &self.train).unwrap(),
                actions: ta,
            },
            Samples {
                features: FeatureMatrix::from_f32("candidates", self.dim, &self.cand).unwrap(),
                actions: ca,
            },
        )
    }
}

fn request(strategy: Strategy, budget: Budget, k_train: usize, threads: usize) -> Request {
    Request {
        strategy,
        budget,
        params: Params {
            k_train,
            k_redundancy: 3,
            ..Params::default()
        },
        seed: 42,
        threads: NonZeroUsize::new(threads),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]

    #[test]
    fn every_strategy_returns_exactly_beta_distinct_picks_deterministically(
        seed in any::<u64>(),
        n_cand in 1usize..40,
        beta_share in 0.0f64..1.0,
        n_train in 1usize..30,
        k in 1usize..10,
        discrete in any::<bool>(),
        duplicates in any::<bool>(),
    ) {
        let data = Data::new(n_train, n_cand, 6, seed, duplicates);
        let (train, cand) = data.samples(discrete);
        let beta = ((beta_share * n_cand as f64) as usize).clamp(1, n_cand);
        let k = k.min(n_train);
        for strategy in Strategy::ALL {
            let sel = select::select(&train, &cand, &request(strategy, Budget::Count(beta), k, 1)).unwrap();
            prop_assert_eq!(sel.picks.len(), beta);
            let mut idx: Vec<usize> = sel.picks.iter().map(|p| p.index).collect();
            idx.sort_unstable();
            idx.dedup();
            prop_assert_eq!(idx.len(), beta, "{} returned duplicates", strategy);
            prop_assert!(idx.iter().all(|&i| i < n_cand));
            prop_assert!(sel.picks.iter().all(|p| p.uncertainty.is_finite()));
            // Same inputs, same picks, with any number of threads.
            let again = select::select(&train, &cand, &request(strategy, Budget::Count(beta), k, 3)).unwrap();
            prop_assert_eq!(&sel.picks, &again.picks);
        }
    }
}

#[test]
fn inconsistent_inputs_are_rejected_before_any_work() {
    let data = Data::new(10, 8, 4, 1, false);
    let (train, cand) = data.samples(false);
    let req = request(Strategy::Vlamotor, Budget::Count(3), 5, 1);

    let short = Samples {
        actions: Actions::vectors("short.npy", &data.train_vectors[..27], 3).unwrap(),
        ..train
    };
    let err = select::select(&short, &cand, &req).unwrap_err();
    assert!(
        matches!(
            err,
            SelectError::RowMismatch {
                first_rows: 10,
                second_rows: 9,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("short.npy"), "{err}");

    let narrow = Samples {
        features: FeatureMatrix::from_f32("narrow", 2, &data.cand[..16]).unwrap(),
        ..cand
    };
    assert!(matches!(
        select::select(&train, &narrow, &req),
        Err(SelectError::DimMismatch { .. })
    ));

    let classes = Samples {
        actions: Actions::classes("classes.npy", &data.cand_classes),
        ..cand
    };
    let err = select::select(&train, &classes, &req).unwrap_err();
    assert!(err.to_string().contains("classes"), "{err}");

    let err = select::select(
        &train,
        &cand,
        &request(Strategy::Vlamotor, Budget::Count(9), 5, 1),
    )
    .unwrap_err();
    assert!(matches!(err, SelectError::Budget { pool: 8, .. }), "{err}");

    let err = select::select(
        &train,
        &cand,
        &request(Strategy::Vlamotor, Budget::Count(3), 11, 1),
    )
    .unwrap_err();
    assert!(err.to_string().contains("--k-train 11"), "{err}");

    let bad_tau = Request {
        params: Params {
            tau: -1.0,
            ..Params::default()
        },
        ..req
    };
    assert!(matches!(
        select::select(&train, &cand, &bad_tau),
        Err(SelectError::Param { name: "tau", .. })
    ));
}

#[test]
fn zero_and_non_finite_rows_are_named() {
    let mut data = Data::new(10, 8, 4, 1, false);
    data.cand[5 * 4..6 * 4].fill(0.0);
    let (train, cand) = data.samples(true);
    let err = select::select(
        &train,
        &cand,
        &request(Strategy::Random, Budget::Count(2), 3, 2),
    )
    .unwrap_err();
    assert!(matches!(err, SelectError::ZeroRow { row: 5, .. }), "{err}");
    assert!(err.to_string().starts_with("candidates, row 5"), "{err}");

    let mut data = Data::new(10, 8, 4, 1, false);
    data.train[7 * 4 + 2] = f32::NAN;
    let (train, cand) = data.samples(true);
    let err = select::select(
        &train,
        &cand,
        &request(Strategy::Random, Budget::Count(2), 3, 2),
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            SelectError::NonFinite {
                row: 7,
                column: 2,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn a_fixed_zero_strength_is_the_uncertainty_baseline() {
    let data = Data::new(50, 40, 8, 3, true);
    let (train, cand) = data.samples(false);
    let mut ours = request(Strategy::Vlamotor, Budget::Percent(25.0), 10, 2);
    ours.params.refine = RefineStrength::Fixed(0.0);
    let a = select::select(&train, &cand, &ours).unwrap();
    let b = select::select(
        &train,
        &cand,
        &request(Strategy::Uncertainty, Budget::Percent(25.0), 10, 2),
    )
    .unwrap();
    let ia: Vec<usize> = a.picks.iter().map(|p| p.index).collect();
    let ib: Vec<usize> = b.picks.iter().map(|p| p.index).collect();
    assert_eq!(ia, ib);
    assert_eq!(a.effective.replaced, Some(0));
}
