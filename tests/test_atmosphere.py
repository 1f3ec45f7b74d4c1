"""ISA atmosphere: standard values, blend accuracy, floats and CasADi symbols."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from hera_sym.atmosphere import cas_from_tas, density, isa, sound_speed

BLEND_RTOL = 5e-4  # documented accuracy of the tanh-blended tropopause (relative)
G = 9.80665
R = 287.05287


def exact_isa(h):
    """Piecewise exact ISA (troposphere + isothermal lower stratosphere): T, p, rho, a."""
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
        (0.0, 288.15, 101325.0, 1.225, 340.29),
        (11000.0, 216.65, 22632.0, 0.36392, 295.07),
        # geopotential 15 km: 12 045 Pa and rho = p / (R T) = 0.19367 kg/m^3 (the often quoted
        # 0.19476 kg/m^3 belongs to 15 km *geometric* altitude, where p = 12 111 Pa)
        (15000.0, 216.65, 12045.0, 0.19367, 295.07),
    ],
    ids=["sea_level", "tropopause", "15km"],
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
    for h in np.linspace(10000.0, 12000.0, 201):
        got = [float(v) for v in isa(h)]
        ref = exact_isa(h)
        for g, r in zip(got, ref, strict=True):
            assert abs(g - r) <= BLEND_RTOL * r, (h, got, ref)


def test_exact_away_from_tropopause():
    for h in (0.0, 2500.0, 6000.0, 9000.0, 13000.0, 18000.0):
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
    """dp/dh = -rho g from CasADi's derivative of the symbolic expression."""
    h = ca.SX.sym("h")
    _, p, rho, _ = isa(h)
    fun = ca.Function("hydro", [h], [ca.jacobian(p, h), rho])
    for hv in (0.0, 3000.0, 8000.0, 10000.0, 12500.0, 15000.0, 19000.0):
        dpdh, rv = (float(v) for v in fun(hv))
        assert dpdh == pytest.approx(-float(rv) * G, rel=1e-9), hv
    # within the blend the hydrostatic law holds to the blend accuracy
    for hv in (10950.0, 11000.0, 11050.0):
        dpdh, rv = (float(v) for v in fun(hv))
        assert dpdh == pytest.approx(-float(rv) * G, rel=10 * BLEND_RTOL), hv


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
