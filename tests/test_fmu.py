"""hera-sym fmu: the FMI 2.0 Model Exchange FMUs, checked with FMPy.

The two FMUs are exported once per module (into a temporary folder). The closed-loop FMU is
run with FMPy's CVode for two shipped scenarios, its setpoints given as FMU inputs, and
compared with ``hera-sym sim``; the plant FMU with fixed commands is compared with the actuated
plant integrated natively (CasADi CVODES). Directional derivatives, FMU states, 200
instantiate/reset/run cycles (allocations counted through the FMU's memory callbacks, and the
resident memory before and after) and the one-line errors are checked too.
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import shutil
import signal
import threading
import time
import tomllib
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Model,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.validation import validate_fmu  # noqa: E402
from processes import endless_compiler, ends_soon, kill_when_compiling, runs  # noqa: E402

from hera_sym.analysis.trim import trim  # noqa: E402
from hera_sym.cli import fmu as fmu_cli  # noqa: E402
from hera_sym.cli.main import main  # noqa: E402
from hera_sym.control.closed_loop import CL_STATES, SETPOINTS, closed_loop  # noqa: E402
from hera_sym.control.parameters import CONTROLLER, LIMIT_PAIRS, _check_pairs  # noqa: E402
from hera_sym.core import jit  # noqa: E402
from hera_sym.core.cbuild import CompilerNotFound, find_compiler  # noqa: E402
from hera_sym.core.errors import DataError  # noqa: E402
from hera_sym.export import fmu  # noqa: E402
from hera_sym.model.actuated import ACTUATED_STATES, COMMANDS, actuated_plant  # noqa: E402
from hera_sym.model.plant import PARAMS  # noqa: E402
from hera_sym.sim.scenarios import SCHEDULE_RANGES, load_scenario  # noqa: E402
from hera_sym.sim.simulator import simulator  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
# with the mission's five phases: the FMU takes each phase's setpoints from its switch point
SCENARIOS = ("decoupling-altitude", "climb-stall-protection", "mission")
ISSUE_OUTPUTS = ("V", "h", "theta", "q", "gamma", "delta_e_cmd", "delta_T_cmd", "T_c",
                 "theta_c", "gamma_c", "P_TE", "P_EM", "P_sh", "Phi", "fuel_kerosene",
                 "fuel_h2", "speed_ratio_stall", "soecp", "poecp", "sat_hi", "sat_lo")


@pytest.fixture(scope="module")
def fmus(ac, tmp_path_factory):
    """{what: ExportResult} for both FMUs, exported once."""
    folder = tmp_path_factory.mktemp("fmu")
    return {what: fmu.export_fmu(ac, what, folder / f"{what}.fmu") for what in fmu.WHATS}


@pytest.fixture(scope="module")
def hera_runs(ac):
    sim = simulator(ac)
    c = sim.controller()
    return {name: sim.run(load_scenario(name), c) for name in SCENARIOS}


def _rss_bytes():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


# -- the archive and its model description ---------------------------------------------------
@pytest.mark.parametrize("what", fmu.WHATS)
def test_validate_fmu_reports_no_problems(fmus, what):
    assert validate_fmu(str(fmus[what].path)) == []


@pytest.mark.parametrize("what", fmu.WHATS)
def test_archive_carries_binary_sources_and_no_event_indicators(fmus, what):
    res = fmus[what]
    ident = fmu.IDENTIFIERS[what]
    names = set(zipfile.ZipFile(res.path).namelist())
    assert f"binaries/linux64/{ident}.so" in names
    for src in (fmu.WRAPPER, fmu.CASADI_SOURCE, fmu.MODEL_HEADER, *fmu.FMI_HEADERS):
        assert f"sources/{src}" in names
    assert not any(n.startswith("resources/") for n in names)  # everything is embedded
    md = read_model_description(str(res.path))
    assert md.fmiVersion == "2.0" and md.guid == res.guid
    assert md.numberOfEventIndicators == 0
    assert md.modelExchange.modelIdentifier == ident and md.coSimulation is None
    assert md.modelExchange.providesDirectionalDerivative
    root = ET.fromstring(zipfile.ZipFile(res.path).read("modelDescription.xml"))
    files = [f.get("name") for f in root.find("ModelExchange/SourceFiles")]
    assert files == [fmu.WRAPPER, fmu.CASADI_SOURCE]
    # the limiters' helpers with the simulator's shortcuts (the same bits as the libm's)
    src = zipfile.ZipFile(res.path).read(f"sources/{fmu.CASADI_SOURCE}").decode()
    assert src == jit.fast_helpers(src) and "134217728.0 * ay" in src


def test_closed_loop_variables_follow_the_named_vectors(ac, fmus):
    md = read_model_description(str(fmus["closed-loop"].path))
    by = {v.name: v for v in md.modelVariables}
    cl = closed_loop(ac)
    c = cl.controller_defaults()
    states = [d.variable.derivative.name for d in md.derivatives]
    assert states == list(CL_STATES.names)
    for s in CL_STATES:
        assert by[s.name].initial == "exact" and by[s.name].variability == "continuous"
        assert (by[s.name].unit or "-") == s.unit
        assert by[s.name].description == s.description
    assert [v.name for v in md.modelVariables if v.causality == "input"] == list(SETPOINTS.names)
    assert by["h_c"].unit == "m" and by["V_c"].unit == "m/s"
    assert float(by["track_vy"].min) == 0.0 and float(by["track_vy"].max) == 1.0
    # the setpoints' ranges are a scenario's (V_c from 0: its placeholder while V_y is tracked)
    alt, speed = SCHEDULE_RANGES["altitude_m"], SCHEDULE_RANGES["speed_mps"]
    assert (float(by["h_c"].min), float(by["h_c"].max)) == alt[:2]
    assert (float(by["V_c"].min), float(by["V_c"].max)) == (0.0, speed[1])
    tunable = [v for v in md.modelVariables if v.variability == "tunable"]
    assert [v.name for v in tunable] == list(CONTROLLER.names)
    assert all(v.causality == "parameter" for v in tunable)
    np.testing.assert_array_equal([float(v.start) for v in tunable], c)
    fixed = [v.name for v in md.modelVariables if v.causality == "parameter"
             and v.variability == "fixed"]
    assert fixed == list(PARAMS.names)
    outputs = {o.variable.name for o in md.outputs}
    assert set(ISSUE_OUTPUTS) <= outputs
    # every named output of the closed loop is readable, with its unit
    assert set(cl.output_names) <= set(by)
    assert by["T_c"].unit == "N" and by["P_EM"].unit == "W" and by["Phi"].unit is None
    assert by["der(z_E)"].unit == "m/s" and by["der(u)"].unit == "m/s^2"
    units = {u.name: u for u in md.unitDefinitions}
    assert units["W"].baseUnit.kg == 1 and units["W"].baseUnit.m == 2
    assert units["W"].baseUnit.s == -3


def test_unit_exponents():
    assert fmu.unit_exponents("1/(N*s)") == {"kg": -1, "m": -1, "s": 1}
    assert fmu.unit_exponents("kg*m^2") == {"kg": 1, "m": 2}
    assert fmu.unit_exponents("m/s^2") == {"m": 1, "s": -2}
    with pytest.raises(ValueError):
        fmu.unit_exponents("furlong")


def test_controller_file_sets_the_tunable_start_values(ac, tmp_path):
    user = tmp_path / "ctl.toml"
    user.write_text('K = { value = 0.07, unit = "1/s" }\n')
    model = fmu.closed_loop_model(ac, controller_file=user)
    assert CONTROLLER.view(model.tunable.defaults).K == 0.07


def test_cli_constants_match_the_library():
    assert fmu_cli.WHATS == fmu.WHATS and fmu_cli.IDENTIFIERS == fmu.IDENTIFIERS
    assert (fmu_cli.DEFAULT_SPEED, fmu_cli.DEFAULT_ALTITUDE) == (fmu.DEFAULT_SPEED,
                                                                  fmu.DEFAULT_ALTITUDE)


def test_wrapper_is_package_data():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "hera_sym.export.fmu_c" in cfg["tool"]["setuptools"]["packages"]
    assert "*.c" in cfg["tool"]["setuptools"]["package-data"]["hera_sym.export.fmu_c"]
    assert "fmi2Instantiate" in fmu.wrapper_source()
    extras = cfg["project"]["optional-dependencies"]
    assert any(d.startswith("fmpy") for d in extras["fmu"])
    assert any(d.startswith("fmpy") for d in extras["test"])


# -- behaviour ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", SCENARIOS)
def test_closed_loop_fmu_matches_hera_sim(fmus, hera_runs, name):
    res = hera_runs[name]
    assert not res.error
    start, inputs = fmu.replay_inputs(res)
    out = simulate_fmu(str(fmus["closed-loop"].path), stop_time=float(res.t[-1]),
                       solver="CVode", relative_tolerance=1e-8, output_interval=float(
                           res.t[1] - res.t[0]), start_values=start, input=inputs,
                       output=["h", "V", "Phi", "T_c", "soecp"])
    h = np.interp(res.t, out["time"], out["h"])
    v = np.interp(res.t, out["time"], out["V"])
    # millimetres (the mission's phases switched a step late: 9.8 m and 0.52 m/s)
    assert np.max(np.abs(h - res.y["h"])) < 0.01
    assert np.max(np.abs(v - res.y["V"])) < 1e-3
    assert out["time"][-1] == pytest.approx(res.t[-1])
    # the compiled outputs are the CasADi outputs (at t = 0, same state)
    for key in ("Phi", "T_c", "soecp"):
        assert out[key][0] == pytest.approx(res.y[key][0], rel=1e-9, abs=1e-9)


def test_a_schedule_s_ramps_replay_through_the_fmu(ac, fmus, tmp_path):
    """A ``[schedule]`` ramps its setpoints (one phase an output step): the replay's inputs
    are the setpoints hera flew at its points, linear between them, with no step. FMPy holds
    an input over each of its output intervals at the interval's first value, so the FMU then
    lags a ramp by half an interval: the gap shrinks with FMPy's interval."""
    path = tmp_path / "ramps.toml"
    path.write_text('name = "ramps"\ndescription = ""\nduration_s = 120.0\noutput_step_s = 0.5\n'
                    "[initial]\nspeed_mps = 100.0\naltitude_m = 3000.0\n"
                    "[schedule]\ntime_s = [0.0, 60.0, 120.0]\n"
                    "altitude_m = [3000.0, 3150.0, 3150.0]\nspeed_mps = [100.0, 106.0, 104.0]\n")
    sim = simulator(ac)
    res = sim.run(load_scenario(path), sim.controller())
    assert not res.error and np.ptp(res.setpoint("h_c")) == 150.0
    start, inputs = fmu.replay_inputs(res)
    assert np.array_equal(inputs["time"], res.t)  # no step: the series is continuous
    for name in SETPOINTS.names:
        assert np.array_equal(inputs[name], res.setpoint(name))
    gaps = []
    for interval in (0.5, 0.05):
        out = simulate_fmu(str(fmus["closed-loop"].path), stop_time=120.0, solver="CVode",
                           relative_tolerance=1e-8, output_interval=interval,
                           start_values=start, input=inputs, output=["h"])
        gaps.append(np.max(np.abs(np.interp(res.t, out["time"], out["h"]) - res.y["h"])))
    assert gaps[1] < 0.1 and gaps[1] < gaps[0] / 5.0, gaps


