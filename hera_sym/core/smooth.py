"""Smooth (C-infinity) replacements for max, min, clip, switches and abs(x).

These are the only limiting operations used in the plant's table queries and in the closed
loop: no ``if_else``, ``fmin``/``fmax``, ``fabs``, ``sign`` or comparisons. They accept floats
and CasADi SX/MX expressions alike.

The ramp is a softplus, ``w log(1 + exp(x/w))``, written so that it cannot overflow::

    ramp(x, w) = x/2 + s/2 + w log1p(exp(-s/w)),   s = hypot(x, eps),  eps = EPS_FRACTION w

For abs(x) >> eps, s = abs(x) and this *is* the softplus
(``max(x, 0) + w log(1 + exp(-abs(x)/w))``); its derivative is the logistic function of x/w
exactly, so the function is analytic: eps only keeps the derivative of s defined at x = 0 and
never sets a length scale. Properties:

* error against max(x, 0): ``w ln 2`` at x = 0, ``w exp(-abs(x)/w)`` in the tails (below
  rounding once abs(x) > 37 w), plus ``eps^2/(4abs(x))`` = 2.5e-13 w^2/abs(x) from eps, far below
  rounding of x;
* monotone, convex, ramp(x) >= max(x, 0);
* finite with correct derivatives for every finite x (``hypot`` does not overflow, the
  exponential only sees -s/w <= 0): ramp(1e308) = 1e308 with slope 1, ramp(-1e308) = 0 with
  slope 0.

``smooth_clip`` is written in a form without cancellation, so it stays inside [lo, hi] even
for abs(x) near the largest double; ``smooth_min``/``smooth_max`` are exact to rounding of their
arguments' magnitude (``smooth_min(1e308, 5)`` is 0 within an ulp of 1e308, not 5).
"""

import casadi as ca

EPS_FRACTION = 1e-6  # eps / width of the inner hypot (see the module docstring)


def _s(x, width):
    """C-infinity abs(x) for the ramp: hypot(x, eps) (overflow-safe)."""
    return ca.hypot(x, EPS_FRACTION * width)


def _tail(s, width):
    """``w log(1 + exp(-s/w))`` for s >= 0: the softplus excess over max(x, 0)."""
    return width * ca.log1p(ca.exp(-s / width))


def ramp(x, width):
    """Smooth max(x, 0): a softplus of width ``width`` (same unit as x).

    ``w ln 2`` at x = 0, ``w exp(-abs(x)/w)`` away from it (exact to rounding beyond 37 w);
    finite with correct derivatives for any finite x.
    """
    s = _s(x, width)
    return 0.5 * x + 0.5 * s + _tail(s, width)


def smooth_max(a, b, width):
    """Smooth max(a, b) with transition width ``width`` (same unit as a and b); exceeds the
    larger argument by ``w ln 2`` where a = b and by ``w exp(-abs(a - b)/w)`` elsewhere."""
    return b + ramp(a - b, width)


def smooth_min(a, b, width):
    """Smooth min(a, b) with transition width ``width``; lies ``w ln 2`` below where a = b
    and ``w exp(-abs(a - b)/w)`` below the smaller argument elsewhere."""
    return a - ramp(a - b, width)


def smooth_clip(x, lo, hi, width):
    """Smoothly clip x into the open interval (lo, hi); identity well inside it.

    Equal to ``lo + ramp(x - lo) - ramp(x - hi)``, evaluated without cancellation:
    monotone, tends to lo for x -> -inf and to hi for x -> +inf (also at abs(x) = 1e308), and
    exact to rounding of (hi - lo) once x is more than about 37 ``width`` inside; at an edge
    it reads ``w ln 2`` inside.
    """
    a = x - lo
    b = x - hi
    sa = _s(a, width)
    sb = _s(b, width)
    # ramp(a) - ramp(b) = (a - b)/2 + (sa - sb)/2 + tails, with sa - sb = (a - b)(a + b)/(sa + sb)
    # and a - b = hi - lo: no difference of large numbers is ever formed
    r = (0.5 * a + 0.5 * b) / (0.5 * sa + 0.5 * sb)
    return lo + 0.5 * (hi - lo) * (1.0 + r) + _tail(sa, width) - _tail(sb, width)


def step(x, width):
    """Smooth Heaviside step ``0.5 (1 + tanh(x/width))``: 0 for x << -width, 1 for
    x >> width; it equals the slope of ``ramp(x, width / 2)``."""
    return 0.5 * (1.0 + ca.tanh(x / width))


def smooth_abs(x, width):
    """Smooth abs(x) = ramp(x) + ramp(-x): ``2 w ln 2`` at zero, ``2 w exp(-abs(x)/w)`` above abs(x)
    elsewhere (exact to rounding beyond about 37 ``width``)."""
    s = _s(x, width)
    return s + 2.0 * _tail(s, width)
