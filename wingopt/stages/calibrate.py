"""Stage ``calibrate`` (SPEC §7; paper §3.7–3.8, App. D).

Calibration reads the calibration partition's labels and nothing of the test sets: the
support score of every partition (against the training features), the floors, and the
conformal quantiles of the four interval methods. Its outputs therefore carry no test
labels, and ``search`` can read them without any access to the ID-test or OOD sets.
It also records the directional sign statistics of the training partition and, from
features alone, the share of hidden-pool candidates certified for those signs.
Evaluation on the ID-test and OOD labels is the separate stage ``evaluate``.
"""

from __future__ import annotations

import time

import numpy as np
import pyarrow as pa

from wingopt.calibration.conformal import METHODS, OPT_TARGETS, ConformalIntervals
from wingopt.calibration.support import SupportScore, support_bin
from wingopt.conventions import ID_COLUMN, TARGET_COLUMNS, level_key
from wingopt.pipeline.errors import PipelineError
from wingopt.stages.partitions import ENSEMBLE, PARTITIONS, StoredPredictions, labels
from wingopt.surrogate.bundle import Bundle, features_matrix

N_BETA, N_R = TARGET_COLUMNS.index("N_beta"), TARGET_COLUMNS.index("N_r")


def _support_summary(d: dict[str, np.ndarray], thresholds: np.ndarray) -> dict:
    out = {}
    for part, v in d.items():
        b = np.bincount(support_bin(v, thresholds), minlength=len(thresholds) + 1) / len(v)
        out[part] = {"n": len(v), "min": float(v.min()), "p50": float(np.median(v)),
                     "p95": float(np.percentile(v, 95)), "max": float(v.max()), "bin_shares": b.tolist()}
    return out


def quantile_metrics(ci: ConformalIntervals) -> dict:
    """``global_<pct>`` and ``support_<pct>`` for every calibrated level, and where the
    order-statistic cap binds."""
    out = {}
    for v in ci.levels:
        out[f"global_{level_key(v)}"] = ci.quantile("global_joint", v)
        out[f"support_{level_key(v)}"] = ci.quantile("support_mondrian", v).tolist()
    out["capped"] = {f"{kind}_{level_key(v)}": ci.capped(method, v) for v in ci.levels
                     for kind, method in (("global", "global_joint"), ("support", "support_mondrian"))}
    return out


def threshold_metrics(ci: ConformalIntervals) -> dict:
    return {f"p{q:g}": float(t) for q, t in zip(ci.support_percentiles, ci.support_thresholds_)}


def run(inputs, params, ctx):
    p = params["calibrate"]
    workers = ctx.resources.get("execution", {}).get("workers", 1)
    bundle = Bundle.from_table(inputs["model"])
    selected = inputs["metrics"].get("selected", ENSEMBLE)
    if selected != ENSEMBLE:  # only the ensemble has a member spread to calibrate
        ctx.log(f"train selected {selected}; the intervals calibrate the physics ensemble, the only model with a "
                "member spread, and the certificate is the ensemble's")
    xs = {part: features_matrix(inputs[f"{part}_features"]) for part in PARTITIONS}
    ids = {part: inputs[f"{part}_features"].column(ID_COLUMN).to_pylist() for part in PARTITIONS}
    preds = StoredPredictions(inputs["predictions"], inputs["ensemble_sigma"], ids)

    t0 = time.perf_counter()
    support = SupportScore(p["neighbours"]).fit(xs["train"])
    d = {}
    for k, part in enumerate(PARTITIONS):
        ctx.progress("support scores (partitions)", k, len(PARTITIONS))
        d[part] = support.score(xs[part], workers=workers, exclude_self=part == "train")
    ctx.progress("support scores (partitions)", len(PARTITIONS), len(PARTITIONS))
    t1 = time.perf_counter()

    ci = ConformalIntervals(p["levels"], p["floor_quantile"], p["floor_fraction"], p["support_percentiles"])
    try:
        ci.conformalize(labels(inputs, "calibration"), preds.mean("calibration"), preds.sigma("calibration"),
                        bundle.y_scaler.std, d["calibration"])
    except ValueError as exc:
        raise PipelineError(f"calibrate: {exc}") from None
    quantiles = quantile_metrics(ci)
    capped = [k for k, v in quantiles["capped"].items() if np.any(v)]
    if capped:
        ctx.log(f"too few calibration rows for {', '.join(capped)}: the quantile is the largest score there, and "
                "its coverage is below nominal (n/(n+1))")

    # directional sign coexistence (paper §4.3): training labels; hidden-pool features only
    cert = p["certificate_level"]
    y_train = labels(inputs, "train")
    lo, hi = ci.predict_interval(preds.mean("hidden"), preds.sigma("hidden"), "global_joint", cert)
    directional = {
        "train_n_beta_positive": float(np.mean(y_train[:, N_BETA] > 0)),
        "train_n_r_negative": float(np.mean(y_train[:, N_R] < 0)),
        "train_both": float(np.mean((y_train[:, N_BETA] > 0) & (y_train[:, N_R] < 0))),
        "hidden_n_beta_certified": float(np.mean(lo[:, N_BETA] > 0)),
        "hidden_n_r_certified": float(np.mean(hi[:, N_R] < 0)),
        "hidden_both_certified": float(np.mean((lo[:, N_BETA] > 0) & (hi[:, N_R] < 0))),
    }

    thresholds = ci.support_thresholds_
    metrics = {
        "quantiles": quantiles,
        "support_thresholds": threshold_metrics(ci),
        "floors": dict(zip(TARGET_COLUMNS, map(float, ci.floors_))),
        "calibration_bin_counts": ci.bin_counts_.tolist(),
        "n_calibration": ci.n_calibration_,
        "support": _support_summary(d, thresholds),
        "directional": directional,
        "certificate": {"method": "global_joint", "level": cert, "targets": list(OPT_TARGETS), "model": ENSEMBLE,
                        "selected_by_train": selected},
        "methods": list(METHODS),
        "timing": {"support_seconds": round(t1 - t0, 3)},
    }
    support_table = pa.table({
        ID_COLUMN: pa.array([i for part in PARTITIONS for i in ids[part]]),
        "partition": pa.array([part for part in PARTITIONS for _ in ids[part]]),
        "d20": pa.array(np.concatenate([d[part] for part in PARTITIONS]), pa.float64()),
        "support_bin": pa.array(np.concatenate([support_bin(d[part], thresholds) for part in PARTITIONS]),
                                pa.int64()),
    })
    return {"intervals": {**ci.to_dict(), "certificate_level": cert, "neighbours": support.k},
            "support": support_table, "metrics": metrics}
