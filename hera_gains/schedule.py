"""Check a gain set between its grid points: the gains the controller interpolates, verified.

The gain set is read by :mod:`hera_sym.control.gain_schedule` (``load_gain_schedule``,
``load_gain_set``), exactly as the controller reads it; this module evaluates those B-spline
interpolants at off-grid points and checks the loops there with python-control
(:func:`hera_gains.point.check_record`). A CasADi B-spline is zero outside its knots, so the
reader clips its queries to the table range smoothly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hera_gains.plants import Gains
from hera_gains.point import check_record
from hera_gains.spec import DEFAULT_SPEC, STALL_SPEED_FACTOR
from hera_sym.analysis.envelope import EnvelopeError, stall_speed
from hera_sym.control.gain_schedule import (
    GAIN_NAMES,
    gains_folder,
    load_gain_schedule,
    read_records,
)
from hera_sym.model.plant import Aircraft


def interpolate_gains(schedule, speed, altitude):
    """:class:`hera_gains.plants.Gains` at (speed [m/s], altitude [m]) from the
    :class:`~hera_sym.model.tables.TableSet` of
    :func:`hera_sym.control.gain_schedule.load_gain_schedule`."""

    return Gains(**{n: float(schedule(n, speed, altitude)) for n in GAIN_NAMES})


def check_between(points, folder=None, dataset=None, mass=None, spec=DEFAULT_SPEC):
    """Check the interpolated gains at off-grid points against the floor and the target.

    Parameters
    ----------
    points : iterable of (V [m/s], h [m])
    folder : gain set folder (default ``<dataset>/gains``)
    dataset : dataset folder of the aircraft (default: the bundled one)
    mass : [kg] (default: the design mass of the records)
    spec : hera_gains.spec.DesignSpec

    Returns
    -------
    list of dicts: ``speed_mps``, ``altitude_m``, ``gains``, ``flyable`` (a level trim
    exists and V >= 1.1 V_S), ``stall_speed_mps`` and the check of
    :func:`hera_gains.design.verify` (``None`` where no level trim exists).
    """

    folder = Path(folder) if folder is not None else gains_folder(dataset)
    if mass is None:
        mass = float(read_records(folder)["mass_kg"])
    schedule = load_gain_schedule(folder)
    ac = Aircraft.load(dataset)
    out, vs = [], {}
    for v, h in points:
        if h not in vs:
            try:
                vs[h] = stall_speed(ac, h, mass).speed
            except EnvelopeError:
                vs[h] = float("nan")
        g = interpolate_gains(schedule, v, h)
        chk = check_record(ac, v, h, mass, spec, g)
        out.append({"speed_mps": float(v), "altitude_m": float(h), "gains": g.as_dict(),
                    "stall_speed_mps": vs[h],
                    "flyable": bool(chk is not None and v >= STALL_SPEED_FACTOR * vs[h]),
                    "check": chk})
    return out


def midpoints(speeds, altitudes):
    """Cell centres of the grid: list of (V [m/s], h [m])."""
    sv = 0.5 * (np.asarray(speeds)[1:] + np.asarray(speeds)[:-1])
    sh = 0.5 * (np.asarray(altitudes)[1:] + np.asarray(altitudes)[:-1])
    return [(float(v), float(h)) for v in sv for h in sh]


def designed_cell_centres(gs):
    """Centres (V [m/s], h [m]) of the grid cells of the
    :class:`~hera_sym.control.gain_schedule.GainSet` ``gs`` whose four corners were designed: where
    interpolated gains are checked between grid points."""
    des = np.asarray(gs.status) == "designed"
    v, h = np.asarray(gs.speeds_mps), np.asarray(gs.altitudes_m)
    return [((v[i] + v[i + 1]) / 2.0, (h[j] + h[j + 1]) / 2.0)
            for i in range(len(v) - 1) for j in range(len(h) - 1)
            if des[i:i + 2, j:j + 2].all()]
