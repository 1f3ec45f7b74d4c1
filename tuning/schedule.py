"""Read the gain tables back: validated tables, CasADi B-spline interpolants, off-grid checks.

The controller reads the same CSV files with ``hera_sym.data.load_table`` and builds the same
``casadi.interpolant(..., 'bspline', ...)`` surfaces over (V [m/s], h [m]); this module does
it for the tests, the notebook and users who want the gains at an arbitrary point. A CasADi
B-spline is zero outside its knots, so query inside the grid (the controller clips its
queries to the table range smoothly).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tuning.export import RECORDS_FILE, TABLE_AXES
from tuning.spec import DEFAULT_SPEC, GAIN_NAMES, GAIN_UNITS


def gains_folder(dataset=None):
    """The default gains folder of a dataset: ``<dataset>/gains``."""
    from hera_sym.data import DEFAULT_DATASET

    return Path(dataset if dataset is not None else DEFAULT_DATASET) / "gains"


def dataset_fingerprint(dataset=None):
    """SHA-256 of the files that define the plant (``aircraft.toml`` and the aero and
    propulsion tables): stored in ``records.json`` to tell when the gains are stale."""
    import hashlib

    from hera_sym.data import DEFAULT_DATASET, TABLE_SCHEMA

    root = Path(dataset if dataset is not None else DEFAULT_DATASET)
    h = hashlib.sha256()
    for name in ["aircraft.toml"] + sorted(f for f, _, _ in TABLE_SCHEMA.values()):
        h.update(name.encode() + b"\0" + (root / name).read_bytes() + b"\0")
    return h.hexdigest()


def stale_reason(folder=None, dataset=None):
    """Why the gain tables of ``folder`` do not belong to ``dataset`` (``""`` if they do)."""
    folder = Path(folder) if folder is not None else gains_folder(dataset)
    path = folder / RECORDS_FILE
    if not path.is_file():
        return f"{path}: missing"
    got = json.loads(path.read_text()).get("dataset_sha256")
    if got != dataset_fingerprint(dataset):
        return (f"{folder}: the gains were designed for other aircraft data (dataset "
                "fingerprint differs); regenerate them with 'hera gains'")
    return ""


def load_gain_tables(folder=None):
    """``{name: hera_sym.data.Table}`` for the five gains (validated on load)."""
    from hera_sym.data import load_table

    folder = Path(folder) if folder is not None else gains_folder()
    return {n: load_table(folder / f"{n}.csv", TABLE_AXES, (n, GAIN_UNITS[n]), name=n)
            for n in GAIN_NAMES}


@dataclass
class GainSet:
    """Gain tables with their records, as read from a gains folder.

    Has the attributes the plotting functions use, like :class:`tuning.grid.GridResult`:
    ``speeds_mps``, ``altitudes_m``, ``gains`` ({name: (nV, nh)}), ``status`` (nV, nh),
    ``records`` (list, airspeed slowest), ``mass_kg``.
    """

    folder: Path
    speeds_mps: np.ndarray
    altitudes_m: np.ndarray
    gains: dict
    status: np.ndarray
    records: list
    mass_kg: float

    def record(self, speed, altitude):
        """The record of the grid point nearest (speed, altitude)."""
        i = int(np.argmin(np.abs(self.speeds_mps - speed)))
        j = int(np.argmin(np.abs(self.altitudes_m - altitude)))
        return self.records[i * len(self.altitudes_m) + j]


def load_gain_set(folder=None):
    """:class:`GainSet` of a gains folder (tables and ``records.json``)."""
    folder = Path(folder) if folder is not None else gains_folder()
    tabs = load_gain_tables(folder)
    t0 = tabs[GAIN_NAMES[0]]
    doc = json.loads((folder / RECORDS_FILE).read_text())
    recs = doc["points"]
    nv, nh = len(t0.axes[0]), len(t0.axes[1])
    status = np.array([r["status"] for r in recs]).reshape(nv, nh)
    return GainSet(folder=folder, speeds_mps=t0.axes[0], altitudes_m=t0.axes[1],
                   gains={n: t.values for n, t in tabs.items()}, status=status, records=recs,
                   mass_kg=float(doc["mass_kg"]))


def gain_interpolants(folder=None, tables=None):
    """The gain tables as a :class:`hera_sym.tables.TableSet`: B-spline interpolants
    ``ts(name, V [m/s], h [m])`` with the same smooth range clip as every other table (a bare
    CasADi B-spline returns 0 outside its knots), as the controller reads them."""
    from hera_sym.tables import TableSet

    return TableSet(load_gain_tables(folder) if tables is None else tables)


def interpolate_gains(interpolants, speed, altitude):
    """:class:`tuning.plants.Gains` at (speed [m/s], altitude [m]) from
    :func:`gain_interpolants`."""
    from tuning.plants import Gains

    return Gains(**{n: float(interpolants(n, speed, altitude)) for n in GAIN_NAMES})


def check_between(points, folder=None, dataset=None, mass=None, spec=DEFAULT_SPEC):
    """Check the interpolated gains at off-grid points against the floor and the target.

    Parameters
    ----------
    points : iterable of (V [m/s], h [m])
    folder : gains folder (default ``<dataset>/gains``)
    mass : [kg] (default: the design mass of the records)

    Returns
    -------
    list of dicts: ``speed_mps``, ``altitude_m``, ``gains``, ``flyable`` (a level trim
    exists and V >= 1.1 V_S), ``stall_speed_mps`` and the check of
    :func:`tuning.design.verify` (``None`` where no level trim exists).
    """
    from hera_sym.envelope import EnvelopeError, stall_speed
    from hera_sym.plant import Aircraft
    from tuning.grid import check_record
    from tuning.spec import STALL_SPEED_FACTOR

    folder = Path(folder) if folder is not None else gains_folder(dataset)
    if mass is None:
        mass = float(json.loads((folder / RECORDS_FILE).read_text())["mass_kg"])
    interps = gain_interpolants(folder)
    ac = Aircraft.load(dataset)
    out, vs = [], {}
    for v, h in points:
        if h not in vs:
            try:
                vs[h] = stall_speed(ac, h, mass).speed
            except EnvelopeError:
                vs[h] = float("nan")
        g = interpolate_gains(interps, v, h)
        chk = check_record(ac, v, h, mass, spec, g)
        out.append({"speed_mps": float(v), "altitude_m": float(h), "gains": g.as_dict(),
                    "stall_speed_mps": vs[h],
                    "flyable": bool(chk is not None and v >= STALL_SPEED_FACTOR * vs[h]),
                    "check": chk})
    return out


def midpoints(speeds, altitudes):
    """Cell centres of the grid: list of (V, h)."""
    sv = 0.5 * (np.asarray(speeds)[1:] + np.asarray(speeds)[:-1])
    sh = 0.5 * (np.asarray(altitudes)[1:] + np.asarray(altitudes)[:-1])
    return [(float(v), float(h)) for v in sv for h in sh]


def designed_cell_centres(gs):
    """Centres (V [m/s], h [m]) of the grid cells of the :class:`GainSet` ``gs`` whose four
    corners were designed: where interpolated gains are checked between grid points."""
    des = np.asarray(gs.status) == "designed"
    v, h = np.asarray(gs.speeds_mps), np.asarray(gs.altitudes_m)
    return [((v[i] + v[i + 1]) / 2.0, (h[j] + h[j + 1]) / 2.0)
            for i in range(len(v) - 1) for j in range(len(h) - 1)
            if des[i:i + 2, j:j + 2].all()]
