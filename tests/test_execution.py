"""The executors of :mod:`hera_sym.campaigns.execution` on a job of their own."""

from __future__ import annotations

import os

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

    def failed(self, sample, message):
        return {"index": sample["index"], "error": message}


def test_pool_workers_run_blas_on_one_thread():
    records = []
    execution.execute(BlasThreads(), [{"index": k} for k in range(6)], records.append,
                      workers=2)
    assert sorted(r["index"] for r in records) == list(range(6))
    assert all(r["pid"] != os.getpid() for r in records)  # the pool's, not this process
    # numpy's and scipy's OpenBLAS both (scipy's loaded by the job's preparation)
    assert all(len(r["blas_threads"]) >= 2 and set(r["blas_threads"]) == {1} for r in records)
