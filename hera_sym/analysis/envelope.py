"""Flight-envelope boundaries solved on the model itself (numeric drivers).

Every boundary is one solve of the envelope NLP of :mod:`hera_sym.analysis.equilibrium` (steady,
wings-level trim equations as constraints), so it agrees with the plant by construction and
its gradient with respect to the design parameters comes out of CasADi (``lam_p``):

* ``stall``      V_S: min V in 1-g level flight (aerodynamic: C_L,max with the elevator that
                 trims there; the thrust it needs is not limited to full throttle). Every
                 force of that trim scales with the dynamic pressure, so V_S sqrt(rho) is the
                 same at every altitude; where the propulsion data end below the thrust the
                 stall needs (high up: the deck's throttle axis ends at 1.2), V_S is the one
                 solved in the densest air of the data, scaled by the density;
* ``min_level``  the smallest level-flight speed with delta_T <= 1 (= V_S until thrust runs
                 out near the ceiling);
* ``max_level``  thrust-limited maximum level speed (delta_T <= 1);
* ``gamma_max``  max gamma at full power over V, with alpha bounded by the stall angle (at
                 low altitude the optimum is at the stall speed, "decreasing with altitude",
                 Sect. 4.2; higher up it moves to somewhat faster speeds);
* ``roc``        max rate of climb V sin(gamma) and the speed V_y where it occurs;
* ``ceiling``    max altitude where the best rate of climb still reaches a residual value
                 (0 for the absolute ceiling, 200 ft/min for the service ceiling, Sect. 5);
* ``min_throttle`` the least throttle that holds a given flight-path angle (at the speed of
                 minimum power), used to explain an infeasible free-speed trim.

V_max is the smaller of the thrust-limited speed and the operating limits V_MO (CAS) and
M_MO of ``aircraft.toml``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hera_sym.analysis import equilibrium as eq
from hera_sym.core.caching import built_once
from hera_sym.core.errors import HeraError
from hera_sym.core.interrupts import raise_pending
from hera_sym.core.units import DEG_PER_RAD
from hera_sym.model.atmosphere import G0, density, isa, tas_from_cas
from hera_sym.model.plant import PARAMS

SERVICE_ROC = 200.0 * 0.3048 / 60.0  # residual rate of climb at the service ceiling [m/s]
GAMMA_BOUND = math.radians(35.0)  # |gamma| bound of the envelope NLP [rad]
MIN_SPEED = 20.0  # lowest speed the envelope NLP considers [m/s]
TOP_FRACTION = 0.995  # the envelope's top altitude / the absolute ceiling (level flight there)
# a stall throttle this close to the deck's highest is held by the data's end, not by the
# aerodynamics [-] (IPOPT lands within about 1e-8 of an active bound)
THROTTLE_END_TOL = 1e-6
# sensitivity key -> (design parameter of PARAMS, the dataset constant it scales, if any)
_SENSITIVITY_OF = {
    "mass_kg": ("zero_fuel_mass", None), "wing_area_m2": ("wing_area", None),
    "lift_scale": ("lift_scale", None),
    "thermal_power_w": ("thermal_power_scale", "thermal_power_sl"),
    "electric_power_w": ("electric_power_scale", "electric_power"),
}
DESIGN_PARAMS = tuple(_SENSITIVITY_OF)
_P_M0, _P_S, _P_CL = PARAMS.indices(("zero_fuel_mass", "wing_area", "lift_scale"))
# objective weights (equilibrium.ENV_WEIGHTS, the others 0); positive = minimize
_WEIGHTS = {kind: eq.ENV_WEIGHTS.pack(w) for kind, w in {
    "stall": {"weight_speed": 1.0}, "min_level": {"weight_speed": 1.0},
    "max_level": {"weight_speed": -1.0}, "gamma_max": {"weight_gamma": -1.0},
    "roc": {"weight_roc": -1.0}, "ceiling": {"weight_altitude": -1.0},
    "min_throttle": {"weight_throttle": 1.0},
}.items()}
# constraint bounds (equilibrium.ENV_CONSTRAINTS): trim equations = 0, rate of climb free
# unless a ceiling bounds it from below
_LBG = eq.ENV_CONSTRAINTS.pack({"u_dot": 0.0, "w_dot": 0.0, "q_dot": 0.0, "roc": -np.inf})
_UBG = eq.ENV_CONSTRAINTS.pack({"u_dot": 0.0, "w_dot": 0.0, "q_dot": 0.0, "roc": np.inf})
_G_ROC = eq.ENV_CONSTRAINTS.index("roc")
# the value reported, as (scale, sign) applied to the optimal objective
_VALUE = {
    "stall": eq.ENV_SCALE_V, "min_level": eq.ENV_SCALE_V, "max_level": -eq.ENV_SCALE_V,
    "gamma_max": -1.0, "roc": -eq.ENV_SCALE_ROC, "ceiling": -eq.ENV_SCALE_H,
    "min_throttle": 1.0,
}


class EnvelopeError(HeraError):
    """An envelope boundary could not be solved (the message says which and where)."""


class _BeyondDeck(EnvelopeError):
    """The stall's thrust is beyond the propulsion data (their throttle axis) there."""


