"""Closed-loop behaviour of the shipped scenarios (paper Sect. 4.1-4.5), accuracy, failures."""

import math
from dataclasses import replace

import numpy as np
import pytest
from readme import assert_quoted

from hera_sym.core.errors import DataError
from hera_sym.sim.scenarios import Phase, Scenario, load_scenario, shipped_scenarios
from hera_sym.sim.simulator import SimulationError, simulator

RESULTS = {}


@pytest.fixture(scope="module")
def sim(ac):
    s = simulator(ac)
    return s, s.controller()  # (simulator, controller defaults)


@pytest.fixture(scope="module")
def run(sim):
    s, c = sim

    def get(name):
        if name not in RESULTS:
            RESULTS[name] = s.run(load_scenario(name), c)
        return RESULTS[name]
    return get


def test_shipped_scenarios():
    assert set(shipped_scenarios()) == {"decoupling-speed", "decoupling-altitude",
                                        "climb-stall-protection", "climb-max-roc", "descent",
                                        "mission"}


def test_decoupling_speed_step_keeps_the_altitude(run):
    res = run("decoupling-speed")
    assert not res.error
    assert abs(res.y["h"][-1] - 3000.0) < 0.5
    assert abs(res.y["V"][-1] - 107.0) < 0.05  # reached within the 120 s
    assert res.t[-1] == pytest.approx(120.0)


def test_decoupling_altitude_step_keeps_the_speed(run):
    res = run("decoupling-altitude")
    assert abs(res.y["V"][-1] - 105.0) < 0.1
    assert abs(res.y["h"][-1] - 3010.0) < 0.2


def test_energy_rates_have_the_same_dynamics(run):
    """Sect. 4.1: for a path or a speed command the errors of E_dot and L_dot decay alike,
    both commands (thrust and pitch) move at once."""
    res = run("decoupling-altitude")
    early = res.t < 5.0
    assert np.max(res.y["T_c"][early]) > res.y["T_c"][0] + 100.0
    assert np.max(res.y["theta_c"][early]) > res.y["theta_c"][0] + math.radians(0.05)


def test_stall_protection_climb(run):
    res = run("climb-stall-protection")
    assert not res.error
    ratio = res.y["speed_ratio_stall"]
    assert np.min(ratio) > 1.1
    # the speed setpoint (82 m/s) is below V_S at 6000 m: the protection overrides it
    assert np.max(res.y["sigma_vmin"]) > 0.5
    assert res.y["V"][-1] > 82.0 + 5.0
    # comfort limits on the command; the attitude follows within the inner loop's overshoot
    assert np.all(res.y["theta_c"] <= math.radians(15.0) + 1e-9)
    assert np.all(res.y["theta_c"] >= math.radians(-5.0) - 1e-9)
    assert np.max(res.y["theta"]) < math.radians(15.5)
    assert np.min(res.y["theta"]) > math.radians(-5.0)
    # reaches 6000 m and levels off
    assert abs(res.y["h"][-1] - 6000.0) < 2.0 and abs(res.y["h_dot"][-1]) < 0.05


def test_fastest_climb_tracks_vy_at_full_throttle(run):
    res = run("climb-max-roc")
    climb = (res.y["h"] > 1100.0) & (res.y["h"] < 5800.0)
    assert np.mean(res.y["delta_T"][climb] > 0.98) > 0.6  # throttle saturated most of it
    assert np.max(res.y["soecp"][climb]) > 0.9  # speed-on-elevator priority
    err = res.y["V"][climb] - res.y["V_y"][climb]
    assert np.median(np.abs(err)) < 1.0 and np.max(np.abs(err)) < 5.0
    assert abs(res.y["h"][-1] - 6000.0) < 2.0


def test_descent_at_idle_with_path_priority(run):
    res = run("descent")
    descending = (res.y["h"] < 5500.0) & (res.y["h"] > 1500.0)
    assert np.mean(res.y["delta_T"][descending] < 0.02) > 0.5  # idle
    assert np.max(res.y["poecp"][descending]) > 0.9
    assert np.min(res.y["h"]) > 1000.0 - 50.0  # undershoot below 50 m
    assert abs(res.y["h"][-1] - 1000.0) < 2.0
    # the thermal engine keeps its idle power, the motor is off (Sect. 4.4)
    idle = descending & (res.y["delta_T"] < 0.01)
    assert np.all(res.y["P_TE"][idle] > 0.9 * 1.2e5) and np.all(res.y["P_EM"][idle] < 2e3)
    # the protection's tails leak into the allocation (the README's decisions list)
    part = descending & (res.y["delta_T"] < 0.02)
    y = {k: res.y[k][part] for k in ("sigma_vmax", "soecp", "poecp")}
    assert_quoted(f"σ_Vmax reaches {np.max(y['sigma_vmax']):.2f} and SoECP follows it (up to "
                  f"{np.max(y['soecp']):.2f}, median {np.median(y['soecp']):.2f}) while PoECP "
                  f"stays above {np.floor(100 * np.min(y['poecp'])) / 100:.2f}")


