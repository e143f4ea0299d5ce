"""External verification of the frozen designs (paper §4.5, Tables 9-12, Eq. F3; stage ``verify``).

Plain functions on arrays; the solver's outputs at the ``m = n K`` frozen operating points
(``n`` designs, ``K`` speeds, design-major) are the truth ``y[m, 16]`` (``TARGET_COLUMNS``):

* ``error_table`` -- per target MAE, RMSE, NRMSE by the truth's own sd (``nrmse_truth_sd``,
  paper Eq. F3, ``ddof = 0`` so that ``R2 = 1 - NRMSE**2``) and R2;
* ``dimensional_accuracy`` -- decoded lift, drag, root shear, bending and twist (paper
  Table 9): MAE, RMSE, MAE relative to the mean absolute truth, decoded coverage;
* ``coverage_by_method`` -- joint coverage over the 14 optimisation outputs and marginal
  coverage over all 16 of every frozen interval method (paper Table 10);
* ``hard_constraints`` -- each hard screen on the truth, support on the frozen inputs
  (paper Table 11);
* ``objective_check`` -- realised objectives against the frozen upper bounds and
  realised nondominance among the frozen designs (paper Table 12, §4.5.4);
* ``realised_comparison`` -- an optimiser study's frozen Sobol and optimised designs,
  both verified here: realised objectives, how many realised Sobol designs a realised
  hard-feasible optimised design dominates, feasibility and bounds of both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wingopt.calibration.conformal import OPT_TARGETS
from wingopt.calibration.evaluation import covered, joint_coverage, marginal_coverage
from wingopt.conventions import DECODED, OUTPUT_UNITS, TARGET_COLUMNS, decoding_factors, method_key
from wingopt.search.pareto import KNEE, MINIMUM_ROLES, dominated_by, nondominated
from wingopt.search.robust import (OBJECTIVES, SCREENS, SIGN_TARGETS, Directional, Limits, lift_error,
                                   point_screens, realised_objectives)
from wingopt.surrogate.selection import nrmse_truth_sd, r2, rmse

#: The hard constraints checked on the new outputs, and all of them together.
CONSTRAINTS: tuple[str, ...] = (*SCREENS, "all")
#: The frozen roles whose designs the metrics list.
ROLES: tuple[str, ...] = (*MINIMUM_ROLES, KNEE)


def input_mismatch(solved: dict, frozen: dict) -> float:
    """Largest relative difference ``max |solved - frozen| / |frozen|`` over the columns of
    ``frozen`` (e.g. ``S, AR, mac, q`` of the solver against the frozen features)."""
    return max(float(np.max(np.abs(solved[c] - frozen[c]) / np.abs(frozen[c]))) for c in frozen)


def frozen_bound_arrays(cols: dict, ids, point) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The frozen bounds per method key (``method_key``) as ``(lo, hi, mu)``, each
    ``[m, 16]`` in the order of the points ``(ids[m], point[m])``.

    ``cols`` holds the long-format columns of ``freeze.bounds``: ``candidate_id, point,
    method, level, target, mu, lo, hi``. ``ValueError`` if a method lacks a bound."""
    rows_of: dict[tuple, dict] = {}
    for r, key in enumerate(zip(cols["method"], cols["level"])):
        at = rows_of.setdefault((key[0], float(key[1])), {})
        at[(int(cols["candidate_id"][r]), int(cols["point"][r]), cols["target"][r])] = r
    out = {}
    for (method, level), at in rows_of.items():
        idx = np.array([[at.get((int(i), int(p), t), -1) for t in TARGET_COLUMNS] for i, p in zip(ids, point)])
        if (idx < 0).any():
            raise ValueError(f"freeze.bounds lacks some bounds of {method} at {level}")
        out[method_key(method, level)] = (cols["lo"][idx], cols["hi"][idx], cols["mu"][idx])
    return out


def error_table(y, mu) -> dict[str, np.ndarray]:
    """MAE, RMSE, NRMSE (``nrmse_truth_sd``: by the sd of ``y``, ddof 0) and R2 per column
    of the truth ``y[m, p]`` and the prediction ``mu[m, p]``; each ``[p]``."""
    return {"mae": np.abs(mu - y).mean(axis=0), "rmse": rmse(y, mu), "nrmse": nrmse_truth_sd(y, mu), "r2": r2(y, mu)}


