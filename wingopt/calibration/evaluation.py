"""Accuracy and interval quality on a labelled partition (paper Tables 5–6, Figs. 8–14).

* ``NRMSE_j = RMSE_j / s_j,train`` and ``R²_j`` per target (as in model selection);
* joint coverage: the share of rows whose 14 optimisation outputs all lie in their
  intervals; marginal coverage: the share of (row, target) pairs that do;
* mean normalised width: ``mean_{i, j in J_opt} (hi_ij - lo_ij) / s_j,train``, the
  interval width in units of the training spread of each target (the paper reports a
  "mean normalized width" without defining it; this is wingopt's reading).
"""

from __future__ import annotations

import numpy as np

from wingopt.calibration.conformal import OPT_INDEX
from wingopt.surrogate.selection import nrmse, r2


def covered(y, lo, hi) -> np.ndarray:
    """``c[n, 16]``: True where ``lo <= y <= hi``."""
    return (y >= lo) & (y <= hi)


def interval_quality(y, lo, hi, s_train) -> dict:
    """Joint and marginal coverage over the 14 optimisation outputs, per-target coverage
    and the mean normalised width (and per target) of one set of intervals."""
    c = covered(y, lo, hi)
    w = (hi - lo) / s_train
    return {"joint": float(c[:, OPT_INDEX].all(axis=1).mean()) if len(y) else float("nan"),
            "marginal": float(c[:, OPT_INDEX].mean()) if len(y) else float("nan"),
            "width": float(w[:, OPT_INDEX].mean()) if len(y) else float("nan"),
            "per_target_coverage": c.mean(axis=0), "per_target_width": w.mean(axis=0)}


def point_quality(y, pred, s_train) -> dict:
    """Per-target NRMSE and R², and the mean NRMSE over the 16 targets."""
    per = nrmse(y, pred, s_train)
    return {"nrmse": float(per.mean()), "nrmse_per_target": per, "r2_per_target": r2(y, pred), "n": len(y)}
