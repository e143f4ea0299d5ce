"""Coarse preset lattices against the paper's 20 x 40 on 48 Sobol cases (docs/pipeline.md).

NRMSE = RMSE of a target over the standard deviation of its 20 x 40 values.
Run: python bench/lattice_convergence.py
"""
import numpy as np
from wingopt.solver.batch import ChunkTask, solve_chunk
from wingopt.stages.generate import sample_box
from wingopt.conventions import TARGET_COLUMNS
x = sample_box(48, 7)
ref = solve_chunk(ChunkTask(0, np.arange(48), x, 20, 40, 16))
for nc, ns in [(6, 12), (8, 16), (10, 20)]:
    t = solve_chunk(ChunkTask(0, np.arange(48), x, nc, ns, 16))
    errs = {}
    for c in TARGET_COLUMNS:
        r = ref.column(c).to_numpy()
        v = t.column(c).to_numpy()
        errs[c] = np.sqrt(np.mean((v - r) ** 2)) / np.std(r)
    worst = sorted(errs.items(), key=lambda kv: -kv[1])[:4]
    print(f"{nc}x{ns}: mean NRMSE vs 20x40 = {np.mean(list(errs.values())):.4f}; worst " + ", ".join(f"{k} {v:.3f}" for k, v in worst))
