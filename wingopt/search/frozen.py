"""The frozen representatives' tables (paper §4.4, App. E Eq. E11–E13; stage ``freeze``).

Given the search's candidates and front, the representatives chosen by
``wingopt.search.pareto.representatives`` are frozen as: their operating points (the 12
features of each design's ``K`` trimmed points), the bounds of every interval method of
paper Table 10 at those points, their conservative objectives recomputed from the frozen
bounds (they must equal the search's), and the certificate record ``verify`` reads.
Arrays are per frozen point ``[m = n K]`` in design order, speeds in order within a design.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from wingopt.calibration.conformal import ConformalIntervals
from wingopt.calibration.support import support_bin
from wingopt.conventions import FEATURE_COLUMNS, GEOMETRY_COLUMNS, TARGET_COLUMNS, level_key, method_key
from wingopt.search.certificate import SearchCertificate
from wingopt.search.mission import features
from wingopt.search.pareto import KNEE, MINIMUM_ROLES, normalise, representatives, ties
from wingopt.search.robust import OBJECTIVES, objectives
from wingopt.search.screening import CANDIDATE, point_factors


_N_TARGETS = len(TARGET_COLUMNS)
_BOUND_COLUMNS = (CANDIDATE, "point", "method", "level", "target", "mu", "sigma", "lo", "hi")


def interval_methods(ci: ConformalIntervals, level: float, method: str = "global_joint") -> list[tuple[str, float]]:
    """The (method, level) pairs frozen for verification (paper Table 10): the raw spread
    and support-Mondrian at the certificate level, global joint at every level, and the
    certificate's own ``method`` at its level where it is none of those."""
    out = [("raw", level), *(("global_joint", v) for v in ci.levels), ("support_mondrian", level)]
    return out if (method, level) in out else [*out, (method, level)]


def design_point_rows(point_ids: np.ndarray, point_index: np.ndarray, order, K: int) -> np.ndarray:
    """Rows of a per-point table holding the ``K`` points of each design of ``order``, in
    design order and, within a design, by point index (``ValueError`` if some are missing).

    ``point_ids[m]`` is each row's candidate id and ``point_index[m]`` its speed index."""
    rows_of: dict[int, list[int]] = {}
    for r, i in enumerate(np.asarray(point_ids).tolist()):
        rows_of.setdefault(int(i), []).append(r)
    out = []
    for i in order:
        r = np.array(rows_of.get(int(i), []), dtype=np.int64)
        if len(r) != K:
            raise ValueError(f"search.front lacks the {K} operating points of candidate {i}")
        out.append(r[np.argsort(point_index[r], kind="stable")])
    return np.concatenate(out)


def frozen_bounds(ci: ConformalIntervals, mu, sigma, d20, level: float, method: str = "global_joint",
                  weights=None) -> dict[tuple[str, float], tuple]:
    """``lo, hi[m, 16]`` of every method of ``interval_methods`` at the points ``mu, sigma[m, 16]``
    (``weights``: the points' ``shift.TargetWeights``, for a ``weighted_joint`` certificate)."""
    return {(m, lv): ci.predict_interval(mu, sigma, m, lv, support=d20,
                                         **({"weights": weights} if m == "weighted_joint" else {}))
            for m, lv in interval_methods(ci, level, method)}


def bounds_table(ids, point, mu, sigma, frozen: dict) -> pa.Table:
    """One row per point, method and target: ``mu, sigma, lo, hi`` (long format)."""
    cols = {c: [] for c in _BOUND_COLUMNS}
    m = len(mu)
    for (method, level), (lo, hi) in frozen.items():
        for c, v in ((CANDIDATE, np.repeat(ids, _N_TARGETS)), ("point", np.repeat(point, _N_TARGETS)),
                     ("method", [method] * m * _N_TARGETS), ("level", [level] * m * _N_TARGETS),
                     ("target", list(TARGET_COLUMNS) * m), ("mu", mu.ravel()), ("sigma", sigma.ravel()),
                     ("lo", lo.ravel()), ("hi", hi.ravel())):
            cols[c].extend(np.asarray(v).tolist())
    return pa.table({c: pa.array(v) for c, v in cols.items()})


