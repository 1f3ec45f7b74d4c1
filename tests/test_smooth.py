"""Smooth saturation: exact away from the corners, finite everywhere, correct derivatives."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from graph_check import nonsmooth_operations

from hera_sym.core.smooth import ramp, smooth_abs, smooth_clip, smooth_max, smooth_min, step

HUGE = (1e308, -1e308, 1.7e308, -1.7e308)


def _fun(builder):
    x = ca.SX.sym("x")
    e = builder(x)
    return ca.Function("f", [x], [e, ca.jacobian(e, x), ca.hessian(e, x)[0]])


def _eval(fun, v):
    return [float(q) for q in fun(v)]


def softplus(x, w):
    return max(x, 0.0) + w * math.log1p(math.exp(-abs(x) / w))


def logistic(z):
    return 0.5 * (1.0 + math.tanh(0.5 * z))


@pytest.mark.parametrize("w", [1e-3, 1.0, 1000.0])
def test_ramp_is_the_softplus_with_its_derivatives(w):
    fun = _fun(lambda x: ramp(x, w))
    for z in np.linspace(-8.0, 8.0, 33):
        v, d, dd = _eval(fun, z * w)
        sig = logistic(z)
        assert v == pytest.approx(softplus(z * w, w), rel=1e-12, abs=1e-12 * w)
        assert d == pytest.approx(sig, rel=1e-9, abs=1e-12)
        assert dd * w == pytest.approx(sig * (1.0 - sig), rel=1e-6, abs=1e-12)
    assert _eval(fun, 0.0)[0] == pytest.approx(w * math.log(2.0), rel=1e-9)


def test_ramp_is_exact_to_rounding_away_from_the_corner():
    w = 2.0
    for x in (40 * w, 100 * w, 1e6, 12345.678):
        assert float(ramp(x, w)) == pytest.approx(x, rel=3e-16)
        assert float(ramp(-x, w)) < 1e-15 * x


@pytest.mark.parametrize(
    "builder",
    [lambda x: ramp(x, 0.1), lambda x: smooth_abs(x, 0.1), lambda x: smooth_max(x, 3.0, 0.1),
     lambda x: smooth_min(x, 3.0, 0.1), lambda x: smooth_clip(x, -1.0, 2.0, 0.01),
     lambda x: step(x, 0.2)],
    ids=["ramp", "abs", "max", "min", "clip", "step"],
)
def test_finite_with_correct_slopes_for_huge_inputs(builder):
    fun = _fun(builder)
    for v in HUGE:
        vals = _eval(fun, v)
        assert all(math.isfinite(q) for q in vals), (v, vals)
    assert nonsmooth_operations(fun) == []


def test_huge_input_values():
    assert float(ramp(1e308, 1.0)) == 1e308 and float(ramp(-1e308, 1.0)) == 0.0
    assert float(smooth_abs(-1.7e308, 1.0)) == 1.7e308
    assert float(smooth_max(1e308, 3.0, 0.1)) == 1e308
    assert float(smooth_max(-1e308, 3.0, 0.1)) == 3.0
    assert float(smooth_min(-1e308, 3.0, 0.1)) == -1e308
    # the clip stays inside its interval and reaches its edges exactly
    assert float(smooth_clip(1e308, -1.0, 2.0, 0.01)) == 2.0
    assert float(smooth_clip(-1.7e308, -1.0, 2.0, 0.01)) == -1.0
    fun = _fun(lambda x: smooth_clip(x, -1.0, 2.0, 0.01))
    assert _eval(fun, 1e308)[1] == 0.0 and _eval(fun, -1e308)[1] == 0.0
    assert _eval(_fun(lambda x: ramp(x, 1.0)), 1e308)[1] == 1.0


def test_clip_identity_inside_and_bounds():
    lo, hi, w = -0.1, 1.2, 0.0026  # the throttle axis of the Phi table
    fun = _fun(lambda x: smooth_clip(x, lo, hi, w))
    for x in (0.0, 0.05, 0.5, 1.0, 1.1):  # more than 37 w inside
        v, d, _ = _eval(fun, x)
        assert v == pytest.approx(x, abs=4e-16 * (hi - lo))
        assert d == pytest.approx(1.0, abs=1e-13)
    assert _eval(fun, hi)[0] == pytest.approx(hi - w * math.log(2.0), rel=1e-12)
    assert _eval(fun, lo)[0] == pytest.approx(lo + w * math.log(2.0), rel=1e-9)
    xs = np.linspace(-1.0, 2.0, 3001)
    vals = np.array([_eval(fun, x)[0] for x in xs])
    assert np.all(np.diff(vals) >= -1e-15)  # monotone to rounding
    assert np.all((vals >= lo) & (vals <= hi))  # reaches the edges only by rounding
    # the old algebraic clip moved an interior query by about w^2/(4 d); this one does not
    d = 0.1
    assert abs(_eval(fun, lo + d)[0] - (lo + d)) < 1e-15
    assert w * w / (4 * d) > 1e-5


def test_min_max_abs_exact_away_from_the_corner():
    assert float(smooth_max(5.0, 1.0, 0.1)) == 5.0
    assert float(smooth_min(5.0, 1.0, 0.1)) == pytest.approx(1.0, abs=1e-15)
    assert float(smooth_abs(-7.0, 0.1)) == pytest.approx(7.0, rel=3e-16)
    # at the corner: the documented offsets
    assert float(smooth_max(2.0, 2.0, 0.1)) == pytest.approx(2.0 + 0.1 * math.log(2.0))
    assert float(smooth_min(2.0, 2.0, 0.1)) == pytest.approx(2.0 - 0.1 * math.log(2.0))
    assert float(smooth_abs(0.0, 0.1)) == pytest.approx(0.2 * math.log(2.0))
    # bounds: max above both, min below both, abs above |x|
    for a, b in [(1.0, 1.05), (-3.0, -3.2), (0.0, 0.0)]:
        assert float(smooth_max(a, b, 0.1)) >= max(a, b)
        assert float(smooth_min(a, b, 0.1)) <= min(a, b)
        assert float(smooth_abs(a - b, 0.1)) >= abs(a - b)


def test_step_is_the_slope_of_the_ramp():
    fun = _fun(lambda x: ramp(x, 0.25))
    for x in (-1.0, -0.1, 0.0, 0.3, 2.0):
        assert float(step(x, 0.5)) == pytest.approx(_eval(fun, x)[1], rel=1e-9, abs=1e-15)


def test_mx_and_sx_agree():
    xs = ca.SX.sym("x")
    xm = ca.MX.sym("x")
    fs = ca.Function("s", [xs], [smooth_clip(xs, 0.0, 1.0, 0.01) + smooth_abs(xs, 0.1)])
    fm = ca.Function("m", [xm], [smooth_clip(xm, 0.0, 1.0, 0.01) + smooth_abs(xm, 0.1)])
    for v in (-3.0, 0.0, 0.4, 1.0, 7.0):
        assert float(fs(v)) == pytest.approx(float(fm(v)), rel=1e-15)
