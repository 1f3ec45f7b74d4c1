"""The paper's anchors that tables/README.md says the dataset reproduces, with the README's
tolerances: a change to the data, the tables or the model that moves one fails here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hera_sym.analysis.envelope import ceilings, max_speed, solve_boundary, stall_speed
from hera_sym.analysis.trim import trim

MASS = 26000.0


def test_stall_speed_sea_level_mtom(ac):
    """README: 65.0 m/s (alpha 15.15 deg, delta_e -8.5 deg); paper: about 65-72 m/s."""
    b = stall_speed(ac, 0.0, 27600.0)
    assert b.speed == pytest.approx(65.0, abs=0.05)
    assert 65.0 - 0.05 <= b.speed <= 72.0
    assert math.degrees(b.alpha) == pytest.approx(15.15, abs=0.05)
    assert math.degrees(b.elevator) == pytest.approx(-8.5, abs=0.1)


def test_stall_speed_6000_m_climb_mass(ac):
    """README: 82.6 m/s at 24 000 kg (86.0 at 26 000 kg); paper: slightly above 82 m/s."""
    v24 = stall_speed(ac, 6000.0, 24000.0).speed
    assert v24 == pytest.approx(82.6, abs=0.05) and v24 > 82.0
    assert stall_speed(ac, 6000.0, MASS).speed == pytest.approx(86.0, abs=0.1)
    # Sect. 4.2: the 82 m/s initial trim at 1000 m is 1.24 V_S
    v1 = stall_speed(ac, 1000.0, MASS).speed
    assert v1 == pytest.approx(66.2, abs=0.05)
    assert 82.0 / v1 == pytest.approx(1.24, abs=0.005)


def test_cruise_trim(ac):
    """README: delta_T 0.653, Phi 0.605, alpha 3.5, delta_e -0.4, M 0.44, CAS 104 m/s,
    268 kg/h kerosene + 88 kg/h H2 at 6000 m, 140 m/s, 26 000 kg."""
    s = trim(ac, speed=140.0, altitude=6000.0, mass=MASS).summary()
    assert s["throttle"] == pytest.approx(0.653, abs=0.002)
    assert s["hybridization"] == pytest.approx(0.605, abs=0.002)
    assert s["alpha_deg"] == pytest.approx(3.5, abs=0.05)
    assert s["elevator_deg"] == pytest.approx(-0.4, abs=0.05)
    assert s["mach"] == pytest.approx(0.44, abs=0.005)
    assert s["cas_mps"] == pytest.approx(104.0, abs=0.5)
    assert s["fuel_flow_kerosene_kgps"] * 3600.0 == pytest.approx(268.0, abs=1.0)
    assert s["fuel_flow_h2_kgps"] * 3600.0 == pytest.approx(88.0, abs=0.5)


@pytest.mark.parametrize(("h", "v"), [(1000.0, 82.0), (500.0, 90.0), (500.0, 100.0),
                                      (1500.0, 110.0), (3000.0, 120.0), (6000.0, 110.0)])
def test_phi_band_at_the_table_2_speeds(ac, h, v):
    """README: Phi 0.646-0.658 (paper: 0.6-0.7 when thrust does not saturate), delta_T
    0.23-0.48."""
    op = trim(ac, speed=v, altitude=h, mass=MASS)
    assert 0.645 <= op.summary()["hybridization"] <= 0.659
    assert 0.23 - 0.005 <= op.throttle <= 0.48 + 0.005


@pytest.mark.parametrize(("h", "p_em_kw", "phi"), [(0.0, 765.0, 0.26), (6000.0, 696.0, 0.41)])
def test_motor_boosts_at_full_throttle(ac, h, p_em_kw, phi):
    """README: at delta_T = 1 P_EM = P_EM,max (765 kW SL, 696 kW at 6000 m), P_TE,prop =
    P_TE,max to the table's split (within 0.05 %), Phi 0.26 / 0.41."""
    x = np.array([100.0, 5.0, 0.0, 0.0, -h, 0.05, 3000.0, 400.0])
    o = ac.evaluate(x, [0.0, 1.0])
    assert o["P_EM"] / 1e3 == pytest.approx(p_em_kw, abs=0.5)
    assert o["P_EM"] == pytest.approx(o["P_EM_max"], rel=5e-4)
    assert o["P_TE_prop"] == pytest.approx(o["P_TE_max"], rel=5e-4)
    assert o["Phi"] == pytest.approx(phi, abs=0.005)


@pytest.mark.parametrize(("h", "ker_kgph"), [(0.0, 105.8), (6000.0, 96.3)])
def test_idle_motor_off_kerosene_burns(ac, h, ker_kgph):
    """README: at delta_T = 0 P_EM = 0, Phi = 0, no thrust, no H2; the engines keep their
    idle power (2 x 120 kW) and burn 105.8 kg/h (SL) to 96.3 kg/h (6000 m)."""
    s = trim(ac, speed=100.0, altitude=h, mass=MASS, throttle=0.0).summary()
    assert s["power_electric_w"] == 0.0 and s["hybridization"] == 0.0
    assert abs(s["thrust_n"]) < 1e-6
    assert abs(s["fuel_flow_h2_kgps"]) < 1e-12
    assert s["power_thermal_w"] == pytest.approx(2 * 120e3, rel=1e-12)
    assert s["fuel_flow_kerosene_kgps"] * 3600.0 == pytest.approx(ker_kgph, abs=0.05)


