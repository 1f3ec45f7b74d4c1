"""TECS core with control authority allocation and anti-windup (paper Eq. 15-21, Fig. 3,
Sect. 4.3-4.4): commands (gamma_c, (Vdot/g)_c) -> thrust command T_c and pitch command theta_c.

Errors are actual minus commanded. With the measured specific energy rate and distribution
rate (Eq. 16, 19; gamma taken as hdot/V)::

    E_dot = hdot/V + Vdot/g0,        L_dot = Vdot/g0 - hdot/V

the laws are (proportional terms on the measured rates, integral terms on the errors, Eq. 20-21,
K_EP = K_TP and K_EI = K_TI)::

    T_c     = W (xi_T - K_TP E_dot),           d xi_T / dt = -K_TI eps_E      (W = m g0)
    theta_c = xi_L + K_TP L_dot,               d xi_L / dt = +K_TI eps_L_w

A positive altitude step (gamma_c > 0) makes eps_E < 0 (more thrust) and eps_L > 0 (nose up).

Control authority allocation: the distribution law weighs speed against path,
``eps_L_w = w eps_(Vdot/g0) - (2 - w) eps_gamma`` in the integral term (the proportional term
stays on the nominal L_dot, so a change of priority does not step theta_c), with the speed weight
``w = 1 + sigma_SoECP - sigma_PoECP``: 1 nominal (Eq. 19), 2 speed only (SoECP), 0 path only
(PoECP). With sigma_sat the activation of the thrust-command saturation (high or low) and
sigma_g that of gamma_c > E_dot / 2 with the measured E_dot (the paper's test, Sect. 4.3).
With the commanded rate instead (gamma_c > E_dot_c / 2, i.e. gamma_c > (Vdot/g)_c) the
allocation drives the state onto its own boundary: in an idle descent under PoECP the speed
wanders up until (Vdot/g)_c = -K eps_V / g0 falls to gamma_c, and the allocation then hovers
half-way between path and speed priority. The airspeed protection overrides the allocation
(sigma_p = 1 - (1 - sigma_Vmin)(1 - sigma_Vmax)): with path priority alone the elevator would
ignore the recovery command of Eq. 23 and an idle descent would overspeed::

    sigma_SoECP = sigma_sat (1 - (1 - sigma_g)(1 - sigma_p))
    sigma_PoECP = sigma_sat (1 - sigma_g)(1 - sigma_p)

Thrust limits: T_c is smoothly clipped to [T_idle(V, h), T_max(V, h)], what the power plant
gives at delta_T = 0 and 1 at the current speed and altitude (the plant's own propulsion
expressions). Anti-windup: an integrator stops integrating in the direction that deepens the
saturation of its output (products of tanh activations; nothing switches), centred
``AW_OFFSET`` widths past the limit so that a saturated command rests where the saturation's
own activation (which drives the CAA) is ~1; a back-calculation (time constant ``AW_TIME``)
pulls a command back once it is ``AW_THRUST_MARGIN`` of the thrust range (``AW_ANGLE_MARGIN``
for theta_c) past its limit, so it does not wind up when the limit itself moves (T_max falls
by 40 % in a climb to 6000 m) yet stays saturated through the fluctuations of the
proportional term (a tighter margin made the saturation and the SoECP chatter at 0.25 Hz in
the fastest climb).
"""

from __future__ import annotations

from hera_sym.control.parameters import CONTROLLER
from hera_sym.core.signals import NamedVector, Signal
from hera_sym.core.smooth import ramp, smooth_clip, step
from hera_sym.model.atmosphere import G0
from hera_sym.model.plant import OUTPUTS

AW_OFFSET = 3.0  # [widths] where past a limit an integrator stops winding up
AW_TIME = 2.0  # [s] back-calculation time constant beyond the margins below
AW_THRUST_MARGIN = 0.15  # [-] of the thrust range (T_max - T_idle) past a thrust limit
AW_ANGLE_MARGIN = 0.035  # [rad] (2 deg) past a pitch-command limit

