"""Where the closed loop actually rests: its own equilibrium at a grid point and the poles
there, beside the poles at the bumpless trim start.

A trim start holds the aircraft's trim with every command equal to it, but it need not be an
equilibrium of the closed loop: where a protection tail is active (near V_min or V_max, the
tanh sigmoids never vanish) or the altitude floor lifts the setpoint (h_c < 100 m), the loop
moves on to a state of its own. :func:`rest_state` flies the loop from the start with the
setpoints held until it has settled, then polishes the state with the closed loop's
equilibrium rootfinder (:meth:`hera_sym.control.closed_loop.ClosedLoop.equilibrium`), the
drifting states (x_E, the fuel) kept at the start's. :func:`grid_poles` does it at every
designed point of a gain set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hera_sym.analysis.trim import trim
from hera_sym.control.closed_loop import CL_STATES, POLE_EXCLUDED, SETPOINTS
from hera_sym.sim.scenarios import Phase, Scenario

HOLD_S = 1200.0  # [s] flown with the setpoints held before the state is polished
MOVED_SPEED_MPS = 0.01  # an equilibrium this far from the start's speed has moved [m/s]
MOVED_ALTITUDE_M = 0.01  # ... or this far from its altitude [m]


@dataclass
class RestPoint:
    """A grid point's start and rest state.

    Attributes
    ----------
    speed_mps, altitude_m : the grid point (the trim and the setpoints held)
    start_poles, rest_poles : closed-loop eigenvalues [1/s] at the trim start and at rest
    rest_speed_mps, rest_altitude_m : where the loop rests
    moved : True when the rest state is not the start (see :data:`MOVED_SPEED_MPS`)
    """

    speed_mps: float
    altitude_m: float
    start_poles: np.ndarray
    rest_poles: np.ndarray
    rest_speed_mps: float
    rest_altitude_m: float
    moved: bool


def rest_state(sim, op, c):
    """``(x_start, x_rest)``: the bumpless start at the trim ``op`` and the closed loop's
    equilibrium with the setpoints holding the trim (see the module docstring)."""
    cl = sim.cl
    x0 = cl.initial_state(op, c)
    r = SETPOINTS.pack({"h_c": op.altitude, "V_c": op.speed})
    sc = Scenario(name="rest", description="", path=None, duration_s=HOLD_S,
                  output_step_s=HOLD_S / 20, speed_mps=op.speed, altitude_m=op.altitude,
                  mass_kg=None, phases=(Phase(altitude_m=op.altitude, speed_mps=op.speed),))
    res = sim.run(sc, c, p=op.p, x0=x0)
    guess = np.array(res.x[-1] if not res.error else x0, float)
    drift = CL_STATES.indices(POLE_EXCLUDED)
    guess[drift] = x0[drift]  # the equilibrium at the grid point's mass
    return x0, cl.equilibrium(guess, r, c, op.p)


def grid_poles(sim, gain_set, c=None):
    """A :class:`RestPoint` per designed point of ``gain_set``
    (:func:`hera_sym.control.gain_schedule.load_gain_set`), at its design mass."""
    c = sim.controller() if c is None else c
    out = []
    for i, v in enumerate(gain_set.speeds_mps):
        for j, h in enumerate(gain_set.altitudes_m):
            if gain_set.status[i, j] != "designed":
                continue
            op = trim(sim.cl.aircraft, speed=float(v), altitude=float(h), mass=gain_set.mass_kg)
            x0, xr = rest_state(sim, op, c)
            r = SETPOINTS.pack({"h_c": float(h), "V_c": float(v)})
            xv = CL_STATES.view(xr)
            vr, hr = float(np.hypot(xv.u, xv.w)), -float(xv.z_E)
            out.append(RestPoint(
                speed_mps=float(v), altitude_m=float(h),
                start_poles=sim.cl.poles(x0, r, c, op.p), rest_poles=sim.cl.poles(xr, r, c, op.p),
                rest_speed_mps=vr, rest_altitude_m=hr,
                moved=abs(vr - v) > MOVED_SPEED_MPS or abs(hr - h) > MOVED_ALTITUDE_M))
    return out
