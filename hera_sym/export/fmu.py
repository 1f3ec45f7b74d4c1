"""FMI 2.0 Model Exchange export of the closed loop and of the actuated plant.

The paper writes every switch of its controller as a smooth function so that the flight
mechanics and the flight control can run as Functional Mock-up Units on other platforms
(Sect. 1, 4.2, 6). This module exports the same expressions ``hera-sym sim`` integrates:

* ``closed-loop``: :func:`hera_sym.control.closed_loop.closed_loop` ``f(x, r, c, p)``. States
  :data:`~hera_sym.control.closed_loop.CL_STATES`, inputs the setpoints
  :data:`~hera_sym.control.closed_loop.SETPOINTS` (``h_c``, ``V_c``, ``track_vy``, ``Phi_c``,
  ``split_command``), the controller's parameters
  :data:`~hera_sym.control.parameters.CONTROLLER` as *tunable* parameters, the plant's design
  parameters as *fixed* parameters, every named output of the closed loop
  (the main ones with causality ``output``, the others ``local``).
* ``plant``: :func:`hera_sym.model.actuated.actuated_plant` ``f(x, u, p)``, inputs
  ``delta_e_cmd`` [rad] and ``delta_T_cmd`` [-].

How an FMU is made (:func:`export_fmu`):

1. the model as one SX function ``(x, u, q) -> (xdot, y)`` (``q``: tunable then fixed
   parameters) and its forward directional derivative ``(x, u, q, dx, du) -> (dxdot, dy)``
   (``casadi.jtimes``, for ``fmi2GetDirectionalDerivative``);
2. CasADi's C code generation of both (``hera_fmu_casadi.c``: the B-spline tables, gain
   schedules and envelope tables are constants in it);
3. ``hera_fmu_model.h``: sizes, value references, names, start values and the GUID, written
   from the :class:`~hera_sym.core.signals.NamedVector` declarations, as is the
   ``modelDescription.xml`` (names, units, descriptions, causality, variability, start values,
   ranges);
4. the FMI 2.0 entry points: ``hera_sym/export/fmu_c/fmi2_model_exchange.c`` (written for hera);
5. the binary, built with the system C compiler (``$CC``, else ``cc``, ``gcc`` or ``clang``)
   for this platform (``binaries/linux64/<id>.so``), against the FMI 2.0 headers of
   ``$HERA_FMI2_HEADERS`` if set, else of an installed package (FMPy's, from the ``fmu``
   extra); the compiler runs in a process group of its own
   (:class:`~hera_sym.core.cbuild.CompilerGroup`), stopped whole (its ``cc1`` too) on an
   interrupt or a timeout, and when the export's process ends however it ends (SIGKILL
   too), so that no compiler outlives the export;
6. the archive: model description, binary and the C sources (with the headers), written whole;
   the output's missing folders are made only then (or for the log of a failed build).

A failed build leaves its log ``<out stem>.build.log`` (first line :data:`BUILD_LOG_MARKER`);
the next export to the same file replaces it or, built, removes it. A file of that name that
is not such a log (or not a regular file) is the user's: the export refuses to start.
Every start value lies inside its variable's declared min/max (checked before the build).

The FMU reads no files and needs no Python at run time; it has no event indicators (the graph
is continuous). Value references are positions in one array ``[x | xdot | u | q | y]``.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.resources
import importlib.util
import math
import os
import platform
import shlex
import shutil
import stat
import subprocess
import sys
import tempfile
import time
import uuid
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import casadi as ca
import numpy as np

from hera_sym.analysis.trim import trim
from hera_sym.control.closed_loop import CL_OUTPUTS, CL_STATES, SETPOINTS, closed_loop
from hera_sym.control.parameters import LIMIT_PAIRS
from hera_sym.core.cbuild import CompilerGroup, find_compiler
from hera_sym.core.errors import HeraError
from hera_sym.core.interrupts import deferred
from hera_sym.core.jit import fast_helpers
from hera_sym.core.outputs import staged_file, write_text_whole
from hera_sym.core.signals import NamedVector
from hera_sym.model.actuated import ACTUATED_OUTPUTS, actuated_plant
from hera_sym.model.plant import PARAMS, STATES, SUPERVISORY

FMI_VERSION = "2.0"
WHATS = ("closed-loop", "plant")
IDENTIFIERS = {"closed-loop": "hera_closed_loop", "plant": "hera_plant"}
WRAPPER = "fmi2_model_exchange.c"
SERIAL_MAGIC = "hera-fmu-state-1"  # the wrapper's serialized states start with it (and a NUL)
CASADI_SOURCE = "hera_fmu_casadi.c"
MODEL_HEADER = "hera_fmu_model.h"
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
DEFAULT_SPEED, DEFAULT_ALTITUDE = 120.0, 3000.0  # default start trim [m/s], [m]
DEFAULT_STOP_TIME = 100.0  # [s] DefaultExperiment of the model description
DEFAULT_TOLERANCE = 1e-7  # relative tolerance of the DefaultExperiment
CFLAGS = ("-O1", "-fPIC", "-shared", "-fvisibility=hidden", "-std=c99")
COMPILE_TIMEOUT_S = 600.0  # [s] the compiler's process group is stopped after it
BUILD_LOG_MARKER = "# build log of hera-sym fmu (replaced or removed by its next export)"
# the start setpoints come from these flags (named when they lie outside the inputs' ranges)
START_FLAGS = {"h_c": "--altitude", "V_c": "--speed"}
# the start trim's flags, named by the check of the start that fails: (a word of the check's
# label, the flag, its key in FmuModel.operating_point)
_START_TRIM_FLAGS = (("altitude", "--altitude", "altitude_m"), ("mass", "--mass", "mass_kg"),
                     ("speed", "--speed", "speed_mps"))

# causality "output" (the rest of the named outputs are "local" variables)
CLOSED_LOOP_OUTPUTS = (
    "x_E", "theta", "q", "delta_e", "delta_T", "V", "h", "alpha", "gamma", "h_dot", "V_dot",
    "mach", "cas", "mass", "thrust", "gamma_c", "accel_c", "theta_c", "T_c", "T_idle",
    "T_max", "delta_e_cmd", "delta_T_cmd", "P_TE", "P_EM", "P_sh", "Phi", "mdot_ker",
    "mdot_h2", "fuel_kerosene", "fuel_h2", "V_S", "speed_ratio_stall", "V_min", "V_max",
    "sigma_vmin", "sigma_vmax", "sat_hi", "sat_lo", "soecp", "poecp", "speed_weight",
)
PLANT_OUTPUTS = (
    "x_E", "theta", "q", "delta_e", "delta_T", "V", "h", "alpha", "gamma", "h_dot", "mach",
    "cas", "mass", "thrust", "drag", "lift", "load_factor", "P_TE", "P_EM", "P_sh", "Phi",
    "mdot_ker", "mdot_h2", "fuel_kerosene", "fuel_h2",
)


class FmuError(HeraError):
    """The FMU cannot be exported (no compiler, no FMI headers, a failed build)."""


# -- the model to export --------------------------------------------------------------------
@dataclass
class FmuModel:
    """One ODE ``xdot, y = f(x, u, q)`` and the variables of its FMU.

    Attributes
    ----------
    what : "closed-loop" or "plant"
    identifier : str, the FMI model identifier (name of the binary)
    description : str
    states, inputs, tunable, fixed : NamedVector, their defaults are the start values
    outputs : NamedVector, every named output (unit per output)
    main_outputs : names with causality "output"; other outputs are "local" variables,
        outputs named like a state are that state (the state variable is the output)
    function : casadi.Function ``(x, u, q) -> (xdot, y)``
    forward : casadi.Function ``(x, u, q, dx, du) -> (dxdot, dy)``
    checks : casadi.Function ``(x, u, q) -> c``: what ``hera-sym sim`` checks along a run
        (every table query, the fuel on board), refused outside [check_low, check_high]
    check_labels : tuple of str, one per check (for the messages)
    check_low, check_high : arrays of the checks' admissible ranges
    stop_time : float, DefaultExperiment stop time [s]
    operating_point : dict, the trim the start values come from
    pairs : tuple of (lower, upper, width) names of tunable parameters that must stay apart,
        upper - lower >= 4 width (width None: upper >= lower), as
        :data:`~hera_sym.control.parameters.LIMIT_PAIRS` (the closed loop's; the plant has none)
    """

    what: str
    identifier: str
    description: str
    states: NamedVector
    inputs: NamedVector
    tunable: NamedVector
    fixed: NamedVector
    outputs: NamedVector
    main_outputs: tuple
    function: ca.Function
    forward: ca.Function
    checks: ca.Function
    check_labels: tuple
    check_low: np.ndarray
    check_high: np.ndarray
    stop_time: float = DEFAULT_STOP_TIME
    operating_point: dict = field(default_factory=dict)
    pairs: tuple = ()

    @property
    def parameters(self):
        """Tunable then fixed parameters (the vector ``q``)."""
        return self.tunable + self.fixed

    def variables(self):
        """The FMU's variables (:class:`FmuVariable`, in model-description order)."""
        return _variables(self)


def _functions(x, u, q, xdot, y):
    dx, du = ca.SX.sym("dx", x.numel()), ca.SX.sym("du", u.numel())
    f = ca.Function("hera_fmu_eval", [x, u, q], [xdot, y], ["x", "u", "q"], ["xdot", "y"])
    z, dz = ca.vertcat(x, u), ca.vertcat(dx, du)
    fwd = ca.Function("hera_fmu_fwd", [x, u, q, dx, du],
                      [ca.jtimes(xdot, z, dz), ca.jtimes(y, z, dz)],
                      ["x", "u", "q", "dx", "du"], ["dxdot", "dy"])
    return f, fwd


def _checks(ac, x, u, q, states, p, s=None, envelope=None):
    """``(function, labels, low, high)`` of the checks of an FMU (see :class:`FmuModel`): the
    aircraft's table queries at the plant state and actuator positions in ``states`` (a dict
    of symbols), the plant parameters ``p`` and the supervisory power split ``s`` (None: the
    deck's; see ``Aircraft.range_queries``), the closed loop's envelope-table queries
    ``envelope`` (``ClosedLoop.envelope_queries``, as a run checks them; None for the plant),
    the fuel masses (a tank run dry, or more than it holds) and the total mass, at most the
    MTOM (to round-off, as the trim refuses a heavier start)."""
    xp = STATES.vertcat({k: states[k] for k in STATES.names})
    queries = ac.range_queries(xp, ca.vertcat(states["delta_e"], states["delta_T"]), p, s)
    env_labels, env_exprs, env_low, env_high = envelope or ((), (), (), ())
    mass = PARAMS.unpack(p)["zero_fuel_mass"] + states["m_ker"] + states["m_H2"]
    # in this order (the first that fails is named): a load or a mass beyond the aircraft's
    # before the envelope tables' mass axis it also leaves
    c = ca.vertcat(queries, states["m_ker"], states["m_H2"], mass, *env_exprs)
    labels = (*ac.query_labels, "kerosene on board m_ker [kg]", "hydrogen on board m_H2 [kg]",
              "mass, zero-fuel mass + fuel [kg]", *env_labels)
    low = np.concatenate([ac.query_low, [0.0, 0.0, 0.0], env_low])
    # no more than the tanks hold (to round-off, as hera-sym sim refuses a scenario's load)
    high = np.concatenate([ac.query_high, ac.tank_limits(), [ac.mtom * (1 + 1e-12)],
                           env_high])
    return (ca.Function("hera_fmu_check", [x, u, q], [c], ["x", "u", "q"], ["c"]), labels,
            low, high)


def _output_vector(names, table):
    """The FMU's outputs: the signals ``names`` of ``table`` (units, descriptions), start 0."""
    return NamedVector("y", [replace(table.signal(n), default=0.0) for n in names])


def _start_trim(ac, speed, altitude, mass):
    speed = DEFAULT_SPEED if speed is None else float(speed)
    altitude = DEFAULT_ALTITUDE if altitude is None else float(altitude)
    mass = ac.default_mass() if mass is None else float(mass)
    op = trim(ac, speed=speed, altitude=altitude, mass=mass)
    return op, {"speed_mps": speed, "altitude_m": altitude, "mass_kg": mass}


def closed_loop_model(ac, controller_file=None, speed=None, altitude=None, mass=None):
    """The :class:`FmuModel` of the closed loop, starting (bumpless) from the level trim at
    ``speed`` [m/s], ``altitude`` [m], ``mass`` [kg] (defaults 120 m/s, 3000 m, the dataset's
    default mass) with setpoints holding it; controller parameters from the dataset's
    ``controller.toml`` overridden by ``controller_file``."""

    cl = closed_loop(ac)
    c = cl.controller_defaults(controller_file)
    op, where = _start_trim(ac, speed, altitude, mass)
    x0 = cl.initial_state(op, c)
    r0 = SETPOINTS.pack({"h_c": op.altitude, "V_c": op.speed, "track_vy": 0.0})
    q = ca.vertcat(cl.c_sym, cl.p_sym)
    y = ca.vertcat(*cl.y_sym.values())
    f, fwd = _functions(cl.x_sym, cl.r_sym, q, cl.xdot_sym, y)
    rs = SETPOINTS.unpack(cl.r_sym)  # the plant flies the split of these inputs
    checks = _checks(ac, cl.x_sym, cl.r_sym, q, CL_STATES.unpack(cl.x_sym), cl.p_sym,
                     SUPERVISORY.vertcat({n: rs[n] for n in SUPERVISORY.names}),
                     envelope=cl.envelope_queries)
    return FmuModel(
        what="closed-loop", identifier=IDENTIFIERS["closed-loop"],
        description="hera-sym: TECS closed loop of the hybrid-electric regional aircraft "
                    f"({Path(ac.dataset.path).name}): commands generator with envelope "
                    "protection, TECS core with CAA, scheduled inner loops, actuated 3-DoF plant",
        states=_with_starts(CL_STATES, x0), inputs=_with_starts(SETPOINTS, r0),
        tunable=_with_starts(cl.controller, c), fixed=_with_starts(cl.params, op.p),
        outputs=_output_vector(cl.output_names, CL_OUTPUTS),
        main_outputs=CLOSED_LOOP_OUTPUTS, function=f, forward=fwd, checks=checks[0],
        check_labels=checks[1], check_low=checks[2], check_high=checks[3],
        operating_point=where, pairs=LIMIT_PAIRS)


def plant_model(ac, speed=None, altitude=None, mass=None):
    """The :class:`FmuModel` of the open-loop actuated plant, starting at the level trim
    (see :func:`closed_loop_model`) with the commands at their trim values."""

    ap = actuated_plant(ac)
    op, where = _start_trim(ac, speed, altitude, mass)
    x0, u0 = ap.trim_state(op)
    y = ca.vertcat(*ap.out_sym.values())
    f, fwd = _functions(ap.x_sym, ap.u_sym, ap.p_sym, ap.xdot_sym, y)
    checks = _checks(ac, ap.x_sym, ap.u_sym, ap.p_sym, ap.states.unpack(ap.x_sym), ap.p_sym)
    return FmuModel(
        what="plant", identifier=IDENTIFIERS["plant"],
        description="hera-sym: open-loop actuated 3-DoF plant of the hybrid-electric regional "
                    f"aircraft ({Path(ac.dataset.path).name}), elevator and throttle commands "
                    "as inputs",
        states=_with_starts(ap.states, x0), inputs=_with_starts(ap.inputs, u0),
        tunable=NamedVector("q_tunable", []), fixed=_with_starts(ap.params, op.p),
        outputs=_output_vector(ap.output_names, ACTUATED_OUTPUTS),
        main_outputs=PLANT_OUTPUTS, function=f, forward=fwd, checks=checks[0],
        check_labels=checks[1], check_low=checks[2], check_high=checks[3],
        operating_point=where)


def _with_starts(vec, values):
    return vec.with_defaults(dict(zip(vec.names, np.asarray(values, float), strict=True)))


# -- variables -------------------------------------------------------------------------------
@dataclass(frozen=True)
class FmuVariable:
    """One ScalarVariable of the model description.

    ``kind``: state, derivative, input, tunable, fixed, output (causality output), local.
    ``vr``: value reference (position in the FMU's variable array); ``index``: 1-based
    position in ModelVariables; ``derivative``: the state's index for a derivative.
    """

    name: str
    vr: int
    kind: str
    unit: str
    start: float | None
    description: str
    causality: str
    variability: str
    initial: str | None
    index: int = 0
    derivative: int | None = None
    lower: float = -math.inf
    upper: float = math.inf


_KIND_CODES = {"state": 0, "derivative": 1, "input": 2, "tunable": 3, "fixed": 4,
               "output": 5, "local": 5, "hidden": 6}


def _layout(model):
    """Offsets of x, xdot, u, q, y in the variable array and its size."""
    nx, nu, nq = len(model.states), len(model.inputs), len(model.parameters)
    off = {"x": 0, "xdot": nx, "u": 2 * nx, "q": 2 * nx + nu, "y": 2 * nx + nu + nq}
    return off, off["y"] + len(model.outputs)


def _variables(model):
    off, _ = _layout(model)
    main = set(model.main_outputs)
    unknown = main - set(model.states.names) - set(model.outputs.names)
    if unknown:
        raise ValueError(f"{model.identifier}: main output(s) {', '.join(sorted(unknown))} "
                         "are neither states nor outputs")
    out = []

    def add(**kw):
        out.append(FmuVariable(index=len(out) + 1, **kw))

    for i, s in enumerate(model.states):
        add(name=s.name, vr=off["x"] + i, kind="state", unit=s.unit, start=s.default,
            description=s.description, causality="output" if s.name in main else "local",
            variability="continuous", initial="exact")
    for i, s in enumerate(model.states):
        add(name=f"der({s.name})", vr=off["xdot"] + i, kind="derivative",
            unit=_rate_unit(s.unit), start=None, description=f"time derivative of {s.name}",
            causality="local", variability="continuous", initial="calculated",
            derivative=i + 1)
    for i, s in enumerate(model.inputs):
        add(name=s.name, vr=off["u"] + i, kind="input", unit=s.unit, start=s.default,
            description=s.description, causality="input", variability="continuous",
            initial=None, lower=s.lower, upper=s.upper)
    for i, s in enumerate(model.parameters):
        tunable = i < len(model.tunable)
        add(name=s.name, vr=off["q"] + i, kind="tunable" if tunable else "fixed",
            unit=s.unit, start=s.default, description=s.description, causality="parameter",
            variability="tunable" if tunable else "fixed", initial="exact", lower=s.lower,
            upper=s.upper)
    for i, s in enumerate(model.outputs):
        if s.name in model.states:
            continue  # the state variable is this output
        is_out = s.name in main
        add(name=s.name, vr=off["y"] + i, kind="output" if is_out else "local", unit=s.unit,
            start=None, description=s.description,
            causality="output" if is_out else "local", variability="continuous",
            initial="calculated")
    return out


def check_start_values(model, variables=None):
    """Refuse (:class:`FmuError`, one line) a start value outside its variable's declared
    [min, max] (:class:`FmuVariable` ``lower``, ``upper``: the signal's own range), or a
    start that fails the checks along a run (``model.checks``): the FMU would refuse its own
    start. A start setpoint names its flag (:data:`START_FLAGS`), a failed check the start
    trim's (``--altitude``, ``--mass``, ``--speed``)."""
    variables = model.variables() if variables is None else variables
    for v in variables:
        if v.start is None or v.lower <= v.start <= v.upper:
            continue
        unit = "" if v.unit in ("-", "") else f" {v.unit}"
        where = f"[{v.lower:g}, {v.upper:g}]{unit}"
        if v.kind == "input" and v.name in START_FLAGS:
            raise FmuError(f"{START_FLAGS[v.name]} {v.start:g}: the start setpoint {v.name} "
                           f"= {v.start:g}{unit} is outside the FMU's range of {v.name}, "
                           f"{where}")
        raise FmuError(f"the start value {v.name} = {v.start:g}{unit} is outside its declared "
                       f"range {where}: the FMU could not start")
    # ... and the checks along a run (the tables' data, the fuel, the mass) at the start: the
    # FMU would refuse to leave initialization (an altitude below the envelope tables' 0 m)
    q0 = np.concatenate([model.tunable.defaults, model.fixed.defaults])
    c0 = model.checks(model.states.defaults, model.inputs.defaults, q0).full().ravel()
    for label, value, lo, hi in zip(model.check_labels, c0, model.check_low, model.check_high,
                                    strict=True):
        if lo <= value <= hi:
            continue
        op = model.operating_point
        flag = next((f"{f} {op[k]:g}" for word, f, k in _START_TRIM_FLAGS
                     if word in label and k in op), "the start trim")
        raise FmuError(f"{flag}: the start leaves the data the FMU checks along a run "
                       f"({label} = {value:.6g}, outside [{lo:g}, {hi:g}]): it could not "
                       "leave initialization")


_RATE_UNITS = {"-": "1/s", "m": "m/s", "m/s": "m/s^2", "rad": "rad/s", "rad/s": "rad/s^2",
               "kg": "kg/s", "s": "1"}


def _rate_unit(unit):
    """Unit of the time derivative of a quantity in ``unit``."""
    return _RATE_UNITS.get(unit, f"({unit})/s")


# -- units ----------------------------------------------------------------------------------
_BASE = {  # SI base-unit exponents of the symbols hera's units are written with
    "m": {"m": 1}, "s": {"s": 1}, "kg": {"kg": 1}, "rad": {"rad": 1}, "K": {"K": 1},
    "N": {"kg": 1, "m": 1, "s": -2}, "W": {"kg": 1, "m": 2, "s": -3},
    "Pa": {"kg": 1, "m": -1, "s": -2}, "J": {"kg": 1, "m": 2, "s": -2}, "1": {},
}


def unit_exponents(unit):
    """SI base-unit exponents of a unit string such as ``"1/(N*s)"``, ``"kg*m^2"``,
    ``"(m/s)/s"`` (dict ``{"kg": 1, "m": -1, ...}``); ValueError for an unknown symbol."""
    tokens, i = [], 0
    while i < len(unit):
        ch = unit[i]
        if ch in "*/()^":
            tokens.append(ch)
            i += 1
        elif ch == "-" or ch.isdigit():
            j = i + 1
            while j < len(unit) and unit[j].isdigit():
                j += 1
            tokens.append(unit[i:j])
            i = j
        elif ch.isalpha():
            j = i
            while j < len(unit) and unit[j].isalpha():
                j += 1
            tokens.append(unit[i:j])
            i = j
        else:
            raise ValueError(f"unit '{unit}': unexpected '{ch}'")
    pos = 0

    def expr():
        nonlocal pos
        acc = factor()
        while pos < len(tokens) and tokens[pos] in "*/":
            op = tokens[pos]
            pos += 1
            rhs = factor()
            sign = 1 if op == "*" else -1
            for k, v in rhs.items():
                acc[k] = acc.get(k, 0) + sign * v
        return acc

    def factor():
        nonlocal pos
        if pos >= len(tokens):
            raise ValueError(f"unit '{unit}': incomplete")
        tok = tokens[pos]
        pos += 1
        if tok == "(":
            val = expr()
            if pos >= len(tokens) or tokens[pos] != ")":
                raise ValueError(f"unit '{unit}': unbalanced parenthesis")
            pos += 1
        elif tok in _BASE:
            val = dict(_BASE[tok])
        else:
            raise ValueError(f"unit '{unit}': unknown symbol '{tok}'")
        if pos < len(tokens) and tokens[pos] == "^":
            power = int(tokens[pos + 1])
            pos += 2
            val = {k: v * power for k, v in val.items()}
        return val

    res = expr()
    if pos != len(tokens):
        raise ValueError(f"unit '{unit}': unexpected '{tokens[pos]}'")
    return {k: v for k, v in res.items() if v != 0}


def _fmi_unit(unit):
    """The unit attribute of a variable (None for dimensionless '-')."""
    return None if unit in ("-", "") else unit


# -- model description -----------------------------------------------------------------------
def _hera_version():
    try:
        return importlib.metadata.version("hera-sym")
    except importlib.metadata.PackageNotFoundError:
        return "(not installed)"


def _num(v):
    return repr(float(v))


def model_description(model, guid, variables=None):
    """The ``modelDescription.xml`` text of ``model`` (FMI 2.0 Model Exchange)."""
    variables = model.variables() if variables is None else variables
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": FMI_VERSION, "modelName": model.identifier, "guid": guid,
        "description": model.description,
        "generationTool": f"hera-sym {_hera_version()} (CasADi {ca.__version__} C code generation)",
        "variableNamingConvention": "structured", "numberOfEventIndicators": "0"})
    me = ET.SubElement(root, "ModelExchange", {
        "modelIdentifier": model.identifier, "needsExecutionTool": "false",
        "completedIntegratorStepNotNeeded": "true",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "false", "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true", "providesDirectionalDerivative": "true"})
    src = ET.SubElement(me, "SourceFiles")
    for name in (WRAPPER, CASADI_SOURCE):
        ET.SubElement(src, "File", {"name": name})
    units = sorted({u for v in variables if (u := _fmi_unit(v.unit))})
    ud = ET.SubElement(root, "UnitDefinitions")
    for u in units:
        el = ET.SubElement(ud, "Unit", {"name": u})
        ET.SubElement(el, "BaseUnit", {k: str(e) for k, e in sorted(unit_exponents(u).items())})
    cats = ET.SubElement(root, "LogCategories")
    ET.SubElement(cats, "Category", {"name": "logStatusError",
                                     "description": "errors of FMI calls"})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0",
                                              "stopTime": _num(model.stop_time),
                                              "tolerance": _num(DEFAULT_TOLERANCE)})
    mv = ET.SubElement(root, "ModelVariables")
    for v in variables:
        attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.initial is not None:
            attrs["initial"] = v.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        real = {}
        if _fmi_unit(v.unit):
            real["unit"] = v.unit
        if v.derivative is not None:
            real["derivative"] = str(v.derivative)
        if math.isfinite(v.lower):
            real["min"] = _num(v.lower)
        if math.isfinite(v.upper):
            real["max"] = _num(v.upper)
        if v.start is not None:
            real["start"] = _num(v.start)
        ET.SubElement(sv, "Real", real)
    ms = ET.SubElement(root, "ModelStructure")
    outs = ET.SubElement(ms, "Outputs")
    for v in variables:
        if v.causality == "output":
            ET.SubElement(outs, "Unknown", {"index": str(v.index)})
    ders = ET.SubElement(ms, "Derivatives")
    for v in variables:
        if v.kind == "derivative":
            ET.SubElement(ders, "Unknown", {"index": str(v.index)})
    init = ET.SubElement(ms, "InitialUnknowns")
    for v in variables:
        if v.initial == "calculated" and (v.causality == "output" or v.kind == "derivative"):
            ET.SubElement(init, "Unknown", {"index": str(v.index)})
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") \
        + "\n"


