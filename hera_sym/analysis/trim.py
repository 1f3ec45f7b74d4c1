"""Trim: steady, wings-level, unaccelerated flight, single and in batch.

Three variants (see :mod:`hera_sym.analysis.equilibrium`):

* ``trim(ac, speed=V, gamma=g)``             -> alpha, delta_e, delta_T
* ``trim(ac, speed=V, throttle=dT)``         -> alpha, delta_e, gamma
* ``trim(ac, gamma=g, throttle=dT)``         -> alpha, delta_e, V  (free speed)

Each returns an :class:`OperatingPoint`; an infeasible request raises
:class:`~hera_sym.core.errors.TrimError` naming the violated limit (``stall``, ``thrust``,
``idle``, ``elevator``, ``mass``, ``data range``, ``request``) and by how much. Inputs are
checked (finite, abs(gamma) <= :data:`GAMMA_LIMIT`) before any solver runs. A free-speed trim
that the direct Newton solve misses is bracketed by a scan of the given-speed trim's throttle
over the speeds between the stall and the data's speed range: a trim exists iff that curve
reaches the requested throttle; the fastest (front-side) crossing is polished by Newton.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hera_sym.analysis import equilibrium as eq
from hera_sym.analysis.envelope import EnvelopeError, solve_boundary, stall_alpha, stall_speed
from hera_sym.core.errors import TrimError
from hera_sym.model.atmosphere import G0, density, sound_speed
from hera_sym.model.plant import PARAMS
from hera_sym.model.tables import out_of_range

RESIDUAL_TOL = 1e-9  # largest accepted residual norm [m/s^2, rad/s^2]
# largest abs(gamma) a trim request may ask for [rad]: no transport aircraft holds a steeper
# steady flight path, and angles are not wrapped (360 deg is refused, not level flight)
GAMMA_LIMIT = math.radians(45.0)
SCAN_POINTS = 40  # speeds of the free-speed trim's bracketing scan [-]
BACK_SIDE_STEP = 1e-3  # relative speed step of the free-speed trim's power-curve side test [-]
# positions of the design parameters this module reads (p is a PARAMS vector)
_P_M0, _P_S, _P_CL = PARAMS.indices(("zero_fuel_mass", "wing_area", "lift_scale"))


@dataclass
class OperatingPoint:
    """A trimmed flight condition.

    Unpacks as ``x, u = op`` (state [8] and input [2] in the plant's SI units).

    Attributes
    ----------
    speed [m/s], altitude [m], mass [kg], gamma [rad], alpha [rad], theta [rad],
    elevator [rad], throttle [-], x, u, p : arrays, residual_norm : 2-norm of
    (u_dot, w_dot [m/s^2], q_dot [rad/s^2]), success : bool,
    status : str, outputs : dict of plant outputs (SI, see ``plant.OUTPUT_UNITS``),
    warnings : list of str (table queries outside the data: an error when checked),
    advisories : list of str (operating limits exceeded, e.g. V_MO/M_MO), variant : str
    """

    speed: float
    altitude: float
    mass: float
    gamma: float
    alpha: float
    theta: float
    elevator: float
    throttle: float
    x: np.ndarray
    u: np.ndarray
    p: np.ndarray
    residual_norm: float
    success: bool
    status: str
    variant: str
    outputs: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    advisories: list = field(default_factory=list)
    units: int = 2  # propulsive units (power outputs are per unit)

    def __iter__(self):
        return iter((self.x, self.u))

    def summary(self):
        """Dict with the JSON keys of ``hera-sym trim`` (SI, angles in degrees where named)."""
        o = self.outputs
        return {
            "speed_mps": self.speed, "altitude_m": self.altitude, "mass_kg": self.mass,
            "gamma_deg": math.degrees(self.gamma), "alpha_deg": math.degrees(self.alpha),
            "theta_deg": math.degrees(self.theta),
            "elevator_deg": math.degrees(self.elevator), "throttle": self.throttle,
            "thrust_n": o["thrust"], "drag_n": o["drag"],
            "power_thermal_w": o["P_TE"] * self.units, "power_electric_w": o["P_EM"] * self.units,
            "power_thermal_per_unit_w": o["P_TE"], "power_electric_per_unit_w": o["P_EM"],
            "hybridization": o["Phi"], "fuel_flow_kerosene_kgps": o["mdot_ker"],
            "fuel_flow_h2_kgps": o["mdot_h2"], "mach": o["mach"], "cas_mps": o["cas"],
            "lift_coefficient": o["CL"], "load_factor": o["load_factor"],
            "residual_norm": self.residual_norm, "variant": self.variant,
            "warnings": list(self.warnings), "advisories": list(self.advisories),
        }


def _alpha_stall_table(ac):
    """Angle of attack at the 1-g stall [rad]: the B-spline's C_L,max with the elevator that
    trims there (the stall-speed NLP's solution, cached)."""

    return stall_alpha(ac) + 1e-6


def _guess(ac, speed, altitude, mass, gamma, p):
    """Initial (alpha, delta_e) [rad] from the C_L and C_M tables (attached-flow branch),
    vectorized over the operating points."""
    tab_cl = ac.dataset.tables["CL"]
    tab_cm = ac.dataset.tables["CM"]
    al = tab_cl.axes[0]
    de = tab_cl.axes[1]
    speed, altitude, mass, gamma = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(a, float)) for a in (speed, altitude, mass, gamma)))
    j0 = int(np.argmin(np.abs(de)))
    # one point: the float path (CasADi's math on floats, the same values to the bit as
    # on an array, a tenth of the time)
    rho = (np.array([density(float(altitude[0]))]) if altitude.size == 1 else
           np.asarray(density(altitude), float).reshape(altitude.shape))
    with np.errstate(divide="ignore", over="ignore"):  # a tiny speed: C_L needed is huge
        cl_needed = mass * G0 * np.cos(gamma) / (0.5 * rho * speed**2 * p[_P_S])
    cl_curve = p[_P_CL] * tab_cl.values[:, j0]
    i_max = int(np.argmax(cl_curve))
    i_min = int(np.argmin(cl_curve[: i_max + 1]))
    cl_needed = np.minimum(cl_needed, cl_curve[i_max])
    alpha_deg = np.interp(cl_needed, cl_curve[i_min:i_max + 1], al[i_min:i_max + 1])
    # C_M rows at each alpha (linear weights along alpha), then delta_e where C_M = 0
    k = np.minimum(np.maximum(np.searchsorted(al, alpha_deg) - 1, 0), len(al) - 2)
    t = ((alpha_deg - al[k]) / (al[k + 1] - al[k]))[:, None]
    cm_rows = (1.0 - t) * tab_cm.values[k, :] + t * tab_cm.values[k + 1, :]
    de_deg = np.array([np.interp(0.0, row[::-1], de[::-1]) for row in cm_rows])
    return np.radians(alpha_deg), np.radians(de_deg)


