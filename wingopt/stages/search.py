"""Stage ``search`` (SPEC §8; paper §3.9, §4.3, App. E, App. F Table F3).

A seeded scrambled-Sobol sample of ``2**log2_geometries`` geometries is flown at the
mission's speeds. Per point, the trim angle comes from vectorised bisection on the
ensemble-mean lift; every later decision is taken on the decoded conformal bounds of the
certificate (global joint 95% by default): the five hard screens, each counted on its own
and as an intersection (paper Table 7), the three conservative objectives, and the
nondominated front of the feasible geometries. The sensitivity scenarios of paper
Table F3 re-screen the same geometries, trim angles and surrogate outputs with other
bounds and thresholds; nothing is retrained or recalibrated.

The load limits and the directional scales come from the training labels, the support
limit and the conformal quantiles from ``calibrate.intervals``: this stage reads no
test labels. The surrogate is evaluated on all points of a bisection step at once.
"""

from __future__ import annotations

import time

import numpy as np
import pyarrow as pa

from wingopt.calibration.conformal import ConformalIntervals
from wingopt.calibration.support import SupportScore
from wingopt.conventions import AERO_TARGETS, TARGET_COLUMNS, level_key
from wingopt.pipeline.errors import PipelineError
from wingopt.search.mission import GEOMETRY_COLUMNS, Mission, features, sobol_geometries
from wingopt.search.pareto import nondominated
from wingopt.search.robust import OBJECTIVES, SCREENS, Limits, lift_error, objectives, screens
from wingopt.search.trim import bisect_trim
from wingopt.surrogate.bundle import Bundle, features_matrix, targets_matrix

_CL = AERO_TARGETS.index("CL")
CANDIDATE = "candidate_id"


def mission_of(p: dict) -> Mission:
    return Mission(p["weight"], tuple(p["speeds"]), tuple(p["speed_weights"]), tuple(p["alpha_range"]))


def training_scales(y_train: np.ndarray, percentiles) -> dict:
    """Load limits (percentiles of ``|C_shear|``, ``|C_twist|``) and directional scales
    (medians of ``|N_beta|``, ``|N_r|``) of the training labels."""
    col = {t: np.abs(y_train[:, j]) for j, t in enumerate(TARGET_COLUMNS)}
    return {
        "load_limits": {f"q{q:g}": {"shear": float(np.percentile(col["C_shear"], q)),
                                    "twist": float(np.percentile(col["C_twist"], q))} for q in percentiles},
        "s_n_beta": float(np.median(col["N_beta"])), "s_n_r": float(np.median(col["N_r"])),
    }


