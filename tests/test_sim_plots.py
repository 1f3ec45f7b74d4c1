"""hera_sym.plots.scenario: the figures draw the result's data, label every axis with its unit,
keep activations in [0, 1], pick the layouts suited to a scenario and write the files."""

from __future__ import annotations

import dataclasses
import re
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from hera_sym.plots import scenario as sp
from hera_sym.sim.scenarios import load_scenario
from hera_sym.sim.simulator import simulator

UNIT = re.compile(r"\[[^\]]+\]")
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def sim(ac):
    s = simulator(ac)
    return s, s.controller()  # (simulator, controller defaults)


@pytest.fixture(scope="module")
def dec(sim):
    s, c = sim
    return s.run(load_scenario("decoupling-speed"), c)


@pytest.fixture(scope="module")
def mission(sim):
    """The mission cut to its climbs and the start of the cruise (three phases)."""
    s, c = sim
    return s.run(dataclasses.replace(load_scenario("mission"), duration_s=900.0), c)


@pytest.fixture(scope="module")
def vy_climb(sim):
    """A short climb tracking V_y (the climb-max-roc scenario, first 120 s)."""
    s, c = sim
    return s.run(dataclasses.replace(load_scenario("climb-max-roc"), duration_s=120.0), c)


@pytest.fixture(scope="module")
def env(ac, mission):
    from hera_sym.analysis.envelope import envelope

    return envelope(ac, float(mission.y["mass"][0]), n_altitudes=12)


def line(fig, label):
    """The one line labelled ``label`` in the figure."""
    found = [ln for ax in fig.axes for ln in ax.get_lines() if ln.get_label() == label]
    assert len(found) == 1, (label, [ln.get_label() for ax in fig.axes
                                     for ln in ax.get_lines()])
    return found[0]


def axis_of(fig, label):
    return next(ax for ax in fig.axes for ln in ax.get_lines() if ln.get_label() == label)


def assert_units(fig):
    """Every y label and every x label that is set carries a unit in brackets."""
    for ax in fig.axes:
        assert UNIT.search(ax.get_ylabel()), ax.get_ylabel()
        if ax.get_xlabel():
            assert UNIT.search(ax.get_xlabel()), ax.get_xlabel()
    assert any(ax.get_xlabel() for ax in fig.axes)


def test_decoupling_figure_draws_the_result(dec):
    fig = sp.decoupling_figure(dec)
    assert len(fig.axes) == 6
    assert_units(fig)
    np.testing.assert_array_equal(line(fig, "V").get_ydata(), dec.y["V"])
    np.testing.assert_array_equal(line(fig, "V").get_xdata(), dec.t)
    np.testing.assert_array_equal(line(fig, "h_c").get_ydata(), dec.setpoint("h_c"))
    assert line(fig, "V_c").get_ydata()[-1] == pytest.approx(107.0)
    # elevator in degrees, throttle as is, the energy rates with their commands
    np.testing.assert_allclose(line(fig, "δ_e").get_ydata(), np.degrees(dec.y["delta_e"]))
    assert "[deg]" in axis_of(fig, "δ_e").get_ylabel()
    np.testing.assert_array_equal(line(fig, "δ_T").get_ydata(), dec.y["delta_T"])
    for name, lab in (("E_dot", "Ė"), ("E_dot_c", "Ė_c"), ("L_dot", "L̇"), ("L_dot_c", "L̇_c")):
        np.testing.assert_array_equal(line(fig, lab).get_ydata(), dec.y[name])
    assert axis_of(fig, "Ė") is axis_of(fig, "Ė_c")