# -- C sources --------------------------------------------------------------------------------
def _c_string(text):
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_double(v):
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"start value {v} is not finite")
    return repr(v)


def _c_bound(v):
    v = float(v)
    if math.isnan(v):
        raise ValueError("a bound is NaN")
    return repr(v) if math.isfinite(v) else ("HUGE_VAL" if v > 0 else "-HUGE_VAL")


def model_header(model, guid, variables=None):
    """The generated ``hera_fmu_model.h``: sizes, value references, start values, ranges,
    the checks along a run and the parameter pairs that must stay apart (``model.pairs``)."""
    variables = model.variables() if variables is None else variables
    off, nv = _layout(model)
    vr = {v.name: v.vr for v in variables}
    pairs = [(vr[lo], vr[hi], vr[width] if width else -1) for lo, hi, width in model.pairs]
    pair_units = [model.tunable.unit(lo) for lo, _, _ in model.pairs]
    kinds, names, start = [6] * nv, ["(hidden)"] * nv, [0.0] * nv
    for v in variables:
        kinds[v.vr], names[v.vr] = _KIND_CODES[v.kind], v.name
        if v.start is not None:
            start[v.vr] = v.start
    lower, upper = [-math.inf] * nv, [math.inf] * nv
    for v in variables:
        lower[v.vr], upper[v.vr] = v.lower, v.upper
    for i, s in enumerate(model.outputs):  # hidden duplicates of states: names for messages
        if names[off["y"] + i] == "(hidden)":
            names[off["y"] + i] = s.name
    fns = (model.function, model.forward, model.checks)
    sz = {"ARG": max(max(fn.sz_arg() for fn in fns), 5), "RES": max(fn.sz_res() for fn in fns),
          "IW": max(fn.sz_iw() for fn in fns), "W": max(fn.sz_w() for fn in fns)}
    nc = len(model.check_labels)
    lines = [
        f"/* generated by hera_sym.export.fmu for {model.identifier}: do not edit */",
        "#ifndef HERA_FMU_MODEL_H", "#define HERA_FMU_MODEL_H",
        f"#define HERA_MODEL_IDENTIFIER {_c_string(model.identifier)}",
        f"#define HERA_GUID {_c_string(guid)}",
        f"#define HERA_NX {len(model.states)}", f"#define HERA_NU {len(model.inputs)}",
        f"#define HERA_NQ {len(model.parameters)}", f"#define HERA_NY {len(model.outputs)}",
        *[f"#define HERA_SZ_{k} {v}" for k, v in sz.items()],
        "#define HERA_EVAL hera_fmu_eval", "#define HERA_FWD hera_fmu_fwd",
        "#define HERA_CHECK hera_fmu_check", f"#define HERA_NC {nc}",
        f"#define HERA_SERIAL_MAGIC {_c_string(SERIAL_MAGIC)}",
        f"static const double HERA_START[{nv}] = {{",
        *[f"  {_c_double(v)}," for v in start], "};",
        f"static const int HERA_VR_KIND[{nv}] = {{",
        *[f"  {k}," for k in kinds], "};",
        f"static const char *const HERA_VR_NAME[{nv}] = {{",
        *[f"  {_c_string(n)}," for n in names], "};",
        f"static const double HERA_NOMINAL[{len(model.states)}] = {{",
        *["  1.0," for _ in model.states], "};",
        "/* admissible range of every variable (declared min/max; +-HUGE_VAL: none) */",
        f"static const double HERA_VR_MIN[{nv}] = {{", *[f"  {_c_bound(v)}," for v in lower], "};",
        f"static const double HERA_VR_MAX[{nv}] = {{", *[f"  {_c_bound(v)}," for v in upper], "};",
        "/* the checks along a run: table queries and fuel, refused outside [low, high] */",
        f"static const double HERA_CHECK_LOW[{nc}] = {{",
        *[f"  {_c_bound(v)}," for v in model.check_low], "};",
        f"static const double HERA_CHECK_HIGH[{nc}] = {{",
        *[f"  {_c_bound(v)}," for v in model.check_high], "};",
        f"static const char *const HERA_CHECK_NAME[{nc}] = {{",
        *[f"  {_c_string(n)}," for n in model.check_labels], "};",
        "/* tunable limits that must stay apart (hera_sym.control.parameters.LIMIT_PAIRS):",
        "   value references of {lower, upper, width}, upper - lower >= 4 width (width -1:",
        "   upper >= lower), and the unit of the pair */",
        f"#define HERA_NPAIRS {len(pairs)}",
        f"static const int HERA_PAIR_VR[{max(len(pairs), 1)}][3] = {{",
        *[f"  {{{lo}, {hi}, {width}}}," for lo, hi, width in pairs or [(0, 0, -1)]], "};",
        f"static const char *const HERA_PAIR_UNIT[{max(len(pairs), 1)}] = {{",
        *[f"  {_c_string(u)}," for u in pair_units or [""]], "};",
        "#endif", ""]
    return "\n".join(lines)


