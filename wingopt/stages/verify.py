"""Stage ``verify`` (SPEC §8; paper §4.5 and its tables, the external-validation appendix).

Runs the solver, with the study's lattice, at the frozen operating points and compares
the new outputs with the frozen predictions, bounds and objectives:

* per target: MAE, RMSE, NRMSE (by the standard deviation, ``ddof = 0``, of the new
  outputs, so that ``R2 = 1 - NRMSE**2``) and R2 (the appendix's target-metrics table);
* decoded lift, drag, root shear, bending and twist: MAE, RMSE, MAE relative to the mean
  absolute solver value, and coverage of the decoded certificate interval (paper Table 9);
* joint coverage over the 14 optimisation outputs of every frozen interval method, and
  marginal coverage over all 16 (paper Table 10);
* each hard constraint on the new outputs, support on the frozen inputs (paper Table 11);
* per design: realised objectives against their frozen upper bounds, feasibility at
  every speed, and nondominance among the frozen designs (paper Table 12, §4.5.4).

Every output is an external result: no stage may read them, and nothing upstream may run
again in this study (rules ``external-results-are-not-inputs`` and
``no-upstream-rerun-after-verify``).
"""

from __future__ import annotations

import os
import time

import numpy as np
import pyarrow as pa

from wingopt.calibration.conformal import OPT_INDEX
from wingopt.calibration.evaluation import covered
from wingopt.conventions import (DECODED, DERIVED_COLUMNS, DIMENSIONAL_COLUMNS, INPUT_COLUMNS, OUTPUT_UNITS,
                                 TARGET_COLUMNS, decoding_factors, method_key)
from wingopt.pipeline.errors import PipelineError
from wingopt.search.pareto import nondominated
from wingopt.search.robust import OBJECTIVES, SIGN_TARGETS, Limits, lift_error, point_screens, realised_objectives
from wingopt.stages.generate import check_backend, solve_on_executor
from wingopt.stages.partitions import group_rows
from wingopt.stages.search import CANDIDATE
from wingopt.surrogate.selection import nrmse, r2

CONSTRAINTS = ("lift", "signs", "support", "shear", "twist", "all")
#: Largest relative difference allowed between the frozen and the solver's S, AR, mac, q.
INPUT_RTOL = 1e-9


def error_table(y, mu) -> dict[str, np.ndarray]:
    """MAE, RMSE, NRMSE (by the sd of ``y``, ddof 0) and R2 per column of ``y[n, p]``."""
    e = mu - y
    sd = y.std(axis=0)
    return {"mae": np.abs(e).mean(axis=0), "rmse": np.sqrt((e**2).mean(axis=0)),
            "nrmse": nrmse(y, mu, np.where(sd > 0, sd, np.nan)), "r2": r2(y, mu)}


