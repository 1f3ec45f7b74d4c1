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

Tables on the same breakpoints (the aerodynamic coefficients, the two power ratings, the
envelope speeds, the gains) share one multi-output B-spline: a query of one of them is an
element of the group's call, and the calls of a group at the same point merge into one
(``casadi.cse``), which locates the point among the knots once for the whole group. The fit
is column by column, so every table's values are those of its own B-spline to the last bit.
"""

from __future__ import annotations

import hashlib

import casadi as ca
import numpy as np

from hera_sym.core import bspline_kernels
from hera_sym.core.cbuild import cache_dir
from hera_sym.core.outputs import write_text_whole
from hera_sym.core.smooth import smooth_clip

CLIP_FRACTION = 0.002  # clip width as a fraction of each axis range


# how a table's B-spline is fitted (keys the cache of fitted functions)
FIT = b"not-a-knot cubic, bspline_kernels.coefficients, never-inline MX"


def bspline_interpolant(name, axes, values, outputs=1):
    """The cubic not-a-knot B-spline of a table (CasADi's ``bspline`` interpolant's), fitted
    once and cached on disk.

    The coefficients solve the interpolation conditions axis by axis
    (:func:`hera_sym.core.bspline_kernels.coefficients`, scipy's ``make_interp_spline``: the
    data to rounding, within 1e-15 of each shipped table's largest value, tested), the same
    coefficients the compiled code's C kernels read; CasADi's own fit, one solve over the
    whole grid, was slower on the 3-D tables and further from the data (docs/benchmarks.md,
    item 16). The function, ``f = name(x)``, is an MX function of one ``casadi.bspline``
    that an SX graph calls (never inlined), as it called CasADi's interpolant; it is
    serialized under :func:`cache_dir`, keyed by a hash of the data, the fit and the CasADi
    version, and reloaded in milliseconds the next time the same table is used. ``values``:
    one array over the grid (``outputs`` = 1), or, for a multi-output B-spline, an array
    with the grid's shape and a last axis of ``outputs`` values per point.
    """
    axes = [np.ascontiguousarray(a, float) for a in axes]
    vals = np.asarray(values, float)
    if outputs == 1:
        vals = vals[..., None]
    h = hashlib.sha256(ca.__version__.encode() + FIT + name.encode())
    for a in axes:
        h.update(a.tobytes())
    h.update(np.ascontiguousarray(vals).tobytes() + repr(vals.shape).encode())
    path = cache_dir() / f"{name}-{h.hexdigest()[:20]}.casadi"
    if path.is_file():
        try:
            return ca.Function.deserialize(path.read_text())
        except RuntimeError:
            pass  # stale or corrupt cache entry: refit below
    flat = bspline_kernels.flat_coefficients(bspline_kernels.coefficients(axes, vals))
    knots = [list(bspline_kernels.not_a_knot(a)) for a in axes]
    x = ca.MX.sym("x", len(axes))
    spline = ca.bspline(x, ca.DM(flat), knots, [bspline_kernels.DEGREE] * len(axes), outputs,
                        {})
    fun = ca.Function(name, [x], [spline], ["x"], ["f"], {"never_inline": True})
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_whole(path, fun.serialize())  # whole or absent, also when killed
    except OSError:
        pass  # a read-only home only costs the refit next time
    return fun


class TableSet:
    """Interpolants for every table of a dataset, with smooth range handling.

    Calling ``tables("CL", alpha_deg, de_deg)`` returns the interpolated expression and
    records the raw query so ``queries()`` can list them. ``grouped=False``: one B-spline a
    table (the same values to the last bit), for a graph that is differentiated twice (the
    mission NLP's Hessian merges the group's second derivatives more slowly than it
    differentiates single tables).
    """

    def __init__(self, dataset, grouped=True):
        # a Dataset, or a plain {name: Table} dict (envelope and gain tables)
        self.dataset = dataset
        self._tables = dataset if isinstance(dataset, dict) else dataset.tables
        self.interpolants = {}  # table name -> (interpolant, index of its output)
        groups = _same_breakpoints(self._tables).values() if grouped else \
            [[name] for name in self._tables]
        for members in groups:
            first = self._tables[members[0]]
            values = np.stack([np.asarray(self._tables[n].values, float) for n in members],
                              axis=-1)  # [grid..., outputs]
            if len(members) == 1:
                fun = bspline_interpolant(members[0], first.axes, first.values)
            else:
                fun = bspline_interpolant("_".join(members), first.axes, values,
                                          outputs=len(members))
            bspline_kernels.register(fun, first.axes, values)  # its C kernel's data
            for k, name in enumerate(members):
                self.interpolants[name] = (fun, k)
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
        return self.raw(name, ca.vertcat(*clipped))

    def raw(self, name, point):
        """The B-spline of table ``name`` at ``point`` (its axes' values, unclipped: CasADi's
        interpolant reads 0 outside the knots)."""
        fun, k = self.interpolants[name]
        out = fun(point)
        return out if fun.nnz_out(0) == 1 else out[k]

    def queries(self):
        """List of (label, raw expression, lo, hi) recorded since construction."""
        return list(self._queries)

    def distinct_queries(self):
        """``(labels, raw expressions, lows, highs)`` of the queries recorded since the last
        reset, each table axis queried with the same expression once (the range check of a
        graph built on these tables)."""
        seen, labels, exprs, lows, highs = set(), [], [], [], []
        for lab, e, lo, hi in self._queries:
            key = (lab, str(e))
            if key in seen:
                continue
            seen.add(key)
            labels.append(lab)
            exprs.append(e)
            lows.append(lo)
            highs.append(hi)
        return labels, exprs, lows, highs

    def reset_queries(self):
        """Forget the recorded queries (call before building a new expression graph)."""
        self._queries = []


def _same_breakpoints(tables):
    """``{breakpoints: [table names]}``: the tables grouped by their axes' values, in order."""
    groups = {}
    for name, tab in tables.items():
        key = tuple(np.asarray(a, float).tobytes() for a in tab.axes)
        groups.setdefault(key, []).append(name)
    return groups


def out_of_range(labels, values, lows, highs):
    """Human-readable list of the queries outside their table range."""
    msgs = []
    for lab, v, lo, hi in zip(labels, values, lows, highs, strict=True):
        if v < lo or v > hi:
            msgs.append(f"{lab} = {v:.6g} outside [{lo:g}, {hi:g}]")
    return msgs
