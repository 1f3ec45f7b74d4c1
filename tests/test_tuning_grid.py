"""hera_gains.grid, hera_gains.export, hera_gains.schedule, hera_gains.cli on a small grid, the
gain-set
reader hera_sym.control.gain_schedule, and the committed default tables."""

import argparse
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator
from scipy.io import loadmat

from hera_gains import cli
from hera_gains.export import JSBSIM_COLUMN, JSBSIM_ROW, read_jsbsim, write_all
from hera_gains.schedule import check_between, designed_cell_centres, midpoints
from hera_gains.spec import DEFAULT_ALTITUDES, DEFAULT_SPEC, DEFAULT_SPEEDS
from hera_sym.control.gain_schedule import (
    GAIN_FILES,
    GAIN_NAMES,
    GAIN_UNITS,
    RECORDS_FILE,
    TABLE_AXES,
    gains_folder,
    load_gain_schedule,
    load_gain_set,
    load_gain_tables,
    stale_reason,
)
from hera_sym.core.errors import DataError, HeraError
from hera_sym.core.outputs import MANIFEST, OutputError
from hera_sym.model.data import load_table

# 80 m/s is below 1.1 V_S from 3000 m up and cannot be trimmed at 6000 m: outside points
SPEEDS = "80:140:20"
ALTITUDES = "0:6000:2000"
FLOOR = DEFAULT_SPEC.floor


def make_args(argv):
    ap = argparse.ArgumentParser()
    ap.add_argument("--dataset", default=None)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--debug", action="store_true")
    cli.add_arguments(ap)
    return ap.parse_args(argv)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """``hera-sym gains`` on the small grid: (folder, JSON summary, GainSet, GridResult)."""
    import hera_gains.grid

    out = tmp_path_factory.mktemp("gains") / "set"
    results = []

    def capture(*args, **kwargs):
        results.append(design_grid(*args, **kwargs))
        return results[-1]

    design_grid = hera_gains.grid.design_grid
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cli, "design_grid", capture)
        summary = cli.run(make_args(["--speeds", SPEEDS, "--altitudes", ALTITUDES, "--out",
                                     str(out), "--json"]))
    return out, summary, load_gain_set(out), results[0]


@pytest.fixture(scope="module")
def small(small_run):
    return small_run[:3]


def test_cli_json_summary(small):
    out, s, gs = small
    json.dumps(s, allow_nan=False)  # one valid JSON object
    assert s["grid"]["speeds_mps"] == [80.0, 100.0, 120.0, 140.0]
    assert s["grid"]["altitudes_m"] == [0.0, 2000.0, 4000.0, 6000.0]
    p = s["points"]
    assert p["total"] == 16 and p["designed"] + p["failed"] == 16
    assert p["outside_envelope"] >= 2 and len(p["reasons"]) == p["failed"]
    for key in ("min_phase_margin_deg", "min_gain_margin_db", "max_overshoot_pct"):
        assert isinstance(s[key], float)
    assert s["min_phase_margin_deg"] >= FLOOR.min_phase_margin_deg
    assert s["min_gain_margin_db"] >= FLOOR.min_gain_margin_db
    assert 0 < s["rise_time_s"]["min"] <= s["rise_time_s"]["max"]
    names = {f.rsplit("/", 1)[-1] for f in s["files"]}
    assert {f"{n}.csv" for n in GAIN_NAMES} | {"gains.mat", "gains_jsbsim.xml",
                                                "records.json", "README.md"} == names
    assert {p.name for p in out.iterdir()} == names | {MANIFEST}  # the set and its manifest


def test_outside_points_are_reported_not_crashed(small):
    _, s, gs = small
    out = {(r["speed_mps"], r["altitude_m"]): r for r in s["points"]["reasons"]}
    assert out[(80.0, 6000.0)]["status"] == "outside"
    assert "stall" in out[(80.0, 6000.0)]["reason"]
    assert "V_S" in out[(80.0, 4000.0)]["reason"]
    rec = gs.record(80.0, 6000.0)
    assert rec["filled"] and not rec["pass"] and rec["check"] is None
    assert all(math.isfinite(v) and v > 0 for v in rec["gains"].values())


