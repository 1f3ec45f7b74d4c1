"""Symbolic equilibrium problems: trim residuals, rootfinders and the envelope NLP.

Everything here builds CasADi objects once per aircraft (:func:`hera_sym.core.caching.built_once`);
the numeric drivers live in :mod:`hera_sym.analysis.trim` and :mod:`hera_sym.analysis.envelope`.

Trim variables are ``alpha [rad], delta_e [rad], delta_T [-], gamma [rad], V [m/s]``
(:data:`Z_NAMES`); a trim *variant* fixes two of (delta_T, gamma, V) and solves the three force
and moment equations (u_dot = w_dot = q_dot = 0 at q = 0) for the other three. Every vector
that leaves this module is a :class:`~hera_sym.core.signals.NamedVector`: the unknowns
(:func:`free_vector`), the operating-point parameters (:func:`op_vector`), the residual
(:data:`RESIDUAL`), and the envelope NLP's variables, parameters and constraints
(:data:`ENV_VARS`, :data:`ENV_PARAMS`, :data:`ENV_CONSTRAINTS`). The numeric packers
(:func:`pack_op`, :func:`pack_free`, :func:`env_pack`, :func:`env_params`) fill arrays
through index arrays computed once per vector, so the hot paths stay cheap.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import numpy as np

from hera_sym.core.buffered import Buffered
from hera_sym.core.caching import built_once
from hera_sym.core.signals import NamedVector, Signal
from hera_sym.model.plant import INPUTS, PARAMS, STATES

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
# the trim equations: the first three state derivatives at q = 0
RESIDUAL = NamedVector("r", [
    Signal("u_dot", "m/s^2", 0.0, "body-axis forward acceleration"),
    Signal("w_dot", "m/s^2", 0.0, "body-axis downward acceleration"),
    Signal("q_dot", "rad/s^2", 0.0, "pitch acceleration"),
])
_RESIDUAL_STATES = ("u", "w", "q")  # the states whose derivatives RESIDUAL holds


@cache
def op_vector(variant):
    """The operating-point parameter vector ``P`` of a trim variant (a NamedVector): the two
    fixed trim values (``VARIANTS[variant]``), altitude [m], the fuel masses [kg], then the
    plant's design parameters."""
    fixed = [Signal(n, Z_UNITS[n]) for n in VARIANTS[variant]]
    return NamedVector("P", fixed + list(OP_SIGNALS) + list(PARAMS.signals))


@cache
def free_vector(variant):
    """The unknowns ``zfree`` of a trim variant (a NamedVector, :data:`Z_NAMES` order without
    the fixed ones): the rootfinder's initial guess and solution."""
    return NamedVector("zfree", [Signal(n, Z_UNITS[n]) for n in Z_NAMES
                                 if n not in VARIANTS[variant]])


@cache
def _op_layout(variant):
    """(names, their positions in P, positions of PARAMS in P, fixed names, their positions)."""
    vec = op_vector(variant)
    names = VARIANTS[variant] + tuple(s.name for s in OP_SIGNALS)
    return (names, np.array(vec.indices(names)), np.array(vec.indices(PARAMS.names)),
            VARIANTS[variant], np.array(vec.indices(VARIANTS[variant])))


def pack_op(variant, values, p):
    """The numeric ``P`` of ``variant`` (:func:`op_vector`).

    Parameters
    ----------
    values : mapping
        The fixed trim values (``VARIANTS[variant]``), ``altitude`` [m], ``m_ker`` and ``m_H2``
        [kg]: floats, or 1-D arrays of one common length n (one entry per point).
    p : array
        Design parameters (``PARAMS`` order, e.g. ``Aircraft.params.pack(...)``).

    Returns
    -------
    ndarray of shape ``(len(P),)``, or ``(len(P), n)`` with one column per point.
    """
    names, i_val, i_par, _, _ = _op_layout(variant)
    cols = [values[n] for n in names]
    try:
        vals = np.array(cols, dtype=float)
    except ValueError:  # floats mixed with arrays: broadcast them
        vals = np.array(np.broadcast_arrays(*cols), dtype=float)
    p = np.asarray(p, float)
    if vals.ndim == 1:
        out = np.empty(len(op_vector(variant)))
        out[i_par] = p
    else:
        out = np.empty((len(op_vector(variant)), vals.shape[1]))
        out[i_par] = p[:, None]
    out[i_val] = vals
    return out


@cache
def _free_layout(variant):
    vec = free_vector(variant)
    return vec.names, np.array(vec.indices(vec.names))