def _check_numbers(speed, altitude, mass, gamma, throttle):
    """Refuse a request whose values are not finite real numbers, or whose flight-path angle
    is beyond :data:`GAMMA_LIMIT` (TrimError ``request``), before any solver sees them."""
    for name, val, unit in (("speed", speed, "m/s"), ("altitude", altitude, "m"),
                            ("mass", mass, "kg"), ("gamma", gamma, "rad"),
                            ("throttle", throttle, "-")):
        if val is None:
            continue
        try:
            ok = not isinstance(val, (bool, str)) and math.isfinite(val)
        except TypeError:
            ok = False
        if not ok:
            raise TrimError(f"request: {name} {val!r} is not a finite number [{unit}]",
                            "request")
    if gamma is not None and abs(gamma) > GAMMA_LIMIT:
        raise TrimError(f"request: gamma {math.degrees(gamma):g} deg is outside "
                        f"[-{math.degrees(GAMMA_LIMIT):g}, {math.degrees(GAMMA_LIMIT):g}] deg "
                        "(a steady flight-path angle; angles are not wrapped)", "request",
                        math.degrees(abs(gamma) - GAMMA_LIMIT))


def _check_request(ac, altitude, mass, speed=None, p=None):
    v_lo, v_hi = ac.dataset.tables["thrust"].ranges[0]
    if speed is not None and speed > v_hi:
        raise TrimError(f"data range: speed {speed:g} m/s is outside the propulsion data "
                        f"[{v_lo:g}, {v_hi:g}] m/s", "data range", speed - v_hi)
    lo, hi = ac.dataset.tables["thrust"].ranges[2]
    if not lo <= altitude <= hi:
        raise TrimError(f"data range: altitude {altitude:g} m is outside the propulsion data "
                        f"[{lo:g}, {hi:g}] m", "data range",
                        lo - altitude if altitude < lo else altitude - hi)
    m0 = ac.zero_fuel_mass if p is None else float(p[_P_M0])
    mtom = ac.mtom
    if mass > mtom * (1 + 1e-12):
        raise TrimError(f"mass: {mass:g} kg is above the maximum take-off mass {mtom:g} kg",
                        "mass", mass - mtom)
    if mass < m0:
        raise TrimError(f"mass: {mass:g} kg is below the zero-fuel mass {m0:g} kg", "mass",
                        m0 - mass)
    m_ker, m_h2 = ac.fuel_split(mass, m0)
    over = ac.over_capacity(m_ker, m_h2)
    if over:
        name, val, cap = over
        raise TrimError(f"mass: {mass:g} kg needs {val:.0f} kg of {name}, more than the tank "
                        f"capacity {cap:g} kg", "mass", val - cap)
    if speed is not None and not speed > 0:
        raise TrimError(f"speed: {speed:g} m/s must be positive", "speed", -speed)