@dataclass
class Boundary:
    """One envelope boundary.

    Attributes
    ----------
    kind : str
    value : the boundary in SI (V [m/s], gamma [rad], ROC [m/s], h [m], or delta_T [-] for
        ``min_throttle``)
    speed, altitude, alpha, elevator, throttle, gamma : the solution point (SI)
    sensitivities : d value / d design parameter, keys ``DESIGN_PARAMS``: per kg of total
        mass (zero-fuel mass raised at a fixed fuel load), per m^2 of wing area, per unit of
        lift scale, per W of rated thermal and of rated electric power per unit
    w : the scaled NLP solution (an :data:`hera_sym.analysis.equilibrium.ENV_VARS` array), a warm
        start for a neighbouring boundary
    beyond_deck : a stall whose thrust is beyond the propulsion data at :attr:`altitude`:
        solved at the data's lowest altitude (the densest air) and scaled by the density
        (``throttle`` is then the deck's highest, less than the stall needs)
    """

    kind: str
    value: float
    speed: float
    altitude: float
    alpha: float
    elevator: float
    throttle: float
    gamma: float
    mass: float
    sensitivities: dict = field(default_factory=dict)
    w: np.ndarray = None
    beyond_deck: bool = False


def operating_speed_limit(ac, h):
    """min(V_MO as TAS, M_MO a) [m/s] at altitude h [m]."""
    vmo_cas, mmo = ac.operating_limits()[0:2]
    return min(tas_from_cas(vmo_cas, h), mmo * float(isa(h)[3]))


