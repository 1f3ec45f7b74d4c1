"""Bad values caught where they enter, in one line naming the flag, file or key (issue 15):
limits that must stay apart, a sample size past the campaign cap, a speed that underflows, a
start just above the stall speed that no bumpless start can hold."""

from __future__ import annotations

import pytest
from test_tecs_tuning import HEAD

from hera_sym.cli.main import main
from hera_sym.control.parameters import load_controller
from hera_sym.core.errors import DataError
from hera_sym.model.data import DEFAULT_DATASET


@pytest.mark.parametrize("body, words", [
    ('theta_c_min = { value = 0.0, unit = "rad" }\ntheta_c_max = { value = 0.0, unit = "rad" }',
     ("theta_c_max must exceed theta_c_min", "angle_width")),
    ('theta_c_min = { value = 0.0, unit = "deg" }\ntheta_c_max = { value = 0.5, unit = "deg" }',
     ("by at least 4 angle_width",)),
    ('descent_rate_min = { value = 12.0, unit = "m/s" }', ("descent_rate_max must exceed",)),
])
def test_limits_that_must_stay_apart(tmp_path, body, words):
    path = tmp_path / "c.toml"
    path.write_text(body + "\n")
    with pytest.raises(DataError) as err:
        load_controller(DEFAULT_DATASET, path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and all(w in msg for w in words), msg


def test_the_shipped_controller_passes():
    assert len(load_controller(DEFAULT_DATASET)) > 20


def test_runs_flag_is_capped_like_the_campaign_file(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["mc", "--runs", "1000000000"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--runs" in err[0] and "1000000" in err[0]


def test_a_speed_that_underflows_is_one_line_and_no_warning(capsys):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy RuntimeWarning would fail the test
        assert main(["trim", "--speed", "1e-300", "--altitude", "3000"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "stall: 1e-300 m/s" in err[0]


def test_a_reader_that_leaves_early_gets_no_traceback():
    """``hera-sym trim --json | head -0``: the pipe is closed before the command prints (it
    has to import and trim first); exit 141, nothing on stderr."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "hera_sym", "trim", "--speed", "100",
                             "--altitude", "3000", "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before anything was written
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141 and "Traceback" not in err and err == ""


# -- a start just above the stall speed: the bumpless start has no solution ----------------
def test_fmu_start_above_the_pitch_limit_is_one_line(capsys, tmp_path):
    """73.22 m/s at 3000 m is 0.01 % above V_S: the trim needs 15.04 deg of pitch, beyond
    theta_c_max = 15 deg, so no integrator state makes the commands equal the trim."""
    assert main(["fmu", "--speed", "73.22", "--altitude", "3000",
                 "--out", str(tmp_path / "x.fmu")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no bumpless start at V = 73.22 m/s" in err[0], err
    assert "theta_c_max = 15.00 deg" in err[0] and "15.04 deg" in err[0], err
    assert list(tmp_path.iterdir()) == []


def test_simulator_start_above_the_pitch_limit_is_a_named_error(ac):
    from hera_sym.control.closed_loop import StartError
    from hera_sym.sim.scenarios import Phase, Scenario
    from hera_sym.sim.simulator import simulator

    sim = simulator(ac)
    sc = Scenario(name="edge", description="", path=None, duration_s=10.0, output_step_s=1.0,
                  speed_mps=73.22, altitude_m=3000.0, mass_kg=None,
                  phases=(Phase(altitude_m=3000.0, speed_mps=80.0),))
    with pytest.raises(StartError, match="pitch-command limit theta_c_max"):
        sim.run(sc)
    sc = Scenario(**{**sc.__dict__, "speed_mps": 73.3})  # 0.12 % above: 14.78 deg, it starts
    assert sim.run(sc).error == ""


@pytest.mark.parametrize("ratio", ["1.0", "1.0001"])
def test_training_phase_at_the_stall_speed_is_a_named_error(tmp_path, ratio):
    from hera_sym.core.errors import HeraError
    from hera_sym.model.plant import Aircraft
    from hera_sym.optimize.tecs_tuner import TuningProblem, load_training_set

    path = tmp_path / "t.toml"
    path.write_text(TRAINING.replace("{ratio}", ratio))
    ts = load_training_set(path)
    with pytest.raises(HeraError) as err:
        TuningProblem(Aircraft.load(), ts, ("K",))
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and "'edge'" in msg, msg


TRAINING = HEAD.replace("{target}", "1.08") + """
[[scenario]]
name = "edge"
[scenario.initial]
altitude_m = 3000.0
speed_ratio_stall = {ratio}
mass_kg = 26000.0
[[scenario.phase]]
duration_s = 10.0
altitude_m = 3000.0
speed_ratio_stall = 1.3
"""


# -- bounded resources ----------------------------------------------------------------------
def test_a_scenario_asking_for_too_many_output_points_is_refused(tmp_path, ac):
    """6 h at 0.01 s (2.16 million points; before: 3.4 GB of memory and 1.3 GB of CSV after
    240 s) is refused when loaded, by file and key, with the bound; the same scenario built
    in code is refused by the simulator before any work."""
    from hera_sym.sim.scenarios import MAX_OUTPUT_POINTS, Scenario, load_scenario
    from hera_sym.sim.simulator import simulator

    path = tmp_path / "long.toml"
    path.write_text("duration_s = 21600\noutput_step_s = 0.01\n[initial]\nspeed_mps = 105\n"
                    "altitude_m = 3000\n[[phase]]\naltitude_m = 3000\nspeed_mps = 105\n")
    with pytest.raises(DataError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert str(path) in msg and "duration_s" in msg and "2160000 output points" in msg
    assert f"at most {MAX_OUTPUT_POINTS}" in msg and "\n" not in msg
    path.write_text(path.read_text().replace("output_step_s = 0.01", "output_step_s = 0.25"))
    sc = load_scenario(path)  # 86400 points: allowed
    with pytest.raises(DataError, match="scenario long: .* output points, at most"):
        simulator(ac).run(Scenario(**{**sc.__dict__, "output_step_s": 0.1}))


def test_a_campaign_whose_longest_run_is_too_long_is_refused(tmp_path):
    from hera_sym.campaigns.definition import load_campaign

    text = (DEFAULT_DATASET.parent / "campaigns" / "stall-protection.toml").read_text()
    path = tmp_path / "c.toml"
    path.write_text(text.replace("climb_duration_s_per_m = 0.15", "climb_duration_s_per_m = 5"))
    with pytest.raises(DataError, match="largest climb .* at most 21600 s"):
        load_campaign(path)
    path.write_text(text.replace("output_step_s = 2.0 ", "output_step_s = 0.01"))
    with pytest.raises(DataError, match=r"the longest run .* 345000 output points"):
        load_campaign(path)


@pytest.mark.parametrize("initial,words", [
    ("speed_mps = 105\naltitude_m = 3000\nmass_kg = 30000",
     "[initial]: mass: 30000 kg is above the maximum take-off mass"),
    ("speed_mps = 60\naltitude_m = 3000\nmass_kg = 26000", "[initial]: stall: 60.0 m/s"),
])
def test_a_start_refused_by_the_trim_names_the_scenario_file(tmp_path, capsys, initial, words):
    path = tmp_path / "s.toml"
    path.write_text(f"duration_s = 20\n[initial]\n{initial}\n[[phase]]\naltitude_m = 3000\n"
                    "speed_mps = 105\n")
    assert main(["sim", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{path}: {words}" in err[0], err


def test_a_failed_run_whose_reader_left_still_says_why(tmp_path):
    """``hera-sym sim dry.toml --json | head -0``: the run fails (a tank runs dry) and the
    reader is gone before the JSON is printed: the failure line still reaches stderr, exit 2,
    no 'Broken pipe'."""
    import subprocess
    import sys

    path = tmp_path / "dry.toml"
    path.write_text("duration_s = 600\n[initial]\nspeed_mps = 105\naltitude_m = 3000\n"
                    "kerosene_kg = 1\nhydrogen_kg = 1\n[[phase]]\naltitude_m = 3000\n"
                    "speed_mps = 105\n")
    proc = subprocess.Popen([sys.executable, "-m", "hera_sym", "sim", str(path), "--json",
                             "--out", str(tmp_path / "out")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before anything was written
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "tank ran dry" in lines[0] and "Broken pipe" not in err