def frozen_objectives(lo, hi, x, K: int, cert: SearchCertificate) -> np.ndarray:
    """``J[n, 3]`` of the certificate bounds ``lo, hi[n K, 16]`` at the features ``x[n K, 12]``."""
    n = len(x) // K
    f = point_factors(x)
    shape = (n, K, _N_TARGETS)
    return objectives(lo.reshape(shape), hi.reshape(shape), f["qS"].reshape(n, K), f["qSB"].reshape(n, K),
                      cert.mission.speed_weights, cert.scales.directional())


def designs_table(order, roles: dict, G, J, J_front, ids_front) -> pa.Table:
    """The designs: rank, id, roles, geometry ``G[n, 6]``, span, objectives ``J[n, 3]`` and
    their values normalised over the front (``J_front[f, 3]`` of the ids ``ids_front[f]``)."""
    z_of = {int(i): z for i, z in zip(ids_front, normalise(J_front))}
    return pa.table({
        "rank": np.arange(len(order), dtype=np.int64), CANDIDATE: np.array(order, dtype=np.int64),
        "roles": ["+".join(roles[i]) for i in order],
        **{c: G[:, j] for j, c in enumerate(GEOMETRY_COLUMNS)}, "span": 2.0 * G[:, GEOMETRY_COLUMNS.index("b")],
        **{o: J[:, j] for j, o in enumerate(OBJECTIVES)},
        **{f"{o}_normalised": np.array([z_of[i][j] for i in order]) for j, o in enumerate(OBJECTIVES)},
    })


def operating_points_table(order, point, x, d20, thresholds, K: int) -> pa.Table:
    """The frozen points: id, point index, the 12 features ``x[m, 12]``, d20 and support bin."""
    return pa.table({
        CANDIDATE: np.repeat(np.array(order, dtype=np.int64), K), "point": point.astype(np.int64),
        **{c: x[:, j] for j, c in enumerate(FEATURE_COLUMNS)},
        "d20": d20, "support_bin": support_bin(d20, thresholds).astype(np.int64),
    })


def certificate_record(cert: SearchCertificate, ci: ConformalIntervals) -> dict:
    """``freeze.certificate``: the search's certificate with the calibrated quantiles,
    support thresholds and floors of every frozen method."""
    return {
        "certificate": {"method": cert.method, "level": cert.level},
        **cert.model_dump(mode="json", include={"limits", "scales", "mission"}),
        "methods": [method_key(m, v) for m, v in interval_methods(ci, cert.level, cert.method)],
        "quantiles": {**{f"global_joint_{level_key(v)}": ci.quantile("global_joint", v) for v in ci.levels},
                      **{f"support_mondrian_{level_key(v)}": ci.quantile("support_mondrian", v).tolist()
                         for v in ci.levels}},
        "support_thresholds": ci.support_thresholds_.tolist(), "support_percentiles": list(ci.support_percentiles),
        "floors": ci.floors_.tolist(), "targets": list(TARGET_COLUMNS),
        **_shift_record(cert, ci),
    }


def _shift_record(cert: SearchCertificate, ci: ConformalIntervals) -> dict:
    """A shift-aware certificate's own calibration; ``{}`` for the paper's methods."""
    if cert.method == "support_normalised":
        rec = ci.shift_record()["support_normalised"]
        return {"support_normalised": {"d_ref": rec["d_ref"], "slope": rec["slope"], "quantiles": rec["quantiles"]}}
    if cert.method == "weighted_joint":
        return {"density_ratio": cert.density_ratio}
    if cert.target_quantiles is not None:
        return {"target_quantiles": list(cert.target_quantiles)}
    return {}


def freeze_metrics(order, roles: dict, J_front, n_points: int) -> dict:
    """Ids, roles and counts of the frozen designs (for people and the report), and the ties
    of each objective on the front ``J_front[f, 3]`` (``pareto.ties``): a role whose
    objective is constant on the front has no design (``<role>_id`` is None)."""
    return {
        "ids": [int(i) for i in order],
        "roles": {str(i): roles[i] for i in order},
        "n_front": len(J_front), "n_designs": len(order), "n_points": n_points,
        **{f"{r}_id": next((int(i) for i in order if r in roles[i]), None) for r in (*MINIMUM_ROLES, KNEE)},
        "ties": dict(zip(OBJECTIVES, ties(J_front))),
        "distinct_named_designs": len({int(i) for i in order if set(roles[i]) & {*MINIMUM_ROLES, KNEE}}),
    }


#: Relative tolerance between the frozen objectives and the search's.
OBJECTIVE_RTOL = 1e-9


