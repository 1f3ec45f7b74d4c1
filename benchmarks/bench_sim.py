"""Closed-loop simulation speed: the one-time build, then ``mission`` and every other scenario.

Each figure is a median over repeats next to peers measured in the same run; ``ratio`` is peer
time / hera time for the same simulated time (above 1: hera is faster), so it is also the ratio
per simulated second. Run with ``.venv/bin/python benchmarks/bench_sim.py`` or
``.venv/bin/python benchmarks/run.py sim``.

What is timed
-------------
* ``Aircraft.load()`` on its own (excluded from the build figure).
* the build: ``hera_sym.sim.simulator.simulator(ac)`` in a fresh process, as a user's build
  runs (closed loop from the envelope and gain tables + the CVODE simulator; timed inside
  that process, after its imports and ``Aircraft.load``), median of three, with the compiled
  closed loop cached and, the first build on a machine, on an empty cache; then the first
  ``mission`` run in this process, which pays the integrator's lazy set-up; a rebuild in
  this process (``ClosedLoop`` + ``Simulator`` again) as a median.
* each run: ``Simulator.run`` complete (initial trim, integration, output evaluation, checks),
  the figure ``SimulationResult.wall_time_s`` also reports. The simulator's integrator is
  SUNDIALS' CVODE on the compiled closed loop (``hera_sym.sim.cvode``); the mission is also
  flown by CasADi's CVODES integrator on the same compiled functions (``driver="casadi"``),
  the driver's peer.
* the floor of each run: the integrator's own counts of right-hand sides and Jacobians and the
  output points (the outputs, ``sim_y``, at every point, and the table queries, ``sim_q``, at
  the points where the driver tested them, once a step), times the cost of one of each
  (each function called through its pointer in
  a C loop, ``unit_cost.c``, as the CVODE driver calls it, at 100 of the run's own output
  points; also printed at its first point repeated, which flatters the cost with a warm cache
  and predicted branches, and through a CasADi map of 100, as this benchmark timed them
  before, which adds CasADi's dispatch of each column), against the run with every output, in
  five rounds that time the run and then its unit costs (each ratio's two figures under the
  same load; the median ratio is the verdict's); and
  where a trajectory run goes (medians): the driver's calls (or CasADi's integrator and the
  output maps), the start (the trim and the bumpless start, timed inside the run) and the
  rest (Python); the driver's time beyond its evaluations is CVODE's own work and the calls
  around them, and an unmet ratio target is named by what stops it.
* a short run given no controller parameters (the dataset's ``controller.toml``, read once
  and then again only when it changes) next to the same run given them.

Peers
-----
* scipy ``solve_ivp`` (LSODA and BDF, ``rtol``/``atol`` = hera's CVODES tolerances) on the same
  closed-loop right-hand side: per phase a ``casadi.Function`` of (t, x) with the setpoints,
  controller and plant parameters fixed as constants, and its exact Jacobian (``jac``, also
  from CasADi). The phase sequence is hera's own: the run is replayed with the setpoints and
  switch times of hera's result (``res.setpoints`` / ``res.phase``), from hera's initial state,
  with ``t_eval`` on hera's output grid. scipy evaluates no outputs and no checks, so the
  comparison favours scipy. The final states are compared for sanity.
* JSBSim (PyPI ``jsbsim``) flying its ``DHC6`` (Twin Otter, a regional turboprop) at its
  default 120 Hz for the same simulated time: trimmed level flight at 3000 m and 140 kt true
  airspeed (JSBSim's longitudinal trim), flown closed loop by a wings leveler (bank and roll
  rate to aileron) and an altitude hold (altitude error, climb rate and pitch rate to elevator),
  written as a JSBSim ``<system>`` added to a copy of the model so it runs in JSBSim's own C++
  at every step; throttle at its trim value. Python calls ``fdm.run()`` once per step.
  Skipped (with a note) if ``jsbsim`` is not installed.

``HERA_BENCH_REPEAT`` (default 5) sets the repeats of hera's runs; hera and its peers are
timed in :data:`PEER_REPEAT` rounds (:func:`peer_rounds`: hera's median, then one run of each
peer), each ratio the median of the rounds' ratios, so that the load of this shared machine,
which drifts within a minute, is the same on both sides of each; every peer's figure is the
median of its :data:`PEER_REPEAT` runs (a single run of a short scenario's peer differed by
up to 2.5x between two runs of this benchmark on this shared machine).
"""

from __future__ import annotations

import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import c_calls  # noqa: E402
from timing import median_time, report, verdict  # noqa: E402

from hera_sym.control.closed_loop import CL_STATES, ClosedLoop  # noqa: E402
from hera_sym.core.buffered import Buffered  # noqa: E402
from hera_sym.model.plant import Aircraft  # noqa: E402
from hera_sym.sim.scenarios import load_scenario, shipped_scenarios  # noqa: E402
from hera_sym.sim.simulator import (  # noqa: E402
    RAMPS,
    Simulator,
    sim_params,
    simulator,
)

