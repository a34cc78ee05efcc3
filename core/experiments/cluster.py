"""Where a sweep's trials run: this process, a local Dask cluster (one process per core, started once for the sweeps
of one command, closed with a bound on the wait), or a cluster at a scheduler's address, checked and connected with a
timeout; the trials go in batches of consecutive trials.
"""

from __future__ import annotations

import itertools
import logging
import os
import threading
from collections.abc import Callable

from ..errors import InputError
from ..provenance import environment, environment_hash, fingerprint_hash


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
        # silence_logs: the workers' and scheduler's own log lines (a cancelled task on an interrupt, a restarted
        # worker) are not the user's; what matters reaches the user as an error row or a one-line error
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                            silence_logs=logging.CRITICAL)


MAX_BATCH = 24  # trials per Dask task at most (a throw of the 18-condition bat-speed grid fits in one)
BATCHES_PER_WORKER = 8  # at least this many tasks per worker: the sweep's tail stays a small share of it


def batch_size(trials: int, workers: int) -> int:
    """Trials per task: as many as keep BATCHES_PER_WORKER tasks per worker, 1 to MAX_BATCH."""
    return max(1, min(MAX_BATCH, trials // max(1, workers * BATCHES_PER_WORKER)))


def batches_of(args: list[tuple], size: int) -> list[list[tuple]]:
    """`args` (run_task's tuples, throw-major) cut into batches of about `size` consecutive trials, between two throws
    where a throw's trials fit in one batch (they share their frames only within it), else every `size` trials."""
    batches: list[list[tuple]] = []
    current: list[tuple] = []
    for _, group in itertools.groupby(args, key=lambda a: a[2]["throw_id"]):
        group = list(group)
        if current and len(current) + len(group) > size:
            batches.append(current)
            current = []
        while len(group) > size:  # a throw with more trials than a batch: whole batches of it
            batches.append(group[:size])
            group = group[size:]
        current.extend(group)
    if current:
        batches.append(current)
    return batches


class Executor:
    """Where a sweep's trials run: in this process (workers=0), on a local cluster (its own, or a SharedCluster's), or
    on the cluster at `scheduler`; connected on first use, and closed with the context. `run_batch(batch)` runs a
    batch of trials on a worker and returns their results in order; `run_here(batch)` yields them in this process as
    they finish; `lost(trial, exc)` is the result of a trial whose worker died."""

    def __init__(self, scheduler: str | None, workers: int | None, cluster: SharedCluster | None,
                 connect_timeout_s: float, run_batch: Callable, run_here: Callable, lost: Callable):
        self.scheduler, self.workers, self.shared, self.timeout = scheduler, workers, cluster, connect_timeout_s
        self.run_batch, self.run_here, self.lost = run_batch, run_here, lost
        self._client = self._cluster = None

    @property
    def in_process(self) -> bool:
        return self.workers == 0 and self.scheduler is None and self.shared is None

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc) -> None:
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            close_cluster(self._cluster)

    def client(self):
        """The Dask client, connected on first use (a scheduler that does not answer within the timeout is an
        InputError naming it)."""
        if self._client is None:
            from dask.distributed import Client

            if self.scheduler is not None:
                self._client = connect(self.scheduler, self.timeout)
            else:
                address = self.shared.address if self.shared is not None else None
                if address is None:
                    self._cluster = local_cluster(self.workers or os.cpu_count() or 1)
                self._client = Client(address or self._cluster)
        return self._client

    def environments(self) -> dict[str, dict]:
        """{env hash: fingerprint} of the processes that compute the trials: this one's, for this process and the
        local cluster's workers (this machine's processes, started with its environment), or each worker's of a
        cluster at `scheduler` (asked through Dask's Client.run)."""
        if self.scheduler is None:
            return {environment_hash(): environment()}
        found = self.client().run(environment)
        return {fingerprint_hash(f): f for f in found.values()}

    def results(self, args: list[tuple]):
        """Yield each trial's TaskResult as it finishes, in batches of consecutive trials. A batch whose worker died
        is run again trial by trial, so that only a trial that kills its worker (twice: allowed-failures) becomes an
        error row (transient: the next run computes it again)."""
        if not args:
            return
        if self.in_process:
            for batch in batches_of(args, MAX_BATCH):
                yield from self.run_here(batch)
            return
        from dask.distributed import as_completed

        client = self.client()
        batches = batches_of(args, batch_size(len(args), max(1, len(client.nthreads()))))
        futures = [client.submit(self.run_batch, b, pure=False) for b in batches]
        index = {f.key: b for f, b in zip(futures, batches, strict=True)}
        pending = as_completed(futures)
        for future in pending:
            batch = index.pop(future.key)
            try:  # fetched at once: a worker that dies later (a crash on its next trial) takes no finished row along
                results = future.result()
            except Exception as exc:  # noqa: BLE001 - the worker died or the task could not run
                if len(batch) > 1:  # again one by one: the trials that did not kill it still get their rows
                    for a in batch:
                        single = client.submit(self.run_batch, [a], pure=False)
                        index[single.key] = [a]
                        pending.add(single)
                    future.release()
                    continue
                results = [self.lost(batch[0], exc)]
            yield from results
            future.release()


SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss")


def check_scheduler(address: str, field: str = "--scheduler") -> str:
    """A Dask scheduler address as scheme://host:port (tcp:// if no scheme is given); InputError naming the value and
    the form otherwise."""
    text = address.strip()
    form = f"give scheme://host:port, the scheme one of {', '.join(SCHEDULER_SCHEMES)} (e.g. tcp://10.0.0.5:8786)"
    if not text:
        raise InputError(field, f"{address!r} is empty; {form}, or leave it out for a local cluster")
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    host, colon, port = rest.rpartition(":")
    if scheme not in SCHEDULER_SCHEMES:
        raise InputError(field, f"{address!r} has the scheme {scheme!r}; {form}")
    if not colon or not host or "/" in host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise InputError(field, f"{address!r} is not host:port with a port in 1-65535; {form}")
    return f"{scheme}://{host}:{int(port)}"


def connect(address: str, timeout_s: float):
    """A Dask client of the scheduler at `address` (check_scheduler's form), waiting at most `timeout_s`; InputError
    naming the address if it does not answer. The client is made on a daemon thread that is waited for with the
    timeout: Dask's own `timeout` bounds the TCP connect but not its handshake, so a peer that accepts and never
    answers would hold the client's constructor for ever (the abandoned thread ends with the process)."""
    from dask.distributed import Client

    made: dict = {}

    def make() -> None:
        try:
            made["client"] = Client(address, timeout=timeout_s)
        except Exception as exc:  # noqa: BLE001 - reported below, as the address that did not answer
            made["error"] = exc

    thread = threading.Thread(target=make, name="batbot-connect", daemon=True)
    thread.start()
    thread.join(timeout_s + 1.0)  # (Dask's own timeout first, where it applies)
    if "client" in made:
        return made["client"]
    exc = made.get("error")
    reason = "no answer" if exc is None else " ".join(str(exc).split())[:160] or type(exc).__name__
    raise InputError("--scheduler", f"{address!r} did not answer within {timeout_s:g} s ({reason}); check the "
                                    "address and that its scheduler runs, or raise --connect-timeout")
