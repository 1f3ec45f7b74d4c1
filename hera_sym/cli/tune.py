"""``hera-sym tune``: gradient-based tuning of the TECS core through the simulation
(:data:`COMMAND`, registered in :data:`hera_sym.cli.main.COMMANDS`); the work is
:mod:`hera_sym.optimize.tecs_tuner`.
"""

from __future__ import annotations

import os
from pathlib import Path

from hera_sym.cli.common import UsageError, check_file_flag, check_writable
from hera_sym.control.closed_loop import closed_loop
from hera_sym.control.parameters import read_controller_file
from hera_sym.core.errors import DataError
from hera_sym.core.outputs import OutputError, resolved, staged_file
from hera_sym.model.plant import Aircraft
from hera_sym.optimize.tecs_tuner import (
    TuningProblem,
    evaluate_start,
    gradient_check,
    load_training_set,
    tune,
)

HELP = "tune the TECS core gains on a training set with the simulation's exact gradient"
DEFAULT_OUT = "tuned-controller.toml"  # under the current directory
MAX_ITER = 30


def tune_args(sp):
    """Flags of ``hera-sym tune``."""
    sp.add_argument("training", nargs="?", default=None,
                    help="a shipped training set (default tecs-core) or a training-set .toml "
                         "file (format in hera_sym/optimize/tecs_tuner.py)")
    sp.add_argument("--params", default=None, metavar="NAMES",
                    help="comma-separated parameters to tune (default: the training set's "
                         "'tune' list, K,K_TP,K_TI); also k_V, V_min_offset, V_max_offset, "
                         "dV_min, dV_max, stall_recovery, overspeed_recovery")
    sp.add_argument("--controller", default=None, metavar="FILE",
                    help="start from this controller file (overrides of the dataset's "
                         "controller.toml); the parameters not tuned keep its values")
    sp.add_argument("--out", default=None, metavar="FILE",
                    help=f"the tuned controller file (default ./{DEFAULT_OUT}); every key, SI "
                         "units; written whole or not at all")
    sp.add_argument("--max-iter", type=int, default=MAX_ITER, dest="max_iter",
                    help=f"largest number of L-BFGS-B iterations (default {MAX_ITER}); 0 "
                         "evaluates the cost and its gradient at the start and writes no "
                         "file")
    sp.add_argument("--gradient", choices=("adjoint", "forward"), default="adjoint",
                    help="the integrator's adjoint (default) or forward sensitivities")
    sp.add_argument("--check-gradient", action="store_true", dest="check_gradient",
                    help="also compare the gradient at the start with central finite "
                         "differences (2n more simulations of the training set, at "
                         "tolerances 1e-12)")