def test_plant_fmu_matches_the_native_plant(ac, fmus):
    ap = actuated_plant(ac)
    op = trim(ac, speed=fmu.DEFAULT_SPEED, altitude=fmu.DEFAULT_ALTITUDE,
              mass=ac.default_mass())
    x0, u0 = ap.trim_state(op)
    u = u0 + COMMANDS.pack({"delta_e_cmd": math.radians(-0.3), "delta_T_cmd": 0.08}) \
        - COMMANDS.pack({"delta_e_cmd": 0.0, "delta_T_cmd": 0.0})
    grid = np.linspace(0.0, 60.0, 121)
    integ = ca.integrator("plant", "cvodes", {"x": ap.x_sym, "p": ca.vertcat(ap.u_sym, ap.p_sym),
                                              "ode": ap.xdot_sym},
                          0.0, grid[1:], {"abstol": 1e-9, "reltol": 1e-10})
    xs = np.hstack([x0[:, None], np.array(integ(x0=x0, p=np.concatenate([u, op.p]))["xf"])])
    h_ref = -ACTUATED_STATES.view(xs).z_E
    v_ref = np.hypot(ACTUATED_STATES.view(xs).u, ACTUATED_STATES.view(xs).w)
    out = simulate_fmu(str(fmus["plant"].path), stop_time=60.0, relative_tolerance=1e-9,
                       output_interval=0.5, start_values=dict(zip(COMMANDS.names, u,
                                                                  strict=True)),
                       output=["h", "V", "theta", "delta_T"])
    assert np.abs(h_ref[-1] - h_ref[0]) > 20.0  # the commands do move the aircraft
    np.testing.assert_allclose(out["time"], grid, atol=1e-9)
    assert np.max(np.abs(out["h"] - h_ref)) < 0.01
    assert np.max(np.abs(out["V"] - v_ref)) < 1e-3
    assert np.max(np.abs(out["theta"] - ACTUATED_STATES.view(xs).theta)) < 1e-5