def _variant(speed, gamma, throttle):
    given = {"V": speed is not None, "gamma": gamma is not None, "delta_T": throttle is not None}
    for name, fixed in eq.VARIANTS.items():
        if all(given[f] for f in fixed) and sum(given.values()) == 2:
            return name
    raise TrimError("trim needs two of speed, gamma and throttle (speed and gamma, speed and "
                    "throttle, or gamma and throttle)", "request")


def _op_params(ac, variant, speed, gamma, throttle, altitude, mass, p):
    """The numeric P (:func:`~hera_sym.analysis.equilibrium.op_vector`) of one operating point."""
    m_ker, m_h2 = ac.fuel_split(mass, p[_P_M0])
    return eq.pack_op(variant, {"V": speed, "gamma": gamma, "delta_T": throttle,
                                "altitude": altitude, "m_ker": m_ker, "m_H2": m_h2}, p)


def trim(ac, speed=None, altitude=0.0, mass=None, gamma=None, throttle=None, p=None,
         guess=None, check=True, calls=None):
    """Trim the aircraft ``ac`` (an :class:`~hera_sym.model.plant.Aircraft`).

    Parameters
    ----------
    speed : true airspeed V [m/s] (omit for the free-speed variant)
    altitude : h [m]
    mass : total mass [kg] (default: zero-fuel mass + default fuel load)
    gamma : flight-path angle [rad] (default 0 when throttle is not given)
    throttle : delta_T [-] (given-throttle and free-speed variants)
    p : design parameters (default ``ac.p_default``)
    guess : optional initial unknowns (an ``equilibrium.free_vector(variant)`` array:
        alpha, delta_e, then the third unknown)
    check : raise :class:`TrimError` on an infeasible point (True) or return it flagged
    calls : optional ``{variant: (rootfinder call, post call)}``, :class:`Buffered` calls of
        the signatures of :func:`~hera_sym.analysis.equilibrium.rootfinder_call` and
        :func:`~hera_sym.analysis.equilibrium.post_call` (the simulator's compiled ones,
        :mod:`hera_sym.sim.start`); a variant not in it is solved on CasADi's VM

    Returns
    -------
    OperatingPoint
    """
    if speed is not None and gamma is None and throttle is None:
        gamma = 0.0
    _check_numbers(speed, altitude, mass, gamma, throttle)
    variant = _variant(speed, gamma, throttle)
    p = np.asarray(ac.p_default if p is None else p, float)
    if not np.all(np.isfinite(p)):
        raise TrimError("request: the design parameters p must be finite numbers", "request")
    mass = ac.default_mass() if mass is None else float(mass)
    _check_request(ac, altitude, mass, speed, p)
    if throttle is not None and not 0.0 <= throttle <= 1.0:
        raise TrimError(f"throttle: {throttle:g} is outside [0, 1] (idle to full throttle)",
                        "throttle", max(-throttle, throttle - 1.0))
    pp = _op_params(ac, variant, speed, gamma, throttle, altitude, mass, p)
    if guess is None:
        guess = _initial_guess(ac, variant, speed, gamma, throttle, altitude, mass, p)
    op = _solve(ac, variant, guess, pp, altitude, mass, p, calls)
    if variant == "free_speed" and (not _feasible(ac, op) or _back_side(ac, op, p)):
        op = _free_speed_by_scan(ac, op, pp, altitude, mass, gamma, throttle, p, check, calls)
    if check:
        _raise_if_infeasible(ac, op)
    return op


def _calls(ac, variant, calls):
    """The (rootfinder, post) calls of ``variant``: the given ones, else CasADi's VM."""
    if calls is not None and variant in calls:
        return calls[variant]
    return eq.rootfinder_call(ac, variant), eq.post_call(ac, variant)


def _solve(ac, variant, guess, pp, altitude, mass, p, calls=None):
    call, post = _calls(ac, variant, calls)
    with call.lock:  # one call at a time, and the statistics of this one
        (zf,) = call(zfree0=guess, P=pp)
        stats = call.stats()
    return _make_op(ac, variant, zf.ravel(), pp, altitude, mass, p,
                    bool(stats.get("success", False)), str(stats.get("return_status", "")),
                    post)


