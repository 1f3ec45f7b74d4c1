"""``hera`` command line: parse, call the library, write. Errors are one line on stderr.

The model's subcommands (``trim``, ``envelope``, ``sim``) are registered in :data:`COMMANDS`
(name -> (help, add_arguments, run)). Other packages add theirs without this module importing
them: the ``hera`` console script (:mod:`hera.cli`) passes ``COMMANDS`` plus ``tuning``'s
``hera gains`` to :func:`main`.

Exit status: 0 on success, 2 for a usage, data or solver error (one line on stderr), 130
when interrupted (Ctrl-C, SIGINT), 143 when terminated (SIGTERM).
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import tempfile
import threading
from pathlib import Path

from hera_sym.data import json_safe
from hera_sym.errors import HeraError
from hera_sym.interrupts import (
    Terminated,
    casadi_interrupt_lines_dropped,
    guard,
    raise_terminated,
)
from hera_sym.outputs import MANIFEST, check_output_folder, staged_folder

# largest --n-altitudes of hera envelope (the default 40 takes about 0.8 s, 1000 about 20 s)
MAX_ENVELOPE_ALTITUDES = 1000
ENVELOPE_TABLES_DIR = "envelope_tables"  # --write-tables without DIR: under the current folder


class UsageError(HeraError):
    """A command-line flag has a bad value."""


def number_flag(name, positive=False):
    """argparse type: a finite (with ``positive``, a positive) number; the one-line message
    names the flag ``name``."""
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} expects a number, got '{text}'") from None
        if not math.isfinite(v) or (positive and v <= 0):
            kind = "positive" if positive else "finite"
            raise argparse.ArgumentTypeError(f"{name} expects a {kind} number, got '{text}'")
        return v
    return conv


def _positive(name):
    return number_flag(name, positive=True)


def _number(name):
    return number_flag(name)


def _add_common(sp):
    sp.add_argument("--dataset", default=None,
                    help="dataset folder (default: the bundled UERA dataset)")
    sp.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    sp.add_argument("--debug", action="store_true", help="show tracebacks")


# -- hera trim ----------------------------------------------------------------------------
def _trim_args(sp):
    sp.add_argument("--speed", type=_positive("--speed"), help="true airspeed [m/s]")
    sp.add_argument("--altitude", type=_number("--altitude"), required=True,
                    help="altitude [m]")
    sp.add_argument("--mass", type=_positive("--mass"), default=None,
                    help="total mass [kg] (default: the dataset's zero-fuel mass plus its "
                         "default fuel load, 26000 for tables/uera)")
    sp.add_argument("--gamma", type=_number("--gamma"), default=None,
                    help="flight-path angle [deg] (default 0 unless --throttle is given)")
    sp.add_argument("--throttle", type=_number("--throttle"), default=None,
                    help="throttle delta_T [-]: with --speed solves for gamma, with --gamma "
                         "for the speed")


def _trim_run(args):
    from hera_sym.linearize import matrices, modes
    from hera_sym.plant import Aircraft
    from hera_sym.trim import trim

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


# -- hera envelope ------------------------------------------------------------------------
def _envelope_args(sp):
    sp.add_argument("--mass", type=_positive("--mass"), default=None,
                    help="total mass [kg] (default: the dataset's zero-fuel mass plus its "
                         "default fuel load, 26000 for tables/uera)")
    sp.add_argument("--n-altitudes", type=int, default=40, dest="altitudes", metavar="N",
                    help="number of altitudes from sea level to the absolute ceiling "
                         f"(2 to {MAX_ENVELOPE_ALTITUDES}, default 40)")
    sp.add_argument("--plot", default=None, metavar="FILE",
                    help="write the (V, h) envelope picture to FILE (.png, plus an .svg)")
    sp.add_argument("--write-tables", nargs="?", const=ENVELOPE_TABLES_DIR, default=None,
                    metavar="DIR",
                    help="also write the controller's envelope tables to DIR (default: "
                         f"./{ENVELOPE_TABLES_DIR}; 'make tables' names the dataset folder)")


def _envelope_run(args):
    from hera_sym.envelope import envelope
    from hera_sym.plant import Aircraft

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
        from hera_sym.plots import envelope_figure

        envelope_figure(ac, env, args.plot)
        files.append(args.plot)
        if Path(args.plot).suffix.lower() == ".png":
            files.append(str(Path(args.plot).with_suffix(".svg")))
    if args.write_tables is not None:
        from hera_sym.envelope_tables import write_envelope_tables
        from hera_sym.outputs import staged_files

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


# -- hera sim -----------------------------------------------------------------------------
SIM_DIR = "hera_sim"  # default output folder under the current directory: ./hera_sim/<name>


def _sim_args(sp):
    sp.add_argument("scenario", help="a shipped scenario name (decoupling-speed, "
                    "decoupling-altitude, climb-stall-protection, climb-max-roc, descent, "
                    "mission) or a scenario .toml file")
    sp.add_argument("--out", default=None, metavar="DIR",
                    help=f"folder for the time histories (CSV), the summary (JSON) and the "
                         f"plots (default ./{SIM_DIR}/<scenario>); written whole or not at all")
    sp.add_argument("--controller", default=None, metavar="FILE",
                    help="TOML file overriding controller parameters (see the dataset's "
                         "controller.toml)")
    sp.add_argument("--plot", action="store_true",
                    help="also draw the paper's figure layouts (PNG) into the output folder")
    sp.add_argument("--poles", action="store_true",
                    help="print the closed-loop poles at the initial trim")


def _sim_run(args):
    import numpy as np

    from hera_sym.plant import Aircraft
    from hera_sym.scenarios import load_scenario
    from hera_sym.simulate import simulator

    scenario = load_scenario(args.scenario)  # its name is a plain file name (checked there)
    out_dir = Path(args.out) if args.out else Path(SIM_DIR) / scenario.name
    check_output_folder(out_dir, "hera sim", f"--out {out_dir}")
    check_writable(out_dir.absolute().parent, f"--out {out_dir}")
    if args.controller is not None and not Path(args.controller).is_file():
        raise UsageError(f"--controller {args.controller}: file not found")
    ac = Aircraft.load(args.dataset)
    sim, c = simulator(ac, controller_file=args.controller)
    res = sim.run(scenario, c)
    out = res.summary()
    if args.poles:
        lam = sim.cl.poles(res.x[0], res.setpoints[0], c)
        lam = lam[np.argsort(-lam.real)]
        out["poles"] = [{"real": float(z.real), "imag": float(z.imag)} for z in lam]
    with staged_folder(out_dir, "hera sim", f"--out {out_dir}") as tmp:
        res.write_csv(tmp / "timeseries.csv")
        (tmp / "summary.json").write_text(json.dumps(json_safe(out), indent=2) + "\n")
        if args.plot:
            from hera_sym.sim_plots import scenario_figures

            scenario_figures(ac, res, tmp)
    out["files"] = sorted(str(out_dir / f.name) for f in out_dir.iterdir()
                          if f.name != MANIFEST)
    if res.error:
        if args.json:
            print(json.dumps(json_safe(out), indent=2, allow_nan=False, default=str))
        raise SimulationFailed(f"{res.error} (results up to then in {out_dir})")
    if args.json:
        return out
    lines = [f"{scenario.name}: {scenario.description}",
             f"  {out['duration_s']:.0f} s simulated in {out['wall_time_s']:.2f} s, range "
             f"{out['range_km']:.1f} km, fuel {out['fuel_kerosene_kg']:.1f} kg kerosene + "
             f"{out['fuel_h2_kg']:.2f} kg H2",
             f"  altitude {out['min_altitude_m']:.1f} to {out['max_altitude_m']:.1f} m, final "
             f"{out['final_altitude_m']:.1f} m at {out['final_speed_mps']:.2f} m/s",
             f"  min V/V_S {out['min_speed_ratio_stall']:.3f}, theta {out['min_theta_deg']:.2f}"
             f" to {out['max_theta_deg']:.2f} deg, hybridization {out['hybridization_mean']:.3f}"
             " (thrust not saturated)",
             f"  SoECP {out['soecp_time_s']:.0f} s, PoECP {out['poecp_time_s']:.0f} s, "
             f"non-smooth operations in the closed loop: {out['nonsmooth_ops']}"]
    lines += [f"  note: {n}" for n in out["notes"]]
    if args.poles:
        lines.append("  closed-loop poles at the initial trim [1/s]: " + ", ".join(
            f"{p['real']:.4g}{p['imag']:+.4g}j" for p in out["poles"]))
    lines.append(f"  wrote {len(out['files'])} files to {out_dir}")
    return "\n".join(lines)


class SimulationFailed(HeraError):
    """A simulation stopped early (the results up to then are written)."""


def check_writable(folder, flag):
    """Create ``folder`` and check it is writable before any work is done.

    The probe file has a unique name (:func:`tempfile.mkstemp`), so concurrent runs writing
    to the same folder do not remove each other's probe. Raises :class:`UsageError` naming
    ``flag``.
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".hera-write-test-"):
            pass
    except OSError as err:
        raise UsageError(f"{flag}: cannot write to {folder} ({err.strerror or err})") from None