def test_every_designed_point_meets_the_floor(small):
    _, _, gs = small
    designed = [r for r in gs.records if r["status"] == "designed"]
    assert len(designed) >= 12
    for r in designed:
        c = r["check"]
        assert r["pass"] and c["stable"] and c["meets_floor"] and c["meets_target"], r["reason"]
        for loop in ("pitch", "throttle"):
            m = c[loop]["margins"]
            assert m["phase_margin_deg"] >= FLOOR.min_phase_margin_deg
            assert m["gain_margin_db"] >= FLOOR.min_gain_margin_db
            assert m["disk_margin"] > 0
        assert all(v > 0 for v in r["gains"].values())
        for key in ("trim", "plant", "design"):
            assert key in r
        assert r["plant"]["airframe_theta_per_delta_e"]["poles"]


def test_tables_are_in_the_dataset_format(small):
    out, _, gs = small
    for n in GAIN_NAMES:
        path = out / f"{n}.csv"
        lines = path.read_text().splitlines()
        assert lines[0] == f"airspeed [m/s],altitude [m],{n} [{GAIN_UNITS[n]}]"
        assert lines[1].startswith("80,0,") and lines[2].startswith("80,2000,")  # V slowest
        tab = load_table(path, TABLE_AXES, (n, GAIN_UNITS[n]))
        assert tab.values.shape == (4, 4) and np.all(np.isfinite(tab.values))
        assert np.all(tab.values > 0)


def test_interpolated_gains_meet_the_floor_off_grid(small):
    """casadi 'bspline' interpolants over the tables, as the controller builds them, at the
    cell centres whose four corners were designed and which are inside the envelope."""
    out, _, gs = small
    pts = designed_cell_centres(gs)
    assert len(pts) >= 4
    res = check_between(pts, folder=out)
    flyable = [r for r in res if r["flyable"]]
    assert len(flyable) >= 4
    for r in flyable:
        c = r["check"]
        assert c["meets_floor"], (r["speed_mps"], r["altitude_m"], c["failures"])
        for loop in ("pitch", "throttle"):
            assert c[loop]["margins"]["phase_margin_deg"] >= FLOOR.min_phase_margin_deg
            assert c[loop]["margins"]["gain_margin_db"] >= FLOOR.min_gain_margin_db


def test_interpolants_reproduce_the_tables(small):
    out, _, gs = small
    ts = load_gain_schedule(out)
    for n in GAIN_NAMES:
        for i, v in enumerate(gs.speeds_mps):
            for j, h in enumerate(gs.altitudes_m):
                edge = i in (0, len(gs.speeds_mps) - 1) or j in (0, len(gs.altitudes_m) - 1)
                # the smooth range clip moves a query on the edge of the grid by 0.1 % of the
                # range, and one inside it by (clip width)^2 / (4 distance to the edge)
                rel = 5e-3 if edge else 2e-5
                assert float(ts(n, v, h)) == pytest.approx(gs.gains[n][i, j], rel=rel)
        # outside the grid the gain holds its edge value instead of dropping to zero
        v_out, h_out = gs.speeds_mps[-1] + 30.0, gs.altitudes_m[-1] + 2000.0
        edge = float(ts(n, gs.speeds_mps[-1], gs.altitudes_m[-1]))
        assert float(ts(n, v_out, h_out)) == pytest.approx(edge, rel=5e-3)


def _linear(axes, values, pts):
    return RegularGridInterpolator(axes, values)(pts)


