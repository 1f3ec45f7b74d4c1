"""Named vectors: the one way hera packs signals and parameters into flat vectors.

A :class:`NamedVector` is an ordered list of :class:`Signal` (name, unit, default,
description). It packs a mapping of values into a numpy array and unpacks numpy arrays,
CasADi ``SX``/``MX``/``DM`` column vectors and batches (one column per sample) back into
``{name: value}``. The plant's states, inputs and design parameters, the controller's
parameters, the closed-loop state and the FMU's variables are all declared with it, so no
module slices a vector by position::

    PARAMS = NamedVector("p", [Signal("zero_fuel_mass", "kg", 22000.0), ...])
    p = PARAMS.sym()                          # SX column with one entry per signal
    d = PARAMS.unpack(p)                      # {"zero_fuel_mass": SX, ...}
    vec = PARAMS.pack({"wing_area": 66.0})    # numpy array, defaults for the rest
    r = PARAMS.view(vec)                      # a Record: r.wing_area, r["wing_area"]
    r.zero_fuel_mass = 21500.0                # writes into vec (numpy views only)

Defaults may be given per instance (:meth:`NamedVector.with_defaults`), e.g. from a dataset.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Signal:
    """One named scalar.

    Attributes
    ----------
    name : str
        Identifier (a Python name; non-SI quantities carry a unit suffix, ``alpha_deg``).
    unit : str
        Unit of the value, e.g. ``"m/s"``, ``"rad"``, ``"-"``.
    default : float
        Default value in ``unit`` (NaN: no default, a value must be given).
    description : str
        One line for documentation and FMU model descriptions.
    lower, upper : float
        Admissible range (inclusive) used by :meth:`NamedVector.check`; +-inf for none.
    """

    name: str
    unit: str
    default: float = math.nan
    description: str = ""
    lower: float = -math.inf
    upper: float = math.inf


class NamedVector:
    """An ordered set of named scalars with units and defaults.

    Parameters
    ----------
    name : str
        Name of the vector (used for symbols and error messages).
    signals : sequence of Signal
    """

    def __init__(self, name, signals):
        signals = tuple(signals)
        names = [s.name for s in signals]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"{name}: repeated signal name(s) {', '.join(dup)}")
        self.name = name
        self.signals = signals
        self._index = {s.name: i for i, s in enumerate(signals)}
        # the signals are frozen: their names and defaults are made once
        self._names = tuple(names)
        self._defaults = np.array([s.default for s in signals], float)
        self._defaults.flags.writeable = False

    # -- description -----------------------------------------------------------------------
    @property
    def names(self):
        """Signal names, in order (tuple of str)."""
        return self._names

    @property
    def units(self):
        """Units, in order (tuple of str)."""
        return tuple(s.unit for s in self.signals)

    @property
    def defaults(self):
        """Default values as a float array (NaN where a signal has none; a new array)."""
        return self._defaults.copy()

    def signal(self, name):
        """The :class:`Signal` named ``name``."""
        return self.signals[self.index(name)]

    def unit(self, name):
        """Unit of the signal ``name``."""
        return self.signal(name).unit

    def index(self, name):
        """Position of ``name``; a KeyError names the vector and its signals."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"{self.name}: no signal '{name}' (has {', '.join(self.names)})") \
                from None

    def indices(self, names):
        """Positions of several names (list of int)."""
        return [self.index(n) for n in names]

    def __len__(self):
        return len(self.signals)

    def __iter__(self):
        return iter(self.signals)

    def __contains__(self, name):
        return name in self._index

    def __repr__(self):
        return f"NamedVector({self.name!r}, {', '.join(self.names)})"

    # -- derived vectors -------------------------------------------------------------------
    def with_defaults(self, values):
        """A copy whose defaults are replaced by ``values`` ({name: float})."""
        self._check_keys(values)
        return NamedVector(self.name, [replace(s, default=float(values[s.name]))
                                       if s.name in values else s for s in self.signals])

    def with_ranges(self, ranges):
        """A copy whose admissible ranges are replaced by ``ranges`` ({name: (lower,
        upper)})."""
        self._check_keys(ranges)
        return NamedVector(self.name, [replace(s, lower=float(ranges[s.name][0]),
                                               upper=float(ranges[s.name][1]))
                                       if s.name in ranges else s for s in self.signals])

    def subset(self, names, name=None):
        """The vector of the signals ``names``, in that order."""
        return NamedVector(name or self.name, [self.signals[self.index(n)] for n in names])

    def __add__(self, other):
        """Concatenation (names must stay unique)."""
        return NamedVector(f"{self.name}+{other.name}", self.signals + other.signals)

    # -- packing ---------------------------------------------------------------------------
    def _check_keys(self, values):
        unknown = [k for k in values if k not in self._index]
        if unknown:
            raise KeyError(f"{self.name}: unknown signal '{unknown[0]}' (expected one of "
                           f"{', '.join(self.names)})")

    def pack(self, values=None, base=None):
        """A float array from ``values`` ({name: float}); the others from ``base`` (an array
        in this vector's order) or the defaults. Unknown names or a missing value without a
        default raise a one-line error."""
        values = {} if values is None else values
        if not isinstance(values, Mapping):
            raise TypeError(f"{self.name}: pack expects a mapping of name -> value")
        self._check_keys(values)
        out = self.defaults if base is None else np.array(base, float).reshape(-1).copy()
        if out.shape != (len(self),):
            raise ValueError(f"{self.name}: base has {out.size} entries, expected {len(self)}")
        for k, v in values.items():
            out[self._index[k]] = float(v)
        if np.isnan(out).any():
            missing = [n for n, v in zip(self._names, out, strict=True) if math.isnan(v)]
            raise ValueError(f"{self.name}: no value for '{missing[0]}' (it has no default)")
        return out

    def unpack(self, vec):
        """``{name: entry}`` of a vector: numpy (1-D, or 2-D with one row per signal), or a
        CasADi SX/MX/DM column (or matrix, one row per signal). Entries keep their type."""
        if isinstance(vec, (ca.SX, ca.MX, ca.DM)):
            if vec.shape[0] != len(self):
                raise ValueError(f"{self.name}: got {vec.shape[0]} rows, expected {len(self)}")
            return {n: vec[i, :] for i, n in enumerate(self.names)}
        arr = np.asarray(vec, float)
        if arr.shape[0] != len(self):
            raise ValueError(f"{self.name}: got {arr.shape[0]} entries, expected {len(self)}")
        return dict(zip(self._names, arr, strict=True))

    def sym(self, kind=ca.SX, name=None):
        """A symbolic column (``casadi.SX`` by default, or ``casadi.MX``)."""
        return kind.sym(name or self.name, len(self))

    def vertcat(self, values):
        """A CasADi column from ``values`` ({name: scalar expression}), in order; every name
        must be present."""
        self._check_keys(values)
        missing = [n for n in self.names if n not in values]
        if missing:
            raise KeyError(f"{self.name}: missing signal '{missing[0]}'")
        return ca.vertcat(*[values[n] for n in self.names])

    def check(self, vec, where=None):
        """Raise ValueError naming the first entry of the numeric ``vec`` that is not finite
        or outside its [lower, upper] range; return ``vec`` as a float array."""
        arr = np.asarray(vec, float).reshape(-1)
        for s, v in zip(self.signals, arr, strict=True):
            if not math.isfinite(v) or v < s.lower or v > s.upper:
                rng = f"[{s.lower:g}, {s.upper:g}] {s.unit}"
                raise ValueError(f"{where or self.name}: {s.name} = {v:g} {s.unit} is outside "
                                 f"{rng}" if math.isfinite(v) else
                                 f"{where or self.name}: {s.name} is {v}, expected a finite "
                                 f"number in {rng}")
        return arr

    def view(self, vec):
        """A :class:`Record` of ``vec`` (numpy or CasADi, one row per signal): its entries by
        attribute or key, ``view(x).h`` for ``x[index("h")]``. A numpy view reads and writes
        ``vec`` itself."""
        return Record(self, vec)

    def labels(self):
        """``["name [unit]", ...]`` for tables and CSV headers."""
        return [f"{s.name} [{s.unit}]" for s in self.signals]


