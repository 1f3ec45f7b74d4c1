"""Closed-loop scenarios as data files (``tables/scenarios/*.toml``), validated on load.

A scenario is the initial trim, a sequence of setpoint phases and a duration. Keys carry their
unit as a suffix (``_m``, ``_mps``, ``_kg``, ``_s``)::

    name = "climb-stall-protection"
    description = "Sect. 4.2, Fig. 8: climb 1000 m -> 6000 m at 82 m/s"
    duration_s = 900.0
    output_step_s = 0.5               # optional, default 0.5

    [initial]                         # level trim
    speed_mps = 82.0
    altitude_m = 1000.0
    mass_kg = 26000.0                 # optional: the dataset's default mass, its fuel split
                                      # in the dataset's default ratio; or instead
    # kerosene_kg = 3000.0            # the fuel on board, mass = zero-fuel mass + fuel
    # hydrogen_kg = 300.0

    [[phase]]
    altitude_m = 6000.0
    speed_mps = 82.0                  # or: speed = "V_y" (track the best-climb speed)
    until = "targets"                 # "targets" (default) or "time"
    duration_s = 300.0                # for until = "time": the phase length
    altitude_tolerance_m = 10.0       # for "targets": |h - h_c| and |V - V_c| below these
    speed_tolerance_mps = 1.0
    hold_s = 0.0                      # ... for this long

Instead of phases, a scenario may give its setpoints as time series (an optimal mission's
path, ``hera-sym optimize``)::

    [schedule]                        # h_c(t), V_c(t), linear between the points
    time_s = [0.0, 60.0, 120.0]       # from 0, increasing, up to at least duration_s
    altitude_m = [500.0, 800.0, 1100.0]
    speed_mps = [100.0, 101.0, 102.0]
    split = [0.6, 0.8, 1.0]           # optional: the power split Phi_c(t) [-] the power
                                      # plant follows instead of its deck's table

The setpoints follow the series continuously: each output step is a phase whose setpoints
start at the series' values and move at the rate that reaches the next step's (the
integrator takes the rates as parameters).

The last phase lasts until the scenario's ``duration_s``; a phase whose targets are not
reached by then simply ends with the run (the result says so). A wrong key, type, unit or
value gets a one-line :class:`~hera_sym.core.errors.DataError` naming the file and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hera_sym.core import toml_files as tf
from hera_sym.core.errors import DataError
from hera_sym.model.data import DEFAULT_DATASET

SCENARIO_DIR = DEFAULT_DATASET.parent / "scenarios"  # tables/scenarios, shipped in the wheel
MAX_DURATION_S = 6 * 3600.0
# output points of one run (after t = 0): a run keeps every point in memory (about 0.8 kB
# each) and its CSV takes about 1.2 kB a row, so a run is bounded at about 80 MB and 120 MB
MAX_OUTPUT_POINTS = 100_000


def output_points(duration_s, output_step_s):
    """Output points of a run after t = 0: the multiples of the step up to its end."""
    return int(math.floor(duration_s / output_step_s + 1e-9))


def check_output_points(where, duration_s, output_step_s):
    """Refuse a run of more than :data:`MAX_OUTPUT_POINTS` output points; ``where`` names the
    file (and key) in the message."""
    n = output_points(duration_s, output_step_s)
    if n > MAX_OUTPUT_POINTS:
        raise DataError(f"{where}: {duration_s:g} s at output_step_s = {output_step_s:g} s is "
                        f"{n} output points, at most {MAX_OUTPUT_POINTS} (about 80 MB in "
                        "memory and 120 MB of CSV): raise output_step_s or shorten the run")
    return n


@dataclass(frozen=True)
class Phase:
    """One setpoint phase, of a simulated scenario and of a training scenario alike.
    ``speed_mps`` is None when the speed tracks V_y; ``until`` is ``"targets"`` (reached and
    held ``hold_s``, at most ``duration_s``) or ``"time"`` (``duration_s``). ``speed_scored``
    is read by the tuner's cost only (False: the protection sets the speed, its error is not
    scored). ``split``: a supervisory power split Phi_c [-] for the power plant (None: the
    deck's table). The rates [m/s, m/s^2, 1/s] move the setpoints from their values at the
    phase's start (a schedule's; 0 for a stepped phase)."""

    altitude_m: float
    speed_mps: float | None
    until: str = "targets"
    duration_s: float = math.inf
    altitude_tolerance_m: float = 10.0
    speed_tolerance_mps: float = 1.0
    hold_s: float = 0.0
    speed_scored: bool = True
    split: float | None = None
    altitude_rate_mps: float = 0.0
    speed_rate_mps2: float = 0.0
    split_rate_per_s: float = 0.0

    @property
    def track_vy(self):
        """True when the speed setpoint follows V_y(h, m)."""
        return self.speed_mps is None


@dataclass(frozen=True)
class Scenario:
    """A closed-loop scenario (see the module docstring)."""

    name: str
    description: str
    path: Path
    duration_s: float
    output_step_s: float
    speed_mps: float
    altitude_m: float
    mass_kg: float | None
    phases: tuple = field(default_factory=tuple)
    kerosene_kg: float | None = None
    hydrogen_kg: float | None = None
    schedule: bool = False  # the phases are a [schedule]'s output steps (schedule_phases)


# the keys of a scenario file, by table (the loader checks them; the docs list them)
SCENARIO_KEYS = ("name", "description", "duration_s", "output_step_s", "initial", "phase",
                 "schedule")
INITIAL_KEYS = ("speed_mps", "altitude_m", "mass_kg", "kerosene_kg", "hydrogen_kg")
TARGET_KEYS = ("altitude_tolerance_m", "speed_tolerance_mps", "hold_s")  # until = "targets"
PHASE_KEYS = ("altitude_m", "speed_mps", "speed", "until", "duration_s", *TARGET_KEYS)
SCHEDULE_RANGES = {"time_s": (0.0, MAX_DURATION_S, "s"), "altitude_m": (-500.0, 15000.0, "m"),
                   "speed_mps": (20.0, 300.0, "m/s"), "split": (0.0, 1.0, "-")}


def _phase(path, i, raw):
    where = f"phase {i + 1}"
    tf.check_keys(path, where, raw, PHASE_KEYS, ("altitude_m",))
    alt = tf.check_number(path, f"{where} altitude_m", raw["altitude_m"], -500.0, 15000.0, "m")
    if ("speed_mps" in raw) == ("speed" in raw):
        raise DataError(f"{path}: {where}: give either speed_mps or speed = \"V_y\"")
    if "speed" in raw:
        if raw["speed"] != "V_y":
            raise DataError(f"{path}: {where} speed: {raw['speed']!r}, expected \"V_y\" (or "
                            "use speed_mps)")
        speed = None
    else:
        speed = tf.check_number(path, f"{where} speed_mps", raw["speed_mps"], 20.0, 300.0, "m/s")
    until = raw.get("until", "targets")
    if until not in ("targets", "time"):
        raise DataError(f"{path}: {where} until: {until!r}, expected \"targets\" or \"time\"")
    if until == "time" and "duration_s" not in raw:
        raise DataError(f"{path}: {where}: until = \"time\" needs duration_s")
    dur = (tf.check_number(path, f"{where} duration_s", raw["duration_s"], 0.0, MAX_DURATION_S, "s")
           if "duration_s" in raw else math.inf)
    if dur <= 0.0:  # it would last an output step all the same
        raise DataError(f"{path}: {where} duration_s: expected a positive duration [s]")
    if until == "time":  # the targets' keys end a targets phase only
        unused = [k for k in TARGET_KEYS if k in raw]
        if unused:
            raise DataError(f"{path}: {where} {unused[0]}: a phase with until = \"time\" ends "
                            "after duration_s and has no targets; drop it or use until = "
                            "\"targets\"")
    return Phase(
        altitude_m=alt, speed_mps=speed, until=until, duration_s=dur,
        altitude_tolerance_m=tf.check_number(path, f"{where} altitude_tolerance_m",
                                          raw.get("altitude_tolerance_m", 10.0), 0.01, 1000.0, "m"),
        speed_tolerance_mps=tf.check_number(path, f"{where} speed_tolerance_mps",
                                         raw.get("speed_tolerance_mps", 1.0), 0.001, 50.0, "m/s"),
        hold_s=tf.check_number(path, f"{where} hold_s", raw.get("hold_s", 0.0), 0.0, MAX_DURATION_S,
                            "s"))


def schedule_phases(times, altitudes, speeds, duration_s, output_step_s, splits=None):
    """The phases of a setpoint schedule: one per output step, each starting at the series'
    values (linear between the points) at its start and moving at the rates that reach their
    values at its end, so the setpoints are continuous in time, the last step's too (its
    phase lasts to the run's end, ``duration_s``, where it reaches the series' values).
    ``splits``: the optional supervisory power split Phi_c [-] at ``times``."""
    n = output_points(duration_s, output_step_s)
    edges = np.arange(n + 1) * output_step_s
    h = np.interp(edges, times, altitudes)
    v = np.interp(edges, times, speeds)
    phi = None if splits is None else np.interp(edges, times, splits)

    def rates(a):  # per output step
        return np.diff(a) / output_step_s

    rh, rv = rates(h), rates(v)
    rp = np.zeros(n) if phi is None else rates(phi)
    phases = []
    for i in range(n):
        last = i == n - 1
        phases.append(Phase(
            altitude_m=float(h[i]), speed_mps=float(v[i]),
            until="targets" if last else "time",
            duration_s=math.inf if last else output_step_s,
            split=None if phi is None else float(phi[i]),
            altitude_rate_mps=float(rh[i]), speed_rate_mps2=float(rv[i]),
            split_rate_per_s=float(rp[i])))
    return tuple(phases)


def _schedule(path, raw, duration, dt):
    tf.check_keys(path, "[schedule]", raw, tuple(SCHEDULE_RANGES),
                  ("time_s", "altitude_m", "speed_mps"))
    series = {}
    for key, (lo, hi, unit) in SCHEDULE_RANGES.items():
        if key not in raw:
            continue
        vals = raw[key]
        if not isinstance(vals, list) or len(vals) < 2:
            raise DataError(f"{path}: [schedule] {key}: expected a list of at least two numbers")
        series[key] = [tf.check_number(path, f"[schedule] {key}[{i}]", v, lo, hi, unit)
                       for i, v in enumerate(vals)]
    t = series["time_s"]
    if len({len(v) for v in series.values()}) != 1:
        raise DataError(f"{path}: [schedule]: time_s, altitude_m, speed_mps (and split) differ "
                        "in length")
    if t[0] != 0.0 or any(b <= a for a, b in zip(t, t[1:], strict=False)):
        raise DataError(f"{path}: [schedule] time_s: expected increasing times from 0 s")
    if t[-1] < duration - 1e-9:
        raise DataError(f"{path}: [schedule] time_s ends at {t[-1]:g} s, before duration_s "
                        f"{duration:g} s")
    return schedule_phases(t, series["altitude_m"], series["speed_mps"], duration, dt,
                           series.get("split"))


def load_scenario(name_or_path):
    """A :class:`Scenario` from a shipped name (``mission``) or a ``.toml`` path."""
    path = tf.resolve(name_or_path, SCENARIO_DIR, "scenario")
    raw = tf.read_toml(path, "scenario file")
    tf.check_keys(path, "top level", raw, SCENARIO_KEYS, ("duration_s", "initial"))
    if ("phase" in raw) == ("schedule" in raw):
        raise DataError(f"{path}: give either [[phase]] tables or a [schedule] of setpoints")
    ini = raw["initial"]
    tf.check_keys(path, "[initial]", ini, INITIAL_KEYS, ("speed_mps", "altitude_m"))
    fuels = [k for k in ("kerosene_kg", "hydrogen_kg") if k in ini]
    if fuels and ("mass_kg" in ini or len(fuels) != 2):
        raise DataError(f"{path}: [initial]: give mass_kg, or kerosene_kg and hydrogen_kg "
                        "(the mass is then the zero-fuel mass plus the fuel)")
    phases = raw.get("phase", [None])
    if not isinstance(phases, list) or not phases:
        raise DataError(f"{path}: expected at least one [[phase]] table")
    dt = tf.check_number(path, "output_step_s", raw.get("output_step_s", 0.5), 0.01, 60.0, "s")
    duration = tf.check_number(path, "duration_s", raw["duration_s"], dt, MAX_DURATION_S, "s")
    check_output_points(f"{path}: duration_s", duration, dt)
    if "schedule" in raw:
        phases = _schedule(path, raw["schedule"], duration, dt)
    else:
        phases = tuple(_phase(path, i, p) for i, p in enumerate(phases))
    return Scenario(
        name=tf.data_name(path, raw),
        description=tf.check_text(path, "description", raw.get("description", "")),
        path=path,
        duration_s=duration,
        output_step_s=dt,
        speed_mps=tf.check_number(path, "[initial] speed_mps", ini["speed_mps"], 20.0, 300.0,
                                  "m/s"),
        altitude_m=tf.check_number(path, "[initial] altitude_m", ini["altitude_m"], -500.0, 15000.0,
                                "m"),
        mass_kg=(tf.check_number(path, "[initial] mass_kg", ini["mass_kg"], 100.0, 1e6, "kg")
                 if "mass_kg" in ini else None),
        kerosene_kg=(tf.check_number(path, "[initial] kerosene_kg", ini["kerosene_kg"], 0.0,
                                     1e5, "kg") if fuels else None),
        hydrogen_kg=(tf.check_number(path, "[initial] hydrogen_kg", ini["hydrogen_kg"], 0.0,
                                     1e5, "kg") if fuels else None),
        phases=phases, schedule="schedule" in raw)


def shipped_scenarios():
    """Names of the scenarios shipped with hera (sorted)."""
    return tf.shipped(SCENARIO_DIR)
