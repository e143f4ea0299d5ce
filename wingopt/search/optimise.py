"""Certified multi-objective optimisation of the robust search (beyond the paper).

``search.optimizer = "nsga2"`` replaces the finite Sobol sample by a population-based
constrained multi-objective optimiser (pymoo's NSGA-II) over the continuous 6-D design
box (``GEOMETRY_COLUMNS`` in ``conventions.BOUNDS``, searched in unit coordinates). A
geometry is evaluated exactly as the Sobol search evaluates one (``DesignEvaluator``:
``Surrogate``, ``bisect_trim``, ``OperatingPoints.evaluate`` and ``OperatingPoints.screen``
of ``wingopt.search.screening``), so the trim, the certified screens and the three
conservative objectives are the same code; a whole population is one batch (one
ensemble call per bisection step, one for the bounds, one support query).

Constraint handling (``violations``): the five hard screens are constraints ``G <= 0``,
each measured as how far it is from passing, relative to its threshold and worst over the
speeds (lift: ``(err - tau) / tau``; signs: the largest upper bound of ``Cm_alpha, Cl_p,
Cm_q`` above zero; support: ``(d20 - limit) / limit``; shear and twist: ``(|C|^U - limit)
/ limit``), plus a sixth that is positive exactly where the certificate's own pass mask
fails (so a strict inequality met with equality, or a NaN, is never feasible) and a
seventh, ``UNTRIMMED`` per speed the mean lift cannot trim, so an untrimmable geometry
ranks below every trimmable one (a NaN bound counts ``1e3``). NSGA-II ranks infeasible
points by the sum of the positive parts. Feasibility is never taken from the optimiser:
the final front is the nondominated set of the archive's geometries whose pass mask
``all`` holds.

Budget: geometries evaluated, seeds included. The same-budget run evaluates a Sobol
sample of ``2**(log2_geometries - SEED_SHARE_LOG2)`` geometries (same study seed), seeds
NSGA-II with its feasible set (topped up with the least-violating infeasible points up to
the population size) and spends the rest of ``2**log2_geometries`` on offspring. The
final run (``search.optimizer_budget`` times the Sobol budget) is seeded with the feasible
set of the stage's full Sobol sample, whose evaluations it counts; its archive (the Sobol
sample first, then the offspring in evaluation order) becomes ``search.candidates``.

Hypervolume (``hypervolume``): objectives normalised by the Sobol front's range (``(J -
min) / (max - min)``, a constant objective divided by 1; an empty Sobol front: the final
front's range), reference point ``REFERENCE = 1.1`` in every objective, moocore's exact
hypervolume; a point beyond the reference adds nothing.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, fields

import numpy as np

from wingopt.conventions import BOUNDS, GEOMETRY_COLUMNS, TARGET_COLUMNS
from wingopt.search.mission import sobol_geometries
from wingopt.search.pareto import dominated_by
from wingopt.search.robust import SIGN_TARGETS, lift_error, magnitude_bound
from wingopt.search.screening import OperatingPoints, Screening, Surrogate
from wingopt.search.trim import bisect_trim

__all__ = ["OPTIMISERS", "REFERENCE", "DesignEvaluator", "hypervolume", "dominated_share", "nsga2",
           "optimised_search", "violations"]

OPTIMISERS: tuple[str, ...] = ("sobol", "nsga2")
#: Reference point of the normalised hypervolume (every objective).
REFERENCE = 1.1
#: The same-budget run's Sobol seed is ``2**-SEED_SHARE_LOG2`` of the budget.
SEED_SHARE_LOG2 = 2
#: Violation per speed at which the mean lift cannot be trimmed, and of a NaN bound.
UNTRIMMED = 1.0e6
_NAN = 1.0e3
#: Violation of a geometry whose pass mask fails although every measured distance is zero.
_STRICT = 1.0e-9
_LO = np.array([BOUNDS[c][0] for c in GEOMETRY_COLUMNS], float)
_HI = np.array([BOUNDS[c][1] for c in GEOMETRY_COLUMNS], float)
_T = {t: j for j, t in enumerate(TARGET_COLUMNS)}


def to_geometry(U: np.ndarray) -> np.ndarray:
    """Unit-box coordinates ``U[n, 6]`` to geometries in ``GEOMETRY_COLUMNS`` order."""
    return _LO + np.clip(U, 0.0, 1.0) * (_HI - _LO)


def to_unit(G: np.ndarray) -> np.ndarray:
    return (np.asarray(G, float) - _LO) / (_HI - _LO)


def violations(ops: OperatingPoints, scr: Screening, limits) -> np.ndarray:
    """Constraint values ``G[n, 7]`` (feasible: every one ``<= 0``) of a screened batch."""
    n, K = ops.n, ops.K
    qS, d20 = ops.qS.reshape(n, K), ops.d20.reshape(n, K)
    lo, hi = scr.lo, scr.hi
    rel = lambda v, lim: np.maximum(v - lim, 0.0) / lim  # noqa: E731
    sup = np.zeros((n, K)) if limits.support is None else rel(d20, limits.support)
    per_point = [rel(lift_error(lo, hi, qS, limits.weight), limits.lift_tolerance),
                 np.maximum(hi[..., [_T[t] for t in SIGN_TARGETS]].max(axis=-1), 0.0), sup,
                 rel(magnitude_bound(lo[..., _T["C_shear"]], hi[..., _T["C_shear"]]), limits.shear),
                 rel(magnitude_bound(lo[..., _T["C_twist"]], hi[..., _T["C_twist"]]), limits.twist)]
    reach = ops.reach.reshape(n, K)
    G = np.column_stack([np.where(reach, np.nan_to_num(v, nan=_NAN), 0.0).max(axis=1) for v in per_point])
    strict = np.where(scr.passed["all"], 0.0, _STRICT)
    return np.column_stack([G, strict, UNTRIMMED * (~reach).sum(axis=1)])


@dataclass
class DesignEvaluator:
    """A batch of geometries through the Sobol search's own evaluation: trim, bounds, screens."""

    bundle: object
    mission: object
    support: object
    ci: object
    method: str
    level: float
    limits: object
    scales: dict
    steps: int
    workers: int = 1
    calls: int = 0
    evaluations: int = 0

    def operating_points(self, G: np.ndarray) -> OperatingPoints:
        sur = Surrogate(self.bundle, G, self.mission.speeds)
        alpha, reach = bisect_trim(sur.mean_lift, len(sur.V), *self.mission.alpha_range, self.mission.weight,
                                   self.steps)
        self.calls += sur.calls + 1
        self.evaluations += len(G)
        return OperatingPoints.evaluate(sur, alpha, reach, self.mission.alpha_range[0], self.support, self.workers)

    def screen(self, ops: OperatingPoints) -> Screening:
        return ops.screen(self.ci, self.method, self.level, self.limits, self.mission, self.scales)

    def problem(self, ops: OperatingPoints) -> tuple[Screening, np.ndarray, np.ndarray]:
        """Screening, finite objectives ``F`` (untrimmed: a large value) and constraints ``G``."""
        scr = self.screen(ops)
        return scr, np.nan_to_num(scr.J, nan=1e30, posinf=1e30), violations(ops, scr, self.limits)