def _feasible(ac, op):
    """Converged (upright: :func:`_upright`), within throttle, stall and elevator limits and
    inside the data."""
    de_min, de_max = ac.operating_limits()[2:4]
    return (op.success and -1e-9 <= op.throttle <= 1.0 + 1e-9
            and op.alpha <= _alpha_stall_table(ac) and de_min <= op.elevator <= de_max
            and not op.warnings)


def _upright(ac, speed, alpha):
    """A positive speed [m/s] and an angle of attack [rad] not below the lift table's: the
    trim variables (V, alpha) also solve the equations upside down and backwards (V < 0,
    alpha -196 deg is the state of an inverted aircraft at -16 deg), a root the Newton solve
    can land on; a trim there is not a success."""
    return speed > 0.0 and alpha >= math.radians(ac.dataset.tables["CL"].ranges[0][0])


def _back_side(ac, op, p):
    """True when the free-speed trim ``op`` lies on the back side of the power curve: a
    slightly faster trim at its flight-path angle needs less throttle. Where a throttle holds
    the angle at two speeds, the free-speed trim is the faster one (the front side, where
    more throttle means more speed); the scan finds it."""
    try:
        faster = trim(ac, speed=op.speed * (1.0 + BACK_SIDE_STEP), altitude=op.altitude,
                      mass=op.mass, gamma=op.gamma, p=p, check=False)
    except TrimError:  # at the data's top speed, say: the faster side does not exist
        return False
    return faster.success and faster.throttle < op.throttle


def _speed_scan_range(ac, altitude, mass, gamma, p):
    """Speeds [m/s] the free-speed scan covers: from 0.9 x a C_L,max stall estimate to the
    data's speed range (the thrust table's airspeed axis and the power tables' Mach axis)."""

    tabs = ac.dataset.tables
    v_lo, v_hi = tabs["thrust"].ranges[0]
    m_hi = min(tabs["P_TE_max"].ranges[1][1], tabs["P_EM_max"].ranges[1][1],
               tabs["Phi"].ranges[2][1])
    v_hi = min(v_hi, m_hi * float(sound_speed(altitude))) * (1.0 - 1e-6)
    clmax = p[_P_CL] * float(np.max(tabs["CL"].values))
    vs = math.sqrt(2.0 * mass * G0 * math.cos(gamma)
                   / (float(density(altitude)) * p[_P_S] * clmax))
    return max(0.9 * vs, v_lo, 1.0), v_hi


def _free_speed_by_scan(ac, op, pp, altitude, mass, gamma, throttle, p, check, calls=None):
    """Free-speed trim when the direct Newton solve fails: the given-(V, gamma) trim's
    throttle over a speed scan brackets the speed where it equals ``throttle`` (a trim at
    any speed exists iff that curve reaches it); the fastest crossing (the front side) is
    polished by the Newton solve. Without a crossing, raises the classified TrimError
    (when ``check``) or returns the failed ``op``."""
    v_lo, v_hi = _speed_scan_range(ac, altitude, mass, gamma, p)
    where = f"at {altitude:g} m and {mass:g} kg"
    if not v_lo < v_hi:
        if check:
            raise TrimError(f"stall: the stall speed ({v_lo:.1f} m/s) is above the data's speed "
                            f"range (up to {v_hi:.1f} m/s) {where}", "stall", v_lo - v_hi)
        return op
    v = np.linspace(v_lo, v_hi, SCAN_POINTS)
    with np.errstate(all="ignore"):
        b = trim_batch(ac, v, altitude, mass, gamma, p=p)
    ok = b["converged"] & (b["alpha"] <= _alpha_stall_table(ac))
    dt = np.where(ok, b["delta_T"], np.nan)
    d = dt - throttle
    cross = np.nonzero(ok[:-1] & ok[1:] & (np.sign(d[:-1]) != np.sign(d[1:])))[0]
    if cross.size:
        i = int(cross[-1])
        t = d[i] / (d[i] - d[i + 1])
        guess = eq.pack_free("free_speed", {
            "alpha": (1 - t) * b["alpha"][i] + t * b["alpha"][i + 1],
            "delta_e": (1 - t) * b["delta_e"][i] + t * b["delta_e"][i + 1],
            "V": (1 - t) * v[i] + t * v[i + 1]})
        return _solve(ac, "free_speed", guess, pp, altitude, mass, p, calls)
    if not check:
        return op
    g_deg = math.degrees(gamma)
    if not ok.any():
        _raise_if_gamma_out_of_reach(ac, v, altitude, mass, gamma, throttle, p, where)
        return op
    k_min, k_max = int(np.nanargmin(dt)), int(np.nanargmax(dt))
    vs = float(v[ok][0])
    if throttle < dt[k_min]:
        least = (f"the least throttle that can is {dt[k_min]:.3f}, at {v[k_min]:.1f} m/s"
                 if dt[k_min] <= 1.0 else  # the data's throttle reaches 1.2: not a throttle
                 f"even full throttle cannot (it would need {dt[k_min]:.3f}, at "
                 f"{v[k_min]:.1f} m/s)")
        raise TrimError(f"thrust: throttle {throttle:.4g} cannot hold gamma {g_deg:.2f} deg "
                        f"{where} at any speed from {vs:.1f} to {v[ok][-1]:.1f} m/s; {least}"
                        f"{_ceiling_note(ac, op)}", "thrust", float(dt[k_min] - throttle))
    raise TrimError(f"data range: throttle {throttle:.4g} at gamma {g_deg:.2f} deg {where} "
                    f"would fly faster than the data's speed range (up to {v[ok][-1]:.1f} m/s, "
                    f"where it needs only throttle {dt[k_max]:.3f})", "data range",
                    float(throttle - dt[k_max]))