@pytest.mark.parametrize(("h", "v", "gamma_deg"), [(6000.0, 100.0, -2.77), (1000.0, 90.0, -2.64),
                                                   (0.0, 100.0, -2.83)])
def test_idle_glide(ac, h, v, gamma_deg):
    """README: idle glide -2.77 deg (6000 m/100 m/s), -2.64 (1000 m/90), -2.83 (SL/100)."""
    op = trim(ac, speed=v, altitude=h, mass=MASS, throttle=0.0)
    assert math.degrees(op.gamma) == pytest.approx(gamma_deg, abs=0.01)


@pytest.mark.parametrize(("h", "vy", "roc", "gmax"), [(0.0, 86.4, 13.1, 10.6),
                                                      (6000.0, 103.5, 5.3, 3.2),
                                                      (8000.0, None, 3.3, None)])
def test_climb_performance(ac, h, vy, roc, gmax):
    """README: V_y 86 m/s (SL), 104 m/s (6000 m); ROC_max 13.1 / 5.3 / 3.3 m/s; gamma_max
    10.6 deg (SL) -> 3.2 deg (6000 m)."""
    b = solve_boundary(ac, "roc", MASS, h)
    assert b.value == pytest.approx(roc, abs=0.05)
    if vy is not None:
        assert b.speed == pytest.approx(vy, abs=0.5)
    if gmax is not None:
        g = solve_boundary(ac, "gamma_max", MASS, h)
        assert math.degrees(g.value) == pytest.approx(gmax, abs=0.05)


def test_maximum_speed(ac):
    """README: V_MO (128.6 m/s CAS) binds at SL and 3000 m (148 m/s TAS); thrust-limited
    170 m/s at 6000 m, 169 m/s at 8000 m (below M_MO); 169-170 m/s from 0 to 8000 m."""
    v0, b0, lim0 = max_speed(ac, 0.0, MASS)
    assert v0 == pytest.approx(128.6, abs=0.01) and b0.value > lim0
    v3, b3, lim3 = max_speed(ac, 3000.0, MASS)
    assert v3 == pytest.approx(148.2, abs=0.1) and b3.value > lim3
    for h, ref in ((6000.0, 170.1), (8000.0, 168.8)):
        v, b, lim = max_speed(ac, h, MASS)
        assert v == b.value < lim
        assert v == pytest.approx(ref, abs=0.5)
    for b in (b0, b3):
        assert 169.0 <= b.value <= 170.5


@pytest.mark.parametrize(("m", "vs", "dt_vs", "service", "absolute"), [
    (24000.0, 92.5, 0.70, 11210.0, 12130.0),
    (26000.0, 96.3, 0.79, 10380.0, 11420.0),
    (27600.0, 99.2, 0.86, 9730.0, 10870.0),
])
def test_monte_carlo_box_and_ceilings(ac, m, vs, dt_vs, service, absolute):
    """README: at 8000 m V_S 92.5 / 96.3 / 99.2 m/s, trimmed at V_S with delta_T 0.70 / 0.79
    / 0.86 <= 1, 1.3 V_S needs delta_T <= 0.70; service ceiling 11 210 / 10 380 / 9 730 m,
    absolute 12 130 / 11 420 / 10 870 m (tolerance 30 m)."""
    b = stall_speed(ac, 8000.0, m)
    assert b.speed == pytest.approx(vs, abs=0.1)
    assert b.throttle == pytest.approx(dt_vs, abs=0.01) and b.throttle <= 1.0
    assert trim(ac, speed=1.3 * b.speed, altitude=8000.0, mass=m).throttle <= 0.705
    sc, ab = ceilings(ac, m)
    assert sc.value == pytest.approx(service, abs=30.0)
    assert ab.value == pytest.approx(absolute, abs=30.0)


def test_readme_lists_the_trim_json_keys_and_the_demo_figures(ac):
    """The documentation's claims: the `hera-sym trim --json` key list (the trim guide) and the
    cruise line of the demo (getting started)."""
    import json
    import re
    import subprocess
    import sys
    from pathlib import Path

    readme = (Path(__file__).resolve().parent.parent / "docs" / "guide" / "trim.md").read_text()
    para = readme[readme.index("The JSON object holds"):readme.index("An infeasible request")]
    listed = set(re.findall(r"[a-z_0-9]+", para))
    hera = Path(sys.executable).parent / "hera-sym"  # the installed command
    out = subprocess.run([str(hera), "trim", "--speed", "100", "--altitude", "3000", "--json"],
                         capture_output=True, text=True, check=True).stdout
    d = json.loads(out)
    assert set(d) <= listed, set(d) - listed
    assert set(d["modes"][0]) <= listed
    # the demo's cruise line: 140 m/s, 6000 m at 26 000 kg
    op = trim(ac, speed=140.0, altitude=6000.0, mass=MASS)
    s = op.summary()
    start = (Path(__file__).resolve().parent.parent / "docs" / "getting-started.md").read_text()
    line = next(ln for ln in start.splitlines() if re.match(r"\s+140\s+6000\s", ln))
    cells = line.split()
    assert float(cells[2]) == pytest.approx(s["alpha_deg"], abs=0.006)
    assert float(cells[4]) == pytest.approx(s["throttle"], abs=0.0006)
    assert float(cells[5]) == pytest.approx(s["hybridization"], abs=0.0006)
    assert float(cells[7]) == pytest.approx(s["fuel_flow_kerosene_kgps"] * 3600, abs=0.06)