def dimensional_accuracy(solved: dict, mu, lo, hi, factor: dict) -> dict[str, list]:
    """Paper Table 9 as columns: per decoded quantity of ``DECODED`` (``L, D`` [N],
    ``F_root`` [N], ``M_bend, M_twist`` [N m]) the MAE, RMSE, MAE / mean |truth| and the
    coverage of the decoded certificate interval. ``solved`` holds the truth ``[m]`` per
    quantity, ``mu, lo, hi[m, 16]`` the frozen coefficients, ``factor`` the
    ``decoding_factors`` ``[m]``."""
    dim = {k: [] for k in ("quantity", "unit", "mae", "rmse", "relative_mae", "coverage")}
    for name, coef, f in DECODED:
        j = TARGET_COLUMNS.index(coef)
        truth, pred = solved[name], mu[:, j] * factor[f]
        e = pred - truth
        dim["quantity"].append(name)
        dim["unit"].append(OUTPUT_UNITS[name])
        dim["mae"].append(float(np.abs(e).mean()))
        dim["rmse"].append(float(np.sqrt((e**2).mean())))
        dim["relative_mae"].append(float(np.abs(e).mean() / np.abs(truth).mean()))
        dim["coverage"].append(float(np.mean(covered(truth, lo[:, j] * factor[f], hi[:, j] * factor[f]))))
    return dim


def coverage_by_method(y, frozen: dict) -> dict[str, list]:
    """Paper Table 10 as columns, one row per method key of ``frozen`` (sorted): runs whose
    14 optimisation outputs are all covered, joint coverage over those 14 and marginal
    coverage over all 16 targets."""
    cov = {k: [] for k in ("method", "covered", "n", "joint_coverage", "marginal_coverage")}
    for key in sorted(frozen):
        lo, hi, _ = frozen[key]
        inside = covered(y, lo, hi)
        joint = joint_coverage(inside)
        cov["method"].append(key)
        cov["covered"].append(int(round(joint * len(y))))
        cov["n"].append(len(y))
        cov["joint_coverage"].append(joint)
        cov["marginal_coverage"].append(marginal_coverage(inside, TARGET_COLUMNS))
    return cov


def hard_constraints(y3, d20, qS, limits: Limits) -> dict[str, np.ndarray]:
    """Each screen of ``CONSTRAINTS`` on the truth ``y3[n, K, 16]`` as a zero-width interval,
    support on the frozen ``d20[n, K]``; ``qS[n, K]`` [N]. Pass masks ``[n, K]``."""
    run_pass = point_screens(y3, y3, d20, qS, limits)
    run_pass["all"] = np.logical_and.reduce([run_pass[s] for s in SCREENS])
    return run_pass


@dataclass(frozen=True)
class ObjectiveCheck:
    """Realised objectives ``J_real[n, 3]``, ``ok[n, 3]`` where they are within their frozen
    bounds, and the realised nondominated mask ``front[n]`` among the frozen designs."""

    J_real: np.ndarray
    ok: np.ndarray
    front: np.ndarray


def objective_check(y3, qS, qSB, J_bound, speed_weights, d: Directional) -> ObjectiveCheck:
    """Realised objectives of the truth ``y3[n, K, 16]`` (decoding factors ``qS`` [N] and
    ``qSB = qS 2b`` [N m], each ``[n, K]``; ``d`` the certificate's directional scales and
    margins) against the frozen bounds ``J_bound[n, 3]``."""
    J_real = realised_objectives(y3, qS, qSB, speed_weights, d)
    return ObjectiveCheck(J_real, J_real <= J_bound, nondominated(J_real))


def minima(ids, J) -> dict[str, dict]:
    """Per objective of ``J[n, 3]``: the ids (sorted) of every design at its minimum, the
    minimum, ``tie`` (more than one design holds it) and ``constant`` (all ``n`` do), so a
    tie is reported as one instead of naming the smallest id as the minimum."""
    ids = np.asarray(ids)
    out = {}
    for j, o in enumerate(OBJECTIVES):
        at = J[:, j] == J[:, j].min()
        out[o] = {"ids": sorted(int(i) for i in ids[at]), "value": float(J[:, j].min()), "tie": bool(at.sum() > 1),
                  "constant": bool(at.all() and len(at) > 1)}
    return out


def joint_misses(y, lo, hi, ids, V, targets) -> list[dict]:
    """Every (design, speed, target) of the ``targets`` outside its interval: the runs that
    fail joint coverage and why (``y, lo, hi[m, 16]``, ``ids, V[m]``)."""
    out = []
    for j in [TARGET_COLUMNS.index(t) for t in targets]:
        for r in np.flatnonzero(~covered(y[:, j], lo[:, j], hi[:, j])):
            out.append({"candidate_id": int(ids[r]), "V": float(V[r]), "target": TARGET_COLUMNS[j],
                        "truth": float(y[r, j]), "lo": float(lo[r, j]), "hi": float(hi[r, j])})
    return sorted(out, key=lambda m: (m["candidate_id"], m["V"], m["target"]))


