"""Executors of independent tasks: in process, a local process pool, or a Dask cluster
(numeric driver; the Monte Carlo campaigns and the design studies run on it).

A *job* is a small picklable object describing what every task shares, with

* ``job.prepare()`` -- build what a process needs once (a simulator, an aircraft); called at a
  pool worker's start and before the first task in process;
* ``job.run(sample)`` -- execute one task (a dict with an ``index``) and return its record;
  a task's own failures are the record's business, never an exception;
* ``job.preload`` -- the modules a forkserver imports once for all workers;
* ``job.key`` -- a short name for Dask task keys (``hera-<key>-...``).

:func:`execute` calls ``on_record(record)`` in the parent as each task finishes. Tasks are
drawn from the iterator only when a worker is about to need one, and at most
:data:`IN_FLIGHT_PER_WORKER` per worker are queued, so an interrupt is prompt and stops the
workers (:func:`stop_pool`); a pool whose workers keep dying stops at its
:data:`MAX_POOL_RESTARTS`-th loss with :class:`WorkersLost`, the finished records kept; a task
a Dask cluster loses (its worker died on every retry: ``KilledWorker``) gets no record, and
:class:`WorkersLost` names it once the others have finished (a resume runs it again).
Workers end with the command's process (:func:`hera_sym.core.workers.start_worker`).
"""

from __future__ import annotations

import hashlib
import multiprocessing as mp
import os
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from threadpoolctl import threadpool_limits

from hera_sym.core.errors import HeraError
from hera_sym.core.workers import start_worker

MAX_POOL_RESTARTS = 3  # the local pool stops at its third dead worker
IN_FLIGHT_PER_WORKER = 4  # tasks queued per worker (bounded, so an interrupt is prompt)
MANAGER_JOIN_S = 10.0  # [s] at most, for the pool's manager thread to end after the kill


class ExecutionError(HeraError):
    """The tasks cannot be executed (bad worker count, no scheduler)."""


class WorkersLost(ExecutionError):
    """The local pool's workers kept dying; the finished records are kept."""


def default_workers():
    """Worker processes of the local pool: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def run_task(job, sample):
    """What a worker executes: one task of ``job`` (module level, so pools can pickle it)."""
    return job.run(sample)


_WORKER_BLAS = []  # the pool worker's BLAS thread limit, held for the worker's life


def _init_worker(job, parent):
    """Process-pool initializer: Ctrl-C is the parent's business, the worker ends with the
    command's process ``parent``; BLAS runs on one thread (a worker runs one task at a time
    on one core: OpenBLAS's idle threads spin and took the other worker's core, 600 runs of
    the shipped campaign 4.97 s instead of 4.56 s); then the job's preparation."""
    start_worker(parent)
    _WORKER_BLAS.append(threadpool_limits(limits=1, user_api="blas"))
    job.prepare()
    # again for the BLAS libraries the preparation loaded (scipy bundles its own OpenBLAS):
    # a limit applies to the libraries loaded when it is set
    _WORKER_BLAS.append(threadpool_limits(limits=1, user_api="blas"))


def execute(job, samples, on_record, workers=None, scheduler=None, count=None):
    """Run every task of ``samples`` with ``job`` and call ``on_record(record)`` as each
    finishes (in completion order).

    ``samples`` may be a generator (``count``: how many there are when it has no length).
    ``scheduler`` (a Dask address) selects the Dask executor; otherwise ``workers`` processes
    (default :func:`default_workers`; 1 runs in this process).
    """
    count = len(samples) if count is None else int(count)
    todo = _Queue(samples)
    if scheduler is not None:
        return _execute_dask(job, todo, on_record, scheduler)
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise ExecutionError(f"workers: {workers}, expected at least 1")
    if workers == 1 or count <= 1:
        job.prepare()
        while todo:
            on_record(job.run(todo.popleft()))
        return
    _execute_pool(job, todo, on_record, min(workers, count))


class _Queue:
    """The tasks still to run: those put back (a lost pool's) first, then the rest of the
    iterator, drawn one at a time."""

    def __init__(self, samples):
        self._back, self._it, self._next = deque(), iter(samples), None

    def __bool__(self):
        if self._back or self._next is not None:
            return True
        self._next = next(self._it, None)
        return self._next is not None

    def popleft(self):
        if self._back:
            return self._back.popleft()
        if not self:
            raise IndexError("no task left")
        s, self._next = self._next, None
        return s

    def appendleft(self, s):
        self._back.appendleft(s)


