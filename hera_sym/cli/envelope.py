"""``hera-sym envelope``: the flight envelope calculator."""

from __future__ import annotations

from pathlib import Path

from hera_sym.analysis.envelope import TOP_FRACTION, envelope
from hera_sym.analysis.envelope_tables import write_envelope_tables
from hera_sym.cli.common import UsageError, check_writable, positive_flag
from hera_sym.core.outputs import staged_files
from hera_sym.model.plant import Aircraft
from hera_sym.plots.envelope import envelope_figure

# largest --n-altitudes of hera-sym envelope (the default 40 takes about 0.8 s, 1000 about 20 s)
MAX_ENVELOPE_ALTITUDES = 1000
ENVELOPE_TABLES_DIR = "envelope_tables"  # --write-tables without DIR: under the current folder


def _envelope_args(sp):
    sp.add_argument("--mass", type=positive_flag("--mass"), default=None,
                    help="total mass [kg] (default: the dataset's zero-fuel mass plus its "
                         "default fuel load, 26000 for tables/uera)")
    sp.add_argument("--n-altitudes", type=int, default=40, dest="altitudes", metavar="N",
                    help=f"number of altitudes from sea level to {TOP_FRACTION:g} of the "
                         f"absolute ceiling (2 to {MAX_ENVELOPE_ALTITUDES}, default 40)")
    sp.add_argument("--plot", default=None, metavar="FILE",
                    help="write the (V, h) envelope picture to FILE (.png, plus an .svg)")
    sp.add_argument("--write-tables", nargs="?", const=ENVELOPE_TABLES_DIR, default=None,
                    metavar="DIR",
                    help="also write the controller's envelope tables to DIR (default: "
                         f"./{ENVELOPE_TABLES_DIR}; 'make tables' names the dataset folder)")


def _envelope_run(args):
    ac = Aircraft.load(args.dataset)
    if args.mass is None:
        args.mass = ac.default_mass()
    if args.plot and Path(args.plot).suffix.lower() not in (".png", ".svg", ".pdf"):
        raise UsageError(f"--plot {args.plot}: expected a .png, .svg or .pdf file name")
    if args.plot:
        check_writable(Path(args.plot).parent, f"--plot {args.plot}")
    if args.write_tables is not None:
        check_writable(Path(args.write_tables), f"--write-tables {args.write_tables}")
    if args.mass > ac.mtom:
        raise UsageError(f"--mass {args.mass:g} kg is above the maximum take-off mass "
                         f"{ac.mtom:g} kg")
    if args.mass < ac.zero_fuel_mass:
        raise UsageError(f"--mass {args.mass:g} kg is below the zero-fuel mass "
                         f"{ac.zero_fuel_mass:g} kg")
    if not 2 <= args.altitudes <= MAX_ENVELOPE_ALTITUDES:
        raise UsageError(f"--n-altitudes expects 2 to {MAX_ENVELOPE_ALTITUDES}, got "
                         f"{args.altitudes}")
    env = envelope(ac, args.mass, n_altitudes=args.altitudes)
    out = env.summary()
    files = []
    if args.plot:
        envelope_figure(ac, env, args.plot)
        files.append(args.plot)
        if Path(args.plot).suffix.lower() == ".png":
            files.append(str(Path(args.plot).with_suffix(".svg")))
    if args.write_tables is not None:
        folder = Path(args.write_tables)
        with staged_files(folder) as tmp:  # every table computed and written, then renamed
            names = [p.name for p in write_envelope_tables(ac, tmp)]
        files += [str(folder / n) for n in names]
    out["files"] = files
    if args.json:
        return out
    lines = [f"level-flight envelope, mass {out['mass_kg']:.0f} kg",
             f"{'h [m]':>8} {'V_S':>7} {'V_max':>7} {'V_y':>7} {'ROC_max':>8} "
             f"{'gamma_max':>9}",
             f"{'':>8} {'[m/s]':>7} {'[m/s]':>7} {'[m/s]':>7} {'[m/s]':>8} {'[deg]':>9}"]
    step = max(1, len(env.altitude) // 10)
    for i in range(0, len(env.altitude), step):
        lines.append(f"{out['altitude_m'][i]:8.0f} {out['stall_speed_mps'][i]:7.1f} "
                     f"{out['max_speed_mps'][i]:7.1f} {out['best_climb_speed_mps'][i]:7.1f} "
                     f"{out['max_roc_mps'][i]:8.2f} {out['gamma_max_deg'][i]:9.2f}")
    lines.append(f"service ceiling {out['service_ceiling_m']:.0f} m, absolute ceiling "
                 f"{out['absolute_ceiling_m']:.0f} m")
    sc = out["sensitivities"]["service_ceiling_m"]
    lines.append(f"service ceiling sensitivity: {sc['per_mass_kg']:+.3f} m/kg, "
                 f"{sc['per_electric_power_w'] * 1e5:+.0f} m per 100 kW of electric power "
                 "(per unit)")
    lines += [f"wrote {f}" for f in files]
    return "\n".join(lines)


COMMAND = ("flight envelope: stall and maximum speeds, climb, ceilings", _envelope_args,
           _envelope_run)