def wrapper_source():
    """Text of the FMI 2.0 wrapper shipped in ``hera_sym/export/fmu_c`` (package data)."""
    return (importlib.resources.files("hera_sym.export") / "fmu_c" / WRAPPER).read_text("utf-8")


def fmi_headers_folder():
    """Folder with the FMI 2.0 headers: ``$HERA_FMI2_HEADERS`` when it is set (it must hold
    them: a folder the user named is never passed over), else FMPy's ``c-code``."""
    env = os.environ.get("HERA_FMI2_HEADERS", "").strip()
    if env:
        folder = Path(env).expanduser()
        if not folder.is_dir():
            raise FmuError(f"$HERA_FMI2_HEADERS={env}: not a folder, expected a folder holding "
                           f"the FMI 2.0 headers ({', '.join(FMI_HEADERS)})")
        missing = [h for h in FMI_HEADERS if not (folder / h).is_file()]
        if missing:
            raise FmuError(f"$HERA_FMI2_HEADERS={env}: no {', '.join(missing)} there, expected "
                           "the folder holding the FMI 2.0 headers")
        return folder
    spec = importlib.util.find_spec("fmpy")
    if spec is not None and spec.origin:
        folder = Path(spec.origin).parent / "c-code"
        if all((folder / h).is_file() for h in FMI_HEADERS):
            return folder
    raise FmuError("FMI 2.0 headers not found: install the fmu extra "
                   "(pip install 'hera-sym[fmu]', FMPy ships them) or set HERA_FMI2_HEADERS to a "
                   "folder holding fmi2Functions.h")


