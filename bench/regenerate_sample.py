"""Regenerate a random sample of a study's generate chunks and compare them bit for bit.

A full regeneration of the paper preset's database takes hours on 2 cores; this checks,
in minutes, that this checkout's solver reproduces a sample of it exactly. It reads
generate's parameters and chunk size from the workspace's lock, checks the inputs table
against the seeded sample, solves ``--chunks`` randomly chosen chunks afresh in worker
processes, and compares every aero and dynamics column of those rows with the
workspace's tables. Exit 0 when all are identical, 1 otherwise.

    python bench/regenerate_sample.py --workspace paper [--chunks 8] [--pick-seed 2026]

This is a spot check of the solver, not a substitute for
``wingopt lock check --against`` after a full regeneration.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from wingopt.conventions import DYNAMICS_TARGETS, INPUT_COLUMNS
from wingopt.pipeline import lockfile as lf
from wingopt.pipeline.executor import Executor
from wingopt.solver.batch import ChunkTask, solve_chunk
from wingopt.stages.generate import AERO_COLUMNS, sample_box


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workspace", type=Path, required=True)
    ap.add_argument("--chunks", type=int, default=8)
    ap.add_argument("--pick-seed", type=int, default=2026)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    if not (a.workspace / lf.LOCK_NAME).exists():
        sys.exit(f"{a.workspace}: no {lf.LOCK_NAME} (not a study workspace)")
    entry = lf.load(a.workspace).stages.get("generate")
    if entry is None:
        sys.exit(f"{a.workspace}: generate has not run")
    p, ex = entry.params, entry.resources["execution"]
    n, chunk, solver = p["study"]["n_cases"], ex["chunk_size"], p["solver"]
    x = sample_box(n, p["study"]["seed"], p["generate"]["sampler"])
    art = a.workspace / "artifacts/generate"
    inputs = pq.read_table(art / "inputs.parquet")
    inputs_equal = np.array_equal(np.column_stack([inputs.column(c).to_numpy() for c in INPUT_COLUMNS]), x)
    aero, dyn = pq.read_table(art / "aero.parquet"), pq.read_table(art / "dynamics.parquet")
    n_chunks = -(-n // chunk)
    picks = sorted(np.random.default_rng(a.pick_seed).choice(n_chunks, size=min(a.chunks, n_chunks),
                                                              replace=False).tolist())
    tasks = [ChunkTask(i, np.arange(c * chunk, min(n, (c + 1) * chunk)), x[c * chunk:(c + 1) * chunk],
                       solver["n_chord"], solver["n_span"], ex["batch_size"], solver["backend"], solver["device"])
             for i, c in enumerate(picks)]
    solved = dict(Executor("local", a.workers).map(solve_chunk, tasks))
    different = []
    for i, c in enumerate(picks):
        table = solved[i][1]
        rows = slice(c * chunk, min(n, (c + 1) * chunk))
        for ref, cols in ((aero, AERO_COLUMNS), (dyn, DYNAMICS_TARGETS)):
            different += [(c, k) for k in cols
                          if not np.array_equal(table.column(k).to_numpy(), ref.column(k).to_numpy()[rows])]
    result = {"workspace": str(a.workspace), "chunks": picks, "cases": sum(len(t.case_id) for t in tasks),
              "inputs_equal": bool(inputs_equal), "bitwise_equal": not different, "different": different[:20]}
    print(json.dumps(result))
    return 0 if inputs_equal and not different else 1


if __name__ == "__main__":
    sys.exit(main())