def test_mat_export_round_trip(small):
    out, _, gs = small
    mat = loadmat(out / "gains.mat")
    v, h = mat["speeds_mps"].ravel(), mat["altitudes_m"].ravel()
    assert np.array_equal(v, gs.speeds_mps) and np.array_equal(h, gs.altitudes_m)
    mids = np.array(midpoints(v, h))
    for n in GAIN_NAMES:
        table = mat[n]
        assert table.shape == (len(v), len(h))  # rows = first breakpoint (airspeed)
        assert np.allclose(table, gs.gains[n], rtol=0, atol=0)  # at the breakpoints
        # at midpoints, a 2-D lookup (linear) of the .mat layout equals that of the CSV table
        assert np.allclose(_linear((v, h), table, mids), _linear(
            (gs.speeds_mps, gs.altitudes_m), gs.gains[n], mids), rtol=1e-12)
    assert mat["designed"].shape == (len(v), len(h))
    assert float(mat["mass_kg"].ravel()[0]) == pytest.approx(gs.mass_kg)
    assert "rows = first breakpoint" in str(mat["layout"])


def test_jsbsim_export_round_trip(small):
    import xml.etree.ElementTree as ET

    out, _, gs = small
    root = ET.parse(out / "gains_jsbsim.xml").getroot()
    assert root.tag == "system"
    tables = list(root.iter("table"))
    assert len(tables) == len(GAIN_NAMES)
    for t in tables:
        lookups = {iv.get("lookup"): iv.text.strip() for iv in t.findall("independentVar")}
        assert lookups == {"row": JSBSIM_ROW, "column": JSBSIM_COLUMN}
    back = read_jsbsim(out / "gains_jsbsim.xml")
    mids = np.array(midpoints(gs.speeds_mps, gs.altitudes_m))
    for n in GAIN_NAMES:
        v, h, vals = back[n]
        assert np.allclose(v, gs.speeds_mps, rtol=1e-7) and np.allclose(h, gs.altitudes_m,
                                                                        atol=1e-4)
        assert np.allclose(vals, gs.gains[n], rtol=1e-6)
        assert np.allclose(_linear((v, h), vals, mids), _linear(
            (gs.speeds_mps, gs.altitudes_m), gs.gains[n], mids), rtol=1e-6)


def test_records_json_is_complete(small):
    out, _, _ = small
    doc = json.loads((out / "records.json").read_text())
    assert doc["mass_kg"] > 0 and len(doc["points"]) == 16
    assert doc["spec"]["floor"]["min_phase_margin_deg"] == FLOOR.min_phase_margin_deg
    for r in doc["points"]:
        assert r["status"] in ("designed", "failed", "outside")
        assert set(r["gains"]) == set(GAIN_NAMES)
        if r["status"] != "designed":
            assert r["reason"]


def test_design_record_outside_the_data_is_reported():
    from hera_gains.point import design_record
    from hera_sym.model.plant import Aircraft

    ac = Aircraft.load()
    rec = design_record(ac, 120.0, 30000.0, ac.default_mass(), float("nan"), DEFAULT_SPEC)
    assert rec["status"] == "outside" and "data range" in rec["reason"]


def test_grid_with_no_flyable_point_is_an_error():
    from hera_gains.grid import GridError, design_grid

    with pytest.raises(GridError) as err:
        design_grid([30.0, 35.0, 40.0, 45.0], [0.0, 1000.0, 2000.0, 3000.0], jobs=1)
    assert isinstance(err.value, HeraError) and "no grid point" in str(err.value)


@pytest.mark.parametrize("argv,flag", [(["--speeds", "70:160"], "--speeds"),
                                       (["--altitudes", "0:8000:x"], "--altitudes"),
                                       (["--mass", "90000"], "--mass"),
                                       # the reader's plausible ranges: refused before any
                                       # work (feet for metres; a set it would not load)
                                       (["--altitudes", "0,3000,6000,16000"], "--altitudes"),
                                       (["--altitudes", "0:26000:2000"], "--altitudes"),
                                       (["--speeds", "100:400:50"], "--speeds")])