def _initial_guess(ac, variant, speed, gamma, throttle, altitude, mass, p):
    g0 = gamma if gamma is not None else 0.0
    if speed is None:  # free speed: start on the front side, 1.6 x a C_L,max speed estimate
        clmax = p[_P_CL] * float(np.max(ac.dataset.tables["CL"].values))
        vs = math.sqrt(2.0 * mass * G0 / (float(density(altitude)) * p[_P_S] * clmax))
    v0 = speed if speed is not None else 1.6 * vs
    a0, de0 = _guess(ac, v0, altitude, mass, g0, p)
    third, value = {"speed": ("delta_T", 0.5), "throttle": ("gamma", 0.0),
                    "free_speed": ("V", v0)}[variant]
    return eq.pack_free(variant, {"alpha": a0[0], "delta_e": de0[0], third: value})


def _make_op(ac, variant, zf, pp, altitude, mass, p, success, status, post_call):
    z = eq.trim_values(variant, zf, pp)
    alpha, de, dt, gamma, v = (z[n] for n in ("alpha", "delta_e", "delta_T", "gamma", "V"))
    post = post_call(zfree=zf, P=pp)
    x, u, res, y, q = (a.ravel() for a in post)
    rnorm = float(np.linalg.norm(res))
    finite = bool(np.all(np.isfinite(zf)))
    converged = success and finite and rnorm < RESIDUAL_TOL
    inverted = converged and not _upright(ac, v, alpha)
    ok = converged and not inverted
    outs = dict(zip(ac.output_names, y.tolist(), strict=True)) if finite else {}
    if ok and not all(math.isfinite(v) for v in outs.values()):
        bad = sorted(k for k, v in outs.items() if not math.isfinite(v))
        raise TrimError(f"data range: the plant gives non-finite {', '.join(bad)} at this trim "
                        "(check the tables of the dataset)", "data range")
    warn = (out_of_range(ac.query_labels, q, ac.query_low, ac.query_high) if finite else [])
    op = OperatingPoint(speed=v, altitude=float(altitude), mass=float(mass), gamma=gamma,
                        alpha=alpha, theta=alpha + gamma, elevator=de, throttle=dt, x=x, u=u,
                        p=np.asarray(p, float), residual_norm=rnorm, success=ok,
                        status=(f"converged on an inverted or backward root (V {v:.1f} m/s, "
                                f"alpha {math.degrees(alpha):.1f} deg)" if inverted else
                                _status(ok, finite, rnorm, status)),
                        variant=variant,
                        outputs=outs, warnings=warn, advisories=_advisories(ac, outs),
                        units=int(ac.const["propulsion"]["units"]))
    return op


def _status(ok, finite, rnorm, solver_status):
    if ok:
        return solver_status or "converged"
    if not finite or not math.isfinite(rnorm):
        return "diverged"
    return f"not converged (residual {rnorm:.1e})"


def _advisories(ac, outs):
    """Operating limits exceeded at a trim (V_MO as CAS, M_MO)."""
    if not outs:
        return []
    vmo, mmo = ac.operating_limits()[0:2]
    out = []
    if outs["cas"] > vmo:
        out.append(f"overspeed: CAS {outs['cas']:.1f} m/s above V_MO {vmo:g} m/s")
    if outs["mach"] > mmo:
        out.append(f"overspeed: Mach {outs['mach']:.3f} above M_MO {mmo:g}")
    return out


