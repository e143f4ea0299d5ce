"""Two studies' verified designs compared (beyond the paper): an acquisition study against
the one-shot study it is measured against (``bench/acquisition_compare.py``,
``docs/search.md``, "Sequential acquisition").

Each side is a :class:`Verified`: the frozen designs' frozen upper bounds ``J_bound[n, 3]``
and realised objectives ``J_real[n, 3]`` (the solver's, from ``verify``) and whether each
is hard-feasible at every speed. The acquisition side also hands the *claimants*: every
design it froze and verified (its representatives and the front audit), all frozen
before any solver run of verify.

* realised hypervolume of each side's hard-feasible frozen designs, normalised by the
  one-shot study's front (``lo``, ``span``; reference 1.1, ``optimise.hypervolume``), and
  the gain ``acquisition / one_shot - 1``;
* the challenger rule (``pareto.challengers``): for each one-shot design, the claimant
  whose frozen bounds dominate its frozen bounds by the widest normalised margin; the
  claim holds when that claimant is hard-feasible and its realised objectives dominate
  the one-shot design's realised ones;
* the slack ratio per objective: the median of ``J_bound - J_real`` over the acquisition
  study's frozen designs over the one-shot study's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wingopt.search.optimise import hypervolume
from wingopt.search.pareto import challengers, dominated_by

_NAMES = ("drag", "bending", "directional")


@dataclass(frozen=True)
class Verified:
    """Verified designs: ``ids[n]``, ``J_bound[n, 3]``, ``J_real[n, 3]``, ``feasible[n]``."""

    ids: np.ndarray
    J_bound: np.ndarray
    J_real: np.ndarray
    feasible: np.ndarray

    @classmethod
    def of(cls, *sets: "Verified") -> "Verified":
        return cls(*(np.concatenate([getattr(s, f) for s in sets]) for f in ("ids", "J_bound", "J_real", "feasible")))


def compare_verified(one_shot: Verified, acquisition: Verified, claimants: Verified, lo, span) -> dict:
    """The comparison record (the module's three figures)."""
    hv = {name: hypervolume(v.J_real[v.feasible], lo, span) for name, v in
          (("one_shot", one_shot), ("acquisition", acquisition))}
    ch = challengers(one_shot.J_bound, claimants.J_bound, claimants.ids)
    row = {int(i): r for r, i in enumerate(claimants.ids)}
    real = np.array([c >= 0 and bool(claimants.feasible[row[c]])
                     and bool(dominated_by(one_shot.J_real[n:n + 1], claimants.J_real[row[c]:row[c] + 1])[0])
                     for n, c in enumerate(ch)])
    gap = lambda v: np.median(v.J_bound - v.J_real, axis=0)  # noqa: E731
    g1, ga = gap(one_shot), gap(acquisition)
    return {
        "realised_hypervolume": hv,
        "realised_hypervolume_gain": hv["acquisition"] / hv["one_shot"] - 1.0 if hv["one_shot"] > 0 else None,
        "challengers_realised_dominated": {"count": int(real.sum()), "of": len(ch), "matched": int((ch >= 0).sum()),
                                           "ids": [int(i) for i in one_shot.ids[real]]},
        "slack_ratio": {n: (float(ga[j] / g1[j]) if g1[j] != 0 else None) for j, n in enumerate(_NAMES)},
        "slack_median": {"one_shot": dict(zip(_NAMES, map(float, g1))), "acquisition": dict(zip(_NAMES, map(float, ga)))},
        "hard_feasible": {"one_shot": int(one_shot.feasible.sum()), "acquisition": int(acquisition.feasible.sum())},
        "rule": "challenger: the acquisition study's verified design (representative or audited) whose frozen "
                "bounds dominate the one-shot design's by the widest normalised margin; it holds when the "
                "challenger is hard-feasible and dominates in the realised objectives",
    }
