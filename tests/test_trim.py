"""Trim: residuals, equilibrium physics, the three variants, sensitivities, batch trims and
the errors of infeasible requests."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hera_sym import OperatingPoint, TrimError, trim_batch
from hera_sym.analysis.envelope import stall_speed
from hera_sym.analysis.trim import RESIDUAL_TOL, trim, trim_sensitivity

G = 9.80665

GRID = [(v, h, m) for v in (90.0, 110.0, 130.0, 150.0) for h in (0.0, 3000.0, 6000.0)
        for m in (24000.0, 25800.0, 27600.0)]


def wind_axis_balance(ac, op):
    """Residuals of the steady-flight force balance in wind axes [N] and the weight [N]:
    along V: T cos(alpha + mu_T) - D - W sin(gamma); normal: L + T sin(alpha + mu_T) - W cos(gamma).
    """
    o = op.outputs
    mu_t = math.radians(ac.const["geometry"]["thrust_inclination"])
    w = op.mass * G
    eps = op.alpha + mu_t
    along = o["thrust"] * math.cos(eps) - o["drag"] - w * math.sin(op.gamma)
    normal = o["lift"] + o["thrust"] * math.sin(eps) - w * math.cos(op.gamma)
    return along, normal, w


def assert_trimmed(ac, op):
    assert op.success
    assert op.residual_norm < 1e-9
    xdot = np.array(ac.f(op.x, op.u, op.p)).ravel()
    assert np.linalg.norm(xdot[0:3]) < 1e-9  # recomputed, not only the reported number
    assert 0.0 <= op.throttle <= 1.0


@pytest.mark.parametrize(("speed", "altitude", "mass"), GRID)
def test_trim_residual_on_grid(ac, speed, altitude, mass):
    op = trim(ac, speed=speed, altitude=altitude, mass=mass)
    assert_trimmed(ac, op)
    assert op.speed == speed and op.altitude == altitude and op.mass == mass
    assert op.gamma == 0.0
    assert op.theta == pytest.approx(op.alpha, abs=1e-15)
    assert op.outputs["V"] == pytest.approx(speed, rel=1e-12)
    assert op.outputs["h"] == pytest.approx(altitude, abs=1e-9)
    assert op.outputs["mass"] == pytest.approx(mass, rel=1e-12)


def test_operating_point_unpacks(ac, cruise_op):
    x, u = cruise_op
    assert isinstance(cruise_op, OperatingPoint)
    assert x.shape == (8,) and u.shape == (2,)
    assert u[0] == cruise_op.elevator and u[1] == cruise_op.throttle
    assert x[2] == 0.0  # q = 0
    assert math.hypot(x[0], x[1]) == pytest.approx(cruise_op.speed, rel=1e-12)


_STALL_CACHE = {}


def _feasible_speed_range(ac, altitude, mass):
    key = (round(altitude, 6), round(mass, 6))
    if key not in _STALL_CACHE:
        _STALL_CACHE[key] = stall_speed(ac, altitude, mass).speed
    # comfortably above stall, comfortably below the full-throttle level speed at 0-6 km
    return 1.25 * _STALL_CACHE[key], 150.0


@settings(max_examples=25, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(altitude=st.floats(0.0, 6000.0), mass=st.floats(24000.0, 27600.0),
       frac=st.floats(0.0, 1.0), gamma_deg=st.floats(-0.5, 0.5))
def test_trim_property_random_feasible(ac, altitude, mass, frac, gamma_deg):
    lo, hi = _feasible_speed_range(ac, altitude, mass)
    assert lo < hi
    speed = lo + frac * (hi - lo)
    op = trim(ac, speed=speed, altitude=altitude, mass=mass, gamma=math.radians(gamma_deg))
    assert_trimmed(ac, op)
    along, normal, w = wind_axis_balance(ac, op)
    assert abs(along) < 1e-8 * w and abs(normal) < 1e-8 * w


@pytest.mark.parametrize(("speed", "altitude", "mass", "gamma_deg"),
                         [(100.0, 0.0, 27600.0, 0.0), (120.0, 3000.0, 26000.0, 3.0),
                          (140.0, 6000.0, 24000.0, -2.0), (95.0, 1500.0, 25000.0, 1.0)])
def test_trim_is_a_flight_equilibrium(ac, speed, altitude, mass, gamma_deg):
    gamma = math.radians(gamma_deg)
    op = trim(ac, speed=speed, altitude=altitude, mass=mass, gamma=gamma)
    assert_trimmed(ac, op)
    o = op.outputs
    along, normal, w = wind_axis_balance(ac, op)
    # exact balances in wind axes
    assert abs(along) < 1e-8 * w
    assert abs(normal) < 1e-8 * w
    # the usual approximations: lift carries W cos(gamma), thrust ~ D + W sin(gamma)
    assert o["load_factor"] == pytest.approx(math.cos(gamma), abs=0.03)
    assert o["lift"] == pytest.approx(w * math.cos(gamma), rel=0.05)
    assert o["thrust"] == pytest.approx(o["drag"] + w * math.sin(gamma), rel=0.05)
    # steady: no acceleration, no pitch rate, climbing at V sin(gamma)
    assert abs(o["V_dot"]) < 1e-8
    assert abs(o["alpha_dot"]) < 1e-9
    assert o["h_dot"] == pytest.approx(speed * math.sin(gamma), abs=1e-9)
    assert op.theta == pytest.approx(op.alpha + gamma, abs=1e-14)


def test_trim_trends(ac):
    """Heavier needs more alpha and throttle; climbing needs more throttle."""
    light = trim(ac, speed=120.0, altitude=3000.0, mass=24000.0)
    heavy = trim(ac, speed=120.0, altitude=3000.0, mass=27600.0)
    climb = trim(ac, speed=120.0, altitude=3000.0, mass=24000.0, gamma=math.radians(2.0))
    assert heavy.alpha > light.alpha
    assert heavy.throttle > light.throttle
    assert climb.throttle > light.throttle
    slow = trim(ac, speed=100.0, altitude=3000.0, mass=24000.0)
    assert slow.alpha > light.alpha


@pytest.mark.parametrize(("speed", "gamma_deg"), [(100.0, 0.0), (120.0, 2.0), (135.0, -1.5)])
def test_trim_variants_round_trip(ac, speed, gamma_deg):
    h, m = 3000.0, 26000.0
    gamma = math.radians(gamma_deg)
    base = trim(ac, speed=speed, altitude=h, mass=m, gamma=gamma)
    assert base.variant == "speed"
    # given speed and throttle -> gamma
    by_throttle = trim(ac, speed=speed, altitude=h, mass=m, throttle=base.throttle)
    assert by_throttle.variant == "throttle"
    assert_trimmed(ac, by_throttle)
    assert by_throttle.gamma == pytest.approx(gamma, abs=1e-9)
    assert by_throttle.alpha == pytest.approx(base.alpha, abs=1e-9)
    assert by_throttle.elevator == pytest.approx(base.elevator, abs=1e-9)
    # given gamma and throttle -> free speed
    free = trim(ac, altitude=h, mass=m, gamma=by_throttle.gamma, throttle=base.throttle)
    assert free.variant == "free_speed"
    assert_trimmed(ac, free)
    assert free.speed == pytest.approx(speed, rel=1e-8)
    assert free.alpha == pytest.approx(base.alpha, abs=1e-9)
    assert free.throttle == base.throttle


def test_trim_parameter_vectors_are_packed_by_name(ac, cruise_op):
    """P and zfree of every variant are filled by name (equilibrium.pack_op / pack_free), for
    one point and for a batch, and trim_values reads the five trim variables back."""
    from hera_sym.analysis import equilibrium as eq
    from hera_sym.model.plant import PARAMS, STATES

    p = ac.params.pack({"wing_area": 70.0, "lift_scale": 1.1})
    vals = {"V": 120.0, "gamma": 0.01, "delta_T": 0.6, "altitude": 3000.0, "m_ker": 2000.0,
            "m_H2": 400.0}
    for variant, fixed in eq.VARIANTS.items():
        vec, free = eq.op_vector(variant), eq.free_vector(variant)
        pp = vec.unpack(eq.pack_op(variant, vals, p))
        assert all(pp[n] == vals[n] for n in (*fixed, "altitude", "m_ker", "m_H2"))
        assert all(pp[n] == v for n, v in zip(PARAMS.names, p, strict=True))
        batch = eq.pack_op(variant, {**vals, "altitude": np.array([0.0, 1000.0, 2000.0])}, p)
        assert batch.shape == (len(vec), 3)
        assert np.all(batch[vec.index("altitude")] == [0.0, 1000.0, 2000.0])
        assert np.all(batch[vec.index("wing_area")] == 70.0)
        z = {"alpha": 0.05, "delta_e": -0.02, "delta_T": 0.6, "gamma": 0.01, "V": 120.0}
        zf = eq.pack_free(variant, {n: z[n] for n in free.names})
        assert free.unpack(zf) == {n: z[n] for n in free.names}
        assert eq.trim_values(variant, zf, eq.pack_op(variant, vals, p)) == z
    xs = STATES.unpack(cruise_op.x)
    assert eq.RESIDUAL.names == ("u_dot", "w_dot", "q_dot")
    r = np.array(eq.post_function(ac, "speed")(
        eq.pack_free("speed", {"alpha": cruise_op.alpha, "delta_e": cruise_op.elevator,
                               "delta_T": cruise_op.throttle}),
        eq.pack_op("speed", {"V": cruise_op.speed, "gamma": 0.0, "altitude": cruise_op.altitude,
                             "m_ker": xs["m_ker"], "m_H2": xs["m_H2"]}, cruise_op.p))[2]).ravel()
    assert np.linalg.norm(r) == pytest.approx(cruise_op.residual_norm, abs=1e-15)


def test_trim_request_needs_two_of_three(ac):
    with pytest.raises(TrimError):
        trim(ac, altitude=3000.0, mass=26000.0, gamma=0.0)


# -- sensitivities -------------------------------------------------------------------------
def _trim_value(ac, key, **kw):
    op = trim(ac, **kw)
    return {"alpha": op.alpha, "delta_e": op.elevator, "delta_T": op.throttle}[key]


@pytest.mark.parametrize(
    ("unknown", "wrt", "step"),
    [("alpha", "speed", 0.05), ("delta_e", "speed", 0.05), ("delta_T", "altitude", 5.0),
     ("delta_T", "mass", 5.0), ("alpha", "mass", 5.0), ("delta_T", "gamma", 1e-4)],
)
def test_trim_sensitivity_against_finite_differences(ac, unknown, wrt, step):
    point = {"speed": 120.0, "altitude": 3000.0, "mass": 26000.0, "gamma": math.radians(1.0)}
    op = trim(ac, **point)
    sens = trim_sensitivity(ac, op)
    assert set(sens) == {"alpha", "delta_e", "delta_T"}
    plus = dict(point, **{wrt: point[wrt] + step})
    minus = dict(point, **{wrt: point[wrt] - step})
    fd = (_trim_value(ac, unknown, **plus) - _trim_value(ac, unknown, **minus)) / (2 * step)
    assert abs(fd) > 0.0
    assert sens[unknown][wrt] == pytest.approx(fd, rel=1e-4)


def test_trim_sensitivity_signs(ac):
    op = trim(ac, speed=120.0, altitude=3000.0, mass=26000.0)
    s = trim_sensitivity(ac, op)
    assert s["alpha"]["speed"] < 0  # faster -> less alpha
    assert s["delta_T"]["mass"] > 0  # heavier -> more power
    assert s["delta_T"]["gamma"] > 0  # steeper climb -> more power


# -- batch ---------------------------------------------------------------------------------
def test_trim_batch_equals_single_trims(ac):
    speeds = np.array([90.0, 110.0, 130.0, 150.0, 100.0, 140.0])
    alts = np.array([0.0, 2000.0, 4000.0, 6000.0, 5000.0, 1000.0])
    masses = np.array([27600.0, 26000.0, 25000.0, 24000.0, 27000.0, 24500.0])
    gammas = np.radians([0.0, 1.0, -1.0, 0.5, 2.0, 0.0])
    res = trim_batch(ac, speeds, alts, masses, gammas)
    assert res["success"].dtype == bool and res["success"].all()
    for k in range(speeds.size):
        op = trim(ac, speed=speeds[k], altitude=alts[k], mass=masses[k], gamma=gammas[k])
        assert res["alpha"][k] == pytest.approx(op.alpha, abs=1e-10)
        assert res["delta_e"][k] == pytest.approx(op.elevator, abs=1e-10)
        assert res["delta_T"][k] == pytest.approx(op.throttle, abs=1e-10)
        assert res["residual_norm"][k] < RESIDUAL_TOL


def test_trim_batch_broadcasts(ac):
    res = trim_batch(ac, [100.0, 120.0, 140.0], 3000.0, 26000.0)
    assert res["alpha"].shape == (3,)
    assert np.all(res["altitude"] == 3000.0)
    assert np.all(np.diff(res["alpha"]) < 0)  # faster, less alpha


def test_trim_batch_given_throttle_equals_single_trims(ac):
    speeds = np.array([100.0, 120.0, 140.0])
    throttles = np.array([0.35, 0.5, 0.6])
    res = trim_batch(ac, speeds, 3000.0, 26000.0, throttle=throttles)
    assert res["success"].all()
    for k in range(speeds.size):
        op = trim(ac, speed=speeds[k], altitude=3000.0, mass=26000.0, throttle=throttles[k])
        assert res["gamma"][k] == pytest.approx(op.gamma, abs=1e-10)
        assert res["alpha"][k] == pytest.approx(op.alpha, abs=1e-10)


def test_trim_batch_flags_infeasible_points(ac):
    speeds = [40.0, 110.0, 230.0, 120.0]
    gammas = np.radians([0.0, 0.0, 0.0, 20.0])
    res = trim_batch(ac, speeds, 0.0, 26000.0, gammas)  # must not raise
    assert res["success"].tolist() == [False, True, False, False]
    good = trim(ac, speed=110.0, altitude=0.0, mass=26000.0)
    assert res["delta_T"][1] == pytest.approx(good.throttle, abs=1e-10)


# -- infeasible requests -------------------------------------------------------------------
INFEASIBLE = [
    ("below_stall", dict(speed=45.0, altitude=0.0, mass=27600.0), "stall", "stall"),
    ("steep_climb", dict(speed=100.0, altitude=3000.0, mass=26000.0, gamma=math.radians(15)),
     "thrust", "thrust"),
    ("too_fast_level", dict(speed=220.0, altitude=0.0, mass=26000.0), "thrust", "thrust"),
    ("steep_descent", dict(speed=100.0, altitude=3000.0, mass=26000.0,
                           gamma=math.radians(-10)), "idle", "idle"),
    ("above_mtom", dict(speed=110.0, altitude=3000.0, mass=28500.0), "mass", "mass"),
    ("below_zero_fuel", dict(speed=110.0, altitude=3000.0, mass=21000.0), "mass", "mass"),
    ("above_data", dict(speed=110.0, altitude=20000.0, mass=26000.0), "data range",
     "data range"),
    ("below_data", dict(speed=110.0, altitude=-5000.0, mass=26000.0), "data range",
     "data range"),
]


@pytest.mark.parametrize(("kw", "limit", "word"), [c[1:] for c in INFEASIBLE],
                         ids=[c[0] for c in INFEASIBLE])
def test_infeasible_trim_raises(ac, kw, limit, word):
    with pytest.raises(TrimError) as info:
        trim(ac, **kw)
    err = info.value
    msg = str(err)
    assert err.limit == limit
    assert word in msg
    assert "\n" not in msg
    # TrimError.excess: how far the request is beyond the limit (positive)
    assert math.isfinite(err.excess) and err.excess > 0, err.excess


def test_a_trim_above_the_ceiling_reads_stall_only_below_the_aerodynamic_stall(ac):
    """At 12000 m the stall's thrust is beyond the propulsion data; V_S there is still the
    aerodynamic one (125.0 m/s at 26 t), so 126 m/s is a thrust limit, 120 m/s a stall (126
    m/s read "stall" against a V_S of 127.7 m/s while the data's throttle end held it)."""
    vs = stall_speed(ac, 12000.0, 26000.0).speed
    assert vs == pytest.approx(125.0, abs=0.05)
    with pytest.raises(TrimError) as info:
        trim(ac, speed=126.0, altitude=12000.0, mass=26000.0)
    assert info.value.limit == "thrust" and "above the absolute ceiling" in str(info.value)
    with pytest.raises(TrimError) as info:
        trim(ac, speed=120.0, altitude=12000.0, mass=26000.0)
    assert info.value.limit == "stall"
    assert info.value.excess == pytest.approx(vs - 120.0, abs=1e-9)


def test_infeasible_excess_values(ac):
    with pytest.raises(TrimError) as info:
        trim(ac, speed=45.0, altitude=0.0, mass=27600.0)
    vs = stall_speed(ac, 0.0, 27600.0).speed
    assert info.value.excess == pytest.approx(vs - 45.0, abs=0.05)
    with pytest.raises(TrimError) as info:
        trim(ac, speed=110.0, altitude=3000.0, mass=28500.0)
    assert info.value.excess == pytest.approx(28500.0 - ac.mtom)
    hi = ac.dataset.tables["thrust"].ranges[2][1]
    with pytest.raises(TrimError) as info:
        trim(ac, speed=110.0, altitude=hi + 2000.0, mass=26000.0)
    assert info.value.excess == pytest.approx(2000.0)


def test_infeasible_trim_unchecked_is_flagged(ac):
    op = trim(ac, speed=100.0, altitude=3000.0, mass=26000.0, gamma=math.radians(-10),
              check=False)
    assert not op.success  # returned flagged, not raised
    op = trim(ac, speed=200.0, altitude=0.0, mass=26000.0, check=False)
    assert op.throttle > 1.0 and op.residual_norm < 1e-9  # solved, but beyond full power


def test_stall_speed_anchors(ac):
    """DESIGN anchor: a stall speed of about 65-72 m/s at sea level and MTOM."""
    vs0 = stall_speed(ac, 0.0, ac.mtom).speed
    assert 60.0 < vs0 < 75.0
    # the trim at just above stall converges, just below does not
    assert trim(ac, speed=vs0 * 1.02, altitude=0.0, mass=ac.mtom).success
    with pytest.raises(TrimError, match="stall"):
        trim(ac, speed=vs0 * 0.95, altitude=0.0, mass=ac.mtom)


# -- review follow-ups: free-speed limits, throttle range, overspeed advisories ----------------
def test_free_speed_below_minimum_power_names_thrust(ac):
    """A throttle too low to hold gamma at any speed names the least throttle that can."""
    from hera_sym.analysis.envelope import solve_boundary

    least = solve_boundary(ac, "min_throttle", 26000.0, 3000.0, gamma=0.0)
    with pytest.raises(TrimError) as info:
        trim(ac, altitude=3000.0, mass=26000.0, gamma=0.0, throttle=least.value - 0.02)
    assert info.value.limit == "thrust"
    assert f"{least.value:.3f}" in str(info.value)
    # just above it, two speeds hold level flight: the trim converges to one of them
    op = trim(ac, altitude=3000.0, mass=26000.0, gamma=0.0, throttle=least.value + 0.02)
    assert op.residual_norm < 1e-9
    # the least-throttle point is the bottom of the power curve: its own trim needs it
    op = trim(ac, speed=least.speed, altitude=3000.0, mass=26000.0)
    assert op.throttle == pytest.approx(least.value, abs=1e-6)


def test_trim_batch_of_unbroadcastable_points_is_a_one_line_request_error(ac):
    """Three speeds and two altitudes are no grid: the points go element by element (a raw
    numpy shape mismatch came out; the getting-started example did it)."""
    with pytest.raises(TrimError) as info:
        trim_batch(ac, [80.0, 90.0, 100.0], [0.0, 3000.0], 26000.0)
    assert info.value.limit == "request" and "\n" not in str(info.value)
    assert "speeds (3,), altitudes (2,)" in str(info.value) and "meshgrid" in str(info.value)


def test_a_free_speed_trim_never_answers_upside_down(ac):
    """The trim variables also solve the equations inverted and backwards: at 3000 m a 5 deg
    climb at throttle 0.1 converged on V = -87.5 m/s, alpha = -196 deg, theta = -191 deg and
    was returned as a trim (found by a review). It is the thrust limit it is."""
    with pytest.raises(TrimError) as info:
        trim(ac, altitude=3000.0, mass=26000.0, gamma=math.radians(5.0), throttle=0.1)
    assert info.value.limit == "thrust" and "cannot hold gamma 5.00 deg" in str(info.value)
    op = trim(ac, altitude=3000.0, mass=26000.0, gamma=math.radians(5.0), throttle=0.1,
              check=False)
    assert not op.success or (op.speed > 0.0 and op.alpha > math.radians(-20.0))


def test_a_free_speed_trim_beyond_full_throttle_says_so_and_names_the_ceiling(ac):
    """Full throttle that cannot hold the angle at any speed: the message says so (it named
    "the least throttle that can", 1.197, a throttle no engine has) and, level above the
    absolute ceiling, names the ceiling as the given-speed trim does (found by a review)."""
    with pytest.raises(TrimError) as info:
        trim(ac, altitude=12500.0, mass=26000.0, gamma=0.0, throttle=1.0)
    msg = str(info.value)
    assert info.value.limit == "thrust" and "even full throttle cannot (it would need 1.1" in msg
    assert "least throttle that can" not in msg
    assert msg.endswith("12500 m is above the absolute ceiling 11423 m at this mass")
    with pytest.raises(TrimError) as info:  # a climb: no ceiling to name
        trim(ac, altitude=3000.0, mass=26000.0, gamma=math.radians(10.0), throttle=1.0)
    assert "even full throttle cannot" in str(info.value)
    assert "ceiling" not in str(info.value)


@pytest.mark.parametrize("throttle", [-0.2, 1.5])
def test_throttle_outside_unit_interval_is_refused(ac, throttle):
    with pytest.raises(TrimError) as info:
        trim(ac, speed=110.0, altitude=1000.0, mass=26000.0, throttle=throttle)
    assert info.value.limit == "throttle" and "[0, 1]" in str(info.value)


def test_overspeed_is_an_advisory_not_an_error(ac):
    op = trim(ac, altitude=3000.0, mass=26000.0, gamma=math.radians(-3.0), throttle=0.5)
    assert op.outputs["cas"] > 128.6
    assert any("V_MO" in a for a in op.advisories)
    slow = trim(ac, speed=100.0, altitude=3000.0, mass=26000.0)
    assert slow.advisories == []


def test_above_the_ceiling_is_named(ac):
    from hera_sym.analysis.envelope import ceilings

    top = ceilings(ac, 26000.0)[1].value
    with pytest.raises(TrimError) as info:
        trim(ac, speed=135.0, altitude=top + 600.0, mass=26000.0)
    assert info.value.limit in ("thrust", "stall")
    if info.value.limit == "thrust":
        assert "absolute ceiling" in str(info.value)
    # below the ceiling, a thrust-limited level trim (too fast) does not mention it
    with pytest.raises(TrimError) as info:
        trim(ac, speed=185.0, altitude=3000.0, mass=26000.0)
    assert info.value.limit == "thrust" and "ceiling" not in str(info.value)


def test_a_free_speed_trim_is_on_the_front_side_of_the_power_curve(ac):
    """Where a throttle holds level flight at two speeds, the free-speed trim is the faster
    one (more throttle, more speed), whichever the Newton solve first met: just above the
    least throttle at sea level the speed grows with the throttle (it had dropped from
    75.4 to 68.6 m/s, just above the stall, between throttles 0.199 and 0.1997)."""
    from hera_sym.analysis.envelope import solve_boundary

    least = solve_boundary(ac, "min_throttle", 26000.0, 0.0, gamma=0.0)
    throttles = least.value + np.array([0.0005, 0.0013, 0.002, 0.0023, 0.0033, 0.0123])
    speeds = [trim(ac, altitude=0.0, mass=26000.0, gamma=0.0, throttle=float(t)).speed
              for t in throttles]
    assert np.all(np.diff(speeds) > 0)
    assert min(speeds) > least.speed  # all on the front side of the power curve
