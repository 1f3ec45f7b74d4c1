"""The envelope boundaries the controller's protection uses (symbolic side).

Reads the envelope tables written by :mod:`hera_sym.analysis.envelope_tables` as smooth B-spline
interpolants and combines them into the boundaries of the envelope protection (paper
Eq. 23-25, DESIGN §4). Nothing here solves anything; every function works on floats and
CasADi SX/MX expressions alike (a float query returns a ``casadi.DM``; wrap it in ``float``).

Tables (dataset format, ``altitude [m]`` geometric, ``mass [kg]`` total):

================ =================================== =======================================
name             file                                value
================ =================================== =======================================
``V_S``          ``envelope_stall_speed.csv``        1-g stall speed [m/s] (aerodynamic: the
                                                     thrust it needs is not limited)
``V_min_level``  ``envelope_min_level_speed.csv``    least level speed with delta_T <= 1 [m/s]
``V_max_thrust`` ``envelope_max_thrust_speed.csv``   thrust-limited max level speed [m/s]
``V_y``          ``envelope_best_climb_speed.csv``   speed of the max rate of climb [m/s]
``gamma_max``    ``envelope_gamma_max.csv``          full-throttle gamma [rad] over
                                                     (h, V/V_S, m)
================ =================================== =======================================

The operating limit V_MO (CAS) / M_MO is not tabulated: :func:`operating_speed` computes it
from the atmosphere and the two numbers of ``aircraft.toml [limits]``.

What the protection uses:

* V_min = :func:`protection_min_speed` = smooth max of V_S and the full-throttle minimum level
  speed. The two are equal except near the ceiling, where V_S needs more than full throttle
  (at 10 000 m and MTOM, delta_T = 1.15) and the slowest flyable level speed is higher;
* V_max = :func:`protection_max_speed` = smooth min of the thrust-limited speed, V_MO (as true
  airspeed at h) and M_MO a(h);
* gamma_max(h, V, m) = :func:`gamma_max` for the upper flight-path-angle limit.

The smooth min/max (softplus, :mod:`hera_sym.core.smooth`) of width ``SPEED_WIDTH`` is exact to
rounding where the two limits differ by more than about 37 widths (9 m/s) and is
``SPEED_WIDTH ln 2`` = 0.17 m/s on the safe side (V_min higher, V_max lower) where they are
equal.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hera_sym.analysis.envelope_tables import (
    AXIS_RANGES,
    ENVELOPE_FILES,
    ENVELOPE_FORMAT,
    ENVELOPE_RECORD,
    VALUE_RANGES,
)
from hera_sym.core.errors import DataError
from hera_sym.core.smooth import smooth_max, smooth_min
from hera_sym.model.atmosphere import sound_speed, tas_from_cas
from hera_sym.model.data import dataset_fingerprint, load_aircraft_toml, load_table
from hera_sym.model.plant import PARAMS
from hera_sym.model.tables import TableSet

SPEED_WIDTH = 0.25  # [m/s] width of the smooth min/max of the protection boundaries
ORDER_RTOL = 1e-3  # V_min_level, V_max_thrust, V_y may not lie below V_S by more than this


class EnvelopeTables(TableSet):
    """The envelope tables of one aircraft: a :class:`~hera_sym.model.tables.TableSet`
    (``ts("V_S", h, m)``, ...) plus the operating limits ``vmo_cas`` [m/s] and ``mmo`` [-]."""

    def __init__(self, tables, vmo_cas, mmo):
        super().__init__(tables)
        self.vmo_cas = float(vmo_cas)
        self.mmo = float(mmo)


def _line_of(tab, idx):
    """Line number of the grid point ``idx`` in the file (header line 1, C order)."""
    return 2 + int(np.ravel_multi_index(idx, tab.values.shape))


def _where(tab, idx):
    return ", ".join(f"{n} = {a[i]:g}" for n, a, i in zip(tab.axis_names, tab.axes, idx,
                                                           strict=True))


def _check(tabs):
    for name, tab in tabs.items():
        lo, hi = VALUE_RANGES[name]
        bad = np.argwhere(~((tab.values >= lo) & (tab.values <= hi)))
        if bad.size:
            idx = tuple(bad[0])
            raise DataError(f"{tab.path}: line {_line_of(tab, idx)}: {tab.value_name} = "
                            f"{tab.values[idx]:g} {tab.value_unit} at ({_where(tab, idx)}) is "
                            f"outside the plausible range [{lo:g}, {hi:g}] {tab.value_unit}")
        for k, (axis, unit) in enumerate(zip(tab.axis_names, tab.axis_units, strict=True)):
            alo, ahi = AXIS_RANGES[axis]
            a = tab.axes[k]
            if a[0] < alo or a[-1] > ahi:
                v = a[0] if a[0] < alo else a[-1]
                raise DataError(f"{tab.path}: axis '{axis} [{unit}]' has the breakpoint {v:g}, "
                                f"outside the plausible range [{alo:g}, {ahi:g}] {unit}")
    vs = tabs["V_S"]
    for name in ("V_min_level", "V_max_thrust", "V_y"):
        tab = tabs[name]
        if any(a.shape != b.shape or np.any(a != b) for a, b in zip(tab.axes, vs.axes,
                                                                   strict=True)):
            raise DataError(f"{tab.path}: its (altitude, mass) grid differs from that of "
                            f"{vs.path.name}; expected one grid for the envelope tables")
        bad = np.argwhere(tab.values < vs.values * (1.0 - ORDER_RTOL))
        if bad.size:
            idx = tuple(bad[0])
            raise DataError(f"{tab.path}: line {_line_of(tab, idx)}: {tab.value_name} = "
                            f"{tab.values[idx]:g} m/s at ({_where(tab, idx)}) is below the stall "
                            f"speed {vs.values[idx]:g} m/s of {vs.path.name}")


def load_envelope_tables(folder, limits=None):
    """Read and check the envelope tables of ``folder``.

    Parameters
    ----------
    folder : the folder holding the ``envelope_*.csv`` files
    limits : ``(V_MO [m/s CAS], M_MO [-])``; default: ``[limits]`` of the ``aircraft.toml``
        in ``folder`` (a dataset folder)

    Returns
    -------
    :class:`EnvelopeTables`. Raises :class:`~hera_sym.core.errors.DataError` (one line naming the
    file and the line or axis) for a malformed file, a value outside its plausible range
    (speeds 10-300/400 m/s, gamma_max within +-1 rad), or a speed below the stall speed.
    """
    folder = Path(folder)
    tabs = {name: load_table(folder / fname, spec, value, name=name)
            for name, (fname, spec, value) in ENVELOPE_FILES.items()}
    _check(tabs)
    if limits is None:
        toml = folder / "aircraft.toml"
        if not toml.is_file():
            raise DataError(f"{toml}: file not found; pass limits=(V_MO, M_MO) for envelope "
                            "tables outside a dataset folder")
        lim = load_aircraft_toml(toml)["limits"]
        limits = (lim["max_operating_cas"], lim["max_operating_mach"])
    return EnvelopeTables(tabs, *limits)


def altitude_range(folder):
    """``(lowest, highest)`` altitude [m] of the envelope tables of ``folder`` (their one
    (altitude, mass) grid, read from the stall-speed table): outside it the protection would
    read their edge values, and a run stops there."""
    fname, spec, value = ENVELOPE_FILES["V_S"]
    return load_table(Path(folder) / fname, spec, value, name="V_S").ranges[0]


def stale_reason(folder, dataset, p=None, again=None):
    """Why the envelope tables of ``folder`` do not belong to the aircraft of the dataset
    folder ``dataset`` with the design parameters ``p`` (``""`` if they do): their record
    (:data:`~hera_sym.analysis.envelope_tables.ENVELOPE_RECORD`) is missing or malformed, or
    names another dataset fingerprint or, where ``p`` is given, other design parameters (None:
    the tables of a design, whose parameters are its own). One line, with the command that
    regenerates them (``again``: other advice, for a design's tables)."""
    folder, dataset = Path(folder), Path(dataset)
    path = folder / ENVELOPE_RECORD
    again = again or (f"regenerate them with 'hera-sym envelope --dataset {dataset} "
                      f"--write-tables {folder}'")
    if not path.is_file():
        return (f"{path}: file not found (the envelope tables are written with the record of "
                f"what they were computed for); {again}")
    try:
        doc = json.loads(path.read_text(encoding="utf-8-sig"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        return f"{path}: not valid JSON ({err}); {again}"
    if not isinstance(doc, dict) or doc.get("format") != ENVELOPE_FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        return f"{path}: key 'format' is {got!r}, expected {ENVELOPE_FORMAT!r}; {again}"
    if doc.get("dataset_sha256") != dataset_fingerprint(dataset):
        return (f"{folder}: the envelope tables were computed for other aircraft data (dataset "
                f"fingerprint differs); {again}")
    params = doc.get("design_parameters")
    if not isinstance(params, dict):
        return f"{path}: key 'design_parameters' is not a table of the design parameters; {again}"
    if p is None:
        return ""
    for name, value in zip(PARAMS.names, np.ravel(p), strict=True):
        if params.get(name) != float(value):
            return (f"{folder}: the envelope tables were computed for {name} = "
                    f"{params.get(name)!r}, not the dataset's {float(value)!r}; {again}")
    return ""


def stall_speed(ts, altitude, mass):
    """1-g stall speed V_S [m/s] at altitude [m] and total mass [kg]."""
    return ts("V_S", altitude, mass)


def min_level_speed(ts, altitude, mass):
    """Least level-flight speed with delta_T <= 1 [m/s] (= V_S below the ceiling region)."""
    return ts("V_min_level", altitude, mass)


def max_thrust_speed(ts, altitude, mass):
    """Thrust-limited maximum level speed [m/s] (full throttle)."""
    return ts("V_max_thrust", altitude, mass)


def best_climb_speed(ts, altitude, mass):
    """Speed V_y of the maximum rate of climb [m/s]."""
    return ts("V_y", altitude, mass)


def operating_speed(ts, altitude, width=SPEED_WIDTH):
    """Operating limit [m/s TAS]: smooth min of V_MO (CAS, as true airspeed at h) and
    M_MO a(h), computed from the atmosphere (not tabulated)."""
    return smooth_min(tas_from_cas(ts.vmo_cas, altitude), ts.mmo * sound_speed(altitude), width)


def protection_min_speed(ts, altitude, mass, width=SPEED_WIDTH):
    """V_min of the envelope protection [m/s]: smooth max of V_S and the full-throttle
    minimum level speed (``width`` [m/s]; see the module docstring for its bias)."""
    return smooth_max(stall_speed(ts, altitude, mass), min_level_speed(ts, altitude, mass),
                      width)


def protection_max_speed(ts, altitude, mass, width=SPEED_WIDTH):
    """V_max of the envelope protection [m/s]: smooth min of the thrust-limited maximum level
    speed and the operating limit V_MO/M_MO (``width`` [m/s])."""
    return smooth_min(max_thrust_speed(ts, altitude, mass), operating_speed(ts, altitude, width),
                      width)


def gamma_max(ts, altitude, speed, mass):
    """gamma_max(h [m], V [m/s], m [kg]) [rad]: the full-throttle steady flight-path angle,
    the gamma_max table at V / V_S(h, m). Below V_S it continues linearly (C1)."""
    return ts("gamma_max", altitude, speed / stall_speed(ts, altitude, mass), mass)