# what the TECS core reads: the plant's measurements and the controller parameters, by name
TECS_MEASUREMENTS = OUTPUTS.subset(("V", "V_dot", "h_dot", "mass"), "meas_tecs")
TECS_PARAMETERS = CONTROLLER.subset(
    ("K_TI", "K_TP", "angle_width", "caa_width", "energy_rate_width", "theta_c_max",
     "theta_c_min", "thrust_width"),
    "c_tecs")
TECS_OUTPUTS = NamedVector("y_tecs", [  # outputs of tecs_core
    Signal("T_c", "N", description="thrust command (saturated at T_idle and T_max)"),
    Signal("T_c_raw", "N", description="thrust command before its saturation"),
    Signal("T_idle", "N", description="idle thrust"),
    Signal("T_max", "N", description="full-throttle thrust"),
    Signal("theta_c", "rad", description="pitch command"),
    Signal("theta_c_raw", "rad", description="pitch command before its limits"),
    Signal("E_dot", "-", description="specific total energy rate (gamma + Vdot/g)"),
    Signal("L_dot", "-", description="specific energy-distribution rate (Vdot/g - gamma)"),
    Signal("E_dot_c", "-", description="commanded specific total energy rate"),
    Signal("L_dot_c", "-", description="commanded energy-distribution rate"),
    Signal("eps_E", "-", description="total energy rate error (actual - commanded)"),
    Signal("eps_L", "-",
           description="energy-distribution rate error, weighted by the CAA (actual - commanded)"),
    Signal("sat_hi", "-", description="thrust command saturated at T_max (activation)"),
    Signal("sat_lo", "-", description="thrust command saturated at T_idle (activation)"),
    Signal("soecp", "-", description="speed-on-elevator control priority (CAA activation)"),
    Signal("poecp", "-", description="path-on-elevator control priority (CAA activation)"),
    Signal("speed_weight", "-",
           description="CAA speed weight of the energy distribution (1 nominal, 2 speed, 0 path)"),
])

def windup_factor(sat_hi, sat_lo, rate, width):
    """Smooth anti-windup factor in [0, 1] for an integrator whose positive ``rate`` raises
    an output that is saturated high with activation ``sat_hi`` (and low with ``sat_lo``):
    ~0 when the rate would deepen the active saturation, ~1 otherwise."""
    return (1.0 - sat_hi * step(rate, width)) * (1.0 - sat_lo * step(-rate, width))


