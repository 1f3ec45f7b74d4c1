"""What the subcommands share: the flag converters, the usage error, the writability probe
and the flags every subcommand takes."""

from __future__ import annotations

import argparse
import math
import os
import select
import sys
import tempfile
from pathlib import Path

from hera_sym.core.errors import DataError, HeraError
from hera_sym.core.outputs import OutputError, nearest_folder
from hera_sym.core.toml_files import check_file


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


def positive_flag(name):
    """argparse type: a positive number (see :func:`number_flag`)."""
    return number_flag(name, positive=True)


def finite_flag(name):
    """argparse type: a finite number (see :func:`number_flag`)."""
    return number_flag(name)


def add_common_flags(sp):
    """``--dataset``, ``--json`` and ``--debug``, taken by every subcommand."""
    sp.add_argument("--dataset", default=None,
                    help="dataset folder (default: the bundled UERA dataset)")
    sp.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    sp.add_argument("--debug", action="store_true", help="show tracebacks")


def check_file_flag(flag, path, kind):
    """``path``, the value of ``flag`` (None: not given), refused unless it is a file:
    ``--controller adir: is a folder, expected a controller file (a .toml file)``, or
    ``... controller file not found`` (:func:`hera_sym.core.toml_files.check_file`; ``kind``
    names the file). Raises :class:`UsageError` naming the flag."""
    if path is None:
        return None
    try:
        return check_file(path, kind)
    except DataError as err:
        raise UsageError(f"{flag} {err}") from None


def check_writable(folder, flag):
    """Check, before any work is done, that ``folder`` can be written or made.

    Nothing is created: the nearest existing folder at or above ``folder``
    (:func:`hera_sym.core.outputs.nearest_folder`) must be a folder a file can be made in;
    the writers make the missing folders when they write the output, so a command that fails
    leaves none. The probe file has a unique name (:func:`tempfile.mkstemp`), so concurrent
    runs writing to the same folder do not remove each other's probe. Raises
    :class:`UsageError` naming ``flag``.
    """
    folder = Path(folder)
    try:
        there = nearest_folder(folder)
    except OutputError as err:  # a loop of links
        raise UsageError(f"{flag}: {err}") from None
    if not there.is_dir():
        raise UsageError(f"{flag}: {there} is not a folder")
    try:
        with tempfile.NamedTemporaryFile(dir=there, prefix=".hera-write-test-"):
            pass
    except OSError as err:
        raise UsageError(f"{flag}: cannot write to {folder} ({err.strerror or err})") from None


def reader_gone():
    """The reader of stdout left (``| head``): nothing more goes there (the interpreter's
    last flush included); returns 141, the exit status the shell tools give then."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 141


def stdout_broken():
    """True when stdout is a pipe whose reader has left (its write end reports an error)."""
    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in poller.poll(0))
    except (OSError, ValueError, AttributeError):  # no real descriptor (a test's capture)
        return False


# local worker processes a command starts at most (each holds a compiled closed loop; more
# are a cluster's work: --scheduler)
MAX_LOCAL_WORKERS = 64


def count_flag(name, lo, hi=None):
    """argparse type: an integer in [lo, hi] (hi None: no upper bound) for the flag ``name``."""
    def conv(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} expects an integer, got '{text}'") from None
        if v < lo or (hi is not None and v > hi):
            rng = f">= {lo}" if hi is None else f"from {lo} to {hi}"
            raise argparse.ArgumentTypeError(f"{name} expects an integer {rng}, got '{text}'")
        return v
    return conv



def add_executor_flags(sp, shared):
    """``--workers N`` or ``--scheduler tcp://HOST:PORT`` (one of them) of a command that runs
    its tasks on :mod:`hera_sym.campaigns.execution`; ``shared`` says what the Dask workers
    need at the same path as this process."""
    ex = sp.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=count_flag("--workers", 1, MAX_LOCAL_WORKERS),
                    default=None, metavar="N",
                    help="local worker processes (default: one per core; 1 runs in this "
                         f"process; at most {MAX_LOCAL_WORKERS})")
    ex.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                    help="run on a Dask distributed cluster (needs the extra hera-sym[mc]; the "
                         f"workers need hera and {shared} at the same path)")


def check_scheduler(address):
    """Refuse a ``--scheduler`` value that is not an address (one line naming the flag)."""
    if address is not None and "://" not in address:
        raise UsageError(f"--scheduler {address}: expected an address such as "
                         "tcp://HOST:PORT")
