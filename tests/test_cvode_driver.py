"""The simulator's CVODE driver (hera_sym.sim.cvode): SUNDIALS' CVODE on the compiled closed
loop without CasADi's integrator in between."""

import numpy as np
import pytest

from hera_sym.control.closed_loop import closed_loop
from hera_sym.sim import cvode
from hera_sym.sim.scenarios import load_scenario
from hera_sym.sim.simulator import Simulator, simulator


@pytest.fixture(scope="module")
def pair(ac):
    """The trajectory simulators of the two drivers and the controller defaults."""
    direct = simulator(ac, outputs=())
    casadi = simulator(ac, outputs=(), driver="casadi")
    return direct, casadi, direct.controller()


def test_sundials_is_found_and_the_simulator_runs_the_direct_driver(pair):
    direct, casadi, _ = pair
    libs = cvode.sundials_libraries()
    assert libs is not None and all(p.is_file() for p in libs)
    assert direct.driver == "direct" and casadi.driver == "casadi"


@pytest.mark.parametrize("name", ["mission", "decoupling-altitude", "descent"])
def test_the_direct_driver_flies_the_trajectory_of_casadis_integrator(pair, name):
    """Same ODE, Jacobian, tolerances and output grid: the two CVODE implementations (CasADi's
    CVODES on 400-point chunks and SUNDIALS 7.9's CVODE on a phase a call, with their own step
    heuristics) agree to well within the tolerance-level accuracy the tight-solve test asks
    of each (0.1 m, 0.01 m/s), phase by phase; the kerosene to 3 g of the mission's 302 kg
    (CVODES, started again at every chunk, drifts 1.6 g from a solve at 1e-12, the direct
    driver 0.06 g)."""
    direct, casadi, c = pair
    sc = load_scenario(name)
    a, b = direct.run(sc, c), casadi.run(sc, c)
    assert a.error == b.error == ""
    assert np.array_equal(a.t, b.t) and np.array_equal(a.phase, b.phase)
    assert np.max(np.abs(a.y["h"] - b.y["h"])) < 0.02
    assert np.max(np.abs(a.y["V"] - b.y["V"])) < 2e-3
    assert np.max(np.abs(a.y["fuel_kerosene"] - b.y["fuel_kerosene"])) < 3e-3


def _run_counted(sim, sc, c):
    """``sim.run(sc, c)`` with the counts of each of its direct-driver calls (steps,
    right-hand sides, Jacobians, output points): ``(result, [counts of each call])``."""
    seen = []
    scan = sim._segment()

    def counting(*args):
        out = scan(*args)
        seen.append(scan.counts())
        return out

    sim._segment = lambda: counting
    try:
        res = sim.run(sc, c)
    finally:
        del sim._segment
    return res, seen


def test_a_call_reports_cvodes_counts(pair):
    direct, _, c = pair
    res, seen = _run_counted(direct, load_scenario("decoupling-speed"), c)
    assert res.error == ""
    # one call for the run's one phase (at most SEGMENT_OUTPUTS points a call), every
    # point's outputs evaluated in it
    assert len(seen) == 1 and seen[0]["outputs"] == res.t.size - 1
    assert all(k["steps"] > 0 and k["rhs"] >= k["steps"] and k["jac"] >= 1 for k in seen)


def test_a_failure_in_cvode_stops_the_run_with_cvodes_reason(ac):
    s = simulator(ac, options={"abstol": 1e-6, "reltol": 1e-7, "max_num_steps": 3})
    assert s.driver == "direct"
    res = s.run(load_scenario("decoupling-altitude"), s.controller())
    assert res.error.startswith("integration failed between t = 0.0 s")
    assert 'CVode returned "CV_TOO_MUCH_WORK"' in res.error
    assert len(res.t) == 1


def test_options_the_driver_does_not_take_go_to_casadis_integrator(ac):
    cl = closed_loop(ac)
    s = Simulator(cl, {"abstol": 1e-6, "reltol": 1e-7, "linear_solver": "csparse"},
                  outputs=())
    assert s.driver == "casadi"
    assert s.run(load_scenario("decoupling-speed"), s.controller()).error == ""


def test_without_sundials_the_simulator_keeps_casadis_integrator(ac, monkeypatch):
    monkeypatch.setattr(cvode, "sundials_libraries", lambda: None)
    s = Simulator(closed_loop(ac), outputs=("theta",))
    assert s.driver == "casadi" and s.compiled
    assert s.run(load_scenario("decoupling-speed"), s.controller()).error == ""


