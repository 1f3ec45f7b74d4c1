"""Design-study throughput: designs per minute in one process, on a local pool of two workers
and on a Dask ``LocalCluster`` of two workers, where a design's time goes, and what the
incremental chain saves.

Run with ``.venv/bin/python benchmarks/bench_study.py`` or ``.venv/bin/python
benchmarks/run.py study``.

What is timed
-------------
* ``hera_study.runner.run_study`` of a four-design study (electric power scale 0.85, 1.0, 1.15,
  1.3; the committed gain grid, 10 x 9 points; 40 campaign runs) into a fresh folder,
  complete: every design's envelope, its envelope and gain tables, its closed loop, the
  TECS-flown and optimal missions, the campaign, the records and the files. A first run
  compiles each design's closed loop into the cache (its ``build`` stage is the first-time
  figure); the timed runs then find them compiled, as a study re-run or resumed does. The
  peer of the pool and of Dask is the one-process figure (``HERA_BENCH_STUDY_SERIAL=0``
  skips it).
* per stage, the median over the designs of the pool run (each design's own ``stage_s``).
* the same designs with another hydrogen share and the first run's tables: the tables are
  found by their key and reused (``tables_reused``), the rest runs again.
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

from hera_study.definition import load_study  # noqa: E402
from hera_study.runner import TABLES_DIR, run_study  # noqa: E402
from hera_sym.core.outputs import MANIFEST  # noqa: E402

STUDY = """
name = "bench-study"
[variables]
electric_power_scale = { low = 0.85, high = 1.3, levels = [0.85, 1.0, 1.15, 1.3] }
[chain]
campaign_runs = 40
"""
SHARE = '\n[fixed]\nhydrogen_share = 0.12\n'


def _run(study, out, **kw):
    t0 = time.perf_counter()
    res = run_study(study, out, **kw)
    return time.perf_counter() - t0, res


def _per_minute(n, seconds):
    return 60.0 * n / seconds


def main():
    tmp = Path(tempfile.mkdtemp(prefix="hera-bench-study-"))
    try:
        path = tmp / "study.toml"
        path.write_text(STUDY)
        study = load_study(path)
        n = len(study.designs)
        first_s, first = _run(study, tmp / "first", workers=2)
        builds = [d["wall_time_s"] for d in first["designs"]]
        print(f"first run (compiles each design's closed loop): {first_s:.1f} s for {n} "
              f"designs, {_per_minute(n, first_s):.2f} designs/min on 2 workers; a design "
              f"{statistics.median(builds):.1f} s (median)", flush=True)
        figures = {}
        if os.environ.get("HERA_BENCH_STUDY_SERIAL", "1") != "0":
            figures["in-process"] = _run(study, tmp / "serial", workers=1)
        figures["pool"] = _run(study, tmp / "pool", workers=2)
        try:
            from distributed import LocalCluster

            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                              host="127.0.0.1", dashboard_address=None,
                              worker_dashboard_address=None) as cluster:
                figures["dask"] = _run(study, tmp / "dask", scheduler=cluster.scheduler_address)
        except ImportError:
            print("dask: not installed (the mc extra)")
        peer = figures.get("in-process", (None,))[0]
        for name, (sec, _) in figures.items():
            line = f"  {name:<11} {sec:7.1f} s  {_per_minute(n, sec):5.2f} designs/min"
            if peer and name != "in-process":
                line += f"   | in-process {peer:.1f} s   ratio {peer / sec:.2f}x"
            print(line, flush=True)
        stages = {}
        for d in figures["pool"][1]["designs"]:
            for k, v in (d.get("stage_s") or {}).items():
                stages.setdefault(k, []).append(v)
        res = figures["pool"][1]
        recs = {d["index"]: d for d in res["designs"]}
        print("per design (pool, median over the designs): " + ", ".join(
            f"{k} {statistics.median(v):.2f} s" for k, v in stages.items()), flush=True)
        wall = statistics.median(d["wall_time_s"] for d in recs.values())
        print(f"  a design: {wall:.1f} s (median)", flush=True)
        # the incremental chain: another hydrogen share, the tables found and reused
        share = load_study(_write(tmp / "share.toml", STUDY + SHARE))
        out = tmp / "share"
        out.mkdir()
        shutil.copytree(tmp / "pool" / TABLES_DIR, out / TABLES_DIR)
        shutil.copy(tmp / "pool" / MANIFEST, out / MANIFEST)  # a study's folder, as it says
        sec, again = _run(share, out, workers=2)
        reused = [d["stage_s"].get("tables_reused") for d in again["designs"]
                  if d.get("stage_s")]
        print(f"  another hydrogen share, tables reused: {sec:.1f} s "
              f"({_per_minute(n, sec):.2f} designs/min; tables found in "
              f"{statistics.median(r for r in reused if r is not None) * 1e3:.0f} ms)   | "
              f"tables made: {figures['pool'][0]:.1f} s   ratio "
              f"{figures['pool'][0] / sec:.2f}x", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _write(path, text):
    path.write_text(text)
    return path


if __name__ == "__main__":
    main()
