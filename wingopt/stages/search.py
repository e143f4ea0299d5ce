"""Stage ``search`` (SPEC §8; paper §3.10, §4.3, App. E, App. G Table G3).

A seeded scrambled-Sobol sample of ``2**log2_geometries`` geometries is flown at the
mission's speeds. Per point, the trim angle comes from vectorised bisection on the
ensemble-mean lift; every later decision is taken on the decoded conformal bounds of the
certificate (global joint 95% by default): the five hard screens, each counted on its own
and as an intersection (paper Table 7), the three conservative objectives, and the
nondominated front of the feasible geometries. The sensitivity scenarios of paper
Table G3 re-screen the same geometries, trim angles and surrogate outputs with other
bounds and thresholds; nothing is retrained or recalibrated.

The load limits and the directional scales come from the training labels, the support
limit and the conformal quantiles from ``calibrate.intervals``: this stage reads no
test labels. The numerics are in ``wingopt.search`` (``screening``, ``robust``,
``trim``, ``pareto``); this module loads, calls and assembles. What ``freeze`` needs
leaves as ``search.certificate`` (``wingopt.search.certificate``).

With ``search.optimizer = "nsga2"`` (beyond the paper) the Sobol search is
followed by the certified NSGA-II search of ``wingopt.search.optimise``, whose archive
(the Sobol sample first) becomes the tables, and ``metrics.comparison`` compares the two.

With ``search.method`` one of the shift-aware methods (beyond the paper;
``wingopt.calibration.shift``) the certificate is that method's. For ``weighted_joint``
the target distribution certified is the search's own operating points: the density
ratio is fitted to their features against the calibration features, travels in
``search.certificate``, and a geometry with a non-certifiable point fails the screens.

The Sobol search's own candidates and front leave as the optional ``sobol_candidates``
and ``sobol_front`` (the tables a faithful study with these settings writes as
``candidates`` and ``front``), so that ``freeze`` can freeze the Sobol designs of the
realised comparison by the same rule; with ``"sobol"`` they are not written.
"""

from __future__ import annotations

import time

import numpy as np
import pyarrow as pa

from wingopt.calibration.shift import SHIFT_METHODS, ShiftIntervals
from wingopt.calibration.support import SupportScore
from wingopt.pipeline.contract import Context, StageInputs, StageOutputs, StageParams
from wingopt.pipeline.settings import StudySettings
from wingopt.search.settings import SearchSettings
from wingopt.errors import PipelineError
from wingopt.search.certificate import SearchCertificate
from wingopt.search.mission import Mission, sobol_geometries
from wingopt.search.optimise import DesignEvaluator, optimised_search
from wingopt.search.screening import (DIRECTIONAL_KEYS, OperatingPoints, Surrogate, base_limits, candidates_table,
                                      directional_margins, front_table, load_percentiles, mission_record,
                                      points_table, scenarios,
                                      search_metrics, sensitivity, training_scales)
from wingopt.search.trim import bisect_trim
from wingopt.surrogate.bundle import Bundle, features_matrix, targets_matrix

__all__ = ["SearchInputs", "SearchOutputs", "SearchParams", "run"]


class SearchInputs(StageInputs):
    train_features: pa.Table
    train_labels: pa.Table
    model: pa.Table
    intervals: dict


class SearchParams(StageParams):
    study: StudySettings
    search: SearchSettings


class SearchOutputs(StageOutputs):
    candidates: pa.Table
    points: pa.Table
    front: pa.Table
    certificate: dict
    metrics: dict
    #: the Sobol search's candidates and front; an optimiser study only
    sobol_candidates: pa.Table | None = None
    sobol_front: pa.Table | None = None


def _load(inputs: SearchInputs, s: SearchSettings):
    """The intervals, ensemble, training targets and fitted support score; one-line errors."""
    try:
        ci = ShiftIntervals.from_dict(inputs.intervals)
        bundle = Bundle.from_table(inputs.model)
        y_train = targets_matrix(inputs.train_labels)
        support = SupportScore(int(inputs.intervals["neighbours"])).fit(features_matrix(inputs.train_features))
    except (KeyError, ValueError) as exc:
        raise PipelineError(f"search: {exc}") from None
    if s.level not in ci.levels:
        raise PipelineError(f"search.level {s.level} was not calibrated (calibrate.levels: {list(ci.levels)})")
    if s.method not in ci.methods:
        raise PipelineError(f"search.method {s.method} was not calibrated (set calibrate.shift_methods to hold it)")
    return ci, bundle, y_train, support


def _shift_target(ci: ShiftIntervals, s: SearchSettings, sur: Surrogate, ops: OperatingPoints,
                  alpha_floor: float) -> tuple[ShiftIntervals, dict | None, dict]:
    """For ``weighted_joint``: the intervals bound to the weights of the operating points
    (the density ratio fitted to their features), the ratio's record and its metrics."""
    if s.method != "weighted_joint":
        return ci, None, {}
    x = sur.x(np.where(ops.reach, ops.alpha, alpha_floor))  # the features the bounds are taken at
    try:
        ratio = ci.fit_ratio(x)
        w = ci.weights(ratio, x)
    except ValueError as exc:
        raise PipelineError(f"search: {exc}") from None
    return ci.for_target(w), ratio.to_dict(), {
        "effective_calibration_size": w.effective_size, "target_weight_median": float(np.median(w.target)),
        "target_weight_max": float(w.target.max()), "ratio_converged": ratio.converged_}


