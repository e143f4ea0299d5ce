"""Training time of the surrogates at quick and paper scale (``make bench``).

Synthetic smooth data with the shapes of the real partitions (the cost of training does
not depend on the values): quick = 9,731 training / 2,000 validation rows with the quick
preset's settings; paper = 73,000 / 15,000 rows with the paper's (12 epochs, batch 4096,
150 LightGBM trees per target). It times the networks, the 16 LightGBM fits, and the
predictions of all five models on every row of the study (20,000 or 150,000), and
prints each part and the total's ratio to the quick run measured in the same process.

    python bench/train_bench.py [--paper-epochs N]   # N < 12 projects 12 epochs linearly
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from wingopt.pipeline.presets import load_preset
from wingopt.surrogate.baselines import Ridge, fit_lightgbm
from wingopt.surrogate.bundle import Bundle
from wingopt.surrogate.fit import FitConfig, fit_networks
from wingopt.surrogate.scaling import Standardizer


def data(n: int, seed: int):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 12))
    w = np.random.default_rng(0).normal(size=(12, 16)) / 4
    return x, np.tanh(x @ w) + 0.1 * np.sin(3 * x[:, :1])


def run(n_train: int, n_val: int, n_cases: int, preset: str, epochs: int | None = None) -> dict:
    p = load_preset(preset)
    x, y = data(n_train, 1)
    xv, yv = data(n_val, 2)
    cfg = FitConfig(members=p.train.members, epochs=epochs or p.train.epochs, batch_size=p.train.batch_size_cpu,
                    lr=p.train.lr, weight_decay=p.train.weight_decay, delta=p.train.smooth_l1_delta, seed=0)
    fit = fit_networks(x, y, xv, yv, cfg)
    t = time.perf_counter()
    texts = fit_lightgbm(x, y, p.lightgbm.model_dump(), seed=0, threads=2)
    lgb = time.perf_counter() - t
    bundle = Bundle(Standardizer.fit(x), Standardizer.fit(y), fit.ensemble, fit.compact, Ridge.fit(x, y, 1e-4), texts,
                    threads=2)
    t = time.perf_counter()
    bundle.predict_all(data(n_cases, 3)[0])
    pred = time.perf_counter() - t
    nets = fit.seconds * (p.train.epochs / cfg.epochs)
    return {"networks_s": nets, "lightgbm_s": lgb, "predict_s": pred, "total_s": nets + lgb + pred,
            "epochs_run": cfg.epochs}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--paper-epochs", type=int, default=12)
    a = ap.parse_args()
    quick = run(9_731, 2_000, 20_000, "quick")
    paper = run(73_000, 15_000, 150_000, "paper", a.paper_epochs)
    print(f"{'scale':8s} {'networks s':>11s} {'LightGBM s':>11s} {'predict s':>10s} {'total s':>9s} {'x quick':>8s}")
    for name, r in (("quick", quick), ("paper", paper)):
        print(f"{name:8s} {r['networks_s']:11.1f} {r['lightgbm_s']:11.1f} {r['predict_s']:10.1f} {r['total_s']:9.1f} "
              f"{r['total_s'] / quick['total_s']:8.2f}")
    if paper["epochs_run"] != 12:
        print(f"(paper networks projected linearly from {paper['epochs_run']} epochs)")


if __name__ == "__main__":
    main()
