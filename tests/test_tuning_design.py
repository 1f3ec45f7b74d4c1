"""hera_gains.design, hera_gains.plants, hera_gains.smoothing: known answers and cross-checks."""

import math
from dataclasses import replace

import control
import numpy as np
import pytest

from hera_gains.cli import GainsUsageError, parse_range
from hera_gains.design import (
    PitchProblem,
    control_margins,
    design_point,
    grid_margins,
    step_response,
    throttle_pi,
    verify,
)
from hera_gains.plants import Gains, PointPlant
from hera_gains.smoothing import FillError, smooth_fill, smooth_fill_log
from hera_gains.spec import DEFAULT_SPEC
from hera_sym.core.errors import HeraError


def synthetic_plant(inertia_gain=4.0, thrust_gain=30000.0, delay=0.0):
    """A plant with analytic answers: theta'' = -M delta_e (pure pitch inertia, u and w
    decoupled and stable), thrust = k delta_T (no airframe coupling), near-ideal elevator."""
    a = np.diag([-1.0, -1.0, 0.0, 0.0])
    a[3, 2] = 1.0  # theta' = q
    b = np.zeros((4, 2))
    b[2, 0] = -inertia_gain  # q' = -M delta_e (delta_e > 0 pitches nose down)
    c = np.zeros((3, 4))
    c[0, 3] = 1.0
    c[1, 2] = 1.0
    d = np.zeros((3, 2))
    d[2, 1] = thrust_gain
    return PointPlant(speed_mps=100.0, altitude_m=0.0, mass_kg=26000.0, a_air=a, b_air=b,
                      c_air=c, d_air=d, a_full=np.eye(8), thrust_gain_n=thrust_gain,
                      elevator_time_constant_s=1e-4, power_time_constant_s=0.9,
                      delay_s=delay, pade_order=2 if delay > 0 else 0)


def test_throttle_pi_known_answer():
    """PI on k/(tau s + 1) by IMC: the closed loop is exactly 1/(lambda s + 1)."""
    k, tau, lam = 30000.0, 0.9, 0.6
    kp, ki = throttle_pi(k, tau, lam)
    assert kp == pytest.approx(tau / (k * lam))
    assert ki == pytest.approx(1.0 / (k * lam))
    plant = control.tf([k], [tau, 1.0])
    loop = control.tf([kp, ki], [1.0, 0.0]) * plant
    cl = control.minreal(control.feedback(loop, 1), verbose=False)
    info = control.step_info(cl, timepts=np.linspace(0, 10, 10001))
    assert info["RiseTime"] == pytest.approx(lam * math.log(9.0), rel=2e-3)
    assert info["Overshoot"] == pytest.approx(0.0, abs=1e-6)
    gm, pm, *_ = control.stability_margins(loop)
    assert pm == pytest.approx(90.0, abs=1e-6) and math.isinf(gm)


def test_throttle_pi_with_delay_is_simc():
    kp, ki = throttle_pi(20000.0, 0.9, 0.6, 0.04)
    assert kp == pytest.approx(0.9 / (20000.0 * 0.64))
    assert ki == pytest.approx(kp / 0.9)
    with pytest.raises(ValueError):
        throttle_pi(-1.0, 0.9, 0.6)


def test_pitch_design_known_answer():
    """On theta/delta_e = -M/s^2 the PD part alone gives exactly the reference model:
    theta/theta_c = M K_P / (s^2 + M K_D s + M K_P), so K_P = wn^2/M, K_D = 2 zeta wn/M and the
    integral gain goes to zero. The optimizer must find that answer."""
    m = 4.0
    spec = replace(DEFAULT_SPEC, loop_delay_s=0.0, time_weight_per_s=0.0)
    wn, zeta = spec.pitch.reference_wn_radps, spec.pitch.reference_zeta
    plant = synthetic_plant(inertia_gain=m)
    gains, info = design_point(plant, spec)
    assert info["cost"] < 1e-5
    assert gains.K_thetaP == pytest.approx(wn * wn / m, rel=0.03)
    assert gains.K_thetaD == pytest.approx(2 * zeta * wn / m, rel=0.03)
    assert gains.K_thetaI < 0.02 * gains.K_thetaP
    # the throttle loop of the same plant is the IMC answer
    kp, ki = throttle_pi(plant.thrust_gain_n, 0.9, spec.throttle.time_constant_s)
    assert gains.K_dTP == pytest.approx(kp) and gains.K_dTI == pytest.approx(ki)


def test_synthetic_plant_loops_and_signs():
    plant = synthetic_plant()
    g = Gains(K_thetaP=1.0, K_thetaI=0.5, K_thetaD=0.5, K_dTP=1e-4, K_dTI=1e-4)
    sys = plant.loops(g)
    assert np.max(np.linalg.eigvals(sys.a).real) < 0
    cl = sys.sub(["theta_c"], ["theta", "delta_e"]).to_control()
    r = control.step_response(cl, np.linspace(0, 60, 3001), squeeze=False)
    assert r.outputs[0, 0, -1] == pytest.approx(1.0, abs=1e-3)  # integral action
    assert np.min(r.outputs[1, 0]) < 0  # a nose-up step deflects the elevator trailing edge up
    dc = control.dcgain(sys.sub(["T_c"], ["thrust"]).to_control())
    assert float(np.real(dc)) == pytest.approx(1.0, abs=1e-9)


