"""The local Dask cluster of a sweep: one process per core, started once for the sweeps of one command, closed
with a bound on the wait.
"""

from __future__ import annotations

import logging


def close_cluster(cluster, timeout_s: float = 30.0) -> None:
    """Close the local cluster, bounded: a nanny caught restarting a worker that just died can keep Dask's close
    waiting; by then every row is written, so a close that times out is only noted."""
    try:
        cluster.close(timeout=timeout_s)
    except Exception as exc:  # noqa: BLE001 - the rows are safe; the processes end with this one
        logging.getLogger("batbot.sweep").warning("the local Dask cluster did not close cleanly: %s", exc)


class SharedCluster:
    """One local Dask cluster for several sweeps run one after the other (`batbot sweep` with several specs),
    started when the first of them has a trial to run; close it with `close` (or use `with`)."""

    def __init__(self, workers: int):
        self.workers = workers
        self._cluster = None

    @property
    def address(self) -> str:
        """The scheduler's address, the cluster started on first use."""
        if self._cluster is None:
            self._cluster = local_cluster(self.workers)
        return self._cluster.scheduler_address

    def close(self) -> None:
        if self._cluster is not None:
            close_cluster(self._cluster)
            self._cluster = None

    def __enter__(self) -> SharedCluster:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def local_cluster(workers: int):
    """A Dask LocalCluster of `workers` single-threaded processes (one trial at a time each: trials are
    CPU-bound and hold the GIL), without Dask's sampling profiler in the workers: it wakes every 10 ms
    to walk the task's stack (measured once on 2 cores, 48 trials: 7.4 trials/s with it on one worker,
    8.2 without)."""
    import dask
    from dask.distributed import LocalCluster

    # worker-saturation 1.0: a worker holds only the trial it runs, so a worker that dies (a segfault) is blamed for
    # that trial alone, not for the next one queued on it as well; allowed-failures 1: such a trial is retried once
    # (a worker may die of something else), then recorded as lost, so a trial that kills every worker it meets
    # costs two restarts, not four.
    with dask.config.set({"distributed.worker.profile.enabled": False, "distributed.scheduler.worker-saturation": 1.0,
                          "distributed.scheduler.allowed-failures": 1}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
