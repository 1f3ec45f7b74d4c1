"""Monte Carlo throughput: runs per second in one process, on a local pool of two workers and
on a Dask ``LocalCluster`` of two workers (loopback), then the full shipped campaign.

Run with ``.venv/bin/python benchmarks/bench_mc.py`` or ``.venv/bin/python benchmarks/run.py
mc``.

What is timed
-------------
* ``hera_sym.campaigns.montecarlo.run_campaign`` of the first ``HERA_BENCH_MC_RUNS`` (default 200)
runs
  of the shipped ``stall-protection`` campaign into a fresh folder, complete: loading the
  aircraft, starting the workers (each builds or loads the compiled simulator once), every run
  (trim, integration, observables), the appended records, the statistics and the files.
  Median over ``HERA_BENCH_REPEAT`` (default 3) repeats, the three executors interleaved so a
  neighbour's load hits them alike. The peer of the pool and of Dask is the one-process figure.
* the steady-state time per run as the workers measured it (``wall_time_s`` of the records).
* the full campaign (2900 runs) on the default local pool (one worker per core), once, against
  the 20 s target (``HERA_BENCH_MC_FULL=0`` skips it).

The machine is shared: its two cores are also used by other jobs, so two workers do not always
give twice the throughput of one; the figures say what they got.
"""

from __future__ import annotations

import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import report, verdict  # noqa: E402

from hera_sym.campaigns import montecarlo as mc  # noqa: E402
from hera_sym.campaigns.definition import load_campaign  # noqa: E402

TARGET_FULL_S = 20.0  # issue 16, target 4: the shipped 2900 runs on two cores


def _run(campaign, folder, **kw):
    shutil.rmtree(folder, ignore_errors=True)
    t0 = time.perf_counter()
    res = mc.run_campaign(campaign, folder, **kw)
    return time.perf_counter() - t0, res


def main():
    n = int(os.environ.get("HERA_BENCH_MC_RUNS", "200"))
    repeat = int(os.environ.get("HERA_BENCH_REPEAT", "3"))
    full = os.environ.get("HERA_BENCH_MC_FULL", "1") != "0"
    camp = load_campaign()
    small = camp.with_overrides(runs=n)
    tmp = Path(tempfile.mkdtemp(prefix="hera-bench-mc-"))
    try:
        try:
            from distributed import LocalCluster
        except ImportError:
            LocalCluster = None
            print("  (dask/distributed not installed: pip install 'hera[mc]'; Dask skipped)")
        cluster = None
        if LocalCluster is not None:
            cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=None,
                                   worker_dashboard_address=None, silence_logs=40)
        mc.runner(None)  # this process's simulator, built before the in-process figure
        times = {"in-process": [], "pool": [], "dask": []}
        per_run = {k: [] for k in times}
        ref = None
        for _ in range(repeat):
            for key, kw in (("in-process", {"workers": 1}), ("pool", {"workers": 2}),
                            ("dask", {"scheduler": cluster.scheduler_address}
                             if cluster else None)):
                if kw is None:
                    continue
                dt, res = _run(small, tmp / key, **kw)
                times[key].append(dt)
                per_run[key].append(statistics.mean(r["wall_time_s"] for r in res.records))
                obs = [r["observables"] for r in res.records]
                if ref is None:
                    ref = obs
                elif obs != ref:
                    raise SystemExit(f"{key}: records differ from the in-process ones")
        if cluster is not None:
            cluster.close()
        one = statistics.median(times["in-process"])
        print(f"  {n} runs of {camp.name}, median of {repeat}; records equal across "
              "executors: yes")
        report(f"1 worker (in process): {n / one:.1f} runs/s", one, unit="s")
        for key, label in (("pool", "local pool, 2 workers"), ("dask", "Dask LocalCluster, 2")):
            if times[key]:
                t = statistics.median(times[key])
                report(f"{label}: {n / t:.1f} runs/s", t, "1 worker", one, unit="s")
        for key in times:
            if per_run[key]:
                report(f"  time per run inside a worker ({key})",
                       statistics.median(per_run[key]), unit="ms")
        if full:
            workers = mc.default_workers()
            dt, res = _run(camp, tmp / "full", workers=workers)
            s = res.statistics
            report(f"full campaign: {s['runs']} runs, {workers} workers, "
                   f"{s['runs'] / dt:.1f} runs/s", dt, unit="s")
            verdict(f"{s['runs']}-run campaign wall time", dt, TARGET_FULL_S, unit="s")
            for k in mc.OBSERVED:
                d = s[k]
                print(f"  {k:20} mean {d['mean']:.4f} std {d['std']:.4f} P1 {d['p1']:.4f} "
                      f"min {d['min']:.4f} max {d['max']:.4f}")
            print(f"  failed {s['failed']}, unsettled {s['unsettled']}, below V_S "
                  f"{s['below_stall']}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
