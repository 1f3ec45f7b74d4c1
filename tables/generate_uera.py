"""Generate the representative UERA dataset in ``tables/uera/`` from physics.

The HERA aero and propulsion data are not public (paper, Appendix A/B). This script builds a
representative dataset from textbook models, with every assumption in ``ASSUMPTIONS`` below
and explained in ``tables/README.md``. Running it rewrites the CSV files byte for byte:

    python tables/generate_uera.py            # writes tables/uera/*.csv
    python tables/generate_uera.py --check    # exits 1 if the committed files differ

Only numpy and the standard library are used, so the data do not depend on the model code.
"""

from __future__ import annotations

import argparse
import io
import sys
import tomllib
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent / "uera"

# Physical assumptions of the representative dataset (units in the key names).
ASSUMPTIONS = {
    # wing-body lift: linear slope, zero-lift angle, stall angle and sharpness (Beard blend)
    "CL_alpha_per_deg": 0.100,
    "alpha_zero_lift_deg": -2.5,
    "alpha_stall_deg": 18.0,
    "stall_sharpness_per_deg": 0.70,
    # elevator: lift and moment effectiveness, saturation of the effective deflection
    "CL_de_per_deg": 0.0065,
    "CM_de_per_deg": -0.030,
    "de_saturation_deg": 30.0,
    # pitching moment of the wing-body: zero-alpha value, slope, post-stall pitch break
    "CM_0": 0.055,
    "CM_alpha_per_deg": -0.018,
    "CM_break": -0.12,
    # drag polar: parasite drag, Oswald factor, lift of minimum drag, elevator drag, flat plate
    "CD_0": 0.0245,
    "oswald": 0.80,
    "CL_min_drag": 0.15,
    "CD_de_per_deg2": 3.0e-5,
    "CD_flat_plate": 1.9,
    # thermal engine lapse: P_TE,max = P_SL * sigma^n * (1 + k_ram * M^2)
    "thermal_lapse_exponent": 1.25,
    "thermal_ram_factor": 0.2,
    # electric chain: fuel-cell power lapse with altitude (compressor), per metre
    "electric_lapse_per_m": 1.5e-5,
    # power split: target hybridization, ramp from idle, smooth-min sharpness
    "phi_target": 0.66,
    "phi_ramp_throttle": 0.06,
    "phi_min_sharpness": 12.0,
    # propeller: viscous/profile efficiency multiplying the actuator-disk ideal efficiency
    "propeller_viscous_efficiency": 0.85,
    # kerosene: Willans line (idle-offset + incremental specific consumption), altitude benefit
    "psfc_incremental_kg_per_Wh": 0.215e-3,
    "fuel_offset_fraction": 0.06,
    "psfc_altitude_gain_per_m": 1.5e-5,
    # hydrogen: lower heating value, motor*inverter efficiency, fuel-cell efficiency law
    "h2_lhv_J_per_kg": 120.0e6,
    "electric_drive_efficiency": 0.93,
    "fuel_cell_efficiency_idle": 0.60,
    "fuel_cell_efficiency_full": 0.48,
}

# Table grids (breakpoints); ranges reach beyond the flyable envelope on purpose.
GRID = {
    "alpha_deg": np.arange(-20.0, 40.0 + 1e-9, 1.0),
    "delta_e_deg": np.arange(-30.0, 25.0 + 1e-9, 2.5),
    "altitude_m": np.arange(-1000.0, 13000.0 + 1e-9, 1000.0),
    "mach": np.arange(0.0, 0.80 + 1e-9, 0.1),
    "throttle": np.round(np.concatenate([np.arange(-0.1, 0.2 - 1e-9, 0.02),
                                         np.arange(0.2, 1.2 + 1e-9, 0.05)]), 10),
    "airspeed_mps": np.arange(0.0, 260.0 + 1e-9, 10.0),
    "shaft_power_W": np.arange(-1.0e6, 5.0e6 + 1e-3, 2.0e5),
    "thermal_power_W": np.arange(-4.0e5, 4.0e6 + 1e-3, 2.0e5),
    "electric_power_W": np.arange(-3.0e5, 1.2e6 + 1e-3, 5.0e4),
}


def isa_density_sound(h):
    """ISA density [kg/m^3] and speed of sound [m/s] at geometric altitude h [m] (<= 20 km).

    The tables' altitude axes are geometric altitudes (as in the plant); the ISA layer
    formulas take the geopotential altitude R_E h / (R_E + h), R_E = 6 356 766 m (ISO 2533).
    """
    h = np.asarray(h, dtype=float)
    h = 6356766.0 * h / (6356766.0 + h)
    t0, p0, lapse, r, g = 288.15, 101325.0, 0.0065, 287.05287, 9.80665
    t11 = t0 - lapse * 11000.0
    p11 = p0 * (t11 / t0) ** (g / (r * lapse))
    t = np.where(h < 11000.0, t0 - lapse * h, t11)
    p = np.where(
        h < 11000.0,
        p0 * (np.maximum(t, 1.0) / t0) ** (g / (r * lapse)),
        p11 * np.exp(-g * (h - 11000.0) / (r * t11)),
    )
    return p / (r * t), np.sqrt(1.4 * r * t)