def test_mission_profile(run):
    """Table 2: every setpoint reached in order; about 400 km in about an hour; Phi between
    0.6 and 0.7 while the thrust command is not saturated."""
    res = run("mission")
    assert not res.error and not res.notes
    assert list(np.unique(res.phase)) == [0, 1, 2, 3, 4]
    assert np.all(np.diff(res.phase) >= 0)
    s = res.summary()
    assert 350.0 < s["range_km"] < 470.0
    assert res.t[-1] == pytest.approx(3600.0)
    assert 0.6 <= s["hybridization_mean"] <= 0.7
    assert abs(s["final_altitude_m"] - 500.0) < 2.0 and abs(s["final_speed_mps"] - 90.0) < 0.5
    for k, (h, v) in enumerate([(1500, 100), (6000, 110), (6000, 140), (3000, 120)]):
        end = np.nonzero(res.phase == k)[0][-1]
        if k != 2:  # the cruise ends after its time, the others on their targets
            assert abs(res.y["h"][end] - h) <= 10.0 and abs(res.y["V"][end] - v) <= 1.0
    assert s["soecp_time_s"] > 0 and s["poecp_time_s"] > 0
    assert s["nonsmooth_ops"] == 0


def test_default_tolerances_match_a_tight_solve(ac, run):
    """Accuracy over the mission: altitude within 0.01 m, speed within 0.001 m/s of a solve
    with tolerances a thousand times tighter (the bounds the controller reference quotes;
    measured 0.003-0.006 m and 0.0002 m/s, which move at the last bits of the machine's
    arithmetic)."""
    ref = run("mission")
    tight = simulator(ac, options={"abstol": 1e-9, "reltol": 1e-10,
                                      "max_num_steps": 1000000})
    c = tight.controller()
    res = tight.run(load_scenario("mission"), c)
    n = min(len(res.t), len(ref.t))
    assert np.array_equal(res.phase[:n], ref.phase[:n])
    dh = np.max(np.abs(res.y["h"][:n] - ref.y["h"][:n]))
    dv = np.max(np.abs(res.y["V"][:n] - ref.y["V"][:n]))
    assert dh < 0.01 and dv < 0.001
    assert_quoted("stay within 0.01 m of altitude and 0.001 m/s of speed")


def test_a_tank_run_dry_stops_the_run_with_its_time(ac, sim):
    s, c = sim
    m0 = ac.zero_fuel_mass
    sc = Scenario(name="dry", description="", path=None, duration_s=600.0, output_step_s=0.5,
                  speed_mps=105.0, altitude_m=3000.0, mass_kg=m0 + 5.0,
                  phases=(Phase(altitude_m=3000.0, speed_mps=105.0),))
    res = s.run(sc, c)
    assert "tank ran dry" in res.error and "t = " in res.error
    assert 10.0 < res.t[-1] < 600.0
    tank = "fuel_h2" if "hydrogen" in res.error else "fuel_kerosene"
    assert -0.01 <= res.y[tank][-1] < 0.01  # stopped when it ran out
    assert len(res.t) == len(res.y["h"])  # the results up to then are kept
    with pytest.raises(SimulationError) as err:
        s.run(sc, c, strict=True)
    assert err.value.result.t[-1] == res.t[-1]


@pytest.mark.parametrize("duration,times", [(60.0, [0.0, 60.0]),
                                            (130.0, [0.0, 60.0, 120.0])])
def test_nothing_past_the_end_is_integrated_or_scanned(ac, sim, duration, times):
    """A short run on a coarse output grid: the integrator stops at the run's last output
    point. (It integrated whole 400-point chunks: a 60 s run on a 60 s grid went on to
    t = 24000 s and reported the run stopped by a tank run dry long after its end.) The
    20 kg of hydrogen on board here last about 20 minutes: a scan past the end fails."""
    s, c = sim
    sc = Scenario(name="coarse", description="", path=None, duration_s=duration,
                  output_step_s=60.0, speed_mps=105.0, altitude_m=3000.0, mass_kg=None,
                  kerosene_kg=2000.0, hydrogen_kg=20.0,
                  phases=(Phase(altitude_m=3000.0, speed_mps=105.0),))
    res = s.run(sc, c)
    assert res.error == ""
    assert res.t.tolist() == times
    assert 0.0 < res.y["fuel_h2"][-1] < 20.0


def test_a_table_left_stops_the_run(ac, sim):
    """A state outside the aircraft data (here 13.5 km, above the tables' 13 km) stops the
    run at once with the query named, instead of flying on the clipped tables."""
    s, c = sim
    from hera_sym.analysis.trim import trim
    from hera_sym.control.closed_loop import CL_STATES

    op = trim(ac, speed=105.0, altitude=3000.0, mass=26000.0)
    x0 = s.cl.initial_state(op, c)
    CL_STATES.view(x0).z_E = -13500.0
    sc = Scenario(name="high", description="", path=None, duration_s=100.0, output_step_s=0.5,
                  speed_mps=105.0, altitude_m=13500.0, mass_kg=26000.0,
                  phases=(Phase(altitude_m=13500.0, speed_mps=105.0),))
    res = s.run(sc, c, x0=x0)
    assert "left the data" in res.error and "altitude" in res.error
    assert res.t.tolist() == [0.0] and "t = 0.0 s" in res.error  # the start itself is tested
    x0 = s.cl.initial_state(op, c)
    CL_STATES.view(x0).m_ker = -1.0  # a given start with a tank below empty
    res = s.run(replace(sc, altitude_m=3000.0), c, x0=x0)
    assert res.error.startswith("stopped at t = 0.0 s") and "kerosene tank ran dry" in res.error
    assert res.t.tolist() == [0.0] and len(res.y["h"]) == 1


