"""Development holdout for the surrogate's extrapolation levers (issue 21).

The sealed ID-test and OOD labels judge a configuration once, in ``evaluate``; levers are
developed here instead, on a *structured development holdout carved from the training and
validation partitions* of an existing study: the six OOD rules of ``split``
(``wingopt.data.splitting.assign_ood``) applied inside ``train`` + ``validation``, taking
the same share of that pool as the study's OOD set takes of the database; a seeded random
dev-ID test of the same size from what is left; the rest keeps its role (training or
validation). The script reads only ``split.train_*`` and ``split.validation_*``.

For each configuration of ``train.priors`` it trains the dual-head ensemble with the
study preset's settings on dev-train (early stopping on dev-validation) and prints the
ensemble's mean NRMSE (training sd) on dev-ID and dev-OOD, per OOD category and, with
``--per-target``, per target, and the training time as a ratio to the first configuration.

    python bench/dev_holdout.py --workspace W --preset quick \\
        --config none --config lever_arm --config lift_slope,induced_drag,lever_arm,root_loads,dimensional

``--prior-only`` prints, for each configuration, the least-squares baselines alone (no
network, in seconds): per target with a prior, the NRMSE by the dev-train sd on dev-ID and
dev-OOD.

``--loo`` adds, after the given configurations, all the groups (seven since the ``tail`` and
``camber`` groups were added; five in the first measurements) and each leave-one-out
combination (all but one group), so each prior's marginal effect is measured.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import pyarrow.parquet as pq

from wingopt.conventions import TARGET_COLUMNS
from wingopt.data.splitting import OOD_CATEGORIES, assign_ood
from wingopt.pipeline.presets import load_preset
from wingopt.surrogate.bundle import Bundle, features_matrix, targets_matrix
from wingopt.surrogate.fit import FitConfig, fit_networks
from wingopt.surrogate.priors import GROUPS, PhysicsPrior
from wingopt.surrogate.scaling import Standardizer
from wingopt.surrogate.selection import nrmse_train_sd
from wingopt.surrogate.suite import learned_targets


def pool(workspace: str):
    """Features, labels, columns and source partition of ``train`` + ``validation``."""
    xs, ys, cols, part = [], [], {}, []
    for name in ("train", "validation"):
        f = pq.read_table(f"{workspace}/artifacts/split/{name}_features.parquet")
        lab = pq.read_table(f"{workspace}/artifacts/split/{name}_labels.parquet")
        xs.append(features_matrix(f))
        ys.append(targets_matrix(lab))
        here = {c: t.column(c).to_numpy() for t in (lab, f) for c in t.column_names}
        for c, v in here.items():
            cols.setdefault(c, []).append(v)
        part += [name] * len(f)
    return (np.concatenate(xs), np.concatenate(ys), {c: np.concatenate(v) for c, v in cols.items()},
            np.array(part))


def carve(cols: dict, part: np.ndarray, ood_share: float, seed: int) -> dict[str, np.ndarray]:
    """Row masks of dev-train, dev-validation, dev-ID and dev-OOD, and the dev-OOD categories."""
    n = len(part)
    per_category = int(round(ood_share * n / len(OOD_CATEGORIES)))
    cat, _ = assign_ood(cols, per_category)
    rest = np.flatnonzero(cat < 0)
    dev_id = np.zeros(n, bool)
    dev_id[np.random.default_rng(seed).choice(rest, size=len(OOD_CATEGORIES) * per_category, replace=False)] = True
    free = (cat < 0) & ~dev_id
    return {"train": free & (part == "train"), "validation": free & (part == "validation"), "id": dev_id,
            "ood": cat >= 0, "category": cat}


def evaluate(groups: tuple[str, ...], x, y, rows, preset, seed: int, epochs: int | None = None,
             prior_scaling: str = "label") -> dict:
    p = load_preset(preset, [f"train.epochs={epochs}"] if epochs else [])
    tr, va = rows["train"], rows["validation"]
    sx, sy = Standardizer.fit(x[tr]), Standardizer.fit(y[tr])
    prior = PhysicsPrior(groups).fit(x[tr], y[tr]) if groups else None
    if prior is not None and prior_scaling == "residual":
        prior.scale_residuals(sy.transform(y[tr]), x[tr], sy.std)
    cfg = FitConfig.from_settings(p.train, seed, "cpu")
    t0 = time.perf_counter()
    fit = fit_networks(sx.transform(x[tr]), learned_targets(y[tr], x[tr], sy, prior), sx.transform(x[va]),
                       learned_targets(y[va], x[va], sy, prior), cfg)
    seconds = time.perf_counter() - t0
    bundle = Bundle(x_scaler=sx, y_scaler=sy, ensemble=fit.ensemble, compact=fit.compact, ridge=None, lightgbm=[],
                    prior=prior)

    def score(mask):
        return nrmse_train_sd(y[mask], bundle.members(x[mask]).mean(axis=0), sy.std)

    out = {"id": score(rows["id"]), "ood": score(rows["ood"])}
    for k, c in enumerate(OOD_CATEGORIES):
        out[c] = score(rows["category"] == k)
    return {"nrmse": {k: float(v.mean()) for k, v in out.items()},
            "per_target": {k: dict(zip(TARGET_COLUMNS, np.round(v, 4).tolist())) for k, v in out.items()
                           if k in ("id", "ood")},
            "seconds": seconds}


def prior_only(groups: tuple[str, ...], x, y, rows) -> dict:
    """The least-squares baseline alone (no network): NRMSE by the dev-train sd, per target
    with a prior, on dev-ID and dev-OOD."""
    tr = rows["train"]
    prior = PhysicsPrior(groups).fit(x[tr], y[tr])
    sd = y[tr].std(axis=0)
    out = {}
    for k in ("id", "ood"):
        err = nrmse_train_sd(y[rows[k]], prior.predict(x[rows[k]]), sd)
        out[k] = {t: round(float(err[TARGET_COLUMNS.index(t)]), 4) for t in prior.targets}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workspace", required=True)
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--loo", action="store_true", help="also all the groups and every all-but-one combination")
    ap.add_argument("--config", action="append", default=[],
                    help="comma-separated train.priors groups, or 'none' (repeat for several)")
    ap.add_argument("--ood-share", type=float, default=0.08, help="share of the pool in dev-OOD (paper: 12k/150k)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--epochs", type=int, help="override the preset's train.epochs (a cheaper ablation)")
    ap.add_argument("--per-target", action="store_true")
    ap.add_argument("--prior-scaling", choices=("label", "residual"), default="label",
                    help="train.prior_scaling of every configuration with priors")
    ap.add_argument("--json", help="also write the results here")
    ap.add_argument("--prior-only", action="store_true",
                    help="only the least-squares baselines (no network): per target, dev-ID and dev-OOD")
    a = ap.parse_args()
    x, y, cols, part = pool(a.workspace)
    rows = carve(cols, part, a.ood_share, a.seed)
    print(f"dev-train {rows['train'].sum()}, dev-validation {rows['validation'].sum()}, dev-ID {rows['id'].sum()}, "
          f"dev-OOD {rows['ood'].sum()} (from {len(part)} training + validation rows of {a.workspace})")
    if a.prior_only:
        results = {}
        for config in (c for c in a.config if c != "none"):  # no prior: nothing to fit
            r = results[config] = prior_only(tuple(config.split(",")), x, y, rows)
            print(config)
            for t in r["id"]:
                print(f"    {t:9s} dev-ID {r['id'][t]:.4f}  dev-OOD {r['ood'][t]:.4f}")
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(results, fh, indent=1)
        return
    configs = list(a.config)
    if a.loo:
        configs += [",".join(GROUPS)] + [",".join(g for g in GROUPS if g != left) for left in GROUPS]
    results, base = {}, None
    for config in configs:
        groups = () if config == "none" else tuple(config.split(","))
        r = evaluate(groups, x, y, rows, a.preset, a.seed, a.epochs, a.prior_scaling)
        base = base or r["seconds"]
        results[config] = r
        n = r["nrmse"]
        print(f"{config:60s} ID {n['id']:.4f}  OOD {n['ood']:.4f}  OOD/ID {n['ood'] / n['id']:.2f}  "
              f"time x{r['seconds'] / base:.2f}")
        print("    " + "  ".join(f"{c} {n[c]:.4f}" for c in OOD_CATEGORIES))
        if a.per_target:
            for k in ("id", "ood"):
                print(f"    {k}: " + " ".join(f"{t} {v:.3f}" for t, v in r["per_target"][k].items()))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(results, fh, indent=1)


if __name__ == "__main__":
    main()
