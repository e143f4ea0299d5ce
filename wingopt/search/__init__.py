"""Support-aware robust three-speed search (SPEC §8; paper §3.10, App. E) and its verification.

* :mod:`~wingopt.search.mission` -- the mission (weight, speeds, weights; built from
  ``SearchSettings``), the Sobol geometries and the 12 surrogate features of a point;
* :mod:`~wingopt.search.trim` -- vectorised trim bisection on the ensemble-mean lift;
* :mod:`~wingopt.search.robust` -- decoded conformal bounds, the five hard screens and
  the three conservative objectives;
* :mod:`~wingopt.search.screening` -- the surrogate at the operating points, the
  screens/objectives/front of one certificate, the sensitivity scenarios, the tables;
* :mod:`~wingopt.search.certificate` -- the schema of ``search.certificate``;
* :mod:`~wingopt.search.pareto` -- nondominated sorting and the choice of the frozen
  representatives (objective minima, knee, farthest-point sampling);
* :mod:`~wingopt.search.frozen` -- the frozen points, bounds, objectives and certificate;
* :mod:`~wingopt.search.verification` -- accuracy, coverage, constraints, objective
  bounds and realised nondominance of the solver at the frozen points.
"""