def test_profile_figure_angles_in_degrees_thrust_in_kN(mission):
    fig = sp.profile_figure(mission)
    assert len(fig.axes) == 5
    assert_units(fig)
    y = mission.y
    np.testing.assert_allclose(line(fig, "θ").get_ydata(), np.degrees(y["theta"]))
    np.testing.assert_allclose(line(fig, "θ_c").get_ydata(), np.degrees(y["theta_c"]))
    np.testing.assert_allclose(line(fig, "γ_max(h, V, m)").get_ydata(),
                               np.degrees(y["gamma_max"]))
    assert "[deg]" in axis_of(fig, "γ").get_ylabel()
    np.testing.assert_allclose(line(fig, "T").get_ydata(), y["thrust"] / 1e3)
    np.testing.assert_allclose(line(fig, "T_max (δ_T = 1)").get_ydata(), y["T_max"] / 1e3)
    assert "[kN]" in axis_of(fig, "T_c").get_ylabel()
    np.testing.assert_array_equal(line(fig, "V_S (stall, 1 g)").get_ydata(), y["V_S"])
    # the speed command steps with the phases; phase changes drawn as vertical lines
    vc = line(fig, "V_c").get_ydata()
    assert vc[0] == pytest.approx(100.0) and vc[-1] == pytest.approx(140.0)
    changes = sp.phase_changes(mission)
    assert len(changes) == 2
    xs = {round(float(ln.get_xdata()[0]), 6) for ln in fig.axes[0].get_lines()
          if ln.get_linestyle() == ":" and ln.get_label().startswith("_")}
    assert {round(float(x), 6) for x in changes} <= xs


def test_profile_figure_names_vy_tracking(vy_climb):
    fig = sp.profile_figure(vy_climb)
    vc = line(fig, "V_c = V_y(h, m)")
    np.testing.assert_array_equal(vc.get_ydata(), vy_climb.y["V_y"])


def test_powerplant_figure_fuels_and_powers(mission):
    fig = sp.powerplant_figure(mission)
    assert len(fig.axes) == 5
    assert_units(fig)
    y = mission.y
    ker = line(fig, "kerosene C_ker").get_ydata()
    h2 = line(fig, "hydrogen C_H2").get_ydata()
    assert ker[0] == 0.0 and h2[0] == 0.0
    assert np.all(np.diff(ker) >= -1e-9) and np.all(np.diff(h2) >= -1e-9) and ker[-1] > 0
    np.testing.assert_allclose(ker, y["fuel_kerosene"][0] - y["fuel_kerosene"])
    # the mass falls by exactly the fuel burnt
    np.testing.assert_allclose(y["mass"][0] - line(fig, "m").get_ydata(), ker + h2,
                               atol=1e-6)
    te = line(fig, "P_TE (per thermal engine, incl. idle power)")
    em = line(fig, "P_EM (per electric motor)")
    np.testing.assert_allclose(te.get_ydata(), y["P_TE"] / 1e3)
    np.testing.assert_allclose(em.get_ydata(), y["P_EM"] / 1e3)
    assert "[kW]" in axis_of(fig, "P_EM,max").get_ylabel()
    # each power stays below its maximum (the thermal one counted with its idle power)
    assert np.all(em.get_ydata() <= line(fig, "P_EM,max").get_ydata() + 1.0)
    assert np.all(te.get_ydata() <= line(fig, "P_TE,max + idle power").get_ydata() + 1.0)
    np.testing.assert_allclose(line(fig, "δ_e").get_ydata(), np.degrees(y["delta_e"]))


def test_caa_figure_activations_in_unit_interval(mission):
    fig = sp.caa_figure(mission)
    assert len(fig.axes) == 4
    assert_units(fig)
    y = mission.y
    acts = {"σ_Vmin (stall protection)": "sigma_vmin",
            "σ_Vmax (overspeed protection)": "sigma_vmax",
            "SoECP (speed priority)": "soecp", "PoECP (path priority)": "poecp",
            "thrust saturated high": "sat_hi", "thrust saturated low": "sat_lo"}
    for label, name in acts.items():
        data = line(fig, label).get_ydata()
        np.testing.assert_array_equal(data, y[name])
        assert np.all(data >= -1e-9) and np.all(data <= 1.0 + 1e-9), label
        lo, hi = axis_of(fig, label).get_ylim()
        assert lo < 0.0 and 1.0 < hi <= 1.1
    # the climb saturates the thrust high and engages speed priority
    assert np.max(line(fig, "SoECP (speed priority)").get_ydata()) > 0.9
    np.testing.assert_array_equal(line(fig, "γ_c").get_ydata(), y["gamma_c"])
    np.testing.assert_array_equal(line(fig, "(V̇/g)_c").get_ydata(), y["accel_c"])
    assert axis_of(fig, "γ_c") is axis_of(fig, "(V̇/g)_c")
    np.testing.assert_allclose(line(fig, "T_c").get_ydata(), y["T_c"] / 1e3)


