"""A calibrated ``ConformalIntervals`` as metrics (``calibrate.metrics``, copied into
``evaluate.metrics`` so that one file holds the calibration its coverages belong to)."""

from __future__ import annotations

from wingopt.calibration.conformal import ConformalIntervals
from wingopt.conventions import TARGET_COLUMNS, level_key


def quantile_metrics(ci: ConformalIntervals) -> dict:
    """``global_<pct>`` (one multiplier) and ``support_<pct>`` (one per support bin) for
    every calibrated level, and under ``capped`` where the order-statistic cap binds."""
    out = {}
    for v in ci.levels:
        out[f"global_{level_key(v)}"] = ci.quantile("global_joint", v)
        out[f"support_{level_key(v)}"] = ci.quantile("support_mondrian", v).tolist()
    out["capped"] = {f"{kind}_{level_key(v)}": ci.capped(method, v) for v in ci.levels
                     for kind, method in (("global", "global_joint"), ("support", "support_mondrian"))}
    return out


def threshold_metrics(ci: ConformalIntervals) -> dict[str, float]:
    """The support-bin thresholds by percentile: ``{"p50": t1, "p80": t2, "p95": t3}`` (d20 units)."""
    return {f"p{q:g}": float(t) for q, t in zip(ci.support_percentiles, ci.support_thresholds_)}


def floor_metrics(ci: ConformalIntervals) -> dict[str, float]:
    """The floor ``eps_j`` of every target by name (the target's physical units)."""
    return dict(zip(TARGET_COLUMNS, map(float, ci.floors_)))