def _casadi_sources(model, folder):
    cg = ca.CodeGenerator(CASADI_SOURCE, {"with_header": True, "with_export": False,
                                          "verbose": False})
    cg.add(model.function)
    cg.add(model.forward)
    cg.add(model.checks)
    cg.generate(str(folder) + os.sep)
    source = folder / CASADI_SOURCE  # the shortcuts of the limiters' helpers, as the jit's
    source.write_text(fast_helpers(source.read_text()))
    return [source, folder / CASADI_SOURCE.replace(".c", ".h")]


def _guid(model, variables, casadi_files):
    h = hashlib.sha256()
    h.update(model.identifier.encode())
    for v in variables:
        h.update(repr((v.name, v.vr, v.kind, v.unit, v.start, v.causality)).encode())
    h.update(repr(model.pairs).encode())
    for path in casadi_files:
        h.update(path.read_bytes())
    h.update(wrapper_source().encode())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=4)) + "}"


# -- build ------------------------------------------------------------------------------------
def fmi_platform():
    """The FMI 2.0 platform folder and binary suffix of this machine."""
    bits = "64" if sys.maxsize > 2**32 else "32"
    if sys.platform.startswith("linux"):
        return f"linux{bits}", ".so"
    if sys.platform == "darwin":
        return f"darwin{bits}", ".dylib"
    raise FmuError(f"FMU export builds binaries for Linux and macOS only, not {sys.platform} "
                   f"({platform.machine()})")


