"""The scheduled inner-loop gains: the schema of a gain set and its validated reader.

``hera_gains`` designs the gains and writes a *gain set* (``hera-sym gains``); this module defines
what a set is and reads it, so the controller needs nothing from ``hera_gains``. Symbolic side
only: nothing here designs or solves anything.

A gain set is one folder, written whole by ``hera-sym gains`` (see :mod:`hera_sym.core.outputs`):

``K_thetaP.csv`` ... ``K_dTI.csv``
    One long-format table per gain of :data:`GAIN_NAMES`, header
    ``airspeed [m/s],altitude [m],K_thetaP [-]``, airspeed varying slowest.
``records.json``
    Per grid point: status, reason, trim, plant, design, check; the grid, the design mass, the
    fingerprint of the aircraft data (``dataset_sha256``), the set id (``set_id``, the SHA-256
    of the five CSV tables) and the SHA-256 of every other file of the set (``files``).
``gains.mat``, ``gains_jsbsim.xml``, ``README.md``
    The same tables for Simulink and JSBSim, and their description; each carries the set id.

:func:`load_gain_schedule` is what the controller calls::

    ts = load_gain_schedule(folder)          # TableSet of B-spline interpolants
    ts("K_thetaP", V, h)                     # V [m/s], h [m]: floats or CasADi expressions

Every read checks that the files belong together (the set id and file hashes of
``records.json`` against the files on disk: a set mixed from two runs, or a table edited by
hand, is refused) and that the values are plausible (positive gains within the ranges of
:data:`GAIN_RANGES`, breakpoints within :data:`AXIS_RANGES`); each failure is one
:class:`~hera_sym.core.errors.DataError` line naming the file and the line or key.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hera_sym.core.errors import DataError
from hera_sym.model.data import DEFAULT_DATASET, dataset_fingerprint, load_table
from hera_sym.model.tables import TableSet

GAIN_NAMES = ("K_thetaP", "K_thetaI", "K_thetaD", "K_dTP", "K_dTI")
GAIN_UNITS = {"K_thetaP": "-", "K_thetaI": "1/s", "K_thetaD": "s", "K_dTP": "1/N",
              "K_dTI": "1/(N*s)"}
GAIN_DESCRIPTIONS = {
    "K_thetaP": "pitch PID proportional gain: delta_e [rad] per (theta - theta_c) [rad]",
    "K_thetaI": "pitch PID integral gain: delta_e [rad] per integral of (theta - theta_c) "
                "[rad*s]",
    "K_thetaD": "pitch PID derivative gain on the measured pitch rate: delta_e [rad] per q "
                "[rad/s]",
    "K_dTP": "throttle PI proportional gain: delta_T [-] per (T_c - T) [N]",
    "K_dTI": "throttle PI integral gain: delta_T [-] per integral of (T_c - T) [N*s]",
}
TABLE_AXES = [("airspeed", "m/s"), ("altitude", "m")]
GAIN_FILES = {n: f"{n}.csv" for n in GAIN_NAMES}
RECORDS_FILE = "records.json"
MAT_FILE = "gains.mat"
JSBSIM_FILE = "gains_jsbsim.xml"
README_FILE = "README.md"
RECORDS_FORMAT = "hera gain-schedule records, version 2"

# Plausible values, (low, high] in the table's unit. All gains are positive by the sign
# conventions of the control laws (errors actual - commanded, delta_e > 0 trailing edge
# down). The bounds hold for any regional turboprop and refuse a table in the wrong unit
# (a throttle gain per kN instead of per N is 1000 times too large, degrees instead of
# radians 57 times too small or large).
GAIN_RANGES = {
    "K_thetaP": (0.0, 50.0),
    "K_thetaI": (0.0, 50.0),
    "K_thetaD": (0.0, 50.0),
    "K_dTP": (0.0, 1e-2),
    "K_dTI": (0.0, 1e-2),
}
# breakpoints, [low, high]: true airspeed [m/s] and altitude [m] (feet would exceed it)
AXIS_RANGES = {"airspeed": (1.0, 350.0), "altitude": (-1000.0, 15000.0)}


def gains_folder(dataset=None):
    """The gain set that comes with a dataset: ``<dataset>/gains`` (default: the bundled
    UERA dataset)."""

    return Path(dataset if dataset is not None else DEFAULT_DATASET) / "gains"


def file_sha256(path):
    """SHA-256 (hex) of the bytes of one file."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def gain_set_id(folder):
    """The set id of the gain tables in ``folder``: SHA-256 (hex) over the names and bytes of
    the five CSV tables, in the order of :data:`GAIN_NAMES`."""
    h = hashlib.sha256()
    for n in GAIN_NAMES:
        h.update(GAIN_FILES[n].encode() + b"\0" + (Path(folder) / GAIN_FILES[n]).read_bytes()
                 + b"\0")
    return h.hexdigest()


