"""Symbolic equilibrium problems: trim residuals, rootfinders and the envelope NLP.

Everything here builds CasADi objects once per aircraft (cached on ``Aircraft._cache``);
the numeric drivers live in :mod:`hera_sym.trim` and :mod:`hera_sym.envelope`.

Trim variables are ``z = [alpha [rad], delta_e [rad], delta_T [-], gamma [rad], V [m/s]]``;
a trim *variant* fixes two of (delta_T, gamma, V) and solves the three force and moment
equations (u_dot = w_dot = q_dot = 0 at q = 0) for the other three.
"""

from __future__ import annotations

import casadi as ca

from hera_sym.plant import INPUTS, PARAMS, STATES
from hera_sym.signals import NamedVector, Signal

Z_NAMES = ("alpha", "delta_e", "delta_T", "gamma", "V")
# variant -> names of the fixed trim variables (the other three are solved for)
VARIANTS = {
    "speed": ("gamma", "V"),  # given V and gamma: alpha, delta_e, delta_T
    "throttle": ("delta_T", "V"),  # given V and delta_T: alpha, delta_e, gamma
    "free_speed": ("delta_T", "gamma"),  # given gamma and delta_T: alpha, delta_e, V
}
Z_UNITS = {"alpha": "rad", "delta_e": "rad", "delta_T": "-", "gamma": "rad", "V": "m/s"}
# operating-point parameters after the two fixed trim values (see op_vector)
OP_SIGNALS = (Signal("altitude", "m"), Signal("m_ker", "kg"), Signal("m_H2", "kg"))
N_OP = len(OP_SIGNALS)
NEWTON_OPTS = {"abstol": 1e-11, "max_iter": 30, "error_on_fail": False}


def op_vector(variant):
    """The operating-point parameter vector ``P`` of a trim variant (a NamedVector): the two
    fixed trim values (``VARIANTS[variant]``), altitude [m], the fuel masses [kg], then the
    plant's design parameters."""
    fixed = [Signal(n, Z_UNITS[n]) for n in VARIANTS[variant]]
    return NamedVector("P", fixed + list(OP_SIGNALS) + list(PARAMS.signals))


def state_from_trim(z, h, m_ker, m_h2):
    """State vector x and input u (CasADi or numeric) of the trim variables z."""
    zz = dict(zip(Z_NAMES, (z[i] for i in range(len(Z_NAMES))), strict=True))
    v, alpha = zz["V"], zz["alpha"]
    x = STATES.vertcat({"u": v * ca.cos(alpha), "w": v * ca.sin(alpha), "q": 0.0, "x_E": 0.0,
                        "z_E": -h, "theta": alpha + zz["gamma"], "m_ker": m_ker,
                        "m_H2": m_h2})
    u = INPUTS.vertcat({"delta_e": zz["delta_e"], "delta_T": zz["delta_T"]})
    return x, u


def _unpack_op(variant, pp):
    """(fixed values, altitude, m_ker, m_H2, design parameters) of a symbolic ``P``."""
    ps = op_vector(variant).unpack(pp)
    fixed = [ps[n] for n in VARIANTS[variant]]
    p = PARAMS.vertcat({k: ps[k] for k in PARAMS.names})
    return fixed, ps["altitude"], ps["m_ker"], ps["m_H2"], p


def trim_residual(ac, z, h, m_ker, m_h2, p):
    """Force and moment residual [u_dot, w_dot [m/s^2], q_dot [rad/s^2]] at the trim z."""
    x, u = state_from_trim(z, h, m_ker, m_h2)
    return ac.f(x, u, p)[0:3]


def _split(variant):
    fixed = VARIANTS[variant]
    free = tuple(n for n in Z_NAMES if n not in fixed)
    return free, fixed


def assemble_z(variant, zfree, fixed_vals):
    """Full z (list of 5 expressions) from the free unknowns and the fixed values."""
    free, fixed = _split(variant)
    parts = {}
    for i, n in enumerate(free):
        parts[n] = zfree[i]
    for i, n in enumerate(fixed):
        parts[n] = fixed_vals[i]
    return [parts[n] for n in Z_NAMES]


def residual_function(ac, variant):
    """``R(zfree[3], P) -> residual[3]`` with ``P`` the :func:`op_vector` of the variant."""
    key = ("residual", variant)
    if key not in ac._cache:
        zf = ca.SX.sym("zfree", 3)
        pp = op_vector(variant).sym()
        fixed, h, m_ker, m_h2, p = _unpack_op(variant, pp)
        z = assemble_z(variant, ca.vertsplit(zf), fixed)
        r = trim_residual(ac, z, h, m_ker, m_h2, p)
        ac._cache[key] = ca.Function(f"trim_residual_{variant}", [zf, pp], [r],
                                     ["zfree", "P"], ["r"])
    return ac._cache[key]


