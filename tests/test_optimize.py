"""hera-sym optimize: the mission file's loader, the NLP's optimality (KKT residuals and
constraints at the solution), the optimum against the TECS-flown Table 2 profile, the free split
against the deck's, the sensitivities against finite differences, the optimum flown in closed
loop, infeasible missions named, and the command's output folder."""

from __future__ import annotations

import dataclasses
import json
import os
import signal

import casadi as ca
import numpy as np
import pytest
from readme import assert_quoted

from hera_sym.cli.main import main
from hera_sym.core.errors import DataError
from hera_sym.model.plant import PARAMS, Aircraft
from hera_sym.optimize import mission as om
from hera_sym.optimize.mission_model import PATH_STATES
from hera_sym.optimize.mission_ocp import MissionNLP, mission_nlp
from hera_sym.optimize.mission_report import SUMMARY_KEYS, comparison_table
from hera_sym.optimize.missions import MISSION_DIR, load_mission
from hera_sym.sim.scenarios import load_scenario

MISSION = (MISSION_DIR / "table2.toml").read_text()


@pytest.fixture(scope="module")
def ac():
    return Aircraft.load()


@pytest.fixture(scope="module")
def solved(ac):
    ms = load_mission()
    run = om.fly_baseline(ac)
    deck = om.solve(ac, ms, False, run=run)
    free = om.solve(ac, ms, True, run=run)
    return ms, run, deck, free


def _kkt(ac, ms, run, sol, free_split):
    """(stationarity residual, largest constraint violation, largest bound violation)."""
    nlp = mission_nlp(ac, om.closed_loop(ac).envelope, ms.intervals, free_split)
    lbx, ubx, lbg, ubg = om.bounds(nlp, ac, ms)
    s = run.summary()
    j_ref = om.objective_value(ms, s["fuel_kerosene_kg"], s["fuel_h2_kg"], s["duration_s"])
    par = om.nlp_parameters(ms, ac.p_default, j_ref)
    x = ca.MX.sym("x", nlp.size)
    grad = ca.Function("objective_gradient", [x], [ca.gradient(nlp.objective_function(x, par), x)])
    jac = ca.Function("constraint_jacobian", [x], [ca.jacobian(nlp.constraint_function(x, par), x)])
    g = np.array(nlp.constraint_function(sol.x, par)).ravel()
    stationarity = (np.array(grad(sol.x)).ravel() + np.array(jac(sol.x).T @ sol.lam_g).ravel()
                    + sol.lam_x)
    cons = np.max(np.maximum(lbg - g, 0) + np.maximum(g - ubg, 0))
    bnds = np.max(np.maximum(lbx - sol.x, 0) + np.maximum(sol.x - ubx, 0))
    return np.max(np.abs(stationarity)), cons, bnds


@pytest.mark.parametrize("free_split", [False, True])
def test_the_structured_hessian_is_casadis_own(ac, solved, free_split):
    """The Lagrangian's Hessian assembled per collocation point (what IPOPT is given) equals
    CasADi's Hessian of the whole NLP at a point off the optimum, with random multipliers and
    the smoothness term on."""
    ms, run = solved[0], solved[1]
    nlp = MissionNLP(ac, om.closed_loop(ac).envelope, ms.intervals, free_split,
                     ipopt={"structured_hessian": False})
    own = nlp.solver.get_function("nlp_hess_l")
    par = om.nlp_parameters(ms, ac.p_default, 300.0, smoothing=0.3)
    x = om.warm_start(nlp, run)
    lam_g = np.random.default_rng(3).normal(size=nlp.constraint_function.size1_out(0))
    a = np.array(ca.DM(own(x, par, 1.7, lam_g)).full())
    b = np.array(ca.DM(nlp.hessian(x, par, 1.7, lam_g)).full())
    assert np.max(np.abs(a)) > 1.0 and np.max(np.abs(a - b)) < 1e-10 * np.max(np.abs(a))


@pytest.mark.parametrize("split", ["deck", "free"])
def test_the_solution_satisfies_the_kkt_conditions(ac, solved, split):
    ms, run, deck, free = solved
    sol = deck if split == "deck" else free
    assert sol.success
    stat, cons, bnds = _kkt(ac, ms, run, sol, split == "free")
    # IPOPT relaxes the bounds by 1e-8 of their size (bound_relax_factor): scaled variables
    assert stat < 1e-6 and cons < 1e-7 and bnds < 1e-6


