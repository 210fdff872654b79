"""A sweep of independent simulated runs on dask.distributed: a LocalCluster sized to the machine by
default, or an existing cluster's scheduler (`tcp://host:8786`).

The runs drive MuJoCo and the firmware core's bindings, hold the GIL most of the time and keep
state in their modules, so the LocalCluster runs one single-threaded worker *process* per core
(threads would neither be faster nor safe). The nanny starts each worker with one BLAS thread
(OMP/OPENBLAS_NUM_THREADS=1), so the workers do not oversubscribe the cores. Workers of an
existing cluster must have this project installed (the same .venv), since the task is the
function itself, imported by name.

The results come back in the order of the jobs, whatever order the runs finish in, so a sweep's
table does not depend on the number of workers. A run that raises makes the sweep raise (the
remaining runs are cancelled); a run whose worker process dies raises SweepError."""
from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

from tqdm import tqdm

CONNECT_TIMEOUT_S = 10.0     # to an existing scheduler


class SweepError(RuntimeError):
    """A run's worker process died (crashed or was killed) as often as the scheduler allows."""


def machine_workers() -> int:
    """Workers of the default LocalCluster: the cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:                       # not Linux
        return os.cpu_count() or 1


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator:
    """A distributed.Client: connected to `scheduler` if given (ValueError for a malformed address,
    OSError when nothing answers there), else to a new LocalCluster of `workers` processes
    (default machine_workers()), closed again on exit. Imported late: --help must not load dask."""
    from distributed import Client, LocalCluster  # noqa: PLC0415 - 2.6 s to import (python -X importtime): --help and --serial runs do without

    if scheduler is not None:
        if workers is not None:
            raise ValueError("workers is for the LocalCluster; an existing cluster (scheduler) has its own")
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        try:
            yield client
        finally:
            client.close()
        return
    n = machine_workers() if workers is None else workers
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        yield client


def run_sweep(fn: Callable, jobs: Sequence[tuple], client, progress: bool = True, desc: str = "sweep",
              label: Callable[[tuple], str] = lambda job: " ".join(map(str, job))) -> list:
    """[fn(*job) for job in jobs], each job a task on `client`'s cluster; a tqdm bar on stderr
    counts the finished runs (named by `label`)."""
    from distributed import KilledWorker, as_completed  # noqa: PLC0415 - as in dask_client: 2.6 s to import

    futures = [client.submit(fn, *job, pure=False) for job in jobs]
    names = {f.key: label(job) for f, job in zip(futures, jobs)}
    try:
        with tqdm(total=len(futures), desc=desc, unit="run", disable=not progress, file=sys.stderr) as bar:
            for done in as_completed(futures):
                try:
                    done.result()                # a failed run raises here, with its own exception
                except KilledWorker as exc:
                    raise SweepError(f"run {names[done.key]}: its worker process died ({exc})") from exc
                bar.set_postfix_str(names[done.key])
                bar.update()
        return [f.result() for f in futures]
    finally:
        client.cancel(futures)
