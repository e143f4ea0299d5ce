"""Trim by vectorised bisection on the ensemble-mean lift (paper Eq. E1).

For every operating point at once, the mean lift is evaluated at both ends of the
angle range; a point is trim-reachable when ``W`` lies between the two values. Each of
the ``steps`` iterations then evaluates the surrogate once, on all points together, and
keeps the half of every bracket across which ``L - W`` changes sign. The trim angle is
the midpoint of the final bracket, so it lies within ``(hi - lo) / 2**(steps + 1)`` of a
root of the mean lift. Bisection is only the root-finding device: feasibility is judged
afterwards on the conformal bounds (``robust``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def bisect_trim(lift: Callable[[np.ndarray, np.ndarray], np.ndarray], n: int, lo: float, hi: float, target,
                steps: int = 15) -> tuple[np.ndarray, np.ndarray]:
    """Angles ``alpha[n]`` with ``lift(alpha) ~ target``, and the reachable mask ``[n]``.

    ``lift(alpha, rows)`` returns the lift of the points ``rows`` (an index array) at the
    angles ``alpha[len(rows)]``: one batched surrogate call. After the two end points, only
    the reachable points are evaluated. ``target`` is a scalar or one value per point.
    Unreachable points get ``NaN``. Raises ``ValueError`` if ``lift`` returns non-finite
    values or the wrong shape.
    """
    if steps < 1 or not lo < hi:
        raise ValueError(f"bisection needs steps >= 1 and lo < hi, got steps={steps}, [{lo}, {hi}]")
    target = np.broadcast_to(np.asarray(target, dtype=float), (n,))

    def f(a: np.ndarray, rows: np.ndarray) -> np.ndarray:
        v = np.asarray(lift(a, rows), dtype=float) - target[rows]
        if v.shape != (len(rows),) or not np.isfinite(v).all():
            raise ValueError(f"the lift function returned {v.shape} values (expected {len(rows)}), or non-finite ones")
        return v

    every = np.arange(n)
    f_lo, f_hi = f(np.full(n, float(lo)), every), f(np.full(n, float(hi)), every)
    reachable = (np.sign(f_lo) * np.sign(f_hi)) <= 0
    rows = np.flatnonzero(reachable)
    s_lo = np.sign(f_lo[rows])
    a_lo, a_hi = np.full(len(rows), float(lo)), np.full(len(rows), float(hi))
    for _ in range(steps):
        mid = 0.5 * (a_lo + a_hi)
        same = np.sign(f(mid, rows)) == s_lo  # the root is in the upper half
        a_lo = np.where(same, mid, a_lo)
        a_hi = np.where(same, a_hi, mid)
    alpha = np.full(n, np.nan)
    alpha[rows] = 0.5 * (a_lo + a_hi)
    return alpha, reachable