def concatenate(parts: list[OperatingPoints]) -> OperatingPoints:
    """One ``OperatingPoints`` of batches, in order (the points stay geometry-major)."""
    return OperatingPoints(*[np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(OperatingPoints)])


def seed_rows(G: np.ndarray, pop_size: int) -> np.ndarray:
    """The seed population: every feasible row, topped up with the least-violating others."""
    cv = np.maximum(G, 0.0).sum(axis=1)
    feasible = np.flatnonzero(cv <= 0)
    if len(feasible) >= pop_size:
        return feasible
    rest = np.setdiff1d(np.argsort(cv, kind="stable"), feasible, assume_unique=True)
    return np.concatenate([feasible, rest[:pop_size - len(feasible)]])


def nsga2(evaluate, n_var: int, seed_X, seed_F, seed_G, budget: int, pop_size: int, seed: int, progress=None) -> int:
    """Run NSGA-II in the unit box ``[0, 1]^n_var`` until ``budget`` new points are evaluated.

    ``evaluate(X[m, n_var]) -> (F[m, n_obj], G[m, n_con])`` is called once per generation
    on the whole offspring population (pymoo's vectorised ``Problem._evaluate``); the
    caller keeps what it needs of each batch. The seeds (``seed_X`` with their known
    ``seed_F``, ``seed_G``) are the initial population and are not evaluated again.
    Deterministic for ``seed``. Returns the number of points evaluated.
    """
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.evaluator import Evaluator
    from pymoo.core.problem import Problem
    from pymoo.core.termination import NoTermination
    from pymoo.problems.static import StaticProblem

    seed_F, seed_G = np.asarray(seed_F, float), np.asarray(seed_G, float)

    class _Batch(Problem):
        def _evaluate(self, X, out, *args, **kwargs):
            out["F"], out["G"] = evaluate(X)

    problem = _Batch(n_var=n_var, n_obj=seed_F.shape[1], n_ieq_constr=seed_G.shape[1], xl=0.0, xu=1.0)
    algo = NSGA2(pop_size=pop_size, sampling=np.asarray(seed_X, float), eliminate_duplicates=True)
    algo.setup(problem, termination=NoTermination(), seed=int(seed))
    pop = algo.ask()
    Evaluator().eval(StaticProblem(problem, F=seed_F, G=seed_G), pop)
    algo.tell(infills=pop)
    used = 0
    while used < budget:
        pop = algo.ask()
        if len(pop) == 0:
            break
        pop = pop[:budget - used]
        Evaluator().eval(problem, pop)
        algo.tell(infills=pop)
        used += len(pop)
        if progress is not None:
            progress(used, budget)
    return used