class _CountingCallbacks:
    """FMI callbacks whose allocations are counted (live blocks and total)."""

    def __init__(self):
        self.live, self.total, self.messages = set(), 0, []
        libc = ctypes.CDLL(None)
        libc.calloc.restype, libc.calloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t] * 2
        libc.free.argtypes = [ctypes.c_void_p]
        self._libc = libc

        def alloc(n, size):
            p = libc.calloc(n, size)
            self.live.add(p)
            self.total += 1
            return p

        def release(p):
            self.live.discard(p)
            libc.free(p)

        def logger(env, name, status, category, message):
            self.messages.append(message.decode())

        self.struct = fmi2CallbackFunctions()
        self.struct.logger = fmi2CallbackLoggerTYPE(logger)
        self.struct.allocateMemory = fmi2CallbackAllocateMemoryTYPE(alloc)
        self.struct.freeMemory = fmi2CallbackFreeMemoryTYPE(release)


def _model(res, tmp_path, callbacks=None):
    md = read_model_description(str(res.path))
    folder = extract(str(res.path), unzipdir=tmp_path / "unzipped")
    m = FMU2Model(guid=md.guid, unzipDirectory=folder,
                  modelIdentifier=md.modelExchange.modelIdentifier, instanceName="t")
    m.instantiate(callbacks=callbacks.struct if callbacks else None)
    return m, {v.name: v.valueReference for v in md.modelVariables}


def test_derivatives_and_directional_derivatives_match_casadi(ac, fmus, tmp_path):
    cl = closed_loop(ac)
    c = cl.controller_defaults()
    CONTROLLER.view(c).K *= 1.5  # a tunable parameter changed before initialization
    op = trim(ac, speed=110.0, altitude=2500.0, mass=ac.default_mass())
    x = cl.initial_state(op, c) * (1.0 + 0.01 * np.sin(np.arange(len(CL_STATES))))
    r = SETPOINTS.pack({"h_c": 2600.0, "V_c": 115.0})
    m, vr = _model(fmus["closed-loop"], tmp_path)
    try:
        m.setReal([vr["K"]], [CONTROLLER.view(c).K])
        m.setReal([vr[n] for n in CL_STATES.names], list(x))
        m.setReal([vr[n] for n in SETPOINTS.names], list(r))
        m.setupExperiment(startTime=0.0)
        m.enterInitializationMode()
        m.exitInitializationMode()
        xdot_ref, y_ref = (np.array(v).ravel() for v in cl.f(x, r, c, cl.params.defaults))
        der = m.getReal([vr[f"der({n})"] for n in CL_STATES.names])
        np.testing.assert_allclose(der, xdot_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(m.getReal([vr[n] for n in cl.output_names]), y_ref,
                                   rtol=1e-12, atol=1e-12)
        jac = np.array(cl.jacobian()(x, r, c, cl.params.defaults))
        unknown = [vr[f"der({n})"] for n in CL_STATES.names]
        for j in (CL_STATES.index("u"), CL_STATES.index("z_E"), CL_STATES.index("xi_T")):
            col = m.getDirectionalDerivative(unknown, [vr[CL_STATES.names[j]]], [1.0])
            np.testing.assert_allclose(col, jac[:, j], rtol=1e-10, atol=1e-12)
        # d(T_c)/d(h_c) from the FMU against CasADi's
        jt = ca.Function("jt", [cl.x_sym, cl.r_sym, cl.c_sym, cl.p_sym],
                         [ca.jacobian(cl.y_sym["T_c"], cl.r_sym)])
        d = m.getDirectionalDerivative([vr["T_c"]], [vr["h_c"]], [1.0])
        assert d[0] == pytest.approx(float(jt(x, r, c, cl.params.defaults)[0]), rel=1e-10)
    finally:
        m.terminate()
        m.freeInstance()


def test_fmu_state_serializes_and_restores(fmus, tmp_path):
    m, vr = _model(fmus["plant"], tmp_path)
    try:
        m.setupExperiment(startTime=0.0)
        m.enterInitializationMode()
        m.exitInitializationMode()
        m.enterContinuousTimeMode()
        state = m.getFMUstate()
        blob = m.serializeFMUstate(state)
        x0 = np.zeros(len(ACTUATED_STATES))
        m.getContinuousStates(x0.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), x0.size)
        moved = x0 * 1.001 + 1e-3  # a nearby state (inside every table)
        m.setContinuousStates(moved.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), x0.size)
        restored = m.deSerializeFMUstate(blob)
        m.setFMUstate(restored)
        back = np.zeros_like(x0)
        m.getContinuousStates(back.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), x0.size)
        np.testing.assert_array_equal(back, x0)
        m.freeFMUstate(state)
        m.freeFMUstate(restored)
    finally:
        m.terminate()
        m.freeInstance()


