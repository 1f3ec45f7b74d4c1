"""FMU export (``hera-sym fmu``): export time, and the FMU's simulation speed in FMPy against
``hera-sym sim`` for the same scenario.

Each figure is a median over repeats next to a peer measured in the same run; ``ratio`` is
peer time / hera time (above 1: hera's side is faster). Run with
``.venv/bin/python benchmarks/bench_fmu.py`` or ``.venv/bin/python benchmarks/run.py fmu``.

What is timed
-------------
* the export: :func:`hera_sym.export.fmu.export_fmu` of the closed loop and of the plant (model
  functions, CasADi C code generation, model description, the system C compiler, the zip),
  with its code-generation and compile parts; peer: a warm rebuild of the closed loop and its
  CVODES simulator (``ClosedLoop`` + ``Simulator``), what ``hera-sym sim`` builds before it runs.
* each scenario (``decoupling-altitude``, ``climb-stall-protection``): ``Simulator.run``
  (initial trim, CVODES, outputs, checks) against FMPy's ``simulate_fmu`` with CVode on the
  closed-loop FMU (extracted once), started from hera's initial state with hera's setpoint
  schedule as FMU inputs (``hera_sym.export.fmu.replay_inputs``), the same output interval and
  ``relative_tolerance`` 1e-8; the largest altitude and speed differences are printed.
* one right-hand side: ``fmi2SetContinuousStates`` + ``fmi2GetDerivatives`` through ctypes
  against a call of the CasADi function ``closed_loop.f`` from Python (both numeric, one state).

``HERA_BENCH_REPEAT`` (default 5) sets the repeats of the runs; the export is repeated 3 times.
"""

from __future__ import annotations

import ctypes
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from timing import median_time, report  # noqa: E402

from hera_sym.control.closed_loop import CL_STATES, SETPOINTS, ClosedLoop  # noqa: E402
from hera_sym.export import fmu  # noqa: E402
from hera_sym.model.plant import Aircraft  # noqa: E402
from hera_sym.sim.scenarios import load_scenario  # noqa: E402
from hera_sym.sim.simulator import Simulator, simulator  # noqa: E402

REPEAT = int(os.environ.get("HERA_BENCH_REPEAT", "5"))
EXPORT_REPEAT = 3
SCENARIOS = ("decoupling-altitude", "climb-stall-protection")
RTOL = 1e-8


def _export_figures(ac, folder):
    parts = {}
    for what in fmu.WHATS:
        runs = [fmu.export_fmu(ac, what, folder / f"{what}.fmu") for _ in range(EXPORT_REPEAT)]
        parts[what] = runs[-1]
        total = statistics.median(r.total_time_s for r in runs)
        codegen = statistics.median(r.codegen_time_s for r in runs)
        compile_s = statistics.median(r.compile_time_s for r in runs)
        rebuild = median_time(lambda: Simulator(ClosedLoop(ac)), repeat=EXPORT_REPEAT)
        report(f"export {what} FMU (total)", total, "closed loop + simulator rebuild",
               rebuild, unit="s")
        print(f"    code generation {codegen:.2f} s, C compiler {compile_s:.2f} s, "
              f"{runs[-1].size_bytes / 1e6:.2f} MB", flush=True)
    return parts


def _scenario_figures(ac, path, folder):
    from fmpy import extract, simulate_fmu

    unzipped = extract(str(path), unzipdir=folder / "closed-loop")
    sim = simulator(ac)
    c = sim.controller()
    for name in SCENARIOS:
        scenario = load_scenario(name)
        res = sim.run(scenario, c)
        start, inputs = fmu.replay_inputs(res)
        step = float(res.t[1] - res.t[0])

        def run_fmu(res=res, start=start, inputs=inputs, step=step):
            return simulate_fmu(unzipped, stop_time=float(res.t[-1]), solver="CVode",
                                relative_tolerance=RTOL, output_interval=step,
                                start_values=start, input=inputs, output=["h", "V"])

        t_hera = median_time(lambda scenario=scenario: sim.run(scenario, c), repeat=REPEAT)
        t_fmu = median_time(run_fmu, repeat=max(1, REPEAT // 2))
        out = run_fmu()
        dh = np.max(np.abs(np.interp(res.t, out["time"], out["h"]) - res.y["h"]))
        dv = np.max(np.abs(np.interp(res.t, out["time"], out["V"]) - res.y["V"]))
        report(f"hera-sym sim {name} ({res.t[-1]:.0f} s simulated)", t_hera,
               "FMPy CVode on the FMU", t_fmu)
        print(f"    FMU vs hera-sym sim: max |dh| {dh:.3g} m, max |dV| {dv:.3g} m/s "
              f"(issue tolerances 1 m, 0.1 m/s)", flush=True)
    return unzipped


def _rhs_figure(ac, unzipped):
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Model

    md = read_model_description(unzipped)
    m = FMU2Model(guid=md.guid, unzipDirectory=unzipped,
                  modelIdentifier=md.modelExchange.modelIdentifier, instanceName="bench")
    m.instantiate()
    try:
        m.setupExperiment(startTime=0.0)
        m.enterInitializationMode()
        m.exitInitializationMode()
        m.enterContinuousTimeMode()
        nx = len(CL_STATES)
        x, dx = np.zeros(nx), np.zeros(nx)
        px = x.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        pdx = dx.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        m.getContinuousStates(px, nx)

        def fmu_rhs():
            m.setContinuousStates(px, nx)
            m.getDerivatives(pdx, nx)

        cl = ClosedLoop(ac)
        c, p = cl.controller_defaults(), cl.params.defaults
        r = SETPOINTS.pack({"h_c": 3000.0, "V_c": 120.0})
        xc = x.copy()
        t_fmu = median_time(fmu_rhs, repeat=7, number=2000)
        t_ca = median_time(lambda: cl.f(xc, r, c, p), repeat=7, number=2000)
        report("one right-hand side, FMU through ctypes", t_fmu,
               "casadi.Function call from Python", t_ca, unit="us")
    finally:
        m.terminate()
        m.freeInstance()


def main():
    ac = Aircraft.load()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hera-bench-fmu-") as tmp:
        tmp = Path(tmp)
        exports = _export_figures(ac, tmp)
        unzipped = _scenario_figures(ac, exports["closed-loop"].path, tmp)
        _rhs_figure(ac, unzipped)
    print(f"  (bench_fmu took {time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