@dataclass(frozen=True)
class Run:
    """One optimised search: its archive, screening, front objectives and time."""

    ops: OperatingPoints
    screening: Screening
    seconds: float
    evaluations: int

    @property
    def front_J(self) -> np.ndarray:
        return self.screening.J[self.screening.front]


def optimise(ev: DesignEvaluator, ops0: OperatingPoints, budget: int, pop_size: int, seed: int,
             progress=None) -> tuple[OperatingPoints, int]:
    """NSGA-II seeded with the evaluated batch ``ops0``; the archive ``ops0`` + offspring."""
    scr0, F0, G0 = ev.problem(ops0)
    rows = seed_rows(G0, pop_size)
    parts = [ops0]

    def evaluate(U):
        ops = ev.operating_points(to_geometry(U))
        parts.append(ops)
        _, F, G = ev.problem(ops)
        return F, G

    used = nsga2(evaluate, len(GEOMETRY_COLUMNS), to_unit(ops0.G[rows]), F0[rows], G0[rows], budget, pop_size,
                 seed, progress)
    return concatenate(parts), used


def hypervolume(J: np.ndarray, lo: np.ndarray, span: np.ndarray, reference: float = REFERENCE) -> float:
    """Hypervolume of ``J[n, m]`` normalised as ``(J - lo) / span``, reference ``reference``."""
    import moocore

    J = np.asarray(J, float)
    if len(J) == 0:
        return 0.0
    Z = (J - lo) / span
    return float(moocore.hypervolume(Z, ref=np.full(J.shape[1], reference)))


def dominated_share(J_ref: np.ndarray, J_new: np.ndarray) -> float:
    """Share of the rows of ``J_ref`` that some row of ``J_new`` dominates (minimising)."""
    return float(dominated_by(J_ref, J_new).mean()) if len(J_ref) else 0.0