class Record:
    """The entries of one vector by name: ``r.name`` or ``r["name"]`` (see
    :meth:`NamedVector.view`).

    For a numpy float array the record is a view: reading gives the entry (a float of a 1-D
    array, a row of a 2-D one), assigning writes into the array. For a CasADi SX/MX/DM column
    (or matrix) reading gives the row expression; that record, and one of a list or an
    integer array, is read-only.
    """

    __slots__ = ("_vector", "_data", "_writable")

    def __init__(self, vector, data):
        casadi = isinstance(data, (ca.SX, ca.MX, ca.DM))
        writable = isinstance(data, np.ndarray) and data.dtype.kind == "f"
        if not casadi:
            data = np.asarray(data)
        rows = data.shape[0] if casadi or data.ndim else 0
        if rows != len(vector):
            raise ValueError(f"{vector.name}: got {rows} rows, expected {len(vector)}")
        object.__setattr__(self, "_vector", vector)
        object.__setattr__(self, "_data", data)
        object.__setattr__(self, "_writable", writable)

    @property
    def vector(self):
        """The :class:`NamedVector` of the record."""
        return self._vector

    @property
    def data(self):
        """The array or CasADi expression the record reads (and, numpy, writes)."""
        return self._data

    def __getitem__(self, name):
        i = self._vector.index(name)
        d = self._data
        if isinstance(d, (ca.SX, ca.MX, ca.DM)):
            return d[i, :]
        return float(d[i]) if d.ndim == 1 else d[i]

    def __setitem__(self, name, value):
        if not self._writable:
            raise TypeError(f"{self._vector.name}: a record of a CasADi expression or of a "
                            "list is read-only (view a numpy float array to write)")
        self._data[self._vector.index(name)] = value

    def __getattr__(self, name):
        if name.startswith("_"):  # the slots themselves (empty during copy and unpickling)
            raise AttributeError(name)
        try:
            return self[name]
        except KeyError as err:
            raise AttributeError(str(err)) from None

    def __setattr__(self, name, value):
        if name in Record.__slots__:  # copy and unpickling restore the slots this way
            object.__setattr__(self, name, value)
            return
        try:
            self[name] = value
        except KeyError as err:
            raise AttributeError(str(err)) from None

    def __iter__(self):
        return iter(self._vector.names)

    def keys(self):
        """The signal names, in order."""
        return self._vector.names

    def items(self):
        """``(name, entry)`` pairs, in order."""
        return [(n, self[n]) for n in self._vector.names]

    def __repr__(self):
        return f"Record({self._vector.name}: {', '.join(self._vector.names)})"