def test_range_figure_against_range_in_km(mission):
    fig = sp.range_figure(mission)
    assert len(fig.axes) == 2
    assert_units(fig)
    x = line(fig, "h").get_xdata()
    assert x[0] == 0.0
    assert x[-1] == pytest.approx(mission.summary()["range_km"])
    assert "[km]" in fig.axes[1].get_xlabel()
    phi = [ln for ln in fig.axes[1].get_lines() if ln.get_label().startswith("Φ")][0]
    np.testing.assert_array_equal(phi.get_ydata(), mission.y["Phi"])
    assert np.all(phi.get_ydata() >= 0.0) and np.all(phi.get_ydata() <= 1.0)


def fake(h_c, h0=500.0):
    """A result-like object with one sample per phase (for climb_and_cruise)."""
    n = len(h_c)
    sp_ = {"h_c": np.asarray(h_c, float), "V_c": np.zeros(n), "track_vy": np.zeros(n)}
    return SimpleNamespace(setpoint=sp_.__getitem__, phase=np.arange(n),
                           t=np.arange(n, dtype=float), y={"h": np.full(n, h0)})


def test_climb_and_cruise_cuts_at_the_first_descent():
    np.testing.assert_array_equal(sp.climb_and_cruise(fake([1500, 6000, 6000, 3000, 500])),
                                  [True, True, True, False, False])
    # a pure descent is kept whole (nothing was climbed before)
    assert sp.climb_and_cruise(fake([1000, 500], h0=6000.0)).all()
    assert sp.climb_and_cruise(fake([6000])).all()


def test_envelope_trajectories_marks_phases(ac, mission, env):
    fig = sp.envelope_trajectories(ac, [mission], env=env)
    trace = line(fig, "mission")
    np.testing.assert_array_equal(trace.get_xdata(), mission.y["V"])
    np.testing.assert_array_equal(trace.get_ydata(), mission.y["h"])
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert texts.count("S") == 1 and {"A", "B", "C"} <= set(texts)
    assert "[m/s]" in fig.axes[0].get_xlabel() and "[m]" in fig.axes[0].get_ylabel()


def test_scenario_figures_pick_layouts_and_write_png(ac, dec, mission, env, tmp_path):
    assert sp.is_decoupling(dec) and not sp.is_decoupling(mission)
    before = None
    if "matplotlib.pyplot" in sys.modules:
        before = list(sys.modules["matplotlib.pyplot"].get_fignums())
    paths = sp.scenario_figures(ac, dec, tmp_path / "d")
    assert [p.name for p in paths] == ["decoupling-speed_decoupling.png"]
    paths = sp.scenario_figures(ac, mission, tmp_path / "m", env=env)
    assert [p.name.split("_", 1)[1] for p in paths] == [
        "profile.png", "powerplant.png", "caa.png", "range.png", "envelope.png"]
    for p in paths + [tmp_path / "d" / "decoupling-speed_decoupling.png"]:
        assert p.is_file() and p.read_bytes()[:8] == PNG and p.stat().st_size > 10_000
    if before is not None:  # figures built without pyplot: none left open in its registry
        assert list(sys.modules["matplotlib.pyplot"].get_fignums()) == before


def test_figure_written_to_path(dec, tmp_path):
    path = tmp_path / "sub" / "fig6.svg"
    fig = sp.decoupling_figure(dec, path=path)
    assert path.is_file() and path.read_text().lstrip().startswith("<?xml")
    assert fig.axes
