"""Load and validate an aircraft dataset folder (``aircraft.toml`` + table CSV files).

Every problem is reported as a :class:`~hera_sym.core.errors.DataError` whose one-line message
names the file, the line or key, and what was expected, so a bad file never turns into a NaN
later in a simulation.

Table format (see ``tables/README.md``): long CSV, one header line ``name [unit],...``, then
one row per grid point of a full tensor grid, the first axis varying slowest; the last column
is the tabulated value.
"""

from __future__ import annotations

import hashlib
import importlib.resources
import math
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from hera_sym.core.errors import DataError
from hera_sym.core.outputs import write_text_whole
from hera_sym.core.toml_files import check_keys
from hera_sym.model.atmosphere import A0, density


def _bundled_dataset():
    """The bundled UERA dataset folder.

    The data folders of the repository's ``tables/`` are installed as the packages
    ``hera_sym.bundled.*`` (a ``package-dir`` mapping in ``pyproject.toml``), so a wheel's
    files are found through :mod:`importlib.resources`; where ``hera_sym.bundled`` does not
    import (an editable install, a source tree never installed) the repository's folder is
    used directly, the same files.
    """
    try:
        return Path(str(importlib.resources.files("hera_sym.bundled") / "uera"))
    except ModuleNotFoundError:  # a source tree that was never installed: hera_sym/model/ -> ..
        return Path(__file__).resolve().parents[2] / "tables" / "uera"


DEFAULT_DATASET = _bundled_dataset()


@dataclass(frozen=True)
class Range:
    """A plausible interval of one quantity, in ``unit`` (validation metadata, not data).

    Written in interval notation (``"(0, 1]"``: open below, closed above); ``integer`` marks a
    count. ``span`` (axes only) is the least extent ``last - first`` a breakpoint axis must
    have, and ``cover`` an interval its breakpoints must enclose: both catch a column written
    in the wrong unit (radians under ``[deg]``, km under ``[m]``).
    """

    text: str
    unit: str
    integer: bool = False
    span: float = 0.0
    cover: tuple = ()

    @property
    def bounds(self):
        """(lo, hi, lo_open, hi_open)."""
        lo, hi = self.text[1:-1].split(",")
        return float(lo), float(hi), self.text[0] == "(", self.text[-1] == ")"

    def contains(self, v):
        """Elementwise: is ``v`` inside the interval (and an integer when required)?"""
        lo, hi, lo_open, hi_open = self.bounds
        v = np.asarray(v, float)
        ok = (v > lo if lo_open else v >= lo) & (v < hi if hi_open else v <= hi)
        if self.integer:
            ok &= v == np.round(v)
        return ok

    def __str__(self):
        unit = "" if self.unit == "-" else f" {self.unit}"
        return f"{self.text}{unit}" + (" (an integer)" if self.integer else "")