def test_step_response_matches_python_control():
    sys = control.ss(control.tf([2.0, 1.0], [1.0, 1.2, 4.0, 0.5]))
    t = np.linspace(0, 15, 301)
    y, _ = step_response(sys.A, sys.B[:, 0], sys.C[0], t)
    ref = control.step_response(sys, t).outputs
    assert np.max(np.abs(y - ref)) < 1e-9


@pytest.fixture(scope="module")
def real_point():
    from hera_gains.plants import point_plant
    from hera_sym.analysis.trim import trim
    from hera_sym.model.plant import Aircraft

    ac = Aircraft.load()
    op = trim(ac, speed=110.0, altitude=3000.0, mass=ac.default_mass())
    plant = point_plant(ac, op, DEFAULT_SPEC)
    gains, _ = design_point(plant, DEFAULT_SPEC)
    return plant, gains


def test_fast_margins_agree_with_python_control(real_point):
    plant, g = real_point
    prob = PitchProblem(plant, (g.K_dTP, g.K_dTI), DEFAULT_SPEC)
    fast = grid_margins(prob.loop(g.K_thetaP, g.K_thetaI, g.K_thetaD))
    ref = control_margins(plant.loop_transfer(g, "pitch"))
    assert fast.phase_margin_deg == pytest.approx(ref.phase_margin_deg, abs=0.3)
    assert fast.gain_margin_db == pytest.approx(ref.gain_margin_db, abs=0.2)
    assert fast.disk_margin == pytest.approx(ref.disk_margin, abs=0.01)
    assert fast.crossover_radps == pytest.approx(ref.crossover_radps, rel=0.01)


def test_real_point_meets_floor_and_target(real_point):
    plant, g = real_point
    assert plant.elevator_power > 0 and plant.thrust_gain_n > 0
    assert all(v > 0 for v in g.as_dict().values())
    chk = verify(plant, g, DEFAULT_SPEC)
    assert chk["stable"] and chk["meets_floor"] and chk["meets_target"], chk["failures"]
    fl = DEFAULT_SPEC.floor
    for loop in ("pitch", "throttle"):
        m = chk[loop]["margins"]
        assert m["phase_margin_deg"] >= fl.min_phase_margin_deg
        assert m["gain_margin_db"] >= fl.min_gain_margin_db
        assert 0 < m["disk_margin"] < 2.5
    # the pitch plant has the expected sign: delta_e > 0 lowers theta
    air = plant.airframe_pitch_tf()
    assert float(np.real(control.dcgain(air))) < 0


def test_smooth_fill_is_exact_for_affine_surfaces():
    v, h = np.meshgrid(np.arange(6.0), np.arange(5.0), indexing="ij")
    z = 0.3 + 0.2 * v - 0.1 * h
    known = np.ones_like(z, bool)
    known[0, 3:] = known[1, 4] = known[5, 0] = False
    for mu in (0.0, 0.05, 1.0):
        assert np.allclose(smooth_fill(np.where(known, z, np.nan), known, mu), z, atol=1e-8)
    k = np.exp(z)
    assert np.allclose(smooth_fill_log(np.where(known, k, -1.0), known, 0.0), k)


def test_smooth_fill_keeps_designed_points_and_smooths_noise():
    rng = np.random.default_rng(1)
    v, h = np.meshgrid(np.arange(8.0), np.arange(7.0), indexing="ij")
    z = np.sin(v / 4) + 0.1 * h
    noisy = z + 0.01 * rng.standard_normal(z.shape)
    known = np.ones_like(z, bool)
    exact = smooth_fill(noisy, known, 0.0)
    assert np.array_equal(exact, noisy)
    smooth = smooth_fill(noisy, known, 0.5)
    assert np.max(np.abs(smooth - noisy)) < 0.03
    rough = np.sum(np.diff(noisy, 2, axis=0) ** 2)
    assert np.sum(np.diff(smooth, 2, axis=0) ** 2) < rough
    with pytest.raises(FillError):
        smooth_fill(z, np.zeros_like(known), 0.1)


@pytest.mark.parametrize("text,expected", [("70:160:10", np.arange(70, 161, 10.0)),
                                           ("0:8000:1000", np.arange(0, 8001, 1000.0)),
                                           ("80,95,110,130", [80, 95, 110, 130])])
def test_parse_range(text, expected):
    assert np.allclose(parse_range(text, "--speeds"), expected)


@pytest.mark.parametrize("text,needle", [("70:160", "start:stop:step"),
                                         ("70:160:-10", "step > 0"),
                                         ("a:b:c", "start:stop:step"),
                                         ("70:90:10", "at least 4"),
                                         ("70,60,80,90", "increasing"),
                                         ("0:30:10", "positive")])
def test_parse_range_errors_name_the_flag(text, needle):
    with pytest.raises(GainsUsageError) as err:
        parse_range(text, "--speeds", positive=True)
    msg = str(err.value)
    assert isinstance(err.value, HeraError)
    assert msg.startswith("--speeds") and needle in msg and "\n" not in msg
