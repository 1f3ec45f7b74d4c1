"""The closed loop as one ``casadi.Function``: actuated plant + commands generator with the
envelope protection + TECS core with CAA + scheduled inner loops (paper Figs. 3 and 5).

Blocks, each a module::

    setpoints (h_c, V_c) -> hera_sym.control.commands     -> gamma_c, (Vdot/g)_c
                         -> hera_sym.control.tecs         -> T_c, theta_c
                         -> hera_sym.control.inner_loops  -> delta_e_cmd, delta_T_cmd
                         -> hera_sym.model.actuated     -> aircraft states

``ClosedLoop.f(x, r, c, p) -> (xdot, y)``: state ``x`` (:data:`CL_STATES`: the actuated
plant's ten states and four controller integrators), setpoints ``r`` (:data:`SETPOINTS`),
controller parameters ``c`` (:data:`hera_sym.control.parameters.CONTROLLER`), plant design
parameters ``p`` (``hera_sym.model.plant.PARAMS``); ``y`` the named outputs
(:attr:`output_names`, units and descriptions in :data:`CL_OUTPUTS`). Everything in it is
smooth: no switch, no comparison, no linear interpolant
(``hera_sym.core.smoothness.nonsmooth_operations`` proves it). Build it once per aircraft
(:func:`closed_loop`); the simulation, Monte Carlo, FMU export and tuning reuse it.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from hera_sym.control import envelope_schedule as es
from hera_sym.control.commands import (
    COMMAND_MEASUREMENTS,
    COMMAND_OUTPUTS,
    COMMAND_PARAMETERS,
    normalized_commands,
)
from hera_sym.control.gain_schedule import load_gain_schedule
from hera_sym.control.inner_loops import (
    INNER_LOOP_MEASUREMENTS,
    INNER_LOOP_OUTPUTS,
    INNER_LOOP_PARAMETERS,
    inner_loops,
)
from hera_sym.control.parameters import CONTROLLER, load_controller
from hera_sym.control.tecs import TECS_MEASUREMENTS, TECS_OUTPUTS, TECS_PARAMETERS, tecs_core
from hera_sym.core.buffered import Buffered
from hera_sym.core.caching import built_once
from hera_sym.core.errors import DataError, HeraError
from hera_sym.core.interrupts import raise_pending
from hera_sym.core.signals import NamedVector, Signal
from hera_sym.core.units import DEG_PER_RAD
from hera_sym.model.actuated import (
    ACTUATED_OUTPUTS,
    ACTUATED_STATES,
    ACTUATOR_MEASUREMENTS,
    ACTUATORS,
    COMMANDS,
    actuator_rates,
    airframe_expressions,
)
from hera_sym.model.atmosphere import G0, sound_speed
from hera_sym.model.plant import PARAMS, SUPERVISORY
from hera_sym.model.propulsion import powerplant

INTEGRATORS = NamedVector("xi", [
    Signal("xi_T", "-", description="TECS thrust integrator, thrust per weight"),
    Signal("xi_L", "rad", description="TECS pitch integrator (energy distribution)"),
    Signal("xi_e", "rad", description="pitch PID integrator (elevator)"),
    Signal("xi_dT", "-", description="throttle PI integrator"),
])
CL_STATES = NamedVector("x", ACTUATED_STATES.signals + INTEGRATORS.signals)
POLE_EXCLUDED = ("x_E", "m_ker", "m_H2")
SETPOINTS = NamedVector("r", [
    # the ranges a scenario accepts (hera_sym.sim.scenarios; V_c from 0, its value while
    # track_vy = 1 leaves it unused): the FMU's inputs declare and check them
    Signal("h_c", "m", description="altitude setpoint", lower=-500.0, upper=15000.0),
    Signal("V_c", "m/s", description="airspeed setpoint (true airspeed)", lower=0.0,
           upper=300.0),
    Signal("track_vy", "-", 0.0, "1: the speed setpoint follows V_y(h, m) (Sect. 4.3)",
           lower=0.0, upper=1.0),
] + list(SUPERVISORY))  # the energy management's power split (default: the deck's)
ENVELOPE_OUTPUTS = NamedVector("y_env", [  # the envelope values the closed loop reports
    Signal("V_S", "m/s", description="1-g stall speed"),
    Signal("speed_ratio_stall", "-", description="V / V_S"),
    Signal("V_y", "m/s", description="best-climb speed"),
])
# the one table of the closed loop's outputs (name, unit, description): the CSV headers, the
# FMU's variables and the docs are made from it; the TECS core's E_dot is the plant's
CL_OUTPUTS = NamedVector("y", ACTUATED_OUTPUTS.signals + COMMAND_OUTPUTS.signals
                         + tuple(s for s in TECS_OUTPUTS if s.name not in ACTUATED_OUTPUTS)
                         + INNER_LOOP_OUTPUTS.signals + ENVELOPE_OUTPUTS.signals)
# parameters of the bumpless-start rootfinder: the actuated state and every closed-loop input
# every input of the closed loop but its state, in the order every integrator of it takes
# them (the simulator's, the tuner's), followed there by SPAN: both run on tau in [0, 1]
CL_PARAMS = SETPOINTS + CONTROLLER + PARAMS
SPAN = NamedVector("span", [Signal("span", "s", description="length of one integration on the "
                                                           "normalized time tau in [0, 1]")])
INIT_PARAMS = ACTUATED_STATES + CL_PARAMS


class StartError(HeraError):
    """No bumpless start exists at a trim: the controller cannot command what the trim
    needs (e.g. a pitch attitude beyond theta_c_max just above the stall speed)."""


class EnvelopeLimits:
    """The envelope boundaries the protection reads (symbolic), from the envelope tables."""
    def __init__(self, tables):
        self.tables = tables

    def min_speed(self, h, m):
        """V_min of the protection [m/s]."""
        return es.protection_min_speed(self.tables, h, m)

    def max_speed(self, h, m):
        """V_max of the protection [m/s]."""
        return es.protection_max_speed(self.tables, h, m)

    def stall_speed(self, h, m):
        """1-g stall speed V_S [m/s]."""
        return es.stall_speed(self.tables, h, m)

    def best_climb_speed(self, h, m):
        """Speed of the maximum rate of climb V_y [m/s]."""
        return es.best_climb_speed(self.tables, h, m)

    def gamma_max(self, h, v, m):
        """Full-throttle steady flight-path angle [rad]."""
        return es.gamma_max(self.tables, h, v, m)


def thrust_limits(ac, speed, altitude, sound_speed, p):
    """(T_idle, T_max) [N]: the plant's thrust at delta_T = 0 and 1 at (V, h)."""
    pp = PARAMS.unpack(p)
    prop = ac.const["propulsion"]
    lims = []
    for throttle in (0.0, 1.0):
        lims.append(powerplant(ac.tables, prop, throttle, speed, altitude, sound_speed,
                               pp["thermal_power_scale"], pp["electric_power_scale"])["thrust"])
    return tuple(lims)


