"""Normalized Commands Generator with the envelope protection (paper Fig. 5, Eq. 22-25,
Sect. 4.2 and 4.4): setpoints (h_c, V_c) -> commands (gamma_c, (Vdot/g)_c) for the TECS core.

Sign convention of the whole controller (as the paper): an error is actual minus commanded,
``eps_x = x - x_c``. Eq. 22 then reads, with the gravity that makes (Vdot/g)_c
dimensionless written out (the paper leaves it implicit; with it, speed and altitude errors
decay with the same time constant 1/K)::

    (Vdot/g)_c = -K eps_V / g0,        gamma_c = -K eps_h / V

Then, in order, every limit smooth (:mod:`hera_sym.core.smooth`):

1. the altitude setpoint is floored at ``min_altitude``; a scenario may make the speed
   setpoint track V_y(h, m) (``track_vy`` = 1, Sect. 4.3);
2. ``|(Vdot/g)_c| <= accel_command_limit`` (a documented choice);
3. airspeed protection, Eq. 23-25: ``(Vdot/g)_c += sigma_Vmin (Vdot/g)_SR - sigma_Vmax
   (Vdot/g)_OR`` with the sigmoids of V/V_min and V/V_max;
4. the dynamic descent-rate limit (Sect. 4.4): the altitude-rate command ``-K eps_h`` is
   kept above ``-hdot_lim(eps_h)``, ``hdot_lim = descent_rate_min + (descent_rate_max -
   descent_rate_min) tanh(max(eps_h, 0) / descent_limit_altitude)``: a fast descent far above
   the target, a gentle one as the altitude error goes to zero;
5. ``gamma_c = hdot_c / V`` within [gamma_c_min, gamma_max(h, V, m)].

Every smooth limit is exact to rounding once its argument is some 37 widths inside it (the
softplus of :mod:`hera_sym.core.smooth`); the limits are placed so that holding a trim is at least
that far inside each (the descent limit keeps ``descent_rate_min`` at zero error for this
reason), so an unchanged setpoint commands nothing but the tails of the protection's tanh
sigmoids (Eq. 24-25 never vanish: sigma_Vmin is 0.0105 at V/V_min = 1.3).
"""

from __future__ import annotations

import casadi as ca

from hera_sym.control.parameters import CONTROLLER
from hera_sym.core.signals import NamedVector, Signal
from hera_sym.core.smooth import ramp, smooth_clip, smooth_max, step
from hera_sym.model.atmosphere import G0
from hera_sym.model.plant import OUTPUTS

ALTITUDE_WIDTH = 1.0  # [m] smoothing of the altitude floor and of max(eps_h, 0)
ACCEL_WIDTH = 1e-3  # [-] smoothing of the (Vdot/g)_c limit
RATE_WIDTH = 0.05  # [m/s] smoothing of the descent-rate limit

# what the commands generator reads: the plant's measurements and the controller parameters, by name
COMMAND_MEASUREMENTS = OUTPUTS.subset(("V", "h", "mass"), "meas_commands")
COMMAND_PARAMETERS = CONTROLLER.subset(
    ("K", "V_max_offset", "V_min_offset", "accel_command_limit", "angle_width", "dV_max",
     "dV_min", "descent_limit_altitude", "descent_rate_max", "descent_rate_min",
     "gamma_c_min", "k_V", "min_altitude", "overspeed_recovery", "stall_recovery"),
    "c_commands")
COMMAND_OUTPUTS = NamedVector("y_cmd", [  # outputs of normalized_commands
    Signal("gamma_c", "rad", description="flight-path command after the protection and limits"),
    Signal("accel_c", "-", description="(Vdot/g) command after the protection"),
    Signal("accel_c_raw", "-",
           description="(Vdot/g) command of Eq. 22 before the protection and its limit"),
    Signal("gamma_c_raw", "rad",
           description="flight-path command of Eq. 22 before the descent limit and gamma limits"),
    Signal("sigma_vmin", "-", description="low-speed protection activation (Eq. 24)"),
    Signal("sigma_vmax", "-", description="high-speed protection activation (Eq. 25)"),
    Signal("h_c_eff", "m", description="altitude setpoint in force (above the minimum altitude)"),
    Signal("V_c_eff", "m/s",
           description="airspeed setpoint in force (V_c, or V_y when tracking it)"),
    Signal("V_min", "m/s", description="minimum speed of the protection"),
    Signal("V_max", "m/s", description="maximum speed of the protection"),
    Signal("gamma_max", "rad", description="full-throttle steady flight-path angle"),
    Signal("gamma_lo", "rad", description="lower flight-path limit"),
    Signal("hdot_c", "m/s", description="climb-rate command after the descent limit"),
    Signal("hdot_lim", "m/s", description="dynamic descent-rate limit (Sect. 4.4)"),
])

