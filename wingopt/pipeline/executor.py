"""Executors that run independent tasks of a stage (e.g. solver chunks).

``inline`` runs them in this process; ``local`` (default) in worker processes started
with ``spawn`` and single-threaded BLAS/numba, which on 2 cores is faster than one
multi-threaded process; ``dask`` on an existing Dask cluster (``dask_scheduler``
address) or a local one (install the ``dask`` extra). Results come back as
``(index, result)`` in completion order; callers order them by index, so the executor
never changes what a stage writes.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass

import multiprocessing as mp

from wingopt.errors import ConfigError, PipelineError


class ExecutorError(PipelineError):
    """The executor (not a task) failed: a dead worker, an unreachable cluster."""

_SINGLE_THREAD_ENV = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                                       "NUMBA_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")}


@contextmanager
def _child_env(env: dict[str, str]):
    """Set ``env`` for processes spawned inside the block (this process keeps its threads)."""
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


#: How often a local worker checks that the process that started it is alive [s].
PARENT_POLL_SECONDS = 0.5


def _watch_parent(parent: int, every: float = PARENT_POLL_SECONDS) -> None:
    """Worker initializer: a daemon thread that ends this worker at once when its parent
    is gone (killed with SIGKILL, which runs no clean-up, or crashed): the worker is then
    re-parented, so ``os.getppid()`` changes. Without it, the workers of a killed
    ``wingopt run`` would compute (and hold their memory) for ever."""
    import threading
    import time

    def watch():
        while os.getppid() == parent:
            time.sleep(every)
        os._exit(1)

    threading.Thread(target=watch, name="wingopt-parent-watch", daemon=True).start()


@dataclass(frozen=True)
class Executor:
    kind: str = "inline"
    workers: int = 1
    scheduler: str = ""

    def map(self, fn: Callable, tasks: Sequence) -> Iterator[tuple[int, object]]:
        if not tasks:
            return iter(())
        if self.kind == "inline" or (self.kind == "local" and (self.workers == 1 or len(tasks) == 1)):
            return ((i, fn(t)) for i, t in enumerate(tasks))
        if self.kind == "local":
            return self._guard(self._local(fn, tasks))
        if self.kind == "dask":
            return self._guard(self._dask(fn, tasks))
        raise ConfigError(f"unknown executor '{self.kind}' (local, inline, dask)")

    def _guard(self, results: Iterator) -> Iterator:
        """Failures of the execution machinery as one-line errors; a task's own exception
        (a bug or bad input) passes through unchanged."""
        try:
            yield from results
        except BrokenProcessPool:
            raise ExecutorError("a worker process died (out of memory or killed); finished chunks are kept and "
                                "a rerun resumes") from None
        except OSError as exc:
            raise ExecutorError(f"executor '{self.kind}' failed: {exc}") from None

    def _local(self, fn, tasks):
        with _child_env(_SINGLE_THREAD_ENV):
            pool = ProcessPoolExecutor(max_workers=min(self.workers, len(tasks)), mp_context=mp.get_context("spawn"),
                                       initializer=_watch_parent, initargs=(os.getpid(),))
        try:
            pending = {}
            queue = list(enumerate(tasks))[::-1]
            limit = 2 * self.workers  # bounded queue: memory stays flat on large studies
            while queue or pending:
                while queue and len(pending) < limit:
                    i, t = queue.pop()
                    with _child_env(_SINGLE_THREAD_ENV):
                        pending[pool.submit(fn, t)] = i
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    yield pending.pop(f), f.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def _dask(self, fn, tasks):
        try:
            from dask.distributed import Client, LocalCluster, as_completed
        except ImportError:
            raise ConfigError("executor 'dask' needs the dask extra: pip install 'wingopt[dask]'") from None
        cluster = None
        if self.scheduler:
            try:
                client = Client(self.scheduler, timeout=30)
            except (OSError, TimeoutError) as exc:
                raise ExecutorError(f"cannot reach the Dask scheduler at {self.scheduler} ({exc})") from None
        else:
            with _child_env(_SINGLE_THREAD_ENV):
                cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.WARNING)
            client = Client(cluster)
        try:
            futures = {client.submit(fn, t, pure=False): i for i, t in enumerate(tasks)}
            for f in as_completed(futures):
                yield futures[f], f.result()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