def test_cli_bad_flags(argv, flag, tmp_path):
    with pytest.raises(HeraError) as err:
        cli.run(make_args([*argv, "--out", str(tmp_path / "g")]))
    assert str(err.value).startswith(flag) and "\n" not in str(err.value)
    assert not (tmp_path / "g").exists()


@pytest.mark.parametrize("jobs", ["0", "100000", "two"])  # 100000: a process each
def test_jobs_is_checked_as_every_worker_count(jobs, tmp_path, capsys):
    """--jobs takes the converter of every command's worker count (it had a check of its
    own, after the parse): one line naming the flag and the range, before any work."""
    from hera_sym.cli.common import MAX_LOCAL_WORKERS
    from hera_sym.cli.main import main

    with pytest.raises(SystemExit) as stop:  # argparse's usage error
        main(["gains", "--jobs", jobs, "--out", str(tmp_path / "g")])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--jobs expects an integer" in err[0], err
    assert f"from 1 to {MAX_LOCAL_WORKERS}, got '{jobs}'" in err[0] or jobs == "two", err
    assert not (tmp_path / "g").exists()


@pytest.mark.parametrize("argv, words", [
    # a grid in km is a grid 8 m high: refused with the unit, the altitudes' example
    (["--altitudes", "0:8:2"], ("'0:8:2' spans 8 m, less than 100 m: altitudes are in metres "
                                f"(e.g. {DEFAULT_ALTITUDES}), not kilometres",)),
    (["--altitudes", "0,0.5,1,1.5"], ("spans 1.5 m",)),
    (["--altitudes", "0:8000"], (f"start:stop:step (e.g. {DEFAULT_ALTITUDES})",)),
])
def test_an_altitude_grid_in_kilometres_is_refused_naming_the_unit(argv, words, tmp_path,
                                                                   monkeypatch):
    def no_design(*args, **kwargs):
        raise AssertionError("a grid was designed")

    monkeypatch.setattr(cli, "design_grid", no_design)
    with pytest.raises(cli.GainsUsageError) as err:
        cli.run(make_args([*argv, "--out", str(tmp_path / "g")]))
    msg = str(err.value)
    assert msg.startswith("--altitudes: ") and "\n" not in msg
    assert all(w in msg for w in words), msg
    # the altitude axis alone: any flag name (a study's key) gets the altitudes' example
    with pytest.raises(cli.GainsUsageError, match=r"e\.g\. 0:8000:1000\)"):
        cli.parse_range("0:8000", "[chain] gain_altitudes_m", axis="altitude")


@pytest.mark.parametrize("plots", ["g", "g/plots", "g/./figures/png", "new/../g/plots"])
def test_plots_in_the_gain_set_folder_are_refused_before_any_work(plots, tmp_path,
                                                                  monkeypatch):
    """``--plots`` equal to ``--out`` or inside it put PNGs into the published set's folder,
    which the next run then refused as not its own: one line naming both flags, nothing
    designed nor written."""
    def no_design(*args, **kwargs):
        raise AssertionError("a grid was designed")

    monkeypatch.setattr(cli, "design_grid", no_design)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(cli.GainsUsageError) as err:
        cli.run(make_args(["--speeds", SPEEDS, "--altitudes", ALTITUDES, "--out", "g",
                           "--plots", plots]))
    msg = str(err.value)
    assert msg == (f"--plots {Path(plots)}: expected a folder outside --out g (the gain set's "
                   "folder holds the set alone: PNGs there make the next run refuse it)")
    assert list(tmp_path.iterdir()) == []


