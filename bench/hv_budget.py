"""Certified hypervolume against the budget, beyond the stage's 4x (issue 22).

The study's own surrogate and certificate (``--workspace``: an optimiser study, whose
``search.metrics.comparison`` gives the normalisation and the Sobol hypervolume), the
stage's evaluator (``DesignEvaluator``: the same trim, bounds, screens and conservative
objectives), seeded as the stage's final run is: the feasible set of the stage's Sobol
sample, then offspring until ``--multiples`` times the Sobol budget. At each multiple it
prints the hypervolume of the archive's feasible nondominated set, normalised and
referenced as in the stage, and the gain over the Sobol front. ``--algorithm`` picks
pymoo's NSGA-II (the stage's) or SMS-EMOA (survival by least hypervolume contribution),
with ``--population`` members and as many offspring per generation. Deterministic for
the study seed; it reads no label.

    python bench/hv_budget.py --workspace O --preset paper-opt [--algorithm nsga2|smsemoa]
        [--population 256] [--multiples 4 8 16] [--same-budget] [--seed-share-log2 2]

``--same-budget`` runs the stage's same-budget comparison instead: a Sobol sample of
``2**(log2_geometries - seed_share_log2)`` geometries (the study seed) seeds the optimiser,
and offspring fill the Sobol search's budget (``--seed-share-log2 2`` is the stage's).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

sys.path.insert(0, str(Path(__file__).parent))
import search_bench

from wingopt.pipeline.presets import load_preset
from wingopt.search import optimise as op
from wingopt.search.mission import sobol_geometries
from wingopt.search.pareto import nondominated


def algorithm(name: str, pop: int, X0: np.ndarray):
    if name == "nsga2":
        from pymoo.algorithms.moo.nsga2 import NSGA2
        return NSGA2(pop_size=pop, sampling=X0, eliminate_duplicates=True)
    from pymoo.algorithms.moo.sms import SMSEMOA
    return SMSEMOA(pop_size=pop, sampling=X0, n_offsprings=pop)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workspace", type=Path, required=True)
    ap.add_argument("--preset", default="paper-opt")
    ap.add_argument("--algorithm", choices=("nsga2", "smsemoa"), default="nsga2")
    ap.add_argument("--population", type=int, default=None, help="default: the preset's search.optimizer_population")
    ap.add_argument("--multiples", type=int, nargs="+", default=[4, 8, 16])
    ap.add_argument("--same-budget", action="store_true", help="the stage's same-budget run instead")
    ap.add_argument("--seed-share-log2", type=int, default=2, help="same budget: 2**-k of it as Sobol seeds")
    a = ap.parse_args()
    from pymoo.core.evaluator import Evaluator
    from pymoo.core.problem import Problem
    from pymoo.core.termination import NoTermination
    from pymoo.problems.static import StaticProblem
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

    ws, p = a.workspace, load_preset(a.preset)
    a.population = a.population or p.search.optimizer_population
    art = lambda s, o: pq.read_table(ws / "artifacts" / s / f"{o}.parquet")  # noqa: E731
    inputs = {"train_features": art("split", "train_features"), "train_labels": art("split", "train_labels"),
              "model": art("train", "model"),
              "intervals": json.loads((ws / "artifacts/calibrate/intervals.json").read_text())}
    c = json.loads((ws / "artifacts/search/metrics.json").read_text())["comparison"]
    lo, span, hv_sobol = np.array(c["normalisation"]["min"]), np.array(c["normalisation"]["span"]), c["hypervolume"]["sobol"]
    ev = search_bench._evaluator(inputs, p.search, 2)
    log2 = p.search.log2_geometries - (a.seed_share_log2 if a.same_budget else 0)
    ops0 = ev.operating_points(sobol_geometries(log2, p.study.seed))
    _, F0, G0 = ev.problem(ops0)
    rows = op.seed_rows(G0, a.population)
    if a.algorithm == "smsemoa" and len(rows) > a.population:  # its survival is slow on thousands: the best ranks
        rows = rows[np.concatenate(NonDominatedSorting().do(F0[rows]))[:a.population]]
    Fs, Gs = [F0], [G0]

    class Batch(Problem):
        def _evaluate(self, X, out, *args, **kwargs):
            _, F, G = ev.problem(ev.operating_points(op.to_geometry(X)))
            Fs.append(F)
            Gs.append(G)
            out["F"], out["G"] = F, G

    problem = Batch(n_var=6, n_obj=3, n_ieq_constr=G0.shape[1], xl=0.0, xu=1.0)
    algo = algorithm(a.algorithm, a.population, op.to_unit(ops0.G[rows]))
    # the stage seeds its same-budget run with the study seed, its final run with seed + 1
    algo.setup(problem, termination=NoTermination(), seed=p.study.seed + (0 if a.same_budget else 1))
    pop = algo.ask()
    Evaluator().eval(StaticProblem(problem, F=F0[rows], G=G0[rows]), pop)
    algo.tell(infills=pop)
    n, t0, used = 2 ** p.search.log2_geometries, time.perf_counter(), ops0.n
    print(f"{a.algorithm}, population {a.population}; Sobol: {n:,} geometries, hypervolume {hv_sobol:.4f}; "
          f"{ops0.n:,} Sobol seeds")
    for k in [1] if a.same_budget else sorted(a.multiples):
        while used < k * n:
            pop = algo.ask()[:k * n - used]
            Evaluator().eval(problem, pop)
            algo.tell(infills=pop)
            used += len(pop)
        F, G = np.concatenate(Fs), np.concatenate(Gs)
        J = F[np.maximum(G, 0.0).sum(axis=1) <= 0]
        front = J[nondominated(J)]
        hv = op.hypervolume(front, lo, span)
        print(f"{k}x ({used:,} evaluations): hypervolume {hv:.4f}, gain {100 * (hv / hv_sobol - 1):+.2f}%, "
              f"{len(front):,} nondominated, minima {np.round(front.min(axis=0), 4).tolist()}, "
              f"{time.perf_counter() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    main()
