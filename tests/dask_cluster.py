"""A real external Dask cluster for the tests: a `dask scheduler` and one `dask worker`, each started in its own
working directory (not the client's), as on a cluster without a shared file system."""

import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def external_cluster(tmp_path: Path, env: dict[str, str]):
    """Yield (scheduler address, the worker's folder); the worker runs with `env`."""
    from dask.distributed import Client

    env = {**env, "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False"}
    scheduler_file = tmp_path / "scheduler.json"
    dirs = {name: tmp_path / name for name in ("scheduler", "worker")}
    for d in dirs.values():
        d.mkdir()
    procs = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(scheduler_file)], cwd=dirs["scheduler"],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.time() + 60
        while not scheduler_file.exists() and time.time() < deadline:
            time.sleep(0.1)
        procs.append(subprocess.Popen([sys.executable, "-m", "dask", "worker", "--scheduler-file", str(scheduler_file),
                                       "--nthreads", "1", "--nworkers", "1", "--no-dashboard"], cwd=dirs["worker"],
                                      env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(scheduler_file=str(scheduler_file), timeout=60) as client:
            client.wait_for_workers(1, timeout=120)
            address = client.scheduler.address
        yield address, dirs["worker"]
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in procs:
            proc.wait(timeout=30)
