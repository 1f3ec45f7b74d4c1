"""The ``hera-sym`` command line: parse, call the library, write. Errors are one line on stderr.

Each subcommand is a module of this package holding ``COMMAND = (help, add_arguments, run)``;
:data:`COMMANDS` lists them. Other packages add theirs through the entry-point group
``hera_sym.commands`` (``hera-sym gains`` of :mod:`hera_gains`), found without this package
importing them (:func:`registered_commands`). ``python -m hera_sym`` runs :func:`main` too.

Exit status: 0 on success, 2 for a usage, data or solver error (one line on stderr), 130
when interrupted (Ctrl-C, SIGINT), 143 when terminated (SIGTERM).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import signal
import sys
import threading

from hera_sym.cli import envelope, fmu, mc, sim, trim, tune
from hera_sym.cli.common import add_common_flags
from hera_sym.core.errors import HeraError
from hera_sym.core.interrupts import (
    Terminated,
    casadi_interrupt_lines_dropped,
    guard,
    raise_terminated,
)
from hera_sym.model.data import json_safe

COMMANDS = {"trim": trim.COMMAND, "envelope": envelope.COMMAND, "sim": sim.COMMAND,
            "fmu": fmu.COMMAND, "mc": mc.COMMAND, "tune": tune.COMMAND}
ENTRY_POINTS = "hera_sym.commands"  # the group other packages register subcommands in


def registered_commands():
    """:data:`COMMANDS` plus the subcommands registered by installed packages in the
    entry-point group :data:`ENTRY_POINTS` (name -> (help, add_arguments, run))."""
    found = dict(COMMANDS)
    for ep in sorted(importlib.metadata.entry_points(group=ENTRY_POINTS), key=lambda e: e.name):
        found.setdefault(ep.name, ep.load())
    return found


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``hera-sym trim: argument --speed: ... (hera-sym trim
    --help)``."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def build_parser(commands=None):
    """The ``hera-sym`` argument parser with the subcommands of ``commands`` (default
    :data:`COMMANDS`): ``{name: (help, add_arguments(subparser), run(args))}``."""
    commands = registered_commands() if commands is None else commands
    ap = _Parser(prog="hera-sym", description="Hybrid-electric regional aircraft toolchain: "
                 + ", ".join(commands) + ".")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND",
                            parser_class=_Parser)
    for name, (help_text, add_args, _run) in commands.items():
        sp = sub.add_parser(name, help=help_text, description=help_text)
        add_common_flags(sp)
        add_args(sp)
    return ap


def main(argv=None, commands=None):
    """Run one ``hera-sym`` subcommand of ``commands`` (default: every registered one) with the
    arguments ``argv`` (default ``sys.argv[1:]``); returns the exit status (see the module
    docstring)."""
    commands = registered_commands() if commands is None else commands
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
        print(f"hera-sym {args.command}: terminated", file=sys.stderr)
        return 143
    except HeraError as err:
        if args.debug:
            raise
        print(f"hera-sym {args.command}: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # unwritable output folder, missing file, full disk, ...
        if args.debug:
            raise
        where = f" {err.filename}" if getattr(err, "filename", None) else ""
        print(f"hera-sym {args.command}: cannot access{where}: {err.strerror or err}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hera-sym {args.command}: interrupted", file=sys.stderr)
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