def _raise_if_infeasible(ac, op):
    """Classify an infeasible or unconverged trim and raise :class:`TrimError`."""
    de_min, de_max = ac.operating_limits()[2:4]
    a_stall = _alpha_stall_table(ac)
    where = f"at {op.altitude:g} m and {op.mass:g} kg"
    problems = (not op.success or op.throttle > 1.0 + 1e-9 or op.throttle < -1e-9
                or op.alpha > a_stall or not de_min <= op.elevator <= de_max or op.warnings)
    if not problems:
        return
    if op.variant != "free_speed" or not op.success:
        try:
            vs = stall_speed(ac, op.altitude, op.mass, p=op.p).speed
        except EnvelopeError:
            vs = float("nan")
        speed = op.speed if op.variant != "free_speed" else float("nan")
        if math.isfinite(vs) and speed < vs:
            shown = f"{speed:.1f}" if speed >= 0.05 else f"{speed:.3g}"  # 1e-300 stays itself
            raise TrimError(f"stall: {shown} m/s is below the stall speed {vs:.1f} m/s "
                            f"{where} (by {vs - speed:.1f} m/s){_ceiling_note(ac, op)}", "stall",
                            vs - speed)
    if op.variant == "speed" and not op.success:
        _raise_if_beyond_throttle(ac, op, where)
    if op.variant == "free_speed" and not op.success:
        _raise_if_below_min_throttle(ac, op, where)
    if op.success and op.alpha > a_stall:
        raise TrimError(f"stall: the trim needs alpha {math.degrees(op.alpha):.1f} deg, beyond "
                        f"the stall angle {math.degrees(a_stall):.1f} deg {where}", "stall",
                        math.degrees(op.alpha - a_stall))
    if op.success and op.throttle > 1.0 + 1e-9:
        more = 100.0 * (op.throttle - 1.0)
        raise TrimError(f"thrust: the trim needs throttle {op.throttle:.3f}, {more:.1f} % more "
                        f"power than available at {op.speed:.1f} m/s {where}"
                        f"{_ceiling_note(ac, op)}", "thrust", op.throttle - 1.0)
    if op.success and op.throttle < -1e-9:
        raise TrimError(f"idle: the trim needs throttle {op.throttle:.3f}, below idle: the "
                        f"descent at gamma {math.degrees(op.gamma):.2f} deg is steeper than the "
                        f"idle glide at {op.speed:.1f} m/s {where}", "idle", -op.throttle)
    if op.success and not de_min <= op.elevator <= de_max:
        lim = de_max if op.elevator > de_max else de_min
        raise TrimError(f"elevator: the trim needs {math.degrees(op.elevator):.1f} deg, beyond the "
                        f"limit {math.degrees(lim):.1f} deg {where}", "elevator",
                        math.degrees(abs(op.elevator - lim)))
    if op.warnings:
        raise TrimError("data range: " + "; ".join(op.warnings), "data range")
    if op.variant == "speed" and not op.success:
        note = _ceiling_note(ac, op)
        if note:  # no level trim at any speed up here: the thrust limit, not the solver
            raise TrimError(f"thrust: no level trim at {op.speed:.1f} m/s {where}{note}",
                            "thrust")
    raise TrimError(f"solver: trim did not converge {where} (residual {op.residual_norm:.2e}, "
                    f"{op.status})", "solver", op.residual_norm)


def _raise_if_gamma_out_of_reach(ac, v, altitude, mass, gamma, throttle, p, where):
    """For a free-speed trim whose throttle curve could not be scanned (abs(gamma) so steep
    that no given-speed trim converges): the flight-path angles ``throttle`` gives over the
    speeds ``v``; raise if ``gamma`` lies outside them."""
    with np.errstate(all="ignore"):
        b = trim_batch(ac, v, altitude, mass, p=p, throttle=throttle)
    ok = b["converged"] & (b["alpha"] <= _alpha_stall_table(ac))
    if not ok.any():
        return
    gam = np.where(ok, b["gamma"], np.nan)
    g_deg, k_max, k_min = math.degrees(gamma), int(np.nanargmax(gam)), int(np.nanargmin(gam))
    if gamma > gam[k_max]:
        raise TrimError(f"thrust: throttle {throttle:.4g} cannot hold gamma {g_deg:.2f} deg "
                        f"{where} at any speed from {v[ok][0]:.1f} to {v[ok][-1]:.1f} m/s; it "
                        f"climbs at most {math.degrees(gam[k_max]):.2f} deg, at {v[k_max]:.1f} "
                        "m/s", "thrust", math.degrees(gamma - gam[k_max]))
    if gamma < gam[k_min]:
        steep = math.degrees(gam[k_min] - gamma)
        if throttle <= 1e-9:
            raise TrimError(f"idle: gamma {g_deg:.2f} deg is steeper than the idle glide at any "
                            f"speed up to {v[ok][-1]:.1f} m/s {where} (the steepest is "
                            f"{math.degrees(gam[k_min]):.2f} deg)", "idle", steep)
        raise TrimError(f"data range: throttle {throttle:.4g} at gamma {g_deg:.2f} deg {where} "
                        f"would fly faster than the data's speed range (up to {v[ok][-1]:.1f} "
                        f"m/s, where it descends at {math.degrees(gam[k_min]):.2f} deg)",
                        "data range", steep)


