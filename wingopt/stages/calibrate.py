"""Stage ``calibrate`` (SPEC §7; paper §3.7–3.8, §4.1–4.2, App. D, Tables 5–6).

Calibration uses the calibration partition only: the support score of every partition
(against the training features), the floors, and the conformal quantiles of the four
interval methods. Evaluation then unseals the ID-test and OOD labels, which the seal
rules allow only because ``train.model`` is recorded in the lock and is an input of
this stage: the models evaluated are the locked ones, and their predictions are
``train.predictions``, made before any test label was read. Hidden-pool labels are never
read; the hidden pool enters only through its features (support score, certification).
"""

from __future__ import annotations

import time

import numpy as np
import pyarrow as pa

from wingopt.calibration.conformal import METHODS, OPT_TARGETS, ConformalIntervals
from wingopt.calibration.evaluation import interval_quality, point_quality
from wingopt.calibration.support import SupportScore, support_bin
from wingopt.conventions import ID_COLUMN, TARGET_COLUMNS
from wingopt.pipeline.errors import PipelineError
from wingopt.stages.partitions import labels
from wingopt.surrogate.bundle import MODELS, Bundle, features_matrix, targets_matrix

PARTITIONS = ("train", "validation", "calibration", "id_test", "ood", "hidden")
EVALUATED = ("id_test", "ood")
ENSEMBLE = "physics_ensemble"
N_BETA, N_R = TARGET_COLUMNS.index("N_beta"), TARGET_COLUMNS.index("N_r")


class _Predictions:
    """``train.predictions`` and ``train.ensemble_sigma`` as matrices per partition and model,
    checked to hold each partition's cases in split's order."""

    def __init__(self, predictions: pa.Table, sigma: pa.Table, ids: dict[str, list]):
        self.ids = ids
        self._pred = self._index(predictions, ("partition", "model"))
        self._sigma = self._index(sigma, ("partition",))

    def _index(self, table: pa.Table, keys: tuple[str, ...]) -> dict:
        case = table.column(ID_COLUMN).to_numpy(zero_copy_only=False)
        y = targets_matrix(table)
        names, code = [], np.zeros(table.num_rows, dtype=np.int64)
        for k in keys:  # one integer code per key combination
            values, inverse = np.unique(table.column(k).to_numpy(zero_copy_only=False), return_inverse=True)
            names.append(values)
            code = code * len(values) + inverse
        order = np.argsort(code, kind="stable")  # stable: rows keep their stored order
        groups = np.split(order, np.flatnonzero(np.diff(code[order])) + 1)
        out = {}
        for rows in groups:
            c, key = int(code[rows[0]]), []
            for values in reversed(names):
                c, r = divmod(c, len(values))
                key.append(str(values[r]))
            key = tuple(reversed(key))
            expected = self.ids.get(key[0])
            if expected is not None and case[rows].tolist() != expected:
                raise PipelineError(f"train outputs for partition {key[0]} do not hold split's cases in split's "
                                    "order")
            out[key] = y[rows]
        return out

    def mean(self, part: str, model: str = ENSEMBLE) -> np.ndarray:
        try:
            return self._pred[(part, model)]
        except KeyError:
            raise PipelineError(f"train.predictions holds no {model} predictions of partition {part}") from None

    def sigma(self, part: str) -> np.ndarray:
        try:
            return self._sigma[(part,)]
        except KeyError:
            raise PipelineError(f"train.ensemble_sigma holds no rows of partition {part}") from None


def _pct_key(p: float) -> str:
    return f"p{p:g}"


def _level_key(level: float) -> str:
    return f"{100 * level:g}"


def _subsets(ood_features: pa.Table) -> dict[str, tuple[str, np.ndarray | None]]:
    """Evaluation subsets: the ID test, the whole OOD set and each OOD category."""
    subsets = {"id_test": ("id_test", None), "ood": ("ood", None)}
    cats = np.asarray(ood_features.column("ood_category").to_pylist(), dtype=object)
    for c in dict.fromkeys(cats.tolist()):
        subsets[f"ood:{c}"] = ("ood", cats == c)
    return subsets