def test_an_unknown_driver_is_refused(ac):
    with pytest.raises(ValueError, match="driver: 'scipy' is not 'direct' or 'casadi'"):
        Simulator(closed_loop(ac), driver="scipy")


def test_the_driver_source_ships_with_the_package():
    assert cvode.DRIVER_SOURCE.is_file()
    assert "hera_cvode_run" in cvode.DRIVER_SOURCE.read_text()


def _signalling_ode_library(sim, folder, after=3):
    """The simulator's own ODE and Jacobian compiled into a library whose ODE raises SIGINT
    in C on its ``after``-th call (while CVODE runs inside the driver)."""
    import subprocess

    from hera_sym.core.cbuild import find_compiler
    from hera_sym.core.jit import _c_source
    from hera_sym.sim.simulator import _ode_functions

    dae, jac = _ode_functions(sim.cl, *sim._sources[1:])
    src = folder / "signalling_ode.c"
    src.write_text("#include <signal.h>\n#define cl_dae cl_dae_inner\n"
                   + _c_source(dae, "signalling_dae.c") + "\n#undef cl_dae\n"
                   "static int calls = 0;\n"
                   "int signalling_calls(void) { return calls; }\n"
                   "int cl_dae(const double** arg, double** res, long long int* iw, double* w,"
                   " int mem) {\n"
                   f"  if (++calls == {after}) raise(SIGINT);\n"
                   "  return cl_dae_inner(arg, res, iw, w, mem);\n}\n")
    jsrc = folder / "signalling_jac.c"
    jsrc.write_text(_c_source(jac, "signalling_jac.c"))
    lib = folder / "signalling_ode.so"
    subprocess.run([*find_compiler(), "-O0", "-fPIC", "-shared", str(src), str(jsrc), "-o",
                    str(lib), "-lm"], check=True, capture_output=True)
    return lib


def test_an_interrupt_inside_cvode_stops_the_run_instead_of_a_failed_result(ac, tmp_path):
    """SIGINT raised by the ODE itself, in C, while the driver integrates and scans (no
    timing, no race): CVODE stops at once (the ODE is called no more than a step's few times
    after it, not for the rest of the phase's call), the run raises KeyboardInterrupt and
    keeps no result; the signal handlers are Python's again, and the simulator flies on
    afterwards."""
    import ctypes
    import signal

    sim = Simulator(closed_loop(ac), outputs=())
    assert sim.driver == "direct"
    lib = _signalling_ode_library(sim, tmp_path)
    real = sim._direct
    before = signal.getsignal(signal.SIGINT)
    sim._direct = sim.direct_driver(str(lib), sim.libraries[1])
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.run(load_scenario("mission"), sim.controller())
    finally:
        sim._direct = real
    assert ctypes.CDLL(str(lib)).signalling_calls() <= 5
    assert signal.getsignal(signal.SIGINT) is before
    assert sim.run(load_scenario("decoupling-speed"), sim.controller()).error == ""


def test_a_signal_whose_handler_does_not_raise_fails_the_call_by_name(ac, tmp_path):
    """A handler that only notes the signal: the driver still stops at once and the call
    says why (the simulator then records a failed run, as for any integration failure)."""
    import ctypes
    import signal

    sim = Simulator(closed_loop(ac), outputs=())
    lib = _signalling_ode_library(sim, tmp_path)
    drv = cvode.DirectCvode(sim._direct_library, str(lib), sim.options)
    seen = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: seen.append(signum))
    try:
        sc = load_scenario("decoupling-speed")
        x0, _ = sim.initial_state(sc.speed_mps, sc.altitude_m, ac.default_mass(),
                                  sim.controller())
        from hera_sym.sim.simulator import sim_params

        pp = sim_params(sim._setpoint(sc.phases[0]), sim.controller(), sim.cl.params.defaults,
                        np.zeros(3), 40.0)
        with pytest.raises(RuntimeError, match="an interrupt"):
            drv.integrator(400)(x0=x0, p=pp)
    finally:
        signal.signal(signal.SIGINT, old)
    assert seen == [signal.SIGINT]
    assert ctypes.CDLL(str(lib)).signalling_calls() <= 5