def closed_loop_expressions(ac, envelope, gains, x, r, c, p):
    """Symbolic closed-loop right-hand side and named outputs (dict)."""
    xs, rs, cs = CL_STATES.unpack(x), SETPOINTS.unpack(r), CONTROLLER.unpack(c)
    x_act = ACTUATED_STATES.vertcat({k: xs[k] for k in ACTUATED_STATES.names})
    # the plant at the actuator positions (actuators are states: no algebraic loop)
    s = SUPERVISORY.vertcat({n: rs[n] for n in SUPERVISORY.names})
    xdot_plant, out = airframe_expressions(ac, x_act, p, s)

    def reads(measurements, parameters):  # a block's declared inputs, by name
        return ({n: out[n] for n in measurements.names},
                {n: cs[n] for n in parameters.names})

    m_cmd, c_cmd = reads(COMMAND_MEASUREMENTS, COMMAND_PARAMETERS)
    cmd = normalized_commands(c_cmd, rs, m_cmd, envelope)
    limits = thrust_limits(ac, out["V"], out["h"], sound_speed(out["h"]), p)
    m_tecs, c_tecs = reads(TECS_MEASUREMENTS, TECS_PARAMETERS)
    core_rates, core = tecs_core(c_tecs, cmd, m_tecs, xs, limits)
    m_loop, c_loop = reads(INNER_LOOP_MEASUREMENTS, INNER_LOOP_PARAMETERS)
    loop_rates, loop = inner_loops(c_loop, ac.const, gains, m_loop, core, xs)
    act_rates, targets = actuator_rates(
        ac.const, {k: out[k] for k in ACTUATOR_MEASUREMENTS.names},
        {k: loop[k] for k in COMMANDS.names})
    xdot = ca.vertcat(xdot_plant, ACTUATORS.vertcat(act_rates),
                      INTEGRATORS.vertcat({**core_rates, **loop_rates}))
    v_s = envelope.stall_speed(out["h"], out["mass"])
    y = {**out, **targets, **cmd, **core, **loop,
         "V_S": v_s, "speed_ratio_stall": out["V"] / v_s,
         "V_y": envelope.best_climb_speed(out["h"], out["mass"])}
    return xdot, y


