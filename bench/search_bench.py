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

    python bench/search_bench.py [--workspace DIR] [--log2 14] [--workers 2]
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

from wingopt.pipeline.definitions import SearchSettings
from wingopt.search.trim import bisect_trim
from wingopt.stages import search
from wingopt.surrogate.bundle import Bundle

LIMIT_S = 60.0


class Ctx:
    def __init__(self, workers):
        self.resources = {"execution": {"workers": workers}}

    def progress(self, *a):
        pass

    def log(self, m):
        print(m)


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
    a = ap.parse_args()
    ws, smoke_seconds = study(a.workspace)
    art = lambda s, o: pq.read_table(ws / "artifacts" / s / f"{o}.parquet")  # noqa: E731
    inputs = {"train_features": art("split", "train_features"), "train_labels": art("split", "train_labels"),
              "model": art("train", "model"),
              "intervals": json.loads((ws / "artifacts" / "calibrate" / "intervals.json").read_text())}
    p = SearchSettings(log2_geometries=a.log2).model_dump()

    t0 = time.perf_counter()
    out = search.run(inputs, {"search": p, "study": {"seed": 20260612}}, Ctx(a.workers))
    t_stage = time.perf_counter() - t0
    m = out["metrics"]

    # baseline: both heads, every point, every step
    bundle = Bundle.from_table(inputs["model"])
    G = search.sobol_geometries(a.log2, 20260612)
    sur = search.Surrogate(bundle, G, p["speeds"])
    n = len(sur.V)
    def full(alpha, rows):
        y = bundle.members(sur.x(_spread(alpha, rows, n)))  # [M, n, 16]; CL is target 0
        return (y[:, :, 0].mean(axis=0) * sur.qS)[rows]

    t1 = time.perf_counter()
    alpha_full, _ = bisect_trim(full, n, *p["alpha_range"], p["weight"], p["bisection_steps"])
    t_base = time.perf_counter() - t1
    alpha_fast = out["points"].column("alpha").to_numpy()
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
    if t_stage > LIMIT_S or not same or (smoke_seconds or 0.0) > SMOKE_LIMIT_S:
        sys.exit(1)


def _spread(alpha, rows, n):
    """Angles on every point (``rows`` get ``alpha``, the others the lower end)."""
    full = np.full(n, -2.5)
    full[rows] = alpha
    return full


if __name__ == "__main__":
    main()
