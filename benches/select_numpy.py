#!/usr/bin/env python3
"""Exact cosine k-nearest neighbours with numpy: the baseline for `vlamotor bench select`.

Same sizes and the same method as the Rust search: uniform random latents in
[-1, 1), rows normalised in place, the training set multiplied in row blocks
(`cand @ block.T`, OpenBLAS), and a running top-K per candidate kept with
argpartition (no full sort). Prints the time of normalisation and search
separately; data generation is not counted.

    python3 benches/select_numpy.py --n-train 100000 --n-cand 2000 --dim 4096 [--json]
"""

import argparse
import json
import os
import time

import numpy as np


def normalise_(x: np.ndarray) -> None:
    """Scale each row to unit length in place, without a full-size temporary."""
    norms = np.sqrt(np.einsum("ij,ij->i", x, x, dtype=np.float64)).astype(np.float32)
    x /= norms[:, None]


def search(cand: np.ndarray, train: np.ndarray, k: int, block: int):
    """Top-k cosine similarities (rows already unit length), best first."""
    n_cand = cand.shape[0]
    best_sim = np.full((n_cand, k), -np.inf, dtype=np.float32)
    best_idx = np.zeros((n_cand, k), dtype=np.int64)
    for start in range(0, train.shape[0], block):
        sims = cand @ train[start : start + block].T
        idx = np.broadcast_to(np.arange(start, start + sims.shape[1]), sims.shape)
        all_sim = np.concatenate([best_sim, sims], axis=1)
        all_idx = np.concatenate([best_idx, idx], axis=1)
        part = np.argpartition(-all_sim, k - 1, axis=1)[:, :k]
        best_sim = np.take_along_axis(all_sim, part, axis=1)
        best_idx = np.take_along_axis(all_idx, part, axis=1)
    order = np.argsort(-best_sim, axis=1, kind="stable")
    return np.take_along_axis(best_sim, order, axis=1), np.take_along_axis(best_idx, order, axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-train", type=int, default=100_000)
    parser.add_argument("--n-cand", type=int, default=2_000)
    parser.add_argument("--dim", type=int, default=4096)
    parser.add_argument("--k", type=int, default=100)
    parser.add_argument("--block", type=int, default=8192)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()

    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    train = rng.random((args.n_train, args.dim), dtype=np.float32)
    train *= 2.0
    train -= 1.0
    cand = rng.random((args.n_cand, args.dim), dtype=np.float32)
    cand *= 2.0
    cand -= 1.0
    t1 = time.perf_counter()
    normalise_(train)
    normalise_(cand)
    t2 = time.perf_counter()
    sims, _ = search(cand, train, args.k, args.block)
    t3 = time.perf_counter()

    flops = 2.0 * args.n_train * args.n_cand * args.dim
    report = {
        "n_train": args.n_train,
        "n_cand": args.n_cand,
        "dim": args.dim,
        "k": args.k,
        "numpy": np.__version__,
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS", "default"),
        "timings_ms": {
            "generate": round((t1 - t0) * 1e3, 3),
            "normalise": round((t2 - t1) * 1e3, 3),
            "search": round((t3 - t2) * 1e3, 3),
            "total": round((t3 - t1) * 1e3, 3),
        },
        "search_gflops": round(flops / (t3 - t2) / 1e9, 1),
        "mean_top1_similarity": float(sims[:, 0].mean()),
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        t = report["timings_ms"]
        print(f"numpy {np.__version__}: exact {args.k}-NN of {args.n_cand} in {args.n_train} x {args.dim}")
        print(f"  normalise {t['normalise']:10.1f} ms")
        print(f"  search    {t['search']:10.1f} ms  ({report['search_gflops']} GFLOP/s)")
        print(f"  total     {t['total']:10.1f} ms  (generation {t['generate']:.1f} ms, not counted)")


if __name__ == "__main__":
    main()