# aircraft.toml schema: section -> key -> plausible Range (with the unit the file must use).
# Loose enough for any regional turboprop (a 5 t twin to a 70 t military transport), tight
# enough to refuse a value in the wrong unit (kW under W, lb*ft^2 under kg*m^2, percent).
AIRCRAFT_SCHEMA = {
    "geometry": {
        "length": Range("[3, 80]", "m"),
        "wing_span": Range("[3, 80]", "m"),
        "wing_area": Range("[3, 500]", "m^2"),
        "mean_chord": Range("[0.2, 15]", "m"),
        "thrust_eccentricity": Range("[-5, 5]", "m"),
        "thrust_inclination": Range("[-15, 15]", "deg"),
    },
    "mass": {
        "mtom": Range("[500, 200000]", "kg"),
        "zero_fuel_mass": Range("(0, 200000]", "kg"),
        "kerosene_capacity": Range("(0, 100000]", "kg"),
        "hydrogen_capacity": Range("(0, 100000]", "kg"),
        "kerosene_default": Range("[0, 100000]", "kg"),
        "hydrogen_default": Range("[0, 100000]", "kg"),
        "pitch_inertia_mtom": Range("[1000, 1e8]", "kg*m^2"),
    },
    "aero": {
        "CL_alphadot": Range("[-5, 15]", "1/rad"),
        "CL_q": Range("[-5, 25]", "1/rad"),
        "CM_alphadot": Range("[-50, 0]", "1/rad"),  # damping: never positive
        "CM_q": Range("[-150, 0)", "1/rad"),  # pitch damping: negative
    },
    "propulsion": {
        "units": Range("[1, 8]", "-", integer=True),
        "thermal_power_sl": Range("[50000, 2e7]", "W"),
        "electric_power": Range("(0, 2e7]", "W"),
        "gearbox_efficiency": Range("[0.5, 1]", "-"),
        "thermal_idle_power": Range("[0, 2e6]", "W"),
        "propeller_diameter": Range("[0.5, 8]", "m"),
    },
    "limits": {
        "max_operating_cas": Range("[30, 250]", "m/s"),
        "max_operating_mach": Range("(0, 0.95]", "-"),
        # trailing edge down / up: a few degrees at least (radians under "deg" are refused)
        "max_elevator": Range("[5, 45]", "deg"),
        "min_elevator": Range("[-45, -5]", "deg"),
    },
    "actuators": {
        "elevator_time_constant": Range("(0, 2]", "s"),
        "power_time_constant": Range("(0, 30]", "s"),
        "elevator_rate_limit": Range("[5, 300]", "deg/s"),  # rad/s under "deg/s": refused
        "power_rate_limit": Range("(0, 20]", "1/s"),
    },
}
# keys a dataset may leave out (the actuated plant then applies no rate limit)
OPTIONAL_KEYS = {("actuators", "elevator_rate_limit"), ("actuators", "power_rate_limit")}

# plausible ranges of quantities derived from several constants or tables (checked on load)
DERIVED_RANGES = {
    # mean_chord / (S / b): 1 for a rectangular wing, 4/3 for a pointed one (MAC)
    "chord_ratio": Range("[0.85, 1.4]", "-"),
    "aspect_ratio": Range("[4, 20]", "-"),  # b^2 / S
    "wing_loading": Range("[100, 700]", "kg/m^2"),  # MTOM / S
    "zero_fuel_fraction": Range("[0.4, 1)", "-"),  # zero_fuel_mass / MTOM
    # radius of gyration in pitch at MTOM over the length, sqrt(I_yy / MTOM) / length
    "gyration_ratio": Range("[0.07, 0.35]", "-"),
    # installed shaft power over MTOM, units * eta_GB * (P_TE + P_EM) / MTOM
    "power_loading": Range("[50, 800]", "W/kg"),
    "idle_fraction": Range("[0, 0.5]", "-"),  # thermal_idle_power / thermal_power_sl
    # V_MO (CAS) over M_MO at sea level, M_MO a_0: above 1, V_MO could never bind (a V_MO in
    # knots under "m/s", 250 "m/s" for 250 kt, is refused so)
    "operating_speed_ratio": Range("[0.2, 1]", "-"),
    # the power tables at sea level, Mach 0 over the ratings of aircraft.toml
    "rating_ratio": Range("[0.8, 1.25]", "-"),
    # actuator-disk figure of merit T (V + v_i) / P_sh at P_sh > 0 (ideal propeller: 1)
    "figure_of_merit": Range("[0.3, 1]", "-"),
    # aero slopes at alpha = delta_e = 0 (central differences over +-2 deg): lift-curve
    # slope, static stability (C_M falls with alpha) and elevator power (C_M falls with a
    # trailing-edge-down elevator); a flipped sign or a radian axis fails them
    "lift_slope": Range("[2, 8]", "1/rad"),
    "pitch_stiffness": Range("[-8, 0)", "1/rad"),
    "elevator_power": Range("[-6, 0)", "1/rad"),
    # Phi = P_EM / (P_TE_prop + P_EM) between idle and full throttle
    "split_fraction": Range("[0, 1]", "-"),
    # kerosene flow over thermal power at >= half the power axis (0.11-0.72 kg/kWh)
    "kerosene_specific": Range("[3e-8, 2e-7]", "kg/J"),
    # hydrogen flow over electric power at >= half the power axis: 1 / (eta * 120 MJ/kg)
    "hydrogen_specific": Range("[8e-9, 5e-8]", "kg/J"),
}

