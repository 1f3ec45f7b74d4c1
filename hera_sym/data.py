"""Load and validate an aircraft dataset folder (``aircraft.toml`` + table CSV files).

Every problem is reported as a :class:`~hera_sym.errors.DataError` whose one-line message
names the file, the line or key, and what was expected, so a bad file never turns into a NaN
later in a simulation.

Table format (see ``tables/README.md``): long CSV, one header line ``name [unit],...``, then
one row per grid point of a full tensor grid, the first axis varying slowest; the last column
is the tabulated value.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from hera_sym.errors import DataError

DEFAULT_DATASET = Path(__file__).resolve().parent.parent / "tables" / "uera"

# aircraft.toml schema: section -> key -> (unit, must be positive)
AIRCRAFT_SCHEMA = {
    "geometry": {
        "length": ("m", True),
        "wing_span": ("m", True),
        "wing_area": ("m^2", True),
        "mean_chord": ("m", True),
        "thrust_eccentricity": ("m", False),
        "thrust_inclination": ("deg", False),
    },
    "mass": {
        "mtom": ("kg", True),
        "zero_fuel_mass": ("kg", True),
        "kerosene_capacity": ("kg", True),
        "hydrogen_capacity": ("kg", True),
        "kerosene_default": ("kg", False),
        "hydrogen_default": ("kg", False),
        "pitch_inertia_mtom": ("kg*m^2", True),
    },
    "aero": {
        "CL_alphadot": ("1/rad", False),
        "CL_q": ("1/rad", False),
        "CM_alphadot": ("1/rad", False),
        "CM_q": ("1/rad", False),
    },
    "propulsion": {
        "units": ("-", True),
        "thermal_power_sl": ("W", True),
        "electric_power": ("W", True),
        "gearbox_efficiency": ("-", True),
        "thermal_idle_power": ("W", False),
        "propeller_diameter": ("m", True),
    },
    "limits": {
        "max_operating_cas": ("m/s", True),
        "max_operating_mach": ("-", True),
        "max_elevator": ("deg", False),
        "min_elevator": ("deg", False),
    },
    "actuators": {
        "elevator_time_constant": ("s", True),
        "power_time_constant": ("s", True),
    },
}

# plausible range of each table's values (a typo such as 1e300 is refused on load)
VALUE_RANGES = {
    "CL": (-5.0, 5.0), "CD": (0.0, 5.0), "CM": (-5.0, 5.0), "P_TE_max": (0.0, 1e9),
    "P_EM_max": (0.0, 1e9), "Phi": (-2.0, 2.0), "thrust": (-1e7, 1e7),
    "fuel_kerosene": (-10.0, 10.0), "fuel_hydrogen": (-10.0, 10.0),
}

# table name -> (file, [(axis column, unit)], (value column, unit))
TABLE_SCHEMA = {
    "CL": ("aero_lift.csv", [("alpha", "deg"), ("delta_e", "deg")], ("C_L", "-")),
    "CD": ("aero_drag.csv", [("alpha", "deg"), ("delta_e", "deg")], ("C_D", "-")),
    "CM": ("aero_moment.csv", [("alpha", "deg"), ("delta_e", "deg")], ("C_M", "-")),
    "P_TE_max": ("power_thermal_max.csv", [("altitude", "m"), ("mach", "-")], ("P_TE_max", "W")),
    "P_EM_max": ("power_electric_max.csv", [("altitude", "m"), ("mach", "-")],
                 ("P_EM_max", "W")),
    "Phi": ("hybridization.csv", [("throttle", "-"), ("altitude", "m"), ("mach", "-")],
            ("Phi", "-")),
    "thrust": ("thrust.csv", [("airspeed", "m/s"), ("shaft_power", "W"), ("altitude", "m")],
               ("thrust", "N")),
    "fuel_kerosene": ("fuel_kerosene.csv", [("thermal_power", "W"), ("altitude", "m")],
                      ("kerosene_flow", "kg/s")),
    "fuel_hydrogen": ("fuel_hydrogen.csv", [("electric_power", "W")], ("hydrogen_flow", "kg/s")),
}


@dataclass(frozen=True)
class Table:
    """One tabulated function on a full tensor grid.

    Attributes
    ----------
    name : str
    path : Path
    axes : list of 1-D arrays, strictly increasing breakpoints in the axis units
    axis_names, axis_units : lists of str
    values : ndarray of shape ``tuple(len(a) for a in axes)``, in ``value_unit``
    """

    name: str
    path: Path
    axes: list
    axis_names: list
    axis_units: list
    value_name: str
    value_unit: str
    values: np.ndarray

    @property
    def ranges(self):
        """List of (min, max) per axis."""
        return [(float(a[0]), float(a[-1])) for a in self.axes]


@dataclass(frozen=True)
class Dataset:
    """An aircraft: constants from ``aircraft.toml`` (``const[section][key]`` as float in the
    unit of the schema) and tables by name."""

    path: Path
    const: dict
    tables: dict = field(default_factory=dict)


def _read_text(path):
    try:
        return Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise DataError(f"{path}: not UTF-8 text (byte {err.start}), expected a text file") \
            from None
    except OSError as err:
        raise DataError(f"{path}: cannot read ({err.strerror})") from None


def _parse_header_cell(path, cell):
    cell = cell.strip()
    if "[" not in cell or not cell.endswith("]"):
        raise DataError(f"{path}: line 1: header '{cell}' must read 'name [unit]'")
    name, unit = cell[:-1].split("[", 1)
    return name.strip(), unit.strip()


def load_table(path, axes_spec, value_spec, name=None):
    """Read and validate one long-format CSV table; return a :class:`Table`."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: file not found (table '{name}')")
    lines = _read_text(path).splitlines()
    if not lines:
        raise DataError(f"{path}: empty file, expected a header line")
    header = [_parse_header_cell(path, c) for c in lines[0].split(",")]
    expected = list(axes_spec) + [value_spec]
    got_names = [h[0] for h in header]
    for col, unit in expected:
        if col not in got_names:
            raise DataError(f"{path}: line 1: missing column '{col} [{unit}]'")
    for (col, unit), (gcol, gunit) in zip(expected, header, strict=False):
        if col != gcol:
            raise DataError(f"{path}: line 1: column '{gcol}' where '{col}' was expected")
        if unit != gunit:
            raise DataError(f"{path}: line 1: column '{col}' has unit '{gunit}', expected "
                            f"'{unit}'")
    if len(header) != len(expected):
        raise DataError(f"{path}: line 1: {len(header)} columns, expected {len(expected)}")
    rows = []
    for i, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != len(expected):
            raise DataError(f"{path}: line {i}: {len(cells)} values, expected {len(expected)}")
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            raise DataError(f"{path}: line {i}: '{line}' is not a row of numbers") from None
        for (col, _), v in zip(expected, vals, strict=True):
            if not math.isfinite(v):
                raise DataError(f"{path}: line {i}: column '{col}' is {v}, expected a finite "
                                "number")
        rows.append((i, vals))
    if not rows:
        raise DataError(f"{path}: no data rows")
    data = np.array([r[1] for r in rows])
    naxes = len(axes_spec)
    names = [a[0] for a in axes_spec]
    # rows in grid order: between consecutive rows the slowest axis that changes must grow
    if data.shape[0] > 1:
        step = np.diff(data[:, :naxes], axis=0)
        changed = step != 0.0
        first = np.argmax(changed, axis=1)
        same = ~np.any(changed, axis=1)
        grow = step[np.arange(len(step)), first] > 0.0
        bad = np.nonzero(same | ~grow)[0]
        if bad.size:
            j = int(bad[0]) + 1
            line, prev = rows[j][0], rows[j - 1][0]
            if same[j - 1]:
                point = ", ".join(f"{c} = {v:g}" for c, v in zip(names, data[j, :naxes],
                                                                  strict=True))
                raise DataError(f"{path}: line {line}: repeated grid point ({point}), same as "
                                f"line {prev}")
            k = int(first[j - 1])
            raise DataError(f"{path}: line {line}: breakpoint {names[k]} = {data[j, k]:g} is not "
                            f"increasing (line {prev} has {data[j - 1, k]:g})")
    axes = [np.unique(data[:, k]) for k in range(naxes)]
    shape = tuple(len(a) for a in axes)
    grids = np.meshgrid(*axes, indexing="ij")
    expected = np.column_stack([g.ravel() for g in grids])
    n = min(len(expected), data.shape[0])
    bad = np.nonzero(np.any(data[:n, :naxes] != expected[:n], axis=1))[0]
    if bad.size:
        # (consecutive repeats were refused above: this is a gap in the grid)
        j = int(bad[0])
        line = rows[j][0]
        k = int(np.nonzero(data[j, :naxes] != expected[j])[0][0])
        raise DataError(f"{path}: line {line}: {names[k]} = {data[j, k]:g} where "
                        f"{expected[j, k]:g} was expected (breakpoints must be increasing, on a "
                        "full grid with the first axis slowest)")
    if data.shape[0] != len(expected):
        raise DataError(f"{path}: {data.shape[0]} rows, expected {len(expected)} for the full "
                        f"grid {' x '.join(map(str, shape))} (missing or extra points)")
    if any(m < 4 for m in shape):
        small = [names[k] for k, m in enumerate(shape) if m < 4]
        raise DataError(f"{path}: axis {small[0]} has fewer than 4 breakpoints, expected at "
                        "least 4 for a cubic B-spline")
    return Table(name=name or path.stem, path=path, axes=axes,
                 axis_names=[a[0] for a in axes_spec], axis_units=[a[1] for a in axes_spec],
                 value_name=value_spec[0], value_unit=value_spec[1],
                 values=data[:, -1].reshape(shape))


