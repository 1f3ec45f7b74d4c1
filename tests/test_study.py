"""Design studies (``hera-sym study``): the study file, the sample, each design's chain with
its own tables, exact gradients against finite differences, failures recorded, resume after
kill -9, Dask equal to the local pool, the optimizer's optimum verified in closed loop, the
command and its files."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import pytest
from readme import assert_quoted

from hera_study import chain as ch
from hera_study import runner
from hera_study.definition import load_study
from hera_study.figures import DIFFERENTIABLE, FIGURES
from hera_study.results import SUMMARY_KEYS, pareto_front
from hera_sym.control.parameters import load_controller
from hera_sym.core.errors import DataError
from hera_sym.model.plant import PARAMS, Aircraft
from hera_sym.optimize import mission as om
from hera_sym.optimize.missions import MISSION_DIR, load_mission

# two powered designs on a coarse gain grid, and two whose zero-fuel mass puts the mission's
# start mass above the MTOM (recorded as failed at the checks, the study goes on)
STUDY = """
name = "test-study"
seed = 5
[variables]
electric_power_scale = { low = 0.8, high = 1.4, levels = [1.0, 1.3] }
zero_fuel_mass = { low = 20000.0, high = 24000.0, levels = [22000.0, 24000.0] }
[chain]
campaign_runs = 4
gain_speeds_mps = "70:160:30"
gain_altitudes_m = "0:8000:2000"
[constraints]
service_ceiling_m = { min = 7600.0 }
stall_speed_mps = { max = 70.0 }
campaign_speed_ratio_min = { min = 1.05 }
[optimize]
minimize = "mission_objective"
"""


def write_study(tmp_path, text=STUDY, name="study.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def ac():
    return Aircraft.load()


@pytest.fixture(scope="module")
def studied(tmp_path_factory):
    """The test study run on the local two-worker pool: (study, results, out)."""
    tmp = tmp_path_factory.mktemp("study")
    study = load_study(write_study(tmp))
    res = runner.run_study(study, tmp / "out", workers=2)
    return study, res, tmp / "out"


def figures_by_index(res):
    return {d["index"]: d["figures"] for d in res["designs"]}


# -- the study file ---------------------------------------------------------------------------
@pytest.mark.parametrize("edit, expected", [
    (("electric_power_scale = {", "electric_power_scal = {"), "unknown key 'electric_power_scal'"),
    (("low = 0.8, high = 1.4", "low = 0.8, high = 1.6"), "fuel_hydrogen table's power axis"),
    (("low = 20000.0", "low = 2000.0"), "low: 2000 kg is outside"),
    (("levels = [1.0, 1.3]", "levels = [1.3, 1.0]"), "not strictly increasing"),
    (("campaign_runs = 4", "campaign_runs = -1"), "[chain] campaign_runs"),
    (('gain_speeds_mps = "70:160:30"', 'gain_speeds_mps = "70:160"'), "gain_speeds_mps"),
    (('gain_altitudes_m = "0:8000:2000"', 'gain_altitudes_m = "0:8:2"'),
     "[chain] gain_altitudes_m: '0:8:2' spans 8 m, less than 100 m: altitudes are in metres"),
    (("service_ceiling_m = {", "service_ceiling_ft = {"), "unknown key 'service_ceiling_ft'"),
    (('minimize = "mission_objective"', 'minimize = "campaign_speed_ratio_min"'),
     "[optimize] minimize"),
    (("seed = 5", 'seed = 5\n[sample]\nkind = "sobol"\npoints = 4\n[variables.controller]\n'
                  'files = [""]'), "needs [sample] kind = 'grid'"),
    (("seed = 5", "seed = 5\n[variables.thermal_power_scale]\nlow = 1.0\nhigh = 1.5"),
     "idle power leaves the fuel_kerosene table"),
    (("seed = 5", "seed = 5\n[variables.hydrogen_share]\nlow = 0.1\nhigh = 0.3"),
     "the hydrogen tank holds 800 kg"),
    (("campaign_runs = 4", "campaign_runs = 0"), "campaign_runs = 0 runs no campaign"),
    (("seed = 5", "seed = 5\n[quick]\nbogus = 1"), "[quick]: unknown key 'bogus'"),
    # the [quick] form's values, checked without --quick too (only its keys were), named so
    (("seed = 5", "seed = 5\n[quick.chain]\ncampaign_runs = -1"),
     "the [quick] form: [chain] campaign_runs"),
    # an error of the main form is the main form's, whatever [quick] holds
    (("seed = 5", "seed = 5\n[sample]\nkind = \"sobol\"\npoints = 0\n[quick.chain]\n"
                  "campaign_runs = 2"), "study.toml: [sample] points"),
    (("levels = [1.0, 1.3] }", "levels = 50 }\nlift_scale = { low = 0.9, high = 1.1, "
      "levels = 50 }\nwing_area = { low = 60.0, high = 70.0, levels = 50 }"),
     "the grid has 250000 designs"),
])
def test_a_bad_study_file_is_refused_in_one_line_naming_file_and_key(tmp_path, edit, expected):
    text = STUDY.replace(*edit)
    assert text != STUDY
    path = write_study(tmp_path, text)
    with pytest.raises(DataError) as err:
        load_study(path)
    msg = str(err.value)
    assert str(path) in msg and expected in msg and "\n" not in msg


@pytest.mark.parametrize("where", ["[chain] controller", "[variables.controller] files"])
def test_a_bad_controller_file_of_a_study_is_refused_on_load(tmp_path, where):
    """A controller file with a bad key is refused when the study is loaded, naming the study
    file, its key and the controller file (it was only looked for, and failed every design
    at its closed-loop stage)."""
    bad = tmp_path / "bad.toml"
    bad.write_text('K_TPP = { value = 1.0, unit = "-" }\n')
    if where == "[chain] controller":
        text = STUDY.replace("campaign_runs = 4", 'campaign_runs = 4\ncontroller = "bad.toml"')
    else:
        text = STUDY.replace("seed = 5", 'seed = 5\n[variables.controller]\nfiles = ["", '
                             '"bad.toml"]')
    assert text != STUDY
    path = write_study(tmp_path, text)
    with pytest.raises(DataError) as err:
        load_study(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: {where}: {bad}: unknown key 'K_TPP'") and "\n" not in msg


def test_a_study_whose_mission_carries_no_fuel_is_refused_naming_the_mission_file(tmp_path):
    """No fuel on board leaves no hydrogen share (it had raised ZeroDivisionError): one line
    naming the study file, the mission file and its [start] keys."""
    text = (MISSION_DIR / "table2.toml").read_text()
    mission = tmp_path / "empty.toml"
    mission.write_text(text.replace("kerosene_kg = 3600.0", "kerosene_kg = 0.0", 1)
                       .replace("hydrogen_kg = 400.0", "hydrogen_kg = 0.0", 1))
    path = write_study(tmp_path, STUDY.replace("[chain]", '[chain]\nmission = "empty.toml"'))
    with pytest.raises(DataError) as err:
        load_study(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: [chain]: {mission}: [start] kerosene_kg, hydrogen_kg: no "
                          "fuel on board") and "\n" not in msg


def test_the_sample_is_reproducible_from_the_seed_and_within_the_bounds(tmp_path):
    text = STUDY.replace("seed = 5", 'seed = 5\n[sample]\nkind = "sobol"\npoints = 8')
    a = load_study(write_study(tmp_path, text, "a.toml"))
    b = load_study(write_study(tmp_path, text, "b.toml"))
    c = load_study(write_study(tmp_path, text.replace("seed = 5", "seed = 6"), "c.toml"))
    assert a.designs == b.designs and a.designs != c.designs and len(a.designs) == 8
    for d in a.designs:
        assert 0.8 <= d["electric_power_scale"] <= 1.4
        assert 20000.0 <= d["zero_fuel_mass"] <= 24000.0
    grid = load_study(write_study(tmp_path))
    assert [tuple(d.values()) for d in grid.designs] == [
        (1.0, 22000.0), (1.0, 24000.0), (1.3, 22000.0), (1.3, 24000.0)]


def test_the_shipped_study_and_its_quick_form_load():
    full, quick = load_study(), load_study(quick=True)
    assert len(full.designs) == 12 and 1 < len(quick.designs) <= 4
    assert quick.chain["campaign_runs"] < full.chain["campaign_runs"]
    assert {1.0, 1.3} <= {d["electric_power_scale"] for d in full.designs}


def test_pareto_front_keeps_exactly_the_non_dominated_points():
    pts = [(1, 5), (2, 3), (3, 4), (4, 1), (2, 6), (5, 1)]
    assert pareto_front(pts) == [0, 1, 3]
    # round-off is no trade-off: times equal to 1e-9 give one point, the least CO2
    assert pareto_front([(900.0, 3600.0 + 4e-9), (380.0, 3600.0 + 7e-9),
                         (500.0, 3600.0 + 6e-9)]) == [1]


# -- exact gradients ----------------------------------------------------------------------------
@pytest.mark.parametrize("name, step", [("electric_power_scale", 1e-3),
                                        ("thermal_power_scale", 1e-3),
                                        ("wing_area", 0.05), ("lift_scale", 1e-3)])
def test_envelope_gradients_match_finite_differences(ac, name, step):
    p = ac.p_default.copy()
    p[PARAMS.index("electric_power_scale")] = 1.2
    _, grads = ch.envelope_figures(ac, p, (name,))
    vals = []
    for sign in (1.0, -1.0):
        q = p.copy()
        q[PARAMS.index(name)] += sign * step
        vals.append(ch.envelope_figures(ac, q, (name,))[0])
    for fig in ("stall_speed_mps", "service_ceiling_m", "max_climb_rate_mps"):
        fd = (vals[0][fig] - vals[1][fig]) / (2 * step)
        assert grads[fig][name] == pytest.approx(fd, rel=2e-3, abs=1e-6 * max(1.0, abs(fd)))


def test_mission_gradient_in_the_hydrogen_share_matches_finite_differences(ac):
    """At a hydrogen share so small that the optimum burns all of it, the share moves the
    least fuel (per kilogram hydrogen buys 3-4 times the kerosene's shaft energy): the
    gradient from the bounds' multipliers equals the finite difference of re-solved optima."""
    ms = load_mission("table2")
    total = ms.start["kerosene_kg"] + ms.start["hydrogen_kg"]

    def solve(share, x0=None, j_ref=None):
        ker, h2 = total * (1 - share), total * share
        m = dataclasses.replace(ms, start={**ms.start, "kerosene_kg": ker, "hydrogen_kg": h2})
        return om.solve(ac, m, True, x0=x0, j_ref=j_ref)

    base = solve(0.01)
    assert base.fuel_h2_kg == pytest.approx(0.01 * total, rel=1e-3)  # the tank is the limit
    g = ch.mission_gradient(base, ("hydrogen_share",), total)["hydrogen_share"]
    step = 1e-3
    up = solve(0.01 + step, base.x, base.objective).objective
    down = solve(0.01 - step, base.x, base.objective).objective
    fd = (up - down) / (2 * step)
    assert g < -100.0  # more hydrogen, less fuel mass
    assert g == pytest.approx(fd, rel=2e-2)


# -- the chain ----------------------------------------------------------------------------------
def test_failing_designs_are_recorded_and_the_study_goes_on(studied):
    study, res, _ = studied
    failed = {f["index"]: f for f in res["failed"]}
    assert set(failed) == {1, 3}  # zero-fuel mass 24 t: 28 t at the start
    for f in failed.values():
        assert f["stage"] == "checks" and "above the MTOM" in f["error"]
        assert "\n" not in f["error"]
    assert set(res["feasible"]) == {0, 2}
    assert set(SUMMARY_KEYS) <= set(res)


def test_each_design_flies_its_own_tables_and_the_physics_moves_the_right_way(studied, ac):
    study, res, out = studied
    figs = figures_by_index(res)
    base, more = figs[0], figs[2]  # electric power x1.0 and x1.3
    assert more["mission_objective"] < base["mission_objective"] - 10.0
    assert more["service_ceiling_m"] > base["service_ceiling_m"] + 500.0
    assert more["max_climb_rate_mps"] > base["max_climb_rate_mps"]
    assert more["stall_speed_mps"] == pytest.approx(base["stall_speed_mps"], rel=1e-6)
    for f in (base, more):
        assert f["mission_closed_loop_within_limits"] == 1.0
        assert abs(f["mission_closed_loop_difference_pct"]) < 2.0
        assert f["campaign_speed_ratio_min"] > 1.05 and f["campaign_failed_runs"] == 0
        assert f["gain_points_designed"] >= 10 and f["gain_min_phase_margin_deg"] >= 45.0
    # the two designs' tables differ and each gain set names the aircraft it belongs to
    recs = {r["index"]: r for r in runner.record_files.scan_records(
        out / runner.RECORDS_FILE, runner.record_problem)[0]}
    folders = {recs[i]["tables"] for i in (0, 2)}
    assert len(folders) == 2
    for i in (0, 2):
        doc = json.loads((ch.Path(recs[i]["tables"]) / "gains" / "records.json").read_text())
        assert doc["design_parameters"] == recs[i]["parameters"]
    # the gradient predicts the difference between the two designs to first order
    g = [res["gradients"][str(i)]["mission_objective"]["electric_power_scale"] for i in (0, 2)]
    slope = (more["mission_objective"] - base["mission_objective"]) / 0.3
    assert g[0] < 0.0 and g[1] < 0.0 and min(g) <= slope <= max(g)


def test_the_results_files_hold_every_design(studied):
    study, res, out = studied
    lines = (out / "designs.csv").read_text().splitlines()
    assert len(lines) == 1 + len(study.designs)
    assert lines[0].startswith("index [-],electric_power_scale [-],zero_fuel_mass [kg]")
    assert "service_ceiling_m [m]" in lines[0]
    doc = json.loads((out / "study_results.json").read_text())
    assert doc["feasible"] == res["feasible"] and doc["best"]["index"] == 2


def test_a_controller_variable_flies_each_controller_on_the_tables_it_shares(tmp_path):
    """Two controller files, one aircraft: the second design finds the first's tables by their
    key (nothing that depends on the aircraft is made again), its TECS flies the Table 2
    mission differently, and the optimal mission (the aircraft's, not the controller's) is the
    same."""
    (tmp_path / "soft.toml").write_text('K_TP = { value = 0.6, unit = "-" }\n'
                                        'K = { value = 0.03, unit = "1/s" }\n')
    path = write_study(tmp_path, """
name = "controllers"
[variables]
controller = { files = ["", "soft.toml"] }
[chain]
campaign_runs = 2
gain_speeds_mps = "70:160:30"
gain_altitudes_m = "0:8000:2000"
""")
    res = runner.run_study(load_study(path), tmp_path / "out", workers=1, plot=True)
    # no continuous variable: no trade figure, the Pareto one and the results written
    assert not (tmp_path / "out" / "study_trade.png").exists()
    assert (tmp_path / "out" / "study_pareto.png").is_file()
    assert json.loads((tmp_path / "out" / "study_results.json").read_text())["feasible"]
    recs = runner.record_files.scan_records(tmp_path / "out" / runner.RECORDS_FILE,
                                            runner.record_problem)[0]
    assert [r["error"] for r in recs] == [None, None]
    assert recs[0]["tables"] == recs[1]["tables"]
    assert "tables" in recs[0]["stage_s"] and "tables_reused" in recs[1]["stage_s"]
    assert recs[1]["controller"].endswith("soft.toml") and recs[0]["controller"] == ""
    a, b = (d["figures"] for d in res["designs"])
    assert abs(a["tecs_fuel_kerosene_kg"] - b["tecs_fuel_kerosene_kg"]) > 0.1
    assert b["mission_objective"] == pytest.approx(a["mission_objective"], rel=1e-6)


def test_the_chain_s_controller_flies_every_design_without_its_own(tmp_path, ac):
    """``[chain] controller`` is every design's controller unless the design names its own
    (it had been read, hashed and ignored: every design flew the dataset's controller.toml).
    Design 0 (``""``) flies the chain's soft file, design 1 a copy of the dataset's defaults:
    their records name them and their TECS flights differ."""
    (tmp_path / "soft.toml").write_text('K_TP = { value = 0.6, unit = "-" }\n'
                                        'K = { value = 0.03, unit = "1/s" }\n')
    (tmp_path / "stock.toml").write_bytes((ac.dataset.path / "controller.toml").read_bytes())
    path = write_study(tmp_path, """
name = "chain-controller"
[variables]
controller = { files = ["", "stock.toml"] }
[chain]
controller = "soft.toml"
campaign_runs = 0
gain_speeds_mps = "70:160:30"
gain_altitudes_m = "0:8000:2000"
""")
    res = runner.run_study(load_study(path), tmp_path / "out", workers=1)
    recs = runner.record_files.scan_records(tmp_path / "out" / runner.RECORDS_FILE,
                                            runner.record_problem)[0]
    assert [r["error"] for r in recs] == [None, None]
    assert recs[0]["controller"] == str(tmp_path / "soft.toml")
    assert recs[1]["controller"] == str(tmp_path / "stock.toml")
    soft, stock = (d["figures"] for d in res["designs"])
    assert abs(soft["tecs_fuel_kerosene_kg"] - stock["tecs_fuel_kerosene_kg"]) > 0.1
    assert soft["mission_objective"] == pytest.approx(stock["mission_objective"], rel=1e-6)


# -- execution ----------------------------------------------------------------------------------
def _hera(*args):
    return subprocess.Popen([sys.executable, "-m", "hera_sym", "study", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def test_kill_9_then_resume_equals_uninterrupted(studied, tmp_path):
    study, ref, _ = studied
    path = write_study(tmp_path)
    out = tmp_path / "out"
    proc = _hera(str(path), "--workers", "2", "--out", str(out), "--json")
    rec = out / runner.RECORDS_FILE
    deadline = time.monotonic() + 300
    # killed once a design's gain tables are written whole and before both powered designs
    # are recorded (the two quick failures may be): the resume finds those tables
    def tables_made():
        return list(out.glob(f"{runner.TABLES_DIR}/*/gains/.hera-output.json"))

    while not tables_made():
        assert proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() < deadline
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate()
    kept = runner.record_files.scan_records(rec, runner.record_problem)[0]
    assert len([r for r in kept if not r["error"]]) < 2
    res = runner.run_study(load_study(path), out, workers=1, resume=True)
    assert res["executed"] == len(study.designs) - len(kept)
    assert figures_by_index(res) == figures_by_index(ref)
    reused = [d for d in res["designs"] if "tables_reused" in (d["stage_s"] or {})]
    assert reused  # the tables finished before the kill were not made again
    with pytest.raises(runner.StudyError, match="--resume"):
        runner.run_study(load_study(path), out, workers=1)


def test_dask_local_cluster_equals_local(studied, tmp_path):
    distributed = pytest.importorskip("distributed")
    study, ref, _ = studied
    # two threads per worker, as a stock `dask worker` runs: the designs of one process take
    # turns (they share its simulators and the optimizer's NLP)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=2, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  worker_dashboard_address=None) as cluster:
        res = runner.run_study(study, tmp_path / "out", scheduler=cluster.scheduler_address)
    assert res["executor"] == "dask"
    assert figures_by_index(res) == figures_by_index(ref)


def test_optimize_finds_a_feasible_optimum_and_verifies_it_in_closed_loop(studied, tmp_path):
    """SLSQP over the electric power scale and the zero-fuel mass, from the best design of the
    sample: the least fuel sits on the bounds (most power, least mass: both gradients say
    so), the optimum is no worse than the best design and its whole chain, with tables
    regenerated for it, confirms the prediction and is feasible."""
    study, ref, out = studied
    setup = runner.study_setup(study, out)
    records = runner.record_files.scan_records(out / runner.RECORDS_FILE,
                                               runner.record_problem)[0]
    from hera_study.optimizer import optimize_study

    opt = optimize_study(study, setup, records)
    assert opt["success"], opt["status"]
    assert opt["design"]["electric_power_scale"] == pytest.approx(1.4, abs=1e-6)
    assert opt["design"]["zero_fuel_mass"] == pytest.approx(20000.0, abs=1e-3)
    best = ref["best"]["figures"]["mission_objective"]
    assert opt["predicted"]["mission_objective"] < best
    v = opt["verified"]
    assert v["feasible"], v
    assert v["figures"]["mission_objective"] == pytest.approx(
        opt["predicted"]["mission_objective"], rel=1e-4)
    assert v["figures"]["mission_closed_loop_within_limits"] == 1.0


def _made_up_records(study):
    """Records of every design of ``study`` as the chain writes them, with made-up figures
    (feasible, each design's different): the results and figures without running a chain."""
    out = []
    for i, d in enumerate(study.designs):
        f = 300.0 - 10.0 * i
        figs = {"mission_objective": f, "mission_fuel_kerosene_kg": f - 50.0,
                "mission_fuel_h2_kg": 50.0, "mission_co2_kg": 3.16 * (f - 50.0),
                "mission_time_s": 3600.0 + i, "tecs_fuel_kerosene_kg": f - 20.0,
                "tecs_fuel_h2_kg": 60.0, "service_ceiling_m": 9000.0 + 100.0 * i,
                "stall_speed_mps": 65.0, "campaign_speed_ratio_min": 1.15}
        out.append({"index": i, "design": dict(d), "figures": figs, "gradients": {},
                    "error": None, "failed_stage": None})
    return out


def test_a_failed_optimization_is_one_line_of_the_text_and_no_marker_of_the_figures(tmp_path):
    """``--optimize`` that fails leaves ``optimum = {"error": ...}``: the text says it was not
    found and why, the figures are drawn whole without an optimum (both had raised KeyError
    on the missing status and design)."""
    from hera_study.cli import results_text
    from hera_study.plots import trade_figure
    from hera_study.results import study_results, write_results

    study = load_study(write_study(tmp_path))
    records = _made_up_records(study)
    res = study_results(study, records, {"error": "the optimal mission is infeasible"})
    res.update(executed=len(records), wall_time_s=1.0, executor="in-process")
    res["files"] = write_results(res, records, tmp_path, study, plot=True)
    text = results_text(study, res)
    assert "optimum: not found (the optimal mission is infeasible)" in text.splitlines()
    for name in ("study_trade.png", "study_pareto.png", "study_contours.png"):
        data = (tmp_path / name).read_bytes()
        assert len(data) > 10_000 and data.endswith(b"IEND\xaeB`\x82"), name
    assert "X = optimum" not in trade_figure(study, res)._suptitle.get_text()
    doc = json.loads((tmp_path / "study_results.json").read_text())
    assert doc["optimum"] == {"error": "the optimal mission is infeasible"}
    # results written again without --plot take the figures of the earlier ones away
    write_results(res, records, tmp_path, study, plot=False)
    assert not list(tmp_path.glob("study_*.png"))


def test_a_study_whose_optimization_fails_keeps_its_results_and_says_why(tmp_path):
    """The runner records the optimizer's failure (here: no continuous variable to move, the
    designs failing at their checks) and the command's text reports it in one line."""
    from hera_study.cli import results_text

    path = write_study(tmp_path, """
[variables]
controller = { files = ["", ""] }
[fixed]
zero_fuel_mass = 24000.0
[chain]
campaign_runs = 0
""")
    study = load_study(path)
    res = runner.run_study(study, tmp_path / "out", workers=1, optimize=True, plot=True)
    assert "no continuous variable" in res["optimum"]["error"]
    assert [d["failed_stage"] for d in res["designs"]] == ["checks", "checks"]
    lines = [ln for ln in results_text(study, res).splitlines() if ln.startswith("optimum")]
    assert lines == [f"optimum: not found ({res['optimum']['error']})"]


def test_the_command_runs_the_shipped_quick_study_and_plots(tmp_path):
    out = tmp_path / "quick"
    proc = subprocess.run([sys.executable, "-m", "hera_sym", "study", "--quick", "--out",
                           str(out), "--json", "--plot"], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert set(SUMMARY_KEYS) <= set(doc)
    assert len(doc["designs"]) == len(load_study(quick=True).designs)
    assert doc["best"] is not None
    for name in ("study_trade.png", "study_pareto.png"):
        assert (out / name).stat().st_size > 10_000
    assert all(k in FIGURES for d in doc["designs"] for k in d["figures"])
    # the README's answer to "30 % more electric power", from this quick form
    f = {d["design"]["electric_power_scale"]: d["figures"] for d in doc["designs"]}
    low, base, more = f[0.7], f[1.0], f[1.3]

    def fuel(x):
        return x["mission_fuel_kerosene_kg"] + x["mission_fuel_h2_kg"]

    assert_quoted(f"the optimal mission burns {fuel(more):.1f} kg instead of {fuel(base):.1f} kg "
                  f"of fuel and {more['mission_co2_kg']:.1f} kg instead of "
                  f"{base['mission_co2_kg']:.1f} kg of CO2, the service ceiling at MTOM rises "
                  f"from {base['service_ceiling_m']:.0f} m to {more['service_ceiling_m']:.0f} m,"
                  f" the stall speed stays {base['stall_speed_mps']:.2f} m/s")
    assert f"{more['stall_speed_mps']:.2f}" == f"{base['stall_speed_mps']:.2f}"
    assert min(x["campaign_speed_ratio_min"] for x in f.values()) > 1.14
    assert_quoted(f"30 % less electric power costs {fuel(low):.1f} kg of fuel")
    g = doc["gradients"]["1"]["mission_objective"]["electric_power_scale"]
    assert_quoted(f"The gradient at the dataset's design, {g:.1f} kg per unit".replace("-", "−"))


def test_bad_flags_are_one_line_errors(tmp_path):
    for args, text in ((["--workers", "0"], "--workers"),
                       # a process each: a local pool has at most 64
                       (["--workers", "100000"], "--workers expects an integer from 1 to 64"),
                       (["--scheduler", "localhost:1"], "--scheduler"),
                       (["no-such-study"], "study 'no-such-study'")):
        proc = subprocess.run([sys.executable, "-m", "hera_sym", "study", *args, "--out",
                               str(tmp_path / "o")], capture_output=True, text=True)
        assert proc.returncode == 2
        assert text in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_optimize_without_a_continuous_variable_is_refused_before_any_work(tmp_path):
    path = write_study(tmp_path, """
[variables]
controller = { files = ["", ""] }
""")
    proc = subprocess.run([sys.executable, "-m", "hera_sym", "study", str(path), "--optimize",
                           "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert proc.returncode == 2 and "--optimize" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o" / runner.RECORDS_FILE).exists()


def test_differentiable_figures_are_figures():
    assert set(DIFFERENTIABLE) <= set(FIGURES)


def test_a_campaign_s_runs_a_design_cannot_carry_are_left_out_and_counted(ac):
    """A campaign sample whose mass a design cannot carry (below its zero-fuel mass: negative
    fuel; or more fuel than its tanks hold) is not flown and is counted apart, not as a
    failure of the design's flight; the statistics are those of the runs flown. (They had
    been flown and counted as failed: a tank run dry, or no trim.)"""
    from hera_sym.campaigns.definition import load_campaign
    from hera_sym.campaigns.montecarlo import carried, draw_sample

    chain = {"campaign": "stall-protection", "campaign_runs": 4}
    campaign = load_campaign("stall-protection").with_overrides(runs=4)
    masses = [draw_sample(campaign, i)["mass_kg"] for i in range(4)]
    c = load_controller(ac.dataset.path)
    folders = (ac.dataset.path, ac.dataset.path / "gains")
    for m0 in (min(masses) + 10.0, 20000.0, 22000.0):
        p = PARAMS.pack({**PARAMS.unpack(ac.p_default), "zero_fuel_mass": m0})
        fuel = [m - m0 for m in masses]
        expected = sum(f < 0.0 or 0.9 * f > ac.const["mass"]["kerosene_capacity"]
                       for f in fuel)
        assert sum(not carried(ac, draw_sample(campaign, i), p) for i in range(4)) == expected
        figs = ch.campaign_figures(None, chain, c, p, *folders)
        assert figs["campaign_uncarried_runs"] == expected
        assert figs["campaign_failed_runs"] == 0
        assert 1.05 < figs["campaign_speed_ratio_min"] < 1.5
    assert expected == 0  # the dataset's own zero-fuel mass carries them all


def test_a_campaign_s_runs_above_a_design_s_tables_are_left_out_and_counted(ac, monkeypatch):
    """A design's envelope tables end at its ceiling: a campaign sample starting or ending
    above them stopped at its start outside the data and was counted as a failed run of the
    design (found by a review). Left out and counted with the runs it cannot carry; here the
    dataset's tables are cut (as a weak design's would be) below some of the samples."""
    from hera_sym.campaigns.definition import load_campaign
    from hera_sym.campaigns.montecarlo import draw_sample

    chain = {"campaign": "stall-protection", "campaign_runs": 4}
    campaign = load_campaign("stall-protection").with_overrides(runs=4)
    samples = [draw_sample(campaign, i) for i in range(4)]
    top = sorted(max(x["h_0_m"], x["h_final_m"]) for x in samples)[1] + 1.0  # two below
    monkeypatch.setattr(ch.es, "altitude_range", lambda folder: (0.0, top))
    c = load_controller(ac.dataset.path)
    figs = ch.campaign_figures(None, chain, c, ac.p_default, ac.dataset.path,
                               ac.dataset.path / "gains")
    assert figs["campaign_uncarried_runs"] == 2
    assert figs["campaign_failed_runs"] == 0


def _round_off_results(study):
    """Results of made-up records whose optimal missions' times and TECS-flown fuels differ by
    solver round-off only: the CO2/time front is the one design of least CO2."""
    from hera_study.results import study_results

    records = _made_up_records(study)
    for i, r in enumerate(records):
        r["figures"]["mission_time_s"] = 3600.000036 + 1e-8 * i
        r["figures"]["tecs_fuel_kerosene_kg"] = 240.000003 + 1e-9 * i
    return study_results(study, records)


def _offset(ax, axis):
    ax.figure.draw_without_rendering()  # the tick formatters choose their offsets
    return getattr(ax, f"{axis}axis").get_major_formatter().get_offset()


def test_a_pareto_front_of_one_design_is_drawn_and_round_off_is_one_value(tmp_path):
    """A front of one design is a ringed point (a line alone drew nothing); an axis whose
    values differ by round-off (less than the fronts' 1e-6 relative tolerance) shows the one
    value without an offset label such as 1e-8+3.600000036e3."""
    from hera_study.plots import pareto_figure
    study = load_study(write_study(tmp_path))
    res = _round_off_results(study)
    assert len(res["pareto"]["mission_co2_kg__mission_time_s"]) == 1
    ax = pareto_figure(study, res).axes[1]
    (front,) = [ln for ln in ax.get_lines() if ln.get_label() == "Pareto front (feasible)"]
    assert len(front.get_xdata()) == 1 and front.get_marker() not in ("None", "", None)
    assert _offset(ax, "y") == "" and _offset(ax, "x") == ""
    lo, hi = ax.get_ylim()
    assert lo < 3600.000036 < hi and hi - lo >= 1.0  # round-off not magnified


def test_every_trade_panel_names_its_figure_with_one_unit(tmp_path):
    """study_trade.png: each panel's label says what the figure is and its unit once (not the
    key with its unit repeated, "mission_co2_kg [kg]"); a panel of round-off has no offset."""
    from hera_study.plots import TRADE, TRADE_LABELS, trade_figure

    study = load_study(write_study(tmp_path))
    fig = trade_figure(study, _round_off_results(study))
    labels = [ax.get_ylabel() for ax in fig.axes[:len(TRADE)]]
    assert set(TRADE_LABELS) == set(TRADE) and labels == [TRADE_LABELS[n] for n in TRADE]
    for name, text in zip(TRADE, labels, strict=True):
        assert name not in text and text.count("[") == 1 and text.endswith("]"), text
    ax = fig.axes[TRADE.index("tecs_fuel_kg")]
    assert _offset(ax, "y") == "" and ax.get_ylim()[1] - ax.get_ylim()[0] >= 1.0
    ax = fig.axes[TRADE.index("campaign_speed_ratio_min")]  # one value and its constraint line
    assert ax.get_ylim()[0] < 1.05 and ax.get_ylim()[1] > 1.15


def test_a_study_writes_only_into_a_folder_of_its_own(tmp_path, monkeypatch):
    """--out DIR holding a user's file, or the current folder, is refused before any design
    (a user's designs.csv there was overwritten, as a campaign's runs.csv was)."""
    from hera_sym.core.outputs import OutputError

    study = load_study(write_study(tmp_path))
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "designs.csv").write_text("my precious data\n")
    with pytest.raises(OutputError, match=r"mine holds files that hera-sym study did not "
                                          r"write \(designs.csv\)"):
        runner.run_study(study, mine, workers=1)
    assert [p.name for p in mine.iterdir()] == ["designs.csv"]
    monkeypatch.chdir(mine)
    with pytest.raises(OutputError, match=r"is the current folder or holds it"):
        runner.run_study(study, ".", workers=1)


def test_a_resume_stopped_before_its_end_leaves_no_results_of_fewer_designs(
        studied, tmp_path, monkeypatch):
    """A finished study whose records lost a line (cut by a crash, say) runs that design
    again on --resume; stopped on the way (Ctrl-C here, raised by the executor), the folder
    kept the designs.csv and study_results.json of the finished run beside records without
    that design. The results now go when the designs start; the records stay."""
    import shutil

    study, _, done = studied
    out = tmp_path / "out"
    shutil.copytree(done, out)
    assert (out / runner.TABLE_FILE).is_file() and (out / runner.SUMMARY_FILE).is_file()
    rec = out / runner.RECORDS_FILE
    lines = rec.read_text().splitlines()
    rec.write_text("\n".join(lines[:-1]) + "\n" + lines[-1][:20] + "\n")  # the last one cut

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "execute", interrupted)
    with pytest.raises(KeyboardInterrupt):
        runner.run_study(study, out, workers=1, resume=True)
    assert not (out / runner.TABLE_FILE).exists() and not (out / runner.SUMMARY_FILE).exists()
    recs = runner.record_files.scan_records(rec, runner.record_problem)[0]
    assert len(recs) == len(lines) - 1  # the whole records are kept