def _ceiling_note(ac, op):
    """' (above the absolute ceiling ...)' when a level trim fails for want of thrust above
    the absolute ceiling of this mass, else ''."""
    if abs(op.gamma) > 1e-9:
        return ""

    try:
        top = solve_boundary(ac, "ceiling", op.mass, p=op.p, roc=0.0).value
    except EnvelopeError:
        return ""
    if op.altitude > top:
        return f"; {op.altitude:g} m is above the absolute ceiling {top:.0f} m at this mass"
    return ""


def _raise_if_below_min_throttle(ac, op, where):
    """For a failed given-(gamma, delta_T) trim: compare the throttle with the least throttle
    that holds gamma (at the speed of minimum power)."""

    try:
        b = solve_boundary(ac, "min_throttle", op.mass, op.altitude, p=op.p, gamma=op.gamma)
    except EnvelopeError:
        return
    if op.throttle < b.value:
        least = (f"the least throttle that can is {max(b.value, 0.0):.3f}, at {b.speed:.1f} m/s"
                 if b.value <= 1.0 else
                 f"even full throttle cannot (it would need {b.value:.3f}, at {b.speed:.1f} "
                 "m/s)")
        raise TrimError(f"thrust: throttle {op.throttle:.3f} cannot hold gamma "
                        f"{math.degrees(op.gamma):.2f} deg {where}; {least}"
                        f"{_ceiling_note(ac, op)}", "thrust", b.value - op.throttle)


def _raise_if_beyond_throttle(ac, op, where):
    """For a failed given-(V, gamma) trim: compare gamma with the idle and full-throttle
    flight-path angles at the same speed, and raise if it lies outside them."""
    gam = {}
    for dt in (0.0, 1.0):
        try:
            gam[dt] = trim(ac, speed=op.speed, altitude=op.altitude, mass=op.mass,
                           throttle=dt, p=op.p, check=False)
        except TrimError:
            return
        if not gam[dt].success:
            return
    g_idle, g_full = gam[0.0].gamma, gam[1.0].gamma
    if op.gamma > g_full:
        raise TrimError(f"thrust: gamma {math.degrees(op.gamma):.2f} deg needs more thrust than "
                        f"available; full throttle gives {math.degrees(g_full):.2f} deg at "
                        f"{op.speed:.1f} m/s {where} (short by "
                        f"{math.degrees(op.gamma - g_full):.2f} deg){_ceiling_note(ac, op)}",
                        "thrust", math.degrees(op.gamma - g_full))
    if op.gamma < g_idle:
        raise TrimError(f"idle: gamma {math.degrees(op.gamma):.2f} deg is steeper than the idle "
                        f"glide {math.degrees(g_idle):.2f} deg at {op.speed:.1f} m/s {where} "
                        f"(by {math.degrees(g_idle - op.gamma):.2f} deg)", "idle",
                        math.degrees(g_idle - op.gamma))


