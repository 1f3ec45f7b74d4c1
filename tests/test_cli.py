"""``hera-sym trim``: JSON contract, error reporting and the installed console script."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from processes import HAS_PROC, wait_for_children

from hera_sym.analysis.trim import trim
from hera_sym.cli.main import main

TRIM_KEYS = {
    "speed_mps", "altitude_m", "mass_kg", "gamma_deg", "alpha_deg", "theta_deg",
    "elevator_deg", "throttle", "thrust_n", "power_thermal_w", "power_electric_w",
    "hybridization", "fuel_flow_kerosene_kgps", "fuel_flow_h2_kgps", "residual_norm", "modes",
}
MODE_KEYS = {"name", "wn_radps", "zeta", "period_s"}


def run(capsys, *argv):
    code = main(list(argv))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_trim_json(capsys, ac):
    code, out, err = run(capsys, "trim", "--speed", "100", "--altitude", "3000", "--json")
    assert code == 0
    assert err == ""
    res = json.loads(out)  # the whole of stdout is one JSON object, nothing else
    assert isinstance(res, dict)
    assert TRIM_KEYS <= set(res)
    assert res["speed_mps"] == 100.0 and res["altitude_m"] == 3000.0
    assert res["mass_kg"] == 26000.0  # the documented default
    assert res["gamma_deg"] == pytest.approx(0.0, abs=1e-12)
    assert res["theta_deg"] == pytest.approx(res["alpha_deg"] + res["gamma_deg"], abs=1e-9)
    assert res["residual_norm"] < 1e-9
    assert 0.0 < res["throttle"] < 1.0
    # the same numbers as the library
    op = trim(ac, speed=100.0, altitude=3000.0, mass=26000.0)
    assert res["throttle"] == pytest.approx(op.throttle, rel=1e-9)
    assert res["alpha_deg"] == pytest.approx(math.degrees(op.alpha), rel=1e-9)
    assert res["elevator_deg"] == pytest.approx(math.degrees(op.elevator), rel=1e-9)
    # consistent power split (Eq. 14: propulsive powers; power_thermal_w also holds the idle
    # offtake to on-board systems) and positive flows
    prop = ac.const["propulsion"]
    p_idle = prop["thermal_idle_power"] * prop["units"]
    p_te, p_em = res["power_thermal_w"] - p_idle, res["power_electric_w"]
    assert res["hybridization"] == pytest.approx(p_em / (p_te + p_em), rel=1e-9)
    assert res["fuel_flow_kerosene_kgps"] > 0 and res["fuel_flow_h2_kgps"] > 0
    assert res["thrust_n"] > 0
    # modes
    assert [m["name"] for m in res["modes"]] == ["short_period", "phugoid"]
    for m in res["modes"]:
        assert MODE_KEYS <= set(m)
        assert m["zeta"] > 0 and m["wn_radps"] > 0 and m["period_s"] > 0
    assert res["modes"][0]["wn_radps"] > res["modes"][1]["wn_radps"]


def test_trim_json_climb_and_mass(capsys):
    code, out, _ = run(capsys, "trim", "--speed", "120", "--altitude", "2000", "--mass",
                       "25000", "--gamma", "2", "--json")
    assert code == 0
    res = json.loads(out)
    assert res["mass_kg"] == 25000.0
    assert res["gamma_deg"] == pytest.approx(2.0, abs=1e-9)


def test_trim_json_given_throttle(capsys):
    _, out, _ = run(capsys, "trim", "--speed", "120", "--altitude", "2000", "--gamma", "2",
                    "--json")
    level = json.loads(out)
    code, out, _ = run(capsys, "trim", "--speed", "120", "--altitude", "2000", "--throttle",
                       repr(level["throttle"]), "--json")
    assert code == 0
    assert json.loads(out)["gamma_deg"] == pytest.approx(2.0, abs=1e-6)


def test_trim_human_readable(capsys):
    code, out, err = run(capsys, "trim", "--speed", "100", "--altitude", "3000")
    assert code == 0 and err == ""
    assert "throttle" in out and "short period" in out and "phugoid" in out
    with pytest.raises(json.JSONDecodeError):
        json.loads(out)


def test_infeasible_trim_is_one_line_on_stderr(capsys):
    code, out, err = run(capsys, "trim", "--speed", "40", "--altitude", "3000", "--json")
    assert code != 0
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert "stall" in lines[0]
    assert "Traceback" not in err


def test_bad_flag_value_names_the_flag(capsys):
    with pytest.raises(SystemExit) as info:
        main(["trim", "--speed", "abc", "--altitude", "3000"])
    assert info.value.code != 0
    err = capsys.readouterr().err
    assert "--speed" in err
    assert "Traceback" not in err


@pytest.mark.parametrize(("flag", "argv"),
                         [("--speed", ["trim", "--speed", "-5", "--altitude", "0"]),
                          ("--altitude", ["trim", "--speed", "100", "--altitude", "nan"]),
                          ("--mass", ["trim", "--speed", "100", "--altitude", "0", "--mass",
                                      "0"])])
def test_out_of_domain_flag_values_rejected(capsys, flag, argv):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code != 0
    err = capsys.readouterr().err
    assert flag in err and "Traceback" not in err


def test_missing_speed_is_a_usage_error(capsys):
    code, out, err = run(capsys, "trim", "--altitude", "3000")
    assert code != 0 and out == ""
    assert len(err.strip().splitlines()) == 1 and "--speed" in err


def _console_script():
    exe = Path(sys.executable).with_name("hera-sym")
    if exe.is_file():
        return str(exe)
    found = shutil.which("hera-sym")
    if found is None:
        pytest.fail("console script 'hera' is not installed next to the interpreter")
    return found


def test_console_script(tmp_path):
    proc = subprocess.run([_console_script(), "trim", "--speed", "100", "--altitude", "3000",
                           "--json"], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    assert TRIM_KEYS <= set(res)
    assert res["residual_norm"] < 1e-9
    bad = subprocess.run([_console_script(), "trim", "--speed", "40", "--altitude", "3000"],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert bad.returncode != 0
    assert len(bad.stderr.strip().splitlines()) == 1 and "stall" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_unwritable_plot_is_one_line(capsys):
    assert main(["envelope", "--n-altitudes", "3", "--plot", "/proc/hera/e.png"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "/proc/hera/e.png" in err[0] and "Traceback" not in err[0]


def test_plot_suffix_checked_before_work(capsys):
    assert main(["envelope", "--plot", "envelope.txt"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--plot" in err[0]


# -- the hera-sym console script: registry, limits, outputs, signals ---------------------------
def test_hera_sym_registers_gains_one_way(capsys):
    """``hera-sym`` has the model's commands, hera_gains' ``gains`` and hera_study's
    ``study``, found through their entry points: hera_sym's own table names neither (it never
    imports them)."""
    import hera_gains.cli
    import hera_study.cli
    from hera_sym.cli.main import COMMANDS, load_command, registered_commands
    from hera_sym.cli.main import main as hera_main

    assert "gains" not in COMMANDS and "study" not in COMMANDS
    found = registered_commands()
    assert {"trim", "envelope", "sim", "fmu", "mc", "tune", "optimize", "gains",
            "study"} == set(found)
    assert load_command(found["gains"]) is hera_gains.cli.COMMAND
    assert load_command(found["study"]) is hera_study.cli.COMMAND
    with pytest.raises(SystemExit) as exc:
        hera_main(["--help"])
    assert exc.value.code == 0 and "gains" in capsys.readouterr().out


@pytest.mark.parametrize("argv,flag", [
    (["gains", "--speeds", "70:160:1e-9"], "--speeds"),
    (["gains", "--speeds", "70:160:0.001"], "--speeds"),
    (["gains", "--altitudes", "0:8000:1e-300"], "--altitudes"),
    (["gains", "--speeds", ",".join(str(70 + k) for k in range(300))], "--speeds"),
    (["gains", "--speeds", "70:160:1", "--altitudes", "0:8000:100"], "--speeds/--altitudes"),
    (["envelope", "--n-altitudes", "100000"], "--n-altitudes"),
])
def test_sizes_past_the_limit_are_refused(capsys, argv, flag):
    from hera_sym.cli.main import main as hera_main

    assert hera_main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0], err
    assert "at most" in err[0] or "2 to 1000" in err[0], err


def test_writability_probe_is_unique(tmp_path):
    """Many concurrent checks of one folder all pass (a fixed probe name makes one run delete
    another's probe)."""
    import threading

    from hera_sym.cli.common import check_writable

    errors = []

    def probe():
        for _ in range(50):
            try:
                check_writable(tmp_path, "--out")
            except Exception as err:  # collected and reported below
                errors.append(err)

    threads = [threading.Thread(target=probe) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and list(tmp_path.iterdir()) == []


def test_envelope_tables_written_whole_to_the_named_folder(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["envelope", "--n-altitudes", "3", "--write-tables", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    folder = tmp_path / "envelope_tables"  # the documented default, under the current folder
    assert sorted(Path(f).name for f in res["files"]) == sorted(p.name for p in
                                                                 folder.iterdir())
    assert all(Path(f).parent.resolve() == folder.resolve() for f in res["files"])
    assert len(res["files"]) >= 4


@pytest.mark.skipif(not HAS_PROC, reason="needs /proc")
@pytest.mark.parametrize("sig,code,word", [("SIGINT", 130, "interrupted"),
                                           ("SIGTERM", 143, "terminated")])
def test_gains_stops_on_a_signal_in_one_line(tmp_path, sig, code, word):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) or SIGTERM to the
    parent while the workers run: one line on stderr, exit 130 / 143, no partial set. The grid
    (782 points, minutes of work) cannot be finished before the signal comes."""
    import os
    import signal
    import time

    out = tmp_path / "gains"
    proc = subprocess.Popen([_console_script(), "gains", "--out", str(out), "--jobs", "2",
                             "--speeds", "70:160:2", "--altitudes", "0:8000:500"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path, start_new_session=True)
    try:
        wait_for_children(proc.pid, 2, proc)
        time.sleep(0.5)  # the workers are designing points now
        if sig == "SIGINT":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == code, err
    assert err.strip().splitlines() == [f"hera-sym gains: {word}"], err
    assert not out.exists() and list(tmp_path.iterdir()) == []


# -- errors that name the problem: a folder, a file of the wrong kind, a subcommand's flag --------
@pytest.mark.parametrize("kind", ["folder", "txt"])
def test_scenario_that_is_a_folder_or_not_toml_is_named_so(capsys, tmp_path, monkeypatch, kind):
    """``hera-sym sim adir`` (a folder) and ``hera-sym sim ascen.txt`` (a file without .toml)
    exist: the one line says what they are, not "no such file"."""
    monkeypatch.chdir(tmp_path)
    if kind == "folder":
        (tmp_path / "adir").mkdir()
        name, words = "adir", "is a folder, expected a .toml file or a shipped scenario"
    else:
        (tmp_path / "ascen.txt").write_text("x = 1\n")
        name, words = "ascen.txt", "is not a .toml file"
    code, out, err = run(capsys, "sim", name)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"scenario '{name}': {words}" in lines[0], err
    assert "no such file" not in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]  # refused before any work


def test_toml_file_that_is_a_folder_is_named_so(tmp_path):
    """read_toml on a folder (``--controller adir``, ``hera-sym sim adir.toml``) says it is a
    folder; a missing path is still "not found"."""
    from hera_sym.core.errors import DataError
    from hera_sym.core.toml_files import read_toml

    (tmp_path / "adir.toml").mkdir()
    with pytest.raises(DataError, match=r"adir\.toml: is a folder, expected a controller file"):
        read_toml(tmp_path / "adir.toml", "controller file")
    with pytest.raises(DataError, match="nope.toml: controller file not found"):
        read_toml(tmp_path / "nope.toml", "controller file")


def test_unrecognized_argument_names_the_subcommand(capsys):
    with pytest.raises(SystemExit) as info:
        main(["trim", "--speed", "100", "--altitude", "3000", "--bogus"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err == ("hera-sym trim: unrecognized arguments: --bogus "
                   "(see hera-sym trim --help)\n")


def test_version_prints_the_installed_version(capsys):
    import importlib.metadata

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    cap = capsys.readouterr()
    assert cap.out == f"hera-sym {importlib.metadata.version('hera-sym')}\n" and cap.err == ""


@pytest.mark.parametrize("command", ["trim", "gains"])
def test_mass_help_names_the_total_default_mass(capsys, ac, command):
    """The --mass default is the total mass (zero-fuel mass plus the default fuel load), in the
    same words for trim and gains; 26000 kg for the bundled dataset, as the help says."""
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert ("--mass MASS total mass [kg] (default: the dataset's zero-fuel mass plus its default "
            "fuel load, 26000 for tables/uera)") in text, text
    assert ac.default_mass() == 26000.0


def test_a_file_flag_given_a_folder_says_so(tmp_path):
    """check_file_flag (for --controller FILE): a folder is named a folder, a missing path
    not found; both name the flag."""
    from hera_sym.cli.common import UsageError, check_file_flag

    (tmp_path / "adir").mkdir()
    with pytest.raises(UsageError, match=r"^--controller .*adir: is a folder, expected a "
                                         r"controller file \(a \.toml file\)$"):
        check_file_flag("--controller", tmp_path / "adir", "controller file")
    with pytest.raises(UsageError, match=r"^--controller .*c\.toml: controller file not found$"):
        check_file_flag("--controller", tmp_path / "c.toml", "controller file")
    (tmp_path / "c.toml").write_text("")
    assert check_file_flag("--controller", tmp_path / "c.toml", "x") == tmp_path / "c.toml"
    assert check_file_flag("--controller", None, "x") is None


@pytest.mark.parametrize("argv, words", [
    (["sim", "mission", "--controller", "{d}"], "--controller {d}: is a folder, expected a "
                                                 "controller file"),
    (["tune", "--max-iter", "0", "--controller", "{d}"], "--controller {d}: is a folder"),
    (["mc", "--runs", "2", "--controller", "{d}"], "is a folder, expected a controller file"),
    (["trim", "--speed", "100", "--altitude", "3000", "--dataset", "{f}"],
     "{f}: is a file, expected a dataset folder"),
    (["trim", "--speed", "100", "--altitude", "3000", "--dataset", "{d}"],
     "{d}: not a dataset folder (no aircraft.toml)"),
])
def test_a_folder_for_a_file_and_a_file_for_a_folder_are_named_so(tmp_path, capsys, argv,
                                                                  words):
    """--controller given a folder said "file not found"; --dataset given a file "dataset
    folder not found", given a folder without aircraft.toml its aircraft.toml "not found"
    (found by a review)."""
    d, f = tmp_path / "adir", tmp_path / "afile.txt"
    d.mkdir()
    f.write_text("x")
    argv = [a.format(d=d, f=f) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert words.format(d=d, f=f) in err and len(err.splitlines()) == 1, err


def test_envelope_tables_are_written_with_their_record(capsys, tmp_path):
    """--write-tables writes the record of what the tables were computed for with them
    (envelope.json: the dataset's fingerprint and its design parameters), so that a closed
    loop reading them from the dataset folder can tell when they are stale."""
    from hera_sym.analysis.envelope_tables import ENVELOPE_FILES, ENVELOPE_RECORD
    from hera_sym.control.envelope_schedule import stale_reason
    from hera_sym.model.data import DEFAULT_DATASET, dataset_fingerprint
    from hera_sym.model.plant import Aircraft

    out = tmp_path / "env"
    assert main(["envelope", "--n-altitudes", "3", "--write-tables", str(out), "--json"]) == 0
    capsys.readouterr()
    doc = json.loads((out / ENVELOPE_RECORD).read_text())
    assert doc["dataset_sha256"] == dataset_fingerprint(DEFAULT_DATASET)
    assert doc["files"] == [f for f, _, _ in ENVELOPE_FILES.values()]
    assert stale_reason(out, DEFAULT_DATASET, Aircraft.load().p_default) == ""
    assert "wing_area" in stale_reason(out, DEFAULT_DATASET,
                                       Aircraft.load().params.pack({"wing_area": 70.0}))
