"""Stage ``evaluate`` (SPEC §2, §7; paper §4.1–4.2, Tables 5–6, Figs. 8–14).

The one stage that reads the ID-test and OOD labels. The seal rules let it unseal them
only because ``train.model`` is recorded in the lock and is one of its inputs; once it
has read them, nothing upstream of it (``calibrate``, ``train``, ...) may run again in
the study, so the labels judge one model and one calibration, once.

It evaluates, on the ID test, the whole OOD set and each OOD category:

* the point accuracy of all five locked models (``train.predictions``, made before any
  test label was read): per-target NRMSE and R², mean NRMSE;
* the four interval methods of ``calibrate.intervals`` at every calibrated level: joint
  and marginal coverage over the 14 optimisation outputs, per-target coverage, and the
  mean normalised width.

Nothing it computes feeds back into the intervals.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from wingopt.calibration.conformal import METHODS, ConformalIntervals
from wingopt.calibration.evaluation import interval_quality, point_quality
from wingopt.conventions import ID_COLUMN, TARGET_COLUMNS, level_key
from wingopt.pipeline.errors import PipelineError
from wingopt.stages.calibrate import quantile_metrics, threshold_metrics
from wingopt.stages.partitions import StoredPredictions, group_rows, labels
from wingopt.stages.split import OOD_CATEGORIES
from wingopt.surrogate.bundle import MODELS, Bundle

EVALUATED = ("id_test", "ood")


def _subsets(ood_features: pa.Table) -> dict[str, tuple[str, np.ndarray | None]]:
    """The ID test, the whole OOD set and each OOD category (rows of the OOD set)."""
    subsets = {"id_test": ("id_test", None), "ood": ("ood", None)}
    groups = group_rows(ood_features, ("ood_category",))
    for cat in OOD_CATEGORIES:
        if (cat,) not in groups:
            raise PipelineError(f"split.ood_features holds no rows of OOD category {cat}")
        subsets[f"ood:{cat}"] = ("ood", groups[(cat,)])
    return subsets


def _support(table: pa.Table, part: str, ids: list, groups: dict | None = None) -> np.ndarray:
    """The d20 of one partition's rows, in split's order (``groups``: ``table``'s rows by
    partition, if already grouped)."""
    rows = (groups if groups is not None else group_rows(table, ("partition",))).get((part,))
    if rows is None:
        raise PipelineError(f"calibrate.support holds no rows of partition {part}")
    if table.column(ID_COLUMN).take(pa.array(rows)).to_pylist() != ids:
        raise PipelineError(f"calibrate.support does not hold the cases of partition {part} in split's order")
    return table.column("d20").to_numpy()[rows]


def run(inputs, params, ctx):
    try:
        ci = ConformalIntervals.from_dict(inputs["intervals"])
    except ValueError as exc:
        raise PipelineError(f"calibrate.intervals: {exc}") from None
    if "certificate_level" not in inputs["intervals"]:
        raise PipelineError("calibrate.intervals names no certificate_level")
    cert = inputs["intervals"]["certificate_level"]
    s_train = Bundle.from_table(inputs["model"]).y_scaler.std
    ids = {part: inputs[f"{part}_features"].column(ID_COLUMN).to_pylist() for part in EVALUATED}
    preds = StoredPredictions(inputs["predictions"], inputs["ensemble_sigma"], ids)
    y = {part: labels(inputs, part) for part in EVALUATED}
    by_partition = group_rows(inputs["support"], ("partition",))
    d = {part: _support(inputs["support"], part, ids[part], by_partition) for part in EVALUATED}
    subsets = _subsets(inputs["ood_features"])

    point_rows, nrmse, r2_min, nrmse_cat = [], {}, {}, {}
    for m in MODELS:
        nrmse[m], r2_min[m], nrmse_cat[m] = {}, {}, {}
        for name, (part, rows) in subsets.items():
            sel = slice(None) if rows is None else rows
            q = point_quality(y[part][sel], preds.mean(part, m)[sel], s_train)
            point_rows += [(m, name, t, float(q["nrmse_per_target"][j]), float(q["r2_per_target"][j]), q["n"])
                           for j, t in enumerate(TARGET_COLUMNS)]
            if rows is None:
                short = "id" if part == "id_test" else "ood"
                nrmse[m][short], r2_min[m][short] = q["nrmse"], float(np.min(q["r2_per_target"]))
            else:
                nrmse_cat[m][name.split(":", 1)[1]] = q["nrmse"]

    cover_rows, quality = [], {}
    for k, method in enumerate(METHODS):
        ctx.progress("interval methods", k, len(METHODS))
        for level in ci.levels:
            for name, (part, rows) in subsets.items():
                sel = slice(None) if rows is None else rows
                lo, hi = ci.predict_interval(preds.mean(part)[sel], preds.sigma(part)[sel], method, level,
                                             support=d[part][sel])
                q = quality[(method, level, name)] = interval_quality(y[part][sel], lo, hi, s_train)
                cover_rows.append((method, level, name, "joint", q["joint"], q["width"]))
                cover_rows.append((method, level, name, "marginal", q["marginal"], q["width"]))
                cover_rows += [(method, level, name, t, float(q["per_target_coverage"][j]),
                                float(q["per_target_width"][j])) for j, t in enumerate(TARGET_COLUMNS)]
    ctx.progress("interval methods", len(METHODS), len(METHODS))

    coverage = {}
    for method in METHODS:
        by_level = {}
        for level in ci.levels:
            qi, qo = quality[(method, level, "id_test")], quality[(method, level, "ood")]
            by_level[level_key(level)] = {"id": qi["joint"], "ood": qo["joint"], "id_width": qi["width"],
                                          "ood_width": qo["width"], "id_marginal": qi["marginal"],
                                          "ood_marginal": qo["marginal"]}
        coverage[method] = {**by_level[level_key(cert)], "by_level": by_level,
                            "ood_category": {n.split(":", 1)[1]: quality[(method, cert, n)]["joint"]
                                             for n in subsets if n.startswith("ood:")}}

    metrics = {
        "nrmse": nrmse, "r2_min": r2_min, "nrmse_ood_category": nrmse_cat, "coverage": coverage,
        # the calibration these coverages belong to (calibrate.intervals), for one-file reading
        "quantiles": quantile_metrics(ci), "support_thresholds": threshold_metrics(ci),
        "floors": dict(zip(TARGET_COLUMNS, map(float, ci.floors_))),
        "certificate_level": cert,
        "n": {"calibration": ci.n_calibration_, **{part: len(y[part]) for part in EVALUATED}},
    }
    model, subset, target, nr, rr, n = zip(*point_rows)
    evaluation = pa.table({"model": pa.array(model), "subset": pa.array(subset), "target": pa.array(target),
                           "nrmse": pa.array(nr, pa.float64()), "r2": pa.array(rr, pa.float64()),
                           "n": pa.array(n, pa.int64())})
    method, level, subset, scope, cov, width = zip(*cover_rows)
    coverage_table = pa.table({"method": pa.array(method), "level": pa.array(level, pa.float64()),
                               "subset": pa.array(subset), "scope": pa.array(scope),
                               "coverage": pa.array(cov, pa.float64()), "width": pa.array(width, pa.float64())})
    return {"evaluation": evaluation, "coverage": coverage_table, "metrics": metrics}
