"""The ``hera-sym`` command line: parse, call the library, write. Errors are one line on stderr.

Each subcommand is a module of this package holding ``COMMAND = (help, add_arguments, run)``;
:data:`COMMANDS` lists them. Other packages add theirs through the entry-point group
``hera_sym.commands`` (``hera-sym gains`` of :mod:`hera_gains`), found without this package
importing them (:func:`registered_commands`). ``python -m hera_sym`` runs :func:`main` too;
``hera-sym --version`` prints the installed distribution's version.

Exit status: 0 on success, 2 for a usage, data or solver error (one line on stderr), 130
when interrupted (Ctrl-C, SIGINT), 143 when terminated (SIGTERM).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import json
import signal
import sys
import threading

from hera_sym.cli.common import add_common_flags, reader_gone, stdout_broken
from hera_sym.core.errors import HeraError
from hera_sym.core.interrupts import (
    Terminated,
    casadi_interrupt_lines_dropped,
    guard,
    raise_terminated,
)
from hera_sym.model.data import json_safe

# the subcommands: name -> module holding COMMAND = (help, add_arguments, run). A command
# line loads only the module of the subcommand it names (the others import the simulator,
# the Monte Carlo runner, the FMU builder, ...: startup time, not work).
COMMANDS = {"trim": "hera_sym.cli.trim", "envelope": "hera_sym.cli.envelope",
            "sim": "hera_sym.cli.sim", "fmu": "hera_sym.cli.fmu", "mc": "hera_sym.cli.mc",
            "tune": "hera_sym.cli.tune", "optimize": "hera_sym.cli.optimize"}
ENTRY_POINTS = "hera_sym.commands"  # the group other packages register subcommands in
DISTRIBUTION = "hera-sym"  # the installed distribution whose version --version prints


def registered_commands():
    """:data:`COMMANDS` plus the subcommands registered by installed packages in the
    entry-point group :data:`ENTRY_POINTS`: name -> a module path or an entry point, each
    loaded by :func:`load_command` only when needed."""
    found = dict(COMMANDS)
    for ep in sorted(importlib.metadata.entry_points(group=ENTRY_POINTS), key=lambda e: e.name):
        found.setdefault(ep.name, ep)
    return found


def load_command(spec):
    """``(help, add_arguments, run)`` of a registry entry: a module path (its ``COMMAND``), an
    entry point, or the tuple itself."""
    if isinstance(spec, str):
        return importlib.import_module(spec).COMMAND
    if callable(getattr(spec, "load", None)):  # an entry point (of whichever metadata module)
        return spec.load()
    return spec


def installed_version():
    """The version of the installed distribution :data:`DISTRIBUTION` (``"unknown"`` in a
    source tree that was never installed)."""
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``hera-sym trim: argument --speed: ... (hera-sym trim
    --help)``; an unrecognized argument is reported by the subcommand's parser (its ``prog``
    and ``--help``), found in :attr:`commands`."""

    commands = {}  # subcommand name -> its parser (set by build_parser on the top parser)

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")

    def parse_args(self, args=None, namespace=None):
        args, extras = self.parse_known_args(args, namespace)
        if extras:
            parser = self.commands.get(getattr(args, "command", None), self)
            parser.error(f"unrecognized arguments: {' '.join(extras)}")
        return args


def build_parser(commands=None, only=None):
    """The ``hera-sym`` argument parser with the subcommands of ``commands`` (default
    :func:`registered_commands`; values as :func:`load_command` takes them). With ``only``,
    only that subcommand is loaded and gets its flags (the others are named, not loaded)."""
    commands = registered_commands() if commands is None else commands
    ap = _Parser(prog="hera-sym", description="Hybrid-electric regional aircraft toolchain: "
                 + ", ".join(commands) + ".")
    ap.add_argument("--version", action="version", version=f"%(prog)s {installed_version()}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND",
                            parser_class=_Parser)
    for name, spec in commands.items():
        if only is not None and name != only:
            sub.add_parser(name)
            continue
        help_text, add_args, _run = load_command(spec)
        sp = sub.add_parser(name, help=help_text, description=help_text)
        add_common_flags(sp)
        add_args(sp)
    ap.commands = sub.choices
    return ap


def main(argv=None, commands=None):
    """Run one ``hera-sym`` subcommand of ``commands`` (default: every registered one) with the
    arguments ``argv`` (default ``sys.argv[1:]``); returns the exit status (see the module
    docstring)."""
    commands = registered_commands() if commands is None else commands
    argv = sys.argv[1:] if argv is None else list(argv)
    named = argv[0] if argv and argv[0] in commands else None  # load that subcommand only
    try:
        args = build_parser(commands, only=named).parse_args(argv)
        run = load_command(commands[args.command])[2]
    except KeyboardInterrupt:  # while the subcommand's modules load
        print(f"hera-sym{' ' + named if named else ''}: interrupted", file=sys.stderr)
        return 130
    in_main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, raise_terminated) if in_main else None
    try:
        # an interrupt that CasADi reported as a failure is still one, in one line
        with casadi_interrupt_lines_dropped(), guard():
            result = run(args)
    except Terminated as err:
        print(f"hera-sym {args.command}: terminated{_notes(err)}", file=sys.stderr)
        return 143
    except HeraError as err:
        if args.debug:
            raise
        print(f"hera-sym {args.command}: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # unwritable output folder, missing file, full disk, ...
        if isinstance(err, BrokenPipeError) and stdout_broken():
            return reader_gone()  # the reader left while the command printed
        if args.debug:
            raise
        where = f" {err.filename}" if getattr(err, "filename", None) else ""
        print(f"hera-sym {args.command}: cannot access{where}: {err.strerror or err}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        print(f"hera-sym {args.command}: interrupted{_notes(err)}", file=sys.stderr)
        return 130
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, old if old is not None else signal.SIG_DFL)
    try:
        if isinstance(result, dict):
            print(json.dumps(json_safe(result), indent=2, allow_nan=False, default=str))
        elif result:
            print(result)
        sys.stdout.flush()
    except BrokenPipeError:  # the reader left (``| head``): stop quietly, as the shell tools do
        return reader_gone()
    return 0



def _notes(err):
    """What a command added to an interrupt (``add_note``: e.g. where the finished work is),
    for the interrupt's one line."""
    return "".join(f"; {n}" for n in getattr(err, "__notes__", ()))


if __name__ == "__main__":
    raise SystemExit(main())