def _run_compiler(cmd, tmp):
    """Run the compiler command ``cmd`` in a :class:`~hera_sym.core.cbuild.CompilerGroup`,
    its temporary files in the build folder ``tmp``, for at most :data:`COMPILE_TIMEOUT_S`
    [s]: ``(output, None)`` when it built, ``(output, why not)`` when it did not. A timeout or
    an interrupt (Ctrl-C, SIGTERM: the exception is raised on) stops the whole group (the
    driver's ``cc1``, ``as``, ``ld``), and so does this process's end, however it ends: no
    compiler outlives the export (an interrupt while it starts waits until it is known)."""
    try:
        group = CompilerGroup()
    except OSError as err:  # no /bin/sh, no processes left
        return str(err), "not started"
    with group:
        proc = None
        try:
            with deferred():
                proc = group.popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   text=True, errors="replace",
                                   env={**os.environ, "TMPDIR": str(tmp)})
            output = proc.communicate(timeout=COMPILE_TIMEOUT_S)[0]
        except subprocess.TimeoutExpired:
            group.kill()
            return proc.communicate()[0], f"timeout after {COMPILE_TIMEOUT_S:g} s"
        except BaseException as err:
            if proc is None and isinstance(err, OSError):
                return str(err), "not started"
            if proc is not None:
                group.kill()
                proc.wait()
                proc.stdout.close()
            raise
    return output, (f"exit status {proc.returncode}" if proc.returncode else None)


