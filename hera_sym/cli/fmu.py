"""``hera-sym fmu``: export the closed loop (or the actuated plant) as an FMI 2.0 Model Exchange
FMU (:data:`COMMAND`, registered in :data:`hera_sym.cli.main.COMMANDS`); the work is
:func:`hera_sym.export.fmu.export_fmu`.
"""

from __future__ import annotations

from pathlib import Path

from hera_sym.cli.common import (
    UsageError,
    check_file_flag,
    check_writable,
    finite_flag,
    positive_flag,
)
from hera_sym.export.fmu import default_out, export_fmu
from hera_sym.model.plant import Aircraft

# the same values as hera_sym.export.fmu (checked by tests/test_fmu.py)
WHATS = ("closed-loop", "plant")
IDENTIFIERS = {"closed-loop": "hera_closed_loop", "plant": "hera_plant"}
DEFAULT_SPEED, DEFAULT_ALTITUDE = 120.0, 3000.0
HELP = "export the closed loop (or the plant) as an FMI 2.0 Model Exchange FMU"


def fmu_args(sp):
    """Flags of ``hera-sym fmu``."""
    sp.add_argument("--what", choices=WHATS, default="closed-loop",
                    help="the TECS closed loop (inputs: altitude and airspeed setpoints) or the "
                         "open-loop actuated plant (inputs: elevator and throttle commands); "
                         "default closed-loop")
    sp.add_argument("--controller", default=None, metavar="FILE",
                    help="TOML file overriding controller parameters (their start values; they "
                         "stay tunable in the FMU)")
    sp.add_argument("--out", default=None, metavar="FILE.fmu",
                    help="the FMU file (default ./" + IDENTIFIERS["closed-loop"] + ".fmu or ./"
                         + IDENTIFIERS["plant"] + ".fmu); written whole or not at all")
    sp.add_argument("--speed", type=positive_flag("--speed"), default=None,
                    help=f"true airspeed of the start trim [m/s] (default {DEFAULT_SPEED:g})")
    sp.add_argument("--altitude", type=finite_flag("--altitude"), default=None,
                    help=f"altitude of the start trim [m] (default {DEFAULT_ALTITUDE:g})")
    sp.add_argument("--mass", type=positive_flag("--mass"), default=None,
                    help="mass of the start trim [kg] (default: the dataset's default mass)")
    sp.add_argument("--stop-time", type=positive_flag("--stop-time"), default=None,
                    dest="stop_time", help="stop time of the default experiment [s] (default 100)")


def fmu_run(args):
    """Export the FMU; a summary (JSON object with ``--json``)."""
    out = Path(args.out) if args.out else default_out(args.what)
    if out.suffix.lower() != ".fmu":
        raise UsageError(f"--out {out}: expected a file name ending in .fmu")
    if args.controller is not None:
        if args.what != "closed-loop":
            raise UsageError("--controller applies to the closed loop only (--what closed-loop)")
        check_file_flag("--controller", args.controller, "controller file")
    check_writable(out.absolute().parent, f"--out {out}")
    ac = Aircraft.load(args.dataset)
    res = export_fmu(ac, args.what, out, controller_file=args.controller, speed=args.speed,
                     altitude=args.altitude, mass=args.mass, stop_time=args.stop_time)
    s = res.summary()
    if args.json:
        return s
    op = s["start"]
    lines = [
        f"wrote {s['file']}: FMI {s['fmi_version']} Model Exchange, {s['platform']}, "
        f"{s['size_bytes'] / 1e6:.1f} MB, exported in {s['export_time_s']:.1f} s "
        f"(C compiler {s['compile_time_s']:.1f} s)",
        f"  start: level trim at {op['speed_mps']:g} m/s, {op['altitude_m']:g} m, "
        f"{op['mass_kg']:g} kg",
        f"  {len(s['states'])} states, no event indicators",
        f"  inputs: {', '.join(s['inputs'])}",
        f"  parameters: {len(s['tunable_parameters'])} tunable, "
        f"{len(s['fixed_parameters'])} fixed ({', '.join(s['fixed_parameters'])})",
        f"  outputs ({len(s['outputs'])}): {', '.join(s['outputs'])}",
        f"  {len(s['locals'])} more variables readable as locals",
    ]
    return "\n".join(lines)


COMMAND = (HELP, fmu_args, fmu_run)