def solve_boundary(ac, kind, mass, altitude=None, p=None, x0=None, roc=None, alpha_max=None,
                   gamma=0.0):
    """Solve one envelope boundary; see the module docstring for ``kind``.

    Parameters
    ----------
    kind : one of ``stall, min_level, max_level, gamma_max, roc, ceiling, min_throttle``
    mass : total mass [kg]
    p : design parameters (default ``ac.p_default``)
    altitude : h [m] (not for ``ceiling``)
    roc : residual rate of climb [m/s] for ``ceiling`` (default: service, 200 ft/min)
    alpha_max : upper bound on alpha [rad] (default: the angle of the 1-g stall)
    x0 : optional initial scaled NLP variables (warm start)
    gamma : flight-path angle [rad] held by ``min_throttle``

    Returns
    -------
    :class:`Boundary`; raises :class:`EnvelopeError` if the NLP does not converge.
    """
    p = np.asarray(ac.p_default if p is None else p, float)
    h_lo, h_hi = ac.dataset.tables["thrust"].ranges[2]
    if altitude is not None and not h_lo <= altitude <= h_hi:
        raise EnvelopeError(f"envelope: altitude {altitude:g} m is outside the propulsion data "
                            f"[{h_lo:g}, {h_hi:g}] m")
    solver = eq.envelope_nlp(ac)
    m_ker, m_h2 = ac.fuel_split(mass, p[_P_M0])
    par = eq.env_params(m_ker, m_h2, p, _WEIGHTS[kind])
    de_min, de_max = ac.operating_limits()[2:4]
    if alpha_max is None:
        alpha_max = math.inf if kind == "stall" else stall_alpha(ac)
    # bounds from the data: speeds of the thrust deck, angles of the lift table, throttles of
    # the power-split table (beyond them the tables are clipped, not data)
    v_lo, v_hi = ac.dataset.tables["thrust"].ranges[0]
    a_lo, a_hi = (math.radians(x) for x in ac.dataset.tables["CL"].ranges[0])
    t_lo, t_hi = ac.dataset.tables["Phi"].ranges[0]
    # bounds in SI (equilibrium.env_pack scales them)
    lbx = {"alpha": a_lo, "delta_e": de_min, "delta_T": 0.0, "gamma": -GAMMA_BOUND,
           "V": max(v_lo, MIN_SPEED), "h": h_lo}
    ubx = {"alpha": min(alpha_max, a_hi), "delta_e": de_max,
           "delta_T": t_hi if kind == "stall" else 1.0, "gamma": GAMMA_BOUND, "V": v_hi,
           "h": h_hi}
    lbg = _LBG.copy()
    if kind in ("stall", "min_level", "max_level"):
        lbx["gamma"] = ubx["gamma"] = 0.0
    if kind == "min_throttle":
        lbx["gamma"] = ubx["gamma"] = gamma
        lbx["delta_T"] = t_lo  # so that "less than idle" is an answer, not an infeasible NLP
    if kind != "ceiling":
        lbx["h"] = ubx["h"] = altitude
    else:
        lbg[_G_ROC] = SERVICE_ROC if roc is None else roc
    if x0 is None:
        x0 = _initial(ac, kind, mass, altitude, p)
    sol = solver(x0=x0, p=par, lbx=eq.env_pack(lbx), ubx=eq.env_pack(ubx),
                 lbg=lbg, ubg=_UBG)
    st = solver.stats()
    w = np.array(sol["x"]).ravel()
    where = f"{mass:g} kg" + (f" and {altitude:g} m" if altitude is not None else "")
    success = st.get("success", False)
    if not success:
        raise_pending()  # Ctrl-C inside IPOPT: an interrupt, not a missing boundary
    at_end = kind == "stall" and success and \
        eq.env_point(w)["delta_T"] >= t_hi - THROTTLE_END_TOL
    beyond = f"the thrust it needs is beyond the propulsion data's throttle {t_hi:g}"
    if kind == "stall" and (at_end or not success) and altitude != h_lo:
        # held by the data's end (or lost near it, as the scaled point then shows): the stall
        # solved in the densest air, scaled
        scaled = _stall_scaled(ac, mass, altitude, p, alpha_max, h_lo, success)
        if scaled is not None:
            return scaled
    if at_end:
        raise _BeyondDeck(f"envelope: stall boundary not found at {where} ({beyond} "
                          f"{'in their densest air' if altitude == h_lo else 'there'})")
    if not success:
        raise EnvelopeError(f"envelope: {kind} boundary not found at {where} "
                            f"({st.get('return_status')})")
    scale = _VALUE[kind]
    value = scale * float(sol["f"])
    lam_p = np.array(sol["lam_p"]).ravel()  # an ENV_PARAMS vector
    prop = ac.const["propulsion"]
    sens = {}
    for key, (name, rated) in _SENSITIVITY_OF.items():
        # d(value)/dp: lam_p is minus the objective's gradient in p
        d = -scale * lam_p[eq.ENV_PARAMS.index(name)]
        sens[key] = float(d if rated is None else d / prop[rated])
    pt = eq.env_point(w)
    return Boundary(kind=kind, value=value, speed=pt["V"], altitude=pt["h"], alpha=pt["alpha"],
                    elevator=pt["delta_e"], throttle=pt["delta_T"], gamma=pt["gamma"],
                    mass=float(mass), sensitivities=sens, w=w)


