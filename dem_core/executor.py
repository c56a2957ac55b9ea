"""Executors: the engines that run a batch of independent jobs (:mod:`dem_core.batch`).

Executors are plugins of the entry-point group ``dem_core.executors`` like contact
laws and boundaries; the built-ins are ``serial`` (this process, one after the other),
``processes`` (a pool of local worker processes, the default) and ``dask`` (a
``dask.distributed`` cluster: a ``LocalCluster`` on this machine, or the scheduler of a
cluster such as ``dask_jobqueue.SLURMCluster``; install the ``dask`` extra).

An executor is a class constructed as ``cls(workers=None, scheduler=None)`` whose
instances offer :meth:`Executor.map` and :meth:`Executor.close` (see
:class:`Executor`).  Jobs are resumable (:func:`dem_core.batch.run_job`), so an engine
that re-runs the job of a lost worker gets a run that continues from its checkpoint.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable
from typing import Protocol, runtime_checkable


@runtime_checkable
class Executor(Protocol):
    """What every executor offers."""

    #: the entry-point name (``--executor NAME``)
    name: str

    def map(self, fn: Callable, items: Iterable, progress: Callable[[], None] | None = None) -> list:
        """Results of ``fn(item)`` in the order of ``items``; ``progress()`` is called
        once as each item finishes (a progress bar).  ``fn`` and the items are picklable
        (module-level functions and plain data)."""

    def close(self) -> None:
        """Release the workers (an executor is used for one batch or one command)."""


class SerialExecutor:
    """Runs in this process, one after the other (debugging, tests, one core)."""

    name = "serial"

    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        if scheduler is not None:
            raise ValueError("the serial executor takes no scheduler")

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
    process forked after it has started threads.  A worker that dies (killed, out of
    memory) breaks the pool; the jobs that had not finished are submitted again to a
    new pool (``retries`` times), where they continue from their checkpoints."""

    name = "processes"

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 retries: int = 2):
        if scheduler is not None:
            raise ValueError("the processes executor takes no scheduler (that is --executor dask)")
        self.workers = workers or os.cpu_count() or 1
        self.retries = retries
        self._pool = self._new_pool()

    def _new_pool(self):
        from concurrent.futures import ProcessPoolExecutor

        return ProcessPoolExecutor(max_workers=self.workers,
                                   mp_context=multiprocessing.get_context("spawn"))

    def map(self, fn, items, progress=None):
        from concurrent.futures import as_completed
        from concurrent.futures.process import BrokenProcessPool

        items = list(items)
        results: dict[int, object] = {}
        for attempt in range(self.retries + 1):
            todo = [k for k in range(len(items)) if k not in results]
            futures = {self._pool.submit(fn, items[k]): k for k in todo}
            broken = None
            for f in as_completed(futures):
                try:
                    results[futures[f]] = f.result()
                except BrokenProcessPool as exc:
                    broken = exc
                    continue
                if progress is not None:
                    progress()
            if broken is None:
                break
            self._pool.shutdown(wait=False, cancel_futures=True)
            if attempt == self.retries:
                raise broken
            self._pool = self._new_pool()
        return [results[k] for k in range(len(items))]

    def close(self):
        self._pool.shutdown()


def executor_names() -> list[str]:
    from dem_core import registry

    return registry.names("executor")


def get_executor(name: str | None = None, workers: int | None = None,
                 scheduler: str | None = None) -> Executor:
    """The executor ``name`` (an entry point of ``dem_core.executors``); default
    ``processes``, or ``serial`` for one worker.  Raises :class:`dem_core.errors.InputError`
    for an unknown name, a missing optional dependency or a scheduler it cannot reach."""
    from dem_core import registry
    from dem_core.errors import InputError

    if name is None:
        name = "serial" if workers == 1 and scheduler is None else "processes"
    try:
        cls = registry.load("executor", name)
    except registry.PluginError as exc:
        raise InputError(f"--executor {name}: {exc}") from None
    try:
        return cls(workers=workers, scheduler=scheduler)
    except (ImportError, ValueError, OSError, TimeoutError) as exc:
        raise InputError(f"--executor {name}: {exc}") from None


def default_executor(workers: int | None = None) -> Executor:
    """``serial`` for one worker, else a local process pool."""
    return get_executor(None, workers)
