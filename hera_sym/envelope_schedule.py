"""Read the envelope tables (written by :mod:`hera_sym.envelope_tables`) as smooth
B-spline interpolants for the controller: V_min(h, m), V_max(h, m), V_y(h, m) [m/s] and
gamma_max(h, V, m) [rad]. Symbolic side only: nothing here solves anything, and every query
works on floats and CasADi expressions alike.
"""

from __future__ import annotations

from pathlib import Path

from hera_sym.data import load_table
from hera_sym.tables import TableSet

SPEC_2D = [("altitude", "m"), ("mass", "kg")]
SPEC_3D = [("altitude", "m"), ("speed_ratio", "-"), ("mass", "kg")]
ENVELOPE_FILES = {
    "V_min": ("envelope_stall_speed.csv", SPEC_2D, ("V_S", "m/s")),
    "V_max": ("envelope_max_speed.csv", SPEC_2D, ("V_max", "m/s")),
    "V_y": ("envelope_best_climb_speed.csv", SPEC_2D, ("V_y", "m/s")),
    "gamma_max": ("envelope_gamma_max.csv", SPEC_3D, ("gamma_max", "rad")),
}


def load_envelope_tables(folder):
    """Read the envelope tables of ``folder`` as a :class:`~hera_sym.tables.TableSet`
    (B-spline interpolants with smooth range clipping): ``ts("V_min", h, m)``,
    ``ts("V_max", h, m)``, ``ts("V_y", h, m)`` [m/s] and ``ts("gamma_max", h, V/V_S, m)``
    [rad]; :func:`gamma_max` gives gamma_max(h, V, m)."""
    folder = Path(folder)
    tabs = {name: load_table(folder / fname, spec, value, name=name)
            for name, (fname, spec, value) in ENVELOPE_FILES.items()}
    return TableSet(tabs)


def gamma_max(ts, altitude, speed, mass):
    """gamma_max(h [m], V [m/s], m [kg]) [rad] from the envelope tables ``ts`` (floats or
    CasADi expressions): the gamma_max table at V / V_min(h, m)."""
    return ts("gamma_max", altitude, speed / ts("V_min", altitude, mass), mass)