def _stall_scaled(ac, mass, altitude, p, alpha_max, h_ref, converged):
    """The 1-g stall at ``altitude`` where the propulsion data end below its thrust: solved
    at ``h_ref`` (the data's lowest altitude, the densest air) and scaled by the density.
    The stall trim's forces (lift, drag, the thrust that balances them, the pitching moments)
    all scale with the dynamic pressure, so its angles and qbar = rho V_S^2 / 2 do not depend
    on the altitude; so do the sensitivities, scaled with V_S. After a solve that did not
    converge (``converged`` False) the scaled point must show it: the deck's highest throttle
    decelerates it; else, and when the reference fails too, None (the caller's error)."""
    try:
        ref = solve_boundary(ac, "stall", mass, h_ref, p=p, alpha_max=alpha_max)
    except EnvelopeError as err:
        if not converged and not isinstance(err, _BeyondDeck):
            return None
        why = "its thrust is beyond the propulsion data there" if converged else "not converged"
        raise EnvelopeError(f"envelope: stall boundary not found at {mass:g} kg and "
                            f"{altitude:g} m ({why}), nor at "
                            f"{str(err).split(' not found at ', 1)[-1]}") from None
    t_hi = ac.dataset.tables["Phi"].ranges[0][1]
    k = math.sqrt(float(density(h_ref)) / float(density(altitude)))
    v = ref.value * k
    if not converged and _stall_excess(ac, ref, v, altitude, t_hi, p) >= 0.0:
        return None  # the deck holds this stall: the solve failed for another reason
    w = eq.env_pack({"V": v, "h": altitude, "delta_T": t_hi}, base=ref.w)
    return Boundary(kind="stall", value=v, speed=v, altitude=float(altitude), alpha=ref.alpha,
                    elevator=ref.elevator, throttle=t_hi, gamma=0.0, mass=float(mass),
                    sensitivities={key: d * k for key, d in ref.sensitivities.items()}, w=w,
                    beyond_deck=True)


def _stall_excess(ac, ref, speed, altitude, throttle, p):
    """dV/dt [m/s^2] at the stall ``ref``'s angles flown at ``speed`` and ``altitude`` with
    ``throttle``: below zero where that throttle's thrust is less than the stall needs."""
    m_ker, m_h2 = ac.fuel_split(ref.mass, p[_P_M0])
    x, u = eq.state_from_trim({"alpha": ref.alpha, "delta_e": ref.elevator,
                               "delta_T": throttle, "gamma": 0.0, "V": speed},
                              altitude, m_ker, m_h2)
    outs = ac.outputs(x, u, p)
    return float(outs[ac.output_names.index("V_dot")])


@built_once
def stall_alpha(ac):
    """Angle of attack at the 1-g stall [rad] (cached; independent of h and m)."""
    b = solve_boundary(ac, "stall", ac.default_mass(), 0.0, alpha_max=math.inf)
    return b.alpha


def _initial(ac, kind, mass, altitude, p):
    h = 3000.0 if altitude is None else altitude
    tab = ac.dataset.tables["CL"]
    clmax = float(np.max(tab.values)) * p[_P_CL]
    vs = math.sqrt(2.0 * mass * G0 / (float(density(h)) * p[_P_S] * clmax))
    v = {"stall": 1.05, "min_level": 1.05, "max_level": 2.2, "gamma_max": 1.1,
         "roc": 1.4, "ceiling": 1.4, "min_throttle": 1.4}[kind] * vs
    a_deg = {"stall": 13.0, "min_level": 13.0, "gamma_max": 13.0}.get(kind, 4.0)
    return eq.env_pack({"alpha": math.radians(a_deg), "delta_e": math.radians(-4.0),
                        "delta_T": 0.6, "gamma": 0.0, "V": v, "h": h})


def stall_speed(ac, altitude, mass, p=None):
    """1-g stall speed: a :class:`Boundary` with ``speed`` = V_S [m/s]; raises
    :class:`EnvelopeError` when it cannot be solved."""
    return solve_boundary(ac, "stall", mass, altitude, p=p)


def max_speed(ac, altitude, mass, p=None):
    """V_max [m/s]: min of the thrust-limited level speed and V_MO/M_MO; returns
    ``(v_max, thrust_limited_boundary, operating_limit)``."""
    b = solve_boundary(ac, "max_level", mass, altitude, p=p)
    lim = operating_speed_limit(ac, altitude)
    return min(b.value, lim), b, lim


def ceilings(ac, mass, p=None):
    """(service, absolute) ceilings as :class:`Boundary` objects (value = h [m])."""
    service = solve_boundary(ac, "ceiling", mass, p=p, roc=SERVICE_ROC)
    absolute = solve_boundary(ac, "ceiling", mass, p=p, roc=0.0, x0=service.w)
    return service, absolute


def _solve_first(ac, kind, mass, h, p, starts):
    """Solve from the first initial guess that converges (None = the default guess)."""
    err = None
    for x0 in starts:
        try:
            return solve_boundary(ac, kind, mass, h, p=p, x0=x0)
        except EnvelopeError as e:
            err = e
    raise err