def _euler_run(m, nx, steps=50, dt=0.05):
    x = np.zeros(nx)
    dx = np.zeros(nx)
    px = x.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    pdx = dx.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    m.setupExperiment(startTime=0.0)
    m.enterInitializationMode()
    m.exitInitializationMode()
    m.newDiscreteStates()
    m.enterContinuousTimeMode()
    m.getContinuousStates(px, nx)
    for k in range(steps):
        m.setTime(k * dt)
        m.getDerivatives(pdx, nx)
        x += dt * dx
        m.setContinuousStates(px, nx)
        m.completedIntegratorStep()
    return x.copy()


def test_200_instantiate_reset_run_cycles_do_not_leak(fmus, tmp_path):
    res = fmus["closed-loop"]
    md = read_model_description(str(res.path))
    folder = extract(str(res.path), unzipdir=tmp_path / "unzipped")
    nx = len(CL_STATES)
    cb = _CountingCallbacks()

    def cycle():
        m = FMU2Model(guid=md.guid, unzipDirectory=folder,
                      modelIdentifier=md.modelExchange.modelIdentifier, instanceName="cycle")
        m.instantiate(callbacks=cb.struct)
        first = _euler_run(m, nx)
        m.reset()
        second = _euler_run(m, nx)
        m.terminate()
        m.freeInstance()
        return first, second

    reference = cycle()
    np.testing.assert_array_equal(reference[0], reference[1])  # reset restores the start
    for _ in range(20):  # warm-up: allocator pools, ctypes caches
        cycle()
    before = _rss_bytes()
    for _ in range(200):
        first, second = cycle()
    after = _rss_bytes()
    np.testing.assert_array_equal(first, reference[0])
    np.testing.assert_array_equal(second, reference[0])
    assert cb.total >= 2 * (1 + 20 + 200)  # the FMU used the callbacks (instance, name)
    assert not cb.live  # every block the FMU allocated was freed
    assert after - before < 4 * 2**20, f"resident memory grew by {(after - before) / 2**20:.1f} MiB"
    assert not cb.messages


def test_misuse_is_an_error_with_a_message(fmus, tmp_path):
    cb = _CountingCallbacks()
    m, vr = _model(fmus["closed-loop"], tmp_path, cb)
    try:
        m.setupExperiment(startTime=0.0)
        m.enterInitializationMode()
        m.exitInitializationMode()
        with pytest.raises(FMICallException):
            m.setReal([vr["zero_fuel_mass"]], [20000.0])  # fixed after initialization
        assert any("zero_fuel_mass cannot be set" in s for s in cb.messages)
        with pytest.raises(FMICallException):
            m.setReal([vr["V"]], [100.0])  # an output
    finally:
        m.freeInstance()
    assert not cb.live


@pytest.mark.parametrize("setup, words", [
    ({"startTime": float("nan")}, "startTime is not finite"),
    ({"startTime": 0.0, "stopTime": float("inf")}, "stopTime is not a finite time"),
    ({"startTime": 10.0, "stopTime": 5.0}, "at or after startTime"),
    ({"startTime": 0.0, "tolerance": -1e-6}, "tolerance is not a positive finite number"),
])
def test_an_experiment_that_is_not_a_finite_time_is_refused(fmus, tmp_path, setup, words):
    """fmi2SetupExperiment took a NaN start time (and fmi2SetTime a NaN time) and every later
    call carried it (found by a review): refused with a message, nothing changed, and a
    finite setup afterwards initializes as before."""
    cb = _CountingCallbacks()
    m, _ = _model(fmus["closed-loop"], tmp_path, cb)
    try:
        with pytest.raises(FMICallException):
            m.setupExperiment(**setup)
        assert any(words in s for s in cb.messages), cb.messages
        _running(m)
        with pytest.raises(FMICallException):
            m.setTime(float("nan"))
        assert any("fmi2SetTime: the time is not finite" in s for s in cb.messages)
        m.setTime(1.0)
    finally:
        m.freeInstance()
    assert not cb.live


# -- what the FMU is given is checked as hera-sym sim checks it ------------------------------
def _running(m):
    m.setupExperiment(startTime=0.0)
    m.enterInitializationMode()
    m.exitInitializationMode()
    m.enterContinuousTimeMode()


