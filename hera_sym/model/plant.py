"""3-DoF variable-mass equations of motion as one ``casadi.Function``, paper Eq. 1-12.

State (Eq. 10, with the mass split into its fuels)::

    x = [u [m/s], w [m/s], q [rad/s], x_E [m], z_E [m], theta [rad], m_ker [kg], m_H2 [kg]]

with m = m_0 + m_ker + m_H2 and h = -z_E. Inputs (Eq. 11): u = [delta_e [rad], delta_T [-]].
Design parameters p (defaults from ``aircraft.toml``)::

    p = [m_0 zero-fuel mass [kg], S wing area [m^2], lift scale [-],
         thermal power scale [-], electric power scale [-]]

I_yy scales with the total mass: I_yy = I_yy(MTOM) * m / MTOM. The vectors are declared once
as :class:`~hera_sym.core.signals.NamedVector` (``STATES``, ``INPUTS``, ``PARAMS``); nothing here
slices them by position.

Empty tanks: the plant does not model a flame-out (a fuel cut is a switch, and the closed loop
is smooth), so a fuel state would keep falling below zero. The outputs ``fuel_kerosene`` and
``fuel_h2`` [kg] expose what remains; the simulation watches them and stops with a named
error at the time a tank runs dry.

The alpha-dot terms of Eq. A2-A3 make Eq. 1 implicit in (u_dot, w_dot). They are linear in
alpha_dot: with lambda = qbar S C_L,alphadot c/(2V) and alpha_dot0 the rate computed without
them, alpha_dot = alpha_dot0 / (1 + lambda/(m V)) exactly (derivation in tables/README.md).
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np

from hera_sym.core.signals import NamedVector, Signal
from hera_sym.model import aero, propulsion
from hera_sym.model.atmosphere import G0, cas_from_tas, isa
from hera_sym.model.data import load_dataset
from hera_sym.model.tables import TableSet

STATES = NamedVector("x", [
    Signal("u", "m/s", description="body-axis forward velocity"),
    Signal("w", "m/s", description="body-axis downward velocity"),
    Signal("q", "rad/s", description="pitch rate"),
    Signal("x_E", "m", description="north position (Earth axes)"),
    Signal("z_E", "m", description="down position (Earth axes), h = -z_E"),
    Signal("theta", "rad", description="pitch attitude"),
    Signal("m_ker", "kg", description="kerosene on board"),
    Signal("m_H2", "kg", description="hydrogen on board"),
])
INPUTS = NamedVector("u", [
    Signal("delta_e", "rad", description="elevator deflection, trailing edge down > 0"),
    Signal("delta_T", "-", description="throttle, Eq. 13"),
])
# defaults of the first two come from the dataset (Aircraft.params)
# design parameters; the admissible ranges of the two scales are fixed here, those of the
# mass and the area are the aircraft's own (ZERO_FUEL_RANGE, AREA_RANGE: see Aircraft.params)
PARAMS = NamedVector("p", [
    Signal("zero_fuel_mass", "kg", description="zero-fuel mass m_0 (payload included)"),
    Signal("wing_area", "m^2", description="wing reference area S"),
    Signal("lift_scale", "-", 1.0, "multiplier of the lift table (scales C_L,max)", 0.5, 2.0),
    Signal("thermal_power_scale", "-", 1.0, "multiplier of P_TE,max", 0.1, 4.0),
    Signal("electric_power_scale", "-", 1.0, "multiplier of P_EM,max", 0.1, 4.0),
])
ZERO_FUEL_RANGE = (0.4, 1.0)  # zero_fuel_mass as a fraction of the MTOM (the dataset's range)
AREA_RANGE = (0.5, 2.0)  # wing_area as a multiple of the dataset's
STATE_NAMES, STATE_UNITS = STATES.names, STATES.units
INPUT_NAMES, INPUT_UNITS = INPUTS.names, INPUTS.units
PARAM_NAMES, PARAM_UNITS = PARAMS.names, PARAMS.units
OUTPUTS = NamedVector("y", [  # the plant's named outputs
    Signal("V", "m/s", description="true airspeed"),
    Signal("alpha", "rad", description="angle of attack"),
    Signal("gamma", "rad", description="flight-path angle"),
    Signal("h", "m", description="geometric altitude"),
    Signal("theta", "rad", description="pitch attitude"),
    Signal("q", "rad/s", description="pitch rate"),
    Signal("mach", "-", description="Mach number"),
    Signal("cas", "m/s", description="calibrated airspeed"),
    Signal("mass", "kg", description="total mass"),
    Signal("Iyy", "kg*m^2", description="pitch moment of inertia"),
    Signal("thrust", "N", description="total thrust"),
    Signal("drag", "N", description="drag"),
    Signal("lift", "N", description="lift"),
    Signal("CL", "-", description="lift coefficient"),
    Signal("CD", "-", description="drag coefficient"),
    Signal("CM", "-", description="pitching-moment coefficient"),
    Signal("alpha_dot", "rad/s", description="angle-of-attack rate"),
    Signal("P_TE", "W", description="thermal engine power per unit (idle offtake included)"),
    Signal("P_TE_prop", "W", description="propulsive thermal engine power per unit"),
    Signal("P_EM", "W", description="electric motor power per unit"),
    Signal("P_sh", "W", description="shaft power per unit"),
    Signal("P_TE_max", "W", description="available thermal engine power per unit"),
    Signal("P_EM_max", "W", description="available electric power per unit"),
    Signal("Phi", "-", description="hybridization P_EM / (P_TE_prop + P_EM), P_TE_prop the "
           "thermal engine's propulsive power (Eq. 14)"),
    Signal("mdot_ker", "kg/s", description="kerosene flow (all engines)"),
    Signal("mdot_h2", "kg/s", description="hydrogen flow (all fuel cells)"),
    Signal("load_factor", "-", description="load factor"),
    Signal("V_dot", "m/s^2", description="airspeed rate"),
    Signal("h_dot", "m/s", description="climb rate"),
    Signal("E_dot", "-", description="specific total energy rate (gamma + Vdot/g)"),
    Signal("rho", "kg/m^3", description="air density"),
    Signal("qbar", "Pa", description="dynamic pressure"),
    Signal("fuel_kerosene", "kg", description="kerosene on board"),
    Signal("fuel_h2", "kg", description="hydrogen on board"),
])
SUPERVISORY = NamedVector("s", [  # the power plant's optional energy-management input
    Signal("Phi_c", "-", 0.0, "commanded power split P_EM / (P_TE,prop + P_EM)", 0.0, 1.0),
    Signal("split_command", "-", 0.0, "blend of Phi_c into the deck's split: 0 the deck's "
           "Phi(delta_T, h, M), 1 the command's", 0.0, 1.0),
])
OUTPUT_UNITS = dict(zip(OUTPUTS.names, OUTPUTS.units, strict=True))


def forces_and_rates(const, tables, x, u, p, split=None, supervisory=None):
    """Symbolic right-hand side and named outputs (dict) of the plant at (x, u, p);
    ``split``: a commanded power split Phi [-] in place of the deck's table;
    ``supervisory``: ``(Phi_c, b)`` blended into the deck's (see
    :func:`hera_sym.model.propulsion.powerplant`)."""
    geo, mass_c, aero_c, prop_c = (const["geometry"], const["mass"], const["aero"],
                                   const["propulsion"])
    xs, us, ps = STATES.unpack(x), INPUTS.unpack(u), PARAMS.unpack(p)
    uu, ww, q, ze, theta = xs["u"], xs["w"], xs["q"], xs["z_E"], xs["theta"]
    m_ker, m_h2 = xs["m_ker"], xs["m_H2"]
    de, dt = us["delta_e"], us["delta_T"]
    m_zf, area, lift_scale = ps["zero_fuel_mass"], ps["wing_area"], ps["lift_scale"]
    k_te, k_em = ps["thermal_power_scale"], ps["electric_power_scale"]
    chord = geo["mean_chord"]
    e_t = geo["thrust_eccentricity"]
    mu_t = math.radians(geo["thrust_inclination"])

    h = -ze
    speed = ca.sqrt(uu * uu + ww * ww)
    alpha = ca.atan2(ww, uu)
    mass = m_zf + m_ker + m_h2
    iyy = mass_c["pitch_inertia_mtom"] * mass / mass_c["mtom"]
    _, _, rho, a_snd = isa(h)
    qbar = 0.5 * rho * speed * speed

    cl0, cd, cm0 = aero.static_coefficients(tables, alpha, de, lift_scale)
    dcl_q, dcm_q, cl_ad, cm_ad = aero.rate_terms(aero_c, q, speed, chord)
    pp = propulsion.powerplant(tables, prop_c, dt, speed, h, a_snd, k_te, k_em, split,
                               supervisory)
    thrust = pp["thrust"]

    lift0 = qbar * area * (cl0 + dcl_q)
    drag = qbar * area * cd
    sa, ca_ = ca.sin(alpha), ca.cos(alpha)
    fx = -drag * ca_ + lift0 * sa + thrust * math.cos(mu_t)  # Eq. 2, 5
    fz = -drag * sa - lift0 * ca_ - thrust * math.sin(mu_t)
    udot0 = -G0 * ca.sin(theta) + fx / mass - q * ww  # Eq. 1 without alpha-dot lift
    wdot0 = G0 * ca.cos(theta) + fz / mass + q * uu
    adot0 = (uu * wdot0 - ww * udot0) / (speed * speed)
    lam = qbar * area * cl_ad  # lift per unit alpha-dot [N/(rad/s)]
    adot = adot0 / (1.0 + lam / (mass * speed))
    udot = udot0 + lam * adot * sa / mass
    wdot = wdot0 - lam * adot * ca_ / mass
    cl = cl0 + dcl_q + cl_ad * adot
    cm = cm0 + dcm_q + cm_ad * adot
    qdot = (qbar * area * chord * cm + thrust * e_t) / iyy  # Eq. 1, 6-8
    gamma = theta - alpha
    xdot = STATES.vertcat({
        "u": udot, "w": wdot, "q": qdot,
        "x_E": speed * ca.cos(gamma), "z_E": -speed * ca.sin(gamma), "theta": q,  # Eq. 9
        "m_ker": -pp["mdot_ker"], "m_H2": -pp["mdot_h2"],  # Eq. 12
    })
    vdot = (uu * udot + ww * wdot) / speed
    hdot = speed * ca.sin(gamma)
    lift = qbar * area * cl
    fz_total = fz - lam * adot * ca_
    cas = cas_from_tas(speed, h)
    out = {
        "V": speed, "alpha": alpha, "gamma": gamma, "h": h, "theta": theta, "q": q,
        "mach": pp["mach"], "cas": cas, "mass": mass, "Iyy": iyy, "thrust": thrust,
        "drag": drag, "lift": lift, "CL": cl, "CD": cd, "CM": cm, "alpha_dot": adot,
        "P_TE": pp["P_TE"], "P_TE_prop": pp["P_TE_prop"], "P_EM": pp["P_EM"],
        "P_sh": pp["P_sh"],
        "P_TE_max": pp["P_TE_max"], "P_EM_max": pp["P_EM_max"], "Phi": pp["Phi"],
        "mdot_ker": pp["mdot_ker"], "mdot_h2": pp["mdot_h2"],
        "load_factor": -fz_total / (mass * G0), "V_dot": vdot, "h_dot": hdot,
        "E_dot": hdot / speed + vdot / G0, "rho": rho, "qbar": qbar,
        "fuel_kerosene": m_ker, "fuel_h2": m_h2,
    }
    return xdot, out


class Aircraft:
    """The plant of one dataset: ``f(x, u, p) -> xdot`` and named outputs.

    Build it with :meth:`load` (cached per dataset folder); every CasADi object is built
    once here and reused by trim, linearization, envelope and simulation.

    Attributes
    ----------
    f : casadi.Function
        ``f(x[8], u[2], p[5]) -> xdot[8]``, units as in the module docstring.
    outputs : casadi.Function
        ``outputs(x, u, p)`` with one named output per signal of :data:`OUTPUTS`.
    queries : casadi.Function
        ``queries(x, u, p) -> raw table query values`` (:attr:`query_labels`, within
        :attr:`query_low` and :attr:`query_high` inside the data); see :meth:`range_queries`.
    params : NamedVector
        The design parameters with this dataset's defaults (``PARAMS`` with the zero-fuel
        mass and wing area of ``aircraft.toml``).
    p_default : ndarray
        ``params.defaults``.
    """

    def __init__(self, dataset):
        self.dataset = dataset
        self.const = dataset.const
        self.tables = TableSet(dataset)
        x, u, p = STATES.sym(), INPUTS.sym(), PARAMS.sym()
        xdot, out = forces_and_rates(self.const, self.tables, x, u, p)
        self.x_sym, self.u_sym, self.p_sym = x, u, p
        self.xdot_sym, self.out_sym = xdot, out
        names_in = ["x", "u", "p"]
        self.f = ca.Function("f", [x, u, p], [xdot], names_in, ["xdot"])
        self.output_names = tuple(out)
        self.outputs = ca.Function("outputs", [x, u, p], list(out.values()), names_in,
                                   list(out))
        labels, exprs, lows, highs = self.tables.distinct_queries()
        self.query_labels = labels
        self.query_low = np.array(lows)
        self.query_high = np.array(highs)
        self.queries = ca.Function("queries", [x, u, p], [ca.vertcat(*exprs)], names_in, ["q"])
        # the plant with a supervisory power split (Phi_c [-], blend b [-]; b = 0: the deck's)
        s = SUPERVISORY.sym()
        self.tables.reset_queries()
        xdot_s, out_s = forces_and_rates(self.const, self.tables, x, u, p,
                                         supervisory=(s[0], s[1]))
        # its range check: the same tables queried, the powers those of the split it flies
        labels_s, exprs_s, *_ = self.tables.distinct_queries()
        if labels_s != labels:
            raise RuntimeError("the supervised plant queries other tables than the deck's")
        self.queries_supervised = ca.Function("queries_supervised", [x, u, p, s],
                                              [ca.vertcat(*exprs_s)], names_in + ["s"], ["q"])
        self.tables.reset_queries()  # later graphs' queries are not the plant's range check
        self.f_supervised = ca.Function("f_supervised", [x, u, p, s], [xdot_s],
                                        names_in + ["s"], ["xdot"])
        self.outputs_supervised = ca.Function("outputs_supervised", [x, u, p, s],
                                              list(out_s.values()), names_in + ["s"],
                                              list(out_s))
        mtom, area = self.const["mass"]["mtom"], self.const["geometry"]["wing_area"]
        self.params = PARAMS.with_defaults({
            "zero_fuel_mass": self.const["mass"]["zero_fuel_mass"],
            "wing_area": area}).with_ranges({
                "zero_fuel_mass": tuple(f * mtom for f in ZERO_FUEL_RANGE),
                "wing_area": tuple(f * area for f in AREA_RANGE)})
        self.p_default = self.params.defaults

    @classmethod
    def load(cls, path=None):
        """The aircraft of the dataset folder ``path`` (default: bundled ``tables/uera``)."""
        return _load_cached(str(path) if path is not None else None)

    # -- helpers ---------------------------------------------------------------------------
    @property
    def mtom(self):
        """Maximum take-off mass [kg]."""
        return self.const["mass"]["mtom"]

    @property
    def zero_fuel_mass(self):
        """Zero-fuel mass m_0 [kg]."""
        return self.const["mass"]["zero_fuel_mass"]

    @property
    def hydrogen_share(self):
        """Hydrogen fraction of the fuel mass [-], from the default fuel load."""
        m = self.const["mass"]
        return m["hydrogen_default"] / (m["kerosene_default"] + m["hydrogen_default"])

    def fuel_split(self, mass, zero_fuel_mass=None):
        """Split the fuel of total ``mass`` [kg] into (m_ker, m_H2) [kg] in the ratio of the
        default fuel load of ``aircraft.toml`` (:attr:`hydrogen_share`)."""
        m0 = self.zero_fuel_mass if zero_fuel_mass is None else zero_fuel_mass
        fuel = mass - m0
        return fuel * (1.0 - self.hydrogen_share), fuel * self.hydrogen_share

    def tank_limits(self):
        """(kerosene, hydrogen) [kg]: the most each tank takes, its capacity to round-off
        (the one limit every fuel load is checked against: :meth:`over_capacity`, the FMU's
        states)."""
        m = self.const["mass"]
        return tuple(m[f"{fuel}_capacity"] * (1 + 1e-12) for fuel in ("kerosene", "hydrogen"))

    def over_capacity(self, kerosene_kg, hydrogen_kg):
        """The first fuel load above its tank (beyond round-off, :meth:`tank_limits`):
        ``(fuel, load_kg, capacity_kg)`` with fuel ``"kerosene"`` or ``"hydrogen"``; None when
        both fit."""
        m = self.const["mass"]
        for fuel, load, most in zip(("kerosene", "hydrogen"), (kerosene_kg, hydrogen_kg),
                                    self.tank_limits(), strict=True):
            if load > most:
                return fuel, float(load), float(m[f"{fuel}_capacity"])
        return None

    def default_mass(self):
        """Mass with the default fuel load [kg]."""
        m = self.const["mass"]
        return m["zero_fuel_mass"] + m["kerosene_default"] + m["hydrogen_default"]

    def evaluate(self, x, u, p=None):
        """Named outputs at (x, u, p) as a dict of floats."""
        p = self.p_default if p is None else p
        res = self.outputs(x=x, u=u, p=p)
        return {k: float(v) for k, v in res.items()}

    def range_queries(self, x, u, p, s=None):
        """The raw table queries (:attr:`query_labels`, in their order) of the plant at
        (x, u, p) as it flies: with the deck's power split, or with the supervisory split
        ``s`` (:data:`SUPERVISORY`: Phi_c [-], its blend [-]) where the plant takes one (the
        powers the thrust and fuel tables read are then that split's)."""
        if s is None:
            return self.queries(x, u, p)
        return self.queries_supervised(x, u, p, s)

    def operating_limits(self):
        """(V_MO CAS [m/s], M_MO [-], delta_e min [rad], delta_e max [rad])."""
        lim = self.const["limits"]
        return (lim["max_operating_cas"], lim["max_operating_mach"],
                math.radians(lim["min_elevator"]), math.radians(lim["max_elevator"]))


@lru_cache(maxsize=8)
def _load_cached(path):
    return Aircraft(load_dataset(path))