def test_casadis_integrator_reports_its_counts_too(pair):
    _, casadi, c = pair
    sc = load_scenario("decoupling-speed")
    x0, _ = casadi.initial_state(sc.speed_mps, sc.altitude_m,
                                 casadi.cl.aircraft.default_mass(), c)
    from hera_sym.sim.simulator import sim_params

    f = casadi._integrator(casadi.m)
    pp = sim_params(casadi._setpoint(sc.phases[0]), c, casadi.cl.params.defaults, np.zeros(3),
                    40.0)
    f(x0=x0, p=pp)
    k = f.counts()
    assert k["steps"] > 0 and k["rhs"] >= k["steps"] and k["jac"] >= 1
    f(x0=x0, p=pp)  # the same call again: its own counts, not the sum of both
    assert f.counts() == k


def test_options_left_out_take_casadis_defaults_with_either_driver(ac):
    """reltol alone: both integrators run with CasADi's abstol 1e-8 (not the simulator's
    default 1e-6), so they fly the same trajectory to the tighter tolerance."""
    cl = closed_loop(ac)
    sc = load_scenario("decoupling-speed")
    a = Simulator(cl, {"reltol": 1e-7}, outputs=())
    b = Simulator(cl, {"reltol": 1e-7}, outputs=(), driver="casadi")
    loose = Simulator(cl, {"reltol": 1e-7, "abstol": 1e-6}, outputs=())
    assert a.driver == "direct"
    ra, rb, rl = (s.run(sc, s.controller()) for s in (a, b, loose))
    gap = np.max(np.abs(ra.y["h"] - rb.y["h"]))
    assert gap < 1e-3 and gap < np.max(np.abs(rl.y["h"] - rb.y["h"]))


def test_a_driver_that_does_not_build_leaves_the_closed_loop_compiled(ac, monkeypatch):
    """A link failure of the driver alone: a warning, the compiled closed loop on CasADi's
    integrator (not the VM), and no second attempt in this process."""
    stem, source, _, link = cvode.driver_spec()
    broken = source + "\n/* a variant no cache holds */\n"
    calls = []

    def spec():
        calls.append(1)
        return (stem, broken, lambda: {"hera_cvode.c": broken}, [*link, "-l:libnot-there.so"])

    monkeypatch.setattr(cvode, "driver_spec", spec)
    cl = closed_loop(ac)
    with pytest.warns(UserWarning, match="going on without it"):
        s = Simulator(cl, outputs=())
    assert s.compiled and s.driver == "casadi"
    assert s.run(load_scenario("decoupling-speed"), s.controller()).error == ""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not tried (nor warned about) again
        again = Simulator(cl, outputs=())
    assert again.compiled and again.driver == "casadi"


def test_a_grid_needs_a_point(pair):
    direct, _, _ = pair
    with pytest.raises(ValueError, match="at least one output point"):
        direct._direct.integrator(0)


def test_a_phase_is_one_call_and_nothing_past_its_end_is_integrated(pair):
    """The direct driver integrates a phase in one call, evaluates the outputs at its points
    and stops in C where the phase's targets have held for its hold (or the run fails): on
    the mission, one call per phase, and every output point it evaluated is one the result
    keeps (CasADi's integrator integrates and scans 400-point chunks to their ends)."""
    direct, _, c = pair
    sc = load_scenario("mission")
    res, seen = _run_counted(direct, sc, c)
    calls = [k["outputs"] for k in seen]
    assert res.error == "" and res.notes == []
    flown = np.unique(res.phase).size
    assert flown == len(sc.phases) and len(calls) == flown
    assert sum(calls) == res.t.size - 1
    # each call ended where the result's phase changes (the phase's last point kept)
    ends = np.cumsum(calls)
    assert np.all(res.phase[ends[:-1]] != res.phase[ends[:-1] + 1])


def test_a_failure_inside_a_call_keeps_the_points_before_it(pair):
    """CVODE failing after k points of a call: the run keeps those points and the error names
    the output step where it failed (a scan cut short, as the C driver returns it)."""
    direct, _, c = pair
    sc = load_scenario("decoupling-speed")
    scan = direct._segment()

    def failing(*args):
        x, y, q, reached, _, _ = scan(*args)
        return (x[:, :250], y[:, :250], q[:, :250], reached, 0,
                'CVode returned "CV_CONV_FAILURE"')

    direct._segment = lambda: failing
    try:
        res = direct.run(sc, c)
    finally:
        del direct._segment
    whole = direct.run(sc, c)
    assert res.t.size == 251 and np.array_equal(res.x, whole.x[:251])
    assert res.error.startswith("integration failed between t = 25.0 s and 25.1 s (h = ")
    assert res.error.endswith('CVode returned "CV_CONV_FAILURE"')


