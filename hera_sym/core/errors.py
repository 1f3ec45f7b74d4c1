"""Exceptions raised by hera: each carries a one-line message meant for the user."""

import copy


class HeraError(Exception):
    """Base class; the CLI prints ``str(err)`` on one line and exits non-zero."""


class DataError(HeraError):
    """A data file is malformed: the message names the file, the line or key, and what was
    expected."""


class TrimError(HeraError):
    """An operating point cannot be trimmed: the message names the violated limit (``stall``,
    ``thrust``, ``idle``, ``elevator``, ``throttle``, ``mass``, ``speed``, ``data range``,
    ``request``, ``solver``) and by how much; a level trim above the absolute ceiling is a
    ``thrust`` limit whose message says so.

    Attributes
    ----------
    limit : str
        Short name of the violated limit.
    excess : float
        How far the request is beyond the limit, in the unit named in the message.
    """

    def __init__(self, message, limit="solver", excess=float("nan")):
        super().__init__(message)
        self.limit = limit
        self.excess = excess


def in_context(err, where):
    """``err`` (a :class:`HeraError`) with ``where`` (the file and key the refused value came
    from) before its message; same class and attributes."""
    out = copy.copy(err)
    out.args = (f"{where}: {err}",)
    return out


def casadi_reason(err, n=160):
    """The informative line of a CasADi error (e.g. ``CVode returned "CV_TOO_MUCH_WORK"``):
    its last non-empty line without the source-file prefix, at most ``n`` characters."""
    lines = [ln.strip() for ln in str(err).splitlines() if ln.strip()]
    if not lines:
        return type(err).__name__
    line = lines[-1]
    if line.startswith(".../") and ": " in line:  # ".../cvodes_interface.cpp:403: CVode ..."
        line = line.split(": ", 1)[1]
    return line[:n]
