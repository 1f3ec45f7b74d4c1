"""Linearization at a trim point and longitudinal mode identification.

``linearize(ac, op)`` returns a ``control.StateSpace`` with the plant's eight states, the two
inputs and a set of outputs (V, alpha, gamma, h, theta, q, thrust, E_dot) with plain signal
names (``theta``, so ``find_state``, ``interconnect`` and name indexing work); the units are
beside them in the system's ``signal_units`` dict (also :func:`signal_units`). The Jacobians
are exact (CasADi algorithmic differentiation), built once per aircraft.

Modes are identified on the rigid-body block [u, w, q, theta, z_E]: the complex pair of
highest natural frequency is the short period, the one of lowest is the phugoid.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from hera_sym.core.caching import built_once
from hera_sym.model.plant import INPUT_NAMES, INPUT_UNITS, OUTPUT_UNITS, STATE_NAMES, STATE_UNITS

LIN_OUTPUTS = ("V", "alpha", "gamma", "h", "theta", "q", "thrust", "E_dot")
MODE_STATES = ("u", "w", "q", "theta", "z_E")
SHORT_PERIOD_MIN_WN = 0.5  # [rad/s] a lone oscillatory pair faster than this is the short period


@built_once
def jacobian_function(ac):
    """``J(x, u, p) -> (A, B, C, D)`` for ``LIN_OUTPUTS`` (built once)."""
    x, u, p = ac.x_sym, ac.u_sym, ac.p_sym
    y = ca.vertcat(*[ac.out_sym[k] for k in LIN_OUTPUTS])
    f = ac.xdot_sym
    return ca.Function(
        "jacobians", [x, u, p],
        [ca.jacobian(f, x), ca.jacobian(f, u), ca.jacobian(y, x), ca.jacobian(y, u)],
        ["x", "u", "p"], ["A", "B", "C", "D"])


def matrices(ac, x, u, p=None):
    """Numeric (A, B, C, D) at (x, u, p)."""
    p = ac.p_default if p is None else p
    return tuple(np.array(m) for m in jacobian_function(ac)(x, u, p))


def signal_units():
    """``{signal name: unit}`` for the states, inputs and outputs of :func:`linearize`."""
    units = dict(zip(STATE_NAMES, STATE_UNITS, strict=True))
    units.update(zip(INPUT_NAMES, INPUT_UNITS, strict=True))
    units.update({n: OUTPUT_UNITS[n] for n in LIN_OUTPUTS})
    return units


def linearize(ac, op):
    """``control.StateSpace`` of the plant linearized at the operating point ``op``.

    States, inputs and outputs carry plain names (``sys.find_state("theta")``); their units
    are in ``sys.signal_units`` ({name: unit}).
    """
    import control  # heavy import: python-control

    a, b, c, d = matrices(ac, op.x, op.u, op.p)
    sys = control.ss(a, b, c, d, states=list(STATE_NAMES), inputs=list(INPUT_NAMES),
                     outputs=list(LIN_OUTPUTS), name="hera_plant")
    sys.signal_units = signal_units()
    return sys


@dataclass
class Mode:
    """A longitudinal mode: eigenvalue, natural frequency [rad/s], damping ratio [-] and
    period [s] (inf for a real mode)."""

    name: str
    eigenvalue: complex
    wn_radps: float
    zeta: float
    period_s: float

    def as_dict(self):
        """JSON-friendly dict."""
        return {"name": self.name, "wn_radps": self.wn_radps, "zeta": self.zeta,
                "period_s": self.period_s, "real": self.eigenvalue.real,
                "imag": abs(self.eigenvalue.imag)}


def _mode(name, lam):
    wn = float(abs(lam))
    zeta = float(-lam.real / wn) if wn > 0 else 1.0
    period = float(2.0 * np.pi / abs(lam.imag)) if abs(lam.imag) > 1e-12 else float("inf")
    return Mode(name, complex(lam), wn, zeta, period)


def modes(a):
    """Short-period and phugoid modes from the full 8x8 state matrix ``a``.

    Returns a list ``[short_period, phugoid]``. If a pair has become real (an overdamped
    short period or a split phugoid), the two real roots of that group are reported as a
    mode with zeta >= 1 and an infinite period.
    """
    idx = [STATE_NAMES.index(s) for s in MODE_STATES]
    lam = np.linalg.eigvals(a[np.ix_(idx, idx)])
    cplx = sorted([v for v in lam if v.imag > 1e-9], key=abs)
    real = sorted([v for v in lam if abs(v.imag) <= 1e-9], key=abs)
    if len(cplx) >= 2:
        return [_mode("short_period", cplx[-1]), _mode("phugoid", cplx[0])]
    if len(cplx) == 1:
        # one oscillatory pair: the short period if fast, else the phugoid
        # real[0] is the height mode (near zero): the phugoid is the next two real roots
        if abs(cplx[0]) > SHORT_PERIOD_MIN_WN:
            return [_mode("short_period", cplx[0]), _real_pair("phugoid", real[1], real[2])]
        return [_real_pair("short_period", real[-2], real[-1]), _mode("phugoid", cplx[0])]
    return [_real_pair("short_period", real[-2], real[-1]),
            _real_pair("phugoid", real[1], real[2])]


def _real_pair(name, l1, l2):
    """Mode of two real roots as the equivalent second-order system."""
    l1, l2 = float(np.real(l1)), float(np.real(l2))
    wn = float(np.sqrt(abs(l1 * l2)))
    zeta = float(-(l1 + l2) / (2.0 * wn)) if wn > 0 else 1.0
    return Mode(name, complex(min(l1, l2), 0.0), wn, zeta, float("inf"))