def beard_blend(alpha_deg, a):
    """Beard's stall blending sigma(alpha) in [0, 1]: 0 attached, 1 separated (flat plate)."""
    m, a0 = a["stall_sharpness_per_deg"], a["alpha_stall_deg"]
    e1 = np.exp(-m * (alpha_deg - a0))
    e2 = np.exp(m * (alpha_deg + a0))
    return (1.0 + e1 + e2) / ((1.0 + e1) * (1.0 + e2))


def aero_tables(a, ac):
    """C_L, C_D, C_M [-] on the (alpha [deg], delta_e [deg]) grid, post-stall included."""
    al, de = np.meshgrid(GRID["alpha_deg"], GRID["delta_e_deg"], indexing="ij")
    ar = ac["geometry"]["wing_span"]["value"] ** 2 / ac["geometry"]["wing_area"]["value"]
    k_ind = 1.0 / (np.pi * a["oswald"] * ar)
    sig = beard_blend(al, a)
    ar_rad = np.radians(al)
    cl_lin = a["CL_alpha_per_deg"] * (al - a["alpha_zero_lift_deg"])
    cl_plate = 2.0 * np.sin(ar_rad) * np.cos(ar_rad)
    de_eff = a["de_saturation_deg"] * np.tanh(de / a["de_saturation_deg"])
    cl = (1.0 - sig) * cl_lin + sig * cl_plate + a["CL_de_per_deg"] * de_eff * (1.0 - 0.4 * sig)
    cd_att = a["CD_0"] + k_ind * (cl_lin - a["CL_min_drag"]) ** 2
    cd_sep = a["CD_0"] + a["CD_flat_plate"] * np.sin(ar_rad) ** 2
    cd = (1.0 - sig) * cd_att + sig * cd_sep + a["CD_de_per_deg2"] * de_eff**2
    cm_wb = a["CM_0"] + a["CM_alpha_per_deg"] * al + a["CM_break"] * sig * np.sin(ar_rad)
    cm = cm_wb + a["CM_de_per_deg"] * de_eff * (1.0 - 0.4 * sig)
    return cl, cd, cm


def power_tables(a, ac):
    """Maximum thermal and electric power per unit [W] on the (h [m], M [-]) grid."""
    pr = ac["propulsion"]
    h, m = np.meshgrid(GRID["altitude_m"], GRID["mach"], indexing="ij")
    rho, _ = isa_density_sound(h)
    sigma = rho / 1.225
    p_te = pr["thermal_power_sl"]["value"] * sigma ** a["thermal_lapse_exponent"]
    p_te = p_te * (1.0 + a["thermal_ram_factor"] * m**2)
    p_em = pr["electric_power"]["value"] * (1.0 - a["electric_lapse_per_m"] * h)
    return p_te, p_em


def hybridization_table(a, ac):
    """Phi = P_EM / (P_TE_prop + P_EM) [-] on the (delta_T, h, M) grid (Eq. 14).

    The split asks for ``phi_target`` of the demanded power from the electric motor, ramps
    from zero at idle (motor off), and is capped smoothly so that P_EM never exceeds its
    maximum: at full throttle both machines deliver their maximum (the motor boosts); above
    full throttle (trim diagnostics only) the motor stays at its maximum. Below idle the table
    continues along the ramp's tangent at idle (diagnostics only; the closed loop keeps
    0 <= delta_T <= 1).
    """
    p_te, p_em = power_tables(a, ac)
    dt = GRID["throttle"][:, None, None]
    p_max = (p_te + p_em)[None, :, :]
    ramp = a["phi_target"] * (1.0 - np.exp(-dt / a["phi_ramp_throttle"]))
    dt_pos = np.maximum(dt, 1e-6)
    cap = p_em[None, :, :] / (dt_pos * p_max)
    k = a["phi_min_sharpness"]
    # smooth minimum (p-norm) lies below both arguments, so the motor cap holds
    ramp_pos = np.maximum(ramp, 1e-12)
    phi = (ramp_pos ** (-k) + cap ** (-k)) ** (-1.0 / k)
    # below idle (diagnostics only): the ramp's tangent at idle, so the table stays C1 there
    tangent = a["phi_target"] * dt / a["phi_ramp_throttle"]
    phi = np.where(dt > 0.0, phi, tangent)
    return phi


