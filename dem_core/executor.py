"""One small interface for independent runs (sweeps, calibration repetitions, the four
confining pressures).  Callers use :meth:`Executor.map`; the engine behind it is chosen
once (a local process pool by default; a Dask client can implement the same two methods
later without touching any caller).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from typing import Protocol


class Executor(Protocol):
    def map(self, fn: Callable, items: Iterable, progress: Callable[[], None] | None = None) -> list:
        """Results of ``fn(item)`` in the order of ``items``; ``progress()`` is called
        once as each item finishes (for a progress bar)."""

    def close(self) -> None: ...


class SerialExecutor:
    """Runs in this process, one after the other (debugging, tests, one core)."""

    def map(self, fn, items, progress=None):
        out = []
        for x in items:
            out.append(fn(x))
            if progress is not None:
                progress()
        return out

    def close(self):
        pass


class LocalProcessPool:
    """A pool of worker processes on this machine (default: one per core).

    Workers are *spawned*, not forked: GNU OpenMP (numba's threading layer here) aborts a
    process forked after it has started threads."""

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1
        self._pool = ProcessPoolExecutor(max_workers=self.workers,
                                         mp_context=multiprocessing.get_context("spawn"))

    def map(self, fn, items, progress=None):
        from concurrent.futures import as_completed

        futures = [self._pool.submit(fn, x) for x in items]
        if progress is not None:
            for _ in as_completed(futures):
                progress()
        return [f.result() for f in futures]

    def close(self):
        self._pool.shutdown()


def default_executor(workers: int | None = None) -> Executor:
    return SerialExecutor() if workers == 1 else LocalProcessPool(workers)
