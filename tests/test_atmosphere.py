"""ISA atmosphere: standard values, blend accuracy, floats and CasADi symbols."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from hera_sym.model.atmosphere import (
    EARTH_RADIUS,
    cas_from_tas,
    density,
    geopotential_altitude,
    isa,
    isa_geopotential,
    sound_speed,
    tas_from_cas,
)

BLEND_RTOL = 5e-4  # documented accuracy of the tanh-blended tropopause (relative)
G = 9.80665
R = 287.05287


def exact_isa(z):
    """Piecewise exact ISA (troposphere + isothermal lower stratosphere) at geometric
    altitude z: T, p, rho, a."""
    h = 6356766.0 * z / (6356766.0 + z)  # geopotential altitude (ISO 2533)
    if h <= 11000.0:
        t = 288.15 - 0.0065 * h
        p = 101325.0 * (t / 288.15) ** (G / (R * 0.0065))
    else:
        t = 216.65
        p11 = 101325.0 * (216.65 / 288.15) ** (G / (R * 0.0065))
        p = p11 * math.exp(-G * (h - 11000.0) / (R * t))
    return t, p, p / (R * t), math.sqrt(1.4 * R * t)


@pytest.mark.parametrize(
    ("h", "t_ref", "p_ref", "rho_ref", "a_ref"),
    [
        # geometric altitudes: the values of the standard tables by geometric altitude
        # (US Standard Atmosphere 1976 = ISA below 32 km)
        (0.0, 288.15, 101325.0, 1.225, 340.29),
        (6000.0, 249.187, 47217.6, 0.66011, 316.45),
        (11000.0, 216.774, 22699.9, 0.36480, 295.15),
        (15000.0, 216.65, 12111.0, 0.19476, 295.07),
    ],
    ids=["sea_level", "6km", "11km", "15km"],
)
def test_standard_values(h, t_ref, p_ref, rho_ref, a_ref):
    t, p, rho, a = (float(v) for v in isa(h))
    assert t == pytest.approx(t_ref, rel=BLEND_RTOL)
    assert p == pytest.approx(p_ref, rel=BLEND_RTOL)
    assert rho == pytest.approx(rho_ref, rel=BLEND_RTOL)
    assert a == pytest.approx(a_ref, rel=BLEND_RTOL)
    assert float(density(h)) == rho
    assert float(sound_speed(h)) == a


def test_float_input_gives_plain_numbers():
    t, p, rho, a = isa(3000.0)
    for v in (t, p, rho, a):
        assert np.isfinite(float(v))
    # ideal gas law holds exactly
    assert float(p) == pytest.approx(float(rho) * R * float(t), rel=1e-12)


def test_blend_accuracy_across_tropopause():
    """Over the whole blend region the smooth atmosphere stays within the documented 5e-4."""
    for h in np.linspace(10000.0, 12100.0, 211):
        got = [float(v) for v in isa(h)]
        ref = exact_isa(h)
        for g, r in zip(got, ref, strict=True):
            assert abs(g - r) <= BLEND_RTOL * r, (h, got, ref)


def test_exact_away_from_tropopause():
    for h in (-500.0, 0.0, 2500.0, 6000.0, 9000.0, 10400.0, 11700.0, 13000.0, 18000.0):
        got = [float(v) for v in isa(h)]
        for g, r in zip(got, exact_isa(h), strict=True):
            assert g == pytest.approx(r, rel=1e-10)


def test_monotone_decrease_of_density_and_pressure():
    hs = np.linspace(0.0, 20000.0, 401)
    rho = np.array([float(density(h)) for h in hs])
    p = np.array([float(isa(h)[1]) for h in hs])
    assert np.all(np.diff(rho) < 0)
    assert np.all(np.diff(p) < 0)


def test_symbolic_hydrostatic_derivative():
    """dp/dh = -rho g(h) from CasADi's derivative of the symbolic expression, with the
    gravity of geometric altitude g(h) = g0 (R_E / (R_E + h))^2 (geopotential convention)."""
    h = ca.SX.sym("h")
    _, p, rho, _ = isa(h)
    fun = ca.Function("hydro", [h], [ca.jacobian(p, h), rho])
    for hv in (0.0, 3000.0, 8000.0, 10000.0, 12500.0, 15000.0, 19000.0):
        dpdh, rv = (float(v) for v in fun(hv))
        g_h = G * (EARTH_RADIUS / (EARTH_RADIUS + hv)) ** 2
        assert dpdh == pytest.approx(-float(rv) * g_h, rel=1e-9), hv
    # within the blend the hydrostatic law holds to the blend accuracy
    for hv in (10950.0, 11000.0, 11050.0):
        dpdh, rv = (float(v) for v in fun(hv))
        g_h = G * (EARTH_RADIUS / (EARTH_RADIUS + hv)) ** 2
        assert dpdh == pytest.approx(-float(rv) * g_h, rel=10 * BLEND_RTOL), hv


def test_symbolic_matches_numeric():
    h = ca.SX.sym("h")
    fun = ca.Function("isa", [h], list(isa(h)))
    for hv in (0.0, 4321.0, 11000.0, 16000.0):
        sym = [float(v) for v in fun(hv)]
        num = [float(v) for v in isa(hv)]
        assert sym == pytest.approx(num, rel=1e-14)


def test_calibrated_airspeed():
    # at sea level CAS equals TAS; at altitude CAS is smaller (lower density)
    for v in (60.0, 120.0, 180.0):
        assert float(cas_from_tas(v, 0.0)) == pytest.approx(v, rel=1e-9)
        assert float(cas_from_tas(v, 6000.0)) < v
    # low-speed limit: CAS ~ TAS sqrt(rho/rho0)
    v = 30.0
    ratio = math.sqrt(float(density(6000.0)) / float(density(0.0)))
    assert float(cas_from_tas(v, 6000.0)) == pytest.approx(v * ratio, rel=5e-3)


def test_geometric_altitude_is_converted_to_geopotential():
    """isa() takes the geometric altitude the plant integrates: H = R_E h / (R_E + h)."""
    assert EARTH_RADIUS == 6356766.0
    assert geopotential_altitude(0.0) == 0.0
    assert geopotential_altitude(6000.0) == pytest.approx(5994.342, abs=1e-3)
    assert geopotential_altitude(10000.0) == pytest.approx(9984.29, abs=1e-2)
    for h in (0.0, 3000.0, 6000.0, 10000.0, 15000.0):
        got = [float(v) for v in isa(h)]
        ref = [float(v) for v in isa_geopotential(geopotential_altitude(h))]
        assert got == pytest.approx(ref, rel=1e-14)
    # the conversion matters: geometric 10 km is denser than geopotential 10 km by ~0.2 %
    rho_geo = float(isa_geopotential(10000.0)[2])
    assert float(density(10000.0)) / rho_geo - 1.0 == pytest.approx(1.95e-3, rel=0.02)


def test_true_airspeed_from_calibrated_symbolic_and_inverse():
    h = ca.SX.sym("h")
    fun = ca.Function("tas", [h], [tas_from_cas(128.6, h)])
    for hv in (0.0, 3000.0, 8000.0):
        v = tas_from_cas(128.6, hv)
        assert isinstance(v, float)
        assert float(fun(hv)) == pytest.approx(v, rel=1e-14)
        assert float(cas_from_tas(v, hv)) == pytest.approx(128.6, rel=1e-12)
    assert tas_from_cas(128.6, 0.0) == pytest.approx(128.6, rel=1e-12)
