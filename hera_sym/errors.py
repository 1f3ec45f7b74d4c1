"""Exceptions raised by hera: each carries a one-line message meant for the user."""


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
