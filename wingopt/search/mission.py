"""The mission of the robust search and the surrogate features of its operating points.

Paper App. E: a geometry ``g = (c_r, sweep, b, twist, taper, dihedral)`` is flown at
three speeds ``V_k`` with mission weights ``w_k`` and must carry ``W`` at each. The
geometries are a scrambled Sobol sample of the frozen design box of paper Table 1.

The mission's values are ``SearchSettings``' (``wingopt.search.settings``), where
every default is defined once: build it with ``Mission.from_settings``. ``scipy.stats``
is imported by ``sobol_geometries`` alone, so validating the settings (at CLI start-up)
does not pay for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wingopt.conventions import BOUNDS, FEATURE_COLUMNS, GEOMETRY_COLUMNS, INPUT_COLUMNS, derived_features

#: Stream added to the study seed so the search's Sobol draw is independent of generate's.
SOBOL_STREAM = 6


@dataclass(frozen=True)
class Mission:
    """``W`` [N], speeds ``V_k`` [m/s], their weights ``w_k`` [-], and the trim search
    range ``alpha_range`` [deg]; validated on construction. No defaults: the values come
    from ``SearchSettings`` (``from_settings``)."""

    weight: float
    speeds: tuple[float, ...]
    speed_weights: tuple[float, ...]
    alpha_range: tuple[float, float]

    @classmethod
    def from_settings(cls, search) -> "Mission":
        """The mission of a ``SearchSettings`` (or any object with its four fields)."""
        return cls(float(search.weight), tuple(search.speeds), tuple(search.speed_weights), tuple(search.alpha_range))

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
    """``2**log2_n`` scrambled-Sobol geometries ``G[n, 6]`` in ``GEOMETRY_COLUMNS`` order
    (lengths [m], angles [deg]), seeded by ``(seed, SOBOL_STREAM)``."""
    from wingopt.sampling import design_box_sample  # imports scipy.stats when called: 1 s of CLI start-up

    return design_box_sample(2**log2_n, GEOMETRY_COLUMNS, [seed, SOBOL_STREAM])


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
