"""One grid point of the gain design: trim, envelope check, design plant, design and check.

:func:`design_record` is what :mod:`hera_gains.grid` runs at every (V, h) point of a grid and
:func:`check_record` what it (and :func:`hera_gains.schedule.check_between`, off the grid) runs to
check tabulated gains. Both work on one :class:`hera_sym.model.plant.Aircraft` and return plain,
JSON-ready data.
"""

from __future__ import annotations

import math
import time

import numpy as np

from hera_gains.design import design_point, verify
from hera_gains.plants import point_plant
from hera_gains.spec import STALL_SPEED_FACTOR
from hera_sym.analysis.linearize import modes
from hera_sym.analysis.trim import trim
from hera_sym.core.errors import TrimError


def complex_list(values):
    """``[[re, im], ...]`` of complex ``values``, sorted by real then imaginary part."""
    return [[float(np.real(v)), float(np.imag(v))] for v in
            sorted(np.atleast_1d(values), key=lambda z: (np.real(z), np.imag(z)))]


def finite_or_none(x):
    """``float(x)``, or None where it is not finite (JSON has no NaN)."""
    x = float(x)
    return x if math.isfinite(x) else None


def trim_record(op):
    """The trim part of a point record, from a :class:`hera_sym.analysis.trim.OperatingPoint`."""
    s = op.summary()
    keys = ("speed_mps", "altitude_m", "mass_kg", "alpha_deg", "theta_deg", "elevator_deg",
            "throttle", "thrust_n", "drag_n", "cas_mps", "mach", "lift_coefficient")
    rec = {k: s[k] for k in keys}
    rec["dynamic_pressure_pa"] = op.outputs["qbar"]
    rec["warnings"] = list(op.advisories) + list(op.warnings)  # V_MO/M_MO, data range
    return rec


def plant_record(plant):
    """The plant part of a point record, from a :class:`hera_gains.plants.PointPlant`: airframe
    pitch poles and zeros, modes, elevator power, thrust response, actuator lags, delay."""
    import control  # heavy import: python-control


    air = plant.airframe_pitch_tf()
    return {
        "airframe_theta_per_delta_e": {
            "poles": complex_list(np.linalg.eigvals(plant.a_air)),
            "zeros": complex_list(control.zeros(air)),
            "dc_gain": float(np.real(control.dcgain(air))),
        },
        "modes": [m.as_dict() for m in modes(plant.a_full)],
        "elevator_power_per_s2": plant.elevator_power,
        "thrust_per_delta_T": {"gain_n": plant.thrust_gain_n,
                               "poles": [[-1.0 / plant.power_time_constant_s, 0.0]],
                               "time_constant_s": plant.power_time_constant_s},
        "elevator_time_constant_s": plant.elevator_time_constant_s,
        "loop_delay_s": plant.delay_s,
    }


def level_trim(ac, speed, altitude, mass, p=None):
    """Level trim at (speed [m/s], altitude [m], mass [kg]) of the design parameters ``p``
    (default the dataset's); raises TrimError."""
    return trim(ac, speed=speed, altitude=altitude, mass=mass, p=p)


def design_record(ac, speed, altitude, mass, stall_speed, spec, p=None, start=None):
    """Trim, envelope check, plant and design of one grid point: the point's record (dict).

    Parameters
    ----------
    ac : hera_sym.model.plant.Aircraft
    speed, altitude, mass : the point [m/s], [m], [kg]
    stall_speed : 1-g stall speed at (altitude, mass) [m/s] (NaN: unknown, the trim decides)
    spec : hera_gains.spec.DesignSpec
    p : design parameters (``PARAMS`` order; default the dataset's)
    start : pitch gains (K_thetaP, K_thetaI, K_thetaD) to start the optimizer from (default:
        :meth:`hera_gains.design.PitchProblem.start`, scaled by the elevator's power)

    Returns
    -------
    dict
        ``status`` is ``designed`` (meets floor and target), ``failed`` (flyable, design
        misses; ``reason`` lists why) or ``outside`` (no level trim, or V < 1.1 V_S;
        ``reason``). ``design.time_s`` is the wall time of the design [s] (not written to
        ``records.json``, which holds no wall-clock data).
    """

    rec = {"speed_mps": float(speed), "altitude_m": float(altitude), "mass_kg": float(mass),
           "stall_speed_mps": finite_or_none(stall_speed), "status": None, "reason": ""}
    try:
        op = level_trim(ac, speed, altitude, mass, p)
    except TrimError as err:
        rec.update(status="outside", reason=f"no level trim ({err.limit}): {err}")
        return rec
    rec["trim"] = trim_record(op)
    plant = point_plant(ac, op, spec)
    rec["plant"] = plant_record(plant)
    vmin = STALL_SPEED_FACTOR * stall_speed
    if math.isfinite(vmin) and speed < vmin:
        rec.update(status="outside",
                   reason=f"below {STALL_SPEED_FACTOR:g} V_S: {speed:g} m/s < "
                          f"{vmin:.2f} m/s (V_S {stall_speed:.2f} m/s at {altitude:g} m)")
        return rec
    t0 = time.perf_counter()
    gains, info = design_point(plant, spec, start)
    check = verify(plant, gains, spec)
    brief = {k: v for k, v in check.items() if k != "closed_loop_poles"}
    rec["design"] = {"gains": gains.as_dict(), "cost": info["cost"],
                     "evaluations": info["evaluations"],
                     "time_s": time.perf_counter() - t0, "check": brief}
    if check["meets_floor"] and check["meets_target"]:
        rec["status"] = "designed"
    else:
        rec.update(status="failed", reason="design misses: " + "; ".join(check["failures"]))
    return rec


def check_record(ac, speed, altitude, mass, spec, gains, p=None):
    """python-control check (:func:`hera_gains.design.verify`) of ``gains``
    (:class:`hera_gains.plants.Gains`) at (speed [m/s], altitude [m], mass [kg]) of the design
    parameters ``p`` (default the dataset's); None if the point cannot be trimmed."""

    try:
        op = level_trim(ac, speed, altitude, mass, p)
    except TrimError:
        return None
    return verify(point_plant(ac, op, spec), gains, spec)
