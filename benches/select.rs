//! Criterion benchmarks of test selection at a size that runs in seconds:
//! 20 000 training latents × 512 dims, 500 candidates, K_T = 100.
//! (`vlamotor bench select` and `benches/select_compare.sh` time the full
//! 100k × 2k × 4096 case against numpy.)

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use vlamotor::select::{
    self, Actions, Budget, FeatureMatrix, KnnOptions, Params, Request, Samples, Strategy, knn,
    synth,
};

const N_TRAIN: usize = 20_000;
const N_CAND: usize = 500;
const DIM: usize = 512;

fn benches(c: &mut Criterion) {
    let threads = knn::default_threads();
    let train = synth::features(N_TRAIN, DIM, 1, threads);
    let cand = synth::features(N_CAND, DIM, 2, threads);
    let train_actions = synth::vectors(N_TRAIN, 7, 3);
    let predictions = synth::vectors(N_CAND, 7, 4);
    let train_m = FeatureMatrix::from_f32("train", DIM, &train).unwrap();
    let cand_m = FeatureMatrix::from_f32("candidates", DIM, &cand).unwrap();
    let train_c = train_m.check(threads).unwrap();
    let cand_c = cand_m.check(threads).unwrap();

    let mut group = c.benchmark_group("select");
    group.sample_size(10);
    group.bench_function("knn_20000x500x512_k100", |b| {
        b.iter(|| {
            knn::knn(
                black_box(&cand_c),
                black_box(&train_c),
                100,
                &KnnOptions::default(),
            )
            .unwrap()
        })
    });
    group.bench_function("check_norms_20000x512", |b| {
        b.iter(|| black_box(train_m).check(threads).unwrap())
    });
    let train_s = Samples {
        features: train_m,
        actions: Actions::vectors("train actions", &train_actions, 7).unwrap(),
    };
    let cand_s = Samples {
        features: cand_m,
        actions: Actions::vectors("predictions", &predictions, 7).unwrap(),
    };
    for strategy in Strategy::ALL {
        let request = Request {
            strategy,
            budget: Budget::Percent(5.0),
            params: Params::default(),
            seed: 0,
            threads: None,
        };
        group.bench_function(format!("select_{strategy}_5pct"), |b| {
            b.iter(|| select::select(black_box(&train_s), black_box(&cand_s), &request).unwrap())
        });
    }
    group.finish();
}

criterion_group!(select_benches, benches);
criterion_main!(select_benches);
