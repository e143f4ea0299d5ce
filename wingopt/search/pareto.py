"""Nondominated sorting and the frozen representatives (paper App. E, Eq. E11–E13).

A candidate is dominated when another is no worse in every objective and better in at
least one; equal objective vectors do not dominate each other, so the mask does not
depend on row order. The sort is moocore's ``is_nondominated`` (Kung et al.'s
dimension sweep, ``O(n log n)`` for three objectives), which is faster and better
tested than a hand-written pairwise loop.

Representatives, all minimising: the minimum of each objective, the balanced knee
(closest to the ideal in objectives normalised over the front), then farthest-point
sampling in that normalised space. Ties are broken the same way every time, so that the
choice does not depend on row order either: the objective minima by the distance of
the other normalised objectives to their ideal, then by candidate id; the knee and each
farthest point by candidate id. An objective that is constant on the front has no
minimum design: its role is not given (``ties`` reports it), rather than naming the
tie-break's choice as its minimum.
"""

from __future__ import annotations

import moocore
import numpy as np

#: Roles of the representatives chosen before farthest-point sampling, in order.
MINIMUM_ROLES: tuple[str, ...] = ("min_drag", "min_bending", "min_directional")
KNEE = "knee"
DIVERSE = "diverse"


def _objective_matrix(J) -> np.ndarray:
    J = np.asarray(J, dtype=float)
    if J.ndim != 2 or J.shape[1] < 1:
        raise ValueError(f"objectives must be a matrix [n, m], got shape {J.shape}")
    if not np.isfinite(J).all():
        raise ValueError("objectives hold NaN or infinite values")
    return J


def nondominated(J) -> np.ndarray:
    """Mask ``[n]`` of the rows of ``J[n, m]`` (minimised) that no other row dominates."""
    J = _objective_matrix(J)
    if len(J) == 0:
        return np.zeros(0, bool)
    return np.asarray(moocore.is_nondominated(J, maximise=False, keep_weakly=True), dtype=bool)


def normalise(J) -> np.ndarray:
    """Paper Eq. E11: each objective scaled to [0, 1] over the rows; a constant one is 0."""
    J = _objective_matrix(J)
    lo, span = J.min(axis=0), np.ptp(J, axis=0)
    return np.where(span > 0, (J - lo) / np.where(span > 0, span, 1.0), 0.0)


def ties(J) -> list[dict]:
    """Per objective of a front ``J[n, m]``: how many designs share its minimum
    (``at_minimum``), ``tie`` (more than one) and ``constant`` (all of them, so
    ``representatives`` gives that objective's role to no design)."""
    J = _objective_matrix(J)
    out = []
    for m in range(J.shape[1]):
        n_min = int((J[:, m] == J[:, m].min()).sum()) if len(J) else 0
        out.append({"at_minimum": n_min, "tie": n_min > 1, "constant": bool(len(J) > 1 and np.ptp(J[:, m]) == 0)})
    return out


