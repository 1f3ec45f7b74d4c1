"""Smooth envelope tables for the controller: V_min(h, m), V_max(h, m), V_y(h, m) and
gamma_max(h, V, m), written to the dataset folder and read back as B-spline interpolants.

Regenerate with one command: ``hera envelope --write-tables`` (or
:func:`write_envelope_tables`). The files use the dataset's table format:

* ``envelope_stall_speed.csv``      altitude [m], mass [kg] -> V_S [m/s]
* ``envelope_max_speed.csv``        altitude [m], mass [kg] -> V_max [m/s]
* ``envelope_best_climb_speed.csv`` altitude [m], mass [kg] -> V_y [m/s]
* ``envelope_gamma_max.csv``        altitude [m], airspeed [m/s], mass [kg] -> gamma_max [rad]

gamma_max(h, V, m) is the full-throttle steady flight-path angle at speed V. Below the stall
speed no steady flight exists; there the table holds the value at the stall (gamma_max over V),
so the controller's limit is continuous and never looser than the real one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hera_sym.data import load_table, write_table
from hera_sym.envelope import max_speed, solve_boundary
from hera_sym.tables import TableSet
from hera_sym.trim import trim_batch

ALTITUDES = np.arange(0.0, 10000.0 + 1.0, 1000.0)  # [m]
SPEEDS = np.arange(50.0, 200.0 + 1.0, 10.0)  # [m/s]
N_MASSES = 5

SPEC_2D = [("altitude", "m"), ("mass", "kg")]
SPEC_3D = [("altitude", "m"), ("airspeed", "m/s"), ("mass", "kg")]
ENVELOPE_FILES = {
    "V_min": ("envelope_stall_speed.csv", SPEC_2D, ("V_S", "m/s")),
    "V_max": ("envelope_max_speed.csv", SPEC_2D, ("V_max", "m/s")),
    "V_y": ("envelope_best_climb_speed.csv", SPEC_2D, ("V_y", "m/s")),
    "gamma_max": ("envelope_gamma_max.csv", SPEC_3D, ("gamma_max", "rad")),
}


def default_masses(ac):
    """Mass breakpoints [kg] from the zero-fuel mass to MTOM."""
    return np.linspace(ac.zero_fuel_mass, ac.mtom, N_MASSES)


def compute_envelope_tables(ac, altitudes=ALTITUDES, speeds=SPEEDS, masses=None):
    """Solve every boundary on the grid; returns {name: (axes, values)}."""
    masses = default_masses(ac) if masses is None else np.asarray(masses, float)
    na, nm = len(altitudes), len(masses)
    vmin = np.zeros((na, nm))
    vmax = np.zeros((na, nm))
    vy = np.zeros((na, nm))
    gmax_stall = np.zeros((na, nm))
    v_gstall = np.zeros((na, nm))
    for j, m in enumerate(masses):
        prev = {}
        for i, h in enumerate(altitudes):
            out = {}
            for kind in ("stall", "roc", "gamma_max"):
                x0 = None
                if kind in prev:
                    x0 = prev[kind].copy()
                    x0[5] = h / 1000.0
                out[kind] = solve_boundary(ac, kind, m, h, x0=x0)
                prev[kind] = out[kind].w
            vmin[i, j] = out["stall"].value
            vy[i, j] = out["roc"].speed
            gmax_stall[i, j] = out["gamma_max"].value
            v_gstall[i, j] = out["gamma_max"].speed
            vmax[i, j] = max_speed(ac, h, m)[0]
    hh, vv, mm = np.meshgrid(altitudes, speeds, masses, indexing="ij")
    res = trim_batch(ac, vv.ravel(), hh.ravel(), mm.ravel(), throttle=1.0)
    gam = res["gamma"].reshape(hh.shape)
    conv = (res["residual_norm"] < 1e-8).reshape(hh.shape)
    below = vv < v_gstall[:, None, :]
    gam = np.where(below | ~conv, gmax_stall[:, None, :], gam)
    # keep gamma_max never above its stall value (the limit at the slowest steady speed)
    gam = np.minimum(gam, gmax_stall[:, None, :])
    return {
        "V_min": ([altitudes, masses], vmin),
        "V_max": ([altitudes, masses], vmax),
        "V_y": ([altitudes, masses], vy),
        "gamma_max": ([altitudes, speeds, masses], gam),
    }


def write_envelope_tables(ac, folder=None, **grid):
    """Compute and write the envelope tables; returns the list of paths written."""
    folder = Path(folder) if folder is not None else ac.dataset.path
    data = compute_envelope_tables(ac, **grid)
    paths = []
    for name, (fname, spec, value) in ENVELOPE_FILES.items():
        axes, values = data[name]
        path = folder / fname
        write_table(path, spec, value, axes, values)
        paths.append(path)
    return paths


def load_envelope_tables(folder):
    """Read the envelope tables of ``folder`` as a :class:`~hera_sym.tables.TableSet`
    (B-spline interpolants with smooth range clipping): ``ts("V_min", h, m)``,
    ``ts("gamma_max", h, V, m)``."""
    folder = Path(folder)
    tabs = {name: load_table(folder / fname, spec, value, name=name)
            for name, (fname, spec, value) in ENVELOPE_FILES.items()}
    return TableSet(tabs)
