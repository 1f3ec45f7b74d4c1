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
* CasADi's own parallel map of the integrator over runs (``Function.map(n, "thread", 2)``:
  threads in C, no pickling) on the first chunk of the same runs, against one call per run
  and the same map on one thread; then the throughput a map executor could reach at best
  (the runs' integrations mapped, their trims, scans and observables in the parent) against
  the pool's.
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

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import report, verdict  # noqa: E402

from hera_sym.campaigns import montecarlo as mc  # noqa: E402
from hera_sym.campaigns.definition import load_campaign  # noqa: E402
from hera_sym.control.closed_loop import SETPOINTS  # noqa: E402
from hera_sym.control.parameters import CONTROLLER  # noqa: E402
from hera_sym.model.plant import PARAMS  # noqa: E402
from hera_sym.sim.simulator import RAMPS, SIM_PARAMS  # noqa: E402

TARGET_FULL_S = 20.0  # issue 16, target 4: the shipped 2900 runs on two cores


def _run(campaign, folder, **kw):
    shutil.rmtree(folder, ignore_errors=True)
    t0 = time.perf_counter()
    res = mc.run_campaign(campaign, folder, **kw)
    return time.perf_counter() - t0, res


def _chunks(camp, n):
    """The first integrator call of ``n`` campaign runs, as the simulator makes it: the
    start state of each run's trim and the parameters of a full chunk of output points
    (setpoints, controller, design, no ramps, the chunk's span)."""
    r = mc.runner(None)
    sim = r.sim
    c = sim.controller()
    p = r.ac.p_default
    x0s, pars = [], []
    for i in range(n):
        smp = mc.draw_sample(camp, i)
        h0, hf, m = smp["h_0_m"], smp["h_final_m"], smp["mass_kg"]
        v0 = camp.initial_speed_ratio * r.stall_speed(h0, m)
        vf = smp["speed_ratio_final"] * r.stall_speed(hf, m)
        x0, _ = sim.initial_state(v0, h0, m, c, p)
        x0s.append(np.asarray(x0, float))
        pars.append(SIM_PARAMS.pack({**SETPOINTS.unpack(SETPOINTS.pack({"h_c": hf, "V_c": vf})),
                                     **CONTROLLER.unpack(c), **PARAMS.unpack(p),
                                     **RAMPS.unpack(RAMPS.pack({})),
                                     "span": sim.m * camp.output_step_s}))
    return sim, np.array(x0s).T, np.array(pars).T


def thread_map_peer(camp, n, repeat, per_run_s, pool_rate):
    """CasADi's own parallel map of the integrator over runs (threads in C, no pickling)
    against one call per run, on the first chunk of ``n`` runs; then the campaign a map
    executor could fly at best: its runs' integrations mapped, their trims, scans and
    observables in this process (``per_run_s``: a whole run in process), against the pool's
    measured ``pool_rate`` [runs/s] (the full campaign's when it ran)."""
    sim, x0, par = _chunks(camp, n)
    one = sim.integrator  # CasADi's (the map is CasADi's)
    mapped = one.map(n, "thread", 2)

    def serial():
        return np.column_stack([np.array(one(x0=x0[:, k], p=par[:, k])["xf"])[:, -1]
                                for k in range(n)])

    def threads():
        return np.array(mapped(x0=x0, p=par)["xf"])[:, (sim.m - 1)::sim.m]

    in_turn = one.map(n)  # the same map on one thread: what the threads add
    # the direct CVODE driver on the same chunk (a run's calls also evaluate its outputs)
    own = sim._integrator(sim.m)

    def own_serial():
        return np.column_stack([own(x0=x0[:, k], p=par[:, k])[0][:, -1] for k in range(n)])

    same = np.array_equal(serial(), threads())
    t_one = statistics.median(_timed(serial) for _ in range(repeat))
    t_map = statistics.median(_timed(threads) for _ in range(repeat))
    t_turn = statistics.median(_timed(lambda: in_turn(x0=x0, p=par)) for _ in range(repeat))
    t_own = statistics.median(_timed(own_serial) for _ in range(repeat))
    report(f"integration of one {sim.m}-point chunk, {n} runs: thread map (2)", t_map,
           "one call per run", t_one, unit="s")
    report("  the same map on one thread", t_turn, "thread map (2)", t_map, unit="s")
    report(f"  one call per run, the runs' own integrator ({sim.driver} CVODE)", t_own,
           "thread map (2)", t_map, unit="s")
    rest = max(per_run_s - t_own / n, 0.0)  # a run's trim, scan and observables
    best = 1.0 / (rest + t_map / n)
    print(f"  thread map: the same final states bit for bit: {'yes' if same else 'NO'}; a run "
          f"{per_run_s * 1e3:.1f} ms in process, {t_own / n * 1e3:.1f} ms of it this chunk: "
          f"with every run's integration mapped at best {best:.0f} runs/s against the pool's "
          f"{pool_rate:.0f} runs/s: the {'thread map' if best > pool_rate else 'pool'} is "
          "faster", flush=True)


def _timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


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
        # the pool's rate the thread map is held against: the full campaign's (its workers'
        # start-up spread over 2900 runs, as a map executor would have none), else the
        # small campaign's
        pool_rate = n / statistics.median(times["pool"])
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
            pool_rate = s["runs"] / dt
        thread_map_peer(camp, n, repeat, statistics.median(per_run["in-process"]), pool_rate)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