def _log_taken(path):
    """Why hera may not write its build log to ``path`` (a folder, not a regular file, a
    file whose first line is not :data:`BUILD_LOG_MARKER`: the user's), or None: there is
    nothing there or an earlier log of hera's."""
    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):
        return None
    if stat.S_ISDIR(st.st_mode):
        return "a folder"
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file"
    try:
        with open(path, "rb") as fh:
            first = fh.readline(len(BUILD_LOG_MARKER) + 2)
    except OSError as err:
        return f"a file hera-sym cannot read ({err.strerror or err})"
    if first.rstrip(b"\r\n") != BUILD_LOG_MARKER.encode():
        return "a file hera-sym fmu did not write"
    return None


def _check_log(log_path, out):
    """Refuse (before any work) an ``--out`` whose build log path holds the user's data."""
    why = _log_taken(log_path)
    if why is not None:
        raise FmuError(f"--out {out}: {log_path} (where a failed build writes its log) is {why}"
                       ": move it away or choose another --out")


def _compile(cmd, tmp, log_path, out):
    """Build the binary with ``cmd`` (temporary files in the build folder ``tmp``). A failed
    build writes its log to ``log_path`` (whole, hera's own log only: never a user's file)
    and raises :class:`FmuError` naming it."""
    output, failure = _run_compiler(cmd, tmp)
    if failure is None:
        return
    first = next((ln.strip() for ln in output.splitlines() if "error" in ln.lower()),
                 output.strip().splitlines()[0] if output.strip() else "no message")
    what = f"building the FMU binary failed ({failure}: {first[:160]})"
    why = _log_taken(log_path)
    if why is not None:  # the user's file took the log's name during the build
        raise FmuError(f"{what}; no log written: --out {out}: {log_path} is {why}")
    write_text_whole(log_path, f"{BUILD_LOG_MARKER}\n$ {shlex.join(cmd)}\n{output}")
    raise FmuError(f"{what}; the compiler's output is in {log_path}")