def _running_closed_loop(fmus, tmp_path):
    """``(model, value references, callbacks, states)``: a closed-loop instance in
    continuous-time mode with its start states."""
    cb = _CountingCallbacks()
    m, vr = _model(fmus["closed-loop"], tmp_path, cb)
    _running(m)
    return m, vr, cb, _states(m, len(CL_STATES))


def _states(m, n):
    x = np.zeros(n)
    m.getContinuousStates(x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), n)
    return x


def _set_states(m, x):
    x = np.ascontiguousarray(x, float)
    m.setContinuousStates(x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), x.size)


@pytest.mark.parametrize("name,value,words", [
    ("K", -1.0, "K = -1 is outside its range"),
    ("wing_area", 0.0, "wing_area = 0 is outside its range"),
    ("zero_fuel_mass", -1.0, "zero_fuel_mass = -1 is outside its range"),
    ("lift_scale", 10.0, "lift_scale = 10 is outside its range"),
    ("track_vy", 2.0, "track_vy = 2 is outside its range"),
    ("h_c", 20000.0, "h_c = 20000 is outside its range"),
    ("V_c", -5.0, "V_c = -5 is outside its range"),
])
def test_a_parameter_or_input_outside_its_declared_range_is_refused(fmus, tmp_path, name,
                                                                      value, words):
    cb = _CountingCallbacks()
    m, vr = _model(fmus["closed-loop"], tmp_path, cb)
    try:
        before = m.getReal([vr[name]])
        with pytest.raises(FMICallException):
            m.setReal([vr[name]], [value])
        assert any(words in s for s in cb.messages), cb.messages
        assert m.getReal([vr[name]]) == before
    finally:
        m.freeInstance()


@pytest.mark.parametrize("name,value,words", [
    ("z_E", 5000.0, "altitude"),       # h = -5000 m, below the tables
    ("z_E", -20000.0, "altitude"),     # h = 20 000 m, above them
    ("m_ker", -5.0, "kerosene on board"),
    ("m_H2", -1.0, "hydrogen on board"),
    ("m_ker", 9000.0, "kerosene on board"),  # more than the tank holds (5100 kg), as sim
    ("m_H2", 2000.0, "hydrogen on board"),   # refuses a scenario's fuel load
    # h = 10 500 m: inside the plant's tables, above the envelope tables' 10 km (whose edge
    # values the protection would read), as a run stops there (found by a review)
    ("z_E", -10500.0, "V_y.altitude [m] = 1.05e+04 is outside [0, 10000]"),
])
def test_a_state_outside_the_data_is_refused_and_changes_nothing(fmus, tmp_path, name, value,
                                                                 words):
    """In continuous-time mode fmi2SetContinuousStates is refused whole (the states and the
    derivatives stay those before); a start value set one at a time during initialization
    is refused on leaving it, and the mode stays initialization."""
    nx = len(CL_STATES)
    m, vr, cb, x0 = _running_closed_loop(fmus, tmp_path)
    try:
        der0 = m.getReal([vr[f"der({n})"] for n in CL_STATES.names])
        bad = x0.copy()
        bad[CL_STATES.index(name)] = value
        with pytest.raises(FMICallException):
            _set_states(m, bad)
        assert any(words in s and "outside" in s for s in cb.messages), cb.messages
        np.testing.assert_array_equal(_states(m, nx), x0)
        assert m.getReal([vr[f"der({n})"] for n in CL_STATES.names]) == der0
        m.reset()
        m.setupExperiment(startTime=0.0)
        m.enterInitializationMode()
        m.setReal([vr[name]], [value])  # the start values may pass through anything
        cb.messages.clear()
        with pytest.raises(FMICallException):
            m.exitInitializationMode()
        assert any(words in s for s in cb.messages), cb.messages
        m.setReal([vr[name]], [x0[CL_STATES.index(name)]])  # still in initialization: fix it
        m.exitInitializationMode()
    finally:
        m.freeInstance()


def test_a_start_heavier_than_the_mtom_is_refused(ac, fmus, tmp_path):
    """The zero-fuel mass may be set to 0.4-1.0 MTOM before initialization, so with the fuel
    on board the aircraft could start above its maximum take-off mass, which the trim (and so
    hera-sym sim) refuses (found by a review): refused on leaving initialization, naming the
    mass and the MTOM; a zero-fuel mass that keeps the total within it initializes."""
    cb = _CountingCallbacks()
    m, vr = _model(fmus["closed-loop"], tmp_path, cb)
    try:
        fuel = sum(m.getReal([vr["m_ker"], vr["m_H2"]]))
        m.setupExperiment(startTime=0.0)
        m.enterInitializationMode()
        m.setReal([vr["zero_fuel_mass"]], [ac.mtom])
        with pytest.raises(FMICallException):
            m.exitInitializationMode()
        assert any("mass, zero-fuel mass + fuel [kg]" in s and f"{ac.mtom:g}" in s
                   for s in cb.messages), cb.messages
        # lighter than the envelope tables' mass axis (the dataset's zero-fuel mass to the
        # MTOM, as docs/guide/fmu.md says): refused too
        m.setReal([vr["zero_fuel_mass"]], [15000.0])
        cb.messages.clear()
        with pytest.raises(FMICallException):
            m.exitInitializationMode()
        assert any("mass [kg] = " in s and "is outside [22000, 27600]" in s
                   for s in cb.messages), cb.messages
        m.setReal([vr["zero_fuel_mass"]], [ac.mtom - fuel - 1.0])
        m.exitInitializationMode()
    finally:
        m.freeInstance()


