"""sweep.py: independent runs on a real dask.distributed LocalCluster (2 worker processes): the
results in the order of the jobs, computed in the workers; a failing run raises its own error;
bad cluster options are refused."""
from __future__ import annotations

import os

import pytest

from allegro_tools.sim import sweep


@pytest.fixture(scope="module")
def client():
    with sweep.dask_client(workers=2) as c:
        yield c


def test_results_come_in_job_order_from_the_worker_processes(client):
    jobs = [(i, 3) for i in range(12)]
    assert sweep.run_sweep(pow, jobs, client, progress=False) == [i ** 3 for i in range(12)]
    workers = client.scheduler_info()["workers"]
    assert len(workers) == 2
    worker_pids = set(client.run(os.getpid).values())
    pids = sweep.run_sweep(os.getpid, [()] * 6, client, progress=False)
    assert set(pids) <= worker_pids and os.getpid() not in pids


def test_a_failing_run_raises_its_own_error(client):
    with pytest.raises(ValueError, match="invalid literal"):
        sweep.run_sweep(int, [("1",), ("one",), ("2",)], client, progress=False)
    assert sweep.run_sweep(int, [("7",)], client, progress=False) == [7]    # the cluster goes on


def test_an_existing_cluster_by_its_address(client):
    with sweep.dask_client(client.scheduler.address) as other:
        assert sweep.run_sweep(abs, [(-2,), (3,)], other, progress=False) == [2, 3]


def test_bad_cluster_options(monkeypatch):
    with pytest.raises(ValueError, match="workers"):
        with sweep.dask_client(workers=0):
            pass
    with pytest.raises(ValueError, match="workers is for the LocalCluster"):
        with sweep.dask_client("tcp://127.0.0.1:1", workers=2):
            pass
    monkeypatch.setattr(sweep, "CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(OSError):                    # nothing listens there
        with sweep.dask_client("tcp://127.0.0.1:1"):
            pass
    assert sweep.machine_workers() >= 1
