"""``hera-sym gains``: design the scheduled inner-loop gains over a (V, h) grid and write the
tables.

:data:`COMMAND` is registered as ``gains`` in the entry-point group ``hera_sym.commands``
(``pyproject.toml``), through which :mod:`hera_sym.cli.main` finds it without importing this
package (it adds ``--dataset``, ``--json`` and ``--debug``); ``python -m hera_gains.cli`` runs
it alone::

    hera-sym gains [--mass M] [--speeds 70:160:10] [--altitudes 0:8000:1000] [--out DIR]
               [--plots DIR] [--jobs N] [--json]

The gain set is written to ``--out`` (default ``./gains``, under the current folder; never
into the dataset or the installed package unless named), whole: into a temporary folder
beside it, renamed into place when complete (:mod:`hera_sym.core.outputs`). A grid has at most
:data:`MAX_BREAKPOINTS` breakpoints per axis and :data:`MAX_POINTS` points. Ctrl-C or SIGTERM
stop the workers and print one line (exit 130 or 143).

With ``--json`` :func:`run` returns the summary dict (printed as one JSON object): ``grid``
(``speeds_mps``, ``altitudes_m``), ``mass_kg``, ``points`` (``total``, ``designed``,
``failed`` = not designed, ``outside_envelope``, ``missed_target``, ``reasons``: one entry
per point not designed), ``min_phase_margin_deg``, ``min_gain_margin_db``,
``min_disk_margin``, ``max_overshoot_pct``, ``rise_time_s`` (``min``, ``max``) -- each over
the designed points and both loops, with the tabulated gains -- ``loops`` (the same per
loop), ``smoothing_weight``, ``elapsed_s``, ``jobs`` and ``files`` (paths written).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from hera_gains.export import OWNER, write_all
from hera_gains.grid import design_grid
from hera_gains.plots import write_plots
from hera_gains.spec import DEFAULT_ALTITUDES, DEFAULT_SPEEDS
from hera_sym.cli.common import MAX_LOCAL_WORKERS, check_writable, count_flag
from hera_sym.cli.main import main as hera_main
from hera_sym.control.gain_schedule import AXIS_RANGES
from hera_sym.core.errors import HeraError
from hera_sym.core.outputs import OutputError, check_output_folder, resolved
from hera_sym.model.plant import Aircraft

MIN_BREAKPOINTS = 4  # a cubic B-spline axis needs at least 4 breakpoints
MAX_BREAKPOINTS = 200  # per axis
MAX_POINTS = 5000  # per grid: about 6 minutes on two processes (the default 90 take 7 s)
MIN_ALTITUDE_SPAN_M = 100.0  # [m] an altitude grid spanning less is a unit slip (km for m)
DEFAULT_OUT = "gains"  # under the current folder
HELP = "design the scheduled inner-loop gains over a (V, h) grid and write the tables"


class GainsUsageError(HeraError):
    """A ``hera-sym gains`` flag has a bad value."""


def parse_range(text, flag, positive=False, example=None, axis=None):
    """Breakpoints from ``start:stop:step`` (stop included when on the step) or a
    comma-separated list; raises :class:`GainsUsageError` naming ``flag``. ``axis``
    (``"airspeed"`` or ``"altitude"``): the breakpoints must lie in the range a gain set's
    reader accepts (``hera_sym.control.gain_schedule.AXIS_RANGES``: a unit slip, feet for
    metres, is refused here, before a set its reader would refuse is written; an altitude
    grid spanning less than :data:`MIN_ALTITUDE_SPAN_M`, kilometres for metres, too)."""

    altitudes = axis == "altitude" or flag == "--altitudes"
    example = example or (DEFAULT_ALTITUDES if altitudes else DEFAULT_SPEEDS)
    form = (f"{flag}: expected start:stop:step (e.g. {example}) or a comma-separated "
            "list of increasing numbers")
    text = str(text).strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            start, stop, step = parts
            if not all(math.isfinite(p) for p in parts):
                raise ValueError
            if step <= 0 or stop <= start:
                raise GainsUsageError(f"{form}, got '{text}' (needs stop > start and step > 0)")
            count = (stop - start) / step
            if not count < MAX_BREAKPOINTS:  # also inf: checked before anything is allocated
                raise GainsUsageError(f"{flag}: '{text}' gives {_count(count)} breakpoints, at "
                                      f"most {MAX_BREAKPOINTS} are allowed")
            n = int(math.floor(count + 1e-9)) + 1
            vals = start + step * np.arange(n)
        else:
            parts = text.split(",")
            if len(parts) > MAX_BREAKPOINTS:
                raise GainsUsageError(f"{flag}: {len(parts)} breakpoints, at most "
                                      f"{MAX_BREAKPOINTS} are allowed")
            vals = np.array([float(p) for p in parts])
            if not np.all(np.isfinite(vals)):
                raise ValueError
    except ValueError:
        raise GainsUsageError(f"{form}, got '{text}'") from None
    if len(vals) < MIN_BREAKPOINTS:
        raise GainsUsageError(f"{flag}: '{text}' gives {len(vals)} breakpoints, at least "
                              f"{MIN_BREAKPOINTS} are needed for the cubic B-spline tables")
    if np.any(np.diff(vals) <= 0):
        raise GainsUsageError(f"{form}, got '{text}' (not strictly increasing)")
    if positive and vals[0] <= 0:
        raise GainsUsageError(f"{flag}: speeds must be positive, got '{text}'")
    if axis is not None:
        lo, hi = AXIS_RANGES[axis]
        unit = "m/s" if axis == "airspeed" else "m"
        bad = vals[(vals < lo) | (vals > hi)]
        if bad.size:
            raise GainsUsageError(f"{flag}: {bad[0]:g} {unit} is outside the plausible {axis} "
                                  f"range [{lo:g}, {hi:g}] {unit} of a gain set")
    if axis == "altitude" and vals[-1] - vals[0] < MIN_ALTITUDE_SPAN_M:
        raise GainsUsageError(f"{flag}: '{text}' spans {vals[-1] - vals[0]:g} m, less than "
                              f"{MIN_ALTITUDE_SPAN_M:g} m: altitudes are in metres (e.g. "
                              f"{example}), not kilometres")
    return vals


def _count(x):
    return f"{math.floor(x) + 1:.0f}" if math.isfinite(x) else "infinitely many"


def add_arguments(parser):
    """Add the ``hera-sym gains`` flags to an argparse (sub)parser."""
    parser.add_argument("--mass", type=float, default=None,
                        help="total mass [kg] (default: the dataset's zero-fuel mass plus its "
                             "default fuel load, 26000 for tables/uera)")
    parser.add_argument("--speeds", default=DEFAULT_SPEEDS,
                        help=f"true airspeeds [m/s], start:stop:step or a list "
                             f"(default {DEFAULT_SPEEDS})")
    parser.add_argument("--altitudes", default=DEFAULT_ALTITUDES,
                        help=f"altitudes [m], start:stop:step or a list "
                             f"(default {DEFAULT_ALTITUDES})")
    parser.add_argument("--out", default=DEFAULT_OUT,
                        help=f"folder of the gain set, replaced whole (default: ./{DEFAULT_OUT} "
                             "under the current folder; 'make tables' names tables/uera/gains)")
    parser.add_argument("--plots", default=None, metavar="DIR",
                        help="also write the gain surfaces, margins map and corner steps "
                             "(PNG) to DIR")
    parser.add_argument("--jobs", type=count_flag("--jobs", 1, MAX_LOCAL_WORKERS), default=2,
                        help=f"worker processes (default 2; 1 = serial; at most "
                             f"{MAX_LOCAL_WORKERS})")


def run(args):
    """Run ``hera-sym gains``; returns the summary dict with ``--json``, else a short text."""
    speeds = parse_range(args.speeds, "--speeds", positive=True, axis="airspeed")
    altitudes = parse_range(args.altitudes, "--altitudes", axis="altitude")
    if len(speeds) * len(altitudes) > MAX_POINTS:
        raise GainsUsageError(f"--speeds/--altitudes: {len(speeds)} x {len(altitudes)} = "
                              f"{len(speeds) * len(altitudes)} grid points, at most "
                              f"{MAX_POINTS} are allowed")
    dataset = getattr(args, "dataset", None)
    ac = Aircraft.load(dataset)
    if args.mass is not None:
        m0, mtom = ac.zero_fuel_mass, ac.mtom
        if not (math.isfinite(args.mass) and m0 <= args.mass <= mtom):
            raise GainsUsageError(f"--mass: {args.mass:g} kg is outside [{m0:g}, {mtom:g}] kg "
                                  "(zero-fuel mass to MTOM)")
    out = Path(args.out)
    check_output_folder(out, OWNER, f"--out {out}")  # a gain set of its own, or new
    # the set is written into a temporary folder beside --out: that parent must be writable
    check_writable(out.absolute().parent, f"--out {out}")  # before the design: no work lost
    if args.plots:
        _check_plots_folder(Path(args.plots), out)
        check_writable(Path(args.plots), "--plots")
    result = design_grid(speeds, altitudes, mass=args.mass, dataset=dataset, jobs=args.jobs,
                         progress=sys.stderr.isatty())
    files = write_all(result, out)
    if args.plots:
        result.files = files + write_plots(result, args.plots, dataset)
    summary = result.summary()
    if getattr(args, "json", False):
        return summary
    return format_summary(result, summary)


def _check_plots_folder(plots, out):
    """Refuse a ``--plots`` folder that is ``--out`` or inside it: the gain set's folder holds
    the set alone (its PNGs there would make the next run refuse the folder as not its own)."""
    try:
        p, o = resolved(plots), resolved(out)
    except OutputError as err:  # a loop of links
        raise GainsUsageError(f"--plots {plots} / --out {out}: {err}") from None
    if p == o or o in p.parents:
        raise GainsUsageError(f"--plots {plots}: expected a folder outside --out {out} (the "
                              "gain set's folder holds the set alone: PNGs there make the next "
                              "run refuse it)")


def format_summary(result, s):
    """Human-readable summary: counts, margins per loop, a status map and the files."""
    p = s["points"]
    lines = [f"hera-sym gains: {p['total']} points ({len(result.speeds_mps)} speeds x "
             f"{len(result.altitudes_m)} altitudes) at {s['mass_kg']:g} kg in "
             f"{s['elapsed_s']:.1f} s on {s['jobs']} process(es), smoothing "
             f"{s['smoothing_weight']:g}",
             f"  designed {p['designed']}, outside the envelope {p['outside_envelope']}, "
             f"missed the target {p['missed_target']} (filled: thin-plate in log space)"]
    for name, lp in s["loops"].items():
        tr = lp["rise_time_s"]
        lines.append(f"  {name:<9} PM >= {_f(lp['min_phase_margin_deg'], 1)} deg   GM >= "
                     f"{_f(lp['min_gain_margin_db'], 1)} dB   disk >= "
                     f"{_f(lp['min_disk_margin'], 2)}   overshoot <= "
                     f"{_f(lp['max_overshoot_pct'], 1)} %   rise {_f(tr['min'], 2)}-"
                     f"{_f(tr['max'], 2)} s")
    lines.append("  status (rows: altitude [m], columns: airspeed [m/s]; # designed, "
                 "x missed target, . outside)")
    sym = {"designed": "#", "failed": "x", "outside": "."}
    lines.append("  " + " " * 8 + " ".join(f"{v:>4.0f}" for v in result.speeds_mps))
    for j in range(len(result.altitudes_m) - 1, -1, -1):
        row = " ".join(f"{sym[result.status[i, j]]:>4}" for i in range(len(result.speeds_mps)))
        lines.append(f"  {result.altitudes_m[j]:>8.0f}{row}")
    lines.append(f"  wrote {len(s['files'])} files to {_folders(s['files'])}")
    return "\n".join(lines)


def _f(x, nd):
    return "n/a" if x is None else f"{x:.{nd}f}"


def _folders(files):
    return ", ".join(sorted({str(Path(f).parent) for f in files}))


COMMAND = (HELP, add_arguments, run)  # registered as "gains" (entry point hera_sym.commands)


def main(argv=None):
    """``python -m hera_gains.cli [flags]``: the same as ``hera-sym gains [flags]``."""
    return hera_main(["gains", *(sys.argv[1:] if argv is None else argv)],
                     commands={"gains": COMMAND})


if __name__ == "__main__":
    raise SystemExit(main())