def load_aircraft_toml(path):
    """Read ``aircraft.toml``; return ``{section: {key: float}}`` in the schema units."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: file not found")
    try:
        raw = tomllib.loads(_read_text(path))
    except tomllib.TOMLDecodeError as err:
        raise DataError(f"{path}: not valid TOML ({err})") from None
    out = {}
    for section in raw:
        if section not in AIRCRAFT_SCHEMA:
            raise DataError(f"{path}: unknown section [{section}], expected one of "
                            f"{', '.join(AIRCRAFT_SCHEMA)}")
    for section, keys in AIRCRAFT_SCHEMA.items():
        got = raw.get(section)
        if got is None:
            raise DataError(f"{path}: missing section [{section}]")
        for key in got:
            if key not in keys:
                raise DataError(f"{path}: [{section}] unknown key '{key}', expected one of "
                                f"{', '.join(keys)}")
        out[section] = {}
        for key, (unit, positive) in keys.items():
            where = f"{path}: [{section}] {key}"
            if key not in got:
                raise DataError(f"{where}: missing, expected {{ value = ..., unit = \"{unit}\" }}")
            entry = got[key]
            if not isinstance(entry, dict) or set(entry) != {"value", "unit"}:
                raise DataError(f"{where}: expected {{ value = ..., unit = \"{unit}\" }}")
            if entry["unit"] != unit:
                raise DataError(f"{where}: unit '{entry['unit']}', expected '{unit}'")
            val = entry["value"]
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
                raise DataError(f"{where}: value {val!r} is not a finite number")
            if positive and val <= 0:
                raise DataError(f"{where}: value {val} must be positive")
            out[section][key] = float(val)
    m = out["mass"]
    if m["zero_fuel_mass"] >= m["mtom"]:
        raise DataError(f"{path}: [mass] zero_fuel_mass {m['zero_fuel_mass']:g} kg must be below "
                        f"mtom {m['mtom']:g} kg")
    return out


def json_safe(obj, digits=None):
    """A JSON-ready copy of ``obj``: numpy scalars and arrays to Python, inf and NaN to None
    (JSON has neither; e.g. the period of a real mode), floats optionally rounded to
    ``digits`` significant digits."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [json_safe(v, digits) for v in (obj.tolist() if isinstance(obj, np.ndarray)
                                                else obj)]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        if not math.isfinite(x):
            return None
        return float(f"{x:.{digits}g}") if digits else x
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_table(path, axes_spec, value_spec, axes, values, digits=10):
    """Write a table in the long CSV format read by :func:`load_table` (first axis slowest).

    ``axes_spec``: [(column, unit)] per axis; ``value_spec``: (column, unit); ``axes``: 1-D
    breakpoint arrays; ``values``: array of shape ``tuple(len(a) for a in axes)``;
    ``digits``: significant digits written. Returns the path.
    """
    values = np.asarray(values, float)
    shape = tuple(len(a) for a in axes)
    if values.shape != shape:
        raise ValueError(f"{path}: values have shape {values.shape}, expected {shape}")
    if not np.all(np.isfinite(values)):
        raise DataError(f"{path}: refusing to write non-finite values")
    grids = np.meshgrid(*[np.asarray(a, float) for a in axes], indexing="ij")
    cols = [g.ravel() for g in grids] + [values.ravel()]
    header = ",".join(f"{c} [{u}]" for c, u in list(axes_spec) + [value_spec])
    lines = [header] + [",".join(f"{x:.{digits}g}" for x in row)
                        for row in zip(*cols, strict=True)]
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


@lru_cache(maxsize=8)
def load_dataset(path=None):
    """Load and validate the dataset folder ``path`` (default: the bundled UERA data).

    Cached: the same folder is read once per process.
    """
    path = Path(path) if path is not None else DEFAULT_DATASET
    if not path.is_dir():
        raise DataError(f"{path}: dataset folder not found")
    const = load_aircraft_toml(path / "aircraft.toml")
    tables = {}
    for name, (fname, axes, value) in TABLE_SCHEMA.items():
        tab = load_table(path / fname, axes, value, name=name)
        lo, hi = VALUE_RANGES[name]
        bad = np.argwhere((tab.values < lo) | (tab.values > hi))
        if bad.size:
            idx = tuple(bad[0])
            pos = ", ".join(f"{n} = {a[i]:g}" for n, a, i in zip(tab.axis_names, tab.axes, idx,
                                                                 strict=True))
            raise DataError(f"{tab.path}: {value[0]} = {tab.values[idx]:g} at ({pos}) is outside "
                            f"the plausible range [{lo:g}, {hi:g}] {value[1]}")
        tables[name] = tab
    return Dataset(path=path, const=const, tables=tables)
