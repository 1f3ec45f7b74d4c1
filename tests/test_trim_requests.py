"""Trim requests that used to get a wrong or unnamed answer: unphysical or non-finite inputs,
levels above the ceiling, and free-speed (gamma, throttle) trims, which either converge or
get a classified TrimError, never 'solver'."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from hera_sym import TrimError
from hera_sym.analysis.trim import GAMMA_LIMIT, RESIDUAL_TOL, trim

CLASSIFIED = {"thrust", "idle", "stall", "elevator", "data range", "mass"}


def trim_error(ac, **kw):
    with pytest.raises(TrimError) as info:
        trim(ac, **kw)
    assert "\n" not in str(info.value)
    return info.value


# -- requests refused before any solver --------------------------------------------------
@pytest.mark.parametrize("gamma_deg", [360.0, 180.0, -360.0, -180.0, 90.0, 46.0, -46.0])
@pytest.mark.parametrize("other", [{"speed": 100.0}, {"throttle": 0.5}])
def test_gamma_beyond_a_physical_angle_is_refused(ac, gamma_deg, other):
    """360 deg used to trim as level flight (the angle wrapped), exit 0."""
    err = trim_error(ac, altitude=3000.0, gamma=math.radians(gamma_deg), **other)
    assert err.limit == "request"
    assert f"{gamma_deg:g} deg" in str(err)


def test_gamma_at_the_limit_is_a_physics_answer(ac):
    err = trim_error(ac, speed=100.0, altitude=3000.0, gamma=GAMMA_LIMIT)
    assert err.limit == "thrust"


@pytest.mark.parametrize("kw", [
    {"gamma": float("nan"), "throttle": 0.5},
    {"speed": 100.0, "mass": float("nan")},
    {"speed": float("nan")},
    {"speed": float("inf")},
    {"speed": 100.0, "altitude": float("nan")},
    {"speed": 100.0, "throttle": float("nan")},
    {"speed": 100.0, "gamma": float("-inf")},
    {"speed": 100.0, "gamma": "2"},
    {"speed": 100.0, "mass": None, "p": np.array([np.nan, 65.6, 1.0, 1.0, 1.0])},
])
def test_non_finite_inputs_are_a_request_error_and_quiet(ac, capfd, kw):
    kw = {"altitude": 3000.0, **kw}
    err = trim_error(ac, **kw)
    assert err.limit == "request"
    out, errout = capfd.readouterr()
    assert out == "" and errout == ""  # CasADi printed nothing: no solver was called


def test_huge_speed_is_a_data_range_error_without_warnings(ac):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        err = trim_error(ac, speed=1e308, altitude=3000.0)
    assert err.limit == "data range" and "m/s" in str(err)


@pytest.mark.parametrize(("speed", "limit"), [(100.0, "stall"), (160.0, "thrust"),
                                               (220.0, "thrust")])
def test_level_above_the_absolute_ceiling_names_it(ac, speed, limit):
    err = trim_error(ac, speed=speed, altitude=12500.0)
    assert err.limit == limit
    assert "absolute ceiling" in str(err)


# -- free-speed trims --------------------------------------------------------------------
def test_issue_example_free_speed_converges(ac):
    """Used to end in 'solver: diverged' although the given-speed trim near 168 m/s holds it."""
    h, m, g, t = 7716.9, 22116.0, math.radians(-3.379), 0.0423
    op = trim(ac, altitude=h, mass=m, gamma=g, throttle=t)
    assert op.success and op.residual_norm < RESIDUAL_TOL
    assert op.throttle == t and op.gamma == g
    assert 150.0 < op.speed < 190.0
    back = trim(ac, speed=op.speed, altitude=h, mass=m, gamma=g)
    assert back.throttle == pytest.approx(t, abs=1e-8)


def test_free_speed_without_a_trim_at_any_speed_is_thrust(ac):
    err = trim_error(ac, altitude=5625.86, mass=27024.4, gamma=math.radians(2.76),
                     throttle=0.225)
    assert err.limit == "thrust" and "any speed" in str(err)
    assert err.excess > 0.5  # the least throttle is about 0.93


def _sample(ac, n, seed):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(0.0, 9000.0), rng.uniform(ac.zero_fuel_mass, ac.mtom),
             math.radians(rng.uniform(-5.0, 5.0)), rng.uniform(0.0, 1.0)) for _ in range(n)]


def test_free_speed_sample_converges_or_is_classified(ac):
    """Plausible (h, m, gamma, throttle) requests (seeded): each converges with a small
    residual and is consistent with the given-speed trim, or gets a classified TrimError."""
    outcomes = {"converged": 0, "advised": 0, "refused": 0}
    for h, m, g, t in _sample(ac, 160, seed=7):
        try:
            op = trim(ac, altitude=h, mass=m, gamma=g, throttle=t)
        except TrimError as err:
            assert err.limit in CLASSIFIED, (h, m, g, t, str(err))
            assert err.limit != "solver"
            assert err.excess > 0 or math.isnan(err.excess)
            outcomes["refused"] += 1
            continue
        assert op.success and op.residual_norm < RESIDUAL_TOL, (h, m, g, t)
        xdot = np.array(ac.f(op.x, op.u, op.p)).ravel()
        assert np.linalg.norm(xdot[0:3]) < 1e-9
        assert not op.warnings
        outcomes["converged"] += 1
        outcomes["advised"] += bool(op.advisories)
        if outcomes["converged"] % 10 == 1:  # spot-check against the given-speed trim
            back = trim(ac, speed=op.speed, altitude=h, mass=m, gamma=g)
            assert back.throttle == pytest.approx(t, abs=1e-7)
    # the sample exercises every branch: trims, overspeed trims and refusals
    assert outcomes["converged"] > 40 and outcomes["refused"] > 30
    assert outcomes["advised"] > 10


def test_free_speed_above_vmo_is_solved_with_an_advisory(ac):
    """A shallow descent at high throttle: feasible only above V_MO, solved and advised."""
    op = trim(ac, altitude=3000.0, gamma=math.radians(-2.0), throttle=0.9)
    assert op.success
    assert any("V_MO" in a for a in op.advisories)


@pytest.mark.parametrize(("gamma_deg", "throttle", "limit"), [
    (20.0, 1.0, "thrust"), (10.0, 0.0, "thrust"), (-20.0, 0.0, "idle"),
    (-20.0, 0.5, "data range"),
])
def test_steep_free_speed_requests_are_classified(ac, gamma_deg, throttle, limit):
    err = trim_error(ac, altitude=3000.0, gamma=math.radians(gamma_deg), throttle=throttle)
    assert err.limit == limit


def test_free_speed_unchecked_failure_is_flagged_not_raised(ac):
    op = trim(ac, altitude=5625.86, mass=27024.4, gamma=math.radians(2.76), throttle=0.225,
              check=False)
    assert not op.success