def tecs_core(c, cmd, meas, xi, thrust_limits):
    """The TECS core as expressions.

    Parameters
    ----------
    c : controller parameters (dict)
    cmd : output of :func:`hera_sym.control.commands.normalized_commands` (``gamma_c``, ``accel_c``)
    meas : dict ``V`` [m/s], ``h_dot`` [m/s], ``V_dot`` [m/s^2], ``mass`` [kg]
    xi : dict of the integrator states ``xi_T`` [-] (thrust per weight) and ``xi_L`` [rad]
    thrust_limits : (T_idle, T_max) [N]

    Returns
    -------
    (rates, out): ``rates`` the integrator derivatives {xi_T [1/s], xi_L [rad/s]}; ``out``
    a dict with ``T_c``, ``T_c_raw``, ``T_idle``, ``T_max`` [N], ``theta_c``,
    ``theta_c_raw`` [rad], ``E_dot``, ``L_dot``, ``E_dot_c``, ``L_dot_c``, ``eps_E``,
    ``eps_L`` [-], the activations ``sat_hi``, ``sat_lo``, ``soecp``, ``poecp`` [-] and the
    speed weight ``speed_weight`` [-].
    """
    v, weight = meas["V"], meas["mass"] * G0
    gam, acc = meas["h_dot"] / v, meas["V_dot"] / G0
    gam_c, acc_c = cmd["gamma_c"], cmd["accel_c"]
    e_dot, e_dot_c = gam + acc, gam_c + acc_c  # Eq. 16
    eps_e = e_dot - e_dot_c
    t_idle, t_max = thrust_limits
    w_t = c["thrust_width"]
    t_raw = weight * (xi["xi_T"] - c["K_TP"] * e_dot)  # Eq. 20
    t_c = smooth_clip(t_raw, t_idle, t_max, w_t)
    sat_hi, sat_lo = step(t_raw - t_max, w_t), step(t_idle - t_raw, w_t)
    # the anti-windup engages AW_OFFSET widths past the limit, so a saturated command settles
    # where its activation (above) is ~1, not half-way
    aw_hi = step(t_raw - t_max - AW_OFFSET * w_t, w_t)
    aw_lo = step(t_idle - t_raw - AW_OFFSET * w_t, w_t)
    # control authority allocation (Sect. 4.3-4.4); the airspeed protection overrides it:
    # while sigma_Vmin or sigma_Vmax is engaged, a saturated thrust gives speed priority
    sigma_g = step(gam_c - 0.5 * e_dot, c["caa_width"])  # gamma_c > E_dot / 2, measured
    sigma_p = 1.0 - (1.0 - cmd["sigma_vmin"]) * (1.0 - cmd["sigma_vmax"])
    soecp = (sat_hi + sat_lo) * (1.0 - (1.0 - sigma_g) * (1.0 - sigma_p))
    poecp = (sat_hi + sat_lo) * (1.0 - sigma_g) * (1.0 - sigma_p)
    w = 1.0 + soecp - poecp
    # Eq. 19; the allocation weighs the error the integrator sees, the proportional term stays
    # on the nominal measured L_dot (weighting it too made theta_c jump by K_TP * dw * E_dot,
    # 7 deg in a climb, whenever the thrust left its saturation)
    eps_l = w * (acc - acc_c) - (2.0 - w) * (gam - gam_c)
    th_raw = xi["xi_L"] + c["K_TP"] * (acc - gam)  # Eq. 21, K_EP = K_TP
    th_c = smooth_clip(th_raw, c["theta_c_min"], c["theta_c_max"], c["angle_width"])
    w_a = c["angle_width"]
    th_hi = step(th_raw - c["theta_c_max"] - AW_OFFSET * w_a, w_a)
    th_lo = step(c["theta_c_min"] - th_raw - AW_OFFSET * w_a, w_a)
    rate_t = -c["K_TI"] * eps_e
    rate_l = c["K_TI"] * eps_l  # K_EI = K_TI
    # back-calculation: a command pushed far past its limit (by a limit that moves, e.g. T_max
    # falling in a climb) is pulled back with time constant AW_TIME; the margin keeps the
    # saturation (and the CAA it drives) engaged through the energy-rate fluctuations of the
    # proportional term; the softplus excess is zero to rounding short of the margin
    m_t = AW_THRUST_MARGIN * (t_max - t_idle)
    back_t = (ramp(t_idle - m_t - t_raw, w_t) - ramp(t_raw - t_max - m_t, w_t)) \
        / (weight * AW_TIME)
    back_l = (ramp(c["theta_c_min"] - AW_ANGLE_MARGIN - th_raw, w_a)
              - ramp(th_raw - c["theta_c_max"] - AW_ANGLE_MARGIN, w_a)) / AW_TIME
    rates = {
        "xi_T": rate_t * windup_factor(aw_hi, aw_lo, rate_t, c["K_TI"]
                                       * c["energy_rate_width"]) + back_t,
        "xi_L": rate_l * windup_factor(th_hi, th_lo, rate_l, c["K_TI"]
                                       * c["energy_rate_width"]) + back_l,
    }
    out = {"T_c": t_c, "T_c_raw": t_raw, "T_idle": t_idle, "T_max": t_max,
           "theta_c": th_c, "theta_c_raw": th_raw, "E_dot": e_dot, "L_dot": acc - gam,
           "E_dot_c": e_dot_c, "L_dot_c": acc_c - gam_c, "eps_E": eps_e, "eps_L": eps_l,
           "sat_hi": sat_hi, "sat_lo": sat_lo, "soecp": soecp, "poecp": poecp,
           "speed_weight": w}
    return rates, out