def coverage_misses(y, frozen: dict, ids, V) -> dict[str, list[dict]]:
    """``joint_misses`` over the 14 optimisation outputs of every frozen method key."""
    return {key: joint_misses(y, lo, hi, ids, V, OPT_TARGETS) for key, (lo, hi, _) in sorted(frozen.items())}


def target_coverage(y, lo, hi) -> np.ndarray:
    """Per-target share ``[p]`` of the rows of ``y[m, p]`` inside ``[lo, hi]``."""
    return covered(y, lo, hi).mean(axis=0)


def objectives_columns(designs: dict, J_bound, check: ObjectiveCheck, feasible, lift_error_max) -> dict:
    """Paper Table 12 as columns: ``designs`` holds ``rank, candidate_id, roles`` of the
    frozen designs; bounds, realised values and success per objective, feasibility at every
    speed ``feasible[n]``, realised nondominance and the worst lift error ``[n]`` [-]."""
    return {
        **designs,
        **{f"{o}_bound": J_bound[:, j] for j, o in enumerate(OBJECTIVES)},
        **{f"{o}_realised": check.J_real[:, j] for j, o in enumerate(OBJECTIVES)},
        **{f"{o}_ok": check.ok[:, j] for j, o in enumerate(OBJECTIVES)},
        "hard_feasible": feasible, "nondominated": check.front, "lift_error_max": lift_error_max,
    }


def verify_metrics(err: dict, cov: dict, run_pass: dict, check: ObjectiveCheck, order, roles, lift_error_max) -> dict:
    """The verification's summary (for people and the report): NRMSE and R2 statistics,
    coverage per method, constraints, objective bounds, realised front and minima, and the
    designs of each frozen role (``roles[n]`` as ``"min_drag+knee"`` text)."""
    feasible = run_pass["all"].all(axis=1)
    return {
        "n_designs": len(order), "n_runs": int(run_pass["all"].size),
        "nrmse_mean": float(np.nanmean(err["nrmse"])), "nrmse_median": float(np.nanmedian(err["nrmse"])),
        "r2_min": float(np.nanmin(err["r2"])), "r2_mean": float(np.nanmean(err["r2"])),
        "joint_coverage": dict(zip(cov["method"], cov["joint_coverage"])),
        "marginal_coverage": dict(zip(cov["method"], cov["marginal_coverage"])),
        "constraints": {c: int(run_pass[c].sum()) for c in CONSTRAINTS},
        "hard_feasible": int(feasible.sum()), "hard_feasible_runs": int(run_pass["all"].sum()),
        "bounds_ok": dict(zip(("drag", "bending", "directional"), (int(v) for v in check.ok.sum(axis=0)))),
        "nondominated": int(check.front.sum()),
        "lift_error_max": float(np.max(lift_error_max)),
        "realised_minima": minima(order, check.J_real),
        "frozen_roles": {r: [int(i) for i, rs in zip(order, roles) if r in rs.split("+")] for r in ROLES},
        "sign_targets": list(SIGN_TARGETS),
    }


def constraints_columns(run_pass: dict) -> dict:
    """Paper Table 11 as columns: passing runs, runs and success share per constraint."""
    return {"constraint": list(CONSTRAINTS), "passing": [int(run_pass[c].sum()) for c in CONSTRAINTS],
            "n": [int(run_pass[c].size) for c in CONSTRAINTS],
            "success": [float(run_pass[c].mean()) for c in CONSTRAINTS]}


@dataclass(frozen=True)
class VerifiedSet:
    """One set of frozen designs after the solver: ``ids[n]``, the frozen upper bounds
    ``J_bound[n, 3]``, the objective check and the hard-constraint pass mask of every run
    ``run_ok[n, K]`` (all screens together)."""

    ids: np.ndarray
    J_bound: np.ndarray
    check: ObjectiveCheck
    run_ok: np.ndarray

    @property
    def feasible(self) -> np.ndarray:
        """Designs ``[n]`` that pass every hard constraint at every speed."""
        return self.run_ok.all(axis=1)


#: Objectives whose slack is also reported relative to the realised value (J_dir is often 0).
_RELATIVE_SLACK = ("drag", "bending")


