"""Smooth envelope tables for the controller, computed on the model (numeric side).

Regenerate with one command: ``hera-sym envelope --write-tables DIR`` (or
:func:`write_envelope_tables`). The files use the dataset's table format:

* ``envelope_stall_speed.csv``       altitude [m], mass [kg] -> V_S [m/s] (1-g stall; the
                                     thrust it needs is not limited to full throttle)
* ``envelope_min_level_speed.csv``   altitude [m], mass [kg] -> V_min_level [m/s] (least
                                     level speed with delta_T <= 1; > V_S near the ceiling)
* ``envelope_max_thrust_speed.csv``  altitude [m], mass [kg] -> V_max_thrust [m/s]
                                     (thrust-limited maximum level speed)
* ``envelope_best_climb_speed.csv``  altitude [m], mass [kg] -> V_y [m/s]
* ``envelope_gamma_max.csv``         altitude [m], speed_ratio V/V_S [-], mass [kg]
                                     -> gamma_max [rad]

Each limit is tabulated alone, so that every table is a smooth function of (h, m) a B-spline
follows; the corners where two limits cross (V_S and the minimum level speed near the ceiling,
the thrust limit and V_MO/M_MO) are taken by the smooth min/max of
:mod:`hera_sym.control.envelope_schedule` where the controller uses them. The operating limit
V_MO/M_MO is computed there from the atmosphere, not tabulated.

gamma_max is the full-throttle steady flight-path angle. It is tabulated against V/V_S rather
than V: the curve bends sharply just above the stall, and on a V/V_S axis that bend sits at
the same place for every (h, m), so the B-spline follows it instead of smearing it across the
mass and altitude axes; :func:`hera_sym.control.envelope_schedule.gamma_max` composes the two tables
into gamma_max(h, V, m). This module computes and writes the tables (numeric: it solves the
envelope); :mod:`hera_sym.control.envelope_schedule` reads them (no solver needed).
Below V_S no steady flight exists; there the table continues the curve linearly with its
slope at V_S (a C1 extension: a kink there would make the B-spline ring above V_S).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hera_sym.analysis.envelope import EnvelopeError, solve_boundary
from hera_sym.analysis.equilibrium import env_pack
from hera_sym.analysis.trim import trim_batch
from hera_sym.core.outputs import write_text_whole
from hera_sym.model.data import dataset_fingerprint, write_table
from hera_sym.model.plant import PARAMS

ALTITUDES = np.arange(0.0, 10000.0 + 1.0, 1000.0)  # [m]
SPEED_RATIOS = np.round(np.arange(0.5, 2.3 + 1e-9, 0.025), 10)  # V/V_S [-]
N_MASSES = 5
# the files of the envelope tables (written here, read by hera_sym.control.envelope_schedule):
# name -> (file, axes with units, value with unit)
SPEC_2D = [("altitude", "m"), ("mass", "kg")]
SPEC_3D = [("altitude", "m"), ("speed_ratio", "-"), ("mass", "kg")]
ENVELOPE_FILES = {
    "V_S": ("envelope_stall_speed.csv", SPEC_2D, ("V_S", "m/s")),
    "V_min_level": ("envelope_min_level_speed.csv", SPEC_2D, ("V_min_level", "m/s")),
    "V_max_thrust": ("envelope_max_thrust_speed.csv", SPEC_2D, ("V_max_thrust", "m/s")),
    "V_y": ("envelope_best_climb_speed.csv", SPEC_2D, ("V_y", "m/s")),
    "gamma_max": ("envelope_gamma_max.csv", SPEC_3D, ("gamma_max", "rad")),
}
# the tables' record, written with them: what they were computed for (the fingerprint of the
# dataset's aircraft data and the design parameters), read by hera_sym.control.envelope_schedule
ENVELOPE_RECORD = "envelope.json"
ENVELOPE_FORMAT = "hera-envelope-tables/1"
# plausible values of each table and of each axis (a unit slip or a typo is refused on load)
VALUE_RANGES = {
    "V_S": (10.0, 300.0), "V_min_level": (10.0, 300.0), "V_max_thrust": (10.0, 400.0),
    "V_y": (10.0, 400.0), "gamma_max": (-1.0, 1.0),
}
AXIS_RANGES = {"altitude": (-2000.0, 25000.0), "mass": (100.0, 1.0e6),
               "speed_ratio": (0.1, 10.0)}

def default_masses(ac, p=None):
    """Mass breakpoints [kg] from the zero-fuel mass (of the design parameters ``p``, default
    the dataset's) to MTOM."""
    m0 = ac.zero_fuel_mass if p is None else float(PARAMS.unpack(p)["zero_fuel_mass"])
    return np.linspace(m0, ac.mtom, N_MASSES)


def compute_envelope_tables(ac, altitudes=ALTITUDES, ratios=SPEED_RATIOS, masses=None, p=None):
    """Solve every boundary on the grid for the design parameters ``p`` (``PARAMS`` order,
    default the dataset's); returns {name: (axes, values)}."""
    p = np.asarray(ac.p_default if p is None else p, float)
    masses = default_masses(ac, p) if masses is None else np.asarray(masses, float)
    na, nm = len(altitudes), len(masses)
    vmin = np.zeros((na, nm))
    vlev = np.zeros((na, nm))
    vmax = np.zeros((na, nm))
    vy = np.zeros((na, nm))
    for j, m in enumerate(masses):
        prev = {}
        for i, h in enumerate(altitudes):
            out = {}
            for kind in ("stall", "min_level", "max_level", "roc"):
                x0 = None
                if kind in prev:  # warm start from the previous altitude, moved to h
                    x0 = env_pack({"h": h}, base=prev[kind])
                elif kind == "min_level":
                    x0 = out["stall"].w.copy()
                out[kind] = solve_boundary(ac, kind, m, h, p=p, x0=x0)
                prev[kind] = out[kind].w
            vmin[i, j] = out["stall"].value
            vlev[i, j] = out["min_level"].value
            vmax[i, j] = out["max_level"].value
            vy[i, j] = out["roc"].speed
    hh, rr, mm = np.meshgrid(altitudes, ratios, masses, indexing="ij")
    vv = rr * vmin[:, None, :]
    res = trim_batch(ac, vv.ravel(), hh.ravel(), mm.ravel(), p=p, throttle=1.0)
    gam = res["gamma"].reshape(hh.shape)
    conv = res["converged"].reshape(hh.shape)
    # full-throttle gamma and its slope just above V_S; near the ceiling, where the aircraft
    # descends at full throttle at V_S, the trim may need a little more speed to converge
    h2, m2 = np.meshgrid(altitudes, masses, indexing="ij")
    r1 = np.full(na * nm, np.nan)
    g1 = np.full(na * nm, np.nan)
    slope = np.full(na * nm, np.nan)  # d gamma / d (V/V_S) [rad]
    for factor in (1.0 + 1e-6, 1.005, 1.01, 1.02):
        va = vmin.ravel() * factor
        a = trim_batch(ac, va, h2.ravel(), m2.ravel(), p=p, throttle=1.0)
        b = trim_batch(ac, va * 1.002, h2.ravel(), m2.ravel(), p=p, throttle=1.0)
        ok = a["converged"] & b["converged"] & np.isnan(g1)
        r1[ok] = factor
        g1[ok] = a["gamma"][ok]
        slope[ok] = (b["gamma"][ok] - a["gamma"][ok]) / (0.002 * factor)
    if np.any(np.isnan(g1)):
        raise EnvelopeError("envelope tables: no full-throttle trim at the stall speed at some "
                            "(h, m) grid points")
    shape = (na, 1, nm)
    below = rr < r1.reshape(shape)
    if np.any(~conv & ~below):
        k = np.argwhere(~conv & ~below)[0]
        raise EnvelopeError(f"envelope tables: no full-throttle trim at V/V_S = {ratios[k[1]]:g}"
                            f", {altitudes[k[0]]:g} m, {masses[k[2]]:g} kg")
    ext = g1.reshape(shape) + slope.reshape(shape) * (rr - r1.reshape(shape))
    gam = np.where(below, ext, gam)
    return {
        "V_S": ([altitudes, masses], vmin),
        "V_min_level": ([altitudes, masses], vlev),
        "V_max_thrust": ([altitudes, masses], vmax),
        "V_y": ([altitudes, masses], vy),
        "gamma_max": ([altitudes, ratios, masses], gam),
    }


def envelope_record(ac, p=None):
    """The document of :data:`ENVELOPE_RECORD` for the tables of ``ac`` with the design
    parameters ``p`` (default the dataset's): the format, the fingerprint of the dataset's
    aircraft data (:func:`~hera_sym.model.data.dataset_fingerprint`), the design parameters
    by name (in their units, :data:`~hera_sym.model.plant.PARAMS`) and the table files."""
    p = ac.p_default if p is None else np.asarray(p, float)
    return {"format": ENVELOPE_FORMAT, "dataset_sha256": dataset_fingerprint(ac.dataset.path),
            "design_parameters": {n: float(v) for n, v in zip(PARAMS.names, np.ravel(p),
                                                                strict=True)},
            "files": [fname for fname, _, _ in ENVELOPE_FILES.values()]}


def write_envelope_tables(ac, folder=None, p=None, **grid):
    """Compute and write the envelope tables of the design parameters ``p`` (default the
    dataset's) into ``folder`` (default: the dataset folder), with their record
    (:data:`ENVELOPE_RECORD`, :func:`envelope_record`) last; returns the list of paths
    written."""
    folder = Path(folder) if folder is not None else ac.dataset.path
    data = compute_envelope_tables(ac, p=p, **grid)
    paths = []
    for name, (fname, spec, value) in ENVELOPE_FILES.items():
        axes, values = data[name]
        path = folder / fname
        write_table(path, spec, value, axes, values)
        paths.append(path)
    record = folder / ENVELOPE_RECORD
    write_text_whole(record, json.dumps(envelope_record(ac, p), indent=1) + "\n")
    return paths + [record]
