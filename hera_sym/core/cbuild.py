"""The C build: where compiled and fitted objects are cached, and which C compiler builds them.

One place answers both questions for every builder (the simulator's compiled closed loop,
the fitted B-spline tables, the FMU binaries): :func:`cache_dir` and :func:`find_compiler`.
"""

from __future__ import annotations

import os
import shlex
import shutil
from pathlib import Path

from hera_sym.core.errors import HeraError

COMPILERS = ("cc", "gcc", "clang")  # looked for on PATH, in this order, when $CC is not set


class CompilerNotFound(HeraError):
    """No C compiler: the message says where hera looked and how to name one."""


def cache_dir():
    """Folder of the on-disk caches (fitted B-splines, compiled closed loops):
    ``$HERA_CACHE`` (``~`` expanded) or, when it is unset or empty, ``~/.cache/hera`` (an
    empty ``HERA_CACHE=`` had put the caches into the current folder)."""
    value = os.environ.get("HERA_CACHE", "").strip()
    return Path(value).expanduser() if value else Path.home() / ".cache" / "hera"


def find_compiler(cc=None):
    """The C compiler command (a list: the executable's full path, then its arguments):
    ``cc`` if given (e.g. a ``--cc`` flag), else ``$CC``, else the first of :data:`COMPILERS`
    on ``PATH``. Raises :class:`CompilerNotFound` naming what was looked for."""
    text = cc if cc is not None else os.environ.get("CC", "").strip() or None
    if text is not None:
        cmd = shlex.split(text)
        exe = shutil.which(cmd[0]) if cmd else None
        if exe is None:
            origin = "--cc" if cc is not None else "$CC"
            raise CompilerNotFound(f"C compiler '{text}' ({origin}) not found: install a C "
                                   "compiler (e.g. apt-get install gcc) or name one with $CC")
        return [exe, *cmd[1:]]
    for name in COMPILERS:
        exe = shutil.which(name)
        if exe:
            return [exe]
    raise CompilerNotFound(f"no C compiler found (looked for $CC, {', '.join(COMPILERS)}): "
                           "install one (e.g. apt-get install gcc) or set CC")
