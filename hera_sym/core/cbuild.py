"""The C build: where compiled and fitted objects are cached, and which C compiler builds them.

One place answers both questions for every builder (the simulator's compiled closed loop,
the fitted B-spline tables, the FMU binaries): :func:`cache_dir` and :func:`find_compiler`;
and every compiler runs in a :class:`CompilerGroup`, which ends with the process that
started it, however that process ends.
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import subprocess
import weakref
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


class CompilerGroup:
    """A process group for compilers that ends with this process, also when it is killed
    (SIGKILL leaves no handler to stop them: a compile ran on for its second or two, orphaned).

    Its leader is a watchdog, ``sh`` waiting for the end of a pipe whose only writer is this
    process: when the pipe closes (:meth:`close`, or the kernel closing it as this process
    dies) the watchdog kills its whole group, every compiler driver started with
    :meth:`popen` and the driver's children (gcc's ``cc1``, ``as``, ``ld``), which inherit
    the group. A child forked from this process (not exec'd) closes its copy of the pipe at
    once, so that it never keeps the group alive. A context manager: :meth:`close` on exit.
    The group is a process group of its own, not the terminal's foreground one, so a
    terminal's Ctrl-C does not reach it (this process stops it: :meth:`kill`); its compilers
    read no input."""

    WATCHDOG = ("/bin/sh", "-c", "read _; kill -KILL 0")

    def __init__(self):
        read, self._write = os.pipe()  # both ends close-on-exec: no compiler holds them
        try:
            self._leader = subprocess.Popen(self.WATCHDOG, stdin=read,
                                            stdout=subprocess.DEVNULL,
                                            stderr=subprocess.DEVNULL, process_group=0)
        except BaseException:
            os.close(self._write)
            raise
        finally:
            os.close(read)
        self.pgid = self._leader.pid
        self._killed = False
        _OPEN.add(self)

    def popen(self, cmd, **kwargs):
        """``subprocess.Popen(cmd, **kwargs)`` in the group, its input empty."""
        if self._killed or self._write is None:
            raise OSError(f"the compilers' process group {self.pgid} has been stopped")
        return subprocess.Popen(cmd, process_group=self.pgid, stdin=subprocess.DEVNULL,
                                **kwargs)

    def kill(self):
        """Kill every process of the group now (its watchdog too)."""
        self._killed = True
        try:
            os.killpg(self.pgid, signal.SIGKILL)
        except ProcessLookupError:  # the group has ended
            pass

    def close(self):
        """End the group: its watchdog kills what is left of it, and is reaped."""
        if self._write is not None:
            os.close(self._write)
            self._write = None
            _OPEN.discard(self)
            self._leader.wait()

    def _forked(self):
        """In a forked child: drop the pipe (the parent's group is the parent's)."""
        if self._write is not None:
            try:
                os.close(self._write)
            except OSError:
                pass
            self._write = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


_OPEN = weakref.WeakSet()  # the open groups of this process, for a forked child to drop


def _drop_groups_in_child():
    for group in list(_OPEN):
        group._forked()
    _OPEN.clear()


os.register_at_fork(after_in_child=_drop_groups_in_child)
