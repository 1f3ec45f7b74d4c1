"""Scheduled inner loops (paper Fig. 3, Eq. 20-21): pitch PID and throttle PI with gains
from the B-spline gain tables over (V, h) that ``hera_gains`` writes
(:func:`hera_sym.control.gain_schedule.load_gain_schedule`).

Laws (errors actual minus commanded, delta_e > 0 trailing edge down, so every gain is
positive; the derivative acts on the measured pitch rate q, not on the error)::

    delta_e_cmd = K_thetaP (theta - theta_c) + xi_e + K_thetaD q,
        d xi_e / dt  = K_thetaI (theta - theta_c)
    delta_T_cmd = K_dTP (T_c - T) + xi_dT,
        d xi_dT / dt = K_dTI (T_c - T)

The integrators hold the gain-scaled integral (the command itself at a trim), so a gain that
changes with the schedule does not move the command: a start from a trim is bumpless with
xi_e = delta_e and xi_dT = delta_T. Each integrator stops integrating in the direction that
deepens a saturation of its command (elevator limits, throttle 0 and 1), smoothly.
"""

from __future__ import annotations

import math

from hera_sym.control.parameters import CONTROLLER
from hera_sym.control.tecs import windup_factor
from hera_sym.core.signals import NamedVector, Signal
from hera_sym.core.smooth import step
from hera_sym.model.plant import OUTPUTS

PITCH_ERROR_WIDTH = 1e-4  # [rad/s] anti-windup direction test on the pitch integrator rate
THRUST_ERROR_WIDTH = 1e-5  # [1/s] anti-windup direction test on the throttle integrator rate

# what the inner loops reads: the plant's measurements and the controller parameters, by name
INNER_LOOP_MEASUREMENTS = OUTPUTS.subset(("V", "h", "q", "theta", "thrust"), "meas_inner_loops")
INNER_LOOP_PARAMETERS = CONTROLLER.subset(
    ("elevator_width", "throttle_width"),
    "c_inner_loops")
INNER_LOOP_OUTPUTS = NamedVector("y_inner", [  # outputs of inner_loops
    Signal("delta_e_cmd", "rad", description="elevator command"),
    Signal("delta_T_cmd", "-", description="throttle command"),
    Signal("K_thetaP", "-", description="scheduled pitch PID proportional gain"),
    Signal("K_thetaI", "1/s", description="scheduled pitch PID integral gain"),
    Signal("K_thetaD", "s", description="scheduled pitch PID derivative gain (on q)"),
    Signal("K_dTP", "1/N", description="scheduled throttle PI proportional gain"),
    Signal("K_dTI", "1/(N*s)", description="scheduled throttle PI integral gain"),
])

def inner_loops(c, const, gains, meas, commands, xi):
    """Elevator and throttle commands and the integrator rates.

    Parameters
    ----------
    c : controller parameters (dict; the anti-windup widths)
    const : the aircraft constants (``[limits]`` for the elevator range)
    gains : ``TableSet`` of the gain schedule, ``gains(name, V, h)``
    meas : dict ``V`` [m/s], ``h`` [m], ``theta`` [rad], ``q`` [rad/s], ``thrust`` [N]
    commands : dict ``theta_c`` [rad], ``T_c`` [N]
    xi : dict ``xi_e`` [rad], ``xi_dT`` [-]

    Returns
    -------
    (rates, out): ``rates`` {xi_e [rad/s], xi_dT [1/s]}; ``out`` {delta_e_cmd [rad],
    delta_T_cmd [-], and the five scheduled gains}.
    """
    v, h = meas["V"], meas["h"]
    k = {n: gains(n, v, h) for n in ("K_thetaP", "K_thetaI", "K_thetaD", "K_dTP", "K_dTI")}
    e_th = meas["theta"] - commands["theta_c"]
    e_t = commands["T_c"] - meas["thrust"]
    de_cmd = k["K_thetaP"] * e_th + xi["xi_e"] + k["K_thetaD"] * meas["q"]
    dt_cmd = k["K_dTP"] * e_t + xi["xi_dT"]
    lim = const["limits"]
    de_hi = step(de_cmd - math.radians(lim["max_elevator"]), c["elevator_width"])
    de_lo = step(math.radians(lim["min_elevator"]) - de_cmd, c["elevator_width"])
    dt_hi = step(dt_cmd - 1.0, c["throttle_width"])
    dt_lo = step(-dt_cmd, c["throttle_width"])
    r_e = k["K_thetaI"] * e_th
    r_t = k["K_dTI"] * e_t
    rates = {"xi_e": r_e * windup_factor(de_hi, de_lo, r_e, PITCH_ERROR_WIDTH),
             "xi_dT": r_t * windup_factor(dt_hi, dt_lo, r_t, THRUST_ERROR_WIDTH)}
    out = {"delta_e_cmd": de_cmd, "delta_T_cmd": dt_cmd, **k}
    return rates, out
