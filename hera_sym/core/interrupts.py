"""Interrupts that survive CasADi: Ctrl-C (SIGINT) and SIGTERM stay interrupts wherever they
land.

CasADi checks for signals while CVODES, IPOPT or a rootfinder runs; when one arrives it runs
the Python handler, drops the exception the handler raised and reports a failure of the
right-hand side instead (``CV_RHSFUNC_FAIL``, a ``RuntimeError``). Code that treats such a
failure as an ordinary one (a failed run, a rejected trial point) would swallow the user's
interrupt. So the handlers installed by :func:`guard` record the signal before they raise, and
every place that turns a CasADi failure into a result calls :func:`raise_pending` first: an
interrupt that CasADi swallowed is raised again as :class:`KeyboardInterrupt` (SIGINT) or
:class:`Terminated` (SIGTERM), and nothing records the interrupted work as a result.
"""

from __future__ import annotations

import re
import signal
import sys
import threading
from contextlib import contextmanager

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_state = {"pending": None, "depth": 0}


class Terminated(BaseException):
    """SIGTERM raised as an exception, so that work stops as on Ctrl-C (exit status 143)."""


def exception_for(signum):
    """The exception that stands for the signal ``signum``."""
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def raise_terminated(signum, frame):
    """A SIGTERM handler that raises :class:`Terminated` (the command line installs it)."""
    raise Terminated()


def pending():
    """The signal number received inside the outermost :func:`guard` (None: none)."""
    return _state["pending"]


def raise_pending():
    """Raise the interrupt received inside the open :func:`guard`, if any (call it wherever a
    CasADi failure is about to become a result); outside a guard, and outside the main thread
    (signals are handled there), it does nothing."""
    if _state["depth"] and _state["pending"] is not None and \
            threading.current_thread() is threading.main_thread():
        raise exception_for(_state["pending"])


def _recording(handler):
    def record(signum, frame):
        _state["pending"] = signum
        handler(signum, frame)
    record.hera_records = True
    return record


@contextmanager
def guard():
    """Context manager: while it is open, SIGINT and SIGTERM handlers that are Python
    functions also record the signal (see the module docstring); on exit the handlers are
    restored, and an interrupt recorded but not raised (swallowed on the way, or turned into
    an error) is raised in its place.

    Nested guards share the outermost one's record. Outside the main thread, or where a
    signal is ignored or left to its default action, nothing is installed (the process
    ignores the signal or dies of it: nothing is swallowed).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _state["depth"] == 0:
        _state["pending"] = None
    _state["depth"] += 1
    old = {}
    try:
        for s in _SIGNALS:
            h = signal.getsignal(s)
            if callable(h) and not getattr(h, "hera_records", False):
                old[s] = h
                signal.signal(s, _recording(h))
        try:
            yield
        except Exception:
            raise_pending()  # the failure was an interrupt on its way out
            raise
        raise_pending()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _state["depth"] -= 1


@contextmanager
def deferred():
    """Context manager: Ctrl-C and SIGTERM that arrive while the block runs wait until it
    has ended, then take their usual course (a step that must not be cut in two, e.g. the
    two renames that publish an output folder where the system cannot swap folders).
    Outside the main thread, or where a signal is ignored or left to its default action,
    nothing is changed."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    arrived, old = [], {}
    for s in _SIGNALS:
        h = signal.getsignal(s)
        if callable(h):
            old[s] = h
            signal.signal(s, lambda signum, frame: arrived.append((signum, frame)))
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        for signum, frame in arrived[:1]:  # the first one, as if it had come now
            old[signum](signum, frame)


class _WithoutCasadiInterruptLines:
    """A text stream that forwards everything but the lines CasADi prints when an interrupt
    stops one of CVODES' callbacks (``rhs failed: KeyboardInterrupt``, ``psetup failed:
    KeyboardInterrupt`` for the Jacobian set-up, ...): the command reports the interrupt in
    its own one line."""

    DROP = re.compile(r"\w+ failed: KeyboardInterrupt")

    def __init__(self, stream):
        self._stream, self._line = stream, ""

    def write(self, text):
        self._line += text
        while "\n" in self._line:
            line, self._line = self._line.split("\n", 1)
            if not self.DROP.fullmatch(line.strip()):
                self._stream.write(line + "\n")
        return len(text)

    def flush(self):
        if self._line and not self._may_be_dropped(self._line):  # a piece of one waits
            self._stream.write(self._line)
            self._line = ""
        self._stream.flush()

    @staticmethod
    def _may_be_dropped(piece):
        """True when the unfinished line ``piece`` could still become a line to drop."""
        m = re.fullmatch(r"(\w+)(.*)", piece.strip(), flags=re.S)
        return bool(m) and " failed: KeyboardInterrupt".startswith(m.group(2))

    def drain(self):
        """Forward what is left of an unfinished line (unless it is one to drop)."""
        if self._line and not self.DROP.fullmatch(self._line.strip()):
            self._stream.write(self._line)
        self._line = ""
        self._stream.flush()

    def __getattr__(self, name):  # isatty, fileno, encoding, ...
        return getattr(self._stream, name)


@contextmanager
def casadi_interrupt_lines_dropped():
    """Context manager: ``sys.stderr`` without CasADi's own line about an interrupt (the
    command line uses it; see :class:`_WithoutCasadiInterruptLines`)."""
    old = sys.stderr
    sys.stderr = filtered = _WithoutCasadiInterruptLines(old)
    try:
        yield
    finally:
        filtered.drain()
        sys.stderr = old