def test_the_optimum_keeps_the_mission_and_burns_less_than_the_table_2_profile(solved):
    ms, run, deck, free = solved
    base = run.summary()
    for sol in (deck, free):
        assert sol.state("x")[-1] == pytest.approx(ms.range_m, abs=1e-6)
        assert sol.state("h")[-1] == pytest.approx(ms.end["altitude_m"], abs=1e-6)
        assert sol.state("V")[-1] == pytest.approx(ms.end["speed_mps"], abs=1e-6)
        assert sol.state("V")[0] == pytest.approx(ms.start["speed_mps"], abs=1e-9)
        assert sol.time_s <= ms.time_max_s * (1 + 1e-6)
        assert sol.min_speed_ratio_stall >= ms.path["speed_ratio_stall_min"] - 1e-6
        # the same range and end states as the TECS-flown profile, in no more time
        assert base["range_km"] == pytest.approx(ms.range_m / 1e3, abs=0.1)
        assert sol.fuel_kerosene_kg + sol.fuel_h2_kg < \
            0.97 * (base["fuel_kerosene_kg"] + base["fuel_h2_kg"])
    # the free split can fly the deck's split, so it does at least as well, here much better
    assert free.objective <= deck.objective * (1 + 1e-9)
    assert free.objective < 0.95 * deck.objective
    # it flies the motor harder (hydrogen buys more energy per kg than kerosene)
    assert free.fuel_h2_kg > deck.fuel_h2_kg and free.fuel_kerosene_kg < deck.fuel_kerosene_kg
    assert np.all(free.w["P_EM"] <= free.w["P_EM_max"] * (1 + 1e-6))


@pytest.mark.parametrize("name, step", [("zero_fuel_mass", 50.0),
                                        ("electric_power_scale", 0.01),
                                        ("wing_area", 0.5)])
def test_sensitivities_match_finite_differences(ac, solved, name, step):
    ms, run, _, free = solved
    j_ref = free.objective  # any fixed scale: the sensitivities are in the objective's unit
    base = om.solve(ac, ms, True, x0=free.x, j_ref=j_ref)
    values = []
    for sign in (1.0, -1.0):
        p = ac.p_default.copy()
        p[PARAMS.index(name)] += sign * step
        values.append(om.solve(ac, ms, True, p=p, x0=base.x, j_ref=j_ref).objective)
    fd = (values[0] - values[1]) / (2 * step)
    assert base.sensitivities[name] == pytest.approx(fd, rel=1e-3)


def test_the_discretization_has_converged_and_the_prices_decide_the_split(ac, solved):
    """Halving the collocation intervals moves the least fuel by less than 0.1 %; with the
    mission file's prices the least-cost flight burns no hydrogen (per joule it costs more than
    kerosene), the least-CO2 one at least as much as the least-fuel one."""
    ms, run, _, free = solved
    coarse = om.solve(ac, dataclasses.replace(ms, intervals=20), True, run=run)
    fuel = free.fuel_kerosene_kg + free.fuel_h2_kg
    assert abs(coarse.fuel_kerosene_kg + coarse.fuel_h2_kg - fuel) < 1e-3 * fuel
    assert_quoted("halving the collocation intervals (20 instead of 40) changes the least fuel "
                  "by less than 0.1 %")
    cost = om.solve(ac, ms.with_objective("cost"), True, x0=free.x)
    assert cost.fuel_h2_kg < 1.0 and cost.fuel_kerosene_kg > free.fuel_kerosene_kg
    fu = ms.fuels
    per_joule = (fu["hydrogen_price_per_kg"] / fu["hydrogen_lhv_j_per_kg"]) / (
        fu["kerosene_price_per_kg"] / fu["kerosene_lhv_j_per_kg"])
    assert_quoted(f"per joule of fuel hydrogen costs {per_joule:.1f} times as much) the "
                  "least-cost mission burns no hydrogen")
    co2 = om.solve(ac, ms.with_objective("co2"), True, x0=free.x)
    assert co2.co2_kg <= free.co2_kg + 1e-6 and co2.fuel_h2_kg >= free.fuel_h2_kg - 1e-6