def pack_free(variant, values):
    """The numeric ``zfree`` of ``variant`` from ``values`` {unknown name: float}."""
    names, idx = _free_layout(variant)
    out = np.empty(len(names))
    out[idx] = [values[n] for n in names]
    return out


def trim_values(variant, zfree, pp):
    """All five trim variables ``{name: float}`` (:data:`Z_NAMES`) of a numeric solution
    ``zfree`` and its ``P``."""
    names, idx = _free_layout(variant)
    _, _, _, fixed, i_fixed = _op_layout(variant)
    zfree = np.asarray(zfree, float).reshape(-1)
    out = dict(zip(names, zfree[idx].tolist(), strict=True))
    out.update(zip(fixed, np.asarray(pp, float)[i_fixed].tolist(), strict=True))
    return out


def state_from_trim(z, h, m_ker, m_h2):
    """State vector x and input u (CasADi or numeric) of the trim variables ``z``, a mapping
    with the keys :data:`Z_NAMES`."""
    v, alpha = z["V"], z["alpha"]
    x = STATES.vertcat({"u": v * ca.cos(alpha), "w": v * ca.sin(alpha), "q": 0.0, "x_E": 0.0,
                        "z_E": -h, "theta": alpha + z["gamma"], "m_ker": m_ker,
                        "m_H2": m_h2})
    u = INPUTS.vertcat({"delta_e": z["delta_e"], "delta_T": z["delta_T"]})
    return x, u


def _residual(ac, x, u, p):
    """:data:`RESIDUAL` (u_dot, w_dot, q_dot) of the plant at (x, u, p), by name."""
    xd = STATES.unpack(ac.f(x, u, p))
    return RESIDUAL.vertcat({r: xd[s] for r, s in zip(RESIDUAL.names, _RESIDUAL_STATES,
                                                      strict=True)})


def trim_residual(ac, z, h, m_ker, m_h2, p):
    """Force and moment residual :data:`RESIDUAL` [u_dot, w_dot [m/s^2], q_dot [rad/s^2]] at
    the trim variables ``z`` ({name: value}, :data:`Z_NAMES`)."""
    x, u = state_from_trim(z, h, m_ker, m_h2)
    return _residual(ac, x, u, p)


def _trim_point(variant, zf, pp):
    """(z {name: expr}, altitude, m_ker, m_H2, design parameters) of symbolic zfree and P."""
    ps = op_vector(variant).unpack(pp)
    z = free_vector(variant).unpack(zf)
    z.update({n: ps[n] for n in VARIANTS[variant]})
    p = PARAMS.vertcat({k: ps[k] for k in PARAMS.names})
    return z, ps["altitude"], ps["m_ker"], ps["m_H2"], p


@built_once
def residual_function(ac, variant):
    """``R(zfree[3], P) -> residual[3]`` with ``zfree`` the :func:`free_vector` and ``P`` the
    :func:`op_vector` of the variant."""
    zf = free_vector(variant).sym()
    pp = op_vector(variant).sym()
    z, h, m_ker, m_h2, p = _trim_point(variant, zf, pp)
    r = trim_residual(ac, z, h, m_ker, m_h2, p)
    return ca.Function(f"trim_residual_{variant}", [zf, pp], [r], ["zfree", "P"], ["r"])


@built_once
def post_function(ac, variant):
    """``post(zfree, P) -> (x, u, r, y, q)``: state, input, residual, every plant output (in
    ``ac.output_names`` order) and the raw table queries at a trim solution, in one call."""
    zf = free_vector(variant).sym()
    pp = op_vector(variant).sym()
    z, h, m_ker, m_h2, p = _trim_point(variant, zf, pp)
    x, u = state_from_trim(z, h, m_ker, m_h2)
    y = ca.vertcat(*ac.outputs(x, u, p))
    return ca.Function(
        f"trim_post_{variant}", [zf, pp],
        [x, u, _residual(ac, x, u, p), y, ac.queries(x, u, p)],
        ["zfree", "P"], ["x", "u", "r", "y", "q"])


@built_once
def rootfinder(ac, variant):
    """Newton rootfinder ``G(zfree0, P) -> zfree`` for a trim variant (built once)."""
    return ca.rootfinder(f"trim_{variant}", "fast_newton", residual_function(ac, variant),
                         NEWTON_OPTS)


@built_once
def rootfinder_call(ac, variant):
    """:func:`rootfinder` called through numpy buffers (:class:`Buffered`: no DM per call;
    hold its ``lock`` around a call and its ``stats()``)."""
    return Buffered(rootfinder(ac, variant), ("zfree0", "P"), ("zfree",))


