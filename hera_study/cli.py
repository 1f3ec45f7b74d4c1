"""``hera-sym study``: a design study of the hybridization trade space, every design through
the whole chain with its own envelope and gain tables (registered in the entry-point group
``hera_sym.commands``; the work is :func:`hera_study.runner.run_study`).

Output folder (``--out``, default ``./hera_studies/<study>``, ``<study>-quick`` with
``--quick``): ``designs.jsonl`` (one record per finished design, appended and flushed),
``study.json`` (the definition and its fingerprint, checked by ``--resume``),
``tables/<key>/{envelope,gains}`` (each design's tables, each folder written whole),
``designs.csv`` and ``study_results.json`` (written whole at the end) and with ``--plot``
the figures ``study_trade.png``, ``study_pareto.png``, ``study_contours.png``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from hera_study.definition import load_study, shipped_studies
from hera_study.runner import RECORDS_FILE, record_problem, run_study
from hera_sym.campaigns.records import scan_records
from hera_sym.cli.common import UsageError, add_executor_flags, check_scheduler, check_writable
from hera_sym.cli.progress import progress_bar
from hera_sym.model.plant import Aircraft

HELP = "design study: each design's envelope, tables, optimal and TECS-flown missions"
# default output folder under the current directory: not "hera_study", the package's own
# folder name in a clone (a study run from the repository's root would write into it)
OUT_DIR = "hera_studies"


def add_arguments(sp):
    """Flags of ``hera-sym study``."""
    sp.add_argument("study", nargs="?", default=None,
                    help=f"a shipped study ({', '.join(shipped_studies())}; default "
                         "hybridization) or a study .toml file")
    add_executor_flags(sp, "--out")
    sp.add_argument("--out", default=None, metavar="DIR",
                    help=f"output folder (default ./{OUT_DIR}/<study>, <study>-quick with "
                         "--quick)")
    sp.add_argument("--resume", action="store_true",
                    help="continue the study recorded in --out: run only the missing designs")
    sp.add_argument("--quick", action="store_true",
                    help="the study file's quick form ([quick]: fewer designs, a coarse grid)")
    sp.add_argument("--optimize", action="store_true",
                    help="also minimize the study's figure over the continuous variables "
                         "(SLSQP, exact gradients) and verify the optimum in closed loop")
    sp.add_argument("--plot", action="store_true", help="also draw the figures (PNG)")
    sp.add_argument("--no-progress", action="store_true",
                    help="no progress bar (it is shown only when stderr is a terminal)")


def run(args):
    """Run ``hera-sym study``; returns the results (``--json``) or their text."""
    check_scheduler(args.scheduler)
    study = load_study(args.study, quick=args.quick, ac=Aircraft.load(args.dataset))
    if args.optimize and not study.continuous:
        raise UsageError(f"--optimize: {study.path} has no continuous design variable to "
                         "move (a controller file is not one)")
    name = f"{study.name}-quick" if args.quick else study.name
    out = Path(args.out) if args.out else Path(OUT_DIR) / name
    check_writable(out, f"--out {out}")
    progress, stop = None, None
    if not args.no_progress and sys.stderr.isatty():
        progress, stop = progress_bar("hera-sym study", "designs", len(study.designs))
    try:
        res = run_study(study, out, workers=args.workers, scheduler=args.scheduler,
                        resume=args.resume, dataset=args.dataset, progress=progress,
                        optimize=args.optimize, plot=args.plot)
    except BaseException as err:  # Ctrl-C, SIGTERM: say what is kept
        if stop:
            stop()
        if not isinstance(err, Exception):
            n = len(scan_records(out / RECORDS_FILE, record_problem)[0])
            if n:
                err.add_note(f"{n} designs are recorded in {out / RECORDS_FILE}; continue "
                             "with --resume")
        raise
    if stop:
        stop()
    return res if args.json else results_text(study, res)


def results_text(study, res):
    """The study's results as text: one line per design, the best, the Pareto fronts."""
    names = [v.name for v in study.variables]
    lines = [f"{study.name}: {len(res['designs'])} designs ({len(res['feasible'])} feasible, "
             f"{len(res['failed'])} failed), {res['executed']} run in "
             f"{res['wall_time_s']:.1f} s ({res['executor']})",
             "  " + "  ".join(f"{n:>20}" for n in names)
             + f"  {'mission fuel kg':>15} {'CO2 kg':>8} {'ceiling m':>9} {'V_S m/s':>8} "
               f"{'MC V/V_S':>8}  feasible"]
    for d in res["designs"]:
        f = d["figures"]

        def cell(key, fmt, width, f=f):
            v = f.get(key)
            return f"{'-':>{width}}" if v is None else f"{v:{width}{fmt}}"

        fuel = None if f.get("mission_fuel_kerosene_kg") is None else \
            f["mission_fuel_kerosene_kg"] + f["mission_fuel_h2_kg"]
        vals = "  ".join(f"{d['design'][n]!s:>20}" for n in names)
        lines.append(f"  {vals}  {'-' if fuel is None else f'{fuel:.1f}':>15} "
                     f"{cell('mission_co2_kg', '.1f', 8)} {cell('service_ceiling_m', '.0f', 9)} "
                     f"{cell('stall_speed_mps', '.2f', 8)} "
                     f"{cell('campaign_speed_ratio_min', '.3f', 8)}  "
                     + ("yes" if d["feasible"] else "no: " + (d["error"] or
                                                               "; ".join(d["violations"]))))
    if res["best"]:
        b = res["best"]
        lines.append(f"best feasible design by {study.minimize}: #{b['index']} "
                     + ", ".join(f"{k} = {v}" for k, v in b["design"].items())
                     + f" ({b['figures'][study.minimize]:.2f})")
    for key, idx in res["pareto"].items():
        x, y = key.split("__")
        lines.append(f"Pareto front {x} vs {y}: designs {', '.join(map(str, idx)) or 'none'}")
    opt = res.get("optimum")
    if opt and "error" in opt:
        lines.append(f"optimum: not found ({opt['error']})")
    elif opt:
        lines.append(f"optimum ({opt['status']}, {opt['iterations']} iterations): "
                     + ", ".join(f"{k} = {v:.4f}" for k, v in opt["design"].items())
                     + f"; {study.minimize} {opt['predicted'][study.minimize]:.2f}, verified "
                     f"{opt['verified']['figures'].get(study.minimize, float('nan')):.2f}, "
                     + ("feasible in closed loop" if opt["verified"]["feasible"] else
                        "NOT feasible in closed loop: " + (opt["verified"]["error"] or
                                                           "; ".join(opt["verified"]
                                                                     ["violations"]))))
    lines += [f"wrote {f}" for f in res["files"]]
    return "\n".join(lines)


COMMAND = (HELP, add_arguments, run)
