"""``hera-sym sim``: JSON keys, files, one-line errors, partial results on a failed run."""

import json
import subprocess
import sys

import pytest

from hera_sym.cli.main import main

SIM_KEYS = {"scenario", "duration_s", "range_km", "fuel_kerosene_kg", "fuel_h2_kg",
            "hybridization_mean", "min_speed_ratio_stall", "max_altitude_m", "min_altitude_m",
            "final_altitude_m", "final_speed_mps", "max_theta_deg", "min_theta_deg",
            "soecp_time_s", "poecp_time_s", "nonsmooth_ops", "wall_time_s"}


def test_sim_json_keys_and_files(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["sim", "decoupling-altitude", "--json", "--out", str(out), "--poles"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert SIM_KEYS <= set(doc)
    assert doc["scenario"] == "decoupling-altitude" and doc["nonsmooth_ops"] == 0
    assert doc["duration_s"] == pytest.approx(120.0)
    assert abs(doc["final_altitude_m"] - 3010.0) < 0.2
    assert all(p["real"] < 0 for p in doc["poles"])
    assert sorted(p.name for p in out.iterdir()) == [".hera-output.json", "summary.json",
                                                    "timeseries.csv"]
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "t [s]" and "h [m]" in header and "T_c [N]" in header
    assert "theta_c [rad]" in header and "soecp [-]" in header
    assert json.loads((out / "summary.json").read_text())["scenario"] == "decoupling-altitude"


def test_sim_default_folder_is_under_the_current_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["sim", "decoupling-speed"]) == 0
    text = capsys.readouterr().out
    assert "decoupling-speed" in text and "wrote 2 files" in text
    assert (tmp_path / "hera_sim" / "decoupling-speed" / "timeseries.csv").is_file()


def test_sim_controller_file(tmp_path, capsys):
    ctl = tmp_path / "slow.toml"
    ctl.write_text('K = { value = 0.02, unit = "1/s" }\n')
    assert main(["sim", "decoupling-altitude", "--json", "--out", str(tmp_path / "a"),
                 "--controller", str(ctl)]) == 0
    slow = json.loads(capsys.readouterr().out)
    assert main(["sim", "decoupling-altitude", "--json", "--out", str(tmp_path / "b")]) == 0
    fast = json.loads(capsys.readouterr().out)
    assert slow["final_altitude_m"] < fast["final_altitude_m"] - 0.1


@pytest.mark.parametrize("argv, match", [
    (["sim", "no-such"], "scenario 'no-such': no such file or shipped scenario"),
    (["sim", "mission", "--controller", "/nonexistent.toml"], "--controller"),
])
def test_sim_bad_requests_get_one_line(argv, match, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and "\n" not in err and "Traceback" not in err


def test_sim_bad_controller_value(tmp_path, capsys):
    ctl = tmp_path / "bad.toml"
    ctl.write_text('theta_c_max = { value = 150, unit = "deg" }\n')
    assert main(["sim", "decoupling-speed", "--controller", str(ctl),
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "theta_c_max" in err and str(ctl) in err and "\n" not in err
    assert not (tmp_path / "o").exists()  # nothing written for a refused request


def test_failed_run_keeps_its_results_and_exits_nonzero(tmp_path):
    sc = tmp_path / "dry.toml"
    sc.write_text('name = "dry"\nduration_s = 600.0\n[initial]\nspeed_mps = 105.0\n'
                  'altitude_m = 3000.0\nmass_kg = 22005.0\n[[phase]]\naltitude_m = 3000.0\n'
                  'speed_mps = 105.0\n')
    out = tmp_path / "o"
    proc = subprocess.run([sys.executable, "-m", "hera_sym", "sim", str(sc), "--out", str(out),
                           "--json"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert "tank ran dry" in err and "t = " in err and "\n" not in err
    doc = json.loads(proc.stdout)
    assert doc["error"] and doc["duration_s"] < 600.0
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert len(rows) > 10  # the history up to the failure is kept
