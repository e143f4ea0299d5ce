"""Stage ``generate`` (SPEC §4): sample the design box and run the solver on every case.

Cases are a seeded scrambled-Sobol (or Latin-hypercube) sample of the 8-D box of paper
Table 1, solved in chunks by the runner's executor. Each finished chunk goes to the
runner's chunk cache at once, so an interrupted run resumes from the chunks it finished;
chunks are keyed by index and size, and results are assembled in case order, so the
tables do not depend on the executor, the worker count or the interruption.
"""

from __future__ import annotations

import os
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
from scipy.stats import qmc
from threadpoolctl import threadpool_limits

from wingopt.conventions import AERO_TARGETS, BOUNDS, DIMENSIONAL_COLUMNS, DYNAMICS_TARGETS, ID_COLUMN, INPUT_COLUMNS
from wingopt.pipeline.errors import ConfigError

AERO_COLUMNS = AERO_TARGETS + DIMENSIONAL_COLUMNS
SOLVED_COLUMNS = AERO_COLUMNS + DYNAMICS_TARGETS


def sample_box(n: int, seed: int, sampler: str = "sobol") -> np.ndarray:
    """``n`` points [n, 8] in the design box, columns in ``INPUT_COLUMNS`` order."""
    d = len(INPUT_COLUMNS)
    if sampler == "sobol":
        engine = qmc.Sobol(d=d, scramble=True, seed=np.random.default_rng(seed))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # balance warning for n not a power of two
            u = engine.random(n)
    elif sampler == "lhs":
        u = qmc.LatinHypercube(d=d, seed=np.random.default_rng(seed)).random(n)
    else:
        raise ValueError(f"unknown sampler '{sampler}'")
    lo = np.array([BOUNDS[c][0] for c in INPUT_COLUMNS])
    hi = np.array([BOUNDS[c][1] for c in INPUT_COLUMNS])
    return lo + u * (hi - lo)


@dataclass(frozen=True)
class ChunkTask:
    """One chunk of cases to solve (picklable: sent to worker processes)."""

    index: int
    case_id: np.ndarray
    x: np.ndarray
    n_chord: int
    n_span: int
    batch_size: int
    backend: str = "numpy"
    device: str = "cpu"
    columns: tuple[str, ...] = SOLVED_COLUMNS


def solve_inputs(x: np.ndarray, n_chord: int, n_span: int, batch_size: int, backend: str = "numpy",
                 device: str = "cpu") -> dict[str, np.ndarray]:
    """Every solver output of the cases ``x[n, 8]`` (``INPUT_COLUMNS`` order), which must
    lie in the design box."""
    from wingopt.solver import LatticeSettings, SolverConfig, solve_batch
    from wingopt.solver.table import validate_cases

    wing = validate_cases({c: x[:, j] for j, c in enumerate(INPUT_COLUMNS)}, check_bounds=True)
    config = SolverConfig(lattice=LatticeSettings(n_chord=n_chord, n_span=n_span), backend=backend, device=device)
    # Multi-threaded BLAS changes the last bits of the LU solves with the thread count;
    # one thread makes the tables identical whatever the executor or workers.
    with threadpool_limits(limits=1, user_api="blas"), _torch_threads(1 if backend == "torch" else None):
        return solve_batch(wing, config, batch_size=batch_size)


@contextmanager
def _torch_threads(n: int | None):
    """torch's own intra-op thread count (threadpoolctl does not reach it), restored after."""
    if n is None:
        yield
        return
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def check_backend(stage: str, solver: dict) -> None:
    """A backend this machine cannot run (torch without CUDA) as a one-line error, before any work."""
    from wingopt.solver.backends import backend_of

    try:
        backend_of(solver["backend"], solver["device"])
    except ValueError as exc:
        raise ConfigError(f"{stage}: {exc}") from None


def solve_chunk(task: ChunkTask) -> tuple[int, pa.Table]:
    """Solve one chunk; returns the solving process's id and a table of ``case_id`` and
    the task's solver output columns."""
    out = solve_inputs(task.x, task.n_chord, task.n_span, task.batch_size, task.backend, task.device)
    cols = {ID_COLUMN: task.case_id}
    cols.update({k: out[k] for k in task.columns})
    return os.getpid(), pa.table(cols)


