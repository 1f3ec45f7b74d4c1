"""Hybrid-electric power plant, paper Eq. 12-14 and Appendix B (per propulsive unit).

delta_T = (P_TE + P_EM) / (P_TE,max + P_EM,max)          (13)
Phi     = P_EM / (P_TE + P_EM)                           (14), tabulated over (delta_T, h, M)
P_sh    = eta_GB (P_TE + P_EM),  T = T(V, P_sh, h)       actuator-disk propeller table
mdot_ker from the thermal engine's power plus its idle power to on-board systems;
mdot_H2 from the electric motor's power through motor, inverter and fuel-cell efficiencies.
"""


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
    phi = tables("Phi", throttle, altitude, mach)
    p_em = phi * p_total
    p_te = p_total - p_em
    p_sh = prop_const["gearbox_efficiency"] * p_total
    thrust = n * tables("thrust", speed, p_sh, altitude)
    mdot_ker = n * tables("fuel_kerosene", p_te + prop_const["thermal_idle_power"], altitude)
    mdot_h2 = n * tables("fuel_hydrogen", p_em)
    return {
        "thrust": thrust, "P_TE": p_te, "P_EM": p_em, "P_sh": p_sh, "Phi": phi,
        "P_TE_max": p_te_max, "P_EM_max": p_em_max, "mdot_ker": mdot_ker,
        "mdot_h2": mdot_h2, "mach": mach,
    }
