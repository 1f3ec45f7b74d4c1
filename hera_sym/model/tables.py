"""B-spline interpolants built once from the dataset tables.

Out-of-range queries: a CasADi B-spline returns 0 outside its knots, which would silently
poison a simulation. Each query is therefore smoothly clipped into the table's range with
:func:`hera_sym.core.smooth.smooth_clip` (a softplus clip of width w = 0.2 % of the axis range):
exact to rounding more than about 37 w (7 % of the range) inside an edge, w exp(-d/w) at a
distance d from it, w ln 2 inside at the edge itself, and flat at the edge value beyond it.
The table data extend well beyond the flyable envelope, so the clip only acts for states the
aircraft cannot hold (sea level, idle, full throttle and a motor at zero power are all more
than 30 w inside, so they are read exactly); the raw queries are exposed (``queries``) so that
trim and simulation can report when they leave the data.
"""

from __future__ import annotations

import hashlib

import casadi as ca
import numpy as np

from hera_sym.core.cbuild import cache_dir
from hera_sym.core.outputs import write_text_whole
from hera_sym.core.smooth import smooth_clip

CLIP_FRACTION = 0.002  # clip width as a fraction of each axis range


def bspline_interpolant(name, axes, values):
    """``casadi.interpolant(name, 'bspline', ...)`` with its fit cached on disk.

    Fitting a 3-D B-spline takes seconds; the fitted function is serialized under
    :func:`cache_dir`, keyed by a hash of the data and the CasADi version, and reloaded in
    milliseconds the next time the same table is used.
    """
    axes = [np.ascontiguousarray(a, float) for a in axes]
    flat = np.ascontiguousarray(np.asarray(values, float).ravel(order="F"))
    h = hashlib.sha256(ca.__version__.encode() + name.encode())
    for a in axes:
        h.update(a.tobytes())
    h.update(flat.tobytes())
    path = cache_dir() / f"{name}-{h.hexdigest()[:20]}.casadi"
    if path.is_file():
        try:
            return ca.Function.deserialize(path.read_text())
        except RuntimeError:
            pass  # stale or corrupt cache entry: refit below
    fun = ca.interpolant(name, "bspline", axes, flat)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_whole(path, fun.serialize())  # whole or absent, also when killed
    except OSError:
        pass  # a read-only home only costs the refit next time
    return fun


class TableSet:
    """Interpolants for every table of a dataset, with smooth range handling.

    Calling ``tables("CL", alpha_deg, de_deg)`` returns the interpolated expression and
    records the raw query so ``queries()`` can list them.
    """

    def __init__(self, dataset):
        # a Dataset, or a plain {name: Table} dict (envelope and gain tables)
        self.dataset = dataset
        self._tables = dataset if isinstance(dataset, dict) else dataset.tables
        self.interpolants = {}
        for name, tab in self._tables.items():
            self.interpolants[name] = bspline_interpolant(name, tab.axes, tab.values)
        self._queries = []

    def __call__(self, name, *args):
        tab = self._tables[name]
        if len(args) != len(tab.axes):
            raise ValueError(f"table {name} takes {len(tab.axes)} arguments")
        clipped = []
        for k, (arg, (lo, hi)) in enumerate(zip(args, tab.ranges, strict=True)):
            self._queries.append((f"{name}.{tab.axis_names[k]} [{tab.axis_units[k]}]", arg,
                                  lo, hi))
            clipped.append(smooth_clip(arg, lo, hi, CLIP_FRACTION * (hi - lo)))
        return self.interpolants[name](ca.vertcat(*clipped))

    def queries(self):
        """List of (label, raw expression, lo, hi) recorded since construction."""
        return list(self._queries)

    def reset_queries(self):
        """Forget the recorded queries (call before building a new expression graph)."""
        self._queries = []


def out_of_range(labels, values, lows, highs):
    """Human-readable list of the queries outside their table range."""
    msgs = []
    for lab, v, lo, hi in zip(labels, values, lows, highs, strict=True):
        if v < lo or v > hi:
            msgs.append(f"{lab} = {v:.4g} outside [{lo:g}, {hi:g}]")
    return msgs