@built_once
def post_call(ac, variant):
    """:func:`post_function` called through numpy buffers."""
    return Buffered(post_function(ac, variant), ("zfree", "P"), ("x", "u", "r", "y", "q"))


@built_once
def rootfinder_map(ac, variant, n):
    """The rootfinder mapped over ``n`` points (built once per size)."""
    return rootfinder(ac, variant).map(n, "thread", 2)


@built_once
def residual_map(ac, variant, n):
    """The residual function mapped over ``n`` points (built once per size)."""
    return residual_function(ac, variant).map(n)


@built_once
def sensitivity_function(ac, variant):
    """``S(zfree0, P) -> (zfree, d zfree / d P)`` by the implicit function theorem (rows:
    :func:`free_vector`, columns: :func:`op_vector`)."""
    g = rootfinder(ac, variant)
    z0 = free_vector(variant).sym(ca.MX, "z0")
    pp = op_vector(variant).sym(ca.MX)
    zs = g(z0, pp)
    return ca.Function(f"trim_sens_{variant}", [z0, pp], [zs, ca.jacobian(zs, pp)],
                       ["zfree0", "P"], ["zfree", "dzfree_dP"])


# -- envelope NLP ------------------------------------------------------------------------
# One NLP serves every envelope boundary. Variables ENV_VARS (speed and altitude scaled by
# ENV_SCALE_V and ENV_SCALE_H), parameters ENV_PARAMS (fuel, design parameters, weights),
# objective  sum(weights * [V/100, gamma, V sin(gamma)/10, h/1000, delta_T]),
# constraints ENV_CONSTRAINTS: the three trim equations = 0, and V sin(gamma) [m/s] within
# bounds (ceilings).
ENV_SCALE_V = 100.0  # [m/s] per unit of speed_scaled (hm/s)
ENV_SCALE_H = 1000.0  # [m] per unit of altitude_scaled (km)
ENV_SCALE_ROC = 10.0  # [m/s] per unit of the scaled rate of climb in the objective (dam/s)
ENV_VARS = NamedVector("w", [
    Signal("alpha", "rad", description="angle of attack"),
    Signal("delta_e", "rad", description="elevator deflection"),
    Signal("delta_T", "-", description="throttle"),
    Signal("gamma", "rad", description="flight-path angle"),
    Signal("speed_scaled", "hm/s", description="true airspeed V / ENV_SCALE_V"),
    Signal("altitude_scaled", "km", description="altitude h / ENV_SCALE_H"),
])
ENV_WEIGHTS = NamedVector("weights", [
    Signal("weight_speed", "s/hm", 0.0, "objective weight of V / ENV_SCALE_V"),
    Signal("weight_gamma", "1/rad", 0.0, "objective weight of gamma"),
    Signal("weight_roc", "s/dam", 0.0, "objective weight of V sin(gamma) / ENV_SCALE_ROC"),
    Signal("weight_altitude", "1/km", 0.0, "objective weight of h / ENV_SCALE_H"),
    Signal("weight_throttle", "-", 0.0, "objective weight of delta_T"),
])
N_ENV_WEIGHTS = len(ENV_WEIGHTS)
ENV_PARAMS = NamedVector("par", [Signal("m_ker", "kg", description="kerosene on board"),
                                 Signal("m_H2", "kg", description="hydrogen on board")]
                         + list(PARAMS.signals) + list(ENV_WEIGHTS.signals))
ENV_CONSTRAINTS = NamedVector("g", list(RESIDUAL.signals) + [
    Signal("roc", "m/s", description="rate of climb V sin(gamma)")])
# SI name -> (ENV_VARS name, scale): ENV_VARS value = SI value / scale
_ENV_SI = {"alpha": ("alpha", 1.0), "delta_e": ("delta_e", 1.0), "delta_T": ("delta_T", 1.0),
           "gamma": ("gamma", 1.0), "V": ("speed_scaled", ENV_SCALE_V),
           "h": ("altitude_scaled", ENV_SCALE_H)}
_ENV_SI_POS = {k: (ENV_VARS.index(n), s) for k, (n, s) in _ENV_SI.items()}
_ENV_SI_NAMES = tuple(_ENV_SI)
_ENV_SI_IDX = np.array([ENV_VARS.index(_ENV_SI[k][0]) for k in _ENV_SI_NAMES])
_ENV_SI_SCALE = np.array([_ENV_SI[k][1] for k in _ENV_SI_NAMES])
_ENV_P_FUEL = np.array(ENV_PARAMS.indices(("m_ker", "m_H2")))
_ENV_P_DESIGN = np.array(ENV_PARAMS.indices(PARAMS.names))
_ENV_P_WEIGHTS = np.array(ENV_PARAMS.indices(ENV_WEIGHTS.names))


