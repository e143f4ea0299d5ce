"""Stage ``freeze`` (SPEC §8; paper §4.4, App. E Eq. E8-E10).

Chooses the representatives of the predicted front: the three objective minima, the
balanced knee, then farthest points in objectives normalised over the front, with
deterministic tie-breaking (``wingopt.search.pareto``). It writes, as ``frozen``
artifacts, the designs with their roles and conservative objectives, their operating
points (the solver inputs ``verify`` runs, trim angles included), the frozen bounds of
every interval method at those points, and the certificate (quantiles, support and load
limits, directional scales). Once they are written, nothing upstream of ``freeze`` may
run again in this study (rule ``no-upstream-rerun-after-freeze``).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from wingopt.calibration.conformal import ConformalIntervals
from wingopt.calibration.support import support_bin
from wingopt.conventions import FEATURE_COLUMNS, TARGET_COLUMNS
from wingopt.pipeline.errors import PipelineError
from wingopt.search.mission import GEOMETRY_COLUMNS, features
from wingopt.search.pareto import normalise, representatives
from wingopt.search.robust import OBJECTIVES, objectives
from wingopt.conventions import level_key, method_key
from wingopt.stages.partitions import group_rows
from wingopt.stages.search import CANDIDATE

_OBJ_TOLERANCE = 1e-9


def interval_methods(ci: ConformalIntervals, level: float) -> list[tuple[str, float]]:
    """The (method, level) pairs frozen for verification (paper Table 10): the raw spread
    and support-Mondrian at the certificate level, global joint at every level."""
    return [("raw", level), *(("global_joint", v) for v in ci.levels), ("support_mondrian", level)]


def _column(table: pa.Table, name: str, what: str) -> np.ndarray:
    if name not in table.column_names:
        raise PipelineError(f"freeze: {what} lacks the column {name}")
    return table.column(name).to_numpy(zero_copy_only=False)


def run(inputs, params, ctx):
    k = params["freeze"]["designs"]
    cand, front, sm = inputs["candidates"], inputs["front"], inputs["metrics"]
    try:
        ci = ConformalIntervals.from_dict(inputs["intervals"])
    except ValueError as exc:
        raise PipelineError(f"freeze: {exc}") from None
    is_front = _column(cand, "nondominated", "search.candidates").astype(bool)
    if not is_front.any():
        raise PipelineError("freeze: the search found no geometry that passes every hard screen, so there is "
                            "nothing to freeze (see search's metrics: counts)")
    missing = [k for k in ("mission", "certificate", "scales", "limits") if k not in sm]
    if missing:
        raise PipelineError(f"freeze: search.metrics lacks {', '.join(missing)}")
    ids_all = _column(cand, CANDIDATE, "search.candidates")
    if len(np.unique(ids_all)) != len(ids_all):
        raise PipelineError("freeze: search.candidates holds a candidate id twice")
    J_all = np.column_stack([_column(cand, o, "search.candidates") for o in OBJECTIVES])
    ids, J = ids_all[is_front], J_all[is_front]
    chosen = representatives(J, ids, k)
    if len(chosen) < k:
        ctx.log(f"freeze: the front holds {len(chosen)} designs, fewer than freeze.designs = {k}; all are frozen")
    order = [i for i, _ in chosen]
    roles = {i: r for i, r in chosen}
    row_of = {int(i): r for r, i in enumerate(ids_all)}
    rows = np.array([row_of[i] for i in order])
    Z = normalise(J)
    z_of = {int(i): Z[r] for r, i in enumerate(ids)}

    # operating points and their frozen bounds (from the search's stored mean and spread)
    by_id = group_rows(front, (CANDIDATE,))
    K = len(sm["mission"]["speeds"])
    pts = []
    for i in order:
        r = by_id.get((i,))
        if r is None or len(r) != K:
            raise PipelineError(f"freeze: search.front lacks the {K} operating points of candidate {i}")
        pts.append(r[np.argsort(_column(front, "point", "search.front")[r], kind="stable")])
    pts = np.concatenate(pts)
    take = lambda name: _column(front, name, "search.front")[pts]  # noqa: E731
    mu = np.column_stack([take(f"mu_{t}") for t in TARGET_COLUMNS])
    sigma = np.column_stack([take(f"sigma_{t}") for t in TARGET_COLUMNS])
    d20, alpha, V = take("d20"), take("alpha"), take("V")
    G = np.column_stack([_column(cand, c, "search.candidates")[np.repeat(rows, K)] for c in GEOMETRY_COLUMNS])
    x = features(G, alpha, V)

    cert = sm["certificate"]
    bound_rows = {c: [] for c in (CANDIDATE, "point", "method", "level", "target", "mu", "sigma", "lo", "hi")}
    frozen = {}
    for method, level in interval_methods(ci, cert["level"]):
        lo, hi = ci.predict_interval(mu, sigma, method, level, support=d20)
        frozen[(method, level)] = (lo, hi)
        n_pts = len(mu)
        for c, v in ((CANDIDATE, np.repeat(_column(front, CANDIDATE, "search.front")[pts], 16)),
                     ("point", np.repeat(take("point"), 16)), ("method", [method] * n_pts * 16),
                     ("level", [level] * n_pts * 16), ("target", list(TARGET_COLUMNS) * n_pts),
                     ("mu", mu.ravel()), ("sigma", sigma.ravel()), ("lo", lo.ravel()), ("hi", hi.ravel())):
            bound_rows[c].extend(np.asarray(v).tolist())

    # the frozen objectives are the search's, recomputed from the frozen bounds
    lo, hi = frozen[(cert["method"], cert["level"])]
    n = len(order)
    q, S = x[:, FEATURE_COLUMNS.index("q")], x[:, FEATURE_COLUMNS.index("S")]
    span = 2.0 * G[::K, GEOMETRY_COLUMNS.index("b")]
    scales = sm["scales"]
    J_frozen = objectives(lo.reshape(n, K, -1), hi.reshape(n, K, -1), (q * S).reshape(n, K), span,
                          sm["mission"]["speed_weights"], scales["s_n_beta"], scales["s_n_r"])
    if not np.allclose(J_frozen, J_all[rows], rtol=_OBJ_TOLERANCE, atol=0.0):
        raise PipelineError("freeze: the objectives recomputed from search.front differ from search.candidates; "
                            "the search's artifacts do not belong together")

    designs = pa.table({
        "rank": np.arange(n, dtype=np.int64), CANDIDATE: np.array(order, dtype=np.int64),
        "roles": ["+".join(roles[i]) for i in order],
        **{c: G[::K, j] for j, c in enumerate(GEOMETRY_COLUMNS)}, "span": span,
        **{o: J_frozen[:, j] for j, o in enumerate(OBJECTIVES)},
        **{f"{o}_normalised": np.array([z_of[i][j] for i in order]) for j, o in enumerate(OBJECTIVES)},
    })
    points = pa.table({
        CANDIDATE: np.repeat(np.array(order, dtype=np.int64), K), "point": take("point").astype(np.int64),
        **{c: x[:, j] for j, c in enumerate(FEATURE_COLUMNS)},
        "d20": d20, "support_bin": support_bin(d20, ci.support_thresholds_).astype(np.int64),
    })
    bounds = pa.table({c: pa.array(v) for c, v in bound_rows.items()})
    certificate = {
        "certificate": cert, "limits": sm["limits"], "scales": scales, "mission": sm["mission"],
        "methods": [method_key(m, v) for m, v in interval_methods(ci, cert["level"])],
        "quantiles": {**{f"global_joint_{level_key(v)}": ci.quantile("global_joint", v) for v in ci.levels},
                      **{f"support_mondrian_{level_key(v)}": ci.quantile("support_mondrian", v).tolist()
                         for v in ci.levels}},
        "support_thresholds": ci.support_thresholds_.tolist(), "support_percentiles": list(ci.support_percentiles),
        "floors": ci.floors_.tolist(), "targets": list(TARGET_COLUMNS),
    }
    metrics = {
        "ids": [int(i) for i in order],
        "roles": {str(i): roles[i] for i in order},
        "n_front": int(is_front.sum()), "n_designs": n, "n_points": int(len(mu)),
        **{f"{r}_id": next(int(i) for i in order if r in roles[i])
           for r in ("min_drag", "min_bending", "min_directional", "knee")},
    }
    return {"designs": designs, "operating_points": points, "bounds": bounds, "certificate": certificate,
            "metrics": metrics}