def post_function(ac, variant):
    """``post(zfree, P) -> (x, u, r, y, q)``: state, input, residual, every plant output (in
    ``ac.output_names`` order) and the raw table queries at a trim solution, in one call."""
    key = ("post", variant)
    if key not in ac._cache:
        zf = ca.SX.sym("zfree", 3)
        pp = op_vector(variant).sym()
        fixed, h, m_ker, m_h2, p = _unpack_op(variant, pp)
        z = assemble_z(variant, ca.vertsplit(zf), fixed)
        x, u = state_from_trim(z, h, m_ker, m_h2)
        y = ca.vertcat(*ac.outputs(x, u, p))
        ac._cache[key] = ca.Function(
            f"trim_post_{variant}", [zf, pp],
            [x, u, ac.f(x, u, p)[0:3], y, ac.queries(x, u, p)],
            ["zfree", "P"], ["x", "u", "r", "y", "q"])
    return ac._cache[key]


def rootfinder(ac, variant):
    """Newton rootfinder ``G(zfree0, P) -> zfree`` for a trim variant (built once)."""
    key = ("rootfinder", variant)
    if key not in ac._cache:
        ac._cache[key] = ca.rootfinder(f"trim_{variant}", "fast_newton",
                                       residual_function(ac, variant), NEWTON_OPTS)
    return ac._cache[key]


def rootfinder_map(ac, variant, n):
    """The rootfinder mapped over ``n`` points (built once per size)."""
    key = ("rootfinder_map", variant, n)
    if key not in ac._cache:
        ac._cache[key] = rootfinder(ac, variant).map(n, "thread", 2)
    return ac._cache[key]


def residual_map(ac, variant, n):
    """The residual function mapped over ``n`` points (built once per size)."""
    key = ("residual_map", variant, n)
    if key not in ac._cache:
        ac._cache[key] = residual_function(ac, variant).map(n)
    return ac._cache[key]


def sensitivity_function(ac, variant):
    """``S(zfree0, P) -> (zfree, d zfree / d P)`` by the implicit function theorem."""
    key = ("sensitivity", variant)
    if key not in ac._cache:
        g = rootfinder(ac, variant)
        z0 = ca.MX.sym("z0", 3)
        pp = ca.MX.sym("P", g.size1_in(1))
        zs = g(z0, pp)
        ac._cache[key] = ca.Function(f"trim_sens_{variant}", [z0, pp],
                                     [zs, ca.jacobian(zs, pp)], ["zfree0", "P"],
                                     ["zfree", "dzfree_dP"])
    return ac._cache[key]


# -- envelope NLP ------------------------------------------------------------------------
# One NLP serves every envelope boundary. Scaled variables
#   w = [alpha [rad], delta_e [rad], delta_T [-], gamma [rad], V/100 [m/s], h/1000 [m]]
# objective  sum(weights * [V/100, gamma, V sin(gamma)/10, h/1000, delta_T]) (weights are
# parameters)
# constraints: the three trim equations = 0, and V sin(gamma) [m/s] within bounds (ceilings).
ENV_SCALE_V = 100.0
ENV_SCALE_H = 1000.0
ENV_SCALE_ROC = 10.0
N_ENV_WEIGHTS = 5


def envelope_nlp(ac):
    """``nlpsol`` for the envelope boundaries; parameters ``[m_ker, m_H2, p(5), weights(5)]``.

    The design-parameter sensitivities of the optimal objective are the NLP's ``lam_p``
    (envelope theorem), so every boundary's gradient comes out of CasADi.
    """
    if "envelope_nlp" not in ac._cache:
        w = ca.SX.sym("w", 6)
        npar = len(ac.p_default)
        par = ca.SX.sym("par", 2 + npar + N_ENV_WEIGHTS)
        v = w[4] * ENV_SCALE_V
        h = w[5] * ENV_SCALE_H
        z = [w[0], w[1], w[2], w[3], v]
        r = trim_residual(ac, z, h, par[0], par[1], par[2:2 + npar])
        roc = v * ca.sin(w[3])
        wt = par[2 + npar:]
        obj = (wt[0] * w[4] + wt[1] * w[3] + wt[2] * roc / ENV_SCALE_ROC + wt[3] * w[5]
               + wt[4] * w[2])
        nlp = {"x": w, "p": par, "f": obj, "g": ca.vertcat(r, roc)}
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.tol": 1e-10, "ipopt.max_iter": 300, "show_eval_warnings": False,
                "calc_lam_p": True}
        ac._cache["envelope_nlp"] = ca.nlpsol("envelope", "ipopt", nlp, opts)
    return ac._cache["envelope_nlp"]
