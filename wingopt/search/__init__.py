"""Support-aware robust three-speed search (SPEC §8; paper §3.9, App. E).

* :mod:`~wingopt.search.mission` -- the mission (weight, speeds, weights), the Sobol
  geometries and the 12 surrogate features of an operating point;
* :mod:`~wingopt.search.trim` -- vectorised trim bisection on the ensemble-mean lift;
* :mod:`~wingopt.search.robust` -- decoded conformal bounds, the five hard screens and
  the three conservative objectives;
* :mod:`~wingopt.search.pareto` -- nondominated sorting and the choice of the frozen
  representatives (objective minima, knee, farthest-point sampling).
"""