def _shift_metrics(s: SearchSettings, ops: OperatingPoints, scr, extra: dict) -> dict:
    """``metrics.shift`` of a shift-aware certificate: its non-certifiable points and
    geometries (``{}`` for the paper's methods, whose metrics stay as they were)."""
    if s.method not in SHIFT_METHODS:
        return {}
    bad = ~(np.isfinite(scr.lo).all(axis=2) & np.isfinite(scr.hi).all(axis=2))
    return {"shift": {"method": s.method, "not_certifiable_points": int(bad.sum()),
                      "not_certifiable_geometries": int(bad.any(axis=1).sum()), **extra}}


#: float64 values held per operating point and ensemble member at the peak of the search
#: (the members' predictions of 16 targets, and their concatenation), and per point besides
#: (features, means, spreads, bounds and screens of 16 targets)
_VALUES_PER_MEMBER, _VALUES_PER_POINT = 2 * 16, 20 * 16


def check_memory(s: SearchSettings, members: int) -> None:
    """Refuse, before any work, a search whose operating points (``2**log2_geometries`` x
    speeds) would not fit in this machine's memory; one line that says how much it needs."""
    from wingopt.solver.memory import available_bytes, size

    points = 2**s.log2_geometries * len(s.speeds)
    need = 8 * points * (members * _VALUES_PER_MEMBER + _VALUES_PER_POINT)
    have = available_bytes()
    if have is not None and need > 0.8 * have:
        raise PipelineError(f"search: {points:,} operating points (2**search.log2_geometries = "
                            f"2**{s.log2_geometries} geometries x {len(s.speeds)} speeds) with {members} ensemble "
                            f"members need about {size(need)}, more than the {size(have)} of memory available: "
                            "lower search.log2_geometries")


def search_scales(inputs: SearchInputs, s: SearchSettings, y_train: np.ndarray) -> dict:
    """The training load limits, the directional scales and the declared directional margins."""
    scales = training_scales(y_train, load_percentiles(s))
    scales["directional"] = directional_margins(y_train, features_matrix(inputs.train_features), s,
                                                scales["s_n_beta"], scales["s_n_r"])
    scales.update({k: scales["directional"][k] for k in ("tau_beta", "tau_r")})
    return scales


def run(inputs: SearchInputs, params: SearchParams, ctx: Context) -> SearchOutputs:
    s = params.search
    mission = Mission.from_settings(s)
    ci, bundle, y_train, support = _load(inputs, s)
    check_memory(s, bundle.ensemble.members)
    scales = search_scales(inputs, s, y_train)
    try:
        base = base_limits(s, ci, scales)
    except ValueError as exc:
        raise PipelineError(str(exc)) from None

    t0 = time.perf_counter()
    sur = Surrogate(bundle, sobol_geometries(s.log2_geometries, params.study.seed), mission.speeds)
    ctx.progress("trim bisection", 0, 1)
    alpha, reach = bisect_trim(sur.mean_lift, len(sur.V), *mission.alpha_range, mission.weight, s.bisection_steps)
    ctx.progress("trim bisection", 1, 1)
    t1 = time.perf_counter()
    ops = OperatingPoints.evaluate(sur, alpha, reach, mission.alpha_range[0], support, ctx.execution.workers)
    ci, ratio, shift = _shift_target(ci, s, sur, ops, mission.alpha_range[0])
    t2 = time.perf_counter()
    scr = ops.screen(ci, s.method, s.level, base, mission, scales)
    calls, extra, opt_timing, sobol = sur.calls + 1, {}, {}, {}
    if s.optimizer != "sobol":
        ev = DesignEvaluator(bundle, mission, support, ci, s.method, s.level, base, scales, s.bisection_steps,
                             ctx.execution.workers)
        final, comparison, opt_timing = optimised_search(ev, ops, scr, s, params.study.seed,
                                                         time.perf_counter() - t0,
                                                         lambda i, n: ctx.progress("optimiser", i, n))
        # the Sobol search's own tables, for freeze's Sobol designs (after its timing ends)
        sobol = {"sobol_candidates": candidates_table(ops, scr, ops.lift_error(scr, mission.weight)),
                 "sobol_front": front_table(ops, scr.front)}
        ops, scr, calls, extra = final.ops, final.screening, calls + ev.calls, {"comparison": comparison}
    sens = sensitivity(ops, ci, scenarios(ci, s, base, scales), mission, scales)
    t3 = time.perf_counter()

    err = ops.lift_error(scr, mission.weight)
    if not scr.front.any():
        ctx.log("search: no geometry passes every hard screen; freeze has nothing to choose from")
    metrics = {**search_metrics(ops, scr, s, scales, base, mission), "sensitivity": sens, "surrogate_calls": calls,
               **extra, **_shift_metrics(s, ops, scr, shift), "timing": {"trim_seconds": round(t1 - t0, 3), "bounds_seconds": round(t2 - t1, 3),
                                   "screen_seconds": round(t3 - t2, 3), **opt_timing}}
    certificate = SearchCertificate(method=s.method, level=s.level, limits=base.as_dict(),
                                    scales={k: scales[k] for k in DIRECTIONAL_KEYS},
                                    mission=mission_record(mission, s.bisection_steps), density_ratio=ratio)
    return SearchOutputs(candidates=candidates_table(ops, scr, err), points=points_table(ops, err),
                         front=front_table(ops, scr.front), certificate=certificate.record(),
                         metrics=metrics, **sobol)