class ClosedLoop:
    """The closed loop of one aircraft with its envelope and gain tables, built once.

    ``envelope_folder`` and ``gains_folder`` (default: the dataset's own tables and its
    ``gains``) must hold tables made for the aircraft data of ``ac``'s dataset, as their
    records say (``envelope.json``, ``records.json``: the dataset's fingerprint), and the
    dataset's own envelope tables for its design parameters; other tables raise
    :class:`~hera_sym.core.errors.DataError`, one line naming the folder and the command
    that makes the dataset's own tables again (for a design's: to make them for the design).

    Attributes
    ----------
    states, setpoints, controller, params : NamedVector
        :data:`CL_STATES`, :data:`SETPOINTS`, :data:`CONTROLLER` (no defaults: load them
        with :meth:`controller_defaults`), the plant's design parameters with defaults.
    f : casadi.Function
        ``f(x, r, c, p) -> (xdot, y)``.
    outputs : casadi.Function
        ``outputs(x, r, c, p)`` with one named output per entry of :attr:`output_names`.
    output_names : tuple of str
    """

    def __init__(self, ac, envelope_folder=None, gains_folder=None):
        self.aircraft = ac
        folder = Path(ac.dataset.path)
        self.envelope_folder = Path(envelope_folder) if envelope_folder else folder
        self.gains_folder = Path(gains_folder) if gains_folder else folder / "gains"
        # a gain set and envelope tables must have been made for this aircraft data, and the
        # dataset's own envelope tables for its design parameters (a design's folders, a
        # study's, hold the tables of that design's parameters, which the record names)
        self.gains = load_gain_schedule(
            self.gains_folder, dataset=folder,
            again=DESIGN_TABLES_AGAIN.format(folder=folder) if gains_folder else None)
        stale = es.stale_reason(
            self.envelope_folder, folder, None if envelope_folder else ac.p_default,
            again=DESIGN_TABLES_AGAIN.format(folder=folder) if envelope_folder else None)
        if stale:  # a controller never flies an aircraft it was not designed for
            raise DataError(stale)
        # the operating limits are the aircraft's (a design's folder holds only its tables)
        self.envelope = EnvelopeLimits(es.load_envelope_tables(
            self.envelope_folder, limits=tuple(ac.operating_limits()[:2])))
        self.states, self.setpoints, self.controller = CL_STATES, SETPOINTS, CONTROLLER
        self.params = ac.params
        x, r = CL_STATES.sym(), SETPOINTS.sym()
        c, p = CONTROLLER.sym(), PARAMS.sym()
        xdot, y = closed_loop_expressions(ac, self.envelope, self.gains, x, r, c, p)
        # the thrust limits query the plant's tables, which record every query for the
        # Aircraft's own range check (built once at load): drop this graph's records
        ac.tables.reset_queries()
        # the envelope tables' queries of this graph, for a run's range check (outside its
        # tables the protection reads their edge values: V_S above their top altitude is not
        # the aircraft's); kept here, and the tables' records dropped (later numeric calls,
        # the tuner's stall speeds, record constants)
        self.envelope_queries = self.envelope.tables.distinct_queries()
        self.envelope.tables.reset_queries()
        self.output_names = tuple(y)
        undeclared = [n for n in y if n not in CL_OUTPUTS]
        if undeclared:  # every output has its unit and description in the one table
            raise ValueError(f"closed-loop outputs not in CL_OUTPUTS: {', '.join(undeclared)}")
        names = ["x", "r", "c", "p"]
        self.x_sym, self.r_sym, self.c_sym, self.p_sym = x, r, c, p
        self.xdot_sym, self.y_sym = xdot, y
        self.f = ca.Function("closed_loop", [x, r, c, p],
                             [xdot, ca.vertcat(*y.values())], names, ["xdot", "y"])
        self.outputs = ca.Function("closed_loop_outputs", [x, r, c, p], list(y.values()),
                                   names, list(y))
        self._init = None

    def controller_defaults(self, user_file=None):
        """Controller parameters from the dataset's ``controller.toml`` and, optionally, a
        user's file overriding some of them (array in :data:`CONTROLLER` order)."""

        return load_controller(self.aircraft.dataset.path, user_file)

    def start_residual(self):
        """``g(x=xi, p=INIT_PARAMS) -> g``: the bumpless start's four equations (T_c - T,
        theta_c - theta, delta_e_cmd - delta_e, delta_T_cmd - delta_T, in N, rad, rad and -)
        in the controller integrators ``xi`` at the actuated state, setpoints, controller
        and plant parameters packed in ``p``; an SX function, built once."""
        if "_init_g" not in self.__dict__:
            y, xs = self.y_sym, CL_STATES.unpack(self.x_sym)
            res = ca.vertcat(y["T_c"] - y["thrust"], y["theta_c"] - y["theta"],
                             y["delta_e_cmd"] - xs["delta_e"], y["delta_T_cmd"] - xs["delta_T"])
            resid = ca.Function("bumpless_residual", [self.x_sym, self.r_sym, self.c_sym,
                                                      self.p_sym], [res])
            xi, par = INTEGRATORS.sym(), INIT_PARAMS.sym()
            pv = INIT_PARAMS.unpack(par)
            xa = ACTUATED_STATES.vertcat({n: pv[n] for n in ACTUATED_STATES.names})
            g = resid(ca.vertcat(xa, xi), SETPOINTS.vertcat({n: pv[n] for n in SETPOINTS.names}),
                      CONTROLLER.vertcat({n: pv[n] for n in CONTROLLER.names}),
                      PARAMS.vertcat({n: pv[n] for n in PARAMS.names}))
            self.__dict__["_init_g"] = ca.Function("cl_init_residual", [xi, par], [g],
                                                   ["x", "p"], ["g"])
        return self.__dict__["_init_g"]

    def start_rootfinder(self):
        """Newton rootfinder of the bumpless start, built once: ``G(x0=xi_guess,
        p=INIT_PARAMS) -> x = xi``, the four controller integrators that make T_c = T,
        theta_c = theta and the inner-loop commands equal to the actuator positions at the
        actuated state in ``p`` (:meth:`start_residual`). Differentiable in every parameter
        (implicit function theorem), so the gradient of a simulated cost includes d x0 / d c
        (``hera_sym.optimize.tecs_cost``)."""
        if self._init is None:
            self._init = ca.rootfinder("cl_init", "newton", self.start_residual(),
                                       START_NEWTON_OPTS)
        return self._init

    def initial_state(self, op, c, r=None, calls=None):
        """Closed-loop state at the trim ``op``, bumpless: actuators at the trim inputs and
        the four integrators solved so that every integrator and actuator rate vanishes and
        the commands equal the trim values (T_c = T, theta_c = theta, delta_cmd = delta).

        ``r`` defaults to holding the trim (h_c = h, V_c = V). ``calls``: the guess's
        outputs and the rootfinder as two :class:`Buffered` calls of the same signatures as
        :meth:`_start_calls` (the simulator's compiled ones, :mod:`hera_sym.sim.start`);
        default the ones on CasADi's VM.
        """
        r = SETPOINTS.pack({"h_c": op.altitude, "V_c": op.speed}) if r is None else r
        # ACTUATED_STATES is STATES + ACTUATORS, CL_STATES that + INTEGRATORS, and
        # INIT_PARAMS ACTUATED_STATES + SETPOINTS + CONTROLLER + PARAMS: concatenations
        x_act = np.concatenate([np.ravel(op.x), np.ravel(op.u)])
        par = np.concatenate([x_act, np.ravel(r), np.ravel(c), np.ravel(op.p)])
        if par.size != len(INIT_PARAMS):
            raise ValueError(f"the start's state, setpoints r, controller c and parameters p "
                             f"have {par.size} entries, expected {len(INIT_PARAMS)}")
        guess_outputs, root = self._start_calls() if calls is None else calls
        (yv,) = guess_outputs(x=np.concatenate([x_act, np.zeros(len(INTEGRATORS))]), r=r, c=c,
                              p=op.p)
        y0 = dict(zip(_GUESS_OUTPUTS, yv.ravel().tolist(), strict=True))
        k_tp = CONTROLLER.view(c).K_TP
        guess = INTEGRATORS.pack({
            "xi_T": y0["thrust"] / (y0["mass"] * G0) + k_tp * y0["E_dot"],
            "xi_L": y0["theta"] - k_tp * y0["L_dot"],
            "xi_e": y0["delta_e"], "xi_dT": y0["delta_T"]})
        try:  # CasADi's newton rootfinder, one call at a time (concurrent calls crashed)
            (xi,) = root(x0=guess, p=par)
        except RuntimeError:
            raise_pending()  # an interrupt inside the rootfinder comes back as a failure
            raise StartError(self._no_start_reason(op, y0, c)) from None
        return np.concatenate([x_act, xi.ravel()])

    def _start_calls(self):
        """The bumpless start's two calls through numpy buffers (built once; :class:`Buffered`
        takes turns between threads): its guess's outputs and its rootfinder."""
        if "_start_fns" not in self.__dict__:
            self.__dict__["_start_fns"] = (
                Buffered(self.start_guess(), ("x", "r", "c", "p"), ("y",)),
                Buffered(self.start_rootfinder(), ("x0", "p"), ("x",)))
        return self.__dict__["_start_fns"]

    def start_guess(self):
        """The outputs the bumpless start's Newton guess reads (:data:`_GUESS_OUTPUTS`), as one
        function of (x, r, c, p) (built once; the whole output vector costs three times
        more)."""
        if "_guess_fn" not in self.__dict__:
            self.__dict__["_guess_fn"] = ca.Function(
                "cl_start_guess", [self.x_sym, self.r_sym, self.c_sym, self.p_sym],
                ca.cse([ca.vertcat(*(self.y_sym[n] for n in _GUESS_OUTPUTS))]),
                ["x", "r", "c", "p"], ["y"])
        return self.__dict__["_guess_fn"]

    @staticmethod
    def _no_start_reason(op, y0, c):
        """Why the bumpless start at ``op`` has no solution (the commands saturate smoothly:
        a trim value at or beyond a command limit cannot be commanded)."""
        cv = CONTROLLER.view(c)
        where = f"no bumpless start at V = {op.speed:.2f} m/s, h = {op.altitude:.0f} m"
        theta = y0["theta"]
        for name, limit, beyond in (("theta_c_max", cv.theta_c_max, theta >= cv.theta_c_max),
                                    ("theta_c_min", cv.theta_c_min, theta <= cv.theta_c_min)):
            near = abs(theta - limit) < 0.01 * abs(cv.theta_c_max - cv.theta_c_min)
            if beyond or near:
                return (f"{where}: the trim's pitch attitude {theta * DEG_PER_RAD:.2f} deg is "
                        f"{'beyond' if beyond else 'at'} the controller's pitch-command limit "
                        f"{name} = {limit * DEG_PER_RAD:.2f} deg (start farther from the "
                        "stall speed, or change the limit in the controller file)")
        return (f"{where}: the controller cannot command this trim (the integrators that "
                "make every command equal the trim have no solution)")

    def jacobian(self):
        """``J(x, r, c, p) -> dxdot/dx`` of the closed loop (exact, built once)."""
        if "_jacobian_fn" not in self.__dict__:
            self.__dict__["_jacobian_fn"] = ca.Function(
                "closed_loop_jacobian", [self.x_sym, self.r_sym, self.c_sym, self.p_sym],
                [ca.jacobian(self.xdot_sym, self.x_sym)], ["x", "r", "c", "p"], ["A"])
        return self.__dict__["_jacobian_fn"]

    def equilibrium_rootfinder(self):
        """Newton rootfinder of the closed loop's own equilibrium, built once:
        ``G(x0=guess, p=[x_E, m_ker, m_H2, r, c, p]) -> x`` the states but the drifting ones
        (:data:`POLE_EXCLUDED`: x_E grows, the fuel burns) at which every other state's rate
        vanishes with the setpoints ``r`` held."""
        if "_equilibrium" not in self.__dict__:
            free = [i for i, n in enumerate(CL_STATES.names) if n not in POLE_EXCLUDED]
            fixed = [i for i, n in enumerate(CL_STATES.names) if n in POLE_EXCLUDED]
            xf, xd = ca.SX.sym("x_free", len(free)), ca.SX.sym("x_drift", len(fixed))
            parts = [None] * len(CL_STATES)
            for k, i in enumerate(free):
                parts[i] = xf[k]
            for k, i in enumerate(fixed):
                parts[i] = xd[k]
            x = ca.vertcat(*parts)
            f = ca.Function("xdot", [self.x_sym, self.r_sym, self.c_sym, self.p_sym],
                            [self.xdot_sym])
            par = ca.vertcat(xd, self.r_sym, self.c_sym, self.p_sym)
            g = f(x, self.r_sym, self.c_sym, self.p_sym)[free]
            self.__dict__["_equilibrium"] = (ca.rootfinder(
                "cl_equilibrium", "newton", {"x": xf, "p": par, "g": g},
                {"abstol": 1e-10, "max_iter": 50}), free, fixed)
        return self.__dict__["_equilibrium"]

    def equilibrium(self, guess, r, c, p=None):
        """The closed loop's equilibrium with the setpoints ``r`` held, Newton from the state
        ``guess`` (its drifting states kept); raises :class:`StartError` when Newton finds
        none from there. A state from which the loop has settled (a long run holding ``r``)
        is a good guess."""
        p = self.params.defaults if p is None else p
        rf, free, fixed = self.equilibrium_rootfinder()
        guess = np.asarray(guess, float)
        par = np.concatenate([guess[fixed], np.ravel(r), np.ravel(c), np.ravel(p)])
        try:
            sol = np.array(rf(guess[free], par)).ravel()
        except RuntimeError:
            raise_pending()
            raise StartError("no closed-loop equilibrium found from the given state") from None
        x = guess.copy()
        x[free] = sol
        return x

    def poles(self, x, r, c, p=None):
        """Closed-loop eigenvalues [1/s] at the state ``x`` (e.g. :meth:`initial_state`),
        from the exact Jacobian, without the states that integrate and feed nothing back
        (x_E, and the fuel masses, whose slow depletion is a drift, not a mode)."""
        p = self.params.defaults if p is None else p
        a = np.array(self.jacobian()(x, r, c, p))
        keep = [i for i, n in enumerate(CL_STATES.names) if n not in POLE_EXCLUDED]
        return np.linalg.eigvals(a[np.ix_(keep, keep)])

    def evaluate(self, x, r, c, p=None):
        """Named outputs at one point as a dict of floats."""
        p = self.params.defaults if p is None else p
        vals = self.outputs(x, r, c, p)
        return {k: float(v) for k, v in zip(self.output_names, vals, strict=True)}


# what the error on a design's table folder made for other aircraft data advises (the
# commands that make the dataset's own tables make them for its own design parameters)
DESIGN_TABLES_AGAIN = ("make them again for the aircraft data of {folder} and the design's "
                       "parameters (a study's: run the study again)")
# the bumpless start's Newton solve (CasADi's newton rootfinder, on the VM or compiled)
START_NEWTON_OPTS = {"abstol": 1e-12, "max_iter": 30}
# the outputs at the trim that the bumpless start's guess and its failure reason read
_GUESS_OUTPUTS = ("thrust", "mass", "E_dot", "L_dot", "theta", "delta_e", "delta_T")


@built_once
def closed_loop(ac, envelope_folder=None, gains_folder=None):
    """The :class:`ClosedLoop` of ``ac`` and the table folders (built once,
    :func:`hera_sym.core.caching.built_once`)."""
    return ClosedLoop(ac, envelope_folder, gains_folder)