def test_limits_that_must_stay_apart_are_refused_as_in_a_controller_file(fmus, tmp_path):
    """The pairs of LIMIT_PAIRS (theta_c_max above theta_c_min by 4 angle_width,
    descent_rate_max above descent_rate_min), each value inside its own range: refused on
    leaving initialization (the start values are set one at a time before, in any order) and
    at any set of values once running, with the message hera-sym gives for a controller
    file; the plant FMU has none."""
    cb = _CountingCallbacks()
    m, vr = _model(fmus["closed-loop"], tmp_path, cb)
    names = list(CONTROLLER.names)
    try:
        values = dict(zip(names, m.getReal([vr[n] for n in names]), strict=True))
        m.setupExperiment(startTime=0.0)
        m.enterInitializationMode()
        m.setReal([vr["theta_c_min"]], [0.0])
        m.setReal([vr["theta_c_max"]], [0.0])
        with pytest.raises(FMICallException):
            m.exitInitializationMode()
        with pytest.raises(DataError) as cli:
            _check_pairs("controller.toml", {**values, "theta_c_min": 0.0, "theta_c_max": 0.0})
        said = str(cli.value).split(": ", 1)[1]
        assert "by at least 4 angle_width" in said
        assert any(said in s for s in cb.messages), (said, cb.messages)
        m.setReal([vr["theta_c_max"]], [0.3])  # still in initialization: fix it
        m.exitInitializationMode()
        low, high = m.getReal([vr["descent_rate_min"], vr["descent_rate_max"]])
        der = [vr[f"der({n})"] for n in CL_STATES.names]
        der0 = m.getReal(der)
        cb.messages.clear()
        with pytest.raises(FMICallException):
            m.setReal([vr["descent_rate_max"]], [low - 1.0])
        assert any("descent_rate_max must exceed descent_rate_min" in s for s in cb.messages)
        assert m.getReal([vr["descent_rate_min"], vr["descent_rate_max"]]) == [low, high]
        assert m.getReal(der) == der0
        m.setReal([vr["descent_rate_min"], vr["descent_rate_max"]], [high + 1.0, high + 2.0])
        assert m.getReal([vr["descent_rate_min"], vr["descent_rate_max"]]) == [high + 1.0,
                                                                                high + 2.0]
    finally:
        m.freeInstance()

    def header(what):  # the pairs are generated from LIMIT_PAIRS
        return zipfile.ZipFile(fmus[what].path).read(f"sources/{fmu.MODEL_HEADER}").decode()

    assert f"#define HERA_NPAIRS {len(LIMIT_PAIRS)}" in header("closed-loop")
    assert "#define HERA_NPAIRS 0" in header("plant")


def test_a_refused_set_of_two_values_sets_neither(fmus, tmp_path):
    cb = _CountingCallbacks()
    m, vr = _model(fmus["closed-loop"], tmp_path, cb)
    try:
        _running(m)
        m.enterEventMode()
        der = [vr[f"der({n})"] for n in CL_STATES.names]
        k, der0 = m.getReal([vr["K"]])[0], m.getReal(der)
        with pytest.raises(FMICallException):
            m.setReal([vr["K"], vr["K_TP"]], [1.2 * k, -1.0])  # the second is refused
        assert m.getReal([vr["K"]])[0] == k and m.getReal(der) == der0
        m.setReal([vr["K"], vr["h_c"]], [1.2 * k, 3100.0])  # both valid: both taken, fresh
        assert m.getReal([vr["K"]])[0] == 1.2 * k and m.getReal(der) != der0
    finally:
        m.freeInstance()


@pytest.mark.parametrize("field", ["mode", "time", "state"])
def test_an_altered_serialized_state_is_refused_and_the_host_survives(fmus, tmp_path, field):
    """A serialized state whose mode field indexes no mode (before: a refused call after
    restoring it read past a table and crashed the importing process), whose time is not
    finite or whose state leaves the data is refused; the instance runs on unchanged."""
    import struct

    nx = len(CL_STATES)
    m, vr, cb, x0 = _running_closed_loop(fmus, tmp_path)
    try:
        blob = bytearray(m.serializeFMUstate(m.getFMUstate()))
        nv = len(blob) - len(fmu.SERIAL_MAGIC) - 1 - len(fmus["closed-loop"].guid) - 1 - 16
        nv //= 8  # the snapshot: time, the nv variables, the mode (padded to 8 bytes)
        start = len(blob) - (8 + 8 * nv + 8)
        assert struct.unpack("d", blob[start:start + 8])[0] == 0.0  # the time
        assert struct.unpack("i", blob[len(blob) - 8:len(blob) - 4])[0] == 3  # continuous
        i = start + 8 + 8 * CL_STATES.index("z_E")
        assert struct.unpack("d", blob[i:i + 8])[0] == x0[CL_STATES.index("z_E")]
        if field == "mode":
            blob[len(blob) - 8:len(blob) - 4] = struct.pack("i", 99)
        elif field == "time":
            blob[start:start + 8] = struct.pack("d", math.nan)
        else:  # z_E, the altitude's state: 20 km
            blob[i:i + 8] = struct.pack("d", -20000.0)
        with pytest.raises(FMICallException):
            m.deSerializeFMUstate(bytes(blob))
        assert cb.messages and "fmi2DeSerializeFMUstate" in cb.messages[-1]
        with pytest.raises(FMICallException):  # a refused call afterwards: logged, no crash
            m.setReal([vr["V"]], [1.0])
        np.testing.assert_array_equal(_states(m, nx), x0)
    finally:
        m.freeInstance()