def read_records(folder):
    """The document of ``<folder>/records.json`` (dict), checked to be a gain-set record."""
    path = Path(folder) / RECORDS_FILE
    if not path.is_file():
        raise DataError(f"{path}: file not found (a gain set is written whole by 'hera-sym gains', "
                        "with its records)")
    try:
        doc = json.loads(path.read_text(encoding="utf-8-sig"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DataError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(doc, dict) or doc.get("format") != RECORDS_FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise DataError(f"{path}: key 'format' is {got!r}, expected {RECORDS_FORMAT!r} "
                        "(regenerate the set with 'hera-sym gains')")
    for key in ("set_id", "files", "grid", "mass_kg", "points"):
        if key not in doc:
            raise DataError(f"{path}: missing key '{key}'")
    return doc


def check_gain_set(folder):
    """Check that the files of the gain set in ``folder`` belong together; returns the
    records document.

    Raises
    ------
    DataError
        Naming the first file whose content is not the one ``records.json`` was written
        with (a set mixed from two runs, or a file edited or missing).
    """
    folder = Path(folder)
    doc = read_records(folder)
    rec = folder / RECORDS_FILE
    for n in GAIN_NAMES:
        if not (folder / GAIN_FILES[n]).is_file():
            raise DataError(f"{folder / GAIN_FILES[n]}: file not found (table '{n}')")
    sid = gain_set_id(folder)
    if sid != doc["set_id"]:
        raise DataError(f"{rec}: key 'set_id' does not match the CSV tables beside it (a gain "
                        "set mixed from two runs, or a table edited by hand); regenerate the "
                        "set with 'hera-sym gains'")
    files = doc["files"]
    if not isinstance(files, dict):
        raise DataError(f"{rec}: key 'files' must map file names to SHA-256 digests")
    for name, digest in sorted(files.items()):
        path = folder / name
        if Path(name).name != name:
            raise DataError(f"{rec}: key 'files': '{name}' is not a file name")
        if not path.is_file():
            raise DataError(f"{path}: file not found (listed in {RECORDS_FILE})")
        if file_sha256(path) != digest:
            raise DataError(f"{path}: does not belong to the gain set of {RECORDS_FILE} "
                            "(content differs from the one written with it); regenerate the "
                            "set with 'hera-sym gains'")
    return doc


def _line(tab, i, j):
    lines = getattr(tab, "lines", None)
    if lines is not None:
        return int(np.asarray(lines)[i, j])
    return 2 + i * len(tab.axes[1]) + j  # long format, airspeed slowest, one header line


def check_gain_table(tab):
    """Plausibility checks of one gain table (a :class:`hera_sym.model.data.Table`): breakpoints
    inside :data:`AXIS_RANGES`, values inside :data:`GAIN_RANGES`; raises
    :class:`DataError` naming the file and the line."""
    for k, (axis, unit) in enumerate(TABLE_AXES):
        lo, hi = AXIS_RANGES[axis]
        bad = np.nonzero((tab.axes[k] < lo) | (tab.axes[k] > hi))[0]
        if bad.size:
            i = int(bad[0])
            idx = (i, 0) if k == 0 else (0, i)
            raise DataError(f"{tab.path}: line {_line(tab, *idx)}: {axis} breakpoint "
                            f"{tab.axes[k][i]:g} {unit} is outside the plausible range "
                            f"[{lo:g}, {hi:g}] {unit}")
    lo, hi = GAIN_RANGES[tab.value_name]
    vals = np.asarray(tab.values, float)
    bad = np.argwhere(~((vals > lo) & (vals <= hi)))
    if bad.size:
        i, j = (int(x) for x in bad[0])
        raise DataError(f"{tab.path}: line {_line(tab, i, j)}: {tab.value_name} = "
                        f"{vals[i, j]:g} {tab.value_unit} is outside the plausible range "
                        f"({lo:g}, {hi:g}] {tab.value_unit}")


def load_gain_tables(folder=None):
    """Read the gain set of ``folder`` (default :func:`gains_folder`).

    Checks that the set's files belong together (:func:`check_gain_set`), that every table
    is in the dataset format, plausible (:func:`check_gain_table`) and on the grid of
    ``records.json``.

    Returns
    -------
    dict
        ``{name: hera_sym.model.data.Table}`` for the names of :data:`GAIN_NAMES`, values in
        :data:`GAIN_UNITS` over airspeed [m/s] x altitude [m].
    """
    return _read_set(folder)[0]


def _read_set(folder):
    folder = Path(folder) if folder is not None else gains_folder()
    doc = check_gain_set(folder)
    tabs = {}
    for n in GAIN_NAMES:
        tab = load_table(folder / GAIN_FILES[n], TABLE_AXES, (n, GAIN_UNITS[n]), name=n)
        check_gain_table(tab)
        tabs[n] = tab
    grid = doc["grid"]
    if not isinstance(grid, dict):
        raise DataError(f"{folder / RECORDS_FILE}: key 'grid' is {type(grid).__name__}, "
                        "expected a table of speeds_mps and altitudes_m")
    for k, key in enumerate(("speeds_mps", "altitudes_m")):
        values = grid.get(key, [])
        if not isinstance(values, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            raise DataError(f"{folder / RECORDS_FILE}: key 'grid.{key}' is {values!r:.60}, "
                            "expected a list of numbers")
        want = np.asarray(values, float)
        for n, tab in tabs.items():
            if want.shape != tab.axes[k].shape or not np.allclose(want, tab.axes[k],
                                                                  rtol=1e-12, atol=0):
                raise DataError(f"{folder / RECORDS_FILE}: key 'grid.{key}' differs from the "
                                f"{TABLE_AXES[k][0]} breakpoints of {GAIN_FILES[n]}")
    return tabs, doc


def load_gain_schedule(folder=None, dataset=None, again=None):
    """The gain schedule the controller reads.

    Parameters
    ----------
    folder : str or Path, optional
        A gain set written by ``hera-sym gains`` (default: the bundled ``<dataset>/gains``).
    dataset : str or Path, optional
        The dataset folder whose aircraft the set must have been designed for: a set that
        was not (:func:`stale_reason`) raises :class:`DataError` (None: not checked).
    again : str, optional
        What the error advises instead of regenerating the set with ``hera-sym gains`` (for
        a design's set, which that command does not make).

    Returns
    -------
    hera_sym.model.tables.TableSet
        ``ts(name, V, h)`` for ``name`` in :data:`GAIN_NAMES`, with V the true airspeed
        [m/s] and h the altitude [m] (floats or CasADi expressions), in the units of
        :data:`GAIN_UNITS`: cubic B-spline interpolants of the tables with the same smooth
        range clip as every other table (outside the grid a gain holds its edge value).
    """

    folder = Path(folder) if folder is not None else gains_folder(dataset)
    tabs, doc = _read_set(folder)
    stale = _stale(doc, folder, dataset, again) if dataset is not None else ""
    if stale:  # a controller never flies an aircraft it was not designed for
        raise DataError(stale)
    return TableSet(tabs)


@dataclass
class GainSet:
    """A gain set as read from its folder: tables and per-point records.

    Attributes
    ----------
    folder : Path
    speeds_mps : (nV,) airspeed breakpoints [m/s]
    altitudes_m : (nh,) altitude breakpoints [m]
    gains : {name: (nV, nh) array} tabulated gains, in :data:`GAIN_UNITS`
    status : (nV, nh) array of ``'designed'`` / ``'failed'`` / ``'outside'``
    records : list of the point records of ``records.json``, airspeed slowest
    mass_kg : design mass [kg]
    set_id : the set id (SHA-256 of the CSV tables)
    dataset_sha256 : fingerprint of the aircraft data the gains were designed for
    """

    folder: Path
    speeds_mps: np.ndarray
    altitudes_m: np.ndarray
    gains: dict
    status: np.ndarray
    records: list
    mass_kg: float
    set_id: str = ""
    dataset_sha256: str = ""

    def record(self, speed, altitude):
        """The record of the grid point nearest (speed [m/s], altitude [m])."""
        i = int(np.argmin(np.abs(self.speeds_mps - speed)))
        j = int(np.argmin(np.abs(self.altitudes_m - altitude)))
        return self.records[i * len(self.altitudes_m) + j]


def load_gain_set(folder=None):
    """:class:`GainSet` of a gains folder (default :func:`gains_folder`), validated as
    :func:`load_gain_tables` does."""
    folder = Path(folder) if folder is not None else gains_folder()
    tabs, doc = _read_set(folder)
    t0 = tabs[GAIN_NAMES[0]]
    nv, nh = len(t0.axes[0]), len(t0.axes[1])
    recs = doc["points"]
    path = folder / RECORDS_FILE
    if not isinstance(recs, list):
        raise DataError(f"{path}: key 'points' is {type(recs).__name__}, expected a list of "
                        f"{nv * nh} records")
    if len(recs) != nv * nh:
        raise DataError(f"{path}: key 'points' has {len(recs)} records, expected {nv * nh} "
                        f"for the {nv} x {nh} grid")
    try:
        status = np.array([r["status"] for r in recs]).reshape(nv, nh)
    except (KeyError, TypeError):
        raise DataError(f"{path}: key 'points': every record needs a 'status'") from None
    mass = doc["mass_kg"]
    if not isinstance(mass, (int, float)) or not math.isfinite(mass) or mass <= 0:
        raise DataError(f"{path}: key 'mass_kg' is {mass!r}, expected a positive mass [kg]")
    return GainSet(folder=folder, speeds_mps=t0.axes[0], altitudes_m=t0.axes[1],
                   gains={n: t.values for n, t in tabs.items()}, status=status, records=recs,
                   mass_kg=float(mass), set_id=doc["set_id"],
                   dataset_sha256=doc.get("dataset_sha256", ""))


def stale_reason(folder=None, dataset=None):
    """Why the gain set of ``folder`` does not belong to the aircraft data of ``dataset``
    (``""`` if it does): compares the fingerprint in ``records.json`` with
    :func:`dataset_fingerprint`."""
    folder = Path(folder) if folder is not None else gains_folder(dataset)
    try:
        doc = read_records(folder)
    except DataError as err:
        return str(err)
    return _stale(doc, folder, dataset)


def _stale(doc, folder, dataset, again=None):
    """:func:`stale_reason` of a set's parsed ``records.json``, ``doc`` (``again``: the advice
    in place of the commands that regenerate the dataset's own set)."""
    if doc.get("dataset_sha256") != dataset_fingerprint(dataset):
        ds = Path(dataset) if dataset is not None else Path(DEFAULT_DATASET)
        again = again or (f"regenerate them with 'hera-sym gains --dataset {ds} --out {folder}' "
                          f"(and the envelope tables with 'hera-sym envelope --dataset {ds} "
                          f"--write-tables {ds}')")
        return (f"{folder}: the gains were designed for other aircraft data (dataset "
                f"fingerprint differs); {again}")
    return ""
