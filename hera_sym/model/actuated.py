"""The actuated plant: the aircraft with its elevator and power-plant response as states.

This is the plant the closed loop integrates and the inner-loop design linearizes::

    delta_e_cmd --> smooth clip [de_min, de_max] --> lag tau_e (rate limit) --+
                                                                              +--> f(x, u, p)
    delta_T_cmd --> smooth clip [0, 1] ----------> lag tau_P (rate limit) --+

State: the plant's eight states (``hera_sym.model.plant.STATES``) followed by the actuator
positions ``delta_e`` [rad] and ``delta_T`` [-] (the power response, Eq. 13's throttle as
the engines deliver it). Inputs: the commands ``delta_e_cmd`` [rad] and ``delta_T_cmd`` [-].
Parameters: the plant's design parameters (``hera_sym.model.plant.PARAMS``).

Each actuator is a first-order lag towards its smoothly clipped command,
``d(delta)/dt = R tanh(((clip(cmd) - delta) / tau) / R)``: the lag time constant ``tau`` from
``aircraft.toml [actuators]``; the position limits from ``[limits]`` (elevator) and [0, 1]
(throttle); a rate limit ``R`` where ``[actuators]`` gives one (``elevator_rate_limit``
[deg/s in the file], ``power_rate_limit`` [1/s]), none otherwise. The tanh limiter has unit slope
at zero rate, so the linearization at a trim is the plain lag. A position starting inside its
limits stays inside them. Everything is smooth (``hera_sym.core.smooth``).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from hera_sym.core.caching import built_once
from hera_sym.core.signals import NamedVector, Signal
from hera_sym.core.smooth import smooth_clip
from hera_sym.model.plant import INPUTS, OUTPUTS, STATES

ACTUATORS = NamedVector("x_act", [
    Signal("delta_e", "rad", description="elevator position (actuator state)"),
    Signal("delta_T", "-", description="throttle as delivered by the power plant (lag state)"),
])
COMMANDS = NamedVector("u_cmd", [
    Signal("delta_e_cmd", "rad", description="elevator command"),
    Signal("delta_T_cmd", "-", description="throttle command"),
])
ACTUATED_STATES = NamedVector("x", STATES.signals + ACTUATORS.signals)
# what the actuators read, by name: their positions (the ACTUATORS states, as the airframe
# reports them) and the COMMANDS (in the closed loop, outputs of the inner loops)
ACTUATOR_MEASUREMENTS = ACTUATORS
ELEVATOR_CLIP_WIDTH = math.radians(0.5)  # [rad] smoothing width of the elevator limits
THROTTLE_CLIP_WIDTH = 0.005  # [-] smoothing width of the throttle limits
ACTUATOR_OUTPUTS = NamedVector("y_act", [  # the actuators' named outputs
    Signal("delta_e", "rad", description="elevator position"),
    Signal("delta_T", "-", description="throttle position"),
    Signal("delta_e_target", "rad", description="elevator command after its limits"),
    Signal("delta_T_target", "-", description="throttle command after its limits"),
])
ACTUATED_OUTPUTS = NamedVector("y", OUTPUTS.signals + ACTUATOR_OUTPUTS.signals)


def actuator_rates(const, positions, commands):
    """Actuator position rates (dict: ``delta_e`` [rad/s], ``delta_T`` [1/s]) and the clipped
    targets (``delta_e_target`` [rad], ``delta_T_target`` [-]) for symbolic or numeric
    ``positions`` ({delta_e, delta_T}) and ``commands`` ({delta_e_cmd, delta_T_cmd})."""
    act, lim = const["actuators"], const["limits"]
    targets = {
        "delta_e": smooth_clip(commands["delta_e_cmd"], math.radians(lim["min_elevator"]),
                               math.radians(lim["max_elevator"]), ELEVATOR_CLIP_WIDTH),
        "delta_T": smooth_clip(commands["delta_T_cmd"], 0.0, 1.0, THROTTLE_CLIP_WIDTH),
    }
    taus = {"delta_e": act["elevator_time_constant"], "delta_T": act["power_time_constant"]}
    limits = {"delta_e": (math.radians(act["elevator_rate_limit"])
                          if "elevator_rate_limit" in act else None),
              "delta_T": act.get("power_rate_limit")}
    rates = {}
    for k in ("delta_e", "delta_T"):
        r = (targets[k] - positions[k]) / taus[k]
        if limits[k] is not None:
            r = limits[k] * ca.tanh(r / limits[k])
        rates[k] = r
    return rates, {"delta_e_target": targets["delta_e"], "delta_T_target": targets["delta_T"]}


def airframe_expressions(ac, x, p, s=None):
    """The plant part of the actuated plant: the derivative of the eight plant states and the
    plant's named outputs at the actuator positions of ``x`` (:data:`ACTUATED_STATES`), plus
    the positions ``delta_e``, ``delta_T``. Independent of the commands (no algebraic loop
    for a controller that reads these outputs). ``s``: the supervisory power split
    (``hera_sym.model.plant.SUPERVISORY``), None for the deck's split."""
    xs = ACTUATED_STATES.unpack(x)
    pos = {k: xs[k] for k in ACTUATORS.names}
    x_plant = STATES.vertcat({k: xs[k] for k in STATES.names})
    u_plant = INPUTS.vertcat(pos)
    if s is None:
        outs, xdot = ac.outputs(x_plant, u_plant, p), ac.f(x_plant, u_plant, p)
    else:
        outs = ac.outputs_supervised(x_plant, u_plant, p, s)
        xdot = ac.f_supervised(x_plant, u_plant, p, s)
    out = dict(zip(ac.output_names, outs, strict=True))
    out.update(pos)
    return xdot, out