def test_a_failure_check_stops_the_call_in_c(pair, ac):
    """A tank run dry: the call stops at the first point where the fuel output is below
    zero (evaluated, not kept), not at the end of the phase's 1200 points."""
    from hera_sym.sim.scenarios import Phase, Scenario

    direct, _, c = pair
    sc = Scenario(name="dry", description="", path=None, duration_s=600.0, output_step_s=0.5,
                  speed_mps=105.0, altitude_m=3000.0, mass_kg=ac.zero_fuel_mass + 5.0,
                  phases=(Phase(altitude_m=3000.0, speed_mps=105.0),))
    res, seen = _run_counted(direct, sc, c)
    assert "tank ran dry" in res.error
    # the kept points after t = 0 and the failing one
    assert [k["outputs"] for k in seen] == [res.t.size]


@pytest.mark.parametrize("duration", [10.0, 10.0000000005, 10.05])
def test_a_timed_phase_ends_where_the_python_scan_ends_it(pair, duration):
    """A timed phase whose end lies within 1e-9 s after an output point ends at that point
    (the scan's tolerance), on the direct driver as on CasADi's integrator: the C test holds
    the phase's time limit too, so the call does not run one point past it."""
    from hera_sym.sim.scenarios import Phase, Scenario

    direct, casadi, c = pair
    sc = Scenario(name="timed", description="", path=None, duration_s=40.0, output_step_s=0.1,
                  speed_mps=105.0, altitude_m=3000.0, mass_kg=None,
                  phases=(Phase(altitude_m=3000.0, speed_mps=110.0, until="time",
                                duration_s=duration),
                          Phase(altitude_m=3200.0, speed_mps=105.0)))
    a, b = direct.run(sc, c), casadi.run(sc, c)
    assert a.error == b.error == ""
    switch = [int(np.argmax(r.phase == 1)) for r in (a, b)]
    assert switch[0] == switch[1] == (102 if duration == 10.05 else 101)


def test_the_c_scan_s_stop_decides_as_the_python_scan(pair, ac):
    """Where the C scan says a call ended the phase or went on, the run takes its word; where
    a check failed, the Python scan of the last point names it. Told that every call stopped
    on a failed check, the Python scan decides every call's end itself: the runs are the same
    to the bit, on every shipped scenario, a tank run dry and a table query left."""
    from hera_sym.sim.scenarios import Phase, Scenario, shipped_scenarios

    direct, _, c = pair
    cases = [load_scenario(n) for n in shipped_scenarios()]
    cases.append(Scenario(name="dry", description="", path=None, duration_s=600.0,
                          output_step_s=0.5, speed_mps=105.0, altitude_m=3000.0,
                          mass_kg=ac.zero_fuel_mass + 5.0,
                          phases=(Phase(altitude_m=3000.0, speed_mps=105.0),)))
    # started 500 m above the tables' 13 km (as test_simulate's table test)
    from hera_sym.analysis.trim import trim
    from hera_sym.control.closed_loop import CL_STATES

    high = direct.cl.initial_state(trim(ac, speed=105.0, altitude=3000.0, mass=26000.0), c)
    CL_STATES.view(high).z_E = -13500.0
    cases.append(Scenario(name="high", description="", path=None, duration_s=100.0,
                          output_step_s=0.5, speed_mps=105.0, altitude_m=13500.0,
                          mass_kg=26000.0, phases=(Phase(altitude_m=13500.0, speed_mps=105.0),)))
    starts = {"high": high}
    scan = direct._segment()
    kinds = []

    def python_decides(*args):
        *out, stopped, failure = scan(*args)
        kinds.append(stopped)
        return (*out, cvode.CHECK_FAILED, failure)

    for sc in cases:
        ours = direct.run(sc, c, x0=starts.get(sc.name))
        direct._segment = lambda: python_decides
        try:
            theirs = direct.run(sc, c, x0=starts.get(sc.name))
        finally:
            del direct._segment
        assert ours.error == theirs.error and ours.notes == theirs.notes, sc.name
        assert np.array_equal(ours.t, theirs.t) and np.array_equal(ours.phase, theirs.phase)
        assert np.array_equal(ours.x, theirs.x), sc.name
    # every kind of stop was met: phase ends, a run's end and failed checks
    assert {0, cvode.CHECK_FAILED, cvode.PHASE_ENDED} <= set(kinds)
    assert "tank ran dry" in direct.run(cases[-2], c).error
    assert "table query left the data" in direct.run(cases[-1], c, x0=high).error