def thrust_table(a, ac):
    """Thrust per propeller [N] on the (V [m/s], P_sh [W], h [m]) grid, actuator disk.

    Solves T (V + v_i) = eta_v P_sh with v_i = (-V + sqrt(V^2 + 2T/(rho A)))/2, so the
    efficiency T V / P_sh = eta_v * eta_ideal never exceeds eta_v = 85 %. Negative shaft
    power rows are a linear extension (dT/dP at P = 0) used only for trim diagnostics.
    """
    dia = ac["propulsion"]["propeller_diameter"]["value"]
    area = np.pi * dia**2 / 4.0
    eta_v = a["propeller_viscous_efficiency"]
    v, p, h = np.meshgrid(GRID["airspeed_mps"], GRID["shaft_power_W"], GRID["altitude_m"],
                          indexing="ij")
    rho, _ = isa_density_sound(h)
    pp = np.maximum(p, 0.0) * eta_v
    t = np.cbrt(2.0 * rho * area * pp**2) * np.ones_like(v)  # static thrust as a start
    t = np.minimum(t, pp / np.maximum(v, 1e-3))
    for _ in range(200):  # Newton on g(T) = T (V + v_i) - eta P
        s = np.sqrt(np.maximum(v**2 + 2.0 * t / (rho * area), 1e-12))
        vi = 0.5 * (-v + s)
        g = t * (v + vi) - pp
        dg = v + vi + t * 0.5 / (s * rho * area)
        t = np.maximum(t - g / dg, 0.0)
    dtdp = eta_v / np.maximum(v, 10.0)
    return np.where(p >= 0.0, t, dtdp * p)


def kerosene_table(a, ac):
    """Kerosene flow per thermal engine [kg/s] on the (P_TE incl. idle [W], h [m]) grid."""
    p_ref = ac["propulsion"]["thermal_power_sl"]["value"]
    p, h = np.meshgrid(GRID["thermal_power_W"], GRID["altitude_m"], indexing="ij")
    c1 = a["psfc_incremental_kg_per_Wh"] / 3600.0  # kg/J
    gain = 1.0 - a["psfc_altitude_gain_per_m"] * h
    # negative powers: the Willans line continued (diagnostics only)
    return (a["fuel_offset_fraction"] * p_ref + p) * c1 * gain


def hydrogen_table(a, ac):
    """Hydrogen flow per electric chain [kg/s] versus electric motor shaft power [W]."""
    p = GRID["electric_power_W"]
    # negative powers: the same law continued (diagnostics only)
    load = p / ac["propulsion"]["electric_power"]["value"]
    eta_fc = a["fuel_cell_efficiency_idle"] + (
        a["fuel_cell_efficiency_full"] - a["fuel_cell_efficiency_idle"]) * load
    return p / (a["electric_drive_efficiency"] * eta_fc * a["h2_lhv_J_per_kg"])


def _csv(columns, arrays):
    """Long-format CSV text: one row per grid point, first axis slowest."""
    grids = np.meshgrid(*arrays[:-1], indexing="ij")
    cols = [g.ravel() for g in grids] + [np.asarray(arrays[-1]).ravel()]
    buf = io.StringIO()
    buf.write(",".join(columns) + "\n")
    for row in zip(*cols, strict=True):
        buf.write(",".join(f"{x:.10g}" for x in row) + "\n")
    return buf.getvalue()


def build(ac):
    """Return {file name: CSV text} for the whole dataset."""
    a = ASSUMPTIONS
    g = GRID
    cl, cd, cm = aero_tables(a, ac)
    p_te, p_em = power_tables(a, ac)
    ad = [g["alpha_deg"], g["delta_e_deg"]]
    return {
        "aero_lift.csv": _csv(["alpha [deg]", "delta_e [deg]", "C_L [-]"], ad + [cl]),
        "aero_drag.csv": _csv(["alpha [deg]", "delta_e [deg]", "C_D [-]"], ad + [cd]),
        "aero_moment.csv": _csv(["alpha [deg]", "delta_e [deg]", "C_M [-]"], ad + [cm]),
        "power_thermal_max.csv": _csv(["altitude [m]", "mach [-]", "P_TE_max [W]"],
                                      [g["altitude_m"], g["mach"], p_te]),
        "power_electric_max.csv": _csv(["altitude [m]", "mach [-]", "P_EM_max [W]"],
                                       [g["altitude_m"], g["mach"], p_em]),
        "hybridization.csv": _csv(["throttle [-]", "altitude [m]", "mach [-]", "Phi [-]"],
                                  [g["throttle"], g["altitude_m"], g["mach"],
                                   hybridization_table(a, ac)]),
        "thrust.csv": _csv(["airspeed [m/s]", "shaft_power [W]", "altitude [m]", "thrust [N]"],
                           [g["airspeed_mps"], g["shaft_power_W"], g["altitude_m"],
                            thrust_table(a, ac)]),
        "fuel_kerosene.csv": _csv(["thermal_power [W]", "altitude [m]", "kerosene_flow [kg/s]"],
                                  [g["thermal_power_W"], g["altitude_m"],
                                   kerosene_table(a, ac)]),
        "fuel_hydrogen.csv": _csv(["electric_power [W]", "hydrogen_flow [kg/s]"],
                                  [g["electric_power_W"], hydrogen_table(a, ac)]),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with the files on disk")
    ap.add_argument("--out", type=Path, default=HERE, help="output folder")
    args = ap.parse_args(argv)
    # the aircraft constants come from the output folder (so another aircraft can be made)
    ac = tomllib.loads((args.out / "aircraft.toml").read_text())
    files = build(ac)
    stale = []
    for name, text in files.items():
        path = args.out / name
        if args.check:
            if not path.exists() or path.read_text() != text:
                stale.append(name)
        else:
            path.write_text(text)
    if stale:
        print("stale tables: " + ", ".join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
