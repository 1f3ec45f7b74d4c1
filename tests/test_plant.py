"""Right-hand side f(x, u, p) against an independent numpy evaluation of Eq. 1-14, and the
physical invariances and energy balance it must satisfy."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from hera_sym.model.plant import OUTPUT_UNITS, STATE_NAMES
from hera_sym.model.propulsion import SPLIT_WIDTH
from hera_sym.model.tables import CLIP_FRACTION  # documented width of the smooth range clip

G = 9.80665
R = 287.05287


# -- independent reference -----------------------------------------------------------------
def isa_troposphere(z):
    h = 6356766.0 * z / (6356766.0 + z)  # geometric -> geopotential altitude (ISO 2533)
    t = 288.15 - 0.0065 * h
    p = 101325.0 * (t / 288.15) ** (G / (R * 0.0065))
    return p / (R * t), math.sqrt(1.4 * R * t)


def smooth_clip(x, lo, hi, w=None):
    """Documented range handling of the table queries (tables.py): identity inside the
    range, bending over ``CLIP_FRACTION`` of the range at the edges (or over ``w``)."""
    w = CLIP_FRACTION * (hi - lo) if w is None else w

    return lo + softplus(x - lo, w) - softplus(x - hi, w)


def softplus(z, w):
    """Documented smooth ramp (smooth.py): w log(1 + exp(z/w)), overflow-safe."""
    return max(z, 0.0) + w * math.log1p(math.exp(-abs(z) / w))


def table(ac, name, *args):
    """Value of the table ``name`` read straight from its B-spline interpolant."""
    ranges = ac.dataset.tables[name].ranges
    q = [smooth_clip(a, lo, hi) for a, (lo, hi) in zip(args, ranges, strict=True)]
    return float(ac.tables.raw(name, q))


def table_raw(ac, name, *args):
    """Value of the table ``name`` at the raw (unclipped) query."""
    return float(ac.tables.raw(name, list(args)))


def reference_rhs(ac, x, u, p):
    """xdot of Eq. 1-12 written out by hand, with the exact alpha-dot solve of Eq. A2-A3."""
    c = ac.const
    geo, mc, ae, pr = c["geometry"], c["mass"], c["aero"], c["propulsion"]
    uu, ww, q, _xe, ze, theta, m_ker, m_h2 = x
    de, dt = u
    m0, area, k_cl, k_te, k_em = p
    chord = geo["mean_chord"]
    mu_t = math.radians(geo["thrust_inclination"])
    e_t = geo["thrust_eccentricity"]
    n = pr["units"]

    h = -ze
    v = math.hypot(uu, ww)
    alpha = math.atan2(ww, uu)
    m = m0 + m_ker + m_h2
    iyy = mc["pitch_inertia_mtom"] * m / mc["mtom"]
    rho, a_snd = isa_troposphere(h)
    qbar = 0.5 * rho * v * v
    mach = v / a_snd

    # aerodynamics, Eq. A1-A3 (tables in degrees)
    a_deg, de_deg = math.degrees(alpha), math.degrees(de)
    cl_static = k_cl * table(ac, "CL", a_deg, de_deg)
    cd = table(ac, "CD", a_deg, de_deg)
    cm_static = table(ac, "CM", a_deg, de_deg)
    qhat = q * chord / (2.0 * v)
    cl_no_adot = cl_static + ae["CL_q"] * qhat
    cm_no_adot = cm_static + ae["CM_q"] * qhat

    # power plant, Eq. 13-14 and Appendix B
    p_te_max = k_te * table(ac, "P_TE_max", h, mach)
    p_em_max = k_em * table(ac, "P_EM_max", h, mach)
    p_tot = dt * (p_te_max + p_em_max)
    phi_table = table(ac, "Phi", dt, h, mach)
    # the documented split limits (propulsion.py): P_EM within [P_tot - P_TE,max, P_EM,max]
    # the split limits at the scaled ratings minus their deviation at the nominal ones and
    # at idle (propulsion.py): exactly the table's split at the nominal ratings
    p_te_nom, p_em_nom = p_te_max / k_te, p_em_max / k_em

    def corr(x, tot, te, em):
        return smooth_clip(x, tot - te, em, SPLIT_WIDTH) - x

    p_tot_nom = dt * (p_te_nom + p_em_nom)
    p_em = (phi_table * p_tot + corr(phi_table * p_tot, p_tot, p_te_max, p_em_max)
            - corr(phi_table * p_tot_nom, p_tot_nom, p_te_nom, p_em_nom)
            - corr(0.0, 0.0, p_te_max, p_em_max) + corr(0.0, 0.0, p_te_nom, p_em_nom))
    p_te_prop = p_tot - p_em
    p_te = p_te_prop + pr["thermal_idle_power"]  # the thermal engine's output, idle included
    phi = p_em / (1.0 + softplus(p_tot - 1.0, 1.0))
    p_sh = pr["gearbox_efficiency"] * p_tot
    thrust = n * table(ac, "thrust", v, p_sh, h)
    mdot_ker = n * table(ac, "fuel_kerosene", p_te, h)
    mdot_h2 = n * table(ac, "fuel_hydrogen", p_em)

    # Eq. 1-5 without the alpha-dot lift
    lift0 = qbar * area * cl_no_adot
    drag = qbar * area * cd
    fx = -drag * math.cos(alpha) + lift0 * math.sin(alpha) + thrust * math.cos(mu_t)
    fz = -drag * math.sin(alpha) - lift0 * math.cos(alpha) - thrust * math.sin(mu_t)
    udot0 = -G * math.sin(theta) + fx / m - q * ww
    wdot0 = G * math.cos(theta) + fz / m + q * uu
    adot0 = (uu * wdot0 - ww * udot0) / v**2
    # the alpha-dot lift lam*adot acts normal to V and changes adot by -lam*adot/(m V)
    lam = qbar * area * ae["CL_alphadot"] * chord / (2.0 * v)
    adot = adot0 / (1.0 + lam / (m * v))
    udot = udot0 + lam * adot * math.sin(alpha) / m
    wdot = wdot0 - lam * adot * math.cos(alpha) / m
    cm = cm_no_adot + ae["CM_alphadot"] * adot * chord / (2.0 * v)
    qdot = (qbar * area * chord * cm + thrust * e_t) / iyy  # Eq. 6-8
    gamma = theta - alpha
    xdot = np.array([udot, wdot, qdot, v * math.cos(gamma), -v * math.sin(gamma), q,
                     -mdot_ker, -mdot_h2])
    extra = {"alpha_dot": adot, "thrust": thrust, "drag": drag, "Phi": phi, "P_EM": p_em,
             "P_TE": p_te, "P_TE_prop": p_te_prop, "mach": mach}
    return xdot, extra


def xdot_of(ac, x, u, p):
    return np.array(ac.f(x, u, p)).ravel()


# -- tests ---------------------------------------------------------------------------------
def test_clip_is_nearly_identity_inside_tables(ac):
    # sanity of the reference: inside the data the clipped query differs little from the raw
    lo, hi = ac.dataset.tables["CL"].ranges[0]
    assert smooth_clip(5.0, lo, hi) == pytest.approx(5.0, abs=0.01)


@pytest.mark.parametrize("case", ["generic", "pitching_down", "default_p"])
def test_rhs_matches_hand_computation(ac, generic_point, case):
    x, u, p = (np.array(a, float) for a in generic_point)
    if case == "pitching_down":
        x[1], x[2], x[5] = -3.0, -0.06, -0.04
        u = np.array([math.radians(4.0), 0.15])
    elif case == "default_p":
        x[0], x[4] = 95.0, -600.0
        p = np.array(ac.p_default, float)
    ref, extra = reference_rhs(ac, x, u, p)
    got = xdot_of(ac, x, u, p)
    scale = np.maximum(np.abs(ref), 1e-12)
    # every component, including the rates (u_dot, w_dot, q_dot) that hold the alpha-dot solve
    assert np.all(np.abs(got - ref) <= 1e-9 * scale + 1e-14), (got, ref)
    out = ac.evaluate(x, u, p)
    for key, val in extra.items():
        assert out[key] == pytest.approx(val, rel=1e-9, abs=1e-12), key
    assert abs(extra["alpha_dot"]) > 1e-4  # the case really exercises the alpha-dot terms


def test_alpha_dot_consistent_with_rates(ac, generic_point):
    x, u, p = generic_point
    xdot = xdot_of(ac, x, u, p)
    out = ac.evaluate(x, u, p)
    uu, ww = x[0], x[1]
    adot_kin = (uu * xdot[1] - ww * xdot[0]) / (uu**2 + ww**2)
    assert out["alpha_dot"] == pytest.approx(adot_kin, rel=1e-10)
    # the implicit Eq. 1 is solved: the lift that contains C_L,alphadot * alpha_dot (with
    # f's own alpha_dot) reproduces f's u_dot and w_dot when put back into Eq. 1-5
    mu_t = math.radians(ac.const["geometry"]["thrust_inclination"])
    al, th, q, m = out["alpha"], x[5], x[2], out["mass"]
    lift, drag, thrust = out["lift"], out["drag"], out["thrust"]
    fx = -drag * math.cos(al) + lift * math.sin(al) + thrust * math.cos(mu_t)
    fz = -drag * math.sin(al) - lift * math.cos(al) - thrust * math.sin(mu_t)
    assert xdot[0] == pytest.approx(-G * math.sin(th) + fx / m - q * ww, rel=1e-10)
    assert xdot[1] == pytest.approx(G * math.cos(th) + fz / m + q * uu, rel=1e-10)
    assert out["load_factor"] == pytest.approx(-fz / (m * G), rel=1e-10)


def test_alpha_dot_lift_appears_in_lift_coefficient(ac, generic_point):
    x, u, p = generic_point
    out = ac.evaluate(x, u, p)
    chord = ac.const["geometry"]["mean_chord"]
    ae = ac.const["aero"]
    v = out["V"]
    a_deg = math.degrees(out["alpha"])
    de_deg = math.degrees(u[0])
    cl_expected = (p[2] * table(ac, "CL", a_deg, de_deg)
                   + (ae["CL_q"] * x[2] + ae["CL_alphadot"] * out["alpha_dot"]) * chord / (2 * v))
    assert out["CL"] == pytest.approx(cl_expected, rel=1e-10)
    assert out["lift"] == pytest.approx(out["qbar"] * p[1] * out["CL"], rel=1e-12)


def test_independent_of_horizontal_position(ac, generic_point):
    x, u, p = generic_point
    base = xdot_of(ac, x, u, p)
    for xe in (0.0, -3.0e4, 2.5e5):
        x2 = np.array(x, float)
        x2[3] = xe
        assert np.array_equal(xdot_of(ac, x2, u, p), base)
    jac = ca.jacobian(ac.xdot_sym, ac.x_sym)
    assert jac[:, STATE_NAMES.index("x_E")].nnz() == 0


def test_only_total_mass_matters(ac, generic_point):
    x, u, p = generic_point
    x1 = np.array(x, float)
    x1[6], x1[7] = 2000.0, 600.0
    x2 = np.array(x, float)
    x2[6], x2[7] = 600.0, 2000.0  # kerosene and hydrogen swapped, same total mass
    d1, d2 = xdot_of(ac, x1, u, p), xdot_of(ac, x2, u, p)
    assert d1[0:3] == pytest.approx(d2[0:3], rel=1e-13, abs=1e-15)
    assert d1 == pytest.approx(d2, rel=1e-13, abs=1e-15)  # fuel flows do not depend on it
    # a different total mass does change the accelerations
    x3 = np.array(x1, float)
    x3[6] += 500.0
    assert not np.allclose(xdot_of(ac, x3, u, p)[0:3], d1[0:3], rtol=1e-6)
    # zero-fuel mass in p is the same as mass in the tanks
    p4 = np.array(p, float)
    p4[0] += 500.0
    assert xdot_of(ac, x1, u, p4) == pytest.approx(xdot_of(ac, x3, u, p), rel=1e-12)


def test_kinematics(ac, generic_point):
    x, u, p = generic_point
    x = np.array(x, float)
    alpha = math.atan2(x[1], x[0])
    v = math.hypot(x[0], x[1])
    x[5] = alpha  # theta = alpha: the velocity is horizontal
    xdot = xdot_of(ac, x, u, p)
    assert abs(xdot[4]) <= 1e-12 * v
    assert xdot[3] == pytest.approx(v, rel=1e-12)
    assert xdot[5] == x[2]  # theta_dot = q
    # climbing: theta > alpha gives z_E decreasing at V sin(gamma)
    x[5] = alpha + 0.05
    xdot = xdot_of(ac, x, u, p)
    assert xdot[4] == pytest.approx(-v * math.sin(0.05), rel=1e-12)


def test_fuel_is_burnt(ac, generic_point):
    x, u, p = generic_point
    xdot = xdot_of(ac, x, u, p)
    assert xdot[6] < 0.0 and xdot[7] < 0.0
    # idle: the thermal engine still burns (idle power), but less
    xdot_idle = xdot_of(ac, x, [u[0], 0.0], p)
    assert xdot_idle[6] < 0.0
    assert abs(xdot_idle[6]) < abs(xdot[6])
    assert ac.evaluate(x, [u[0], 0.0], p)["P_EM"] == 0.0


# -- table edges that lie on the flyable envelope ------------------------------------------
# The tables are queried through a smooth clip that bends at the edges of each axis range
# (tables.py). Where an edge of the data is an ordinary flight condition (idle and full
# throttle, zero electric power, sea level) the clip would move the query by half the clip
# width and the plant would no longer reproduce its own data there.
def test_no_hydrogen_at_idle(ac, generic_point):
    """DESIGN: the electric motor is off at delta_T = 0, and the hydrogen table gives 0 kg/s
    at 0 W; the plant must not burn hydrogen at idle."""
    x, u, p = generic_point
    cruise_flow = -xdot_of(ac, x, u, p)[7]
    idle = ac.evaluate(x, [u[0], 0.0], p)
    assert idle["P_EM"] == 0.0
    assert table_raw(ac, "fuel_hydrogen", 0.0) == pytest.approx(0.0, abs=1e-12)
    assert idle["mdot_h2"] < 1e-3 * cruise_flow


@pytest.mark.parametrize("altitude", [0.0, 3000.0, 6000.0])
def test_power_ratings_respected_at_full_throttle(ac, altitude):
    """At delta_T = 1 neither source may deliver more than its maximum power (Eq. 13-14)."""
    x = np.array([120.0, 5.0, 0.0, 0.0, -altitude, 0.05, 3000.0, 400.0])
    full = ac.evaluate(x, [0.0, 1.0])
    assert full["P_EM"] <= full["P_EM_max"] * (1.0 + 1e-3)
    assert full["P_TE_prop"] <= full["P_TE_max"] * (1.0 + 1e-3)


def test_sea_level_power_matches_data(ac):
    """The available thermal power at sea level is the tabulated sea-level value."""
    v = 102.0
    x = np.array([v, 0.0, 0.0, 0.0, 0.0, 0.0, 3000.0, 400.0])
    out = ac.evaluate(x, [0.0, 0.5])
    assert out["P_TE_max"] == pytest.approx(table_raw(ac, "P_TE_max", 0.0, out["mach"]),
                                            rel=1e-3)


GLIDE_STATES = [
    # u, w, q, x_E, z_E, theta, m_ker, m_H2 ; delta_e [deg]
    ([100.0, 6.0, 0.0, 0.0, -3000.0, -0.02, 3000.0, 400.0], -2.0),
    ([130.0, 2.0, 0.04, 500.0, -5000.0, 0.10, 1500.0, 200.0], 1.0),
    ([85.0, 12.0, -0.05, 0.0, -800.0, 0.25, 3500.0, 500.0], -8.0),
    ([150.0, -4.0, 0.10, 0.0, -7000.0, -0.15, 800.0, 100.0], 5.0),
]


@pytest.mark.parametrize(("state", "de_deg"), GLIDE_STATES)
def test_energy_balance_of_glide(ac, state, de_deg):
    """At idle, m (V V_dot + g h_dot) = -D V + (residual idle thrust) . V.

    Lift (including its q and alpha-dot parts) is normal to the velocity and does no work;
    q drops out. The tabulated idle thrust is not exactly zero, so its along-track component
    T cos(alpha + mu_T) V is kept (it is tiny compared with the drag power).
    """
    x = np.array(state)
    u = np.array([math.radians(de_deg), 0.0])
    out = ac.evaluate(x, u)
    mu_t = math.radians(ac.const["geometry"]["thrust_inclination"])
    v = out["V"]
    lhs = out["mass"] * (v * out["V_dot"] + G * out["h_dot"])
    thrust_power = out["thrust"] * math.cos(out["alpha"] + mu_t) * v
    assert abs(thrust_power) < 1e-2 * out["drag"] * v  # effectively a glide
    rhs = -out["drag"] * v + thrust_power
    assert lhs == pytest.approx(rhs, rel=1e-9)
    assert lhs < 0.0  # a glide loses energy
    # E_dot output is the specific energy rate (h_dot/V + V_dot/g) in units of V
    assert out["E_dot"] == pytest.approx(out["h_dot"] / v + out["V_dot"] / G, rel=1e-12)


def test_energy_balance_with_thrust(ac, generic_point):
    x, u, p = generic_point
    out = ac.evaluate(x, u, p)
    mu_t = math.radians(ac.const["geometry"]["thrust_inclination"])
    v = out["V"]
    lhs = out["mass"] * (v * out["V_dot"] + G * out["h_dot"])
    rhs = (out["thrust"] * math.cos(out["alpha"] + mu_t) - out["drag"]) * v
    assert lhs == pytest.approx(rhs, rel=1e-9)


def test_outputs_named_and_documented(ac):
    assert set(ac.output_names) == set(OUTPUT_UNITS)
    assert ac.f.size1_in(0) == 8 and ac.f.size1_in(1) == 2 and ac.f.size1_in(2) == 5
    assert ac.f.size1_out(0) == 8


def test_more_throttle_more_thrust_and_hybrid_share(ac, generic_point):
    x, u, p = generic_point
    thrust = [ac.evaluate(x, [u[0], dt], p)["thrust"] for dt in (0.2, 0.5, 0.8, 1.0)]
    assert np.all(np.diff(thrust) > 0)
    full = ac.evaluate(x, [u[0], 1.0], p)
    # Eq. 13: delta_T is the share of the available power
    assert full["P_TE_prop"] + full["P_EM"] == pytest.approx(
        full["P_TE_max"] + full["P_EM_max"], rel=1e-9)
    assert full["Phi"] == pytest.approx(full["P_EM"] / (full["P_TE_prop"] + full["P_EM"]),
                                        rel=1e-9)


# -- exact table reads (issue 7, part 9) and the thermal idle power (part 4) ---------------
def test_idle_reads_the_tables_exactly(ac):
    """At delta_T = 0 thrust and hydrogen flow are what the tables say at zero power (to
    rounding) and the kerosene flow is the table's at the idle power: the softplus clip is
    exact more than ~37 widths inside an edge (tables.py)."""
    pr = ac.const["propulsion"]
    n = pr["units"]
    for h, v in ((0.0, 100.0), (6000.0, 120.0)):
        x = np.array([v, 0.0, 0.0, 0.0, -h, 0.0, 3000.0, 400.0])
        o = ac.evaluate(x, [0.0, 0.0])
        assert o["P_EM"] == 0.0 and o["P_TE_prop"] == 0.0 and o["Phi"] == 0.0
        assert o["P_TE"] == pr["thermal_idle_power"]
        assert o["thrust"] == pytest.approx(n * table_raw(ac, "thrust", v, 0.0, h), abs=1e-9)
        assert abs(o["thrust"]) < 1e-6  # was 0.49 N with the algebraic clip
        assert abs(o["mdot_h2"]) < 1e-15  # was 0.6 g/h
        ker = n * table_raw(ac, "fuel_kerosene", pr["thermal_idle_power"], h)
        assert o["mdot_ker"] == pytest.approx(ker, rel=1e-13)


def test_interior_query_equals_the_raw_bspline(ac):
    """Inside the data the clipped query is the raw B-spline to ~1e-12 (relative)."""
    x = np.array([110.0, 6.0, 0.0, 0.0, -3500.0, 0.04, 3000.0, 400.0])
    u = [math.radians(-2.0), 0.55]
    o = ac.evaluate(x, u)
    a_deg, de_deg = math.degrees(o["alpha"]), -2.0
    assert o["CD"] == pytest.approx(table_raw(ac, "CD", a_deg, de_deg), rel=1e-12)
    thrust = ac.const["propulsion"]["units"] * table_raw(ac, "thrust", o["V"], o["P_sh"], 3500.0)
    assert o["thrust"] == pytest.approx(thrust, rel=1e-12)
    assert o["P_TE_max"] == pytest.approx(table_raw(ac, "P_TE_max", 3500.0, o["mach"]),
                                          rel=1e-12)


@pytest.mark.parametrize("dt", [0.3, 0.65, 0.9, 0.99, 1.0])
def test_power_split_is_the_table_at_nominal_ratings(ac, dt):
    """At the nominal ratings P_EM is Phi_table * delta_T * P_max exactly (the split limits
    move it by 0 W; they moved it by up to 499 W), and Eq. 13 holds on the propulsive part."""
    x = np.array([120.0, 5.0, 0.0, 0.0, -4000.0, 0.05, 3000.0, 400.0])
    o = ac.evaluate(x, [0.0, dt])
    p_tot = dt * (o["P_TE_max"] + o["P_EM_max"])
    p_em = table_raw(ac, "Phi", dt, 4000.0, o["mach"]) * p_tot
    assert o["P_EM"] == pytest.approx(p_em, rel=1e-12, abs=1e-6)
    assert o["P_TE_prop"] + o["P_EM"] == pytest.approx(p_tot, rel=1e-12)
    assert o["P_TE"] - o["P_TE_prop"] == pytest.approx(
        ac.const["propulsion"]["thermal_idle_power"], rel=1e-9)
    assert o["Phi"] == pytest.approx(o["P_EM"] / (o["P_TE_prop"] + o["P_EM"]), rel=1e-9)


@pytest.mark.parametrize("scales", [(1.1, 1.0), (1.0, 1.2), (0.9, 0.8), (0.7, 1.3)])
def test_split_limits_hold_for_scaled_ratings(ac, scales):
    """With scaled ratings neither machine exceeds its rating by more than the documented
    SPLIT_WIDTH ln 2 (0.7 kW)."""
    p = ac.p_default.copy()
    p[3], p[4] = scales
    tol = SPLIT_WIDTH * math.log(2.0) + 1.0
    for h in (0.0, 6000.0):
        x = np.array([120.0, 5.0, 0.0, 0.0, -h, 0.05, 3000.0, 400.0])
        for dt in np.linspace(0.0, 1.0, 21):
            o = ac.evaluate(x, [0.0, dt], p)
            assert o["P_EM"] <= o["P_EM_max"] + tol
            assert o["P_TE_prop"] <= o["P_TE_max"] + tol
            assert o["P_EM"] >= -tol and o["P_TE_prop"] >= -tol