@pytest.mark.parametrize("text, match", [
    ("duration_s = 10\n[initial]\nspeed_mps = 100\naltitude_m = 1000\n",
     "either .{2}phase.{2} tables or a .schedule."),
    ("duration_s = 10\n[initial]\nspeed_mps = 100\naltitude_m = 1000\n[[phase]]\n"
     "altitude_m = 1000\n", "either speed_mps"),
    ("duration_s = 10\n[initial]\nspeed_mps = 100\naltitude_m = 1000\n[[phase]]\n"
     "altitude_m = 1000\nspeed = \"fast\"\n", "expected \"V_y\""),
    ("duration_s = 10\n[initial]\nspeed_mps = 1e4\naltitude_m = 1000\n[[phase]]\n"
     "altitude_m = 1000\nspeed_mps = 100\n", "speed_mps: 10000 m/s is outside"),
    ("duration_s = 10\nspeed = 3\n[initial]\nspeed_mps = 100\naltitude_m = 1000\n[[phase]]\n"
     "altitude_m = 1000\nspeed_mps = 100\n", "unknown key 'speed'"),
    ("duration_s = 10\n[initial]\nspeed_mps = 100\naltitude_m = 1000\n[[phase]]\n"
     "altitude_m = 1000\nspeed_mps = 100\nuntil = \"time\"\n", "needs duration_s"),
    ("duration_s = nan\n[initial]\nspeed_mps = 100\naltitude_m = 1000\n[[phase]]\n"
     "altitude_m = 1000\nspeed_mps = 100\n", "not a finite number"),
    # keys that did nothing: a timed phase's targets, a phase of no length (it lasted a step)
    ("duration_s = 10\n[initial]\nspeed_mps = 100\naltitude_m = 1000\n[[phase]]\n"
     "altitude_m = 1000\nspeed_mps = 100\nuntil = \"time\"\nduration_s = 5\nhold_s = 3\n",
     "phase 1 hold_s: a phase with until = \"time\" ends after duration_s and has no targets"),
    ("duration_s = 10\n[initial]\nspeed_mps = 100\naltitude_m = 1000\n[[phase]]\n"
     "altitude_m = 1000\nspeed_mps = 100\nuntil = \"time\"\nduration_s = 0\n",
     "phase 1 duration_s: expected a positive duration"),
])
def test_bad_scenarios_get_one_line_errors(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(DataError, match=match) as err:
        load_scenario(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_unknown_scenario_name_lists_the_shipped_ones():
    with pytest.raises(DataError, match="shipped: .*mission"):
        load_scenario("no-such-scenario")


def test_an_integration_failure_stops_the_run_with_its_time(ac):
    """CVODES refusing to go on (here: far too few steps allowed) ends the run with one line
    naming the time span and the state; the results up to then are kept."""
    s = simulator(ac, options={"abstol": 1e-6, "reltol": 1e-7, "max_num_steps": 3})
    c = s.controller()
    res = s.run(load_scenario("decoupling-altitude"), c)
    assert res.error.startswith("integration failed between t = 0.0 s")
    assert "h = 3000.0 m" in res.error and "V = 105.00 m/s" in res.error
    assert "\n" not in res.error
    assert len(res.t) == 1 and res.t[0] == 0.0  # the initial point is kept


def test_initial_fuel_load_from_the_scenario(ac, sim, tmp_path):
    """[initial] may give the fuel on board instead of the mass: the states carry it, the mass
    is the zero-fuel mass plus the fuel, and more than a tank holds is refused."""
    s, c = sim
    path = tmp_path / "fuel.toml"
    path.write_text("duration_s = 20\n[initial]\nspeed_mps = 105\naltitude_m = 3000\n"
                    "kerosene_kg = 3000\nhydrogen_kg = 150\n[[phase]]\naltitude_m = 3000\n"
                    "speed_mps = 105\n")
    res = s.run(load_scenario(path), c)
    assert not res.error
    assert res.y["fuel_kerosene"][0] == 3000.0 and res.y["fuel_h2"][0] == 150.0
    assert res.y["mass"][0] == pytest.approx(ac.zero_fuel_mass + 3150.0)
    assert np.max(np.abs(res.y["h"] - 3000.0)) < 0.05  # still a trim: the split is free
    path.write_text(path.read_text().replace("hydrogen_kg = 150", "hydrogen_kg = 5000"))
    with pytest.raises(DataError, match="hydrogen_kg: 5000 kg is more than the tank holds"):
        s.run(load_scenario(path), c)
    path.write_text(path.read_text().replace("hydrogen_kg = 5000\n", ""))
    with pytest.raises(DataError, match="give mass_kg, or kerosene_kg and hydrogen_kg"):
        load_scenario(path)


def test_toml_readers_share_their_checks(tmp_path):
    """One reader for every small TOML file: the same one-line errors for a missing file, a
    bad byte, broken TOML, an unknown key and a number out of range."""
    from hera_sym.core.toml_files import check_keys, check_number, read_toml, resolve

    with pytest.raises(DataError, match="scenario file not found"):
        read_toml(tmp_path / "nope.toml", "scenario file")
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"\xff\xfe")
    with pytest.raises(DataError, match="not UTF-8"):
        read_toml(bad, "x")
    bad.write_text("a = [")
    with pytest.raises(DataError, match="not valid TOML"):
        read_toml(bad, "x")
    bom = tmp_path / "bom.toml"
    bom.write_bytes("\ufeffa = 1\n".encode())
    assert read_toml(bom, "x") == {"a": 1}
    with pytest.raises(DataError, match="unknown key 'b'"):
        check_keys(bom, "top", {"b": 1}, ("a",))
    with pytest.raises(DataError, match="missing key 'a'"):
        check_keys(bom, "top", {}, ("a",), ("a",))
    with pytest.raises(DataError, match="2 m is outside"):
        check_number(bom, "h", 2, 0.0, 1.0, "m")
    with pytest.raises(DataError, match="not an integer"):
        check_number(bom, "n", 1.5, 0, 3, "", integer=True)
    assert resolve(bom, tmp_path, "x") == bom
    assert resolve("bom", tmp_path, "thing") == tmp_path / "bom.toml"
    with pytest.raises(DataError, match="thing 'zz': no such file or shipped thing"):
        resolve("zz", tmp_path, "thing")


def test_a_start_where_the_protection_is_active_is_noted(run):
    """The descent starts at V/V_min = 1.161 (sigma_Vmin = 0.49): the protection commands
    +0.049 g from t = 0, and the run says so; a start in the quiet middle of the envelope
    has no such note."""
    notes = [n for n in run("descent").notes if "not quiet" in n]
    assert len(notes) == 1
    assert "sigma_vmin = 0.49 at V/V_min = 1.161" in notes[0] and "+0.049" in notes[0]
    climb = [n for n in run("climb-stall-protection").notes if "not quiet" in n]
    assert len(climb) == 1 and "sigma_vmin = 0.08 at V/V_min = 1.235" in climb[0]
    assert "+0.008" in climb[0]
    assert not [n for n in run("decoupling-speed").notes if "not quiet" in n]
    assert not [n for n in run("mission").notes if "not quiet" in n]


def test_a_simulator_of_a_few_outputs_gives_the_same_runs(ac, run):
    """A campaign's simulator evaluates only what its observables read (and what the run's
    own checks read): the states and those outputs are bit-identical to the full simulator's,
    the other outputs are not computed; an unknown name is refused."""
    from hera_sym.campaigns.montecarlo import OBSERVED_OUTPUTS
    from hera_sym.sim.simulator import SCAN_OUTPUTS

    few = simulator(ac, outputs=OBSERVED_OUTPUTS)
    assert few.compiled and set(few.output_names) == set(OBSERVED_OUTPUTS) | set(SCAN_OUTPUTS)
    full = run("climb-stall-protection")
    res = few.run(load_scenario("climb-stall-protection"))
    assert np.array_equal(res.x, full.x) and np.array_equal(res.t, full.t)
    for n in OBSERVED_OUTPUTS:
        assert np.array_equal(res.y[n], full.y[n]), n
    assert "T_c" not in res.y and "T_c" in full.y
    with pytest.raises(ValueError, match="bogus are not closed-loop outputs"):
        simulator(ac, outputs=("h", "bogus"))


def test_a_continued_run_counts_time_from_the_start_and_notes_its_start_once(ac, sim):
    s, c = sim
    sc = load_scenario("descent")
    short = Scenario(**{**sc.__dict__, "duration_s": 100.0})
    first = s.run(short, c)
    more = s.run(Scenario(**{**short.__dict__, "duration_s": 50.0}), c, x0=first.x[-1])
    both = first.continued(more)
    assert both.t[-1] == pytest.approx(150.0) and both.t.size == first.t.size + more.t.size - 1
    assert [n for n in both.notes if n.startswith("the start is not quiet")] == \
        [n for n in first.notes if n.startswith("the start is not quiet")]
    failed = replace(more, error="stopped at t = 12.0 s (h = 1 m, V = 1 m/s, phase 1): x")
    assert "continuation at t = 100.0 s" in first.continued(failed).error
    # the end notes (targets not met by the end): the first run's end is not the joined
    # run's, so only the continuation's is kept, at the joined run's end time (the first
    # 100 s of the descent end far above its 1000 m; found by a review)
    end = [n for n in first.notes if " by the end (100 s)" in n]
    assert len(end) == 1 and end[0].startswith("phase 1 of 1 did not meet its targets"), \
        first.notes
    assert [n for n in both.notes if "by the end" in n] == \
        [n.replace("by the end (50 s)", "by the end (150 s)") for n in more.notes
         if "by the end" in n]
    assert all("by the end (100 s)" not in n for n in both.notes)


def test_the_integrators_parameter_vector_is_packed_in_sim_params_order():
    from hera_sym.control.closed_loop import SETPOINTS
    from hera_sym.control.parameters import CONTROLLER
    from hera_sym.model.plant import PARAMS
    from hera_sym.sim.simulator import RAMPS, SIM_PARAMS, sim_params

    rng = np.random.default_rng(4)
    r, c, p, rates = (rng.normal(size=len(v)) for v in (SETPOINTS, CONTROLLER, PARAMS, RAMPS))
    packed = SIM_PARAMS.pack({**SETPOINTS.unpack(r), **CONTROLLER.unpack(c),
                              **PARAMS.unpack(p), **RAMPS.unpack(rates), "span": 12.5})
    assert np.array_equal(sim_params(r, c, p, rates, 12.5), packed)


THREADED_RUNS = """
import threading
import numpy as np
from hera_sym.model.plant import Aircraft
from hera_sym.sim.scenarios import load_scenario
from hera_sym.sim.simulator import simulator
s = simulator(Aircraft.load(), outputs=())
c = s.controller()
names = ["decoupling-speed", "descent", "climb-max-roc", "decoupling-altitude"]
serial = {n: s.run(load_scenario(n), c) for n in names}
bad = []
def work(i):
    for j in range(6):
        n = names[(i + j) % 4]
        r, ref = s.run(load_scenario(n), c), serial[n]
        if not (np.array_equal(r.x, ref.x) and r.notes == ref.notes
                and all(np.array_equal(r.y[k], ref.y[k]) for k in r.y)):
            bad.append(n)
threads = [threading.Thread(target=work, args=(i,)) for i in range(8)]
for t in threads:
    t.start()
for t in threads:
    t.join()
print("mismatches", len(bad))
"""


def test_one_simulator_flies_from_several_threads():
    """Eight threads running one simulator: every run is the serial run to the last bit (its
    start's rootfinders and its numpy-buffered calls take turns; the bumpless start's
    rootfinder crashed the process, and the buffers mixed the runs' t = 0 outputs). In a
    child process, so that a crash fails this test and not the suite."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-X", "faulthandler", "-c", THREADED_RUNS],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "mismatches 0", out.stdout


def test_the_range_check_reads_the_powers_of_the_split_flown(ac, sim):
    """Under a supervisory power split the thrust and fuel tables are read at that split's
    powers, and so is the run's range check: the queries the simulator tests at each point
    are the powers the plant flies (P_sh, P_TE, P_EM per unit), not the deck's split. With
    the deck's split they are the deck's to the last bit."""
    s, c = sim
    labels = ac.query_labels
    flown = {"thrust.shaft_power [W]": "P_sh", "fuel_kerosene.thermal_power [W]": "P_TE",
             "fuel_hydrogen.electric_power [W]": "P_EM"}
    sc = Scenario(name="split", description="", path=None, duration_s=30.0, output_step_s=0.5,
                  speed_mps=105.0, altitude_m=3000.0, mass_kg=None,
                  phases=(Phase(altitude_m=3200.0, speed_mps=110.0, split=0.1),))
    res = s.run(sc, c)
    assert not res.error
    cols = np.arange(10, res.t.size, 10)
    _, q = s._eval_outputs(res.x[cols].T.copy(), res.setpoints[cols].T.copy(), c,
                           s.cl.params.defaults)
    for label, name in flown.items():
        np.testing.assert_allclose(q[labels.index(label)], res.y[name][cols], rtol=1e-12)
    from hera_sym.control.closed_loop import CL_STATES
    from hera_sym.model.plant import STATES

    xp, u = res.x[cols][:, CL_STATES.indices(STATES.names)], \
        res.x[cols][:, CL_STATES.indices(("delta_e", "delta_T"))]
    deck = np.column_stack([np.array(ac.queries(xp[k], u[k], ac.p_default)).ravel()
                            for k in range(cols.size)])
    k_em = labels.index("fuel_hydrogen.electric_power [W]")
    assert np.max(np.abs(deck[k_em] - q[k_em])) > 1e4  # the deck's split is another one
    off = np.array(ac.range_queries(xp[0], u[0], ac.p_default, [0.1, 0.0])).ravel()
    assert np.array_equal(off, deck[:, 0])  # blend 0: the deck's, to the bit


@pytest.mark.parametrize("driver", ["direct", "casadi"])
def test_a_split_switched_on_out_of_the_data_stops_the_run_at_the_switch(ac, sim, driver):
    """A phase that switches the supervisory split on moves the table queries at the same
    state: with the electric rating doubled, a full-electric split in a climb asks the
    hydrogen table for 1.46 MW, beyond its data (1.2 MW). The run stops at the switch, whose
    point (phase 1's, which passed) is the last one kept; it had stopped half a second later,
    at the next output point."""
    from hera_sym.sim.simulator import Simulator

    s, c = sim
    fly = s if driver == "direct" else Simulator(s.cl, outputs=(), driver="casadi")
    p = ac.params.pack({"electric_power_scale": 2.0})
    sc = Scenario(name="switch", description="", path=None, duration_s=60.0, output_step_s=0.5,
                  speed_mps=105.0, altitude_m=3000.0, mass_kg=None,
                  phases=(Phase(altitude_m=5000.0, speed_mps=105.0, until="time",
                                duration_s=20.0),
                          Phase(altitude_m=5000.0, speed_mps=105.0, split=1.0)))
    res = fly.run(sc, c, p)
    assert res.error.startswith("stopped at t = 20.0 s (h = 3136.8 m"), res.error
    assert "phase 2): a table query left the data: fuel_hydrogen.electric_power" in res.error
    assert res.t[-1] == 20.0 and res.phase[-1] == 0
    # the same switch inside the data goes on: the check costs one point at a switch
    ok = fly.run(sc, c, ac.params.pack({"electric_power_scale": 1.6}))
    assert not ok.error and ok.t[-1] == 60.0 and ok.phase[-1] == 1


@pytest.mark.parametrize("driver", ["direct", "casadi"])
def test_a_phase_ends_once_its_targets_are_held_for_hold_s(ac, sim, driver):
    """``hold_s``: the targets met without a break for that long. Here the altitude band
    (0.1 m) is met at 18 s and left again while the speed settles; the phase ends at the
    first point that closes 30 s inside both bands (it ended 30 s after they were first met,
    at 48 s, outside them at most of the points between; found by a review)."""
    from hera_sym.sim.simulator import Simulator

    s, c = sim
    fly = s if driver == "direct" else Simulator(s.cl, driver="casadi")
    sc = Scenario(name="hold", description="", path=None, duration_s=120.0, output_step_s=0.1,
                  speed_mps=105.0, altitude_m=3000.0, mass_kg=None,
                  phases=(Phase(altitude_m=3000.0, speed_mps=107.0, altitude_tolerance_m=0.1,
                                speed_tolerance_mps=1.0, hold_s=30.0),
                          Phase(altitude_m=3000.0, speed_mps=100.0)))
    res = fly.run(sc, c)
    assert not res.error
    ok = (np.abs(res.y["h"] - 3000.0) <= 0.1) & (np.abs(res.y["V"] - res.y["V_c_eff"]) <= 1.0)
    since, ends = None, None  # the first point that closes 30 s in the bands, by hand
    for j, t in enumerate(res.t):
        since = (t if since is None else since) if ok[j] else None
        if since is not None and t >= since + 30.0 - 1e-9:
            ends = j
            break
    switch = int(np.nonzero(np.diff(res.phase))[0][0])
    assert res.t[int(np.argmax(ok))] == pytest.approx(18.0)
    assert switch == ends and res.t[switch] > 90.0
    assert ok[res.t >= res.t[switch] - 30.0 - 1e-9][:301].all()


def test_an_altitude_setpoint_below_the_controller_s_floor_is_refused_or_noted(ac, sim):
    """The controller floors h_c at min_altitude (100 m): a targets phase below it would
    never end, so its later phases never started (one generic note said so); a last phase
    below it is flown at the floor, and the run says so (it said nothing; found by a
    review)."""
    s, c = sim

    def low(*phases):
        return Scenario(name="low", description="", path=None, duration_s=60.0,
                        output_step_s=0.5, speed_mps=100.0, altitude_m=50.0, mass_kg=None,
                        phases=phases)
    with pytest.raises(DataError, match=r"scenario low: \[\[phase\]\] 1 altitude_m = 50 m is "
                       r"below the controller's floor min_altitude = 100 m: its targets are "
                       r"never met$"):
        s.run(low(Phase(altitude_m=50.0, speed_mps=100.0),
                  Phase(altitude_m=600.0, speed_mps=100.0)), c)
    with pytest.raises(DataError, match=r"\[\[phase\]\] 2 altitude_m = 50 m"):  # after a timed
        s.run(low(Phase(altitude_m=50.0, speed_mps=100.0, until="time", duration_s=10.0),
                  Phase(altitude_m=50.0, speed_mps=100.0),
                  Phase(altitude_m=600.0, speed_mps=100.0)), c)
    res = s.run(low(Phase(altitude_m=50.0, speed_mps=100.0)), c)
    assert not res.error and res.y["h"][-1] > 90.0  # climbing to the floor
    assert res.notes[0] == ("the altitude setpoint of phase 1 (50 m) is below the controller's "
                            "floor min_altitude = 100 m: the aircraft holds the floor instead")


def test_a_ramp_goes_on_across_the_integrator_s_calls(ac, sim):
    """A phase whose setpoint ramps for longer than one integrator call ramps from where the
    last call left it (it restarted from the phase's start value at every call: a sawtooth
    at 40 s with CasADi's 400-point calls, at 400 s with the direct driver's)."""
    from hera_sym.sim.simulator import Simulator

    s, c = sim
    sc = Scenario(name="ramp", description="", path=None, duration_s=100.0, output_step_s=0.1,
                  speed_mps=105.0, altitude_m=3000.0, mass_kg=None,
                  phases=(Phase(altitude_m=3000.0, speed_mps=105.0, altitude_rate_mps=1.0),))
    short = Simulator(s.cl, outputs=())
    short.segment = 300  # the direct driver's calls: 300 points
    runs = [s.run(sc, c), short.run(sc, c), Simulator(s.cl, outputs=(), driver="casadi").run(
        sc, c)]
    for res in runs:
        assert not res.error
        np.testing.assert_allclose(res.setpoint("h_c"), 3000.0 + res.t, rtol=0, atol=1e-9)
        late = res.t >= 80.0  # it climbs at the ramp's 1 m/s, a steady lag behind it
        assert np.polyfit(res.t[late], res.y["h"][late], 1)[0] == pytest.approx(1.0, abs=0.05)
        assert 3070.0 < res.y["h"][-1] < 3100.0
    for res in runs[1:]:
        assert np.max(np.abs(res.y["h"] - runs[0].y["h"])) < 0.01


def test_a_schedule_s_setpoints_are_continuous_to_its_end(ac, sim, tmp_path):
    """The last output step of a schedule ramps as the others (it jumped to the series' end
    values: a one-step schedule was a step)."""
    s, c = sim
    for step in (1.0, 10.0):
        path = tmp_path / "schedule.toml"
        path.write_text(f"duration_s = 10\noutput_step_s = {step}\n[initial]\nspeed_mps = 105\n"
                        "altitude_m = 3000\n[schedule]\ntime_s = [0, 10]\n"
                        "altitude_m = [3000, 3100]\nspeed_mps = [105, 107]\n"
                        "split = [0.0, 0.5]\n")
        res = s.run(load_scenario(path), c)
        assert not res.error
        np.testing.assert_allclose(res.setpoint("h_c"), 3000.0 + 10.0 * res.t, atol=1e-9)
        np.testing.assert_allclose(res.setpoint("V_c"), 105.0 + 0.2 * res.t, atol=1e-12)
        np.testing.assert_allclose(res.setpoint("Phi_c"), 0.05 * res.t, atol=1e-12)


def test_the_failing_point_is_not_kept_however_the_run_is_cut(ac, sim, tmp_path):
    """A run stopped by a failed check keeps the points before the failing one, whether the
    failure falls inside an integrator call or at its first point (a schedule's calls are
    one point each)."""
    s, c = sim
    m0 = ac.zero_fuel_mass
    stepped = Scenario(name="dry", description="", path=None, duration_s=600.0,
                       output_step_s=0.5, speed_mps=105.0, altitude_m=3000.0,
                       mass_kg=m0 + 5.0, phases=(Phase(altitude_m=3000.0, speed_mps=105.0),))
    path = tmp_path / "dry.toml"
    path.write_text(f"duration_s = 600\noutput_step_s = 0.5\n[initial]\nspeed_mps = 105\n"
                    f"altitude_m = 3000\nmass_kg = {m0 + 5.0!r}\n[schedule]\n"
                    "time_s = [0, 600]\naltitude_m = [3000, 3000]\nspeed_mps = [105, 105]\n")
    runs = [s.run(stepped, c), s.run(load_scenario(path), c)]
    for res in runs:
        assert "tank ran dry" in res.error
        tank = "fuel_h2" if "hydrogen" in res.error else "fuel_kerosene"
        assert res.y[tank][-1] >= 0.0  # the last point kept passed
        assert f"t = {res.t[-1] + 0.5:.1f} s" in res.error  # the next one failed
    assert runs[0].t[-1] == runs[1].t[-1]


def test_a_run_above_the_envelope_tables_stops_as_one_outside_the_data(ac, sim):
    """The protection reads the envelope tables (V_S, V_min_level, V_max_thrust, V_y,
    gamma_max over altitude and mass): above their top altitude (10 km) their queries held
    the edge values, so a climb past it flew a stall speed 10 % low at 11.5 km without a word
    (found by a review of the tuner). A run's range check now holds the closed loop's
    envelope queries too: the climb stops at the first point above 10 000 m, naming them."""
    s, c = sim
    sc = Scenario(name="high", description="", path=None, duration_s=300.0, output_step_s=1.0,
                  speed_mps=130.0, altitude_m=9900.0, mass_kg=24000.0,
                  phases=(Phase(altitude_m=10300.0, speed_mps=130.0),))
    res = s.run(sc, c)
    assert "a table query left the data: V_y.altitude [m] = 10001.2 outside [0, 10000]" \
        in res.error, res.error
    assert res.y["h"][-1] <= 10000.0 < 10001.0  # the last point kept is inside the tables
    labels = s.query_labels
    assert labels[:len(ac.query_labels)] == tuple(ac.query_labels)  # the plant's first
    assert {"V_S.altitude [m]", "V_S.mass [kg]", "gamma_max.speed_ratio [-]"} <= set(labels)
    # the same climb below the top flies on
    low = s.run(replace(sc, altitude_m=8900.0,
                        phases=(Phase(altitude_m=9300.0, speed_mps=130.0),)), c)
    assert not low.error


def test_a_last_phase_that_misses_its_targets_says_where_the_run_ended(run):
    """The scenario format says a phase whose targets are not reached by the run's end
    "simply ends with the run (the result says so)", but only a phase that was not the last
    said so (found by a review). The last phase's targets are tested at the run's end, as the
    phase test tests them (h within its tolerance, V within its tolerance of V_c_eff); the
    figures the simulation guide quotes are these runs'."""
    roc, stall = run("climb-max-roc"), run("climb-stall-protection")
    note = ("phase 1 of 1 did not meet its targets by the end (900 s): V = 105.31 m/s against "
            "V_c_eff = 103.29 m/s (tolerance 1 m/s)")
    assert note in roc.notes, roc.notes
    # the smooth low-speed protection, partly active near V_min at 6000 m, holds V above V_y
    assert roc.y["sigma_vmin"][-1] == pytest.approx(0.103, abs=5e-4)
    assert roc.y["V"][-1] - roc.y["V_c_eff"][-1] == pytest.approx(2.02, abs=5e-3)
    assert roc.y["h"][-1] == pytest.approx(6000.0, abs=0.05)
    assert_quoted("`climb-max-roc` ends 2.02 m/s above its V_y command (V = 105.31 m/s against "
                  "V_c_eff = 103.29 m/s at 6000 m")
    assert_quoted("stays 10 % active, σ_Vmin = 0.103")
    assert ("phase 1 of 1 did not meet its targets by the end (1000 s): V = 96.68 m/s against "
            "V_c_eff = 82.00 m/s (tolerance 1 m/s)") in stall.notes, stall.notes
    assert_quoted("`climb-stall-protection` at V = 96.68 m/s against its 82 m/s")
    for name in ("decoupling-speed", "decoupling-altitude", "descent", "mission"):
        assert not [n for n in run(name).notes if "did not meet its targets" in n], name


def test_the_end_note_reads_the_setpoints_in_force_at_the_end(sim, tmp_path):
    """A schedule's last step is a phase on targets whose setpoint ramps to the series' end
    value: the note compared the end with the step's start value (1490 m, not 1500 m) and
    named 'phase 100 of 100' of a file with no phases (found by a review). A last phase
    below the controller's floor, which has its own note, is held at the floor: no second
    note."""
    s, c = sim
    path = tmp_path / "ramp.toml"
    path.write_text('name = "ramp"\ndescription = ""\nduration_s = 100.0\noutput_step_s = 1.0\n'
                    '[initial]\nspeed_mps = 100.0\naltitude_m = 500.0\n[schedule]\n'
                    'time_s = [0.0, 100.0]\naltitude_m = [500.0, 1500.0]\n'
                    'speed_mps = [100.0, 100.0]\n')
    res = s.run(load_scenario(path), c)
    end = [n for n in res.notes if "by the end" in n]
    assert len(end) == 1 and end[0].startswith(
        "the schedule's setpoints were not met by the end (100 s): h = "), res.notes
    assert "against 1500 m (tolerance 10 m)" in end[0], end
    assert f"h = {res.y['h'][-1]:.1f} m" in end[0] and res.y["h"][-1] < 1490.0
    # a schedule without ramps (constant setpoints) is a schedule too, and so is its floor
    flat = path.read_text().replace("altitude_m = [500.0, 1500.0]",
                                    "altitude_m = [1500.0, 1500.0]")
    path.write_text(flat)
    notes = s.run(load_scenario(path), c).notes
    assert any(n.startswith("the schedule's setpoints were not met by the end") for n in notes)
    path.write_text(flat.replace("[1500.0, 1500.0]", "[500.0, 50.0]"))
    notes = s.run(load_scenario(path), c).notes
    assert any(n.startswith("the altitude setpoint at t = ") and "of phase" not in n
               for n in notes), notes
    # a schedule whose last step ramps below the floor: only its end is below (the steps'
    # starts are not): the floor note names the end (found by a review)
    path.write_text(flat.replace("[1500.0, 1500.0]", "[500.0, 95.0]").replace(
        "output_step_s = 1.0", "output_step_s = 10.0"))
    notes = s.run(load_scenario(path), c).notes
    assert "the altitude setpoint at t = 100 s (95 m) is below the controller's floor " \
           "min_altitude = 100 m: the aircraft holds the floor instead" in notes, notes
    low = Scenario(name="low", description="", path=None, duration_s=60.0, output_step_s=1.0,
                   speed_mps=105.0, altitude_m=150.0, mass_kg=None,
                   phases=(Phase(altitude_m=50.0, speed_mps=105.0),))
    notes = s.run(low, c).notes
    assert len(notes) == 1 and "below the controller's floor" in notes[0], notes
