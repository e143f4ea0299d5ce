"""How fast the dense factorisation of one paper-lattice wing block can go on this machine.

Each paper case factorises two 800-unknown wing blocks (symmetric and antisymmetric
half systems, ``HalfSystem.solve_nested``); with one BLAS thread per worker that is the
largest single item of a case's CPU time. This times, in one run, on one thread:

* OpenBLAS ``dgetrf`` (what ``numpy.linalg.solve`` runs) and its GFLOP/s;
* a right-looking blocked LU written on the same BLAS (``dgetrf`` on each panel, then
  ``dtrsm`` and ``dgemm`` for the trailing matrix), panel widths 64, 128 and 200: can a
  hand-made factorisation that spends its flops in ``dgemm`` beat the library's?
* ``dgemm`` at the same size (the machine's practical double-precision rate) and
  ``sgetrf`` (single precision) for reference.

The blocked LU is checked against ``dgetrf`` (same pivots up to ties, factors to 1e-12)
before it is timed. Writes ``bench/results/dense_floor.json``.

    python bench/dense_floor.py [--n 800] [--repeats 9]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.linalg import blas, lapack
from solver_speedup import best_of  # bench/ is on the path when this script runs
from threadpoolctl import threadpool_limits

RESULTS = Path(__file__).resolve().parent / "results"


def blocked_lu(a: np.ndarray, nb: int) -> tuple[np.ndarray, np.ndarray]:
    """LU with partial pivoting of ``a`` (Fortran order), ``nb`` columns at a time:
    packed factors and 0-based row interchanges, as ``dgetrf`` returns them."""
    a = np.array(a, order="F")
    n = a.shape[0]
    piv = np.empty(n, dtype=np.int32)
    for k in range(0, n, nb):
        e = min(n, k + nb)
        lu, p, info = lapack.dgetrf(a[k:, k:e])
        if info < 0:
            raise RuntimeError(f"dgetrf argument {-info} is illegal")
        a[k:, k:e] = lu
        piv[k:e] = p + k
        for i in range(k, e):  # the panel's interchanges, applied to the other columns
            j = piv[i]
            if j != i:
                a[[i, j], :k] = a[[j, i], :k]
                a[[i, j], e:] = a[[j, i], e:]
        if e < n:
            a[k:e, e:] = blas.dtrsm(1.0, a[k:e, k:e], a[k:e, e:], side=0, lower=1, diag=1)
            a[e:, e:] = blas.dgemm(-1.0, a[e:, k:e], a[k:e, e:], 1.0, a[e:, e:], overwrite_c=1)
    return a, piv


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=800)
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    n = args.n
    rng = np.random.default_rng(5)
    a = np.asfortranarray(rng.standard_normal((n, n)) + 0.05 * n * np.eye(n))
    b = np.asfortranarray(rng.standard_normal((n, n)))
    lu_flops, mm_flops = 2.0 * n**3 / 3.0, 2.0 * n**3
    ref, ref_piv, _ = lapack.dgetrf(a)
    rows = {}
    with threadpool_limits(1):
        t = best_of(lambda: lapack.dgetrf(a), args.repeats)
        rows["dgetrf (OpenBLAS)"] = t
        for nb in (64, 128, 200):
            lu, piv = blocked_lu(a, nb)
            if not (np.array_equal(piv, ref_piv) and np.allclose(lu, ref, rtol=0, atol=1e-12 * np.abs(ref).max())):
                raise SystemExit(f"blocked LU (nb={nb}) disagrees with dgetrf")
            rows[f"blocked LU, panels of {nb}"] = best_of(lambda nb=nb: blocked_lu(a, nb), args.repeats)
        rows["dgemm (same n)"] = best_of(lambda: blas.dgemm(1.0, a, b), args.repeats)
        a32 = a.astype(np.float32)
        rows["sgetrf (float32)"] = best_of(lambda: lapack.sgetrf(a32), args.repeats)
    out = {}
    print(f"n = {n}, one thread, best of {args.repeats}")
    print(f"{'step':<28} {'ms':>8} {'GFLOP/s':>8} {'vs dgetrf':>10}")
    for name, t in rows.items():
        flops = mm_flops if name.startswith("dgemm") else lu_flops
        out[name] = {"ms": 1e3 * t, "gflops": flops / t / 1e9, "ratio_to_dgetrf": rows["dgetrf (OpenBLAS)"] / t}
        print(f"{name:<28} {1e3 * t:8.2f} {flops / t / 1e9:8.1f} {rows['dgetrf (OpenBLAS)'] / t:10.2f}")
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "dense_floor.json").write_text(json.dumps({"n": n, "repeats": args.repeats, "steps": out}, indent=2))


if __name__ == "__main__":
    main()
