"""Sequential acquisition: the solver goes where the designs go (beyond the paper;
``docs/search.md``, "Sequential acquisition"; the paper's § Limitations names it as
future work).

After the one-shot search, ``R`` rounds each choose ``B`` new geometries of the search's
Sobol sample by a declared rule (``choose``), run the solver at their trimmed operating
points, add the rows to the training rows (a declared, seeded share of the geometries
to the calibration rows instead), train the ensemble's networks again (warm start),
recompute the support score and the conformal intervals, and search again. With the
``equal`` budget the study first drops ``R B K`` training rows at random (seeded) and
trains its networks again from scratch without them, so that it spends as many solver
cases as the one-shot study. The sealed partitions (ID test, OOD, hidden) are never
read, and the verification runs come after ``freeze``.

Because the model chose its own data, the box-calibrated certificate is no longer valid
at the designs it chooses; the certificate of an acquisition study is the one calibrated
on the final front (``search.target_calibration``, ``wingopt.calibration.target``),
drawn once every round is done.

This module holds the rule and the round's bookkeeping on arrays; the search stage
runs the solver and the training (``wingopt.stages.search``).
"""

from __future__ import annotations

import numpy as np

from wingopt.calibration.conformal import OPT_INDEX

#: What a round's acquired geometries are chosen for, in order (``choose``).
REASONS: tuple[str, ...] = ("widest_front", "beyond_support", "near_front", "trimmed")


def interval_width(lo, hi, s_y) -> np.ndarray:
    """Per geometry ``[n]``: the mean over its speeds and the 14 optimisation outputs of
    the certified interval width ``hi - lo`` in training sd (``s_y[16]``)."""
    w = (np.asarray(hi) - np.asarray(lo))[..., OPT_INDEX] / np.asarray(s_y)[OPT_INDEX]
    return w.mean(axis=(1, 2))


def choose(front: np.ndarray, width: np.ndarray, beyond: np.ndarray, near: np.ndarray, trimmed: np.ndarray, n: int,
           rng: np.random.Generator, taken=()) -> tuple[np.ndarray, np.ndarray]:
    """The rule of one round: ``(ids, reason)`` of ``n`` geometries (fewer only when the
    sample runs out), ascending; ``reason[k]`` indexes ``REASONS``. Masks are ``[n_geometries]``.

    * ``widest_front``: half of them (rounded up), the front designs (``front``) whose
      certified intervals are widest (``width``; ties by the smaller id);
    * ``beyond_support``: the rest, drawn uniformly without replacement from ``beyond``,
      the designs outside the front that are nondominated once the support limit is lifted
      (every other screen passed): where the front would go if the data reached there;
    * where those run short: ``near_front``, drawn uniformly from ``near`` (the designs
      that pass every screen but the support limit), then ``trimmed``, uniformly from the
      geometries trimmed at every speed, so that a round spends its whole budget.

    ``taken`` ids (acquired before) are never chosen again."""
    free = np.ones(len(front), bool)
    free[np.asarray(list(taken), dtype=np.int64)] = False
    pool_a = np.flatnonzero(front & free)
    pool_a = pool_a[np.lexsort((pool_a, -width[pool_a]))]
    pool_b = np.flatnonzero(beyond & ~front & free)
    n_a = min(len(pool_a), max(n - len(pool_b), (n + 1) // 2))
    parts, reasons = [pool_a[:n_a]], [np.zeros(n_a, np.int64)]
    used = np.zeros(len(front), bool)
    used[pool_a[:n_a]] = True
    for k, pool in ((1, beyond & ~front), (2, near), (3, trimmed)):
        left = n - sum(len(p) for p in parts)
        cand = np.flatnonzero(pool & free & ~used)
        if left <= 0 or len(cand) == 0:
            continue
        pick = np.sort(rng.choice(cand, size=min(left, len(cand)), replace=False))
        used[pick] = True
        parts.append(pick)
        reasons.append(np.full(len(pick), k, np.int64))
    ids, reason = np.concatenate(parts).astype(np.int64), np.concatenate(reasons)
    order = np.argsort(ids, kind="stable")
    return ids[order], reason[order]


def drop_rows(n_rows: int, n_drop: int, rng: np.random.Generator) -> np.ndarray:
    """The kept-row mask ``[n_rows]`` of the equal budget: ``n_drop`` rows dropped uniformly
    without replacement. ``ValueError`` where that would leave too few rows to train on."""
    if n_drop >= n_rows // 2:
        raise ValueError(f"the acquisition budget ({n_drop} cases) is more than half the {n_rows} training rows; "
                         "the equal-budget study would drop too many")
    keep = np.ones(n_rows, bool)
    keep[rng.choice(n_rows, size=n_drop, replace=False)] = False
    return keep


def on_support_limit(d20, front: np.ndarray, limit: float | None, K: int, rtol: float = 0.01) -> float:
    """Share of the front's designs with a point within ``rtol`` of the support limit
    (``d20 >= (1 - rtol) limit``); 0 without a limit."""
    if limit is None or not front.any():
        return 0.0
    d = np.asarray(d20).reshape(-1, K)[front]
    return float((d >= (1.0 - rtol) * limit).any(axis=1).mean())