REPEAT = int(os.environ.get("HERA_BENCH_REPEAT", "5"))
DEFAULTS_SCENARIO = "decoupling-altitude"  # a short run, timed again with no c given
MISSION_TARGET_S = 0.040  # the mission's trajectory after the build
BUILD_TARGET_S = 3.0  # the first build on a machine (empty cache)
WARM_BUILD_TARGET_S = 0.2  # a build with the compiled closed loop cached
RATIO_TARGET = 20.0  # scipy BDF and LSODA on the same right-hand side, every scenario
JSBSIM_TARGET = 100.0  # JSBSim DHC6 on the mission
UNIT_BATCH = 100  # evaluations per timed call of a unit cost
FLOOR_TARGET = 1.5  # a run within this factor of its evaluation counts x their unit costs
PEER_REPEAT = 3  # rounds of hera and each peer on each scenario (medians: figures)
FLOOR_ROUNDS = 5  # rounds of a run and its unit costs timed in turn (the floor's ratio)
JSB_ALTITUDE_M, JSB_SPEED_KT = 3000.0, 140.0


def _timed_once(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


# -- scipy peer ---------------------------------------------------------------------------
class ScipyReplay:
    """hera's run replayed with scipy ``solve_ivp``: same right-hand side, setpoints, switch
    times, initial state, tolerances and output grid."""

    def __init__(self, sim, res, c, p):
        cl = sim.cl
        self.tol = (float(sim.options.get("reltol", 1e-7)), float(sim.options.get("abstol", 1e-6)))
        t_sym, x = ca.SX.sym("t"), ca.SX.sym("x", cl.x_sym.numel())
        xdot = ca.Function("cl_xdot", [cl.x_sym, cl.r_sym, cl.c_sym, cl.p_sym], [cl.xdot_sym])
        # segments: hera keeps the last point of phase k at the switch time t_s and integrates
        # phase k + 1 from there
        switch = np.nonzero(np.diff(res.phase) != 0)[0]
        starts = np.concatenate([[0], switch])
        ends = np.concatenate([switch, [res.t.size - 1]])
        self.segments = []
        for i0, i1 in zip(starts, ends, strict=True):
            r = res.setpoints[i1]
            e = xdot(x, ca.DM(r), ca.DM(c), ca.DM(p))  # numbers fixed: constants in the graph
            f = ca.Function("rhs", [t_sym, x], [e])
            jac = ca.Function("rhs_jac", [t_sym, x], [ca.densify(ca.jacobian(e, x))])
            self.segments.append((float(res.t[i0]), float(res.t[i1]), res.t[i0:i1 + 1], f, jac))
        self.x0 = np.asarray(res.x[0], float)
        self.t_end = float(res.t[-1])

    def run(self, method):
        from scipy.integrate import solve_ivp

        x, xs, nfev, njev = self.x0, [], 0, 0
        rtol, atol = self.tol
        for t0, t1, grid, f, jac in self.segments:
            if t1 <= t0:
                continue
            sol = solve_ivp(lambda t, y, f=f: np.array(f(t, y)).ravel(), (t0, t1), x,
                            method=method, t_eval=grid, rtol=rtol, atol=atol,
                            jac=lambda t, y, jac=jac: np.array(jac(t, y)))
            if not sol.success:
                raise RuntimeError(f"solve_ivp {method} failed at t = {sol.t[-1]:.1f} s: "
                                   f"{sol.message}")
            x = sol.y[:, -1]
            xs.append(sol.y)
            nfev, njev = nfev + sol.nfev, njev + sol.njev
        return x, nfev, njev


def peer_rounds(hera, peers, rounds=PEER_REPEAT):
    """hera's run against its peers in :data:`PEER_REPEAT` rounds, each hera's median of
    :data:`REPEAT` runs (``hera()``) and then one run of each peer (``peers``: {name: a call
    returning its wall time [s]}), so that each round's ratio is taken under one load of this
    shared machine. Returns (hera's median over the rounds [s], {peer: median time [s]},
    {peer: median of the rounds' ratios, peer time / hera time})."""
    hs, times, ratios = [], {k: [] for k in peers}, {k: [] for k in peers}
    for _ in range(rounds):
        h = median_time(hera, repeat=REPEAT)
        hs.append(h)
        for k, run in peers.items():
            t = run()
            times[k].append(t)
            ratios[k].append(t / h)
    med = statistics.median
    return (med(hs), {k: med(v) for k, v in times.items()},
            {k: med(v) for k, v in ratios.items()})


def _state_gap(x_ref, x):
    """|dh| [m], |dV| [m/s], |dx_E| [m] between two closed-loop states."""
    i = CL_STATES.index

    def hv(z):
        return -z[i("z_E")], float(np.hypot(z[i("u")], z[i("w")])), z[i("x_E")]

    a, b = hv(x_ref), hv(x)
    return tuple(abs(float(u) - float(v)) for u, v in zip(a, b, strict=True))


# -- JSBSim peer --------------------------------------------------------------------------
HOLD_XML = """<?xml version="1.0"?>
<system name="bench-hold">
  <property value="0">bench/h0-ft</property>
  <property value="0">bench/engage</property>
  <channel name="bench wings leveler and altitude hold">
    <summer name="bench/h-err-ft">
      <input>position/h-sl-ft</input> <input>-bench/h0-ft</input>
    </summer>
    <fcs_function name="bench/elevator">
      <function><product><property>bench/engage</property><sum>
        <product><value>0.001</value><property>bench/h-err-ft</property></product>
        <product><value>0.005</value><property>velocities/h-dot-fps</property></product>
        <product><value>0.5</value><property>velocities/q-rad_sec</property></product>
      </sum></product></function>
      <clipto><min>-1</min><max>1</max></clipto>
      <output>fcs/elevator-cmd-norm</output>
    </fcs_function>
    <fcs_function name="bench/aileron">
      <function><product><property>bench/engage</property><sum>
        <product><value>-1.0</value><property>attitude/phi-rad</property></product>
        <product><value>-0.3</value><property>velocities/p-rad_sec</property></product>
      </sum></product></function>
      <clipto><min>-1</min><max>1</max></clipto>
      <output>fcs/aileron-cmd-norm</output>
    </fcs_function>
  </channel>
</system>
"""


class JsbsimPeer:
    """JSBSim's DHC6 with the hold system above, in a temporary copy of its data folder."""

    def __init__(self, jsbsim):
        self.jsbsim = jsbsim
        jsbsim.FGJSBBase().debug_lvl = 0  # no banner
        src = Path(jsbsim.get_default_root_dir())
        self.root = Path(tempfile.mkdtemp(prefix="hera_bench_jsbsim_"))
        shutil.copytree(src / "aircraft" / "DHC6", self.root / "aircraft" / "DHC6")
        for sub in ("engine", "systems"):
            if (src / sub).is_dir():
                shutil.copytree(src / sub, self.root / sub)
        model = self.root / "aircraft" / "DHC6"
        (model / "Systems" / "bench_hold.xml").write_text(HOLD_XML)
        xml = (model / "DHC6.xml").read_text()
        anchor = '<system file="Flaps.xml"/>'
        if anchor not in xml:
            raise RuntimeError("DHC6.xml has no Flaps system to anchor the hold system")
        (model / "DHC6.xml").write_text(
            xml.replace(anchor, anchor + '\n    <system file="bench_hold.xml"/>'))

    def close(self):
        shutil.rmtree(self.root, ignore_errors=True)

    def trimmed(self):
        fdm = self.jsbsim.FGFDMExec(str(self.root))
        fdm.set_debug_level(0)
        fdm.load_model("DHC6")
        h_ft = JSB_ALTITUDE_M / 0.3048
        fdm["ic/h-sl-ft"] = h_ft
        fdm["ic/vt-kts"] = JSB_SPEED_KT
        fdm["ic/gamma-deg"] = 0.0
        fdm["bench/h0-ft"] = h_ft
        for i in range(2):
            fdm[f"fcs/mixture-cmd-norm[{i}]"] = 1.0
            fdm[f"fcs/throttle-cmd-norm[{i}]"] = 0.6
        fdm["propulsion/set-running"] = -1
        fdm.run_ic()
        fdm["simulation/do_simple_trim"] = 0  # longitudinal trim
        fdm["bench/engage"] = 1.0
        return fdm

    def fly(self, duration_s):
        """Wall time [s] of stepping a trimmed DHC6 for ``duration_s`` (trim excluded), and
        the aircraft's state at the end."""
        fdm = self.trimmed()
        n = int(round(duration_s / fdm.get_delta_t()))
        run = fdm.run
        t0 = time.perf_counter()
        for _ in range(n):
            run()
        wall = time.perf_counter() - t0
        state = {"t": fdm.get_sim_time(), "h": fdm["position/h-sl-ft"] * 0.3048,
                 "V": fdm["velocities/vt-fps"] * 0.3048, "phi": fdm["attitude/phi-deg"],
                 "rate": 1.0 / fdm.get_delta_t()}
        return wall, state


# -- the benchmark ------------------------------------------------------------------------
# a user's build happens in a fresh process: the figures are timed inside one (its imports and
# Aircraft.load before the clock), not in this process, whose earlier benchmarks weigh on it
_FRESH_BUILD = ("import time\n"
                "from hera_sym.model.plant import Aircraft\n"
                "from hera_sym.sim.simulator import simulator\n"
                "ac = Aircraft.load()\n"
                "t = time.perf_counter()\n"
                "simulator(ac)\n"
                "print(time.perf_counter() - t)\n")


def _fresh_build(cache=None):
    """Seconds a fresh process takes to build the simulator (``HERA_CACHE=cache`` when given:
    an empty cache is a first build on a machine)."""
    env = dict(os.environ)
    if cache is not None:
        env["HERA_CACHE"] = cache  # hera_sym.core.cbuild.cache_dir: tables and the C
    out = subprocess.run([sys.executable, "-c", _FRESH_BUILD], env=env, capture_output=True,
                         text=True, check=True)
    return float(out.stdout.split()[-1])


def bench_build(ac):
    print("-- build (Aircraft.load excluded): a new closed loop + CVODE simulator, each in a "
          "fresh process", flush=True)
    # this process's own simulator, for the runs below (a new one if another benchmark of this
    # process built it, so that its first run is a first run)
    sim = simulator(ac) if simulator.cache_size() == 0 else Simulator(ClosedLoop(ac))
    c = sim.controller()
    _fresh_build()  # the compiled closed loop is in the cache from here on
    warms = [_fresh_build() for _ in range(3)]
    t_build = statistics.median(warms)
    mission = load_scenario("mission")
    t_first, res = _timed_once(lambda: sim.run(mission, c))

    def rebuild():
        Simulator(ClosedLoop(ac))

    t_rebuild = median_time(rebuild, repeat=3)
    # the first build on a machine also compiles the closed loop (cached afterwards): the
    # median of three fresh processes, each on an empty cache of its own
    colds = []
    for _ in range(3):
        with tempfile.TemporaryDirectory() as tmp:
            colds.append(_fresh_build(tmp))
    t_cold = statistics.median(colds)
    print(f"  build with the compiled closed loop cached (median of 3): {t_build:.3f} s "
          f"({min(warms):.3f}-{max(warms):.3f} s); first mission run (pays the integrator's "
          f"lazy set-up): {t_first:.3f} s; a rebuild in this process (median of 3): "
          f"{t_rebuild:.3f} s; first build on a machine (empty cache: controller-table fits and "
          f"the C compiler, median of 3): "
          f"{t_cold:.3f} s ({min(colds):.3f}-{max(colds):.3f} s)", flush=True)
    ok = verdict("build (compiled closed loop cached)", t_build, WARM_BUILD_TARGET_S,
                 unit="s")
    ok_cold = verdict("first build on a machine (compiles)", t_cold, BUILD_TARGET_S, unit="s")
    return sim, c, ok and ok_cold, res


def _wrapped(sim, on_call):
    """Shadow the calls a run of ``sim`` integrates through with ones that call
    ``on_call(kind, seconds, counts)`` after each (kind ``"scan"``: the direct driver's
    integration and outputs in C, counts its steps, right-hand sides, Jacobians, output
    points and the points whose table queries it tested; ``"integrate"`` and ``"outputs"``:
    CasADi's integrator and the output map, counts the integrator's and the map's points;
    ``"start"``: the start's trim and bumpless start, no counts). Returns the undo."""
    start = sim.initial_state

    def started(*args, **kwargs):
        t0 = time.perf_counter()
        out = start(*args, **kwargs)
        on_call("start", time.perf_counter() - t0, {})
        return out
    sim.initial_state = started
    if sim.driver == "direct":
        scan = sim._segment()

        def scanned(*args):
            t0 = time.perf_counter()
            out = scan(*args)
            on_call("scan", time.perf_counter() - t0, scan.counts())
            return out
        sim._segment = lambda: scanned

        def undo_direct():  # back to the methods
            del sim._segment, sim.initial_state
        return undo_direct
    integrator, output_map = sim._integrator, sim._output_map

    def integrated(n):
        f = integrator(n)

        def call(**kwargs):
            t0 = time.perf_counter()
            out = f(**kwargs)
            on_call("integrate", time.perf_counter() - t0, f.counts())
            return out
        return call

    def mapped(n):
        f = output_map(n)

        def call(**kwargs):
            t0 = time.perf_counter()
            out = f(**kwargs)
            on_call("outputs", time.perf_counter() - t0, {"outputs": n})
            return out
        return call

    sim._integrator, sim._output_map = integrated, mapped

    def undo():
        del sim._integrator, sim._output_map, sim.initial_state
    return undo


def _breakdown(sim, scenario, c, repeat=REPEAT):
    """Where one run's time goes (medians of ``repeat`` runs): the direct driver's calls
    (integration and outputs in C; or CasADi's integrator calls and the output maps), the
    start (the trim and the bumpless start: ``Simulator.initial_state``) and the rest
    (Python). Returns ``{part: seconds}``."""
    acc = {}

    def on_call(kind, seconds, _):
        acc[kind] = acc.get(kind, 0.0) + seconds

    parts = {}
    undo = _wrapped(sim, on_call)
    try:
        for _ in range(repeat):
            acc.clear()
            t0 = time.perf_counter()
            sim.run(scenario, c)
            total = time.perf_counter() - t0
            for kind, v in acc.items():
                parts.setdefault(kind, []).append(v)
            parts.setdefault("rest", []).append(total - sum(acc.values()))
    finally:
        undo()
    return {k: statistics.median(v) for k, v in parts.items()}


def run_counts(sim, sc, c):
    """One run's counts: steps, right-hand sides and Jacobians (CVODE's own statistics), the
    output points evaluated and, of those, the points whose table queries were evaluated
    too (the direct driver's: once a step and where it stops; CasADi's map: every point)."""
    counts = {"rhs": 0, "jac": 0, "output": 0, "checked": 0, "steps": 0}

    def on_call(_, __, k):
        for name in ("rhs", "jac", "steps"):
            counts[name] += k.get(name, 0)
        counts["output"] += k.get("outputs", 0)
        counts["checked"] += k.get("checked", k.get("outputs", 0))

    undo = _wrapped(sim, on_call)
    try:
        sim.run(sc, c)
    finally:
        undo()
    return counts


def floor_of(counts, costs):
    """Counts times unit costs [s]: the run's evaluations, nothing else (every output point
    costs ``output``, the outputs; those whose table queries were tested ``checked`` more)."""
    return (counts["rhs"] * costs["rhs"] + counts["jac"] * costs["jac"]
            + counts["output"] * costs["output"] + counts["checked"] * costs["checked"])


def _points_cost(counts, costs):
    """The output points' part of :func:`floor_of` [s]."""
    return floor_of({**counts, "rhs": 0, "jac": 0}, costs)


def _points(counts, costs):
    """The output points' terms of a floor, in words."""
    return (f"{counts['output']} output points x {costs['output'] * 1e6:.2f} us + "
            f"{counts['checked']} of their table queries x {costs['checked'] * 1e6:.2f} us")


def _per_call(fn, inputs, repeat=2000):
    """Median wall time [s] of one call of the casadi Function ``fn`` on ``inputs`` (numpy,
    by name), through its numpy buffer as the simulator calls it."""
    buf = Buffered(fn, tuple(inputs), tuple(fn.name_out()))
    for _ in range(20):
        buf(**inputs)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeat // 5):
            buf(**inputs)
        times.append((time.perf_counter() - t0) / (repeat // 5))
    return statistics.median(times)


def _unit_inputs(sim, res, c, p, cols):
    """The inputs of the ODE (and its Jacobian) and of the outputs at the points ``cols`` of
    the run ``res``: (ODE inputs, output inputs), by name, one column a point."""
    x, r = res.x[cols].T.copy(), res.setpoints[cols].T.copy()
    pp = np.column_stack([sim_params(r[:, k], c, p, np.zeros(len(RAMPS)), 1.0)
                          for k in range(len(cols))])
    cc, pc = np.tile(c[:, None], len(cols)), np.tile(p[:, None], len(cols))
    return {"x": x, "p": pp}, {"x": x, "r": r, "c": cc, "p": pc}


def unit_costs(sim, res, c, p=None):
    """Cost [s] of one right-hand side, one Jacobian, one output point (``sim_y``) and one
    evaluation of the table queries (``checked``: ``sim_q``) of the compiled closed loop
    (None where the simulator is not compiled), each called in a C loop
    (``unit_cost.c``: through its pointer, as the CVODE driver calls it) at states and
    setpoints the run ``res`` visits (:data:`UNIT_BATCH` of its output points, evenly
    spread), and, under ``"one state"``, the same at its first point repeated (a warm cache
    and predicted branches: the lower figure)."""
    if not sim.compiled:
        return None
    p = sim.cl.params.defaults if p is None else p
    ode_lib, point_lib = sim.libraries

    def costs(cols):
        ode, point = _unit_inputs(sim, res, c, p, cols)
        return {"rhs": c_calls.per_call(ode_lib, "cl_dae", ode, repeat=200),
                "jac": c_calls.per_call(ode_lib, "jac_cl_dae", ode, repeat=50),
                "output": c_calls.per_call(point_lib, "sim_y", point, repeat=100),
                "checked": c_calls.per_call(point_lib, "sim_q", point, repeat=100)}

    idx = np.linspace(0, res.t.size - 1, UNIT_BATCH).round().astype(int)
    out = costs(idx)
    out["one state"] = costs(np.zeros(UNIT_BATCH, int))
    return out


def mapped_costs(sim, res, c, p=None):
    """The same unit costs timed through a ``casadi.Function.map`` of :data:`UNIT_BATCH` in
    one call from Python (how this benchmark timed them before ``unit_cost.c``): CasADi's
    dispatch of each column is in them, which the CVODE driver does not pay."""
    p = sim.cl.params.defaults if p is None else p
    idx = np.linspace(0, res.t.size - 1, UNIT_BATCH).round().astype(int)
    ode, point = _unit_inputs(sim, res, c, p, idx)
    dae = ca.external("cl_dae", sim.libraries[0]).map(UNIT_BATCH)
    jac = ca.external("jac_cl_dae", sim.libraries[0]).map(UNIT_BATCH)
    z = np.zeros((0, UNIT_BATCH))
    args = {"t": np.zeros((1, UNIT_BATCH)), "z": z, "u": z, **ode}
    jargs = {**args, **{n: np.zeros(jac.size_in(n)[::-1]) for n in jac.name_in()
                        if n not in args}}
    return {"rhs": _per_call(dae, args, repeat=200) / UNIT_BATCH,
            "jac": _per_call(jac, jargs, repeat=50) / UNIT_BATCH,
            "output": _per_call(ca.external("sim_y", sim.libraries[1]).map(UNIT_BATCH), point,
                                repeat=100) / UNIT_BATCH,
            "checked": _per_call(ca.external("sim_q", sim.libraries[1]).map(UNIT_BATCH), point,
                                 repeat=100) / UNIT_BATCH}


def floor_analysis(sim, sc, c, res):
    """Counts of one run (right-hand sides and Jacobians from CVODE's own statistics, output
    points and the points whose table queries were tested) times the unit costs against the
    run's measured time, in :data:`FLOOR_ROUNDS` rounds that each time the run (median of
    three) and then the unit costs (:func:`unit_costs`), so that each ratio's two figures
    share the machine's load of the moment; the median ratio and their range. Returns
    (median ratio, counts, the first round's costs)."""
    counts = run_counts(sim, sc, c)
    ratios, first = [], None
    for _ in range(FLOOR_ROUNDS):
        t_run = median_time(lambda: sim.run(sc, c), repeat=3)
        costs = unit_costs(sim, res, c)
        floor = floor_of(counts, costs)
        ratios.append(t_run / floor)
        if first is None:
            first = (costs, floor, t_run)
    costs, floor, t_run = first
    ratio = statistics.median(ratios)
    print(f"  floor of one {sc.name} run: {counts['steps']} steps, {counts['rhs']} right-hand "
          f"sides x {costs['rhs'] * 1e6:.1f} us + {counts['jac']} Jacobians x "
          f"{costs['jac'] * 1e6:.1f} us + {_points(counts, costs)} = {floor * 1e3:.1f} ms; "
          f"the run took "
          f"{t_run * 1e3:.1f} ms ({t_run / floor:.2f}x); over {FLOOR_ROUNDS} rounds of a run "
          f"and its unit costs in turn {ratio:.2f}x the floor ({min(ratios):.2f}-"
          f"{max(ratios):.2f}x; target <= {FLOOR_TARGET:g}x)", flush=True)
    one = costs.get("one state")
    if one is not None:
        floor1 = floor_of(counts, one)
        mapped = mapped_costs(sim, res, c)
        floor_m = floor_of(counts, mapped)
        print(f"    unit costs in a C loop over {UNIT_BATCH} of the run's output points; at its "
              f"first state repeated {one['rhs'] * 1e6:.1f} / {one['jac'] * 1e6:.1f} / "
              f"{one['output'] * 1e6:.2f} / {one['checked'] * 1e6:.2f} us, a floor of "
              f"{floor1 * 1e3:.1f} ms "
              f"({t_run / floor1:.2f}x); through CasADi's map, as timed before (its dispatch "
              f"of each column included) {mapped['rhs'] * 1e6:.1f} / "
              f"{mapped['jac'] * 1e6:.1f} / {mapped['output'] * 1e6:.2f} / "
              f"{mapped['checked'] * 1e6:.2f} us, a floor of "
              f"{floor_m * 1e3:.1f} ms ({t_run / floor_m:.2f}x)", flush=True)
    return ratio, counts, costs


def bench_runs(sim, c, jsb, traj, traj_casadi=None):
    names = ["mission"] + [n for n in shipped_scenarios() if n != "mission"]
    print(f"-- runs after the build: the full run hera's median of {REPEAT}; the trajectory "
          f"against its peers in {PEER_REPEAT} rounds (hera's median of {REPEAT}, then each "
          f"peer once; the figures the rounds' medians, each ratio the median of the rounds' "
          f"ratios): scipy replay (LSODA, BDF, exact Jacobian), JSBSim DHC6 at its default "
          f"rate", flush=True)
    rows, ok, over = [], {}, {}
    p = sim.cl.params.defaults
    for name in names:
        sc = load_scenario(name)
        res = sim.run(sc, c)
        t_sim = float(res.t[-1] - res.t[0])
        t_full = median_time(lambda sc=sc: sim.run(sc, c), repeat=REPEAT)
        traj.run(sc, c)
        label = f"{name} ({t_sim:.0f} s simulated)"
        report(f"hera {label}, every output", t_full)
        if name == DEFAULTS_SCENARIO:  # a caller who passes no controller: the dataset's file
            t_given = median_time(lambda sc=sc: traj.run(sc, c), repeat=REPEAT)
            t_own = median_time(lambda sc=sc: traj.run(sc), repeat=REPEAT)
            report(f"  hera {name}, the trajectory with the dataset's controller (no c)", t_own,
                   "the same, c given", t_given)
        print(f"    {res.t.size} points, {len(sim.output_names)} outputs each in the full "
              f"run, {len(traj.output_names)} (the run's own checks) in the trajectory"
              f"{'; ERROR ' + res.error if res.error else ''}", flush=True)
        runners, notes = {}, {}
        replay = ScipyReplay(sim, res, c, p)
        for method in ("LSODA", "BDF"):
            try:
                xf, nfev, njev = replay.run(method)
            except RuntimeError as err:
                print(f"    scipy {method}: {err}", flush=True)
                continue
            dh, dv, dx = _state_gap(res.x[-1], xf)
            runners[f"scipy {method}"] = \
                lambda m=method, rp=replay: _timed_once(lambda: rp.run(m))[0]
            notes[f"scipy {method}"] = (
                f"scipy {method}: {nfev} RHS + {njev} Jacobian evaluations; final state vs "
                f"hera: |dh| {dh:.2e} m, |dV| {dv:.2e} m/s, |dx_E| {dx:.2e} m")
        flown = {}
        if jsb is not None:
            def fly(t_sim=t_sim, flown=flown):
                wall, flown["st"] = jsb.fly(t_sim)
                return wall
            runners["JSBSim DHC6"] = fly
        t_hera, peers, ratios = peer_rounds(lambda sc=sc: traj.run(sc, c), runners)
        report(f"hera {label}, the trajectory", t_hera)
        for k, t_peer in peers.items():
            peer = (f"JSBSim DHC6 {flown['st']['rate']:.0f} Hz" if k == "JSBSim DHC6"
                    else k)
            print(f"  {f'hera {name}':<46} {t_hera * 1e3:10.3f} ms   | {peer}: "
                  f"{t_peer * 1e3:.3f} ms   ratio {ratios[k]:.1f}x", flush=True)
            if k in notes:
                print(f"    {notes[k]}", flush=True)
            else:
                st = flown["st"]
                print(f"    JSBSim: {t_peer / t_sim * 1e6:.1f} us per simulated second; "
                      f"after {st['t']:.0f} s: h {st['h']:.1f} m, V {st['V']:.2f} m/s, bank "
                      f"{st['phi']:.1f} deg", flush=True)
        if name == "mission" and traj_casadi is not None:  # the driver's own gain, in rounds
            traj_casadi.run(sc, c)
            t_own, t_cas, r_cas = peer_rounds(
                lambda sc=sc: traj.run(sc, c),
                {"casadi": lambda sc=sc: median_time(lambda: traj_casadi.run(sc, c),
                                                     repeat=REPEAT)})
            print(f"  {f'hera {name}, {traj.driver} CVODE driver':<46} {t_own * 1e3:10.3f} ms"
                  f"   | CasADi's CVODES integrator ({traj_casadi.driver}, its median of "
                  f"{REPEAT} a round): "
                  f"{t_cas['casadi'] * 1e3:.3f} ms   ratio {r_cas['casadi']:.1f}x", flush=True)
        if name == "mission":
            ok["mission"] = verdict("mission after the build (the trajectory)", t_hera,
                                    MISSION_TARGET_S, unit="s")
            if "JSBSim DHC6" in peers:
                ratio = ratios["JSBSim DHC6"]
                ok["JSBSim DHC6"] = ratio >= JSBSIM_TARGET
                print(f"  target >= {JSBSIM_TARGET:g}x JSBSim DHC6 on the mission: {ratio:.1f}x"
                      f"   {'PASS' if ok['JSBSim DHC6'] else 'FAIL'}", flush=True)
        counts = costs = None
        if sim.compiled:
            over[name], counts, costs = floor_analysis(sim, sc, c, res)
        split = _breakdown(traj, sc, c)
        # the trajectory's own floor: what its evaluations cost with no overhead at all, so
        # the largest ratio to a peer that this run's evaluations allow
        tcounts = run_counts(traj, sc, c)
        tcosts = unit_costs(traj, traj.run(sc, c), c)
        t_floor = floor_of(tcounts, tcosts) if tcosts else None
        evals = ""
        if tcosts:
            ode = tcounts["rhs"] * tcosts["rhs"] + tcounts["jac"] * tcosts["jac"]
            evals = (f" (its right-hand sides and Jacobians {ode * 1e3:.2f} ms, its "
                     f"{tcounts['output']} output points "
                     f"{_points_cost(tcounts, tcosts) * 1e3:.2f} ms)")
        inside = (f"the direct driver (integration and the run's checks in C) "
                  f"{split.get('scan', 0.0) * 1e3:.2f} ms" if traj.driver == "direct" else
                  f"CasADi's integrator {split.get('integrate', 0.0) * 1e3:.2f} ms, the "
                  f"output maps {split.get('outputs', 0.0) * 1e3:.2f} ms")
        print(f"  where a trajectory run goes (medians of {REPEAT}): {inside}{evals}, the start "
              f"(trim and bumpless start) {split.get('start', 0.0) * 1e3:.2f} ms, the rest "
              f"(Python) {split['rest'] * 1e3:.2f} ms", flush=True)
        t_need = None
        if t_floor:
            caps = ", ".join(f"{k} {v / t_floor:.1f}x" for k, v in peers.items())
            print(f"  the trajectory's floor: {tcounts['rhs']} right-hand sides x "
                  f"{tcosts['rhs'] * 1e6:.1f} us + {tcounts['jac']} Jacobians x "
                  f"{tcosts['jac'] * 1e6:.1f} us + {_points(tcounts, tcosts)} = "
                  f"{t_floor * 1e3:.2f} ms (the run "
                  f"{t_hera / t_floor:.2f}x it); at that floor the ratios would be at most: "
                  f"{caps}", flush=True)
            if "scan" in split:
                # what the run cannot leave out as it is built: its evaluations, CVODE's own
                # arithmetic and the driver's calls around them (the scan beyond the
                # evaluations), and the start
                own = max(split["scan"] - t_floor, 0.0)
                t_need = t_floor + own + split.get("start", 0.0)
                caps = ", ".join(f"{k} {v / t_need:.1f}x" for k, v in peers.items())
                print(f"  with CVODE's own work and the driver's calls ({own * 1e3:.2f} ms: the "
                      f"scan beyond its evaluations) and the start "
                      f"({split.get('start', 0.0) * 1e3:.2f} ms): {t_need * 1e3:.2f} ms, the "
                      f"ratios at most {caps}; the rest is Python "
                      f"({split['rest'] * 1e3:.2f} ms)", flush=True)
        rows.append((name, t_sim, t_hera, peers, (t_floor, t_need), ratios))
    print("-- per simulated second [us/s] of the trajectory and ratio (peer / hera, the median "
          f"of the rounds' ratios); target ratio >= {RATIO_TARGET:g}", flush=True)
    peer_names = sorted({k for *_, pr, _, _ in rows for k in pr})
    print(f"  {'scenario':<24}{'hera':>9}" + "".join(f"{k:>24}" for k in peer_names),
          flush=True)
    for name, t_sim, t_hera, peers, _, rt in rows:
        cells = "".join(
            f"{peers[k] / t_sim * 1e6:>14.1f} {rt[k]:>7.1f}x" if k in peers
            else f"{'-':>24}" for k in peer_names)
        print(f"  {name:<24}{t_hera / t_sim * 1e6:>9.1f}" + cells, flush=True)
    for k in peer_names:
        if k == "JSBSim DHC6":  # its target is the mission's (above)
            continue
        ratios = [rt[k] for *_, rt in rows if k in rt]
        worst = min(ratios)
        good = worst >= RATIO_TARGET
        print(f"  target >= {RATIO_TARGET:g}x vs {k} per simulated second: worst "
              f"{worst:.1f}x, mission {rows[0][5].get(k, float('nan')):.1f}x   "
              f"{'PASS' if good else 'FAIL'}", flush=True)
        nan = float("nan")
        below = [(name, rt[k], pr[k] / fl if fl else nan, pr[k] / need if need else nan)
                 for name, _, _, pr, (fl, need), rt in rows
                 if k in rt and rt[k] < RATIO_TARGET]
        for name, ratio, cap, cap_need in below:
            if math.isnan(cap):  # not compiled: no unit costs, no floor
                print(f"    {name}: {ratio:.1f}x; no floor (the closed loop is not compiled)",
                      flush=True)
                continue
            why = ("the evaluations' floor stops it" if cap < RATIO_TARGET else
                   "what stops it is not split (CasADi's integrator)" if math.isnan(cap_need)
                   else "CVODE's own work and the start stop it" if cap_need < RATIO_TARGET
                   else "Python's overhead stops it")
            print(f"    {name}: {ratio:.1f}x; its evaluations alone (the trajectory's floor) "
                  f"allow at most {cap:.1f}x, with CVODE's own work and the start "
                  f"{cap_need:.1f}x: {why}", flush=True)
        ok[k] = good
    if over:
        worst = max(over, key=over.get)
        ok["floor"] = over[worst] <= FLOOR_TARGET
        print(f"  target run time <= {FLOOR_TARGET:g}x counts x costs: worst {over[worst]:.2f}x "
              f"({worst})   {'PASS' if ok['floor'] else 'FAIL'}", flush=True)
    return ok


def main():
    t0 = time.perf_counter()
    print("(ratio = peer time / hera time for the same simulated time, where timed in rounds "
          "the median of the rounds' ratios; above 1 means hera is faster)", flush=True)
    t_load, ac = _timed_once(Aircraft.load)
    print(f"Aircraft.load(): {t_load * 1e3:.0f} ms (not part of the build figure)", flush=True)
    sim, c, ok_build, _ = bench_build(ac)
    jsb = None
    try:
        import jsbsim

        jsb = JsbsimPeer(jsbsim)
        print(f"JSBSim {jsbsim.__version__}: DHC6, trimmed level flight at {JSB_ALTITUDE_M:g} m "
              f"and {JSB_SPEED_KT:g} kt TAS, wings leveler + altitude hold as a JSBSim system",
              flush=True)
    except ImportError:
        print("JSBSim peer skipped: `pip install jsbsim` (the bench extra)", flush=True)
    try:
        traj = simulator(ac, outputs=())  # the trajectory and the run's own checks only
        traj_casadi = simulator(ac, outputs=(), driver="casadi")
        results = {"build": ok_build, **bench_runs(sim, c, jsb, traj, traj_casadi)}
    finally:
        if jsb is not None:
            jsb.close()
    passed = [k for k, v in results.items() if v]
    failed = [k for k, v in results.items() if v is False]
    print(f"targets: {len(passed)} pass ({', '.join(passed) or '-'}), {len(failed)} fail "
          f"({', '.join(failed) or '-'}); bench_sim took {time.perf_counter() - t0:.1f} s",
          flush=True)


if __name__ == "__main__":
    main()