def test_the_plots_are_written_whole_or_not_at_all(tmp_path, monkeypatch):
    """``--plots``: each PNG goes through a temporary file; a kill while matplotlib writes
    one leaves the figure before, never a truncated PNG (they were written straight to their
    names)."""
    from matplotlib.figure import Figure

    import hera_gains.plots as gp
    from hera_sym.plots.envelope import new_figure

    def cheap_steps(*args, **kwargs):  # the corner steps' simulations are not the point
        fig = new_figure(figsize=(2, 2))
        fig.add_subplot().plot([0.0, 1.0])
        return fig

    monkeypatch.setattr(gp, "corner_steps_figure", cheap_steps)
    gs = load_gain_set(gains_folder())
    folder = tmp_path / "plots"
    names = [p.name for p in gp.write_plots(gs, folder)]
    before = {n: (folder / n).read_bytes() for n in names}
    assert all(b.startswith(b"\x89PNG") and b.endswith(b"IEND\xaeB`\x82")
               for b in before.values())
    save, calls = Figure.savefig, []

    def killed(fig, fname, **kw):  # matplotlib had written a part of the third figure
        calls.append(fname)
        if len(calls) < 3:
            return save(fig, fname, **kw)
        with open(fname, "wb") as fh:
            fh.write(b"\x89PNG half")
        raise KeyboardInterrupt

    monkeypatch.setattr(Figure, "savefig", killed)
    with pytest.raises(KeyboardInterrupt):
        gp.write_plots(gs, folder)
    assert sorted(p.name for p in folder.iterdir()) == sorted(names)  # no temporary left
    assert {n: (folder / n).read_bytes() for n in names} == before


def test_committed_default_tables():
    """A fresh checkout has tables on the default grid that the controller can load."""
    folder = gains_folder()
    tabs = load_gain_tables(folder)
    speeds = cli.parse_range(DEFAULT_SPEEDS, "--speeds")
    alts = cli.parse_range(DEFAULT_ALTITUDES, "--altitudes")
    for n, t in tabs.items():
        assert np.array_equal(t.axes[0], speeds) and np.array_equal(t.axes[1], alts)
        assert np.all(np.isfinite(t.values)) and np.all(t.values > 0), n
    assert len(speeds) * len(alts) >= 90
    gs = load_gain_set(folder)
    designed = [r for r in gs.records if r["status"] == "designed"]
    assert len(designed) >= 60 and all(r["pass"] for r in designed)
    for r in gs.records:
        assert r["status"] == "designed" or r["reason"]
    mat = loadmat(folder / "gains.mat")
    xml = read_jsbsim(folder / "gains_jsbsim.xml")
    for n in GAIN_NAMES:
        assert np.allclose(mat[n], tabs[n].values, rtol=0, atol=0)
        assert np.allclose(xml[n][2], tabs[n].values, rtol=1e-6)


def test_committed_gains_are_smooth():
    """The surfaces become B-splines: gentle curvature of log K along both axes, and the
    regularization moved no designed gain by more than a few percent."""
    gs = load_gain_set()
    for n, z in gs.gains.items():
        lz = np.log(z)
        assert np.abs(np.diff(lz, 2, axis=0)).max() < 0.2, n
        assert np.abs(np.diff(lz, 2, axis=1)).max() < 0.2, n
    for r in gs.records:
        if r["status"] == "designed":
            for n in GAIN_NAMES:
                assert r["gains"][n] == pytest.approx(r["design"]["gains"][n], rel=0.05)


def test_committed_tables_belong_to_the_dataset():
    """Fails when the aircraft data changed after the gains were designed: regenerate the
    defaults with 'hera-sym gains' (python -m hera_gains.cli)."""
    assert stale_reason() == ""


