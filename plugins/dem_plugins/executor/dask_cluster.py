"""``--executor dask``: runs a batch on a ``dask.distributed`` cluster.

``scheduler``:

* ``local`` (or none): a ``LocalCluster`` on this machine, ``workers`` worker processes
  (default one per core) of one thread each;
* ``tcp://HOST:PORT``: the scheduler of a running cluster (``dask scheduler`` and
  ``dask worker`` started by hand, or a ``dask_jobqueue.SLURMCluster``'s
  ``scheduler_address``);
* a path ending in ``.json``: a scheduler file (``dask scheduler --scheduler-file``).

Each job is one task (one whole run; its numba threads are the scenario's ``threads``,
so give each worker as many cores as that and one thread).  Workers must see the
scenario files and the output folders at the same paths (a shared file system).  When
a worker is lost in the middle of a run, the scheduler gives the task to another worker
and the run continues from its last checkpoint (:func:`dem_core.batch.run_job`);
``retries`` more attempts are allowed for a task that fails otherwise.
"""

from __future__ import annotations

import os


class DaskExecutor:
    """A batch as Dask futures, gathered in order."""

    name = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 retries: int = 2, timeout: float = 60.0):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise ImportError("the dask executor needs dask.distributed: pip install "
                              "'dem-geomech[dask]'") from None
        self.retries = retries
        self._cluster = None
        if scheduler in (None, "", "local"):
            self._cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                                         threads_per_worker=1, processes=True,
                                         dashboard_address=None)
            self.client = Client(self._cluster)
        elif str(scheduler).endswith(".json"):
            self.client = Client(scheduler_file=scheduler, timeout=timeout)
        else:
            self.client = Client(scheduler, timeout=timeout)

    def map(self, fn, items, progress=None):
        from dask.distributed import as_completed

        items = list(items)
        if not items:
            return []
        futures = self.client.map(fn, items, pure=False, retries=self.retries)
        if progress is not None:
            for _ in as_completed(futures):
                progress()
        return self.client.gather(futures)

    def close(self):
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()