def _context(preload):
    try:
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(list(preload))
    except ValueError:
        ctx = mp.get_context("spawn")
    return ctx


def stop_pool(ex):
    """Cancel what is queued and end the workers now (interrupt or error), then wait for the
    pool's manager thread to notice and close its wake-up pipe: exiting while it is closing
    it lets the interpreter's exit hook write into the closed pipe (CPython 3.11: "OSError:
    Bad file descriptor" and a traceback after the one-line interrupt)."""
    procs = list((getattr(ex, "_processes", None) or {}).values())  # 3.11: no kill_workers
    manager = getattr(ex, "_executor_manager_thread", None)
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.kill()
    if manager is not None and manager.is_alive():
        manager.join(MANAGER_JOIN_S)


def _execute_pool(job, todo, on_record, workers):
    restarts = 0
    ctx = _context(job.preload)
    while todo:
        ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(job, os.getpid()))
        inflight = {}
        broken = False
        try:
            while todo or inflight:
                while todo and len(inflight) < IN_FLIGHT_PER_WORKER * workers and not broken:
                    s = todo.popleft()
                    try:
                        inflight[ex.submit(run_task, job, s)] = s
                    except BrokenProcessPool:
                        todo.appendleft(s)
                        broken = True
                if not inflight:
                    break
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                for f in sorted(done, key=lambda f: inflight[f]["index"]):
                    s = inflight.pop(f)
                    try:
                        rec = f.result()
                    except BrokenProcessPool:
                        todo.appendleft(s)
                        broken = True
                        continue
                    on_record(rec)
                if broken:
                    for f, s in inflight.items():
                        if f.done() and not f.cancelled() and f.exception() is None:
                            on_record(f.result())
                        else:
                            todo.appendleft(s)
                    inflight.clear()
                    break
        except BaseException:
            stop_pool(ex)
            raise
        if broken:
            stop_pool(ex)
            restarts += 1
            if restarts >= MAX_POOL_RESTARTS:
                raise WorkersLost(f"worker processes died {restarts} times; the finished "
                                  "records are kept, rerun with --resume")
        else:
            ex.shutdown(wait=True)


def _execute_dask(job, todo, on_record, scheduler):
    try:
        from distributed import Client, as_completed  # optional: the mc extra
    except ImportError:
        raise ExecutionError("--scheduler needs Dask: pip install 'hera-sym[mc]' (dask and "
                             "distributed)") from None
    try:
        client = Client(scheduler, timeout="20s", set_as_default=False)
    except (OSError, TimeoutError) as err:
        raise ExecutionError(f"--scheduler {scheduler}: cannot connect ({err})") from None
    inflight = {}
    try:
        width = IN_FLIGHT_PER_WORKER * max(1, sum(client.nthreads().values()))
        token = hashlib.sha256(repr((job, time.time_ns())).encode()).hexdigest()[:12]

        def submit():
            s = todo.popleft()
            f = client.submit(run_task, job, s, pure=False,
                              key=f"hera-{job.key}-{token}-{s['index']}")
            inflight[f.key] = s
            return f

        first = []
        while todo and len(first) < width:
            first.append(submit())
        queue = as_completed(first, loop=client.loop)
        lost = []  # tasks the cluster lost: no record (not the task's failure), named at the end
        for f in queue:
            s = inflight.pop(f.key)
            try:
                rec = f.result()
            except Exception as err:  # noqa: BLE001 -- e.g. KilledWorker after its retries
                text = str(err).splitlines()[0][:200] if str(err) else ""
                lost.append((s["index"], f"{type(err).__name__}: {text}"))
            else:
                on_record(rec)
            f.release()
            if todo:
                queue.add(submit())
    except BaseException:
        try:
            client.cancel(list(inflight))
        finally:
            client.close()
        raise
    client.close()
    if lost:
        tasks = ", ".join(str(i) for i, _ in sorted(lost)[:10]) + (", ..." if len(lost) > 10
                                                                   else "")
        raise WorkersLost(f"the Dask cluster lost {len(lost)} of its tasks (task {tasks}; "
                          f"{lost[0][1]}); the finished records are kept: rerun with --resume "
                          "to run the lost ones")

