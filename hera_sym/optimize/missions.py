"""Mission definitions for ``hera-sym optimize`` (``tables/missions/*.toml``), validated on load.

A mission is the start and end states, the range and a time window, the path constraints, the
objective and the fuels' data (format in ``tables/missions/table2.toml``). Keys carry their unit
as a suffix. Objectives (:data:`OBJECTIVES`; the mission's, or ``--objective``):

* ``fuel``      kerosene + hydrogen burnt [kg]
* ``kerosene``  kerosene burnt [kg]
* ``energy``    the fuels' lower heating values times the mass burnt [J]
* ``co2``       ``co2_per_kerosene`` times the kerosene burnt [kg] (no CO2 from hydrogen on board)
* ``cost``      the fuels' prices times the mass burnt [currency]
* ``time``      the mission time [s]
* ``ci:N``      cost index: the fuel [kg] plus N [kg/min] times the mission time [min]

A wrong key, type, unit or value gets a one-line :class:`~hera_sym.core.errors.DataError`
naming the file and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from hera_sym.core import toml_files as tf
from hera_sym.core.errors import DataError
from hera_sym.model.data import DEFAULT_DATASET

MISSION_DIR = DEFAULT_DATASET.parent / "missions"  # tables/missions, shipped in the wheel
DEFAULT_MISSION = "table2"
OBJECTIVES = ("fuel", "kerosene", "energy", "co2", "cost", "time", "ci:N")
# key -> (lower, upper, unit, default or None when required): plausible ranges catch unit slips
_START = {"altitude_m": (-300.0, 12000.0, "m", None), "speed_mps": (30.0, 250.0, "m/s", None),
          "kerosene_kg": (0.0, 1e5, "kg", None), "hydrogen_kg": (0.0, 1e4, "kg", None)}
_END = {"altitude_m": (-300.0, 12000.0, "m", None), "speed_mps": (30.0, 250.0, "m/s", None)}
_ROUTE = {"range_km": (10.0, 5000.0, "km", None), "time_max_s": (60.0, 86400.0, "s", None),
          "time_min_s": (0.0, 86400.0, "s", 0.0)}
_PATH = {"altitude_min_m": (-300.0, 12000.0, "m", 0.0),
         "altitude_max_m": (0.0, 15000.0, "m", 9000.0),
         "cruise_altitude_m": (0.0, 15000.0, "m", math.nan),
         "speed_ratio_stall_min": (1.0, 2.0, "-", 1.3),
         "theta_min_deg": (-30.0, 0.0, "deg", -10.0), "theta_max_deg": (0.0, 30.0, "deg", 15.0),
         "gamma_min_deg": (-20.0, 0.0, "deg", -6.0), "gamma_max_deg": (0.0, 20.0, "deg", 10.0),
         "kerosene_reserve_kg": (0.0, 1e5, "kg", 0.0),
         "hydrogen_reserve_kg": (0.0, 1e4, "kg", 0.0)}
_FUELS = {"kerosene_lhv_j_per_kg": (3e7, 6e7, "J/kg", 43.2e6),
          "hydrogen_lhv_j_per_kg": (9e7, 1.5e8, "J/kg", 120.0e6),
          "co2_per_kerosene": (2.5, 4.0, "kg/kg", 3.16),
          "kerosene_price_per_kg": (0.0, 1e3, "1/kg", 0.9),
          "hydrogen_price_per_kg": (0.0, 1e3, "1/kg", 6.0)}
_SOLVER = {"intervals": (4, 400, "-", 40)}
MISSION_SCHEMA = {"start": _START, "end": _END, "route": _ROUTE, "path": _PATH, "fuels": _FUELS,
                  "solver": _SOLVER}  # table -> its keys (what the docs list)


@dataclass(frozen=True)
class Mission:
    """A mission for the optimizer; every number in SI (angles [rad], range [m]).

    ``start``, ``end``, ``route``, ``path``, ``fuels``: dicts keyed as in the file (the values
    converted: ``range_km`` -> ``range_m``, ``*_deg`` -> ``*`` [rad]);
    ``cruise_altitude`` [m] is NaN when free; ``objective`` one of :data:`OBJECTIVES` (``ci:N``
    with its number); ``intervals`` the collocation intervals.
    """

    name: str
    description: str
    start: dict
    end: dict
    range_m: float
    time_min_s: float
    time_max_s: float
    path: dict
    fuels: dict
    objective: str
    intervals: int
    source: str = ""

    def with_objective(self, objective, where="--objective"):
        """This mission with another objective (checked, ``where`` names the flag)."""
        return replace(self, objective=check_objective(where, objective))


def check_objective(where, value):
    """``value`` as an objective of :data:`OBJECTIVES` (``ci:N`` with N >= 0 [kg/min])."""
    if isinstance(value, str) and value.startswith("ci:"):
        try:
            n = float(value[3:])
        except ValueError:
            n = math.nan
        if math.isfinite(n) and 0.0 <= n <= 1000.0:
            return value
        raise DataError(f"{where}: {value!r}: the cost index N of 'ci:N' must be a number in "
                        "[0, 1000] kg/min")
    if value not in OBJECTIVES[:-1]:
        raise DataError(f"{where}: {value!r}, expected one of {', '.join(OBJECTIVES)}")
    return value


def shipped_missions():
    """Names of the shipped missions."""
    return tf.shipped(MISSION_DIR)


def _numbers(path, section, table, spec):
    tf.check_keys(path, f"[{section}]", table, tuple(spec),
                  tuple(k for k, v in spec.items() if v[3] is None))
    out = {}
    for key, (lo, hi, unit, default) in spec.items():
        if key in table:
            out[key] = tf.check_number(path, f"[{section}] {key}", table[key], lo, hi, unit,
                                       integer=unit == "-" and isinstance(default, int))
        else:
            out[key] = default
    return out


def load_mission(name_or_path=None):
    """A :class:`Mission` from a shipped name (default ``table2``) or a ``.toml`` path."""
    path = tf.resolve(DEFAULT_MISSION if name_or_path is None else str(name_or_path),
                      MISSION_DIR, "mission")
    raw = tf.read_toml(path, "mission file")
    sections = ("start", "end", "route", "path", "objective", "fuels", "solver")
    tf.check_keys(path, "top level", raw, ("name", "description") + sections,
                  ("start", "end", "route"))
    start = _numbers(path, "start", raw["start"], _START)
    end = _numbers(path, "end", raw["end"], _END)
    route = _numbers(path, "route", raw["route"], _ROUTE)
    pth = _numbers(path, "path", raw.get("path", {}), _PATH)
    fuels = _numbers(path, "fuels", raw.get("fuels", {}), _FUELS)
    solver = _numbers(path, "solver", raw.get("solver", {}), _SOLVER)
    obj = raw.get("objective", {})
    tf.check_keys(path, "[objective]", obj, ("kind",))
    objective = check_objective(f"{path}: [objective] kind", obj.get("kind", "fuel"))
    if not route["time_min_s"] < route["time_max_s"]:
        raise DataError(f"{path}: [route] time_min_s {route['time_min_s']:g} s is not below "
                        f"time_max_s {route['time_max_s']:g} s")
    if not pth["altitude_min_m"] < pth["altitude_max_m"]:
        raise DataError(f"{path}: [path] altitude_min_m {pth['altitude_min_m']:g} m is not "
                        f"below altitude_max_m {pth['altitude_max_m']:g} m")
    for where, h in (("[start] altitude_m", start["altitude_m"]),
                     ("[end] altitude_m", end["altitude_m"]),
                     ("[path] cruise_altitude_m", pth["cruise_altitude_m"])):
        if math.isfinite(h) and not pth["altitude_min_m"] <= h <= pth["altitude_max_m"]:
            raise DataError(f"{path}: {where} {h:g} m is outside the altitude band "
                            f"[{pth['altitude_min_m']:g}, {pth['altitude_max_m']:g}] m of [path]")
    cruise = pth["cruise_altitude_m"]
    for where, h in (("[start] altitude_m", start["altitude_m"]),
                     ("[end] altitude_m", end["altitude_m"])):
        if math.isfinite(cruise) and cruise < h:
            raise DataError(f"{path}: [path] cruise_altitude_m {cruise:g} m is below {where} "
                            f"{h:g} m (the cruise altitude is the path's highest)")
    if start["kerosene_kg"] + start["hydrogen_kg"] <= 0.0:
        raise DataError(f"{path}: [start] kerosene_kg, hydrogen_kg: no fuel on board (both "
                        "0 kg): expected a fuel load to fly the mission on")
    angles = {k.removesuffix("_deg"): math.radians(v) if k.endswith("_deg") else v
              for k, v in pth.items()}
    return Mission(name=tf.data_name(path, raw),
                   description=tf.check_text(path, "description", raw.get("description", "")),
                   start=start, end=end, range_m=route["range_km"] * 1e3,
                   time_min_s=route["time_min_s"], time_max_s=route["time_max_s"],
                   path=angles, fuels=fuels, objective=objective,
                   intervals=int(solver["intervals"]), source=str(path))