# plausible range of every table column, by column name (axes and values alike)
COLUMN_RANGES = {
    "alpha": Range("[-90, 90]", "deg", span=10.0),
    "delta_e": Range("[-60, 60]", "deg", span=10.0),
    "C_L": Range("[-4, 4]", "-"), "C_D": Range("(0, 3]", "-"), "C_M": Range("[-4, 4]", "-"),
    "altitude": Range("[-2000, 20000]", "m", span=1000.0),
    "mach": Range("[0, 1.5]", "-", span=0.2),
    "throttle": Range("[-0.5, 1.5]", "-", cover=(0.0, 1.0)),
    "airspeed": Range("[0, 400]", "m/s", span=50.0),
    "shaft_power": Range("[-5e7, 5e7]", "W", span=1e5),
    "thermal_power": Range("[-5e7, 5e7]", "W", span=1e5),
    "electric_power": Range("[-5e7, 5e7]", "W", span=1e5),
    "P_TE_max": Range("[10000, 5e7]", "W"), "P_EM_max": Range("[1000, 5e7]", "W"),
    "Phi": Range("[-2, 2]", "-"),
    "thrust": Range("[-3e5, 3e5]", "N"),  # per propulsive unit
    "kerosene_flow": Range("[-5, 5]", "kg/s"), "hydrogen_flow": Range("[-1, 1]", "kg/s"),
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
    lines : ndarray of int of the same shape: the file line of each grid point
    """

    name: str
    path: Path
    axes: list
    axis_names: list
    axis_units: list
    value_name: str
    value_unit: str
    values: np.ndarray
    lines: np.ndarray = None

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
        # utf-8-sig: a byte-order mark (as some spreadsheet programs write) is accepted
        return Path(path).read_text(encoding="utf-8-sig")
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
                 values=data[:, -1].reshape(shape),
                 lines=np.array([r[0] for r in rows]).reshape(shape))


def load_aircraft_toml(path):
    """Read ``aircraft.toml``; return ``{section: {key: float}}`` in the schema units.

    Every value must lie in its plausible :class:`Range` of :data:`AIRCRAFT_SCHEMA`, and the
    constants must agree with each other (:func:`check_constants`).
    """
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
        check_keys(path, f"[{section}]", got, tuple(keys))
        out[section] = {}
        for key, rng in keys.items():
            unit = rng.unit
            where = f"{path}: [{section}] {key}"
            if key not in got and (section, key) in OPTIONAL_KEYS:
                continue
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
            if not rng.contains(val):
                raise DataError(f"{where}: value {val:g}{_u(unit)} is outside the plausible "
                                f"range {rng}")
            out[section][key] = float(val)
    check_constants(path, out)
    return out


def _refuse(path, what, rng, value, hint=""):
    if not rng.contains(value):
        raise DataError(f"{path}: {what} = {value:.4g} is outside the plausible range "
                        f"{rng}{hint}")


def check_constants(path, const):
    """Cross-checks of ``aircraft.toml`` (``const`` as returned by the loader): geometry,
    mass and power ratios within :data:`DERIVED_RANGES`, elevator limits in order, and the
    default fuel load within the tanks and MTOM. Raises :class:`DataError` naming the keys."""
    geo, m, prop, lim = const["geometry"], const["mass"], const["propulsion"], const["limits"]
    r = DERIVED_RANGES
    _refuse(path, "[geometry] mean_chord / (wing_area / wing_span)", r["chord_ratio"],
            geo["mean_chord"] * geo["wing_span"] / geo["wing_area"],
            f" (mean_chord {geo['mean_chord']:g} m, S/b {geo['wing_area'] / geo['wing_span']:.4g}"
            " m)")
    _refuse(path, "[geometry] aspect ratio wing_span^2 / wing_area", r["aspect_ratio"],
            geo["wing_span"] ** 2 / geo["wing_area"])
    _refuse(path, "[mass] mtom / [geometry] wing_area (wing loading)", r["wing_loading"],
            m["mtom"] / geo["wing_area"])
    if m["zero_fuel_mass"] >= m["mtom"]:
        raise DataError(f"{path}: [mass] zero_fuel_mass {m['zero_fuel_mass']:g} kg must be below "
                        f"mtom {m['mtom']:g} kg")
    _refuse(path, "[mass] zero_fuel_mass / mtom", r["zero_fuel_fraction"],
            m["zero_fuel_mass"] / m["mtom"])
    _refuse(path, "[mass] sqrt(pitch_inertia_mtom / mtom) / [geometry] length (radius of "
            "gyration over length)", r["gyration_ratio"],
            math.sqrt(m["pitch_inertia_mtom"] / m["mtom"]) / geo["length"])
    for fuel in ("kerosene", "hydrogen"):
        if m[f"{fuel}_default"] > m[f"{fuel}_capacity"]:
            raise DataError(f"{path}: [mass] {fuel}_default {m[f'{fuel}_default']:g} kg is above "
                            f"{fuel}_capacity {m[f'{fuel}_capacity']:g} kg")
    fuel = m["kerosene_default"] + m["hydrogen_default"]
    if not fuel > 0:
        raise DataError(f"{path}: [mass] kerosene_default + hydrogen_default must be positive "
                        "(their ratio splits every fuel load)")
    if m["zero_fuel_mass"] + fuel > m["mtom"]:
        raise DataError(f"{path}: [mass] zero_fuel_mass + kerosene_default + hydrogen_default = "
                        f"{m['zero_fuel_mass'] + fuel:g} kg is above mtom {m['mtom']:g} kg")
    shaft = prop["units"] * prop["gearbox_efficiency"] * (prop["thermal_power_sl"]
                                                          + prop["electric_power"])
    _refuse(path, "[propulsion] units * gearbox_efficiency * (thermal_power_sl + "
            "electric_power) / [mass] mtom", r["power_loading"], shaft / m["mtom"])
    _refuse(path, "[propulsion] thermal_idle_power / thermal_power_sl", r["idle_fraction"],
            prop["thermal_idle_power"] / prop["thermal_power_sl"])
    _refuse(path, "[limits] max_operating_cas / (max_operating_mach * a_0)",
            r["operating_speed_ratio"],
            lim["max_operating_cas"] / (lim["max_operating_mach"] * A0),
            " (V_MO in knots under m/s?)")
    if not lim["min_elevator"] < 0.0 < lim["max_elevator"]:
        raise DataError(f"{path}: [limits] min_elevator {lim['min_elevator']:g} deg and "
                        f"max_elevator {lim['max_elevator']:g} deg: expected min_elevator < 0 < "
                        "max_elevator (trailing edge up < 0 < trailing edge down)")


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


def dataset_fingerprint(dataset=None):
    """SHA-256 (hex) of the files that define the plant (``aircraft.toml`` and the aero and
    propulsion tables of :data:`TABLE_SCHEMA`) of the dataset folder ``dataset`` (default the
    bundled one): the gain set's ``records.json`` and the envelope tables' ``envelope.json``
    store it, to tell when they were made for other aircraft data."""
    root = Path(dataset if dataset is not None else DEFAULT_DATASET)
    h = hashlib.sha256()
    for name in ["aircraft.toml"] + sorted(f for f, _, _ in TABLE_SCHEMA.values()):
        h.update(name.encode() + b"\0" + (root / name).read_bytes() + b"\0")
    return h.hexdigest()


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
    return write_text_whole(path, "\n".join(lines) + "\n")  # its folder made if missing


def _u(unit):
    return "" if unit == "-" else f" {unit}"


def check_table(tab, ranges=None):
    """Refuse a table whose breakpoints or values leave their plausible :class:`Range`.

    ``ranges``: column name -> Range (default :data:`COLUMN_RANGES`; columns without an
    entry are not checked). Each axis must also span ``Range.span`` and enclose
    ``Range.cover``. Raises :class:`DataError` naming the file, the line and the column.
    """
    ranges = COLUMN_RANGES if ranges is None else ranges
    lines = tab.lines if tab.lines is not None else np.zeros(tab.values.shape, int)
    for k, (col, unit, axis) in enumerate(zip(tab.axis_names, tab.axis_units, tab.axes,
                                              strict=True)):
        rng = ranges.get(col)
        if rng is None:
            continue
        bad = np.nonzero(~rng.contains(axis))[0]
        if bad.size:
            i = int(bad[0])
            line = int(np.take(lines, i, axis=k).ravel()[0])
            raise DataError(f"{tab.path}: line {line}: breakpoint {col} = {axis[i]:g}{_u(unit)} "
                            f"is outside the plausible range {rng}")
        extent = float(axis[-1] - axis[0])
        if extent < rng.span:
            raise DataError(f"{tab.path}: line 1: axis {col} spans only {extent:g}{_u(unit)} "
                            f"({axis[0]:g} to {axis[-1]:g}), expected at least {rng.span:g}"
                            f"{_u(unit)} (a value in another unit?)")
        if rng.cover and not (axis[0] <= rng.cover[0] and axis[-1] >= rng.cover[1]):
            raise DataError(f"{tab.path}: line 1: axis {col} runs {axis[0]:g} to {axis[-1]:g}"
                            f"{_u(unit)}, expected it to cover [{rng.cover[0]:g}, "
                            f"{rng.cover[1]:g}]{_u(unit)}")
    rng = ranges.get(tab.value_name)
    if rng is not None:
        bad = np.argwhere(~rng.contains(tab.values))
        if bad.size:
            _refuse_point(tab, tuple(bad[0]), f"{tab.value_name} = "
                          f"{tab.values[tuple(bad[0])]:g}{_u(tab.value_unit)}", rng)


def _refuse_point(tab, idx, what, rng):
    pos = ", ".join(f"{n} = {a[i]:g}" for n, a, i in zip(tab.axis_names, tab.axes, idx,
                                                         strict=True))
    line = f"line {int(tab.lines[idx])}: " if tab.lines is not None else ""
    raise DataError(f"{tab.path}: {line}{what} at ({pos}) is outside the plausible range {rng}")


def _slope_at_zero(tab, axis, step_deg=2.0):
    """d value / d (axis k) [per rad] of an (alpha, delta_e) table at alpha = delta_e = 0,
    by linear interpolation at +-step_deg; None when the table does not reach there."""
    a, d = tab.axes
    if not (a[0] <= -step_deg and a[-1] >= step_deg and d[0] <= -step_deg
            and d[-1] >= step_deg):
        return None

    def at(al, de):
        col = np.array([np.interp(de, d, row) for row in tab.values])
        return float(np.interp(al, a, col))

    h = step_deg
    diff = at(h, 0.0) - at(-h, 0.0) if axis == 0 else at(0.0, h) - at(0.0, -h)
    return diff / math.radians(2.0 * h)


def check_dataset(const, tables, toml_path):
    """Cross-checks between ``aircraft.toml`` and the tables (:data:`DERIVED_RANGES`): the
    power tables agree with the ratings, the thrust table with an actuator disk of the
    propeller diameter, the fuel tables with plausible specific consumptions, and the
    elevator limits lie inside the aero tables' delta_e axis."""

    r = DERIVED_RANGES
    prop = const["propulsion"]
    for name, key in (("P_TE_max", "thermal_power_sl"), ("P_EM_max", "electric_power")):
        tab = tables[name]
        h, mach = tab.axes
        if h[0] <= 0.0 <= h[-1] and mach[0] <= 0.0:
            col = tab.values[:, 0]
            ratio = float(np.interp(0.0, h, col)) / prop[key]
            if not r["rating_ratio"].contains(ratio):
                raise DataError(f"{tab.path}: {name} at sea level, Mach {mach[0]:g} is "
                                f"{np.interp(0.0, h, col):.4g} W, {ratio:.3g} x [propulsion] {key} "
                                f"{prop[key]:g} W of {toml_path}: expected a ratio in "
                                f"{r['rating_ratio']}")
    tab = tables["thrust"]
    v, p, h = np.meshgrid(*tab.axes, indexing="ij")
    rho = np.asarray(density(tab.axes[2]), float).ravel()[None, None, :] * np.ones_like(v)
    area = math.pi * prop["propeller_diameter"] ** 2 / 4.0
    t = tab.values
    pos = p > 0.0
    tp = np.maximum(t, 0.0)
    vi = 0.5 * (-v + np.sqrt(v * v + 2.0 * tp / (rho * area)))
    fom = np.where(pos, tp * (v + vi) / np.where(pos, p, 1.0), 0.5)
    bad = np.argwhere(pos & ~r["figure_of_merit"].contains(fom))
    if bad.size:
        idx = tuple(bad[0])
        _refuse_point(tab, idx, f"thrust {t[idx]:g} N: actuator-disk figure of merit "
                      f"T (V + v_i) / P_sh = {fom[idx]:.3g} (propeller_diameter "
                      f"{prop['propeller_diameter']:g} m)", r["figure_of_merit"])
    for name, rng in (("fuel_kerosene", r["kerosene_specific"]),
                      ("fuel_hydrogen", r["hydrogen_specific"])):
        tab = tables[name]
        power = tab.axes[0].reshape((-1,) + (1,) * (tab.values.ndim - 1))
        high = np.broadcast_to(power >= 0.5 * tab.axes[0][-1], tab.values.shape)
        spec = tab.values / np.where(power > 0.0, power, 1.0)
        bad = np.argwhere(high & ~rng.contains(spec))
        if tab.axes[0][-1] > 0.0 and bad.size:
            idx = tuple(bad[0])
            _refuse_point(tab, idx, f"{tab.value_name} per W = {spec[idx]:.3g} kg/J", rng)
    for name, col, key in (("CL", 0, "lift_slope"), ("CM", 0, "pitch_stiffness"),
                           ("CM", 1, "elevator_power")):
        tab = tables[name]
        slope = _slope_at_zero(tab, col)
        if slope is not None and not r[key].contains(slope):
            raise DataError(f"{tab.path}: d{tab.value_name}/d{tab.axis_names[col]} at alpha = "
                            f"delta_e = 0 is {slope:.3g} 1/rad, outside the plausible range "
                            f"{r[key]} ({key.replace('_', ' ')})")
    tab = tables["Phi"]
    throttle = tab.axes[0]
    inside = (throttle >= 0.0) & (throttle <= 1.0)
    bad = np.argwhere(~r["split_fraction"].contains(tab.values) & inside[:, None, None])
    if bad.size:
        idx = tuple(bad[0])
        _refuse_point(tab, idx, f"Phi = {tab.values[idx]:g} between idle and full throttle",
                      r["split_fraction"])
    lim = const["limits"]
    for name in ("CL", "CD", "CM"):
        tab = tables[name]
        lo, hi = tab.ranges[1]
        if not (lo <= lim["min_elevator"] and lim["max_elevator"] <= hi):
            raise DataError(f"{toml_path}: [limits] min_elevator {lim['min_elevator']:g} deg to "
                            f"max_elevator {lim['max_elevator']:g} deg: expected inside the "
                            f"delta_e data [{lo:g}, {hi:g}] deg of {tab.path.name}")


@lru_cache(maxsize=8)
def load_dataset(path=None):
    """Load and validate the dataset folder ``path`` (default: the bundled UERA data).

    Cached: the same folder is read once per process.
    """
    path = Path(path) if path is not None else DEFAULT_DATASET
    if not path.is_dir():
        raise DataError(f"{path}: is a file, expected a dataset folder" if path.exists()
                        else f"{path}: dataset folder not found")
    if not (path / "aircraft.toml").is_file():
        raise DataError(f"{path}: not a dataset folder (no aircraft.toml)")
    const = load_aircraft_toml(path / "aircraft.toml")
    tables = {}
    for name, (fname, axes, value) in TABLE_SCHEMA.items():
        tab = load_table(path / fname, axes, value, name=name)
        check_table(tab)
        tables[name] = tab
    check_dataset(const, tables, path / "aircraft.toml")
    return Dataset(path=path, const=const, tables=tables)