# -- export -----------------------------------------------------------------------------------
@dataclass
class ExportResult:
    """What :func:`export_fmu` wrote and how long it took."""
    path: Path
    model: FmuModel
    guid: str
    variables: list
    platform: str
    compiler: str
    codegen_time_s: float
    compile_time_s: float
    total_time_s: float
    size_bytes: int

    def summary(self):
        """The ``hera-sym fmu --json`` object."""
        by = {}
        for v in self.variables:
            by.setdefault(v.kind, []).append(v.name)
        return {
            "file": str(self.path), "what": self.model.what,
            "model_identifier": self.model.identifier, "guid": self.guid,
            "fmi_version": FMI_VERSION, "fmi_type": "ModelExchange", "platform": self.platform,
            "compiler": self.compiler, "event_indicators": 0,
            "states": by.get("state", []), "inputs": by.get("input", []),
            "tunable_parameters": by.get("tunable", []),
            "fixed_parameters": by.get("fixed", []), "outputs": by.get("output", []) + [
                v.name for v in self.variables if v.kind == "state" and v.causality == "output"],
            "locals": by.get("local", []) + [
                v.name for v in self.variables if v.kind == "state" and v.causality == "local"],
            "start": self.model.operating_point,
            "codegen_time_s": self.codegen_time_s, "compile_time_s": self.compile_time_s,
            "export_time_s": self.total_time_s, "size_bytes": self.size_bytes,
        }


def default_out(what):
    """Default output file: ``./<model identifier>.fmu`` in the current directory."""
    return Path(f"{IDENTIFIERS[what]}.fmu")