def protection_sigmoids(c, speed, v_min, v_max):
    """sigma_Vmin and sigma_Vmax of Eq. 24-25 [-] at the speed V [m/s] and the protection
    speeds V_min, V_max [m/s]; ``c`` the unpacked controller parameters."""
    s_min = step(c["k_V"] * (c["V_min_offset"] + (1.0 - speed / v_min) / c["dV_min"]), 1.0)
    s_max = step(c["k_V"] * (c["V_max_offset"] + (speed / v_max - 1.0) / c["dV_max"]), 1.0)
    return s_min, s_max


def normalized_commands(c, setpoints, meas, env):
    """The commands generator as expressions.

    Parameters
    ----------
    c : dict of controller parameters (``hera_sym.control.parameters.CONTROLLER``, unpacked)
    setpoints : dict ``h_c`` [m], ``V_c`` [m/s], ``track_vy`` [-] (0: V_c, 1: V_y(h, m))
    meas : dict ``V`` [m/s], ``h`` [m], ``mass`` [kg]
    env : :class:`hera_sym.control.closed_loop.EnvelopeLimits` (V_min, V_max, V_y, gamma_max)

    Returns
    -------
    dict: ``gamma_c`` [rad], ``accel_c`` = (Vdot/g)_c [-] (protected), ``accel_c_raw`` [-],
    ``gamma_c_raw`` [rad], ``sigma_vmin``, ``sigma_vmax`` [-], ``h_c_eff`` [m],
    ``V_c_eff`` [m/s], ``V_min``, ``V_max`` [m/s], ``gamma_max`` [rad], ``gamma_lo`` [rad],
    ``hdot_c`` [m/s] (after the descent limit), ``hdot_lim`` [m/s].
    """
    v, h, m = meas["V"], meas["h"], meas["mass"]
    h_c = smooth_max(setpoints["h_c"], c["min_altitude"], ALTITUDE_WIDTH)
    v_y = env.best_climb_speed(h, m)
    v_c = setpoints["V_c"] + setpoints["track_vy"] * (v_y - setpoints["V_c"])
    eps_v, eps_h = v - v_c, h - h_c
    accel_raw = -c["K"] * eps_v / G0  # Eq. 22
    accel = smooth_clip(accel_raw, -c["accel_command_limit"], c["accel_command_limit"],
                        ACCEL_WIDTH)
    v_min, v_max = env.min_speed(h, m), env.max_speed(h, m)
    s_min, s_max = protection_sigmoids(c, v, v_min, v_max)
    accel = accel + s_min * c["stall_recovery"] - s_max * c["overspeed_recovery"]  # Eq. 23
    hdot_raw = -c["K"] * eps_h  # Eq. 22: gamma_c = hdot_c / V
    hdot_lim = c["descent_rate_min"] + (c["descent_rate_max"] - c["descent_rate_min"]) \
        * ca.tanh(ramp(eps_h, ALTITUDE_WIDTH) / c["descent_limit_altitude"])
    hdot_c = smooth_max(hdot_raw, -hdot_lim, RATE_WIDTH)
    gamma_raw = hdot_raw / v
    gamma_lo = c["gamma_c_min"]
    gamma_hi = env.gamma_max(h, v, m)
    gamma = smooth_clip(hdot_c / v, gamma_lo, gamma_hi, c["angle_width"])
    return {"gamma_c": gamma, "accel_c": accel, "accel_c_raw": accel_raw,
            "gamma_c_raw": gamma_raw, "sigma_vmin": s_min, "sigma_vmax": s_max,
            "h_c_eff": h_c, "V_c_eff": v_c, "V_min": v_min, "V_max": v_max,
            "gamma_max": gamma_hi, "gamma_lo": gamma_lo, "hdot_c": hdot_c,
            "hdot_lim": hdot_lim}