COMMANDS = {
    "trim": ("trim and linearize at one flight condition", _trim_args, _trim_run),
    "envelope": ("flight envelope: stall and maximum speeds, climb, ceilings",
                 _envelope_args, _envelope_run),
    "sim": ("closed-loop TECS simulation of a scenario", _sim_args, _sim_run),
    "fmu": __import__("hera_sym.fmu_cli", fromlist=["COMMAND"]).COMMAND,
    "mc": __import__("hera_sym.mc_cli", fromlist=["COMMAND"]).COMMAND,
    "tune": __import__("hera_sym.tune_cli", fromlist=["COMMAND"]).COMMAND,
}


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``hera trim: argument --speed: ... (hera trim --help)``."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def build_parser(commands=None):
    """The ``hera`` argument parser with the subcommands of ``commands`` (default
    :data:`COMMANDS`): ``{name: (help, add_arguments(subparser), run(args))}``."""
    commands = COMMANDS if commands is None else commands
    ap = _Parser(prog="hera", description="Hybrid-electric regional aircraft toolchain: "
                 + ", ".join(commands) + ".")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND",
                            parser_class=_Parser)
    for name, (help_text, add_args, _run) in commands.items():
        sp = sub.add_parser(name, help=help_text, description=help_text)
        _add_common(sp)
        add_args(sp)
    return ap


def main(argv=None, commands=None):
    """Run one ``hera`` subcommand of ``commands`` (default :data:`COMMANDS`) with the
    arguments ``argv`` (default ``sys.argv[1:]``); returns the exit status (see the module
    docstring)."""
    commands = COMMANDS if commands is None else commands
    ap = build_parser(commands)
    args = ap.parse_args(argv)
    run = commands[args.command][2]
    in_main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, raise_terminated) if in_main else None
    try:
        # an interrupt that CasADi reported as a failure is still one, in one line
        with casadi_interrupt_lines_dropped(), guard():
            result = run(args)
    except Terminated:
        print(f"hera {args.command}: terminated", file=sys.stderr)
        return 143
    except HeraError as err:
        if args.debug:
            raise
        print(f"hera {args.command}: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # unwritable output folder, missing file, full disk, ...
        if args.debug:
            raise
        where = f" {err.filename}" if getattr(err, "filename", None) else ""
        print(f"hera {args.command}: cannot access{where}: {err.strerror or err}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hera {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, old if old is not None else signal.SIG_DFL)
    if isinstance(result, dict):
        print(json.dumps(json_safe(result), indent=2, allow_nan=False, default=str))
    elif result:
        print(result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