def actuated_expressions(ac, x, u, p):
    """Symbolic right-hand side and named outputs of the actuated plant.

    Parameters
    ----------
    ac : hera_sym.model.plant.Aircraft
    x : SX/MX column of :data:`ACTUATED_STATES` (10)
    u : SX/MX column of :data:`COMMANDS` (2)
    p : SX/MX column of ``hera_sym.model.plant.PARAMS`` (5)

    Returns
    -------
    (xdot, outputs) : the state derivative (10) and a dict of the plant's outputs at the
    actuator positions plus ``delta_e``, ``delta_T`` and their clipped targets.
    """
    xdot_plant, out = airframe_expressions(ac, x, p)
    pos = {k: out[k] for k in ACTUATORS.names}
    rates, targets = actuator_rates(ac.const, pos, COMMANDS.unpack(u))
    out.update(targets)
    return ca.vertcat(xdot_plant, ACTUATORS.vertcat(rates)), out


class ActuatedPlant:
    """The actuated plant of an aircraft, built once (use :func:`actuated_plant`).

    Attributes
    ----------
    states : NamedVector
        :data:`ACTUATED_STATES` (plant states, then ``delta_e``, ``delta_T``).
    inputs : NamedVector
        :data:`COMMANDS`.
    params : NamedVector
        The aircraft's design parameters with its defaults.
    f : casadi.Function
        ``f(x[10], u[2], p[5]) -> xdot[10]``.
    outputs : casadi.Function
        Named outputs (units and descriptions in :data:`ACTUATED_OUTPUTS`).
    jacobians : casadi.Function
        ``(x, u, p) -> (A, B)`` exact Jacobians of ``f``.
    """

    def __init__(self, ac):
        self.aircraft = ac
        self.states, self.inputs, self.params = ACTUATED_STATES, COMMANDS, ac.params
        x, u, p = self.states.sym(), self.inputs.sym(), self.params.sym()
        xdot, out = actuated_expressions(ac, x, u, p)
        self.x_sym, self.u_sym, self.p_sym, self.xdot_sym, self.out_sym = x, u, p, xdot, out
        names = ["x", "u", "p"]
        self.f = ca.Function("actuated_f", [x, u, p], [xdot], names, ["xdot"])
        self.output_names = tuple(out)
        self.outputs = ca.Function("actuated_outputs", [x, u, p], list(out.values()), names,
                                   list(out))
        self.jacobians = ca.Function("actuated_jacobians", [x, u, p],
                                     [ca.jacobian(xdot, x), ca.jacobian(xdot, u)], names,
                                     ["A", "B"])
        self._output_jac = {}

    def trim_state(self, op):
        """(x [10], u [2]) of the actuated plant at a trim ``op``: the actuators at the trim
        inputs and the commands equal to them (an equilibrium: every rate is zero to
        rounding, as the command clip is exact away from the limits)."""
        pos = ACTUATORS.unpack(np.asarray(op.u, float))
        x = ACTUATED_STATES.pack({**STATES.unpack(np.asarray(op.x, float)), **pos})
        return x, COMMANDS.pack({"delta_e_cmd": pos["delta_e"], "delta_T_cmd": pos["delta_T"]})

    def output_jacobians(self, names):
        """``(x, u, p) -> (C, D)`` for the outputs ``names`` (a tuple; built once per tuple)."""
        names = tuple(names)
        if names not in self._output_jac:
            y = ca.vertcat(*[self.out_sym[n] for n in names])
            self._output_jac[names] = ca.Function(
                "actuated_output_jacobians", [self.x_sym, self.u_sym, self.p_sym],
                [ca.jacobian(y, self.x_sym), ca.jacobian(y, self.u_sym)], ["x", "u", "p"],
                ["C", "D"])
        return self._output_jac[names]

    def linear(self, x, u, p=None, outputs=("theta", "q", "thrust", "delta_e", "delta_T")):
        """Numeric (A, B, C, D) at (x, u, p) for the named ``outputs``."""
        p = self.params.defaults if p is None else p
        a, b = (np.array(m) for m in self.jacobians(x, u, p))
        c, d = (np.array(m) for m in self.output_jacobians(outputs)(x, u, p))
        return a, b, c, d


@built_once
def actuated_plant(ac):
    """The :class:`ActuatedPlant` of aircraft ``ac`` (built once,
    :func:`hera_sym.core.caching.built_once`)."""
    return ActuatedPlant(ac)