def env_pack(values, base=None):
    """Scaled envelope NLP variables (:data:`ENV_VARS` array) from SI ``values`` with the
    keys ``alpha, delta_e`` [rad], ``delta_T`` [-], ``gamma`` [rad], ``V`` [m/s], ``h`` [m];
    the others from ``base`` (an ENV_VARS array, e.g. a previous solution, not modified)."""
    out = np.full(len(ENV_VARS), np.nan) if base is None else np.array(base, float)
    if out.shape != (len(ENV_VARS),):
        raise ValueError(f"envelope variables: base has {out.size} entries, expected "
                         f"{len(ENV_VARS)}")
    for k, v in values.items():
        try:
            i, scale = _ENV_SI_POS[k]
        except KeyError:
            raise KeyError(f"envelope variables: unknown '{k}' (expected one of "
                           f"{', '.join(_ENV_SI)})") from None
        out[i] = v / scale
    if base is None and len(values) < len(ENV_VARS):
        missing = [k for k in _ENV_SI if k not in values]
        raise KeyError(f"envelope variables: missing '{missing[0]}'")
    return out


def env_point(w):
    """SI values ``{alpha, delta_e, delta_T, gamma, V [m/s], h [m]}`` (floats) of numeric
    scaled envelope NLP variables ``w`` (:data:`ENV_VARS`)."""
    w = np.asarray(w, float).reshape(-1)
    if w.shape != (len(ENV_VARS),):
        raise ValueError(f"envelope variables: got {w.size} entries, expected {len(ENV_VARS)}")
    return dict(zip(_ENV_SI_NAMES, (w[_ENV_SI_IDX] * _ENV_SI_SCALE).tolist(), strict=True))


def env_params(m_ker, m_h2, p, weights):
    """The numeric :data:`ENV_PARAMS`: fuel masses [kg], design parameters ``p`` (a
    ``PARAMS`` array) and objective weights (an :data:`ENV_WEIGHTS` array, e.g.
    ``ENV_WEIGHTS.pack({"weight_speed": 1.0})``)."""
    out = np.empty(len(ENV_PARAMS))
    out[_ENV_P_FUEL] = (m_ker, m_h2)
    out[_ENV_P_DESIGN] = np.asarray(p, float)
    out[_ENV_P_WEIGHTS] = np.asarray(weights, float)
    return out


@built_once
def envelope_nlp(ac):
    """``nlpsol`` for the envelope boundaries: variables :data:`ENV_VARS`, parameters
    :data:`ENV_PARAMS` (``m_ker, m_H2``, the design parameters, the weights
    :data:`ENV_WEIGHTS`), constraints :data:`ENV_CONSTRAINTS`.

    The design-parameter sensitivities of the optimal objective are the NLP's ``lam_p``
    (envelope theorem), so every boundary's gradient comes out of CasADi.
    """
    w = ENV_VARS.sym()
    par = ENV_PARAMS.sym()
    ws, ps = ENV_VARS.unpack(w), ENV_PARAMS.unpack(par)
    v = ws["speed_scaled"] * ENV_SCALE_V
    h = ws["altitude_scaled"] * ENV_SCALE_H
    z = {"alpha": ws["alpha"], "delta_e": ws["delta_e"], "delta_T": ws["delta_T"],
         "gamma": ws["gamma"], "V": v}
    p = PARAMS.vertcat({k: ps[k] for k in PARAMS.names})
    r = trim_residual(ac, z, h, ps["m_ker"], ps["m_H2"], p)
    roc = v * ca.sin(ws["gamma"])
    obj = (ps["weight_speed"] * ws["speed_scaled"] + ps["weight_gamma"] * ws["gamma"]
           + ps["weight_roc"] * roc / ENV_SCALE_ROC
           + ps["weight_altitude"] * ws["altitude_scaled"]
           + ps["weight_throttle"] * ws["delta_T"])
    g = ENV_CONSTRAINTS.vertcat(dict(zip(RESIDUAL.names, ca.vertsplit(r), strict=True),
                                     roc=roc))
    nlp = {"x": w, "p": par, "f": obj, "g": g}
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.tol": 1e-10, "ipopt.max_iter": 300, "show_eval_warnings": False,
            "calc_lam_p": True}
    return ca.nlpsol("envelope", "ipopt", nlp, opts)
