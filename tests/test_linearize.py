"""Exact Jacobians against finite differences, and the linearized longitudinal modes."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from hera_sym.analysis.linearize import LIN_OUTPUTS, linearize, matrices, modes
from hera_sym.analysis.linearize import linearize as linearize_top
from hera_sym.analysis.trim import trim
from hera_sym.model.plant import INPUT_NAMES, STATE_NAMES

G = 9.80665
# central-difference step per state [u, w, q, x_E, z_E, theta, m_ker, m_H2] and input
X_STEP = np.array([1e-3, 1e-3, 1e-5, 1.0, 0.1, 1e-5, 0.1, 0.1])
U_STEP = np.array([1e-5, 1e-5])


def fd_jacobian(fun, z0, steps):
    """Central differences of the vector function ``fun`` at ``z0``, one column per entry."""
    cols = []
    for k, hk in enumerate(steps):
        zp = np.array(z0, float)
        zm = np.array(z0, float)
        zp[k] += hk
        zm[k] -= hk
        cols.append((fun(zp) - fun(zm)) / (2 * hk))
    return np.column_stack(cols)


def assert_jacobian_close(exact, approx, rtol=1e-5):
    """Entries agree to ``rtol`` of the larger of the entry and its row's magnitude."""
    row_scale = np.maximum(np.max(np.abs(exact), axis=1, keepdims=True), 1e-12)
    err = np.abs(exact - approx)
    assert np.all(err <= rtol * np.maximum(np.abs(exact), 1e-3 * row_scale) + 1e-12), \
        np.max(err / row_scale)


def _f(ac, p):
    return lambda x, u: np.array(ac.f(x, u, p)).ravel()


def _check_ab(ac, x, u, p):
    a, b, _, _ = matrices(ac, x, u, p)
    f = _f(ac, p)
    a_fd = fd_jacobian(lambda z: f(z, u), x, X_STEP)
    b_fd = fd_jacobian(lambda z: f(x, z), u, U_STEP)
    assert a.shape == (8, 8) and b.shape == (8, 2)
    assert_jacobian_close(a, a_fd)
    assert_jacobian_close(b, b_fd)
    return a, b


def test_jacobians_at_trim_point(ac, cruise_op):
    a, b = _check_ab(ac, cruise_op.x, cruise_op.u, cruise_op.p)
    # structure: x_E affects nothing; theta_dot = q; x_E_dot and z_E_dot depend on theta
    assert np.all(a[:, STATE_NAMES.index("x_E")] == 0.0)
    assert a[5, 2] == 1.0
    assert a[4, 5] == pytest.approx(-cruise_op.speed * math.cos(cruise_op.gamma), rel=1e-12)
    # elevator produces pitch acceleration, throttle forward acceleration
    assert abs(b[2, 0]) > 0.1 and b[0, 1] > 0.0


def test_jacobians_at_non_trim_state(ac, generic_point):
    x, u, p = generic_point
    xdot = np.array(ac.f(x, u, p)).ravel()
    assert np.linalg.norm(xdot[0:3]) > 0.1  # really not an equilibrium
    _check_ab(ac, x, u, p)


def test_output_jacobians(ac, climb_op):
    x, u, p = climb_op.x, climb_op.u, climb_op.p
    _, _, c, d = matrices(ac, x, u, p)

    def y(xx, uu):
        o = ac.outputs(x=xx, u=uu, p=p)
        return np.array([float(o[k]) for k in LIN_OUTPUTS])

    assert_jacobian_close(c, fd_jacobian(lambda z: y(z, u), x, X_STEP))
    assert_jacobian_close(d, fd_jacobian(lambda z: y(x, z), u, U_STEP))
    # V = sqrt(u^2 + w^2): dV/du = cos(alpha)
    assert c[LIN_OUTPUTS.index("V"), 0] == pytest.approx(math.cos(climb_op.alpha), rel=1e-12)


def test_linearize_returns_named_statespace(ac, cruise_op):
    sys = linearize(ac, cruise_op)
    assert isinstance(sys, control.StateSpace)
    assert sys.nstates == len(STATE_NAMES) and sys.ninputs == len(INPUT_NAMES)
    assert list(sys.state_labels) == list(STATE_NAMES)  # plain names, units beside them
    assert list(sys.input_labels) == list(INPUT_NAMES)
    assert list(sys.output_labels) == list(LIN_OUTPUTS)
    assert sys.signal_units["theta"] == "rad" and sys.signal_units["thrust"] == "N"
    assert set(sys.signal_units) == set(STATE_NAMES) | set(INPUT_NAMES) | set(LIN_OUTPUTS)
    # python-control finds the signals by name
    assert sys.find_state("theta") == STATE_NAMES.index("theta")
    assert sys.find_input("delta_T") == 1
    assert sys["theta", "delta_e"].D.shape == (1, 1)
    a = matrices(ac, cruise_op.x, cruise_op.u, cruise_op.p)[0]
    assert np.allclose(sys.A, a, rtol=0, atol=0)
    # the package-level wrapper is the same linearization
    assert np.array_equal(linearize_top(ac, cruise_op).A, sys.A)


CRUISE_POINTS = [(140.0, 6000.0, 26000.0), (120.0, 3000.0, 26000.0), (110.0, 1000.0, 27000.0)]


@pytest.mark.parametrize(("speed", "altitude", "mass"), CRUISE_POINTS)
def test_longitudinal_modes(ac, speed, altitude, mass):
    op = trim(ac, speed=speed, altitude=altitude, mass=mass)
    sys = linearize(ac, op)
    sp, ph = modes(np.asarray(sys.A))
    assert sp.name == "short_period" and ph.name == "phugoid"
    # both oscillatory and damped (stable); the short period much faster
    assert 0.0 < sp.zeta < 1.0 and 0.0 < ph.zeta < 1.0
    assert sp.eigenvalue.real < 0.0 and ph.eigenvalue.real < 0.0
    assert sp.wn_radps > 5.0 * ph.wn_radps
    assert sp.period_s < ph.period_s
    # Lanchester: phugoid period ~ pi sqrt(2) V / g
    lanchester = math.pi * math.sqrt(2.0) * speed / G
    assert ph.period_s == pytest.approx(lanchester, rel=0.30)
    # the reported numbers are eigenvalues of the rigid-body block [u, w, q, theta, z_E], and
    # (the fuel masses being only weakly coupled) nearly those of the full state matrix
    idx = [STATE_NAMES.index(s) for s in ("u", "w", "q", "theta", "z_E")]
    a = np.asarray(sys.A)
    eig_rigid = np.linalg.eigvals(a[np.ix_(idx, idx)])
    eig_full = np.linalg.eigvals(a)
    for m in (sp, ph):
        assert np.min(np.abs(eig_rigid - m.eigenvalue)) < 1e-9 * abs(m.eigenvalue)
        assert np.min(np.abs(eig_full - m.eigenvalue)) < 1e-3 * abs(m.eigenvalue)
        assert m.wn_radps == pytest.approx(abs(m.eigenvalue), rel=1e-12)
        assert m.period_s == pytest.approx(2 * math.pi / abs(m.eigenvalue.imag), rel=1e-12)


def test_mode_dict_for_json(ac, cruise_op):
    a = matrices(ac, cruise_op.x, cruise_op.u, cruise_op.p)[0]
    for m in modes(a):
        d = m.as_dict()
        assert {"name", "wn_radps", "zeta", "period_s"} <= set(d)
        assert all(isinstance(d[k], float) for k in ("wn_radps", "zeta", "period_s"))
