"""The TECS controller's parameters: names, units, admissible ranges, and their data file.

The parameters are declared here (name, unit, range, meaning); their default values live in
one data file, ``controller.toml`` of the dataset (``tables/uera/controller.toml``), each as
``{ value = ..., unit = "..." }``. A user's file (``hera-sym sim --controller FILE``) holds any
subset of the same keys and overrides the defaults. Angles may be written in ``deg`` where
the parameter is in ``rad``; every other unit must match. Every value is checked against its
range on load, so a slip (a gain in percent, an angle in degrees marked ``rad``) gets a
one-line error naming the file and the key.

The parameters enter the closed-loop function and the integrator as parameters: changing them
never rebuilds anything.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hera_sym.core import toml_files as tf
from hera_sym.core.errors import DataError
from hera_sym.core.signals import NamedVector, Signal
from hera_sym.core.toml_files import read_toml
from hera_sym.core.units import DEG

CONTROLLER_FILE = "controller.toml"

CONTROLLER = NamedVector("c", [
    # -- normalized commands generator (Eq. 22, Sect. 4.4) --------------------------------
    Signal("K", "1/s", description="commands generator gain (Eq. 22): (Vdot/g)_c = "
           "K (V_c - V) / g0, gamma_c = K (h_c - h) / V", lower=1e-4, upper=10.0),
    Signal("accel_command_limit", "-", description="limit of |(Vdot/g)_c| before the "
           "protection (a documented choice; the paper gives none)", lower=0.005, upper=1.0),
    Signal("gamma_c_min", "rad", description="lowest flight-path command (-5 deg, comfort)",
           lower=-0.5, upper=0.0),
    Signal("theta_c_min", "rad", description="lowest pitch command (-5 deg, comfort)",
           lower=-0.5, upper=0.0),
    Signal("theta_c_max", "rad", description="highest pitch command (15 deg, comfort)",
           lower=0.0, upper=0.6),
    Signal("descent_rate_max", "m/s", description="dynamic descent-rate limit far above the "
           "target altitude (Sect. 4.4)", lower=0.5, upper=50.0),
    Signal("descent_rate_min", "m/s", description="dynamic descent-rate limit at the target "
           "altitude", lower=0.5, upper=50.0),
    Signal("descent_limit_altitude", "m", description="altitude error over which the "
           "descent-rate limit shrinks from its maximum to its minimum (tanh)", lower=1.0,
           upper=5000.0),
    Signal("min_altitude", "m", description="floor of the altitude command", lower=-500.0,
           upper=5000.0),
    # -- airspeed protection (Eq. 23-25) ---------------------------------------------------
    Signal("k_V", "-", description="slope of the protection sigmoids (Eq. 24-25)",
           lower=0.01, upper=100.0),
    Signal("V_min_offset", "-", description="V~_min,offset (Eq. 24)", lower=-10.0,
           upper=20.0),
    Signal("V_max_offset", "-", description="V~_max,offset (Eq. 25)", lower=-10.0,
           upper=20.0),
    Signal("dV_min", "-", description="Delta V~_min (Eq. 24)", lower=1e-3, upper=1.0),
    Signal("dV_max", "-", description="Delta V~_max (Eq. 25)", lower=1e-3, upper=1.0),
    Signal("stall_recovery", "-", description="(Vdot/g)_SR, stall recovery (Eq. 23)",
           lower=0.0, upper=1.0),
    Signal("overspeed_recovery", "-", description="(Vdot/g)_OR, overspeed recovery (Eq. 23)",
           lower=0.0, upper=1.0),
    # -- TECS core (Eq. 20-21) --------------------------------------------------------------
    Signal("K_TP", "-", description="proportional TECS core gain on the measured energy "
           "rates; K_EP = K_TP", lower=0.0, upper=50.0),
    Signal("K_TI", "1/s", description="integral TECS core gain on the energy-rate errors; "
           "K_EI = K_TI", lower=1e-4, upper=50.0),
    # -- smoothing widths of the limits and activations (hera_sym.core.smooth) -------------------
    Signal("thrust_width", "N", description="width of the thrust-command saturation and "
           "of its activations", lower=1.0, upper=1e5),
    Signal("angle_width", "rad", description="width of the gamma_c and theta_c limits",
           lower=1e-5, upper=0.1),
    Signal("caa_width", "-", description="width of the CAA test gamma_c > E_dot / 2",
           lower=1e-5, upper=0.1),
    Signal("energy_rate_width", "-", description="width of the anti-windup direction "
           "tests on the energy-rate errors", lower=1e-6, upper=0.1),
    Signal("throttle_width", "-", description="width of the anti-windup activation of the "
           "throttle command at 0 and 1", lower=1e-5, upper=0.1),
    Signal("elevator_width", "rad", description="width of the anti-windup activation of "
           "the elevator command at its limits", lower=1e-5, upper=0.1),
])

_ANGLE_UNITS = {"rad": 1.0, "deg": DEG}
# the values of files read before, by (path, inode, size, modification time [ns], required):
# a run given no controller reads the dataset's file again, unchanged, at a tenth of a short
# run's time; an edit of the file (a new size or time) is read afresh
_READ = {}
_READ_MAX = 64


def _read_file(path, required):
    path = Path(path)
    try:
        st = path.stat()
    except OSError:
        key = None  # read_toml names the missing file
    else:
        key = (str(path), st.st_ino, st.st_size, st.st_mtime_ns, required)
        if key in _READ:
            return dict(_READ[key])
    values = _parse_file(path, required)
    if key is not None:
        if len(_READ) >= _READ_MAX:
            _READ.clear()
        _READ[key] = dict(values)
    return values


def _parse_file(path, required):
    raw = read_toml(path, "controller file")
    values = {}
    for key, entry in raw.items():
        if key not in CONTROLLER:
            raise DataError(f"{path}: unknown key '{key}', expected one of "
                            f"{', '.join(CONTROLLER.names)}")
        unit = CONTROLLER.unit(key)
        if not isinstance(entry, dict) or set(entry) != {"value", "unit"}:
            raise DataError(f"{path}: {key}: expected {{ value = ..., unit = \"{unit}\" }}")
        val, got = entry["value"], entry["unit"]
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
            raise DataError(f"{path}: {key}: value {val!r} is not a finite number")
        units = (unit, *(u for u in _ANGLE_UNITS if u != unit)) if unit == "rad" else (unit,)
        got = tf.check_choice(path, f"{key} unit", got, units)
        scale = _ANGLE_UNITS[got] if unit == "rad" else 1.0
        v = float(val) * scale
        sig = CONTROLLER.signal(key)
        if not sig.lower <= v <= sig.upper:
            raise DataError(f"{path}: {key}: {v:g} {unit} is outside the plausible range "
                            f"[{sig.lower:g}, {sig.upper:g}] {unit}")
        values[key] = v
    if required:
        missing = [n for n in CONTROLLER.names if n not in values]
        if missing:
            raise DataError(f"{path}: missing key '{missing[0]}'")
    return values


def read_controller_file(path):
    """The values {name: SI float} of the controller file ``path`` (any subset of the keys of
    :data:`CONTROLLER`, each checked as :func:`load_controller` checks it). Raises
    :class:`~hera_sym.core.errors.DataError` naming the file and the key."""
    return _read_file(path, required=False)


def default_controller_file(dataset_path):
    """The defaults file of a dataset folder: ``<dataset>/controller.toml``."""
    return Path(dataset_path) / CONTROLLER_FILE


def load_controller(dataset_path, user_file=None):
    """Controller parameters as a float array in the order of :data:`CONTROLLER`.

    Parameters
    ----------
    dataset_path : folder holding ``controller.toml`` (every key required)
    user_file : optional TOML file with any subset of the keys, overriding the defaults
    """
    values = _read_file(default_controller_file(dataset_path), required=True)
    where = default_controller_file(dataset_path)
    if user_file is not None:
        values.update(_read_file(user_file, required=False))
        where = f"{user_file} (over {where})"
    _check_pairs(where, values)
    return CONTROLLER.pack(values)


# limits that must stay apart: (lower, upper, the smoothing width both are blended over)
LIMIT_PAIRS = (("theta_c_min", "theta_c_max", "angle_width"),
               ("descent_rate_min", "descent_rate_max", None))


def _check_pairs(where, values):
    """Refuse a lower limit that is not below its upper one (a pitch window narrower than
    four smoothing widths leaves the smooth clip without a linear part: NaN or no command)."""
    for lo, hi, width in LIMIT_PAIRS:
        gap = 4.0 * values[width] if width else 0.0
        if not values[hi] - values[lo] >= gap:
            need = f" by at least 4 {width} = {gap:g} {CONTROLLER.unit(lo)}" if width else ""
            raise DataError(f"{where}: {lo} = {values[lo]:g} and {hi} = {values[hi]:g} "
                            f"{CONTROLLER.unit(lo)}: {hi} must exceed {lo}{need}")


def write_controller(path, values, header=""):
    """Write ``values`` (array in :data:`CONTROLLER` order or {name: float}) as a controller
    file that :func:`load_controller` reads (every key, SI units)."""
    arr = CONTROLLER.pack(values) if isinstance(values, dict) else np.asarray(values, float)
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    for sig, v in zip(CONTROLLER.signals, arr, strict=True):
        lines.append(f'{sig.name} = {{ value = {float(v)!r}, unit = "{sig.unit}" }}')
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return Path(path)
