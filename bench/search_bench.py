"""Search cost at the issue's size (``make bench``): 16,384 Sobol geometries x 3 speeds x
15 bisection steps x 5 members, then the bounds, the support score, the screens and the
ten sensitivity scenarios -- the whole ``search`` stage function (target: under 60 s on 2
cores).

The surrogate cost depends on the architecture and the number of points, not on the
weights, so the bench uses the model and intervals of a smoke study with the default
(paper) search settings. Without ``--workspace`` it first runs the whole smoke study
(``wingopt run all --preset smoke``) in a temporary folder and times it too (target:
under 3 minutes on 2 cores). The baseline, in the same process, is the same bisection with every step
evaluating both heads of the ensemble on every point, reachable or not; the ratio is
reported.

Then (issue 22) the certified NSGA-II search (``search.optimizer = nsga2``) at the same
budget of ``2**log2`` geometries (default 2**14, the paper's budget): its wall time
against the Sobol search's (trim, bounds and the certificate's screens of the same number
of geometries), both measured in one stage call on the same threads
(``search.metrics.timing.ratio_same_budget``), target at most 3x: that ratio is the
bench's verdict. The Sobol search is also timed on one torch thread
(``wingopt.search.optimise.single_thread``, bench only) and that ratio is printed for
information only (the optimiser no longer runs on one thread, so it is not like for
like); the hypervolume comparison of ``search.metrics.comparison`` is printed too. The
final run takes twice the budget here (``optimizer_budget = 2``), which the same-budget
time does not depend on.

    python bench/search_bench.py [--workspace DIR] [--log2 14] [--workers 2] [--no-optimiser]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from wingopt.pipeline.presets import load_preset
from wingopt.pipeline.settings import ExecutionSettings, StudySettings
from wingopt.search.settings import SearchSettings
from wingopt.search.trim import bisect_trim
from wingopt.stages import search
from wingopt.surrogate.bundle import Bundle

LIMIT_S = 60.0
RATIO_LIMIT = 3.0
SEED = 20260612


class Ctx:
    def __init__(self, workers):
        self.execution = ExecutionSettings(workers=workers)

    def progress(self, *a):
        pass

    def log(self, m):
        print(m)


def run_search(inputs: dict, workers: int, **settings):
    params = search.SearchParams(study=StudySettings(seed=SEED), search=SearchSettings(**settings),
                                 solver=load_preset("smoke").solver, train=load_preset("smoke").train)
    return search.run(search.SearchInputs(**inputs), params, Ctx(workers))


SMOKE_LIMIT_S = 180.0


def study(workspace: Path | None) -> tuple[Path, float | None]:
    if workspace is not None:
        return workspace, None
    from typer.testing import CliRunner

    from wingopt.cli.main import app

    ws = Path(tempfile.mkdtemp(prefix="wingopt-search-bench-")) / "ws"
    t0 = time.perf_counter()
    res = CliRunner().invoke(app, ["run", "all", "--preset", "smoke", "--workspace", str(ws)])
    seconds = time.perf_counter() - t0
    if res.exit_code:
        sys.exit(f"could not run the smoke study: {res.output}")
    print(f"smoke study, run all from an empty workspace (generate to verify): {seconds:.1f} s; target: under "
          f"{SMOKE_LIMIT_S:.0f} s")
    return ws, seconds


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--workspace", type=Path, default=None)
    ap.add_argument("--log2", type=int, default=14)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-optimiser", dest="optimiser", action="store_false", help="skip the NSGA-II comparison")
    a = ap.parse_args()
    ws, smoke_seconds = study(a.workspace)
    art = lambda s, o: pq.read_table(ws / "artifacts" / s / f"{o}.parquet")  # noqa: E731
    inputs = {"train_features": art("split", "train_features"), "train_labels": art("split", "train_labels"),
              "model": art("train", "model"),
              "intervals": json.loads((ws / "artifacts" / "calibrate" / "intervals.json").read_text()),
              **{f"{p}_{k}": art("split", f"{p}_{k}") for p in ("validation", "calibration") for k in ("features", "labels")}}
    p = SearchSettings(log2_geometries=a.log2).model_dump()

    t0 = time.perf_counter()
    out = run_search(inputs, a.workers, log2_geometries=a.log2)
    t_stage = time.perf_counter() - t0
    m = out.metrics

    # baseline: both heads, every point, every step
    bundle = Bundle.from_table(inputs["model"])
    G = search.sobol_geometries(a.log2, SEED)
    sur = search.Surrogate(bundle, G, p["speeds"])
    n = len(sur.V)
    def full(alpha, rows):
        y = bundle.members(sur.x(_spread(alpha, rows, n)))  # [M, n, 16]; CL is target 0
        return (y[:, :, 0].mean(axis=0) * sur.qS)[rows]

    t1 = time.perf_counter()
    alpha_full, _ = bisect_trim(full, n, *p["alpha_range"], p["weight"], p["bisection_steps"])
    t_base = time.perf_counter() - t1
    alpha_fast = out.points.column("alpha").to_numpy()
    same = np.array_equal(np.isnan(alpha_full), np.isnan(alpha_fast)) and \
        np.allclose(alpha_full[~np.isnan(alpha_full)], alpha_fast[~np.isnan(alpha_fast)], rtol=0,
                    atol=(p["alpha_range"][1] - p["alpha_range"][0]) / 2 ** p["bisection_steps"])

    print(f"search of {m['n_geometries']:,} geometries x {len(p['speeds'])} speeds x {p['bisection_steps']} steps "
          f"x 5 members ({a.workers} threads): {t_stage:.1f} s  (trim {m['timing']['trim_seconds']:.1f} s, bounds "
          f"and d20 {m['timing']['bounds_seconds']:.1f} s, screens and {len(m['sensitivity'])} scenarios "
          f"{m['timing']['screen_seconds']:.1f} s)")
    print(f"baseline trim (both heads on every point each step): {t_base:.1f} s; the stage's trim is "
          f"{t_base / m['timing']['trim_seconds']:.2f}x faster; same trim angles: {same}")
    print(f"feasible {m['feasible']:,}, nondominated {m['nondominated']:,}; target: under {LIMIT_S:.0f} s")
    ratio = optimiser(inputs, a.workers, a.log2) if a.optimiser else 0.0
    if t_stage > LIMIT_S or not same or (smoke_seconds or 0.0) > SMOKE_LIMIT_S or ratio > RATIO_LIMIT:
        sys.exit(1)


def optimiser(inputs: dict, workers: int, log2: int) -> float:
    """Sobol and NSGA-II search at the same budget in one stage call; their time ratio
    (same threads, same run: the verdict)."""
    from wingopt.search import optimise

    # the smoke preset's lift band: with the paper's 5% no smoke geometry is feasible (smoke.toml)
    band = dict(log2_geometries=log2, lift_tolerance=0.15, sensitivity_lift_tolerances=[0.12, 0.15, 0.2])
    out = run_search(inputs, workers, **band, optimizer="nsga2", optimizer_budget=2)
    c, t = out.metrics["comparison"], out.metrics["timing"]
    s = SearchSettings(**band)
    ev = _evaluator(inputs, s, workers)
    with optimise.single_thread():
        t0 = time.perf_counter()
        ev.screen(ev.operating_points(search.sobol_geometries(log2, SEED)))
        t_one = time.perf_counter() - t0
    ratio = t["ratio_same_budget"]
    print(f"NSGA-II search of {c['evaluations']['optimised']:,} geometries (seed {c['seed_geometries_same_budget']:,} "
          f"Sobol, population {c['population']}): {t['optimised_seconds']:.1f} s; Sobol search of "
          f"{c['evaluations']['sobol']:,} in the same run: {t['sobol_seconds']:.1f} s; ratio {ratio:.2f} (torch's "
          f"threads, both); target: at most {RATIO_LIMIT:.0f}x")
    print(f"(for information: the Sobol search on one torch thread {t_one:.1f} s, ratio "
          f"{t['optimised_seconds'] / t_one:.2f})")
    hv = c["hypervolume"]
    print(f"hypervolume (reference {c['reference_point']}): Sobol {hv['sobol']:.4f}, NSGA-II same budget "
          f"{hv['optimised']:.4f} ({100 * c['hypervolume_gain']['optimised']:+.1f}%), dominated share of the Sobol "
          f"front {c['dominated_share_same_budget']:.2f}")
    return ratio


def _evaluator(inputs: dict, s: SearchSettings, workers: int):
    from wingopt.search.optimise import DesignEvaluator
    from wingopt.search.mission import Mission
    from wingopt.search.screening import base_limits

    ci, bundle, y_train, support = search._load(search.SearchInputs(**inputs), s)
    scales = search.search_scales(search.SearchInputs(**inputs), s, y_train)
    return DesignEvaluator(bundle, Mission.from_settings(s), support, ci, s.method, s.level,
                           base_limits(s, ci, scales), scales, s.bisection_steps, workers)


def _spread(alpha, rows, n):
    """Angles on every point (``rows`` get ``alpha``, the others the lower end)."""
    full = np.full(n, -2.5)
    full[rows] = alpha
    return full


if __name__ == "__main__":
    main()