def bound_slack(v: VerifiedSet) -> dict:
    """How far the frozen upper bounds sit above the realised objectives: per objective
    the median and largest ``J_bound - J_real`` (the objective's units) and, for drag and
    bending, the median of ``(J_bound - J_real) / |J_real|``. A negative slack is a bound
    the solver broke."""
    out = {}
    for j, (o, name) in enumerate(zip(OBJECTIVES, ("drag", "bending", "directional"))):
        gap = v.J_bound[:, j] - v.check.J_real[:, j]
        rec = {"objective": o, "median": float(np.median(gap)), "max": float(gap.max()), "min": float(gap.min())}
        if name in _RELATIVE_SLACK:
            rec["relative_median"] = float(np.median(gap / np.abs(v.check.J_real[:, j])))
        out[name] = rec
    return out


def binomial_band(n: int, level: float, mass: float = 0.95) -> tuple[float, float]:
    """The central ``mass`` band of the covered share of ``n`` independent points each
    covered with probability ``level`` (``scipy.stats.binom``), as shares of ``n``."""
    from scipy.stats import binom

    lo, hi = binom.ppf([(1 - mass) / 2, (1 + mass) / 2], n, level)
    return float(lo / n), float(hi / n)


def front_audit(v: VerifiedSet, coverage: dict, certificate_key: str, level: float) -> dict:
    """``verify.metrics.front_audit``: the audited front designs (``freeze.audit``) on the
    solver's outputs. ``n`` designs, ``points`` runs; joint coverage over the 14
    optimisation outputs of the certificate's bounds (and of every frozen method), with the
    95% binomial band of the certificate's nominal ``level`` at that many points;
    hard-feasibility (designs feasible at every speed, and runs), the frozen objective
    bounds met (shares per objective) and the bound slack (``bound_slack``)."""
    joint = dict(zip(coverage["method"], coverage["joint_coverage"]))
    n_points = int(v.run_ok.size)
    band = binomial_band(n_points, level)
    return {
        "n": len(v.ids), "points": n_points, "certificate": certificate_key,
        "joint_coverage": joint[certificate_key], "joint_coverage_by_method": joint,
        "nominal": level, "band_95": list(band), "within_band": bool(band[0] <= joint[certificate_key] <= band[1]),
        "hard_feasible": float(v.feasible.mean()), "hard_feasible_runs": float(v.run_ok.mean()),
        "bounds_ok": dict(zip(("drag", "bending", "directional"), (float(c) for c in v.check.ok.mean(axis=0)))),
        "slack": bound_slack(v),
    }


def _set_record(v: VerifiedSet) -> dict:
    return {
        "designs": len(v.ids), "runs": int(v.run_ok.size),
        "hard_feasible": int(v.feasible.sum()), "hard_feasible_runs": int(v.run_ok.sum()),
        "bounds_ok": dict(zip(("drag", "bending", "directional"), (int(c) for c in v.check.ok.sum(axis=0)))),
        "covered": bool(v.check.ok.all()),
        "candidate_id": [int(i) for i in v.ids],
        "bound": {o: v.J_bound[:, j].tolist() for j, o in enumerate(OBJECTIVES)},
        "realised": {o: v.check.J_real[:, j].tolist() for j, o in enumerate(OBJECTIVES)},
        "realised_hard_feasible": [bool(f) for f in v.feasible],
    }


