"""``hera-sym trim``: trim and linearize at one flight condition."""

from __future__ import annotations

import math

from hera_sym.analysis.linearize import matrices, modes
from hera_sym.analysis.trim import trim
from hera_sym.cli.common import UsageError, finite_flag, positive_flag
from hera_sym.model.plant import Aircraft


def _trim_args(sp):
    sp.add_argument("--speed", type=positive_flag("--speed"), help="true airspeed [m/s]")
    sp.add_argument("--altitude", type=finite_flag("--altitude"), required=True,
                    help="altitude [m]")
    sp.add_argument("--mass", type=positive_flag("--mass"), default=None,
                    help="total mass [kg] (default: the dataset's zero-fuel mass plus its "
                         "default fuel load, 26000 for tables/uera)")
    sp.add_argument("--gamma", type=finite_flag("--gamma"), default=None,
                    help="flight-path angle [deg] (default 0 unless --throttle is given)")
    sp.add_argument("--throttle", type=finite_flag("--throttle"), default=None,
                    help="throttle delta_T [-]: with --speed solves for gamma, with --gamma "
                         "for the speed")


def _trim_run(args):
    if args.speed is None and (args.gamma is None or args.throttle is None):
        raise UsageError("give --speed, or --gamma with --throttle for the free-speed trim")
    ac = Aircraft.load(args.dataset)
    gamma = math.radians(args.gamma) if args.gamma is not None else None
    mass = ac.default_mass() if args.mass is None else args.mass
    op = trim(ac, speed=args.speed, altitude=args.altitude, mass=mass, gamma=gamma,
              throttle=args.throttle)
    a = matrices(ac, op.x, op.u, op.p)[0]
    out = op.summary()
    out["modes"] = [m.as_dict() for m in modes(a)]
    if args.json:
        return out
    rows = [
        ("speed", f"{out['speed_mps']:.2f} m/s (CAS {out['cas_mps']:.2f} m/s, "
                  f"M {out['mach']:.3f})"),
        ("altitude", f"{out['altitude_m']:.1f} m"), ("mass", f"{out['mass_kg']:.1f} kg"),
        ("gamma", f"{out['gamma_deg']:.3f} deg"), ("alpha", f"{out['alpha_deg']:.3f} deg"),
        ("theta", f"{out['theta_deg']:.3f} deg"),
        ("elevator", f"{out['elevator_deg']:.3f} deg"), ("throttle", f"{out['throttle']:.4f}"),
        ("thrust", f"{out['thrust_n']:.1f} N"),
        ("thermal power", f"{out['power_thermal_w'] / 1e3:.1f} kW (all units)"),
        ("electric power", f"{out['power_electric_w'] / 1e3:.1f} kW (all units)"),
        ("hybridization", f"{out['hybridization']:.3f}"),
        ("kerosene flow", f"{out['fuel_flow_kerosene_kgps'] * 3600:.1f} kg/h"),
        ("hydrogen flow", f"{out['fuel_flow_h2_kgps'] * 3600:.1f} kg/h"),
        ("residual", f"{out['residual_norm']:.2e}"),
    ]
    for m in out["modes"]:
        rows.append((m["name"].replace("_", " "),
                     f"wn {m['wn_radps']:.3f} rad/s, zeta {m['zeta']:.3f}, "
                     f"period {m['period_s']:.1f} s"))
    for w in out["warnings"]:
        rows.append(("warning", w))
    for w in out["advisories"]:
        rows.append(("advisory", w))
    return "\n".join(f"{k:>15}  {v}" for k, v in rows)


COMMAND = ("trim and linearize at one flight condition", _trim_args, _trim_run)
