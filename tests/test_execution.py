"""The executors of :mod:`hera_sym.campaigns.execution` on a job of their own."""

from __future__ import annotations

import os
import re

from threadpoolctl import threadpool_info

from hera_sym.campaigns import execution


class BlasThreads:
    """A job whose tasks report their process and its BLAS thread counts."""

    preload = ("threadpoolctl",)
    key = "blas"

    def prepare(self):
        import scipy.linalg  # noqa: F401 -- loads scipy's own OpenBLAS after the worker started

    def run(self, sample):
        counts = [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]
        return {"index": sample["index"], "pid": os.getpid(), "blas_threads": counts}


class KillsItsWorker:
    """A job whose task 1 ends its worker process: a Dask cluster loses that task."""

    preload = ()
    key = "kills"

    def prepare(self):
        pass

    def run(self, sample):
        if sample["index"] == 1:
            os._exit(3)
        return {"index": sample["index"], "pid": os.getpid()}


def test_pool_workers_run_blas_on_one_thread():
    records = []
    execution.execute(BlasThreads(), [{"index": k} for k in range(6)], records.append,
                      workers=2)
    assert sorted(r["index"] for r in records) == list(range(6))
    assert all(r["pid"] != os.getpid() for r in records)  # the pool's, not this process
    # numpy's and scipy's OpenBLAS both (scipy's loaded by the job's preparation)
    assert all(len(r["blas_threads"]) >= 2 and set(r["blas_threads"]) == {1} for r in records)


def test_a_task_the_dask_cluster_loses_gets_no_record_and_is_named(tmp_path):
    """A task whose worker died on every try (KilledWorker) is the executor's loss, not the
    task's result: the others are recorded, the lost one has no record (a resume runs it
    again), and the error names it once the others have finished (before: it was recorded
    as a failed run, and a resume took it as done)."""
    import pytest

    dask = pytest.importorskip("dask")
    distributed = pytest.importorskip("distributed")
    records = []
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                     host="127.0.0.1", dashboard_address=None,
                                     worker_dashboard_address=None,
                                     local_directory=str(tmp_path)) as cluster:
        with pytest.raises(execution.WorkersLost) as err:
            execution.execute(KillsItsWorker(), [{"index": k} for k in range(4)],
                              records.append, scheduler=cluster.scheduler_address)
    # the task queued behind it on the same worker may be lost with it
    msg = str(err.value)
    named = re.search(r"lost (\d+) of its tasks \(task ([\d, ]+); KilledWorker", msg)
    assert named, msg
    lost = [int(i) for i in named.group(2).split(", ")]
    assert int(named.group(1)) == len(lost) and 1 in lost
    assert sorted([r["index"] for r in records] + lost) == [0, 1, 2, 3]
    assert "--resume" in msg and "\n" not in msg
