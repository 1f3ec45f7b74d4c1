"""Hybrid-electric power plant, paper Eq. 12-14 and Appendix B (per propulsive unit).

delta_T = (P_TE,prop + P_EM) / (P_TE,max + P_EM,max)     (13)
Phi     = P_EM / (P_TE,prop + P_EM)                      (14), tabulated over (delta_T, h, M)
P_sh    = eta_GB (P_TE,prop + P_EM),  T = T(V, P_sh, h)  actuator-disk propeller table
P_TE    = P_TE,prop + P_idle                             the thermal engine's whole output
mdot_ker from P_TE (the propulsive power plus the idle power to on-board systems, which the
gas turbine keeps at every throttle, idle included: paper Sect. 4.4);
mdot_H2 from the electric motor's power through motor, inverter and fuel-cell efficiencies.

Power-split limits. The Phi table was made for the rated powers of ``aircraft.toml``; when the
design parameters scale the ratings, the table's P_EM could make one machine exceed its scaled
rating. P_EM is therefore held smoothly inside [P_tot - P_TE,max, P_EM,max] (softplus clip of
width ``SPLIT_WIDTH``), and the clip's own deviation at the *nominal* ratings (same throttle,
h, M) is subtracted (and so is the same difference at idle, so P_EM = 0 exactly at
delta_T = 0 for any ratings). So at the nominal ratings the split is exactly the table's
(``c(x) - c(x)`` with identical operands), while for scaled ratings the limits hold to within
the nominal deviation (at most ``SPLIT_WIDTH * ln 2`` = 0.7 kW, where the table sits on the
motor cap). The derivatives with respect to the scales see the limits.
"""


from hera_sym.core.smooth import smooth_clip, smooth_max

SPLIT_WIDTH = 1000.0  # [W] smoothing width of the power-split limits


def _split_correction(p_em_table, p_total, p_te_max, p_em_max):
    """Deviation [W] of the smooth split limits from the table's P_EM (<= 0 near the cap)."""
    return smooth_clip(p_em_table, p_total - p_te_max, p_em_max, SPLIT_WIDTH) - p_em_table


def _deck_split(tables, throttle, altitude, mach, p_total, p_te_nom, p_em_nom, p_te_max,
                p_em_max):
    """P_EM [W] of the deck's Phi table within the scaled ratings (module docstring)."""
    phi_table = tables("Phi", throttle, altitude, mach)
    p_em_table = phi_table * p_total
    # limits at the scaled ratings, minus their deviation at the nominal ones (module doc)
    p_total_nom = throttle * (p_te_nom + p_em_nom)
    return (p_em_table + _split_correction(p_em_table, p_total, p_te_max, p_em_max)
            - _split_correction(phi_table * p_total_nom, p_total_nom, p_te_nom, p_em_nom)
            # the same difference at idle (a rounding-level residue for scaled ratings), so
            # that the motor is exactly off at delta_T = 0 for any ratings
            - _split_correction(0.0, 0.0, p_te_max, p_em_max)
            + _split_correction(0.0, 0.0, p_te_nom, p_em_nom))


def powerplant(tables, prop_const, throttle, speed, altitude, sound_speed,
               thermal_scale=1.0, electric_scale=1.0, split=None, supervisory=None):
    """Power plant outputs for all units.

    ``split``: a commanded Phi [-] in place of the deck's table (an energy-management
    control: P_EM = Phi (P_TE,prop + P_EM), no limits applied; whoever commands it keeps
    P_EM within [0, P_EM,max] and P_TE,prop within [0, P_TE,max]); None: the deck's
    Phi(delta_T, h, M) within the scaled ratings (module docstring).
    ``supervisory``: ``(Phi_c, b)``, an energy-management command blended into the deck's
    split, P_EM = P_EM,deck + b (P_EM,c - P_EM,deck) with P_EM,c = Phi_c (P_TE,prop + P_EM)
    held smoothly within [P_tot - P_TE,max, P_EM,max] (softplus clip, ``SPLIT_WIDTH``): b = 0
    is the deck's split to the last bit, b = 1 the command's (a closed-loop input).

    Parameters
    ----------
    throttle : delta_T [-]
    speed : true airspeed V [m/s]
    altitude : h [m] (geometric)
    sound_speed : a(h) [m/s]
    thermal_scale, electric_scale : multipliers of P_TE,max and P_EM,max [-]

    Returns
    -------
    dict, per unit unless stated:

    * ``thrust`` [N], all units;
    * ``P_TE`` [W]: the thermal engine's output, propulsive part plus the idle power to
      on-board systems (``thermal_idle_power``; so P_TE > 0 at delta_T = 0);
    * ``P_TE_prop`` [W]: its propulsive part (Eq. 13-14 are written on it);
    * ``P_EM``, ``P_sh``, ``P_TE_max``, ``P_EM_max`` [W];
    * ``Phi`` [-] = P_EM / (P_TE_prop + P_EM), 0 at idle;
    * ``mdot_ker``, ``mdot_h2`` [kg/s], all units; ``mach`` [-].
    """
    n = prop_const["units"]
    mach = speed / sound_speed
    p_te_nom = tables("P_TE_max", altitude, mach)
    p_em_nom = tables("P_EM_max", altitude, mach)
    p_te_max = thermal_scale * p_te_nom
    p_em_max = electric_scale * p_em_nom
    p_total = throttle * (p_te_max + p_em_max)
    if split is None:
        p_em = _deck_split(tables, throttle, altitude, mach, p_total, p_te_nom, p_em_nom,
                           p_te_max, p_em_max)
        if supervisory is not None:
            phi_c, blend = supervisory
            p_em_c = smooth_clip(phi_c * p_total, p_total - p_te_max, p_em_max, SPLIT_WIDTH)
            p_em = p_em + blend * (p_em_c - p_em)
    else:
        p_em = split * p_total
    p_te_prop = p_total - p_em
    p_te = p_te_prop + prop_const["thermal_idle_power"]
    phi = p_em / smooth_max(p_total, 1.0, 1.0)  # Eq. 14, 0 at idle
    p_sh = prop_const["gearbox_efficiency"] * p_total
    thrust = n * tables("thrust", speed, p_sh, altitude)
    mdot_ker = n * tables("fuel_kerosene", p_te, altitude)
    mdot_h2 = n * tables("fuel_hydrogen", p_em)
    return {
        "thrust": thrust, "P_TE": p_te, "P_TE_prop": p_te_prop, "P_EM": p_em, "P_sh": p_sh,
        "Phi": phi, "P_TE_max": p_te_max, "P_EM_max": p_em_max, "mdot_ker": mdot_ker,
        "mdot_h2": mdot_h2, "mach": mach,
    }
