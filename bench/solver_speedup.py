"""The solver's optimisations, each timed against what it replaced, in one run.

All timings are per case at the paper lattice (20 x 40 per semi-span, tails 8 x 8, with
the reference aircraft), in the configuration ``generate`` runs them: one process, one
BLAS and one numba thread (the local executor runs one such worker per core). Measured:

* end to end: this checkout against a baseline revision (default ``32d1b7c``, the solver
  before these optimisations), the baseline exported with ``git archive`` into a
  temporary folder and run in its own process, alternating A/B/A/B;
* the dense solves: the four half systems factorised separately (wing sym/anti 800,
  aircraft sym 864, anti 928) against one factorisation per wing block with the tail
  eliminated by its Schur complement (:meth:`HalfSystem.solve_nested`);
* the induced velocities at the bound midpoints: the velocity matrices assembled and
  multiplied (``influence_matrices`` + ``W @ g``) against ``induced_velocity``;
* the torch backend on the CPU (float64), for reference.

Prints a table of ms/case and ratios and writes ``bench/results/solver_speedup.json``.

    python bench/solver_speedup.py [--cases 16] [--batch 8] [--baseline 32d1b7c | none] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SINGLE = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")}

# Timed in a child process so that the baseline's modules never meet this checkout's.
_END_TO_END = r"""
import json, sys, time
import numpy as np
from threadpoolctl import threadpool_limits
from wingopt.conventions import BOUNDS, INPUT_COLUMNS
from wingopt.solver import SolverConfig, WingBatch, analyse
n, batch, repeats = map(int, sys.argv[1:4])
rng = np.random.default_rng(99)
wings = WingBatch.from_degrees(**{c: rng.uniform(*BOUNDS[c], size=n) for c in INPUT_COLUMNS})
cfg = SolverConfig()
with threadpool_limits(1):
    analyse(wings.take(np.arange(1)), cfg)  # compile / load the kernels
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        for s in range(0, n, batch):
            analyse(wings.take(np.arange(s, min(n, s + batch))), cfg)
        best = min(best, (time.perf_counter() - t) / n)
