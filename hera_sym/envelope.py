"""Flight-envelope boundaries solved on the model itself (numeric drivers).

``stall_speed`` is the 1-g stall speed: the smallest true airspeed at which the plant can be
trimmed in steady flight (alpha at C_L,max, with the elevator that trims there and the thrust
that the flight path needs), solved as an NLP over the trim equations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hera_sym import equilibrium as eq
from hera_sym.atmosphere import G0, density
from hera_sym.errors import TrimError


@dataclass
class StallPoint:
    """Stall speed V_S [m/s] with alpha [rad], elevator [rad], throttle [-] at the stall."""

    speed: float
    alpha: float
    elevator: float
    throttle: float
    altitude: float
    mass: float


def stall_speed(ac, altitude, mass, gamma=0.0, p=None):
    """1-g stall speed [m/s] at altitude [m], mass [kg] and flight-path angle gamma [rad]."""
    p = np.asarray(ac.p_default if p is None else p, float)
    solver = eq.stall_nlp(ac)
    tab = ac.dataset.tables["CL"]
    clmax = float(np.max(tab.values)) * p[2]
    v0 = math.sqrt(2.0 * mass * G0 / (float(density(altitude)) * p[1] * clmax))
    a_deg = float(tab.axes[0][int(np.argmax(np.max(tab.values, axis=1)))])
    de_min, de_max = ac.operating_limits()[2:4]
    m_ker, m_h2 = ac.fuel_split(mass, p[0])
    par = np.concatenate([[altitude, m_ker, m_h2, gamma], p])
    sol = solver(x0=[math.radians(a_deg) * 0.9, math.radians(-5.0), 0.3, v0 * 1.05], p=par,
                 lbx=[-0.2, de_min, 0.0, 20.0], ubx=[0.6, de_max, 1.0, 300.0], lbg=0, ubg=0)
    st = solver.stats()
    w = np.array(sol["x"]).ravel()
    if not st.get("success", False):
        raise TrimError(f"stall: stall-speed solve failed at {altitude:g} m, {mass:g} kg "
                        f"({st.get('return_status')})", "solver")
    return StallPoint(speed=float(w[3]), alpha=float(w[0]), elevator=float(w[1]),
                      throttle=float(w[2]), altitude=float(altitude), mass=float(mass))