def test_cli_module_is_light():
    import subprocess
    import sys

    code = ("import sys, hera_gains.cli; print(any(m in sys.modules for m in "
            "('control', 'matplotlib', 'scipy.optimize')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_no_progress_bar_off_a_terminal():
    from hera_gains.grid import _NoBar, _progress_bar

    assert isinstance(_progress_bar(False, "x", 3), _NoBar)


# -- whole sets, byte-identical regeneration, the reader's checks ---------------------------
def _bytes(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_default_regeneration_is_byte_identical(tmp_path):
    """The committed default set, regenerated with the same code and data, is the same bytes:
    no wall-clock times in records.json, no timestamp in the .mat header. Fails when the
    plant or the data changed since the set was written: regenerate it with 'make tables'."""
    out = tmp_path / "gains"
    cli.run(make_args(["--out", str(out), "--json"]))
    new, old = _bytes(out), _bytes(gains_folder())
    assert sorted(new) == sorted(old)
    for name in new:
        assert new[name] == old[name], f"{name} differs from tables/uera/gains/{name}"


def test_written_set_has_no_run_dependent_bytes(small_run, tmp_path):
    out, _, _, result = small_run
    write_all(result, tmp_path / "again")
    assert _bytes(tmp_path / "again") == _bytes(out)
    mat = (out / "gains.mat").read_bytes()[:116]
    assert mat.startswith(b"MATLAB 5.0 MAT-file, written by hera-sym gains")
    assert b"Created on" not in mat
    text = (out / RECORDS_FILE).read_text()
    for key in ('"elapsed_s"', '"time_s"', '"jobs"'):
        assert key not in text


def test_write_replaces_the_folder_whole(small_run, tmp_path):
    out, _, _, result = small_run
    target = tmp_path / "gains"
    shutil.copytree(out, target)
    (target / "K_thetaP.csv").write_text("left over from an older set\n")
    (target / "stray.txt").write_text("x")
    before = _bytes(target)
    with pytest.raises(OutputError, match="stray.txt"):  # not the command's: nothing deleted
        write_all(result, target)
    assert _bytes(target) == before
    (target / "stray.txt").unlink()
    write_all(result, target)  # its own older set: replaced whole
    assert _bytes(target) == _bytes(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gains"]  # no temporary folder


def test_failed_write_leaves_the_old_set(small_run, tmp_path, monkeypatch):
    import hera_gains.export

    out, _, _, result = small_run
    target = tmp_path / "gains"
    shutil.copytree(out, target)
    before = _bytes(target)

    def boom(*args, **kwargs):
        raise KeyboardInterrupt  # as a Ctrl-C in the middle of the write

    monkeypatch.setattr(hera_gains.export, "write_jsbsim", boom)
    with pytest.raises(KeyboardInterrupt):
        write_all(result, target)
    assert _bytes(target) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gains"]


def test_default_out_is_under_the_current_folder(small_run, tmp_path, monkeypatch):
    committed = _bytes(gains_folder())
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(cli, "design_grid", lambda *a, **k: small_run[3])
    s = cli.run(make_args(["--speeds", SPEEDS, "--altitudes", ALTITUDES, "--json"]))
    assert {p.name for p in (tmp_path / "gains").iterdir()} - {MANIFEST} == {
        f.rsplit("/", 1)[-1] for f in s["files"]}
    assert _bytes(gains_folder()) == committed  # the bundled set is not touched


def _reseal(folder):
    """Recompute the set id and hashes of records.json after an edit (to reach the value
    checks behind the set check)."""
    from hera_sym.control.gain_schedule import file_sha256, gain_set_id

    path = folder / RECORDS_FILE
    doc = json.loads(path.read_text())
    doc["set_id"] = gain_set_id(folder)
    doc["files"] = {n: file_sha256(folder / n) for n in doc["files"]}
    path.write_text(json.dumps(doc))


def _scale_column(folder, name, column, factor, row=None):
    path = folder / GAIN_FILES[name]
    lines = path.read_text().splitlines()
    for i in range(1, len(lines)):
        if row is None or i == row:
            cells = lines[i].split(",")
            cells[column] = repr(float(cells[column]) * factor)
            lines[i] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


def _edit_json(folder, fn):
    path = folder / RECORDS_FILE
    doc = json.loads(path.read_text())
    fn(doc)
    path.write_text(json.dumps(doc))


CORRUPTIONS = {
    # a set mixed from two runs / edited by hand
    "table edited": (lambda f: _scale_column(f, "K_dTI", 2, 1.01, row=3),
                     "records.json", "key 'set_id'"),
    "mat from another run": (lambda f: (f / "gains.mat").write_bytes(
        (f / "gains.mat").read_bytes() + b"\0"), "gains.mat", "does not belong"),
    "xml missing": (lambda f: (f / "gains_jsbsim.xml").unlink(), "gains_jsbsim.xml",
                    "not found"),
    "records missing": (lambda f: (f / RECORDS_FILE).unlink(), "records.json", "not found"),
    "old records format": (lambda f: _edit_json(f, lambda d: d.update(format="v1")),
                           "records.json", "key 'format'"),
    # values on the wrong scale (the set resealed, so only the value checks can catch them)
    "throttle gain per kN": (lambda f: (_scale_column(f, "K_dTP", 2, 1000.0), _reseal(f)),
                             "K_dTP.csv", "line 2"),
    "negative gain": (lambda f: (_scale_column(f, "K_thetaI", 2, -1.0, row=5), _reseal(f)),
                      "K_thetaI.csv", "line 6"),
    "gain 1e30": (lambda f: (_scale_column(f, "K_thetaD", 2, 1e30, row=7), _reseal(f)),
                  "K_thetaD.csv", "line 8"),
    "altitude in feet": (lambda f: ([_scale_column(f, n, 1, 1 / 0.3048) for n in GAIN_NAMES],
                                    _reseal(f)), "K_thetaP.csv", "altitude breakpoint"),
    "speed 1e30": (lambda f: ([_scale_column(f, n, 0, 1e30 / 140.0) for n in GAIN_NAMES],
                              _reseal(f)), "K_thetaP.csv", "airspeed breakpoint"),
    "grid of the records differs": (
        lambda f: (_edit_json(f, lambda d: d["grid"]["speeds_mps"].__setitem__(0, 81.0)),
                   _reseal(f)), "records.json", "key 'grid.speeds_mps'"),
    # records.json of another shape (tracebacks: a list has no .get, a string no float)
    "grid a list": (lambda f: _edit_json(f, lambda d: d.update(grid=[1, 2])),
                    "records.json", "key 'grid' is list, expected a table"),
    "speeds as text": (lambda f: _edit_json(f, lambda d: d["grid"].update(speeds_mps="70:160")),
                       "records.json", "key 'grid.speeds_mps' is '70:160', expected a list"),
}


@pytest.mark.parametrize("case", sorted(CORRUPTIONS))
def test_reader_refuses_a_corrupted_set(small, tmp_path, case):
    out, _, _ = small
    folder = tmp_path / "gains"
    shutil.copytree(out, folder)
    corrupt, filename, what = CORRUPTIONS[case]
    corrupt(folder)
    for reader in (load_gain_schedule, load_gain_set):
        with pytest.raises(DataError) as err:
            reader(folder)
        msg = str(err.value)
        assert len(msg.splitlines()) == 1, msg
        assert filename in msg and what in msg, msg


def test_the_set_reader_refuses_points_that_are_no_list(small, tmp_path):
    """records.json's 'points' a number: one line naming the key (the error's own f-string
    raised a TypeError)."""
    out, _, _ = small
    folder = tmp_path / "gains"
    shutil.copytree(out, folder)
    _edit_json(folder, lambda d: d.update(points=3))
    with pytest.raises(DataError, match=r"records.json: key 'points' is int, expected a list"):
        load_gain_set(folder)


def test_reader_accepts_the_written_set(small):
    out, _, gs = small
    ts = load_gain_schedule(out)
    assert float(ts("K_thetaP", 100.0, 2000.0)) == pytest.approx(
        gs.gains["K_thetaP"][1, 1], rel=2e-5)
    assert len(gs.set_id) == 64 and gs.set_id in (out / "README.md").read_text()