@dataclass
class Envelope:
    """The level-flight envelope of one mass on an altitude grid: arrays over ``altitude``
    [m] in SI units (speeds [m/s], rates of climb [m/s], angles [rad]) and the ceilings and
    sea-level points as :class:`Boundary` objects."""

    mass: float
    altitude: np.ndarray
    stall_speed: np.ndarray
    min_level_speed: np.ndarray
    max_speed: np.ndarray
    max_thrust_speed: np.ndarray
    operating_speed: np.ndarray
    max_roc: np.ndarray
    best_climb_speed: np.ndarray
    gamma_max: np.ndarray
    gamma_max_speed: np.ndarray
    service_ceiling: Boundary
    absolute_ceiling: Boundary
    sea_level: dict

    def summary(self):
        """Dict with the JSON keys of ``hera-sym envelope``."""
        scal = {
            "service_ceiling_m": self.service_ceiling,
            "absolute_ceiling_m": self.absolute_ceiling,
            "stall_speed_sl_mps": self.sea_level["stall"],
            "max_roc_sl_mps": self.sea_level["roc"],
            "gamma_max_sl_deg": self.sea_level["gamma_max"],
        }
        sens = {}
        for key, b in scal.items():
            k = DEG_PER_RAD if key.endswith("_deg") else 1.0
            sens[key] = {f"per_{n}": k * v for n, v in b.sensitivities.items()}
        return {
            "mass_kg": self.mass,
            "altitude_m": self.altitude.tolist(),
            "stall_speed_mps": self.stall_speed.tolist(),
            "min_level_speed_mps": self.min_level_speed.tolist(),
            "max_speed_mps": self.max_speed.tolist(),
            "max_thrust_speed_mps": self.max_thrust_speed.tolist(),
            "max_roc_mps": self.max_roc.tolist(),
            "best_climb_speed_mps": self.best_climb_speed.tolist(),
            "gamma_max_deg": np.degrees(self.gamma_max).tolist(),
            "service_ceiling_m": self.service_ceiling.value,
            "absolute_ceiling_m": self.absolute_ceiling.value,
            "stall_speed_sl_mps": self.sea_level["stall"].value,
            "max_roc_sl_mps": self.sea_level["roc"].value,
            "gamma_max_sl_deg": math.degrees(self.sea_level["gamma_max"].value),
            "sensitivities": sens,
        }


def envelope(ac, mass, n_altitudes=40, p=None):
    """Solve the whole envelope of ``mass`` [kg] on ``n_altitudes`` altitudes from sea level
    to :data:`TOP_FRACTION` of the absolute ceiling (warm-started from one altitude to the
    next)."""
    p = np.asarray(ac.p_default if p is None else p, float)
    if not ac.zero_fuel_mass <= mass <= ac.mtom:
        raise EnvelopeError(f"envelope: mass {mass:g} kg outside [{ac.zero_fuel_mass:g}, "
                            f"{ac.mtom:g}] kg (zero-fuel mass, MTOM)")
    service, absolute = ceilings(ac, mass, p)
    top = absolute.value
    alts = np.linspace(0.0, top * TOP_FRACTION, n_altitudes)
    res = {k: [] for k in ("stall", "min_level", "max_level", "gamma_max", "roc")}
    prev = {}
    sea = {}
    for h in alts:
        for kind in res:
            # warm start from the previous altitude, then a cold start, then the ceiling point
            starts = []
            for w in (prev.get(kind), None, absolute.w):
                starts.append(None if w is None else eq.env_pack({"h": h}, base=w))
            b = _solve_first(ac, kind, mass, h, p, starts)
            prev[kind] = b.w
            res[kind].append(b)
            if h == 0.0:
                sea[kind] = b
    lim = np.array([operating_speed_limit(ac, h) for h in alts])
    vthr = np.array([b.value for b in res["max_level"]])
    return Envelope(
        mass=float(mass), altitude=alts,
        stall_speed=np.array([b.value for b in res["stall"]]),
        min_level_speed=np.array([b.value for b in res["min_level"]]),
        max_speed=np.minimum(vthr, lim), max_thrust_speed=vthr, operating_speed=lim,
        max_roc=np.array([b.value for b in res["roc"]]),
        best_climb_speed=np.array([b.speed for b in res["roc"]]),
        gamma_max=np.array([b.value for b in res["gamma_max"]]),
        gamma_max_speed=np.array([b.speed for b in res["gamma_max"]]),
        service_ceiling=service, absolute_ceiling=absolute, sea_level=sea)