class Surrogate:
    """The ensemble at operating points ``(geometry, alpha, V)``, flattened geometry-major."""

    def __init__(self, bundle: Bundle, geometry: np.ndarray, speeds):
        self.bundle = bundle
        self.K = len(speeds)
        self.g = np.repeat(geometry, self.K, axis=0)
        self.V = np.tile(np.asarray(speeds, float), len(geometry))
        self.x0 = features(self.g, np.zeros(len(self.g)), self.V)
        self.qS = self.x0[:, -1] * self.x0[:, -4]  # q * S
        self.calls = 0

    def x(self, alpha: np.ndarray, rows=slice(None)) -> np.ndarray:
        x = self.x0[rows].copy()
        x[:, 1] = alpha  # FEATURE_COLUMNS[1] is alpha; S, AR, mac, q do not depend on it
        return x

    def mean_lift(self, alpha: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Ensemble-mean lift ``C_L qS`` [N] of the points ``rows`` (the aero head only)."""
        self.calls += 1
        return self.bundle.aero_members(self.x(alpha, rows))[:, :, _CL].mean(axis=0) * self.qS[rows]


def _scenarios(ci: ConformalIntervals, p: dict, base: Limits, scales: dict) -> list[tuple[str, str, float | None, Limits]]:
    """(name, method, level, limits) of every sensitivity scenario of paper Table F3."""
    out = [("mean_only", "mean", None, base)]
    out += [(f"global_joint_{level_key(v)}", "global_joint", v, base) for v in ci.levels]
    out.append(("no_support_limit", p["method"], p["level"], Limits(base.weight, base.lift_tolerance, base.shear,
                                                                     base.twist, None)))
    out += [(f"lift_tolerance_{level_key(t)}", p["method"], p["level"],
             Limits(base.weight, t, base.shear, base.twist, base.support)) for t in p["sensitivity_lift_tolerances"]]
    for q in p["sensitivity_load_percentiles"]:
        lim = scales["load_limits"][f"q{q:g}"]
        out.append((f"load_q{q:g}", p["method"], p["level"],
                    Limits(base.weight, base.lift_tolerance, lim["shear"], lim["twist"], base.support)))
    return out


def run(inputs, params, ctx):
    p, seed = params["search"], params["study"]["seed"]
    workers = ctx.resources.get("execution", {}).get("workers", 1)
    try:
        mission = mission_of(p)
        ci = ConformalIntervals.from_dict(inputs["intervals"])
        bundle = Bundle.from_table(inputs["model"])
        y_train = targets_matrix(inputs["train_labels"])
        support = SupportScore(int(inputs["intervals"]["neighbours"])).fit(features_matrix(inputs["train_features"]))
    except (KeyError, ValueError) as exc:
        raise PipelineError(f"search: {exc}") from None
    if p["level"] not in ci.levels:
        raise PipelineError(f"search.level {p['level']} was not calibrated (calibrate.levels: {list(ci.levels)})")
    if p["support_percentile"] not in ci.support_percentiles:
        raise PipelineError(f"search.support_percentile {p['support_percentile']} is not one of the calibrated "
                            f"support percentiles {list(ci.support_percentiles)}")
    percentiles = sorted({p["load_percentile"], *p["sensitivity_load_percentiles"]})
    scales = training_scales(y_train, percentiles)
    lim = scales["load_limits"][f"q{p['load_percentile']:g}"]
    support_limit = float(ci.support_thresholds_[list(ci.support_percentiles).index(p["support_percentile"])])
    base = Limits(mission.weight, p["lift_tolerance"], lim["shear"], lim["twist"], support_limit)

    t0 = time.perf_counter()
    G = sobol_geometries(p["log2_geometries"], seed)
    n, K = len(G), len(mission.speeds)
    sur = Surrogate(bundle, G, mission.speeds)
    ctx.progress("trim bisection", 0, 1)
    alpha, reach = bisect_trim(sur.mean_lift, n * K, *mission.alpha_range, mission.weight, p["bisection_steps"])
    ctx.progress("trim bisection", 1, 1)
    t1 = time.perf_counter()
    x = sur.x(np.where(reach, alpha, mission.alpha_range[0]))
    mu, sigma = bundle.ensemble_mean_sigma(x)
    d20 = support.score(x, workers=workers)
    t2 = time.perf_counter()

    trimmed = reach.reshape(n, K).all(axis=1)
    qS = sur.qS.reshape(n, K)
    span = 2.0 * G[:, GEOMETRY_COLUMNS.index("b")]
    d = d20.reshape(n, K)

    def bounds(method: str, level):
        if method == "mean":
            m = mu.reshape(n, K, -1)
            return m, m
        lo, hi = ci.predict_interval(mu, sigma, method, level, support=d20)
        return lo.reshape(n, K, -1), hi.reshape(n, K, -1)

    def screen(method, level, limits):
        lo, hi = bounds(method, level)
        passed = screens(lo, hi, d, qS, limits, trimmed)
        J = objectives(lo, hi, qS, span, mission.speed_weights, scales["s_n_beta"], scales["s_n_r"])
        J[~trimmed] = np.nan
        front = np.zeros(n, bool)
        front[passed["all"]] = nondominated(J[passed["all"]])
        return lo, hi, passed, J, front

    lo, hi, passed, J, front = screen(p["method"], p["level"], base)
    sensitivity = {}
    for name, method, level, limits in _scenarios(ci, p, base, scales):
        _, _, s_passed, _, s_front = screen(method, level, limits)
        sensitivity[name] = {"method": method, "level": level, "limits": limits.as_dict(),
                             "feasible": int(s_passed["all"].sum()), "nondominated": int(s_front.sum())}
    t3 = time.perf_counter()

    err = lift_error(lo, hi, qS, mission.weight)
    # an untrimmed point was evaluated at the lower angle only to keep the arrays whole
    err[~reach.reshape(n, K)] = np.nan
    d20_out = np.where(reach, d20, np.nan)
    candidates = pa.table({
        CANDIDATE: np.arange(n, dtype=np.int64),
        **{c: G[:, j] for j, c in enumerate(GEOMETRY_COLUMNS)},
        "span": span, "trimmed": trimmed,
        **{f"pass_{s}": passed[s] for s in SCREENS}, "feasible": passed["all"],
        **{o: J[:, j] for j, o in enumerate(OBJECTIVES)},
        "nondominated": front,
        "lift_error_max": np.where(trimmed, np.nan_to_num(err).max(axis=1), np.nan),  # NaN only where untrimmed
        "d20_max": np.where(trimmed, d.max(axis=1), np.nan),
    })
    points = pa.table({
        CANDIDATE: np.repeat(np.arange(n, dtype=np.int64), K), "point": np.tile(np.arange(K, dtype=np.int64), n),
        "V": sur.V, "alpha": alpha, "trimmed": reach, "d20": d20_out, "qS": sur.qS, "lift_error": err.ravel(),
    })
    rows = np.flatnonzero(np.repeat(front, K))
    front_table = pa.table({
        CANDIDATE: rows // K, "point": rows % K, "V": sur.V[rows], "alpha": alpha[rows], "d20": d20[rows],
        **{f"mu_{t}": mu[rows, j] for j, t in enumerate(TARGET_COLUMNS)},
        **{f"sigma_{t}": sigma[rows, j] for j, t in enumerate(TARGET_COLUMNS)},
    })
    if not front.any():
        ctx.log("search: no geometry passes every hard screen; freeze has nothing to choose from")
    Jf = J[front]
    metrics = {
        "n_geometries": n,
        "untrimmable": int((~trimmed).sum()),
        "untrimmable_by_speed": {f"{v:g}": int((~reach.reshape(n, K)[:, k]).sum())
                                 for k, v in enumerate(mission.speeds)},
        "counts": {**{s: int(passed[s].sum()) for s in SCREENS}, "all": int(passed["all"].sum())},
        "feasible": int(passed["all"].sum()),
        "nondominated": int(front.sum()),
        "front_ranges": {o: [float(Jf[:, j].min()), float(Jf[:, j].max())] if len(Jf) else None
                         for j, o in enumerate(OBJECTIVES)},
        "sensitivity": sensitivity,
        "certificate": {"method": p["method"], "level": p["level"]},
        "limits": base.as_dict(),
        "load_limits": scales["load_limits"],
        "scales": {"s_n_beta": scales["s_n_beta"], "s_n_r": scales["s_n_r"]},
        "mission": {"weight": mission.weight, "speeds": list(mission.speeds),
                    "speed_weights": list(mission.speed_weights), "alpha_range": list(mission.alpha_range),
                    "bisection_steps": p["bisection_steps"]},
        "surrogate_calls": sur.calls + 1,
        "timing": {"trim_seconds": round(t1 - t0, 3), "bounds_seconds": round(t2 - t1, 3),
                   "screen_seconds": round(t3 - t2, 3)},
    }
    return {"candidates": candidates, "points": points, "front": front_table, "metrics": metrics}