print(json.dumps({"s_per_case": best}))
"""


def end_to_end(pythonpath: Path, n: int, batch: int, repeats: int) -> float:
    env = {**os.environ, **SINGLE, "PYTHONPATH": str(pythonpath)}
    out = subprocess.run([sys.executable, "-c", _END_TO_END, str(n), str(batch), str(repeats)], env=env,
                         cwd=pythonpath, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"timing under {pythonpath} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])["s_per_case"]


def export(rev: str, into: Path) -> Path | None:
    """``rev`` of this repository exported into ``into``; None (with the reason printed)
    where it cannot be: no git, not a clone, or a shallow clone without that commit."""
    try:
        ok = subprocess.run(["git", "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"], cwd=ROOT,
                            capture_output=True).returncode == 0
        archive = subprocess.run(["git", "archive", rev], cwd=ROOT, capture_output=True).stdout if ok else b""
    except FileNotFoundError:
        ok, archive = False, b""
    if not ok or not archive:
        print(f"baseline {rev} is not in this clone (shallow? try git fetch --unshallow, or --baseline REV): "
              "end-to-end comparison skipped")
        return None
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def best_of(fn, repeats: int) -> float:
    fn()
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def components(n_batch: int, repeats: int) -> dict:
    """Solves and velocities, each against the form it replaced (this process)."""
    import numpy as np
    from threadpoolctl import threadpool_limits

    sys.path.insert(0, str(ROOT / "tests"))
    from conftest import random_wings
    from reference_influence import influence_matrices

    from wingopt.solver import SolverConfig, analyse
    from wingopt.solver.halfsystem import HalfSystem
    from wingopt.solver.influence import induced_velocity, normal_wash_matrices
    from wingopt.solver.mesh import WING, build_lattice

    cfg = SolverConfig()
    wings = random_wings(n_batch, 98)
    lat = build_lattice(wings, cfg.lattice, cfg.aircraft)
    P, nm = lat.n_panels, lat.n_mirrored
    nw = int(np.sum(lat.surface == WING))
    rng = np.random.default_rng(0)
    out = {}
    with threadpool_limits(1):
        An_s, An_d = normal_wash_matrices(lat)
        sys_ = HalfSystem.of(lat, (An_s, An_d), nm, P - nm)
        rs, ra = rng.standard_normal((n_batch, nm, 3)), rng.standard_normal((n_batch, P, 3))
        out["solves/separate"] = best_of(lambda: [np.linalg.solve(A, r) for A, r in (
            (An_s[:, :nw, :nw], rs[:, :nw]), (An_d[:, :nw, :nw], ra[:, :nw]),
            (An_s[:, :nm, :nm], rs), (An_d, ra))], repeats) / n_batch
        out["solves/nested"] = best_of(lambda: (sys_.nested_sym(nw, rs), sys_.nested_anti(nw, ra)), repeats) / n_batch
        g_s, g_d = rng.standard_normal((n_batch, P, 6)), rng.standard_normal((n_batch, P, 6))

        def matrices():  # as the solver did: assemble, then one BLAS product per matrix
            _, _, W_s, W_d = influence_matrices(lat)
            return [(W.reshape(n_batch, 3 * P, P) @ g) for W, g in ((W_s, g_s), (W_d, g_d))]

        # influence_matrices also assembles An; time it alone and take it off
        t_an = best_of(lambda: normal_wash_matrices(lat), repeats)
        out["velocities/matrices"] = (best_of(matrices, repeats) - t_an) / n_batch
        out["velocities/direct"] = best_of(lambda: induced_velocity(lat, g_s, g_d), repeats) / n_batch
        out["normal_wash"] = t_an / n_batch
        import torch

        torch.set_num_threads(1)
        one = wings.take(np.arange(1))
        out["torch_cpu/end_to_end"] = best_of(lambda: analyse(one, SolverConfig(backend="torch")), 1)
        out["numpy/end_to_end_batch1"] = best_of(lambda: analyse(one, SolverConfig()), repeats)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=16)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline", default="32d1b7c")
    a = ap.parse_args(argv)
    for k, v in SINGLE.items():
        os.environ[k] = v
    res = {"lattice": "20 x 40 per semi-span, tails 8 x 8, reference aircraft", "batch": a.batch,
           "threads": 1, "cpus": os.cpu_count(), "baseline": a.baseline}
    with tempfile.TemporaryDirectory() as tmp:
        base = export(a.baseline, Path(tmp)) if a.baseline != "none" else None
        runs = {"baseline": [], "current": []}
        for _ in range(2):  # A/B/A/B: a load change on the machine hits both
            if base is not None:
                runs["baseline"].append(end_to_end(base, a.cases, a.batch, a.repeats))
            runs["current"].append(end_to_end(ROOT, a.cases, a.batch, a.repeats))
    res["end_to_end"] = {k: min(v) for k, v in runs.items() if v}
    res["components"] = components(a.batch, a.repeats)
    e, c = res["end_to_end"], res["components"]
    res["ratios"] = {
        "end_to_end": e["baseline"] / e["current"] if "baseline" in e else None,
        "solves": c["solves/separate"] / c["solves/nested"],
        "velocities": c["velocities/matrices"] / c["velocities/direct"],
    }
    print(f"solver at the paper lattice, batch {a.batch}, one thread (ms/case; ratio = replaced / current)")
    if "baseline" in e:
        print(f"  end to end      baseline {a.baseline} {1e3 * e['baseline']:7.1f}   current "
              f"{1e3 * e['current']:7.1f}   x{res['ratios']['end_to_end']:.2f}")
    else:
        print(f"  end to end      current {1e3 * e['current']:7.1f}")
    print(f"  dense solves    separate        {1e3 * c['solves/separate']:7.1f}   nested  {1e3 * c['solves/nested']:7.1f}"
          f"   x{res['ratios']['solves']:.2f}")
    print(f"  velocities      matrices        {1e3 * c['velocities/matrices']:7.1f}   direct  "
          f"{1e3 * c['velocities/direct']:7.1f}   x{res['ratios']['velocities']:.2f}")
    print(f"  normal wash     {1e3 * c['normal_wash']:7.1f}")
    print(f"  torch backend, CPU, one thread, batch 1: {1e3 * c['torch_cpu/end_to_end']:7.1f} ms/case "
          f"({c['torch_cpu/end_to_end'] / c['numpy/end_to_end_batch1']:.1f} x numpy at batch 1)")
    path = ROOT / "bench/results/solver_speedup.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res, indent=2) + "\n")
    print(f"written {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