def trim_batch(ac, speeds, altitudes, masses=None, gammas=None, p=None, throttle=None):
    """Trim many (V, h, m, gamma) points with one mapped rootfinder (nothing rebuilt).

    Parameters are broadcast to a common 1-D shape. Returns a dict of arrays: ``alpha``,
    ``delta_e``, ``delta_T`` [rad, rad, -], ``gamma`` [rad], ``residual_norm``, ``converged``
    (residual below ``RESIDUAL_TOL``) and ``success`` (converged, 0 <= delta_T <= 1, below the
    stall angle and within the elevator limits, as :func:`trim` checks). Infeasible points
    are flagged, not raised; table-range warnings are not checked here. With ``throttle``
    given (scalar or array), the flight-path angle is solved for instead of the throttle
    (given-throttle variant).
    """
    p = np.asarray(ac.p_default if p is None else p, float)
    v = np.atleast_1d(np.asarray(speeds, float))
    h = np.atleast_1d(np.asarray(altitudes, float))
    m = np.atleast_1d(np.asarray(ac.default_mass() if masses is None else masses, float))
    gm = np.atleast_1d(np.asarray(0.0 if gammas is None else gammas, float))
    dtv = np.atleast_1d(np.asarray(0.0 if throttle is None else throttle, float))
    try:
        v, h, m, gm, dtv = np.broadcast_arrays(v, h, m, gm, dtv)
    except ValueError:
        given = (("speeds", v), ("altitudes", h), ("masses", m), ("gammas", gm),
                 *((("throttle", dtv),) if throttle is not None else ()))
        shapes = ", ".join(f"{k} {a.shape}" for k, a in given)
        raise TrimError(f"request: trim_batch takes its points element by element, and "
                        f"{shapes} do not broadcast to one shape (a grid: numpy.meshgrid, "
                        "then ravel)", "request") from None
    n = v.size
    variant = "speed" if throttle is None else "throttle"
    m_ker, m_h2 = ac.fuel_split(m, p[_P_M0])
    pp = eq.pack_op(variant, {"V": v, "gamma": gm, "delta_T": dtv, "altitude": h,
                              "m_ker": m_ker, "m_H2": m_h2}, p)
    free = eq.free_vector(variant)
    third = "delta_T" if throttle is None else "gamma"
    g0 = np.zeros((len(free), n))
    g0[free.index("alpha")], g0[free.index("delta_e")] = _guess(ac, v, h, m, gm, p)
    g0[free.index(third), :] = 0.5 if throttle is None else 0.0
    zf = np.array(eq.rootfinder_map(ac, variant, n)(g0, pp))
    res = np.array(eq.residual_map(ac, variant, n)(zf, pp))
    rnorm = np.linalg.norm(res, axis=0)
    a_stall = _alpha_stall_table(ac)
    zs = free.unpack(zf)
    if throttle is None:
        dt_out, gam_out = zs["delta_T"], gm.copy()
    else:
        dt_out, gam_out = dtv.copy(), zs["gamma"]
    converged = (rnorm < RESIDUAL_TOL) & np.all(np.isfinite(zf), axis=0)
    de_min, de_max = ac.operating_limits()[2:4]
    alpha, de = zs["alpha"], zs["delta_e"]
    a_lo = math.radians(ac.dataset.tables["CL"].ranges[0][0])  # not inverted (_upright)
    ok = (converged & (dt_out >= -1e-9) & (dt_out <= 1.0 + 1e-9) & (alpha <= a_stall)
          & (alpha >= a_lo) & (de >= de_min) & (de <= de_max))
    return {"speed": v.copy(), "altitude": h.copy(), "mass": m.copy(), "gamma": gam_out,
            "alpha": alpha, "delta_e": de, "delta_T": dt_out, "residual_norm": rnorm,
            "converged": converged, "success": ok}


def trim_sensitivity(ac, op):
    """Derivatives of the trim unknowns with respect to the operating point.

    Returns a dict ``{unknown: {"speed": d/dV [per m/s], "gamma": d/dgamma [per rad],
    "altitude": d/dh [per m], "mass": d/dm [per kg]}}`` for the three solved unknowns of
    ``op.variant``, by the implicit function theorem through CasADi.
    """
    variant = op.variant
    free, pvec = eq.free_vector(variant), eq.op_vector(variant)
    pp = _op_params(ac, variant, op.speed, op.gamma, op.throttle, op.altitude, op.mass, op.p)
    z = {"alpha": op.alpha, "delta_e": op.elevator, "delta_T": op.throttle, "gamma": op.gamma,
         "V": op.speed}
    z0 = eq.pack_free(variant, {n: z[n] for n in free.names})
    _, jac = eq.sensitivity_function(ac, variant)(z0, pp)
    cols = pvec.unpack(np.array(jac).T)  # {P name: d zfree / d that entry}
    share = ac.hydrogen_share
    dmass = cols["m_ker"] * (1.0 - share) + cols["m_H2"] * share
    names = {"V": "speed", "gamma": "gamma", "delta_T": "throttle"}
    out = {}
    for i, n in enumerate(free.names):
        d = {names[f]: float(cols[f][i]) for f in eq.VARIANTS[variant]}
        d.update(altitude=float(cols["altitude"][i]), mass=float(dmass[i]))
        out[n] = d
    return out
