"""Shared fixtures: the bundled aircraft (built once per session) and a few flight points.

The suite sends SIGINT to itself and to the commands it starts. A shell without job control
starts background commands with SIGINT ignored, and Python then installs no KeyboardInterrupt
handler (and its children inherit the ignore): the interrupt tests would test nothing. The
suite therefore restores Python's own handler when it finds SIGINT ignored (the commands it
starts then begin with the default disposition, as from a terminal)."""

from __future__ import annotations

import math
import signal

import numpy as np
import pytest

from hera_sym import Aircraft
from hera_sym.analysis.trim import trim

if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def ac():
    """The bundled UERA aircraft (tables/uera), built once for the whole session."""
    return Aircraft.load()


@pytest.fixture(scope="session")
def cruise_op(ac):
    """Level cruise at 140 m/s, 6000 m, 26 000 kg."""
    return trim(ac, speed=140.0, altitude=6000.0, mass=26000.0)


@pytest.fixture(scope="session")
def climb_op(ac):
    """A 2 deg climb at 120 m/s, 3000 m, 26 000 kg."""
    return trim(ac, speed=120.0, altitude=3000.0, mass=26000.0, gamma=math.radians(2.0))


@pytest.fixture(scope="session")
def generic_point(ac):
    """A non-equilibrium state with q != 0 and alpha-dot != 0, inside every table, and
    non-default design parameters (so that each parameter must be wired through).

    Returns (x, u, p) as float arrays.
    """
    x = np.array([112.0, 9.5, 0.035, 1234.5, -2600.0, 0.11, 2500.0, 310.0])
    u = np.array([math.radians(-3.0), 0.55])
    p = np.array([21800.0, 66.5, 1.03, 0.96, 1.07])
    return x, u, p