@contextmanager
def single_thread():
    """torch on one thread inside the block, for the bench's like-for-like timing only.

    Not used by the search itself: with this torch build (MKL), changing the thread count
    back and forth in a process corrupts later multi-threaded ``torch.linalg.solve`` calls
    of the torch solver backend (measured: the whole-aircraft state coefficients of
    ``tests/test_solver_backends.py`` off by O(1), MKL reporting a bad DLASWP argument).
    """
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def optimised_search(ev: DesignEvaluator, sobol_ops: OperatingPoints, sobol_scr: Screening, search, seed: int,
                     sobol_seconds: float, progress=None) -> tuple[Run, dict, dict]:
    """The same-budget and the final optimised runs next to the stage's Sobol search.

    Returns the final run (its archive becomes the stage's tables), the ``comparison``
    metrics and their wall times (``timing``).
    """
    n = sobol_ops.n
    t0 = time.perf_counter()
    small = ev.operating_points(sobol_geometries(search.log2_geometries - SEED_SHARE_LOG2, seed))
    small_all, used = optimise(ev, small, n - small.n, search.optimizer_population, seed, progress)
    same = Run(small_all, ev.screen(small_all), time.perf_counter() - t0, small.n + used)
    t1 = time.perf_counter()
    big_all, used = optimise(ev, sobol_ops, (search.optimizer_budget - 1) * n, search.optimizer_population,
                             seed + 1, progress)
    final = Run(big_all, ev.screen(big_all), sobol_seconds + time.perf_counter() - t1, n + used)
    J_s = sobol_scr.J[sobol_scr.front]
    J_n = J_s if len(J_s) else final.front_J  # an empty Sobol front: the final front's range
    lo, span = (J_n.min(axis=0), np.ptp(J_n, axis=0)) if len(J_n) else (np.zeros(3), np.ones(3))
    span = np.where(span > 0, span, 1.0)
    hv = lambda J: hypervolume(J, lo, span)  # noqa: E731
    d20_front = final.ops.d20.reshape(final.ops.n, final.ops.K)[final.screening.front]
    comparison = {
        "optimizer": search.optimizer, "population": search.optimizer_population,
        "budget_multiple": search.optimizer_budget, "seed_geometries_same_budget": small.n,
        "reference_point": REFERENCE, "normalisation": {"min": lo.tolist(), "span": span.tolist()},
        "hypervolume": {"sobol": hv(J_s), "optimised": hv(same.front_J), "optimised_4x": hv(final.front_J)},
        "dominated_share": dominated_share(J_s, final.front_J),
        "dominated_share_same_budget": dominated_share(J_s, same.front_J),
        "evaluations": {"sobol": n, "optimised": same.evaluations, "optimised_4x": final.evaluations},
        "nondominated": {"sobol": int(len(J_s)), "optimised": int(len(same.front_J)),
                         "optimised_4x": int(len(final.front_J))},
        "feasible": {"sobol": int(sobol_scr.passed["all"].sum()), "optimised": int(same.screening.passed["all"].sum()),
                     "optimised_4x": int(final.screening.passed["all"].sum())},
        "front_d20_max": float(d20_front.max()) if d20_front.size else None,
        "support_limit": ev.limits.support,
    }
    hv_s = comparison["hypervolume"]["sobol"]
    comparison["hypervolume_gain"] = {k: (comparison["hypervolume"][k] / hv_s - 1.0) if hv_s > 0 else None
                                      for k in ("optimised", "optimised_4x")}
    timing = {"sobol_seconds": round(sobol_seconds, 3), "optimised_seconds": round(same.seconds, 3),
              "optimised_4x_seconds": round(final.seconds, 3),
              "ratio_same_budget": round(same.seconds / sobol_seconds, 3) if sobol_seconds > 0 else None}
    return final, comparison, timing