def test_weight_sensitivities_are_what_the_optimum_burns(solved):
    """d objective / d weight is the mass burnt (or the time) at the optimum, by the envelope
    theorem: a check of the multipliers' sign and scale."""
    for sol in solved[2:]:
        sens = sol.sensitivities
        assert sens["w_kerosene"] == pytest.approx(sol.fuel_kerosene_kg, rel=1e-6)
        assert sens["w_hydrogen"] == pytest.approx(sol.fuel_h2_kg, rel=1e-6)
        assert sens["w_time"] == pytest.approx(sol.time_s, rel=1e-6)


@pytest.mark.parametrize("split", ["deck", "free"])
def test_the_optimum_flown_by_the_tecs_burns_within_one_percent(ac, solved, split):
    ms, _, deck, free = solved
    sol = deck if split == "deck" else free
    run, figures = om.fly_optimum(ac, ms, sol)
    assert not run.error
    assert abs(figures["difference_pct"]) < 1.0 and figures["range_km"] == ms.range_m / 1e3
    # a schedule (its notes speak of the schedule's setpoints, not of its hundreds of steps)
    assert om.optimum_scenario(ms, sol).schedule
    assert not [n for n in run.notes if "phase" in n], run.notes
    assert figures["time_s"] == pytest.approx(sol.time_s, abs=60.0)
    assert figures["min_speed_ratio_stall"] > 1.3
    assert figures["within_limits"] == {"theta": True, "gamma": True,
                                        "speed_ratio_stall": True, "thrust": True}
    # the TECS follows the schedule: its setpoints are the optimum's path (and split)
    t, h, _, phi = om.path_series(sol)
    inside = run.t <= sol.time_s
    # continuous, linear between the optimum's points
    assert np.max(np.abs(run.setpoint("h_c") - np.interp(run.t, t, h))[inside]) < 1e-6
    if split == "free":
        assert np.all(run.setpoint("split_command") == 1.0)
        # the power plant flew the commanded split (within the smooth rating limits)
        flown = np.interp(run.t, t, phi)
        late = inside & (run.t > 0.3 * sol.time_s)
        assert np.max(np.abs(run.y["Phi"] - flown)[late]) < 0.02
    else:
        assert np.all(run.setpoint("split_command") == 0.0)


def test_an_infeasible_mission_names_what_binds(ac, solved):
    ms, run, _, _ = solved
    far = dataclasses.replace(ms, range_m=900e3)
    with pytest.raises(om.MissionError, match="needs a mean speed of 250.0 m/s, above the "
                                              "operating limits"):
        om.solve(ac, far, True, run=run)
    high = dataclasses.replace(ms, path={**ms.path, "cruise_altitude_m": 11500.0,
                                         "altitude_max_m": 12000.0})
    with pytest.raises(om.MissionError, match=r"cruise_altitude_m 11500 m is above the service "
                                              r"ceiling 1\d{4} m at the start mass 26000 kg"):
        om.solve(ac, high, True, run=run)
    dry = dataclasses.replace(ms, start={**ms.start, "kerosene_kg": 100.0, "hydrogen_kg": 20.0})
    with pytest.raises(om.MissionError, match="cannot be flown with the fuel on board"):
        om.solve(ac, dry, True, run=run)


