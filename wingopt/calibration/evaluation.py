"""Accuracy and interval quality on a labelled partition (paper Tables 5–6, Figs. 9–14).

* ``NRMSE_j = RMSE_j / s_j,train`` and ``R²_j`` per target (as in model selection:
  ``nrmse_train_sd``);
* joint coverage: the share of rows whose targets (by default the 14 optimisation
  outputs) all lie in their intervals; marginal coverage: the share of (row, target)
  pairs that do, over the targets named (``evaluate``: the 14; ``verify``: all 16). Both
  are one function each here, with the targets an explicit argument;
* mean normalised width: ``mean_{i, j in J_opt} (hi_ij - lo_ij) / s_j,train``, the
  interval width in units of the training spread of each target (the paper reports a
  "mean normalized width" without defining it; this is wingopt's reading).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wingopt.calibration.conformal import OPT_INDEX, OPT_TARGETS
from wingopt.conventions import TARGET_COLUMNS
from wingopt.surrogate.selection import nrmse_train_sd, r2


def covered(y, lo, hi) -> np.ndarray:
    """``c[n, p]``: True where ``lo <= y <= hi`` (any shape, elementwise)."""
    return (y >= lo) & (y <= hi)


def _target_index(targets: Sequence[str]) -> np.ndarray:
    unknown = [t for t in targets if t not in TARGET_COLUMNS]
    if unknown or not len(targets):
        raise ValueError(f"coverage targets must be a non-empty subset of TARGET_COLUMNS, got {list(targets)}")
    return np.array([TARGET_COLUMNS.index(t) for t in targets])


def joint_coverage(inside: np.ndarray, targets: Sequence[str] = OPT_TARGETS) -> float:
    """Share of rows whose ``targets`` are *all* inside their intervals.

    Parameters
    ----------
    inside : ndarray of bool, shape [n, 16]
        ``covered(y, lo, hi)`` in ``TARGET_COLUMNS`` order.
    targets : sequence of str
        Target names counted; default the 14 optimisation outputs ``OPT_TARGETS``.

    Returns
    -------
    float
        In [0, 1]; NaN for ``n = 0``.
    """
    return float(inside[:, _target_index(targets)].all(axis=1).mean()) if len(inside) else float("nan")


def marginal_coverage(inside: np.ndarray, targets: Sequence[str] = OPT_TARGETS) -> float:
    """Share of (row, target) pairs inside their intervals, over ``targets`` only.

    The one definition of "marginal coverage" in wingopt: ``evaluate`` counts the 14
    optimisation outputs (the default, ``OPT_TARGETS``); ``verify`` (paper Table 10)
    counts all 16 (``TARGET_COLUMNS``), and says so by passing them.

    Parameters
    ----------
    inside : ndarray of bool, shape [n, 16]
        ``covered(y, lo, hi)`` in ``TARGET_COLUMNS`` order.
    targets : sequence of str
        Target names counted.

    Returns
    -------
    float
        ``mean_{i, j in targets} inside_ij`` in [0, 1]; NaN for ``n = 0``.
    """
    return float(inside[:, _target_index(targets)].mean()) if len(inside) else float("nan")


def interval_quality(y, lo, hi, s_train) -> dict:
    """Joint and marginal coverage over the 14 optimisation outputs, per-target coverage
    and the mean normalised width (and per target) of one set of intervals.

    Parameters
    ----------
    y, lo, hi : ndarray, shape [n, 16]
        Labels and interval bounds, physical units, ``TARGET_COLUMNS`` order.
    s_train : ndarray, shape [16]
        Training sd of each target (the width's unit).

    Returns
    -------
    dict
        ``joint``, ``marginal``, ``width`` (floats; NaN when ``n = 0``),
        ``per_target_coverage[16]`` and ``per_target_width[16]``.
    """
    c = covered(y, lo, hi)
    w = (hi - lo) / s_train
    return {"joint": joint_coverage(c), "marginal": marginal_coverage(c),
            "width": float(w[:, OPT_INDEX].mean()) if len(y) else float("nan"),
            "per_target_coverage": c.mean(axis=0), "per_target_width": w.mean(axis=0)}


def certified_interval_quality(y, lo, hi, s_train) -> dict:
    """``interval_quality`` of a method that may declare a row not certifiable (an infinite
    interval on its optimisation outputs; ``wingopt.calibration.shift``).

    Such a row counts as a miss on every optimisation output (joint, marginal and per
    target), the widths are means over the certifiable rows only, and ``not_certifiable``
    is their share of the rows (NaN when ``n = 0``).
    """
    finite = np.isfinite(lo[:, OPT_INDEX]).all(axis=1) & np.isfinite(hi[:, OPT_INDEX]).all(axis=1)
    c = covered(y, lo, hi)
    c[np.ix_(~finite, OPT_INDEX)] = False
    w = (hi[finite] - lo[finite]) / s_train
    return {"joint": joint_coverage(c), "marginal": marginal_coverage(c),
            "width": float(w[:, OPT_INDEX].mean()) if len(w) else float("nan"),
            "per_target_coverage": c.mean(axis=0),
            "per_target_width": w.mean(axis=0) if len(w) else np.full(len(TARGET_COLUMNS), np.nan),
            "not_certifiable": float((~finite).mean()) if len(y) else float("nan")}


def point_quality(y, pred, s_train) -> dict:
    """Per-target NRMSE (by the training sd) and R², and the mean NRMSE over the 16 targets.

    Parameters
    ----------
    y, pred : ndarray, shape [n, 16]
        Labels and predictions, physical units.
    s_train : ndarray, shape [16]
        Training sd of each target.

    Returns
    -------
    dict
        ``nrmse`` (mean, float), ``nrmse_per_target[16]``, ``r2_per_target[16]``, ``n``.
    """
    per = nrmse_train_sd(y, pred, s_train)
    return {"nrmse": float(per.mean()), "nrmse_per_target": per, "r2_per_target": r2(y, pred), "n": len(y)}


def spread_error_correlation(y: np.ndarray, mu: np.ndarray, sigma: np.ndarray) -> dict[str, np.ndarray]:
    """Per target, the correlation of the ensemble spread ``sigma`` with the absolute error
    ``|mu - y|`` (each ``[n, p]``): ``pearson`` and ``spearman`` (Pearson's of the ranks,
    ties averaged), each ``[p]`` (paper §4.1: 0.067-0.304 on the ID test). NaN where a
    column is constant."""
    from scipy.stats import rankdata

    err = np.abs(np.asarray(mu, float) - np.asarray(y, float))
    sig = np.asarray(sigma, float)

    def corr(a, b):
        a, b = a - a.mean(axis=0), b - b.mean(axis=0)
        den = np.sqrt((a * a).sum(axis=0) * (b * b).sum(axis=0))
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(den > 0, (a * b).sum(axis=0) / np.where(den > 0, den, 1.0), np.nan)

    return {"pearson": corr(sig, err), "spearman": corr(rankdata(sig, axis=0), rankdata(err, axis=0))}