def solve_on_executor(executor, x: np.ndarray, solver: dict, execution: dict,
                      columns: tuple[str, ...]) -> tuple[dict, list[int]]:
    """The solver ``columns`` of the cases ``x[n, 8]``, in case order, solved in one chunk
    per worker on ``executor`` (each case's result does not depend on the chunking), and
    the ids of the processes that solved them."""
    n = len(x)
    size = -(-n // max(1, execution.get("workers", 1)))
    tasks = [ChunkTask(i, np.arange(s, min(n, s + size)), x[s:s + size], solver["n_chord"], solver["n_span"],
                       execution.get("batch_size", 16), solver["backend"], solver["device"], tuple(columns))
             for i, s in enumerate(range(0, n, size))]
    parts = dict(executor.map(solve_chunk, tasks))
    table = pa.concat_tables([parts[i][1] for i in range(len(tasks))])
    return {c: table.column(c).to_numpy() for c in columns}, sorted({parts[i][0] for i in parts})


def run(inputs, params, ctx):
    study, solver, gen = params["study"], params["solver"], params["generate"]
    check_backend("generate", solver)
    ex = ctx.resources["execution"]
    n, chunk = study["n_cases"], ex["chunk_size"]
    x = sample_box(n, study["seed"], gen["sampler"])
    ids = np.arange(n, dtype=np.int64)
    tasks = [ChunkTask(i, ids[s:s + chunk], x[s:s + chunk], solver["n_chord"], solver["n_span"], ex["batch_size"],
                       solver["backend"], solver["device"])
             for i, s in enumerate(range(0, n, chunk))]
    key = lambda t: f"chunk-{chunk}-{t.index:05d}"  # noqa: E731

    done: dict[int, pa.Table] = {}
    for t in tasks:
        cached = ctx.cache.get(key(t))
        if cached is not None and cached.num_rows == len(t.case_id) and \
                np.array_equal(cached.column(ID_COLUMN).to_numpy(), t.case_id):
            done[t.index] = cached
    reused = len(done)
    if reused:
        ctx.log(f"generate: resuming, {reused} of {len(tasks)} chunks already solved")
    todo = [t for t in tasks if t.index not in done]
    solved_cases = sum(len(t.case_id) for t in todo)
    finished = sum(done[i].num_rows for i in done)
    ctx.progress("solving cases", finished, n)
    t0 = time.perf_counter()
    pids = set()
    for pos, (pid, table) in ctx.executor.map(solve_chunk, todo):
        pids.add(pid)
        t = todo[pos]
        ctx.cache.put(key(t), table)
        done[t.index] = table
        finished += table.num_rows
        ctx.progress("solving cases", finished, n)
    seconds = time.perf_counter() - t0

    results = pa.concat_tables([done[t.index] for t in tasks]).combine_chunks()
    inputs_table = pa.table({ID_COLUMN: ids, **{c: x[:, j] for j, c in enumerate(INPUT_COLUMNS)}})
    aero = results.select([ID_COLUMN, *AERO_COLUMNS])
    dynamics = results.select([ID_COLUMN, *DYNAMICS_TARGETS])
    metrics = {
        "n_cases": n,
        "sampler": gen["sampler"],
        "lattice": {"n_chord": solver["n_chord"], "n_span": solver["n_span"]},
        "solver": {"backend": solver["backend"], "device": solver["device"]},
        # how the work was cut and run changes nothing in the tables: volatile, not hashed
        "timing": {"chunks": len(tasks), "chunks_reused": reused, "cases_solved": solved_cases, "solve_seconds": round(seconds, 3),
                   "cases_per_second": round(solved_cases / seconds, 2) if solved_cases and seconds > 0 else None,
                   "executor": ex["executor"], "workers": ex["workers"], "solver_pids": sorted(pids),
                   "stage_pid": os.getpid()},
    }
    return {"inputs": inputs_table, "aero": aero, "dynamics": dynamics, "metrics": metrics}