def test_the_queries_are_tested_once_a_step_and_the_outputs_at_every_point(pair):
    """The C scan evaluates the table queries (the costly part of a point: 30 of them through
    the power plant's tables) at the first point after each CVODE step and, where it stops
    or its call ends, back to the last test; the outputs at every point: on a 0.1 s grid, far
    fewer points are tested than written, and the run is CasADi's integrator's (every point
    tested in Python) to the integrators' tolerance."""
    direct, casadi, c = pair
    sc = load_scenario("decoupling-altitude")
    res, seen = _run_counted(direct, sc, c)
    outputs = sum(k["outputs"] for k in seen)
    checked = sum(k["checked"] for k in seen)
    steps = sum(k["steps"] for k in seen)
    assert outputs == res.t.size - 1 == 1200
    assert len(seen) <= checked < outputs / 4 and steps < outputs / 4
    ref = casadi.run(sc, c)
    assert res.error == ref.error == "" and np.array_equal(res.t, ref.t)
    assert np.max(np.abs(res.y["h"] - ref.y["h"])) < 1e-3
    assert np.max(np.abs(res.y["V"] - ref.y["V"])) < 1e-4


@pytest.mark.parametrize("step, speed", [(0.1, 130.0), (0.05, 120.0), (0.25, 140.0)])
def test_a_query_failing_between_tested_points_stops_the_run_at_the_first_failing_point(
        pair, step, speed):
    """Climbs through the envelope tables' top (10 km) on 0.05-0.25 s grids: the point that
    fails the test is one whose queries the C scan had left for the next step (without going
    back, the 0.1 s run stopped six points late); the scan goes back over the points since
    its last test and stops at the first that fails, where a test of every point (CasADi's
    integrator, scanned in Python) stops the same run."""
    from hera_sym.sim.scenarios import Phase, Scenario

    direct, casadi, c = pair
    sc = Scenario(name="high", description="", path=None, duration_s=120.0,
                  output_step_s=step, speed_mps=speed, altitude_m=9950.0, mass_kg=24000.0,
                  phases=(Phase(altitude_m=10300.0, speed_mps=speed),))
    res, seen = _run_counted(direct, sc, c)
    ref = casadi.run(sc, c)
    assert "V_y.altitude [m]" in res.error and "outside [0, 10000]" in res.error
    assert res.t.size == ref.t.size and abs(res.t[-1] - ref.t[-1]) < 1e-9
    assert res.error.split(" (h = ")[0] == ref.error.split(" (h = ")[0]  # the same time
    assert res.y["h"][-1] <= 10000.0  # the last point kept is inside the tables
    assert sum(k["checked"] for k in seen) < sum(k["outputs"] for k in seen)


def test_the_compiled_outputs_and_queries_are_the_point_function_s_to_the_bit(pair, ac):
    """``sim_y`` (the outputs, at every output point) and ``sim_q`` (the table queries, where
    the scan tests them) are generated from the expressions of the point function the
    virtual machine evaluates, tables as C kernels: the same values as CasADi's interpolants
    to the kernels' 1e-12, at the run's own points."""
    import casadi as ca

    direct, _, c = pair
    vm = Simulator(direct.cl, outputs=(), jit=False)
    res = direct.run(load_scenario("decoupling-speed"), c)
    y_f, q_f = (ca.external(n, direct.libraries[1]) for n in cvode.POINT_PARTS)
    p = direct.cl.params.defaults
    for j in (0, 300, 1200):
        args = (res.x[j], res.setpoints[j], c, p)
        y, q = vm._point(x=args[0], r=args[1], c=c, p=p)
        assert np.allclose(np.array(y_f(*args)).ravel(), y.ravel(), rtol=1e-12, atol=1e-9)
        assert np.allclose(np.array(q_f(*args)).ravel(), q.ravel(), rtol=1e-12, atol=1e-9)
        # and the two as one (the start's and CasADi's integrator's point function)
        yj, qj = direct._point(x=args[0], r=args[1], c=c, p=p)
        assert np.array_equal(yj.ravel(), np.array(y_f(*args)).ravel())
        assert np.array_equal(qj.ravel(), np.array(q_f(*args)).ravel())
