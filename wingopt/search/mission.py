"""The mission of the robust search and the surrogate features of its operating points.

Paper App. E: a geometry ``g = (c_r, sweep, b, twist, taper, dihedral)`` is flown at
three speeds ``V_k`` with mission weights ``w_k`` and must carry ``W`` at each. The
geometries are a scrambled Sobol sample of the frozen design box of paper Table 1.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.stats import qmc

from wingopt.conventions import BOUNDS, FEATURE_COLUMNS, GEOMETRY_COLUMNS, INPUT_COLUMNS, WEIGHT, derived_features

#: Stream added to the study seed so the search's Sobol draw is independent of generate's.
SOBOL_STREAM = 6


@dataclass(frozen=True)
class Mission:
    """``W`` [N], speeds ``V_k`` [m/s], their weights ``w_k``, and the trim search range."""

    weight: float = WEIGHT
    speeds: tuple[float, ...] = (38.0, 45.0, 52.0)
    speed_weights: tuple[float, ...] = (0.25, 0.50, 0.25)
    alpha_range: tuple[float, float] = (-2.5, 7.5)

    def __post_init__(self):
        if len(self.speeds) != len(self.speed_weights) or not self.speeds:
            raise ValueError(f"one weight per speed is needed, got speeds {list(self.speeds)} and weights "
                             f"{list(self.speed_weights)}")
        if abs(sum(self.speed_weights) - 1.0) > 1e-9 or min(self.speed_weights) < 0:
            raise ValueError(f"speed weights must be non-negative and sum to 1, got {list(self.speed_weights)}")
        lo, hi = BOUNDS["V"]
        if any(not lo <= v <= hi for v in self.speeds):
            raise ValueError(f"speeds {list(self.speeds)} leave the trained range of V [{lo}, {hi}] m/s")
        a_lo, a_hi = self.alpha_range
        if not BOUNDS["alpha"][0] <= a_lo < a_hi <= BOUNDS["alpha"][1]:
            raise ValueError(f"alpha range {list(self.alpha_range)} must be increasing and within the trained "
                             f"range {list(BOUNDS['alpha'])} deg")
        if not self.weight > 0:
            raise ValueError(f"the weight must be positive, got {self.weight}")


def sobol_geometries(log2_n: int, seed: int) -> np.ndarray:
    """``2**log2_n`` scrambled-Sobol geometries ``[n, 6]`` in ``GEOMETRY_COLUMNS`` order."""
    engine = qmc.Sobol(d=len(GEOMETRY_COLUMNS), scramble=True, seed=np.random.default_rng([seed, SOBOL_STREAM]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        u = engine.random_base2(log2_n)
    lo = np.array([BOUNDS[c][0] for c in GEOMETRY_COLUMNS])
    hi = np.array([BOUNDS[c][1] for c in GEOMETRY_COLUMNS])
    return lo + u * (hi - lo)


def solver_inputs(geometry: np.ndarray, alpha: np.ndarray, V: np.ndarray) -> np.ndarray:
    """The eight solver inputs ``[n, 8]`` (``INPUT_COLUMNS`` order) of operating points."""
    g = {c: geometry[:, j] for j, c in enumerate(GEOMETRY_COLUMNS)}
    g["alpha"], g["V"] = np.asarray(alpha, float), np.asarray(V, float)
    return np.column_stack([np.broadcast_to(g[c], len(geometry)) for c in INPUT_COLUMNS])


def features(geometry: np.ndarray, alpha: np.ndarray, V: np.ndarray) -> np.ndarray:
    """The 12 surrogate features ``[n, 12]`` (``FEATURE_COLUMNS``): the eight inputs and
    ``S, AR, mac, q`` computed as ``ingest`` computes them."""
    x = solver_inputs(geometry, alpha, V)
    col = {c: x[:, j] for j, c in enumerate(INPUT_COLUMNS)}
    col.update(derived_features(col["c_r"], col["b"], col["taper"], col["V"]))
    return np.column_stack([col[c] for c in FEATURE_COLUMNS])