def tune_run(args):
    """Tune, write the controller file; a report (JSON object with ``--json``)."""


    out = Path(args.out) if args.out else Path(DEFAULT_OUT)
    if args.max_iter != 0:
        _check_out(args.out, out)
    check_file_flag("--controller", args.controller, "controller file")
    if args.max_iter < 0:
        raise UsageError(f"--max-iter {args.max_iter}: expected 0 (evaluate the start) or a "
                         "positive integer")
    if args.max_iter == 0 and args.out is not None:
        raise UsageError("--out: --max-iter 0 evaluates the start and writes no file")
    names = None
    if args.params is not None:
        names = [n.strip() for n in args.params.split(",") if n.strip()]
        if not names:
            raise UsageError("--params: expected comma-separated parameter names")
    if args.max_iter > 0:  # --max-iter 0 writes nothing
        check_writable(out.absolute().parent, f"--out {out}")
    ac = Aircraft.load(args.dataset)
    cl = closed_loop(ac)
    training = load_training_set(args.training,
                                 stall_speed=lambda h, m: float(cl.envelope.stall_speed(h, m)))
    try:
        same = training.path is not None and resolved(out) == resolved(training.path)
    except OutputError as err:  # a loop of links
        raise UsageError(f"--out {out}: {err}") from None
    if same:
        raise UsageError(f"--out {out}: is the training set itself; name another file")
    if args.max_iter != 0:
        _check_replaceable(out)
    problem = TuningProblem(ac, training, names, controller=cl.controller_defaults(
        args.controller))
    check = gradient_check(problem, problem.theta0, args.gradient) \
        if args.check_gradient else None
    if args.max_iter == 0:
        return _start_report(evaluate_start(problem, args.gradient), check, training, args)
    res = tune(problem, max_iter=args.max_iter, gradient=args.gradient)
    with staged_file(out) as tmp:  # whole or not at all; nothing after an interrupt
        res.write(tmp)
    s = res.summary()
    s["file"] = str(out)
    if check is not None:
        s["gradient_check"] = check
    if args.json:
        return s
    lines = [f"hera-sym tune: training set '{training.name}' ({len(training.scenarios)} scenarios, "
             f"{sum(sc.duration_s for sc in training.scenarios):.0f} s simulated per cost)",
             f"  {res.status.lower()}: {res.iterations} iterations, {res.evaluations} cost and "
             f"{res.gradient_mode} gradient evaluations, {res.wall_time_s:.1f} s",
             f"  cost {res.before.total:.5g} -> {res.after.total:.5g}",
             "  parameter            initial       tuned      bounds"]
    for p in s["parameters"]:
        lines.append(f"  {p['name']:<18} {p['initial']:9.4g}   {p['tuned']:9.4g}   "
                     f"[{p['lower']:g}, {p['upper']:g}] {p['unit']}")
    if s["at_bounds"]:
        lines.append(f"  at a bound: {', '.join(s['at_bounds'])}")
    lines.append("  scenario                      cost before   cost after   smooth min V/V_S")
    for sc in s["scenarios"]:
        lines.append(f"  {sc['name']:<28} {sc['cost_before']:11.4g}  {sc['cost_after']:11.4g}"
                     f"   {sc['speed_ratio_smooth_min_before']:.3f} -> "
                     f"{sc['speed_ratio_smooth_min_after']:.3f}")
    if check is not None:
        lines.append("  gradient check (central differences): " + ", ".join(
            f"{c['name']} {c['relative_error']:.1e}" for c in check))
    lines.append(f"  wrote {out} (hera-sym sim/mc/fmu --controller {out})")
    return "\n".join(lines)


def _check_out(given, out):
    """Refuse an ``--out`` that is not a controller file name: a folder (also one named with
    a trailing slash, which wrote a file of that name) or a name not ending in ``.toml``."""
    if out.is_dir() or (given is not None and given.endswith(("/", os.sep))):
        raise UsageError(f"--out {given or out}: is a folder, expected a controller file name "
                         "ending in .toml")
    if out.suffix.lower() != ".toml":
        raise UsageError(f"--out {out}: expected a controller file name ending in .toml")


def _check_replaceable(out):
    """Refuse an existing ``--out`` that is not a controller file (a user's notes, another
    training set: it was overwritten); an existing controller file is replaced, as asked."""
    if out.exists():
        try:
            ours = bool(read_controller_file(out))  # an empty file holds no controller
        except (DataError, OSError):
            ours = False
        if not ours:
            raise UsageError(f"--out {out}: exists and is not a controller file; name a new "
                             "file (or a controller file to replace)") from None


def _start_report(ev, check, training, args):
    """The report of ``--max-iter 0``: the cost and its gradient at the start."""
    if check is not None:
        ev["gradient_check"] = check
    if args.json:
        return ev
    lines = [f"hera-sym tune: training set '{training.name}', the start evaluated (no tuning, "
             "no file written)",
             f"  cost {ev['cost']:.6g} ({ev['gradient_mode']} gradient, "
             f"{ev['wall_time_s']:.1f} s)",
             "  parameter            value       dJ/dparameter   bounds"]
    for p in ev["parameters"]:
        lines.append(f"  {p['name']:<18} {p['value']:9.4g}   {p['gradient']:13.5g}   "
                     f"[{p['lower']:g}, {p['upper']:g}] {p['unit']}")
    lines.append("  scenario                      cost         smooth min V/V_S")
    for sc in ev["scenarios"]:
        lines.append(f"  {sc['name']:<28} {sc['cost']:11.4g}   "
                     f"{sc['speed_ratio_smooth_min']:.3f}")
    if check is not None:
        lines.append("  gradient check (central differences): " + ", ".join(
            f"{c['name']} {c['relative_error']:.1e}" for c in check))
    return "\n".join(lines)


COMMAND = (HELP, tune_args, tune_run)
