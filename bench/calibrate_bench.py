"""Support score and interval cost at paper scale (``make bench``).

The support score ``d20`` of 50,000 queries against 100,000 training points (the issue's
target: under 30 s on 2 cores), with features built like the study's: the eight inputs
drawn uniformly in the design box and the four derived columns (S, AR, mac, q) computed
from them, so the 12 features have the real intrinsic dimension of 8. A brute-force
numpy d20 on 1,000 of the queries, in the same process, is the baseline; the ratio is
reported. Then the conformal step at paper size: ``conformalize`` on 15,000 calibration
rows and ``predict_interval`` for the search's 3 x 16,384 rows in each method.

    python bench/calibrate_bench.py [--train N] [--queries M] [--workers W] [--uniform]

``--uniform`` draws all 12 features independently (intrinsic dimension 12, the hardest
case for a k-d tree) instead.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from wingopt.calibration.conformal import METHODS, ConformalIntervals
from wingopt.calibration.support import SupportScore
from wingopt.conventions import BOUNDS, INPUT_COLUMNS, TARGET_COLUMNS, dynamic_pressure, reference_geometry

LIMIT_S = 30.0


def features(n: int, seed: int, uniform: bool = False) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if uniform:
        return rng.uniform(size=(n, 12))
    c = {k: rng.uniform(*BOUNDS[k], size=n) for k in INPUT_COLUMNS}
    S, AR, mac = reference_geometry(c["c_r"], c["b"], c["taper"])
    return np.column_stack([*(c[k] for k in INPUT_COLUMNS), S, AR, mac, dynamic_pressure(c["V"])])


def brute_d20(s: SupportScore, x_train: np.ndarray, q: np.ndarray) -> np.ndarray:
    a, b = s.scaler_.transform(x_train), s.scaler_.transform(q)
    out = np.empty(len(b))
    for i in range(0, len(b), 100):
        d = np.sqrt(((b[i:i + 100, None, :] - a[None]) ** 2).sum(axis=2))
        out[i:i + 100] = np.sort(np.partition(d, 19, axis=1)[:, :20], axis=1).mean(axis=1)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--train", type=int, default=100_000)
    ap.add_argument("--queries", type=int, default=50_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--uniform", action="store_true")
    a = ap.parse_args()
    x, q = features(a.train, 1, a.uniform), features(a.queries, 2, a.uniform)

    t0 = time.perf_counter()
    s = SupportScore().fit(x)
    d = s.score(q, workers=a.workers)
    kd = time.perf_counter() - t0
    n_base = min(1000, a.queries)
    t0 = time.perf_counter()
    base = brute_d20(s, x, q[:n_base])
    brute = (time.perf_counter() - t0) * a.queries / n_base
    assert np.allclose(base, d[:n_base], rtol=1e-12, atol=0), "cKDTree and brute force disagree"
    kind = "uniform 12-D" if a.uniform else "study-like (8 inputs + 4 derived)"
    print(f"d20 of {a.queries:,} queries against {a.train:,} training points, {kind} features, {a.workers} workers: "
          f"{kd:.1f} s (limit {LIMIT_S:.0f} s: {'PASS' if kd < LIMIT_S else 'FAIL'}); "
          f"brute-force numpy projected {brute:.0f} s from {n_base:,} queries = {brute / kd:.0f}x slower")

    rng = np.random.default_rng(3)
    J = len(TARGET_COLUMNS)
    n_cal, n_query = 15_000, 3 * 16_384
    sigma = rng.lognormal(-3, 0.4, size=(n_cal + n_query, J))
    mu = rng.normal(size=sigma.shape)
    y = mu + 1.5 * sigma * rng.standard_t(5, size=sigma.shape)
    dd = rng.gamma(9, 0.15, size=len(mu))
    t0 = time.perf_counter()
    ci = ConformalIntervals().conformalize(y[:n_cal], mu[:n_cal], sigma[:n_cal], np.ones(J), dd[:n_cal])
    t1 = time.perf_counter()
    for m in METHODS:
        ci.predict_interval(mu[n_cal:], sigma[n_cal:], m, 0.95, support=dd[n_cal:])
    t2 = time.perf_counter()
    print(f"conformalize on {n_cal:,} rows: {t1 - t0:.3f} s; predict_interval on {n_query:,} rows, "
          f"all {len(METHODS)} methods: {t2 - t1:.3f} s")
    if kd >= LIMIT_S:
        sys.exit(f"support score over its {LIMIT_S:.0f} s target")


if __name__ == "__main__":
    main()