def run(inputs, params, ctx):
    p = params["calibrate"]
    workers = ctx.resources.get("execution", {}).get("workers", 1)
    bundle = Bundle.from_table(inputs["model"])
    selected = inputs["metrics"].get("selected", ENSEMBLE)
    if selected != ENSEMBLE:  # only the ensemble has a member spread to calibrate
        ctx.log(f"train selected {selected}; the intervals calibrate the physics ensemble, the only model with a "
                "member spread, and the certificate is the ensemble's")
    s_train = bundle.y_scaler.std
    xs = {part: features_matrix(inputs[f"{part}_features"]) for part in PARTITIONS}
    ids = {part: inputs[f"{part}_features"].column(ID_COLUMN).to_pylist() for part in PARTITIONS}
    preds = _Predictions(inputs["predictions"], inputs["ensemble_sigma"], ids)

    # support score of every partition against the training features
    t0 = time.perf_counter()
    support = SupportScore(p["neighbours"]).fit(xs["train"])
    d = {}
    for k, part in enumerate(PARTITIONS):
        ctx.progress("support scores (partitions)", k, len(PARTITIONS))
        d[part] = support.score(xs[part], workers=workers, exclude_self=part == "train")
    ctx.progress("support scores (partitions)", len(PARTITIONS), len(PARTITIONS))
    t1 = time.perf_counter()

    # calibration: the calibration partition only
    y_cal = labels(inputs, "calibration")
    ci = ConformalIntervals(p["levels"], p["floor_quantile"], p["floor_fraction"], p["support_percentiles"])
    try:
        ci.conformalize(y_cal, preds.mean("calibration"), preds.sigma("calibration"), s_train, d["calibration"])
    except ValueError as exc:
        raise PipelineError(f"calibrate: {exc}") from None

    # evaluation: ID test and OOD labels, unsealed because train.model is locked
    y = {part: labels(inputs, part) for part in EVALUATED}
    subsets = _subsets(inputs["ood_features"])
    point_rows, cover_rows = [], []
    nrmse, r2_min, nrmse_cat = {}, {}, {}
    for m in MODELS:
        nrmse[m], r2_min[m], nrmse_cat[m] = {}, {}, {}
        for name, (part, mask) in subsets.items():
            sel = slice(None) if mask is None else mask
            q = point_quality(y[part][sel], preds.mean(part, m)[sel], s_train)
            point_rows += [(m, name, t, float(q["nrmse_per_target"][j]), float(q["r2_per_target"][j]), int(q["n"]))
                           for j, t in enumerate(TARGET_COLUMNS)]
            if mask is None:
                short = "id" if part == "id_test" else "ood"
                nrmse[m][short], r2_min[m][short] = q["nrmse"], float(np.min(q["r2_per_target"]))
            else:
                nrmse_cat[m][name.split(":", 1)[1]] = q["nrmse"]

    quality = {}
    for method in METHODS:
        for level in ci.levels:
            for name, (part, mask) in subsets.items():
                sel = slice(None) if mask is None else mask
                lo, hi = ci.predict_interval(preds.mean(part)[sel], preds.sigma(part)[sel], method, level,
                                             support=d[part][sel])
                q = interval_quality(y[part][sel], lo, hi, s_train)
                quality[(method, level, name)] = q
                cover_rows.append((method, level, name, "joint", q["joint"], q["width"]))
                cover_rows.append((method, level, name, "marginal", q["marginal"], q["width"]))
                cover_rows += [(method, level, name, t, float(q["per_target_coverage"][j]),
                                float(q["per_target_width"][j])) for j, t in enumerate(TARGET_COLUMNS)]

    cert = p["certificate_level"]
    coverage = {}
    for method in METHODS:
        by_level = {}
        for level in ci.levels:
            qi, qo = quality[(method, level, "id_test")], quality[(method, level, "ood")]
            by_level[_level_key(level)] = {"id": qi["joint"], "ood": qo["joint"], "id_width": qi["width"],
                                           "ood_width": qo["width"], "id_marginal": qi["marginal"],
                                           "ood_marginal": qo["marginal"]}
        coverage[method] = {**by_level[_level_key(cert)], "by_level": by_level,
                            "ood_category": {n.split(":", 1)[1]: quality[(method, cert, n)]["joint"]
                                             for n in subsets if n.startswith("ood:")}}

    # directional sign coexistence (paper §4.3): training labels, hidden-pool features only
    y_train = labels(inputs, "train")
    lo_h, hi_h = ci.predict_interval(preds.mean("hidden"), preds.sigma("hidden"), "global_joint", cert)
    directional = {
        "train_n_beta_positive": float(np.mean(y_train[:, N_BETA] > 0)),
        "train_n_r_negative": float(np.mean(y_train[:, N_R] < 0)),
        "train_both": float(np.mean((y_train[:, N_BETA] > 0) & (y_train[:, N_R] < 0))),
        "hidden_n_beta_certified": float(np.mean(lo_h[:, N_BETA] > 0)),
        "hidden_n_r_certified": float(np.mean(hi_h[:, N_R] < 0)),
        "hidden_both_certified": float(np.mean((lo_h[:, N_BETA] > 0) & (hi_h[:, N_R] < 0))),
    }

    thresholds = ci.support_thresholds_
    n_bins = len(thresholds) + 1
    support_summary = {}
    for part in PARTITIONS:
        b = np.bincount(support_bin(d[part], thresholds), minlength=n_bins) / len(d[part])
        support_summary[part] = {"n": len(d[part]), "min": float(d[part].min()),
                                 "p50": float(np.median(d[part])), "p95": float(np.percentile(d[part], 95)),
                                 "max": float(d[part].max()), "bin_shares": b.tolist()}

    metrics = {
        "nrmse": nrmse, "r2_min": r2_min, "nrmse_ood_category": nrmse_cat,
        "coverage": coverage,
        "quantiles": {**{f"global_{_level_key(v)}": ci.quantile("global_joint", v) for v in ci.levels},
                      **{f"support_{_level_key(v)}": ci.quantile("support_mondrian", v).tolist() for v in ci.levels}},
        "support_thresholds": {_pct_key(q): float(t) for q, t in zip(ci.support_percentiles, thresholds)},
        "floors": dict(zip(TARGET_COLUMNS, map(float, ci.floors_))),
        "calibration_bin_counts": ci.bin_counts_.tolist(),
        "support": support_summary,
        "directional": directional,
        "certificate": {"method": "global_joint", "level": cert, "targets": list(OPT_TARGETS), "model": ENSEMBLE,
                        "selected_by_train": selected},
        "n": {"calibration": ci.n_calibration_, **{part: len(y[part]) for part in EVALUATED}},
        "timing": {"support_seconds": round(t1 - t0, 3), "total_seconds": round(time.perf_counter() - t0, 3)},
    }

    support_table = pa.table({
        ID_COLUMN: pa.array([i for part in PARTITIONS for i in ids[part]]),
        "partition": pa.array([part for part in PARTITIONS for _ in ids[part]]),
        "d20": pa.array(np.concatenate([d[part] for part in PARTITIONS]), pa.float64()),
        "support_bin": pa.array(np.concatenate([support_bin(d[part], thresholds) for part in PARTITIONS]),
                                pa.int64()),
    })
    model, subset, target, nr, rr, n = zip(*point_rows)
    evaluation = pa.table({"model": pa.array(model), "subset": pa.array(subset), "target": pa.array(target),
                           "nrmse": pa.array(nr, pa.float64()), "r2": pa.array(rr, pa.float64()),
                           "n": pa.array(n, pa.int64())})
    method, level, subset, scope, cov, width = zip(*cover_rows)
    coverage_table = pa.table({"method": pa.array(method), "level": pa.array(level, pa.float64()),
                               "subset": pa.array(subset), "scope": pa.array(scope),
                               "coverage": pa.array(cov, pa.float64()), "width": pa.array(width, pa.float64())})
    return {"intervals": {**ci.to_dict(), "certificate_level": cert, "neighbours": support.k},
            "support": support_table, "evaluation": evaluation, "coverage": coverage_table, "metrics": metrics}
