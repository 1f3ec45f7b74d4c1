"""Hybrid-electric power plant, paper Eq. 12-14 and Appendix B (per propulsive unit).

delta_T = (P_TE + P_EM) / (P_TE,max + P_EM,max)          (13)
Phi     = P_EM / (P_TE + P_EM)                           (14), tabulated over (delta_T, h, M)
P_EM is then held (smoothly) inside [P_TE+P_EM - P_TE,max, P_EM,max], so neither machine
exceeds its rating when the design parameters scale the rated powers away from the values
the Phi table was made for (with the nominal ratings the clip is inactive).
P_sh    = eta_GB (P_TE + P_EM),  T = T(V, P_sh, h)       actuator-disk propeller table
mdot_ker from the thermal engine's power plus its idle power to on-board systems;
mdot_H2 from the electric motor's power through motor, inverter and fuel-cell efficiencies.
"""


from hera_sym.smooth import smooth_clip, smooth_max

SPLIT_WIDTH = 1000.0  # [W] smoothing width of the power-split limits


def powerplant(tables, prop_const, throttle, speed, altitude, sound_speed,
               thermal_scale=1.0, electric_scale=1.0):
    """Power plant outputs for all units.

    Parameters
    ----------
    throttle : delta_T [-]
    speed : true airspeed V [m/s]
    altitude : h [m]
    sound_speed : a(h) [m/s]
    thermal_scale, electric_scale : multipliers of P_TE,max and P_EM,max [-]

    Returns
    -------
    dict with thrust [N] (all units), P_TE, P_EM, P_sh, P_TE_max, P_EM_max [W] per unit,
    Phi [-], mdot_ker, mdot_h2 [kg/s] (all units), mach [-].
    """
    n = prop_const["units"]
    mach = speed / sound_speed
    p_te_max = thermal_scale * tables("P_TE_max", altitude, mach)
    p_em_max = electric_scale * tables("P_EM_max", altitude, mach)
    p_total = throttle * (p_te_max + p_em_max)
    phi_table = tables("Phi", throttle, altitude, mach)
    # minus the clip's own value at idle (a fraction of a watt), so the motor is exactly off
    p_em = (smooth_clip(phi_table * p_total, p_total - p_te_max, p_em_max, SPLIT_WIDTH)
            - smooth_clip(0.0, -p_te_max, p_em_max, SPLIT_WIDTH))
    p_te = p_total - p_em
    phi = p_em / smooth_max(p_total, 1.0, 1.0)  # Eq. 14, 0 at idle
    p_sh = prop_const["gearbox_efficiency"] * p_total
    thrust = n * tables("thrust", speed, p_sh, altitude)
    mdot_ker = n * tables("fuel_kerosene", p_te + prop_const["thermal_idle_power"], altitude)
    mdot_h2 = n * tables("fuel_hydrogen", p_em)
    return {
        "thrust": thrust, "P_TE": p_te, "P_EM": p_em, "P_sh": p_sh, "Phi": phi,
        "P_TE_max": p_te_max, "P_EM_max": p_em_max, "mdot_ker": mdot_ker,
        "mdot_h2": mdot_h2, "mach": mach,
    }