def run(inputs, params, ctx):
    designs, points, bounds, cert = inputs["designs"], inputs["operating_points"], inputs["bounds"], inputs["certificate"]
    ex = ctx.resources.get("execution", {})
    check_backend("verify", params["solver"])
    ids = points.column(CANDIDATE).to_numpy()
    pt = points.column("point").to_numpy()
    n = len(ids)
    K = len(cert["mission"]["speeds"])
    if n == 0 or n % K:
        raise PipelineError(f"verify: freeze.operating_points holds {n} points, not {K} per design")
    order = designs.column(CANDIDATE).to_numpy()
    if not np.array_equal(np.repeat(order, K), ids) or not np.array_equal(np.tile(np.arange(K), len(order)), pt):
        raise PipelineError("verify: freeze.operating_points does not hold each frozen design's points in order")

    ctx.progress("solver runs", 0, n)
    x_in = np.column_stack([points.column(c).to_numpy() for c in INPUT_COLUMNS])
    t0 = time.perf_counter()
    out, pids = solve_on_executor(ctx.executor, x_in, params["solver"], ex,
                                  DERIVED_COLUMNS + TARGET_COLUMNS + DIMENSIONAL_COLUMNS)
    solve_seconds = time.perf_counter() - t0
    ctx.progress("solver runs", n, n)
    y = np.column_stack([out[t] for t in TARGET_COLUMNS])
    frozen_x = {c: points.column(c).to_numpy() for c in DERIVED_COLUMNS}
    mismatch = max(float(np.max(np.abs(out[c] - frozen_x[c]) / np.abs(frozen_x[c]))) for c in DERIVED_COLUMNS)
    if not mismatch <= INPUT_RTOL:
        raise PipelineError(f"verify: the solver's S, AR, mac, q differ from the frozen operating points by "
                            f"{mismatch:.3g} (relative, more than {INPUT_RTOL:g}): the frozen features are not those "
                            "of the frozen inputs")

    # frozen bounds, per method, as [n, 16] in the points' order
    col = {c: bounds.column(c).to_numpy(zero_copy_only=False) for c in (CANDIDATE, "point", "target", "mu", "lo", "hi")}
    frozen = {}
    for (method, level), rows in group_rows(bounds, ("method", "level")).items():
        at = {(int(col[CANDIDATE][r]), int(col["point"][r]), col["target"][r]): r for r in rows}
        idx = np.array([[at.get((int(i), int(p), t), -1) for t in TARGET_COLUMNS] for i, p in zip(ids, pt)])
        if (idx < 0).any():
            raise PipelineError(f"verify: freeze.bounds lacks some bounds of {method} at {level}")
        frozen[method_key(method, level)] = (col["lo"][idx], col["hi"][idx], col["mu"][idx])
    c_key = method_key(cert["certificate"]["method"], cert["certificate"]["level"])
    if c_key not in frozen:
        raise PipelineError(f"verify: freeze.bounds lacks the certificate's bounds ({c_key})")
    lo_c, hi_c, mu = frozen[c_key]

    # per-target accuracy (the appendix's target-metrics table)
    err = error_table(y, mu)
    covered_c = covered(y, lo_c, hi_c)
    targets = pa.table({"target": list(TARGET_COLUMNS), "unit": [OUTPUT_UNITS[t] for t in TARGET_COLUMNS],
                        **err, "coverage": covered_c.mean(axis=0)})

    # paper Table 9: decoded dimensional accuracy and certificate coverage
    factor = decoding_factors(*(points.column(c).to_numpy() for c in ("q", "S", "b", "mac")))
    dim = {k: [] for k in ("quantity", "unit", "mae", "rmse", "relative_mae", "coverage")}
    for name, coef, f in DECODED:
        j = TARGET_COLUMNS.index(coef)
        truth, pred = out[name], mu[:, j] * factor[f]
        e = pred - truth
        dim["quantity"].append(name)
        dim["unit"].append(OUTPUT_UNITS[name])
        dim["mae"].append(float(np.abs(e).mean()))
        dim["rmse"].append(float(np.sqrt((e**2).mean())))
        dim["relative_mae"].append(float(np.abs(e).mean() / np.abs(truth).mean()))
        dim["coverage"].append(float(np.mean(covered(truth, lo_c[:, j] * factor[f], hi_c[:, j] * factor[f]))))
    dimensional = pa.table(dim)

    # paper Table 10: joint coverage of every frozen method
    cov = {k: [] for k in ("method", "covered", "n", "joint_coverage", "marginal_coverage")}
    for key in sorted(frozen):
        lo, hi, _ = frozen[key]
        inside = covered(y, lo, hi)
        cov["method"].append(key)
        cov["covered"].append(int(inside[:, OPT_INDEX].all(axis=1).sum()))
        cov["n"].append(n)
        cov["joint_coverage"].append(float(inside[:, OPT_INDEX].all(axis=1).mean()))
        cov["marginal_coverage"].append(float(inside.mean()))
    coverage = pa.table(cov)

    # paper Table 11: hard constraints on the new outputs (support: the frozen inputs)
    lim = cert["limits"]
    limits = Limits(lim["weight"], lim["lift_tolerance"], lim["shear"], lim["twist"], lim["support"])
    d20 = points.column("d20").to_numpy()
    y3 = y.reshape(-1, K, 16)
    run_pass = point_screens(y3, y3, d20.reshape(-1, K), factor["qS"].reshape(-1, K), limits)
    run_pass["all"] = np.logical_and.reduce([run_pass[s] for s in CONSTRAINTS[:-1]])
    constraints = pa.table({"constraint": list(CONSTRAINTS),
                            "passing": [int(run_pass[c].sum()) for c in CONSTRAINTS], "n": [n] * len(CONSTRAINTS),
                            "success": [float(run_pass[c].mean()) for c in CONSTRAINTS]})

    # paper Table 12 and §4.5.4: realised objectives against the frozen bounds; nondominance
    scales, mission = cert["scales"], cert["mission"]
    span = designs.column("span").to_numpy()
    J_real = realised_objectives(y3, factor["qS"].reshape(-1, K), span, mission["speed_weights"],
                                 scales["s_n_beta"], scales["s_n_r"])
    J_bound = np.column_stack([designs.column(o).to_numpy() for o in OBJECTIVES])
    ok = J_real <= J_bound
    feasible = run_pass["all"].all(axis=1)
    realised_front = nondominated(J_real)
    objectives_table = pa.table({
        "rank": designs.column("rank"), CANDIDATE: designs.column(CANDIDATE), "roles": designs.column("roles"),
        **{f"{o}_bound": J_bound[:, j] for j, o in enumerate(OBJECTIVES)},
        **{f"{o}_realised": J_real[:, j] for j, o in enumerate(OBJECTIVES)},
        **{f"{o}_ok": ok[:, j] for j, o in enumerate(OBJECTIVES)},
        "hard_feasible": feasible, "nondominated": realised_front,
        "lift_error_max": lift_error(y3, y3, factor["qS"].reshape(-1, K), limits.weight).max(axis=1),
    })
    truth = pa.table({CANDIDATE: ids, "point": pt, **{c: points.column(c).to_numpy() for c in INPUT_COLUMNS},
                      **{c: out[c] for c in DERIVED_COLUMNS + TARGET_COLUMNS + DIMENSIONAL_COLUMNS}})

    roles = designs.column("roles").to_pylist()
    who = lambda role: [int(i) for i, r in zip(order, roles) if role in r.split("+")]  # noqa: E731
    metrics = {
        "n_designs": len(order), "n_runs": n,
        "nrmse_mean": float(np.nanmean(err["nrmse"])), "nrmse_median": float(np.nanmedian(err["nrmse"])),
        "r2_min": float(np.nanmin(err["r2"])), "r2_mean": float(np.nanmean(err["r2"])),
        "joint_coverage": dict(zip(cov["method"], cov["joint_coverage"])),
        "marginal_coverage": dict(zip(cov["method"], cov["marginal_coverage"])),
        "constraints": {c: int(run_pass[c].sum()) for c in CONSTRAINTS},
        "hard_feasible": int(feasible.sum()), "hard_feasible_runs": int(run_pass["all"].sum()),
        "bounds_ok": {"drag": int(ok[:, 0].sum()), "bending": int(ok[:, 1].sum()), "directional": int(ok[:, 2].sum())},
        "nondominated": int(realised_front.sum()),
        "lift_error_max": float(objectives_table.column("lift_error_max").to_numpy().max()),
        "realised_minima": {o: int(order[int(np.lexsort((order, J_real[:, j]))[0])]) for j, o in enumerate(OBJECTIVES)},
        "frozen_roles": {r: who(r) for r in ("min_drag", "min_bending", "min_directional", "knee")},
        "input_mismatch_max": mismatch,
        "sign_targets": list(SIGN_TARGETS),
        # how the runs were executed changes nothing in the results: volatile, not hashed
        "timing": {"executor": ctx.executor.kind, "workers": ctx.executor.workers, "solver_pids": pids,
                   "stage_pid": os.getpid(), "solve_seconds": round(solve_seconds, 3)},
    }
    return {"truth": truth, "targets": targets, "dimensional": dimensional, "coverage": coverage,
            "constraints": constraints, "objectives": objectives_table, "metrics": metrics}
