"""Solver speed at the paper lattice (20 x 40 per semi-span), all in one run.

Measures, on this machine and in this process:
  * wingopt per case, wing alone and with the reference aircraft, for several batch sizes;
  * AeroSandbox's VLM per case on the same wings and lattice, a plain run and with its
    finite-difference derivatives (alpha, p, q: the wing-alone targets; and all five);
  * the dense-LU floor: numpy.linalg.solve of exactly the systems wingopt solves
    (same matrices, same right-hand sides), i.e. the cost with free assembly and forces.
Prints cases/s and the ratios; writes bench/results/solver.json.

    python bench/solver_bench.py [--cases 16] [--asb-wings 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from conftest import random_wings

from wingopt.solver import LatticeSettings, SolverConfig, analyse
from wingopt.solver.influence import normal_wash_matrices
from wingopt.solver.mesh import WING, build_lattice


def best_of(fn, repeats=3):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def time_wingopt(wings, config, batch):
    n = len(wings)

    def run():
        for s in range(0, n, batch):
            analyse(wings.take(np.arange(s, min(n, s + batch))), config)

    return best_of(run, 2) / n


def time_floor(wings, aircraft, batch):
    """The LAPACK calls wingopt makes, matrices assembled beforehand: one solve per wing
    block (wing alone: base, alpha, q | beta, p, r), with the aircraft's tail columns
    appended when there is an aircraft (its tail then costs only the small Schur solve)."""
    cfg = SolverConfig()
    lat = build_lattice(wings.take(np.arange(batch)), cfg.lattice, cfg.aircraft)
    An_s, An_d = normal_wash_matrices(lat)
    nw, nm, P = int(np.sum(lat.surface == WING)), lat.n_mirrored, lat.n_panels
    rng = np.random.default_rng(0)
    extra = (nm - nw, P - nw) if aircraft else (0, 0)
    systems = [(np.ascontiguousarray(A[:, :nw, :nw]), rng.standard_normal((batch, nw, 3 + e)))
               for A, e in zip((An_s, An_d), extra)]
    return best_of(lambda: [np.linalg.solve(A, r) for A, r in systems], 3) / batch


def time_aerosandbox(wings, n, derivatives):
    from asb_crosscheck import asb_vlm

    t = time.perf_counter()
    for i in range(n):
        vlm = asb_vlm(wings, i)
        if derivatives is None:
            vlm.run()
        else:
            vlm.run_with_stability_derivatives(**{k: k in derivatives for k in ("alpha", "beta", "p", "q", "r")})
    return (time.perf_counter() - t) / n


def stage_split(wings, batch):
    """Where the time goes in one aircraft batch: lattice, normal-wash assembly, the rest."""
    cfg = SolverConfig()
    w = wings.take(np.arange(batch))
    t0 = time.perf_counter()
    lat = build_lattice(w, cfg.lattice, cfg.aircraft)
    t1 = time.perf_counter()
    normal_wash_matrices(lat)
    t2 = time.perf_counter()
    total = best_of(lambda: analyse(w, cfg), 1)
    return {"lattice": (t1 - t0) / batch, "normal_wash": (t2 - t1) / batch, "total": total / batch}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=16)
    ap.add_argument("--asb-wings", type=int, default=3)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 4, 8, 16])
    args = ap.parse_args(argv)
    wings = random_wings(max(args.cases, max(args.batches)), seed=99)
    analyse(wings.take([0]), SolverConfig(lattice=LatticeSettings(4, 8)))  # compile the kernels

    res = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__},
           "lattice": "20 x 40 per semi-span (1600 wing panels; tails 8 x 8 each)", "wingopt": {}, "floor": {}}
    print(f"wingopt solver bench — {res['lattice']}, {os.cpu_count()} CPUs")
    for label, cfg, ac in [("wing alone", SolverConfig(aircraft=None), False), ("aircraft", SolverConfig(), True)]:
        for batch in args.batches:
            t = time_wingopt(wings.take(np.arange(args.cases)), cfg, batch)
            f = time_floor(wings, ac, batch)
            res["wingopt"][f"{label}/batch{batch}"] = t
            res["floor"][f"{label}/batch{batch}"] = f
            print(f"  wingopt {label:10s} batch {batch:3d}: {1 / t:7.2f} cases/s ({1e3 * t:7.1f} ms/case)"
                  f"   dense-LU floor {1e3 * f:6.1f} ms/case   wingopt/floor = {t / f:4.2f}")
    res["split"] = stage_split(wings, 8)
    print("  split (aircraft, batch 8, ms/case): " + ", ".join(f"{k} {1e3 * v:.1f}" for k, v in res["split"].items()))

    try:
        asb = {
            "run": time_aerosandbox(wings, args.asb_wings, None),
            "derivs_wing_targets": time_aerosandbox(wings, args.asb_wings, ("alpha", "p", "q")),
            "derivs_all": time_aerosandbox(wings, args.asb_wings, ("alpha", "beta", "p", "q", "r")),
        }
    except ImportError as exc:
        print(f"  AeroSandbox not installed ({exc}); skipping the comparison")
        asb = None
    if asb:
        res["aerosandbox"] = asb
        best_wing = min(v for k, v in res["wingopt"].items() if k.startswith("wing alone"))
        best_ac = min(v for k, v in res["wingopt"].items() if k.startswith("aircraft"))
        print(f"  AeroSandbox run():                              {1e3 * asb['run']:8.1f} ms/case")
        print(f"  AeroSandbox + derivatives (alpha, p, q):        {1e3 * asb['derivs_wing_targets']:8.1f} ms/case")
        print(f"  AeroSandbox + derivatives (alpha,beta,p,q,r):   {1e3 * asb['derivs_all']:8.1f} ms/case")
        res["speedup"] = {
            "wing_alone_vs_asb_wing_derivs": asb["derivs_wing_targets"] / best_wing,
            "aircraft_all16_vs_asb_wing_derivs": asb["derivs_wing_targets"] / best_ac,
            "aircraft_all16_vs_asb_all_derivs": asb["derivs_all"] / best_ac,
        }
        for k, v in res["speedup"].items():
            print(f"  speed-up {k}: {v:.1f}x")
    out = Path(__file__).resolve().parent / "results" / "solver.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(res, indent=2))
    print(f"  wrote {out}")


if __name__ == "__main__":
    main()