def export_fmu(ac, what="closed-loop", out=None, controller_file=None, speed=None,
               altitude=None, mass=None, cc=None, stop_time=None):
    """Export an FMI 2.0 Model Exchange FMU and return an :class:`ExportResult`.

    Parameters
    ----------
    ac : hera_sym.model.plant.Aircraft
    what : "closed-loop" or "plant"
    out : output file (default ``./hera_closed_loop.fmu`` / ``./hera_plant.fmu``); written
        whole (a temporary file renamed into place), its missing folders made only then;
        nothing is left on failure except the log of a failed build, ``<out stem>.build.log``
        (first line :data:`BUILD_LOG_MARKER`), which the error names and the next export to
        ``out`` replaces or removes. A file of that name that is not such a log is refused
        before any work (it is the user's)
    controller_file : TOML overriding controller parameters (closed loop only)
    speed, altitude, mass : the level trim of the start values [m/s, m, kg]; refused when
        a start value would lie outside its variable's declared range
        (:func:`check_start_values`)
    cc : C compiler command (default ``$CC``, ``cc``, ``gcc`` or ``clang``)
    stop_time : DefaultExperiment stop time [s] (default 100)
    """
    t0 = time.perf_counter()
    if what not in WHATS:
        raise FmuError(f"unknown model '{what}': expected one of {', '.join(WHATS)}")
    if what == "plant" and controller_file is not None:
        raise FmuError("--controller applies to the closed loop only (--what closed-loop)")
    out = Path(default_out(what) if out is None else out)
    if out.suffix.lower() != ".fmu":
        raise FmuError(f"--out {out}: expected a file name ending in .fmu")
    if out.is_dir():  # before the build, not after it
        raise FmuError(f"--out {out}: is a folder, expected a file name ending in .fmu")
    log_path = out.with_name(out.stem + ".build.log")
    _check_log(log_path, out)
    plat, suffix = fmi_platform()
    compiler = find_compiler(cc)
    headers = fmi_headers_folder()
    model = (closed_loop_model(ac, controller_file, speed, altitude, mass)
             if what == "closed-loop" else plant_model(ac, speed, altitude, mass))
    if stop_time is not None:
        model.stop_time = float(stop_time)
    variables = model.variables()
    check_start_values(model, variables)
    with tempfile.TemporaryDirectory(prefix="hera-fmu-") as tmp, \
            tempfile.TemporaryDirectory(prefix="hera-fmu-cc-") as cc_tmp:
        tmp = Path(tmp)  # the archive's content; the compiler's own temporaries in cc_tmp
        src, bindir = tmp / "sources", tmp / "binaries" / plat
        src.mkdir()
        bindir.mkdir(parents=True)
        casadi_files = _casadi_sources(model, src)
        guid = _guid(model, variables, casadi_files)
        (src / MODEL_HEADER).write_text(model_header(model, guid, variables), encoding="utf-8")
        (src / WRAPPER).write_text(wrapper_source(), encoding="utf-8")
        for h in FMI_HEADERS:
            shutil.copyfile(headers / h, src / h)
        (tmp / "modelDescription.xml").write_text(model_description(model, guid, variables),
                                                  encoding="utf-8")
        t1 = time.perf_counter()
        binary = bindir / (model.identifier + suffix)
        cmd = [*compiler, *CFLAGS, f"-I{src}", str(src / WRAPPER), str(src / CASADI_SOURCE),
               "-o", str(binary), "-lm"]
        _compile(cmd, cc_tmp, log_path, out)
        t2 = time.perf_counter()
        with staged_file(out) as staged, zipfile.ZipFile(staged, "w",
                                                        zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(p for p in tmp.rglob("*") if p.is_file()):
                zf.write(path, path.relative_to(tmp).as_posix())
    if os.path.lexists(log_path) and _log_taken(log_path) is None:
        log_path.unlink(missing_ok=True)  # the log of an earlier failed build of this file
    return ExportResult(path=out, model=model, guid=guid, variables=variables, platform=plat,
                        compiler=shlex.join(compiler), codegen_time_s=t1 - t0,
                        compile_time_s=t2 - t1, total_time_s=time.perf_counter() - t0,
                        size_bytes=out.stat().st_size)


# -- replaying a hera run through the FMU -----------------------------------------------------
def replay_inputs(res):
    """``(start_values, inputs)`` to run the closed-loop FMU like the ``hera-sym sim`` result
    ``res`` (:class:`hera_sym.sim.simulator.SimulationResult`) in FMPy's ``simulate_fmu``: the
    initial state by name, and the setpoint schedule as a structured array (``time`` then
    the :data:`SETPOINTS`), linear between the result's points (FMPy interpolates them: a
    ramp of a ``[schedule]``, one phase a step, is followed as hera flew it) with a step,
    a repeated time, where a phase of more than one point starts: its setpoints are in force
    from the switch point on (the last point of the phase before, whose row holds the old
    ones). FMPy holds an input over each output interval at the interval's first value, so
    it follows a ramp half an interval late (a shorter ``output_interval`` follows it closer)."""

    start = {n: float(v) for n, v in zip(CL_STATES.names, res.x[0], strict=True)}
    sp, t = np.asarray(res.setpoints, float), np.asarray(res.t, float)
    ph = np.asarray(res.phase)
    rows = [(t[0], *sp[0])]
    for i in range(t.size - 1):
        starts = ph[i + 1] != ph[i] and np.any(sp[i + 1] != sp[i])
        # a phase of one point (a schedule's step) continues the ramp of the one before
        longer = (i + 2 < t.size and ph[i + 2] == ph[i + 1]) or \
            (i + 2 == t.size and i > 0 and ph[i - 1] == ph[i])
        if starts and longer:
            rows.append((t[i], *sp[i + 1]))
        rows.append((t[i + 1], *sp[i + 1]))
    dtype = [("time", float)] + [(n, float) for n in SETPOINTS.names]
    return start, np.array(rows, dtype=dtype)
