"""The point-mass mission model of the optimizer, built from the plant's own equations
(symbolic).

The mission is an hour long; the short period (about a second) is not. The optimizer therefore
flies the plant with the pitch dynamics quasi-steady: the angle of attack is a control and the
elevator is the one that trims the pitching moment (q_dot = 0 is a path constraint), at q = 0.
Everything else is the plant's :func:`hera_sym.model.plant.forces_and_rates` at the body state
of (V, gamma, alpha): u = V cos(alpha), w = V sin(alpha), theta = gamma + alpha, so the
aerodynamic, propulsion and fuel tables are those the closed loop flies. The path then follows

    V_dot = the plant's V_dot,   gamma_dot = q - alpha_dot = -alpha_dot (q = 0),
    h_dot = V sin(gamma),        x_dot = V cos(gamma),    m_dot = -(fuel flows)

(gamma_dot neglects the pitch-rate lift C_L,q q c/(2V) at q = gamma_dot, and the plant's
alpha-dot lift, both below 0.2 % of the lift along a mission; the closed-loop flight of the
optimum measures the difference on the full plant).

Stall speed: the closed loop's envelope table V_S(h, m) at the dataset's wing area and lift
scale, scaled for other designs by sqrt(S_0 / S / lift_scale) (the 1-g stall is C_L,max at
the stall angle: V_S^2 = 2 m g / (rho S C_L,max)).
"""

from __future__ import annotations

import casadi as ca

from hera_sym.core.caching import built_once
from hera_sym.core.signals import NamedVector, Signal
from hera_sym.model.plant import PARAMS, STATES, forces_and_rates
from hera_sym.model.tables import TableSet

PATH_STATES = NamedVector("z", [
    Signal("V", "m/s", description="true airspeed"),
    Signal("gamma", "rad", description="flight-path angle"),
    Signal("h", "m", description="altitude"),
    Signal("x", "m", description="distance flown (range)"),
    Signal("m_ker", "kg", description="kerosene on board"),
    Signal("m_H2", "kg", description="hydrogen on board"),
])
PATH_CONTROLS = NamedVector("v", [
    Signal("alpha", "rad", description="angle of attack"),
    Signal("delta_e", "rad", description="elevator that trims the pitching moment"),
    Signal("delta_T", "-", description="throttle"),
    Signal("Phi", "-", description="power split P_EM / (P_TE,prop + P_EM) (free split only)"),
])
# the outputs of the model along the path (units in PATH_OUTPUTS)
PATH_OUTPUTS = NamedVector("w", [
    Signal("q_dot", "rad/s^2", description="pitch acceleration (0 when trimmed)"),
    Signal("theta", "rad", description="pitch attitude"),
    Signal("mach", "-", description="Mach number"),
    Signal("cas", "m/s", description="calibrated airspeed"),
    Signal("thrust", "N", description="total thrust"),
    Signal("P_TE_prop", "W", description="propulsive thermal power per unit"),
    Signal("P_EM", "W", description="electric motor power per unit"),
    Signal("P_TE_max", "W", description="available thermal power (per unit)"),
    Signal("P_EM_max", "W", description="available electric power (per unit)"),
    Signal("Phi", "-", description="power split actually flown"),
    Signal("mdot_ker", "kg/s", description="kerosene flow"),
    Signal("mdot_h2", "kg/s", description="hydrogen flow"),
    Signal("V_S", "m/s", description="1-g stall speed"),
    Signal("CL", "-", description="lift coefficient"),
])


@built_once
def single_tables(ac):
    """The tables of ``ac`` as one B-spline each (``TableSet(grouped=False)``, built once):
    the values of the plant's grouped ones to the last bit; the NLP's Hessian builds faster
    from them (about 0.07 s of a 0.7 s build)."""
    return TableSet(ac.dataset, grouped=False)


def path_model(ac, envelope, free_split):
    """``F(z, v, p) -> (z_dot, w)``: the point-mass mission model of ``ac`` (module docstring).

    Parameters
    ----------
    ac : hera_sym.model.plant.Aircraft
    envelope : the closed loop's :class:`hera_sym.control.closed_loop.EnvelopeLimits`
        (its V_S table)
    free_split : True: ``v``'s Phi is the power split (energy management); False: the deck's
        Phi(delta_T, h, M) and ``v``'s Phi is ignored (its derivatives are zero)

    ``z`` is :data:`PATH_STATES`, ``v`` :data:`PATH_CONTROLS`, ``p`` the plant's
    :data:`~hera_sym.model.plant.PARAMS`; ``w`` is :data:`PATH_OUTPUTS`.
    """
    z, v, p = PATH_STATES.sym(), PATH_CONTROLS.sym(), PARAMS.sym()
    zs, vs, ps = PATH_STATES.unpack(z), PATH_CONTROLS.unpack(v), PARAMS.unpack(p)
    speed, gamma, alpha = zs["V"], zs["gamma"], vs["alpha"]
    x = STATES.vertcat({
        "u": speed * ca.cos(alpha), "w": speed * ca.sin(alpha), "q": 0.0, "x_E": zs["x"],
        "z_E": -zs["h"], "theta": gamma + alpha, "m_ker": zs["m_ker"], "m_H2": zs["m_H2"]})
    u = ca.vertcat(vs["delta_e"], vs["delta_T"])
    tables = single_tables(ac)
    xdot, out = forces_and_rates(ac.const, tables, x, u, p, vs["Phi"] if free_split else None)
    tables.reset_queries()  # this graph's table queries are not the plant's range check
    xd = STATES.unpack(xdot)
    zdot = PATH_STATES.vertcat({
        "V": out["V_dot"], "gamma": -out["alpha_dot"], "h": speed * ca.sin(gamma),
        "x": speed * ca.cos(gamma), "m_ker": xd["m_ker"], "m_H2": xd["m_H2"]})
    s0 = ac.const["geometry"]["wing_area"]
    v_s = envelope.stall_speed(zs["h"], out["mass"]) * ca.sqrt(
        s0 / (ps["wing_area"] * ps["lift_scale"]))
    w = PATH_OUTPUTS.vertcat({
        "q_dot": xd["q"], "theta": gamma + alpha, "mach": out["mach"], "cas": out["cas"],
        "thrust": out["thrust"], "P_TE_prop": out["P_TE_prop"], "P_EM": out["P_EM"],
        "P_TE_max": out["P_TE_max"], "P_EM_max": out["P_EM_max"], "Phi": out["Phi"],
        "mdot_ker": out["mdot_ker"], "mdot_h2": out["mdot_h2"], "V_S": v_s, "CL": out["CL"]})
    name = "path_model_free_split" if free_split else "path_model"
    return ca.Function(name, [z, v, p], [zdot, w], ["z", "v", "p"], ["z_dot", "w"])