# -- command line and errors ------------------------------------------------------------------
def test_cli_writes_default_file_and_json(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["fmu", "--what", "plant", "--json", "--speed", "100", "--altitude",
                 "2000"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["file"] == "hera_plant.fmu" and (tmp_path / "hera_plant.fmu").is_file()
    assert out["inputs"] == list(COMMANDS.names) and out["event_indicators"] == 0
    assert out["states"] == list(ACTUATED_STATES.names)
    assert out["start"] == {"speed_mps": 100.0, "altitude_m": 2000.0,
                            "mass_kg": pytest.approx(26000.0)}
    assert out["export_time_s"] > 0 and out["size_bytes"] > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hera_plant.fmu"]


def test_missing_compiler_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    assert main(["fmu", "--out", "x.fmu"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "C compiler" in err and "not found" in err
    assert list(tmp_path.iterdir()) == []


def test_no_compiler_on_path_is_one_line(monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(CompilerNotFound, match="no C compiler found"):
        find_compiler()


def test_failed_build_names_its_log(ac, tmp_path, monkeypatch, capsys):
    fake = tmp_path / "badcc"
    fake.write_text("#!/bin/sh\necho 'model.c:1:1: error: something broke' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("CC", str(fake))
    assert main(["fmu", "--what", "plant", "--out", "out/p.fmu"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "building the FMU binary failed" in err
    log = tmp_path / "out" / "p.build.log"
    assert str(log) in err or "out/p.build.log" in err
    assert "something broke" in log.read_text()
    first = log.read_text().splitlines()[0]
    assert first.startswith("# ") and first == fmu.BUILD_LOG_MARKER  # hera's own log
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["p.build.log"]
    # the next failed build replaces hera's log; a build that succeeds removes it
    fake.write_text("#!/bin/sh\necho 'model.c:2:1: error: broke again' >&2\nexit 1\n")
    assert main(["fmu", "--what", "plant", "--out", "out/p.fmu"]) == 2
    assert "broke again" in log.read_text() and "something broke" not in log.read_text()
    monkeypatch.delenv("CC")
    capsys.readouterr()
    assert main(["fmu", "--what", "plant", "--out", "out/p.fmu"]) == 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["p.fmu"]


@pytest.mark.parametrize("kind", ["file", "folder"])
def test_a_user_s_file_or_folder_named_like_the_build_log_is_refused_before_building(
        ac, tmp_path, monkeypatch, capsys, kind):
    """``<out stem>.build.log`` that hera did not write (no marker line, or a folder) is the
    user's: refused in one line naming --out and the log before any work (a failed build had
    overwritten the file; a folder made the command fail after the FMU was written)."""
    monkeypatch.chdir(tmp_path)
    fake = tmp_path / "badcc"
    fake.write_text("#!/bin/sh\necho 'model.c:1:1: error: something broke' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    log = tmp_path / "p.build.log"
    if kind == "file":
        log.write_text("my notes\n")
    else:
        log.mkdir()
    monkeypatch.setattr(fmu, "closed_loop_model", lambda *a, **k: pytest.fail("not refused"))
    monkeypatch.setattr(fmu, "plant_model", lambda *a, **k: pytest.fail("not refused"))
    assert main(["fmu", "--what", "plant", "--out", "p.fmu"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out p.fmu" in err and "p.build.log" in err, err
    assert (log.read_text() == "my notes\n") if kind == "file" else \
        (log.is_dir() and not list(log.iterdir()))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["badcc", "p.build.log"]


def test_a_start_setpoint_outside_its_declared_range_is_refused_before_building(
        tmp_path, monkeypatch, capsys):
    """--altitude -900 trims (the propulsion data reach -1000 m), but h_c's declared range
    starts at -500 m: the FMU would refuse its own start value. Refused before the build,
    naming the flag and the range of the input, and nothing is written (no folder either)."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(fmu, "_compile", lambda *a, **k: pytest.fail("built"))
    assert main(["fmu", "--altitude", "-900", "--out", "new/sub/a.fmu"]) == 2
    err = capsys.readouterr().err
    h_c = SETPOINTS.signal("h_c")
    assert err.count("\n") == 1 and "--altitude -900" in err, err
    assert f"[{h_c.lower:g}, {h_c.upper:g}] m" in err, err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv, words", [
    (["--altitude", "-200"], "--altitude -200: the start leaves the data the FMU checks along "
                             "a run (V_y.altitude [m] = -200, outside [0, 10000])"),
    (["--altitude", "10300", "--speed", "135", "--mass", "23000"], "--altitude 10300: "),
])
def test_a_start_the_fmu_would_refuse_to_initialize_is_refused_before_building(
        tmp_path, monkeypatch, capsys, argv, words):
    """Within every declared range, a start below the envelope tables' 0 m or above their
    10 km built an FMU that refused to leave initialization (found by a review): the checks
    along a run are evaluated at the start values before the build, naming the trim's flag."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(fmu, "_compile", lambda *a, **k: pytest.fail("built"))
    assert main(["fmu", *argv, "--out", "a.fmu"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err, err
    assert list(tmp_path.iterdir()) == []


def test_a_failed_export_leaves_no_new_folder(tmp_path, monkeypatch, capsys):
    """The output's folders are made when the FMU is written, not before (neither by the
    command line's check that the folder is writable)."""
    monkeypatch.chdir(tmp_path)
    assert main(["fmu", "--speed", "1000", "--out", "newdir/sub/a.fmu"]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "file").write_text("")
    assert main(["fmu", "--out", "file/a.fmu"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out file/a.fmu" in err and "not a folder" in err


def test_hera_fmi2_headers_must_hold_the_headers(tmp_path, monkeypatch):
    """A folder the user named in $HERA_FMI2_HEADERS is used or refused, never passed over
    for FMPy's headers."""
    for folder in (tmp_path, tmp_path / "missing"):
        monkeypatch.setenv("HERA_FMI2_HEADERS", str(folder))
        with pytest.raises(fmu.FmuError, match=r"^\$HERA_FMI2_HEADERS=.*fmi2Functions\.h"):
            fmu.fmi_headers_folder()
    monkeypatch.delenv("HERA_FMI2_HEADERS")
    fmpy_headers = fmu.fmi_headers_folder()
    own = tmp_path / "headers"
    own.mkdir()
    for h in fmu.FMI_HEADERS:
        shutil.copyfile(fmpy_headers / h, own / h)
    monkeypatch.setenv("HERA_FMI2_HEADERS", str(own))
    assert fmu.fmi_headers_folder() == own


# -- no compiler outlives an export -------------------------------------------------------------
def test_a_compile_that_times_out_stops_its_whole_process_group(ac, tmp_path, monkeypatch):
    """The timeout ends the compiler driver and its children (gcc's cc1): killing the
    driver alone left cc1 running, orphaned."""
    cc, pidfile = endless_compiler(tmp_path)
    monkeypatch.setattr(fmu, "COMPILE_TIMEOUT_S", 1.0)
    try:
        with pytest.raises(fmu.FmuError, match="timeout"):
            fmu.export_fmu(ac, "plant", tmp_path / "p.fmu", cc=str(cc))
        pid = int(pidfile.read_text())
        assert ends_soon(pid), "the compiler's child outlived the export"
        assert not (tmp_path / "p.fmu").exists()
    finally:
        if pidfile.exists() and runs(int(pidfile.read_text())):
            os.kill(int(pidfile.read_text()), signal.SIGKILL)


@pytest.mark.parametrize("signum,status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_export_leaves_no_compiler_running(tmp_path, monkeypatch, capsys,
                                                          signum, status):
    """Ctrl-C or SIGTERM while the compiler runs (signalled once its child, the cc1, has
    written its pid: the compile is under way, no race) ends the whole compiler and leaves
    no FMU and no build log."""
    monkeypatch.chdir(tmp_path)
    cc, pidfile = endless_compiler(tmp_path)
    monkeypatch.setenv("CC", str(cc))
    done = threading.Event()

    def interrupt_when_compiling():
        while not done.is_set():
            if pidfile.exists():
                os.kill(os.getpid(), signum)
                return
            time.sleep(0.01)

    helper = threading.Thread(target=interrupt_when_compiling, daemon=True)
    helper.start()
    try:
        assert main(["fmu", "--what", "plant", "--out", "p.fmu"]) == status
        pid = int(pidfile.read_text())
        assert ends_soon(pid), "the compiler's child outlived the export"
        assert sorted(p.name for p in tmp_path.iterdir()) == ["cc1.pid", "endless-cc"]
        assert capsys.readouterr().err.count("\n") == 1
    finally:
        done.set()
        helper.join()
        if pidfile.exists() and runs(int(pidfile.read_text())):
            os.kill(int(pidfile.read_text()), signal.SIGKILL)


def test_an_export_killed_outright_takes_its_compiler_with_it(tmp_path):
    """``hera-sym fmu`` killed by SIGKILL while the compiler runs (once its child, the cc1,
    has written its pid: no race): no handler runs, and the compiler's group ends with the
    export's process all the same (it ran on, orphaned, until its compile ended)."""
    import subprocess
    import sys

    cc, pidfile = endless_compiler(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "hera_sym", "fmu", "--what", "plant",
                             "--out", str(tmp_path / "p.fmu")], cwd=tmp_path,
                            env={**os.environ, "CC": str(cc)}, stderr=subprocess.PIPE)
    try:
        kill_when_compiling(proc, pidfile)
        assert ends_soon(int(pidfile.read_text())), "the compiler's child outlived the export"
        assert not (tmp_path / "p.fmu").exists()
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
        if pidfile.exists() and runs(int(pidfile.read_text())):
            os.kill(int(pidfile.read_text()), signal.SIGKILL)


def test_bad_out_name_is_a_usage_error(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["fmu", "--out", "model.zip"]) == 2
    assert "expected a file name ending in .fmu" in capsys.readouterr().err


def test_bad_flag_values_are_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["fmu", "--speed", "-3"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--speed expects a positive number" in err


def test_the_closed_loop_fmu_checks_the_powers_of_the_split_it_flies(ac):
    """The closed-loop FMU's range check reads the thrust and fuel tables' queries at the
    powers its plant flies: with the supervisory split of its inputs Phi_c and
    split_command, not the deck's."""
    model = fmu.closed_loop_model(ac)
    x = model.states.defaults
    r = SETPOINTS.pack({**SETPOINTS.unpack(model.inputs.defaults), "V_c": 115.0,
                        "Phi_c": 0.1, "split_command": 1.0})
    q = model.parameters.defaults
    _, y = model.function(x, r, q)
    y = dict(zip(model.outputs.names, np.array(y).ravel(), strict=True))
    checks = np.array(model.checks(x, r, q)).ravel()
    for label, name in (("fuel_hydrogen.electric_power [W]", "P_EM"),
                        ("fuel_kerosene.thermal_power [W]", "P_TE"),
                        ("thrust.shaft_power [W]", "P_sh")):
        assert checks[model.check_labels.index(label)] == pytest.approx(y[name], rel=1e-12)
    deck = np.array(model.checks(x, SETPOINTS.pack({**SETPOINTS.unpack(r), "split_command":
                                                    0.0}), q)).ravel()
    k = model.check_labels.index("fuel_hydrogen.electric_power [W]")
    assert abs(deck[k] - checks[k]) > 1e4  # the deck's split is another one