class _SignalAtIteration(ca.Callback):
    """An IPOPT iteration callback that sends SIGINT to this process at iteration ``at``."""

    def __init__(self, nx, ng, npar, at=3):
        ca.Callback.__init__(self)
        self.sizes = {"f": 1, "x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "lam_p": npar}
        self.k, self.at = 0, at
        self.construct("signal_at_iteration", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_sparsity_in(self, i):
        n = self.sizes.get(ca.nlpsol_out(i), 0)
        return ca.Sparsity.dense(n) if n else ca.Sparsity(0, 0)

    def eval(self, arg):
        self.k += 1
        if self.k == self.at:
            os.kill(os.getpid(), signal.SIGINT)
        return [0]


def test_ctrl_c_in_ipopt_is_an_interrupt_not_an_infeasible_mission(ac, solved, monkeypatch,
                                                                    tmp_path, capsys):
    """A Ctrl-C while IPOPT iterates: exit 130 with one line and no output folder (not a
    'no feasible path' error)."""
    ms = solved[0]
    env = om.closed_loop(ac).envelope
    base = mission_nlp(ac, env, ms.intervals, True)
    cb = _SignalAtIteration(base.size, base.constraint_function.size1_out(0),
                            len(om.NLP_PARAMS))
    nlp = MissionNLP(ac, env, ms.intervals, True, ipopt={"iteration_callback": cb})
    monkeypatch.setattr(om, "mission_nlp", lambda *args, **kw: nlp)
    out = tmp_path / "opt"
    assert main(["optimize", "--out", str(out)]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["hera-sym optimize: interrupted"] and cb.k == 3
    assert not out.exists()


@pytest.mark.parametrize("edit, words", [
    (("[route]", "[route]\nspeed_kt = 3.0"), ("[route]", "unknown key 'speed_kt'")),
    (('kind = "fuel"', 'kind = "money"'), ("[objective] kind", "'money'")),
    (('kind = "fuel"', 'kind = "ci:-3"'), ("[objective] kind", "cost index")),
    (("time_min_s = 1800.0", "time_min_s = 4000.0"), ("time_min_s", "not below")),
    (("range_km = 445.0", "range_km = 445000.0"), ("[route] range_km", "outside")),
    (("altitude_m = 500.0\nspeed_mps = 90.0", "altitude_m = 9500.0\nspeed_mps = 90.0"),
     ("[end] altitude_m", "altitude band")),
    # the cruise altitude is the path's highest: below the start or the end it is no path
    (("altitude_max_m = 7600.0", "altitude_max_m = 7600.0\ncruise_altitude_m = 400.0"),
     ("[path] cruise_altitude_m 400 m is below [start] altitude_m 500 m",)),
    ((("altitude_m = 500.0\nspeed_mps = 90.0", "altitude_m = 3000.0\nspeed_mps = 90.0"),
      ("altitude_max_m = 7600.0", "altitude_max_m = 7600.0\ncruise_altitude_m = 2500.0")),
     ("[path] cruise_altitude_m 2500 m is below [end] altitude_m 3000 m",)),
    # no fuel on board: no mission to fly (a study's hydrogen share had divided by it)
    ((("kerosene_kg = 3600.0", "kerosene_kg = 0.0"), ("hydrogen_kg = 400.0", "hydrogen_kg = 0.0")),
     ("[start] kerosene_kg, hydrogen_kg: no fuel on board",)),
])
def test_mission_errors_name_file_and_key(tmp_path, edit, words):
    path = tmp_path / "m.toml"
    text = MISSION
    for a, b in edit if isinstance(edit[0], tuple) else (edit,):
        assert a in text
        text = text.replace(a, b, 1)
    path.write_text(text)
    with pytest.raises(DataError) as info:
        load_mission(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg
    for w in words:
        assert w in msg


def test_a_schedule_is_flown_with_continuous_setpoints(ac, tmp_path):
    """The setpoints move within each integrator call (the rates are its parameters): the
    recorded h_c, V_c are the schedule's straight lines at every output time, and the TECS
    follows a 5 m/s climb ramp with a steady lag instead of a staircase's."""
    body = """name = "ramp"\nduration_s = 200.0\noutput_step_s = 1.0\n[initial]
speed_mps = 110.0\naltitude_m = 2000.0\n[schedule]\ntime_s = [0.0, 20.0, 120.0, 200.0]
altitude_m = [2000.0, 2000.0, 2500.0, 2500.0]\nspeed_mps = [110.0, 110.0, 115.0, 115.0]\n"""
    path = tmp_path / "ramp.toml"
    path.write_text(body)
    sc = load_scenario(path)
    run = om.simulator(ac).run(sc)
    assert not run.error
    times, alts, speeds = [0.0, 20.0, 120.0, 200.0], [2000.0, 2000.0, 2500.0, 2500.0], \
        [110.0, 110.0, 115.0, 115.0]
    np.testing.assert_allclose(run.setpoint("h_c"), np.interp(run.t, times, alts), atol=1e-9)
    np.testing.assert_allclose(run.setpoint("V_c"), np.interp(run.t, times, speeds), atol=1e-9)
    lag = run.setpoint("h_c") - run.y["h"]
    late = (run.t > 80.0) & (run.t < 120.0)
    assert 0.0 < np.min(lag[late]) and np.ptp(lag[late]) < 0.2 * np.max(lag[late])
    assert abs(run.y["h"][-1] - 2500.0) < 5.0


def test_a_schedule_scenario_loads_and_refuses_bad_series(tmp_path):
    body = """name = "s"\nduration_s = 10.0\noutput_step_s = 1.0\n[initial]
speed_mps = 100.0\naltitude_m = 1000.0\n[schedule]\ntime_s = [0.0, 10.0]
altitude_m = [1000.0, 1100.0]\nspeed_mps = [100.0, 104.0]\n"""
    path = tmp_path / "s.toml"
    path.write_text(body)
    sc = load_scenario(path)
    assert len(sc.phases) == 10
    # continuous setpoints: each step starts where the last ended and ramps to the next
    assert [p.altitude_m for p in sc.phases][:2] == pytest.approx([1000.0, 1010.0])
    assert sc.phases[0].altitude_rate_mps == pytest.approx(10.0)
    assert sc.phases[0].speed_rate_mps2 == pytest.approx(0.4)
    last = sc.phases[-1]  # ... the last step too, to the series' end at the run's end
    assert last.speed_mps == pytest.approx(103.6) and last.speed_rate_mps2 == pytest.approx(0.4)
    assert last.altitude_rate_mps == pytest.approx(10.0)
    for a, b, words in [("time_s = [0.0, 10.0]", "time_s = [0.0, 5.0]", "before duration_s"),
                        ("time_s = [0.0, 10.0]", "time_s = [1.0, 10.0]", "from 0 s"),
                        ("speed_mps = [100.0, 104.0]", "speed_mps = [100.0]", "at least two"),
                        ("[schedule]", "[[phase]]\naltitude_m = 1.0\nspeed_mps = 100.0\n"
                         "[schedule]", "either [[phase]]")]:
        path.write_text(body.replace(a, b))
        with pytest.raises(DataError, match=words.replace("[", r"\[")):
            load_scenario(path)


def test_the_command_writes_its_folder_and_json(tmp_path, capsys):
    out = tmp_path / "opt"
    assert main(["optimize", "--out", str(out), "--json", "--plot"]) == 0
    summary = json.loads(capsys.readouterr().out)
    issue_keys = {"mission", "objective", "status", "iterations", "solve_time_s",
                  "fuel_kerosene_kg", "fuel_h2_kg", "co2_kg", "time_s", "range_km",
                  "cruise_altitude_m", "closed_loop", "baseline", "sensitivities"}
    assert issue_keys <= set(SUMMARY_KEYS) <= set(summary)
    for key in ("fuel_kerosene_kg", "fuel_h2_kg", "min_speed_ratio_stall", "difference_pct"):
        assert key in summary["closed_loop"]
    names = {p.name for p in out.iterdir()}
    assert {"trajectory.csv", "trajectory_deck.csv", "scenario.toml", "scenario_deck.toml",
            "summary.json", "mission_range.png", "mission_power.png",
            "mission_envelope.png"} <= names
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header.startswith("t [s],V [m/s],gamma [rad],h [m]") and "Phi [-]" in header
    assert json.loads((out / "summary.json").read_text())["co2_kg"] == \
        pytest.approx(summary["co2_kg"])
    # "objective" names what was minimised (its value is objective_value, not written over)
    assert summary["objective"] == "fuel"
    assert summary["objective_value"] == pytest.approx(summary["fuel_kerosene_kg"]
                                                       + summary["fuel_h2_kg"])
    # the scenario file flies the optimum
    sc = load_scenario(out / "scenario.toml")
    assert sc.duration_s == pytest.approx(np.floor(summary["time_s"] + 600.0))
    assert sc.phases[-1].split == pytest.approx(1.0, abs=1e-3)  # the motors at their rating
    assert load_scenario(out / "scenario_deck.toml").phases[-1].split is None
    # the README's table and figures are this run's
    assert_quoted(comparison_table(summary))
    assert_quoted(f"saves {summary['free_split_saving_pct']:.1f} % of the deck split's fuel "
                  f"mass and {summary['saving_vs_baseline_pct']:.1f} % of the Table 2")
    base = summary["baseline"]["fuel_kerosene_kg"] + summary["baseline"]["fuel_h2_kg"]
    deck = summary["deck_split"]["fuel_kerosene_kg"] + summary["deck_split"]["fuel_h2_kg"]
    assert_quoted(f"{100 * (base - deck) / base:.1f} % less fuel than the Table 2 profile")
    def signed(value, digits):  # the README's minus sign
        return f"{value:.{digits}f}".replace("-", "−")

    cl = summary["closed_loop"]
    assert_quoted(f"free-split optimum burns {signed(cl['difference_pct'], 2)} % of the "
                  f"optimum's fuel (target within 1 %), with min V/V_S "
                  f"{cl['min_speed_ratio_stall']:.2f} and θ between "
                  f"{signed(cl['min_theta_deg'], 1)} and {signed(cl['max_theta_deg'], 1)} deg")
    cl = summary["deck_split"]["closed_loop"]
    assert_quoted(f"deck-split optimum burns {cl['difference_pct']:.2f} % more than the "
                  f"optimum, with min V/V_S {cl['min_speed_ratio_stall']:.2f} and θ between "
                  f"{signed(cl['min_theta_deg'], 1)} and {signed(cl['max_theta_deg'], 1)} deg")
    assert_quoted(f"(up to {round(cl['max_altitude_error_m'], -1):.0f} m in the descent)")
    assert_quoted(f"climbs gradually to "
                  f"{round(summary['deck_split']['cruise_altitude_m'], -1):.0f} m while it")
    assert_quoted(f"flies the range {cl['time_s'] - summary['deck_split']['time_s']:.0f} s "
                  f"later than the optimum and is at {cl['final_altitude_m']:.0f} m and "
                  f"{cl['final_speed_mps']:.0f} m/s there")
    assert_quoted(f"27 % less CO2. It uses {summary['fuel_h2_kg']:.0f} of the 400 kg".replace(
        "27", f"{100 * (1 - summary['co2_kg'] / summary['baseline']['co2_kg']):.0f}"))
    # a bad flag: one line, exit 2, nothing written
    assert main(["optimize", "--objective", "speed", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--objective" in err and not (tmp_path / "x").exists()


@pytest.mark.parametrize("edit, words", [
    (None, None),
    (("range_km = 445.0", "range_km = 400.0"), "[route] range_km 400 km, the baseline's 445.0"),
    (("hydrogen_kg = 400.0", "hydrogen_kg = 390.0"), "[start] hydrogen_kg 390 kg"),
    (("altitude_m = 500.0\nspeed_mps = 100.0", "altitude_m = 800.0\nspeed_mps = 100.0"),
     "[start] altitude_m 800 m"),
    (("altitude_m = 500.0\nspeed_mps = 90.0", "altitude_m = 500.0\nspeed_mps = 95.0"),
     "[end] speed_mps 95 m/s"),
    (("time_max_s = 3600.0", "time_max_s = 3000.0"), "without the baseline's 3600 s"),
])
def test_only_the_mission_the_baseline_flies_is_compared_with_it(solved, tmp_path, edit, words):
    """The TECS-flown Table 2 profile is the comparison for table2 alone (and a copy of it):
    another start or end state, fuel load, range or time window is another flight."""
    run = solved[1]
    path = tmp_path / "m.toml"
    path.write_text(MISSION if edit is None else MISSION.replace(*edit, 1))
    assert edit is None or path.read_text() != MISSION
    why = om.baseline_difference(load_mission(path), run)
    assert why is None if words is None else words in why


def test_another_mission_is_not_compared_with_the_table_2_profile(tmp_path, capsys,
                                                                   monkeypatch):
    """``hera-sym optimize`` on a mission the baseline does not fly (10 kg less hydrogen):
    the summary has no baseline figures nor saving against it and says why in one line; the
    text has no Table 2 row (they had compared the mission with the Table 2 flight)."""
    path = tmp_path / "h390.toml"
    path.write_text(MISSION.replace("hydrogen_kg = 400.0", "hydrogen_kg = 390.0", 1)
                    .replace('name = "table2"', 'name = "h390"'))
    out = tmp_path / "opt"
    from hera_sym.plots import mission as mission_plots

    drawn, masses = [], []
    real_runs, real_paths = mission_plots._runs, mission_plots.envelope_trajectories

    def runs(report):
        out = real_runs(report)
        drawn.extend(label for label, *_ in out)
        return out

    def paths(ac, runs, path=None, mass=None):
        masses.append(mass)
        return real_paths(ac, runs, path=path, mass=mass)
    monkeypatch.setattr(mission_plots, "_runs", runs)
    monkeypatch.setattr(mission_plots, "envelope_trajectories", paths)
    assert main(["optimize", str(path), "--out", str(out), "--plot"]) == 0
    text = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    # the figures leave the Table 2 flight out too, and draw the envelope at this mission's
    # start mass (they drew the Table 2 flight and its mass)
    assert drawn and not any(label.startswith("Table 2") for label in drawn)
    assert masses == [pytest.approx(22000.0 + 3600.0 + 390.0)]
    assert summary["baseline"] is None and summary["saving_vs_baseline_pct"] is None
    note = summary["baseline_note"]
    assert note.startswith(f"{path}: not the Table 2 profile's flight ([start] hydrogen_kg 390 "
                           "kg, the baseline's 400 kg)") and "\n" not in note
    assert f"  {note}" in text.splitlines() and "Table 2 profile, TECS" not in text
    assert summary["fuel_h2_kg"] <= 390.0 and summary["deck_split"]["fuel_h2_kg"] > 0.0
    assert "Table 2 profile" not in comparison_table(summary)


@pytest.mark.parametrize("edit, words", [
    ({"hydrogen_kg = 400.0": "hydrogen_kg = 2000.0"},
     "[start] hydrogen_kg: 2000 kg of hydrogen is more than the tank holds (800 kg)"),
    # 22 000 kg zero-fuel mass: both loads within their tanks, their sum above the MTOM
    ({"kerosene_kg = 3600.0": "kerosene_kg = 5100.0", "hydrogen_kg = 400.0": "hydrogen_kg = 600.0"},
     "[start] kerosene_kg, hydrogen_kg: the start mass 27700 kg (zero-fuel mass and fuel) is "
     "above the MTOM 27600 kg"),
])
def test_a_fuel_load_the_aircraft_cannot_carry_is_refused_before_any_solve(
        tmp_path, capsys, monkeypatch, edit, words):
    """Over a tank or over the MTOM: one line naming the mission file and its [start] key,
    before any NLP is built (it had been found after both solves, by the simulator flying the
    optimum, naming the generated scenario)."""
    path = tmp_path / "heavy.toml"
    text = MISSION
    for a, b in edit.items():
        text = text.replace(a, b, 1)
    path.write_text(text)

    def no_solve(*args, **kw):
        raise AssertionError("an NLP was built")

    monkeypatch.setattr(om, "mission_nlp", no_solve)
    assert main(["optimize", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and f"{path}: {words}" in err
    assert not (tmp_path / "o").exists()


def test_co2_objective_weights_only_kerosene(solved):
    ms = solved[0]
    co2 = ms.with_objective("co2")
    assert om.objective_weights(co2) == (ms.fuels["co2_per_kerosene"], 0.0, 0.0)
    assert om.objective_weights(ms.with_objective("ci:30")) == (1.0, 1.0, 0.5)
    assert PATH_STATES.names[:3] == ("V", "gamma", "h")


def test_another_objective_does_not_replace_the_mission_s_own_results():
    """``hera-sym optimize table2 --objective co2`` wrote into ./hera_optimize/table2 too,
    replacing the fuel optimum's folder (found by a review)."""
    from pathlib import Path

    from hera_sym.cli.optimize import default_out

    ms = load_mission("table2")
    assert default_out(ms, ms.objective) == Path("hera_optimize") / "table2"
    assert default_out(ms.with_objective("co2"), ms.objective) == \
        Path("hera_optimize") / "table2-co2"
    assert default_out(ms.with_objective("ci:30"), ms.objective).name == "table2-ci30"