def audit_draw(front_ids, frozen_ids, n: int, seed: int) -> list[int]:
    """The front audit's designs: up to ``n`` of the front's ids ``front_ids`` that are not
    among ``frozen_ids`` (every design frozen otherwise), drawn uniformly without
    replacement by ``numpy.random.default_rng(seed)`` from the eligible ids in ascending
    order; returned ascending. All of them where fewer than ``n`` are eligible."""
    eligible = np.setdiff1d(np.asarray(front_ids, dtype=np.int64), np.asarray(frozen_ids, dtype=np.int64))
    if n <= 0 or len(eligible) == 0:
        return []
    if len(eligible) <= n:
        return [int(i) for i in eligible]
    pick = np.random.default_rng(seed).choice(len(eligible), size=n, replace=False)
    return [int(i) for i in np.sort(eligible[pick])]


@dataclass(frozen=True)
class FrozenSet:
    """One front's frozen designs (the tables of ``freeze``) and how many it could choose from."""

    designs: pa.Table
    operating_points: pa.Table
    bounds: pa.Table
    metrics: dict
    n_front: int


def _chosen(cand: dict, k: int, chosen, what: str) -> tuple[list, dict, np.ndarray, np.ndarray, np.ndarray]:
    """``(order, roles, rows, J_all, is_front)``: the designs to freeze (the representatives,
    or ``chosen``'s ``[(id, roles)]``) and their rows of ``cand``."""
    is_front = cand["nondominated"].astype(bool)
    if not is_front.any():
        raise ValueError("the search found no geometry that passes every hard screen, so there is nothing to "
                         "freeze (see search's metrics: counts)")
    ids_all = cand[CANDIDATE]
    if len(np.unique(ids_all)) != len(ids_all):
        raise ValueError(f"{what} holds a candidate id twice")
    J_all = np.column_stack([cand[o] for o in OBJECTIVES])
    if chosen is None:
        chosen = representatives(J_all[is_front], ids_all[is_front], k)
    order, roles = [i for i, _ in chosen], dict(chosen)
    row_of = {int(i): r for r, i in enumerate(ids_all)}
    return order, roles, np.array([row_of[i] for i in order]), J_all, is_front


def freeze_front(cand: dict, front: dict, ci: ConformalIntervals, cert: SearchCertificate, k: int,
                 chosen=None, what: str = "search.candidates", weights=None) -> FrozenSet:
    """Freeze ``k`` representatives of one front (or ``chosen``'s ``[(id, roles)]``).

    ``cand``: the candidates' columns (id, ``nondominated``, objectives, geometry);
    ``front``: the front's point columns (id, point, d20, alpha, V, ``mu_*``, ``sigma_*``);
    ``weights(x)``: the frozen points' target weights (a ``weighted_joint`` certificate).
    The conservative objectives are recomputed from the frozen bounds and must equal the
    search's (``OBJECTIVE_RTOL``). Raises ``ValueError`` naming ``what`` for inputs that do
    not belong together.
    """
    order, roles, rows, J_all, is_front = _chosen(cand, k, chosen, what)
    K = cert.n_speeds
    pts = design_point_rows(front[CANDIDATE], front["point"], order, K)
    mu, sigma = (np.column_stack([front[f"{p}_{t}"][pts] for t in TARGET_COLUMNS]) for p in ("mu", "sigma"))
    d20 = front["d20"][pts]
    G = np.column_stack([cand[c][rows] for c in GEOMETRY_COLUMNS])
    x = features(np.repeat(G, K, axis=0), front["alpha"][pts], front["V"][pts])
    frozen = frozen_bounds(ci, mu, sigma, d20, cert.level, cert.method, None if weights is None else weights(x))
    J = frozen_objectives(*frozen[(cert.method, cert.level)], x, K, cert)
    if not np.allclose(J, J_all[rows], rtol=OBJECTIVE_RTOL, atol=0.0):
        raise ValueError(f"the objectives recomputed from {what.replace('candidates', 'front')} differ from "
                         f"{what}; the search's artifacts do not belong together")
    ids_front = cand[CANDIDATE][is_front]
    return FrozenSet(designs_table(order, roles, G, J, J_all[is_front], ids_front),
                     operating_points_table(order, front["point"][pts], x, d20, ci.support_thresholds_, K),
                     bounds_table(front[CANDIDATE][pts], front["point"][pts], mu, sigma, frozen),
                     freeze_metrics(order, roles, J_all[is_front], len(mu)), int(is_front.sum()))