def realised_comparison(optimised: VerifiedSet, sobol: VerifiedSet, challengers: VerifiedSet | None = None,
                        pairs: dict | None = None) -> dict:
    """``verify.metrics.comparison`` of an optimiser study: both sets of frozen
    designs verified in this study, each with its feasibility, bounds met, frozen bounds
    and realised objectives, and the realised Sobol designs that a realised optimised
    design dominates. Only a design that passes every hard constraint at every speed on
    the solver's outputs may dominate (an infeasible wing is no better design), so the
    count can only be lower than by the objectives alone. The issue's acceptance:
    ``sobol_dominated.share >= 0.5``, optimised ``hard_feasible`` = all and ``covered``.

    ``predicted`` holds the same counts on the frozen conservative bounds (what the
    certificate claimed before the solver ran). With the ``challengers`` (freeze's matched
    designs of the optimised front; ``pairs``: challenger id -> the Sobol ids it
    challenges), ``challengers`` holds their set record and ``sobol_dominated``: the Sobol
    designs whose own challenger dominates them once both are realised (the claim the
    matching makes: predicted, every matched pair)."""
    by_opt = dominated_by(sobol.check.J_real, optimised.check.J_real[optimised.feasible])
    by_sobol = dominated_by(optimised.check.J_real, sobol.check.J_real[sobol.feasible])

    def record(mask, ids):
        return {"count": int(mask.sum()), "of": len(mask), "share": float(mask.mean()) if len(mask) else 0.0,
                "ids": [int(i) for i in ids[mask]]}

    dom = record(by_opt, sobol.ids)
    out = {
        "rule": "dominated: some realised design of the other set that is hard-feasible at every speed is no "
                "worse in every realised objective and better in one",
        "optimised": _set_record(optimised), "sobol": _set_record(sobol),
        "shared_designs": sorted(int(i) for i in np.intersect1d(optimised.ids, sobol.ids)),
        "sobol_dominated": dom, "optimised_dominated": record(by_sobol, optimised.ids),
        "predicted": {"sobol_dominated": record(dominated_by(sobol.J_bound, optimised.J_bound), sobol.ids),
                      "optimised_dominated": record(dominated_by(optimised.J_bound, sobol.J_bound), optimised.ids)},
        "acceptance": {"sobol_dominated_half": dom["share"] >= 0.5,
                       "optimised_hard_feasible": bool(optimised.feasible.all()),
                       "optimised_covered": bool(optimised.check.ok.all())},
    }
    if challengers is not None:
        if pairs is None:
            raise ValueError("realised_comparison: challengers need their pairs (challenger id -> Sobol ids)")
        out["challengers"] = {**_set_record(challengers), **_matched(sobol, challengers, pairs, record)}
    return out


def _matched(sobol: VerifiedSet, ch: VerifiedSet, pairs: dict, record) -> dict:
    """Per Sobol design: does its challenger dominate it, predicted (bounds) and realised
    (the challenger hard-feasible at every speed)."""
    row = {int(i): r for r, i in enumerate(ch.ids)}
    unknown = sorted(int(c) for c in pairs if int(c) not in row)
    if unknown:
        raise ValueError(f"challenger pairs name designs that are not challengers: {unknown}")
    of: dict[int, int] = {}
    for c, ss in pairs.items():
        for s in ss:
            if of.setdefault(int(s), int(c)) != int(c):
                raise ValueError(f"Sobol design {int(s)} has two challengers, {of[int(s)]} and {int(c)}")
    pred, real = np.zeros(len(sobol.ids), bool), np.zeros(len(sobol.ids), bool)
    for n, s in enumerate(sobol.ids):
        c = of.get(int(s))
        if c is None:
            continue
        r = row[c]
        pred[n] = dominated_by(sobol.J_bound[n:n + 1], ch.J_bound[r:r + 1])[0]
        real[n] = bool(ch.feasible[r]) and dominated_by(sobol.check.J_real[n:n + 1], ch.check.J_real[r:r + 1])[0]
    return {"pairs": {str(int(s)): of.get(int(s)) for s in sobol.ids},
            "sobol_dominated_predicted": record(pred, sobol.ids), "sobol_dominated": record(real, sobol.ids)}


@dataclass(frozen=True)
class DesignChecks:
    """One set of frozen designs checked on the solver's outputs: the decoding factors,
    every hard constraint's pass mask per run, the realised objectives against the
    frozen bounds, and each design's worst lift error over its speeds."""

    factor: dict
    run_pass: dict
    J_bound: np.ndarray
    check: ObjectiveCheck
    lift_max: np.ndarray


def check_designs(y, points: dict, J_bound, cert: dict, K: int) -> DesignChecks:
    """:class:`DesignChecks` of the solver's outputs ``y[m, 16]`` at the frozen points
    (``points``: their ``q, S, b, mac, d20`` [m]), the designs' frozen objective bounds
    ``J_bound[n, 3]`` and the certificate record ``cert`` (limits, mission, scales)."""
    factor = decoding_factors(points["q"], points["S"], points["b"], points["mac"])
    limits = Limits(**cert["limits"])
    y3, qS = y.reshape(-1, K, len(TARGET_COLUMNS)), factor["qS"].reshape(-1, K)
    run_pass = hard_constraints(y3, points["d20"].reshape(-1, K), qS, limits)
    check = objective_check(y3, qS, factor["qSB"].reshape(-1, K), J_bound, cert["mission"]["speed_weights"],
                            Directional.of(cert["scales"]))
    return DesignChecks(factor, run_pass, J_bound, check, lift_error(y3, y3, qS, limits.weight).max(axis=1))
