"""Smooth (C-infinity) replacements for max, min, clip and switches.

These are the only limiting operations used in the plant's table queries and in the closed
loop: no ``if_else``, ``fmin``/``fmax``, ``fabs`` or ``sign``. They accept floats and CasADi
SX/MX expressions alike.
"""

import casadi as ca


def ramp(x, width):
    """Smooth max(x, 0): ``(x + sqrt(x^2 + width^2)) / 2``; error width/2 at x = 0."""
    return 0.5 * (x + ca.sqrt(x * x + width * width))


def smooth_max(a, b, width):
    """Smooth max(a, b) with transition width ``width`` (same unit as a and b)."""
    return b + ramp(a - b, width)


def smooth_min(a, b, width):
    """Smooth min(a, b) with transition width ``width``."""
    return a - ramp(a - b, width)


def smooth_clip(x, lo, hi, width):
    """Smoothly clip x into the open interval (lo, hi); identity well inside it.

    Monotone, tends to lo for x -> -inf and to hi for x -> +inf.
    """
    return lo + ramp(x - lo, width) - ramp(x - hi, width)


def step(x, width):
    """Smooth Heaviside step: 0 for x << -width, 1 for x >> width (tanh activation)."""
    return 0.5 * (1.0 + ca.tanh(x / width))


def smooth_abs(x, width):
    """Smooth |x|: ``sqrt(x^2 + width^2)``; error ``width`` at zero."""
    return ca.sqrt(x * x + width * width)