def representatives(J, ids, k: int = 20, roles=MINIMUM_ROLES) -> list[tuple[int, list[str]]]:
    """Up to ``k`` representatives of a front ``J[n, m]`` with integer ``ids[n]``.

    Returns ``(id, roles)`` in order of choice: the ``m`` objective minima (one role per
    objective, named by ``roles``), the knee, then ``diverse`` farthest points. A design
    that holds several roles is listed once, with all of them; the front's every design
    is returned when it has ``k`` or fewer.
    """
    J = _objective_matrix(J)
    ids = np.asarray(ids)
    if ids.shape != (len(J),) or len(np.unique(ids)) != len(ids):
        raise ValueError("representatives need one distinct id per row")
    if len(roles) != J.shape[1]:
        raise ValueError(f"one role name per objective is needed, got {list(roles)} for {J.shape[1]} objectives")
    if k < 1 or len(J) == 0:
        return []
    order = np.argsort(ids, kind="stable")  # every tie goes to the smallest id
    J, ids = J[order], ids[order]
    Z = normalise(J)
    chosen: list[int] = []
    role_of: dict[int, list[str]] = {}

    def take(i: int, role: str):
        if i not in role_of:
            chosen.append(i)
            role_of[i] = []
        role_of[i].append(role)

    for m, role in enumerate(roles):
        if len(J) > 1 and np.ptp(J[:, m]) == 0:
            continue  # a tie among the whole front: no design is this objective's minimum
        others = np.delete(Z, m, axis=1)
        rest = np.linalg.norm(others, axis=1) if others.shape[1] else np.zeros(len(J))
        take(int(np.lexsort((np.arange(len(J)), rest, J[:, m]))[0]), role)
    take(int(np.argmin(np.linalg.norm(Z, axis=1))), KNEE)  # argmin: the first (smallest id) of equals
    chosen = chosen[:k]
    dist = np.min(np.linalg.norm(Z[:, None, :] - Z[chosen][None, :, :], axis=2), axis=1)
    while len(chosen) < min(k, len(J)):
        dist[chosen] = -np.inf
        i = int(np.argmax(dist))
        take(i, DIVERSE)
        dist = np.minimum(dist, np.linalg.norm(Z - Z[i], axis=1))
    return [(int(ids[i]), role_of[i]) for i in chosen]


def challengers(J_ref, J_front, ids_front) -> np.ndarray:
    """``ids[n]``: for each design ``J_ref[n, m]``, the front design ``J_front[f, m]``
    (ids ``ids_front[f]``) that dominates it by the largest margin, ``-1`` where none does.

    The margin of a dominating row is its smallest improvement over the objectives,
    ``min_j (J_ref_j - J_front_j) / span_j``, with ``span`` the front's range (a constant
    objective: 1): the challenger that is better in every objective by the widest
    normalised gap, the one most likely to stay better once the solver replaces the
    bounds. Dominance is no worse in every objective and better in one (minimised); equal
    margins go to the smallest id. Beyond the paper: the matched designs of the
    realised comparison against the Sobol front.
    """
    J_ref, J_front = _objective_matrix(J_ref), _objective_matrix(J_front)
    ids_front = np.asarray(ids_front, dtype=np.int64)
    if J_ref.shape[1] != J_front.shape[1] or len(ids_front) != len(J_front):
        raise ValueError(f"challengers: objectives of shapes {J_ref.shape} and {J_front.shape} with "
                         f"{len(ids_front)} front ids do not match")
    out = np.full(len(J_ref), -1, dtype=np.int64)
    if len(J_front) == 0:
        return out
    span = np.ptp(J_front, axis=0)
    span = np.where(span > 0, span, 1.0)
    order = np.argsort(ids_front, kind="stable")  # the first maximum is then the smallest id
    Jf, idf = J_front[order], ids_front[order]
    for n, r in enumerate(J_ref):
        dom = (Jf <= r).all(axis=1) & (Jf < r).any(axis=1)
        if dom.any():
            margin = np.where(dom, ((r - Jf) / span).min(axis=1), -np.inf)
            out[n] = idf[int(np.argmax(margin))]
    return out


def dominated_by(J_ref, J_new) -> np.ndarray:
    """Mask ``[n]`` of the rows of ``J_ref[n, 3]`` that some row of ``J_new[m, 3]``
    dominates (no worse in every objective, better in one; minimised). Equal rows do not
    dominate each other, so a design in both sets does not dominate itself."""
    J_ref, J_new = np.asarray(J_ref, float), np.asarray(J_new, float)
    if len(J_ref) == 0 or len(J_new) == 0:
        return np.zeros(len(J_ref), bool)
    le = (J_new[None, :, :] <= J_ref[:, None, :]).all(axis=2)
    lt = (J_new[None, :, :] < J_ref[:, None, :]).any(axis=2)
    return (le & lt).any(axis=1)
