"""Monte Carlo campaigns (hera_sym.campaigns.definition, hera_sym.campaigns.montecarlo, hera-sym
mc).

Small campaigns (short climbs between 1000 and 3000 m, 200 s plus 0.15 s per metre climbed)
keep the file fast; the shipped 2900-run campaign is loaded and sampled, not run.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from hera_sym.campaigns import montecarlo as mc
from hera_sym.campaigns.definition import load_campaign, shipped_campaigns
from hera_sym.cli.main import main
from hera_sym.control.parameters import CONTROLLER, load_controller
from hera_sym.core.errors import DataError
from hera_sym.core.outputs import OutputError
from hera_sym.model.data import DEFAULT_DATASET

SMALL = """
name = "small"
runs = {runs}
seed = {seed}
duration_s = 200.0
climb_duration_s_per_m = 0.15
output_step_s = 1.0
[sample.h_0_m]
distribution = "uniform"
low = 1000.0
high = 3000.0
[sample.h_final_m]
distribution = "uniform"
low = 1000.0
high = 3000.0
[sample.speed_ratio_final]
distribution = "uniform"
low = 1.0
high = 1.2
[sample.mass_kg]
distribution = "uniform"
low = 24000.0
high = 27000.0
[sample.hydrogen_share]
distribution = "{h2_kind}"
{h2}
"""
CLEAN_H2 = ("constant", "value = 0.1")
# a hydrogen share of 0-1 % of the fuel: some tanks run dry within the run
DRY_H2 = ("uniform", "low = 0.0\nhigh = 0.01")
RUNS = 24
VOLATILE = ("wall_time_s", "executed", "executor", "workers", "out", "files",
            "dropped_records")


def write_campaign(folder, runs=RUNS, seed=7, h2=CLEAN_H2, name="small.toml"):
    path = Path(folder) / name
    path.write_text(SMALL.format(runs=runs, seed=seed, h2_kind=h2[0], h2=h2[1]))
    return path


def stable(stats):
    """The statistics without the fields that say how and when they were computed."""
    return {k: v for k, v in stats.items() if k not in VOLATILE}


def observables(records):
    return [(r["index"], r["sample"], r["commands"], r["observables"], r["error"])
            for r in records]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small campaign run in this process (one worker): the result others must equal."""
    folder = tmp_path_factory.mktemp("mc_ref")
    path = write_campaign(folder)
    res = mc.run_campaign(load_campaign(path), folder / "out", workers=1)
    return path, res


# -- campaign files --------------------------------------------------------------------------
def test_shipped_campaign_is_the_papers():
    assert "stall-protection" in shipped_campaigns()
    c = load_campaign()
    assert c.runs == 2900 and c.initial_speed_ratio == 1.3
    assert c.sample["h_0_m"].bounds() == (0.0, 8000.0)
    assert c.sample["h_final_m"].bounds()[1] == 8000.0
    assert c.sample["speed_ratio_final"].bounds() == (1.0, 1.2)
    assert c.climb_only
    assert c.reference["speed_ratio_min"] == {"mean": 1.118, "std": 0.0549, "p1": 1.03,
                                              "min": 1.01}
    assert c.reference["speed_ratio_final"]["mean"] == 1.168
    s = [mc.draw_sample(c, i) for i in range(400)]
    h0 = np.array([x["h_0_m"] for x in s])
    hf = np.array([x["h_final_m"] for x in s])
    assert np.all(h0 <= hf) and h0.min() >= 0.0 and hf.max() <= 8000.0
    r = np.array([x["speed_ratio_final"] for x in s])
    assert r.min() >= 1.0 and r.max() <= 1.2
    assert all(x["duration_s"] == c.run_duration(x["h_0_m"], x["h_final_m"]) for x in s)


@pytest.mark.parametrize("edit, words", [
    (("runs = 24", "runs = 0"), ["runs", "outside"]),
    (("runs = 24", "runs = 2.5"), ["runs", "integer"]),
    (("duration_s = 200.0", "duration_s = 200.0\nbogus = 1"), ["unknown key 'bogus'"]),
    (('distribution = "constant"', 'distribution = "gaussian"'),
     ["[sample.hydrogen_share]", "distribution"]),
    (("low = 24000.0\nhigh = 27000.0", "low = 27000.0\nhigh = 24000.0"),
     ["[sample.mass_kg]", "above high"]),
    (("[sample.mass_kg]", "[sample.weight_kg]"), ["unknown key 'weight_kg'"]),
    (("low = 1.0\nhigh = 1.2", "low = 1.0\nhigh = 9.0"), ["[sample.speed_ratio_final] high"]),
    # a zero-width triangle or truncation (numpy's triangular raised a traceback; the
    # truncated normal gave up after 10000 draws)
    (('"uniform"\nlow = 24000.0\nhigh = 27000.0',
      '"triangular"\nlow = 25000.0\nmode = 25000.0\nhigh = 25000.0'),
     ["[sample.mass_kg]", "low = high = 25000", "needs low < high", '"constant"']),
    (('"uniform"\nlow = 24000.0\nhigh = 27000.0',
      '"normal"\nmean = 25000.0\nstd = 100.0\nlow = 25000.0\nhigh = 25000.0'),
     ["[sample.mass_kg]", "a normal distribution needs low < high"]),
])
def test_campaign_errors_name_the_file_and_key(tmp_path, edit, words):
    path = write_campaign(tmp_path)
    text = path.read_text()
    assert edit[0] in text
    path.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(DataError) as err:
        load_campaign(path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg
    for w in words:
        assert w in msg


def test_campaign_outside_the_aircraft_is_refused(tmp_path):
    path = write_campaign(tmp_path)
    path.write_text(path.read_text().replace("high = 27000.0", "high = 29000.0"))
    with pytest.raises(DataError, match=r"sample.mass_kg.*MTOM"):
        mc.run_campaign(load_campaign(path), tmp_path / "out", workers=1)
    path.write_text(path.read_text().replace("high = 29000.0", "high = 27000.0")
                    .replace("low = 1000.0\nhigh = 3000.0\n[sample.speed",
                             "low = 50.0\nhigh = 3000.0\n[sample.speed"))
    with pytest.raises(DataError, match="min_altitude"):
        mc.run_campaign(load_campaign(path), tmp_path / "out2", workers=1)
    # a final altitude of 0 m under a controller that flies that low: its runs' altitude
    # ratio max(h) / h_final had no value, so no run got a record and no resume could end
    low = tmp_path / "low.toml"
    low.write_text('min_altitude = { value = -500.0, unit = "m" }\n')
    path.write_text(path.read_text().replace("low = 50.0\nhigh = 3000.0\n[sample.speed",
                                             "low = 0.0\nhigh = 3000.0\n[sample.speed")
                    .replace('output_step_s = 1.0', f'output_step_s = 1.0\ncontroller = "{low}"'))
    with pytest.raises(DataError, match=r"\[sample.h_final_m\]: low 0 m: the altitude ratio"):
        mc.run_campaign(load_campaign(path), tmp_path / "out3", workers=1)
    assert not (tmp_path / "out3" / "runs.jsonl").exists()


@pytest.mark.parametrize("edit, words", [
    (("low = 1000.0\nhigh = 3000.0\n[sample.h_final", "low = -200.0\nhigh = 3000.0\n"
      "[sample.h_final"),
     "[sample.h_0_m]: [-200, 3000] m leaves the envelope tables' altitudes [0, 10000] m"),
    (("low = 1000.0\nhigh = 3000.0\n[sample.h_final", "low = 1000.0\nhigh = 10500.0\n"
      "[sample.h_final"),
     "[sample.h_0_m]: [1000, 10500] m leaves the envelope tables' altitudes [0, 10000] m"),
])
def test_a_campaign_beyond_the_envelope_tables_is_refused_before_its_runs(tmp_path, edit,
                                                                          words):
    """Inside the propulsion data (-1000 to 13000 m) but outside the envelope tables (0 to
    10 km): every run there would stop at its start outside the data, recorded as failed
    (found by a review). Refused before any run, naming the file, the key and the range."""
    path = write_campaign(tmp_path)
    text = path.read_text()
    assert edit[0] in text
    path.write_text(text.replace(*edit, 1))
    with pytest.raises(DataError) as err:
        mc.run_campaign(load_campaign(path), tmp_path / "out", workers=1)
    assert words in str(err.value) and str(path) in str(err.value), err.value
    assert not (tmp_path / "out").exists()


# -- sampling and statistics -----------------------------------------------------------------
def test_samples_depend_on_seed_and_index_only(tmp_path):
    c = load_campaign(write_campaign(tmp_path))
    forward = [mc.draw_sample(c, i) for i in range(30)]
    backward = [mc.draw_sample(c, i) for i in reversed(range(30))][::-1]
    assert forward == backward
    assert mc.draw_sample(c.with_overrides(runs=5000), 17) == forward[17]
    other = c.with_overrides(seed=8)
    assert all(mc.draw_sample(other, i)["mass_kg"] != forward[i]["mass_kg"] for i in range(30))
    assert len({s["mass_kg"] for s in forward}) == 30


def test_describe_against_numpy():
    x = np.random.default_rng(3).normal(1.15, 0.03, 997)
    d = mc.describe(x)
    assert d["mean"] == np.mean(x) and d["std"] == np.std(x, ddof=1)
    assert d["p1"] == np.percentile(x, 1.0)
    assert d["min"] == x.min() and d["max"] == x.max() and d["n"] == 997
    assert math.isnan(mc.describe([])["mean"]) and mc.describe([])["n"] == 0


def test_sample_size_reproduces_the_papers_2900():
    # a pilot with the paper's standard deviation of (V/V_S)_min: 0.0549
    rng = np.random.default_rng(0)
    x = rng.normal(0.0, 1.0, 500)
    x = 1.118 + 0.0549 * (x - x.mean()) / x.std(ddof=1)
    n = mc.sample_size(x)
    assert n["runs_for_mean"] == math.ceil((1.959963984540054 * 0.0549 / 0.002) ** 2) == 2895
    assert n["runs_for_percentile"] == math.ceil(1.959963984540054 ** 2 * 0.0099 / 0.005 ** 2)
    assert n["required_runs"] == 2895


def test_running_statistics():
    x = np.random.default_rng(1).uniform(1.0, 1.2, 300)
    rs = mc.running_statistics(x)
    assert np.allclose(rs["mean"], np.cumsum(x) / np.arange(1, 301), rtol=0, atol=1e-14)
    assert np.isclose(rs["std"][-1], np.std(x, ddof=1), rtol=1e-12)
    assert np.isclose(rs["std"][9], np.std(x[:10], ddof=1), rtol=1e-10)
    assert rs["p1"][99] == np.percentile(x[:100], 1.0)
    assert np.isclose(rs["half_width"][-1], 1.96 * np.std(x, ddof=1) / np.sqrt(300), rtol=1e-3)


# -- runs ------------------------------------------------------------------------------------
def test_reference_campaign_protection_keeps_every_run_above_stall(reference):
    _, res = reference
    s = res.statistics
    assert s["runs"] == RUNS and s["failed"] == 0 and s["finished"] == RUNS
    a = res.arrays()
    assert np.all(a["speed_ratio_min"] > 1.0) and s["below_stall"] == 0
    # commands down to 1.0 V_S: the protection holds the speed above them
    cmd = np.array([r["sample"]["speed_ratio_final"] for r in res.records])
    assert np.any(cmd < 1.05)
    assert np.all(a["speed_ratio_final"] > 1.05)
    assert np.all(a["altitude_ratio_max"] >= 0.999)
    assert s["unsettled"] == 0 and np.all(np.isfinite(a["settling_time_s"]))
    assert np.all(a["fuel_kg"] > 0.0)
    # the statistics are those of the recorded observables
    assert s["speed_ratio_min"] == mc.describe(a["speed_ratio_min"])
    on_disk = json.loads((res.out / mc.STATISTICS_FILE).read_text())
    assert on_disk["speed_ratio_final"]["mean"] == s["speed_ratio_final"]["mean"]
    lines = (res.out / mc.RECORDS_FILE).read_text().splitlines()
    assert len(lines) == RUNS and all(json.loads(line)["index"] in range(RUNS) for line in lines)
    csv = (res.out / mc.TABLE_FILE).read_text().splitlines()
    assert csv[0].startswith("index [-],h_0 [m],h_final [m]") and len(csv) == RUNS + 1


def test_initial_ratio_and_final_command(reference):
    _, res = reference
    r = res.records[0]
    assert math.isclose(r["commands"]["V_0_mps"], 1.3 * r["commands"]["V_S_0_mps"])
    assert math.isclose(r["commands"]["V_final_mps"],
                        r["sample"]["speed_ratio_final"] * r["commands"]["V_S_final_mps"])
    # the table V_S the runs use agrees with the envelope calculator's NLP
    from hera_sym.analysis.envelope import stall_speed
    from hera_sym.model.plant import Aircraft

    vs = stall_speed(Aircraft.load(), r["sample"]["h_0_m"], r["sample"]["mass_kg"]).speed
    assert math.isclose(r["commands"]["V_S_0_mps"], vs, rel_tol=1e-3)


def test_two_workers_equal_one(reference, tmp_path):
    path, ref = reference
    res = mc.run_campaign(load_campaign(path), tmp_path / "out", workers=2)
    assert res.statistics["executor"] == "local"
    assert len({r["worker"] for r in res.records}) >= 1
    assert observables(res.records) == observables(ref.records)
    assert stable(res.statistics) == stable(ref.statistics)


def test_dask_local_cluster_equals_local(reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    path, ref = reference
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  worker_dashboard_address=None) as cluster:
        res = mc.run_campaign(load_campaign(path), tmp_path / "out",
                              scheduler=cluster.scheduler_address)
    assert res.statistics["executor"] == "dask"
    assert observables(res.records) == observables(ref.records)
    assert stable(res.statistics) == stable(ref.statistics)


def test_failed_runs_are_recorded_and_excluded(tmp_path):
    path = write_campaign(tmp_path, runs=16, h2=DRY_H2)
    res = mc.run_campaign(load_campaign(path), tmp_path / "out", workers=1)
    s = res.statistics
    assert s["runs"] == 16 and 0 < s["failed"] < 16
    assert s["finished"] + s["failed"] == 16
    assert s["speed_ratio_min"]["n"] == s["finished"]
    reasons = [f["error"] for f in s["failures"]]
    assert any("hydrogen tank ran dry" in e for e in reasons)
    assert all("\n" not in e for e in reasons)
    bad = {f["index"] for f in s["failures"]}
    assert set(res.arrays()["index"]).isdisjoint(bad)
    ok = [r for r in res.records if not r["error"]]
    assert s["speed_ratio_min"] == mc.describe([r["observables"]["speed_ratio_min"] for r in ok])


def test_resume_runs_only_the_missing_and_drops_a_cut_line(reference, tmp_path):
    path, ref = reference
    out = tmp_path / "out"
    out.mkdir()
    c = load_campaign(path)
    # a campaign stopped after 10 runs, its last line cut by the kill
    first = mc.run_campaign(c.with_overrides(runs=10), out, workers=1)
    assert first.statistics["runs"] == 10
    with (out / mc.RECORDS_FILE).open("a") as fh:
        fh.write('{"index": 11, "sample": {"h_0_')
    with pytest.raises(mc.CampaignError, match="--resume"):
        mc.run_campaign(c, out, workers=1)
    res = mc.run_campaign(c, out, workers=2, resume=True)
    assert res.statistics["executed"] == RUNS - 10
    assert observables(res.records) == observables(ref.records)
    assert stable(res.statistics) == stable(ref.statistics)
    # another definition cannot resume these records
    with pytest.raises(mc.CampaignError, match="another campaign"):
        mc.run_campaign(c.with_overrides(seed=99), out, workers=1, resume=True)


def _hera(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "hera_sym", "mc", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, **kw)


def _wait_for_records(path, n, proc, timeout=120.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.is_file() and path.read_text().count("\n") >= n:
            return
        if proc.poll() is not None:
            pytest.fail(f"hera-sym mc ended early: {proc.communicate()[1]}")
        time.sleep(0.05)
    pytest.fail("no records appeared")


LONG_RUNS = 2000  # far more than the runs waited for: a campaign still running when signalled


@pytest.mark.parametrize("text", ["[]", "null", '"x"', "{}", '{"fingerprint": 3}', "{"])
def test_resume_with_a_corrupt_campaign_file_is_refused_by_name(reference, tmp_path, text):
    path, _ = reference
    c = load_campaign(path)
    out = tmp_path / "out"
    mc.run_campaign(c.with_overrides(runs=2), out, workers=1)
    (out / mc.CAMPAIGN_FILE).write_text(text)
    with pytest.raises(mc.CampaignError) as err:
        mc.run_campaign(c, out, workers=1, resume=True)
    assert str(out / mc.CAMPAIGN_FILE) in str(err.value) and "\n" not in str(err.value)


def _corrupt_record(rec, how):
    """``rec`` (run 1's record) made malformed in one of several ways."""
    if how == "index only":
        return {"index": rec["index"]}
    if how in ("observables null", "observables text"):
        return {**rec, "observables": None if how.endswith("null") else "x"}
    if how == "observable text":
        return {**rec, "observables": {**rec["observables"], "speed_ratio_min": "x"}}
    if how == "negative index":
        return {**rec, "index": -1}
    if how == "float index":
        return {**rec, "index": float(rec["index"])}
    if how == "sample null":
        return {**rec, "sample": None}
    if how == "error not text":
        return {**rec, "error": ["x"]}
    return [1, 2]  # "not an object"


@pytest.mark.parametrize("how", ["index only", "observables null", "observables text",
                                 "observable text", "negative index", "float index",
                                 "sample null", "error not text", "not an object"])
def test_resume_drops_a_malformed_record_and_runs_it_again(reference, tmp_path, how):
    """A complete line that is not a well-formed record is ignored like a cut one: its run
    is run again and the statistics are those of the uninterrupted campaign (before: a
    KeyError, AttributeError or ValueError, or a warning repeated for ever)."""
    path, ref = reference
    c = load_campaign(path)
    out = tmp_path / "out"
    mc.run_campaign(c.with_overrides(runs=3), out, workers=1)
    lines = (out / mc.RECORDS_FILE).read_text().splitlines()
    lines[1] = json.dumps(_corrupt_record(json.loads(lines[1]), how))
    (out / mc.RECORDS_FILE).write_text("\n".join(lines) + "\n")
    res = mc.run_campaign(c, out, workers=1, resume=True)
    assert res.statistics["dropped_records"] == 1
    assert res.statistics["executed"] == RUNS - 2
    assert observables(res.records) == observables(ref.records)
    assert stable(res.statistics) == stable(ref.statistics)


def test_kill_9_then_resume_equals_uninterrupted(reference, tmp_path):
    """kill -9 of the whole group while the pool runs (the campaign is long enough that it is
    still running), then a resume of the first RUNS runs equals the uninterrupted campaign."""
    path, ref = reference
    long_path = write_campaign(tmp_path, runs=LONG_RUNS, name="long.toml")
    out = tmp_path / "out"
    proc = _hera(str(long_path), "--workers", "2", "--out", str(out), "--json")
    _wait_for_records(out / mc.RECORDS_FILE, 4, proc)
    os.killpg(proc.pid, signal.SIGKILL)  # the main process and its workers
    proc.communicate()
    kept = mc.read_records(out / mc.RECORDS_FILE)
    assert 4 <= len(kept) < LONG_RUNS
    res = mc.run_campaign(load_campaign(long_path).with_overrides(runs=RUNS), out, workers=1,
                          resume=True)
    assert res.statistics["executed"] == RUNS - len([r for r in kept if r["index"] < RUNS])
    assert observables(res.records) == observables(ref.records)
    assert stable(res.statistics) == stable(ref.statistics)


@pytest.mark.parametrize("workers,sig,code", [("2", signal.SIGINT, 130),
                                              ("1", signal.SIGINT, 130),
                                              ("1", signal.SIGTERM, 143)])
def test_a_signal_exits_130_143_and_keeps_only_finished_records(reference, tmp_path, workers,
                                                                 sig, code):
    """Ctrl-C (to the whole group, as a terminal sends it) or SIGTERM while the campaign runs,
    on the pool or in process (where the signal usually lands inside CVODES). The campaign
    is far longer than the runs waited for, so it is still running when the signal comes:
    exit 130/143, no run recorded as failed, and the resume gives the uninterrupted
    statistics."""
    path, ref = reference
    long_path = write_campaign(tmp_path, runs=LONG_RUNS, name="long.toml")
    out = tmp_path / "out"
    proc = _hera(str(long_path), "--workers", workers, "--out", str(out))
    _wait_for_records(out / mc.RECORDS_FILE, 3, proc)
    if sig == signal.SIGINT:
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert "--resume" in err and "Traceback" not in err
    kept = mc.read_records(out / mc.RECORDS_FILE)
    assert 3 <= len(kept) < LONG_RUNS and not [r for r in kept if r.get("error")]
    assert len(err.strip().splitlines()) == 1, err  # the interrupt, and where the records are
    # the same definition (name "small" in both files): the first RUNS runs are the reference
    res = mc.run_campaign(load_campaign(long_path).with_overrides(runs=RUNS), out, workers=2,
                          resume=True)
    assert stable(res.statistics) == stable(ref.statistics)


@pytest.mark.parametrize("seed", [7, 8])
def test_a_second_campaign_on_a_folder_in_use_is_refused(reference, tmp_path, capsys, seed):
    """While one campaign runs into --out, a second one there (another seed, or the same
    campaign) is refused at once and changes nothing; once the first is killed the folder is
    free again and resumes to the uninterrupted statistics."""
    path, ref = reference
    long_path = write_campaign(tmp_path, runs=LONG_RUNS, name="long.toml")
    out = tmp_path / "out"
    proc = _hera(str(long_path), "--workers", "1", "--out", str(out))
    try:
        _wait_for_records(out / mc.RECORDS_FILE, 2, proc)
        other = write_campaign(tmp_path, runs=RUNS, seed=seed, name="other.toml")
        before = (out / mc.CAMPAIGN_FILE).read_bytes()
        assert main(["mc", str(other), "--workers", "1", "--out", str(out),
                     "--resume"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "in use by another campaign" in err, err
        with pytest.raises(OutputError):
            mc.run_campaign(load_campaign(other), out, workers=1)
        assert (out / mc.CAMPAIGN_FILE).read_bytes() == before
        assert proc.poll() is None  # the first campaign runs on
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    res = mc.run_campaign(load_campaign(long_path).with_overrides(runs=RUNS), out, workers=1,
                          resume=True)
    assert stable(res.statistics) == stable(ref.statistics)


@pytest.mark.parametrize("workers", [1, 2])
def test_samples_are_drawn_as_the_runs_need_them(reference, workers):
    """A million-run campaign starts its first run at once: the executor draws a sample only
    when a worker is about to need one (before: every sample was drawn first, 170 s for
    10^6 runs), and the records are those of the listed samples."""
    path, ref = reference
    c = load_campaign(path)
    setup = mc.run_setup(c, load_controller(DEFAULT_DATASET, c.controller))
    drawn, at_first = [], []

    def samples():
        for i in range(10**6):
            drawn.append(i)
            yield mc.draw_sample(c, i)

    def on_record(rec):
        at_first.append(len(drawn))
        raise StopIteration  # enough: leave the executor at its first record

    with pytest.raises(StopIteration):
        mc.execute(setup, samples(), on_record, workers=workers, count=10**6)
    in_flight = 1 if workers == 1 else mc.IN_FLIGHT_PER_WORKER * workers
    assert at_first[0] <= in_flight + 1  # and one drawn to see whether any is left


# heavy climbs to 8500-9000 m: the shipped run length (450 s + 0.15 s/m) is too short for most
HEAVY = (SMALL.format(runs=10, seed=3, h2_kind=CLEAN_H2[0], h2=CLEAN_H2[1])
         .replace('name = "small"', 'name = "heavy"')
         .replace("duration_s = 200.0", "duration_s = 450.0")
         .replace("output_step_s = 1.0", "output_step_s = 2.0\nclimb_only = true\n[observe]\n"
                  "settling_extension_s = {extension}")
         .replace("low = 1000.0\nhigh = 3000.0\n[sample.h_final_m]",
                  "low = 0.0\nhigh = 1000.0\n[sample.h_final_m]")
         .replace("[sample.h_final_m]\ndistribution = \"uniform\"\nlow = 1000.0\nhigh = 3000.0",
                  "[sample.h_final_m]\ndistribution = \"uniform\"\nlow = 8500.0\nhigh = 9000.0")
         .replace("low = 24000.0\nhigh = 27000.0", "low = 27000.0\nhigh = 27600.0"))


def test_runs_not_settled_at_their_end_are_continued_or_reported(tmp_path, capsys):
    """Heavy climbs to 8500-9000 m outlast the run length tuned on the shipped campaign:
    without an extension most end still climbing and are reported one by one as not
    settled; with the default extension each goes on until it settles (the same commands,
    from its last state) and the statistics count them as continued."""
    short = tmp_path / "short.toml"
    short.write_text(HEAVY.format(extension=0.0))
    res0 = mc.run_campaign(load_campaign(short), tmp_path / "o0", workers=1)
    st0 = res0.statistics
    assert st0["unsettled"] > st0["runs"] / 2  # most (the README says so)
    assert len(st0["unsettled_runs"]) == st0["unsettled"]
    assert st0["extended"] == 0
    for u in st0["unsettled_runs"]:
        assert u["final_altitude_m"] < u["h_final_m"] - 2.0  # still climbing
    assert main(["mc", str(short), "--workers", "1", "--out", str(tmp_path / "o0"),
                 "--resume"]) == 0
    text = capsys.readouterr().out
    assert text.count("not settled run ") == min(5, st0["unsettled"])
    full = tmp_path / "full.toml"
    full.write_text(HEAVY.format(extension=1800.0))
    res = mc.run_campaign(load_campaign(full), tmp_path / "o1", workers=1)
    st = res.statistics
    assert st["unsettled"] == 0 and st["unsettled_runs"] == []
    assert st["extended"] >= st0["unsettled"]
    by_index = {r["index"]: r for r in res.records}
    for u in st0["unsettled_runs"]:
        obs = by_index[u["index"]]["observables"]
        assert obs["settled"] and 0.0 < obs["extended_s"] <= 1800.0
        assert abs(obs["final_altitude_m"] - u["h_final_m"]) <= 0.01 * u["h_final_m"]
    for r0 in res0.records:  # a run that settled in time is the same run
        if r0["observables"]["settled"]:
            assert by_index[r0["index"]]["observables"]["extended_s"] == 0.0
            assert by_index[r0["index"]]["observables"]["speed_ratio_min"] == \
                r0["observables"]["speed_ratio_min"]


def test_a_dying_worker_does_not_stop_the_campaign(reference, tmp_path):
    path, ref = reference
    out = tmp_path / "out"
    killed = []

    def killer():
        rec = out / mc.RECORDS_FILE
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60 and not killed:
            for r in mc.read_records(rec):
                pid = int(r["worker"].rsplit(":", 1)[1])
                if pid != os.getpid():
                    try:
                        os.kill(pid, signal.SIGKILL)
                        killed.append(pid)
                    except ProcessLookupError:
                        continue
                    break
            time.sleep(0.02)

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    res = mc.run_campaign(load_campaign(path), out, workers=2)
    th.join(5)
    assert killed, "no worker was killed"
    assert observables(res.records) == observables(ref.records)
    assert stable(res.statistics) == stable(ref.statistics)


# -- the command line ------------------------------------------------------------------------
def test_cli_json_keys_and_errors(reference, tmp_path, capsys):
    path, ref = reference
    out = tmp_path / "out"
    assert main(["mc", str(path), "--runs", "6", "--workers", "1", "--out", str(out),
                 "--json", "--plot"]) == 0
    got = json.loads(capsys.readouterr().out)
    for k in ("runs", "failed", "seed", "wall_time_s"):
        assert k in got
    assert got["runs"] == 6 and got["failed"] == 0 and got["seed"] == 7
    for k in ("speed_ratio_min", "speed_ratio_final", "altitude_ratio_max"):
        assert set(got[k]) >= {"mean", "std", "p1", "min", "max"}
        assert got[k]["mean"] == mc.describe(
            [r["observables"][k] for r in ref.records[:6]])["mean"]
    for name in ("fig17_pdf.png", "fig18_running_mean.png", "fig19_histogram.png"):
        assert (out / name).stat().st_size > 1000
    # the same folder again without --resume: one line, exit 2
    assert main(["mc", str(path), "--runs", "6", "--workers", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--resume" in err
    # text output: Table 3 beside the paper's (shipped campaign, 2 runs)
    assert main(["mc", "--runs", "2", "--workers", "1", "--out", str(tmp_path / "o2")]) == 0
    text = capsys.readouterr().out
    assert "(V/V_S)_min" in text and "paper Table 3" in text and "1.118" in text
    assert main(["mc", "no-such-campaign", "--out", str(tmp_path / "o3")]) == 2
    assert "shipped: stall-protection" in capsys.readouterr().err


def test_figures_draw_the_data(reference):
    from hera_sym.plots import campaign as mc_plots

    _, res = reference
    a = res.arrays()
    fig = mc_plots.running_mean_figure(a, res.statistics["reference"])
    line = fig.axes[0].get_lines()[0]
    assert np.isclose(line.get_ydata()[-1], np.mean(a["speed_ratio_min"]))
    fig = mc_plots.histogram_figure(a)
    meshes = [c for c in fig.axes[0].collections if hasattr(c, "get_array")]
    total = sum(float(np.ma.sum(m.get_array())) for m in meshes)
    assert np.isclose(total, 100.0)
    fig = mc_plots.pdf_figure(a, {"speed_ratio_min": {"mean": 1.118}})
    assert len(fig.axes[0].patches) == 80  # two histograms of 40 bins


def test_controller_flag_changes_the_runs_and_guards_resume(tmp_path, capsys):
    """hera-sym mc --controller (e.g. a hera-sym tune result) flies other gains; a resume with a
    different controller file than the recorded campaign is refused."""
    from hera_sym.cli.main import main

    slow = tmp_path / "slow.toml"
    slow.write_text('K = { value = 0.03, unit = "1/s" }\n')
    base = ["mc", "--runs", "3", "--workers", "1", "--json", "--no-progress"]
    assert main(base + ["--out", str(tmp_path / "a")]) == 0
    a = json.loads(capsys.readouterr().out)
    assert main(base + ["--out", str(tmp_path / "b"), "--controller", str(slow)]) == 0
    b = json.loads(capsys.readouterr().out)
    assert a["speed_ratio_min"]["mean"] != b["speed_ratio_min"]["mean"]
    assert main(base + ["--out", str(tmp_path / "a"), "--resume", "--controller",
                        str(slow)]) == 2
    err = capsys.readouterr().err
    assert "\n" not in err.strip()


def test_a_run_whose_extension_fails_is_kept_unsettled_not_failed(tmp_path, monkeypatch):
    """The settling extension of a run that ended unsettled cannot go on (here: every
    continuation is made to fail): the record keeps the run as it was, unsettled, with the
    reason, and is not a failed run."""
    path = tmp_path / "heavy.toml"
    path.write_text(HEAVY.format(extension=1800.0))
    camp = load_campaign(path)
    r = mc.runner(None)
    setup = mc.run_setup(camp, load_controller(DEFAULT_DATASET, camp.controller))
    real = r.sim.run

    def failing_continuation(scenario, *a, **k):
        res = real(scenario, *a, **k)
        if scenario.name.endswith("-continued"):
            res.error = "stopped at t = 12.0 s (h = 1 m, V = 1 m/s, phase 1): made to fail"
        return res
    monkeypatch.setattr(r.sim, "run", failing_continuation)
    recs = [r.run(setup, mc.draw_sample(camp, i)) for i in range(4)]
    stopped = [x for x in recs if x.get("extension_stopped")]
    assert stopped, "no run needed an extension"
    for x in stopped:
        assert not x.get("error") and x["observables"]["settled"] is False
        assert x["observables"]["extended_s"] == 0.0 and "made to fail" in x["extension_stopped"]
        assert mc.record_problem(x) is None


def test_the_fingerprint_holds_the_tables_the_closed_loop_flies(tmp_path):
    """A resume is refused when a table of the dataset changed in place (the fingerprint
    held the dataset's path only: a resume after an edit mixed two aircraft's runs)."""
    import shutil

    data = tmp_path / "ds"
    shutil.copytree(DEFAULT_DATASET, data)
    camp = load_campaign()
    c = load_controller(DEFAULT_DATASET, camp.controller)
    first = mc.fingerprint(camp, c, data)
    assert mc.fingerprint(camp, c, data) == first
    for name in ("aircraft.toml", "thrust.csv", "envelope_stall_speed.csv", "gains/K_thetaP.csv"):
        path = data / name
        before = path.read_bytes()
        path.write_bytes(before.replace(b"0", b"1", 1))
        assert mc.fingerprint(camp, c, data) != first, name
        path.write_bytes(before)
    assert mc.fingerprint(camp, c, data) == first


def test_a_resume_on_the_other_integrator_is_refused(monkeypatch):
    """HERA_JIT=0 flies CasADi's integrator on its virtual machine, the same to the
    tolerance, not to the bit: a resume that switched would mix the records of two."""
    camp = load_campaign()
    c = load_controller(DEFAULT_DATASET, camp.controller)
    compiled = mc.fingerprint(camp, c, DEFAULT_DATASET)
    monkeypatch.setenv("HERA_JIT", "0")
    assert mc.fingerprint(camp, c, DEFAULT_DATASET) != compiled
    monkeypatch.setenv("HERA_JIT", "1")
    assert mc.fingerprint(camp, c, DEFAULT_DATASET) == compiled


def test_the_campaign_file_holds_the_controller_values_flown(reference):
    """campaign.json says what flew the runs: the controller's parameters by name (SI), the
    dataset's defaults with the campaign's file, and whether the closed loop ran compiled (it
    held the controller file's path and the fingerprint only)."""
    path, res = reference
    meta = json.loads((Path(res.out) / mc.CAMPAIGN_FILE).read_text())
    camp = load_campaign(path)
    flown = load_controller(DEFAULT_DATASET, camp.controller)
    assert meta["controller"] == dict(zip(CONTROLLER.names, flown.tolist(), strict=True))
    assert meta["compiled"] is True and meta["fingerprint"] == mc.fingerprint(
        camp, flown, DEFAULT_DATASET)


def test_a_campaign_writes_only_into_a_folder_of_its_own(tmp_path, monkeypatch):
    """--out DIR holding a user's file, the current folder, or another command's output is
    refused before any run, the files left as they were (a user's runs.csv was overwritten
    and the current folder filled); the campaign's own folder, with a temporary a killed
    write left, is resumed."""
    from hera_sym.core.outputs import OutputError

    camp = load_campaign(write_campaign(tmp_path, runs=2))
    mine = tmp_path / "mydata"
    mine.mkdir()
    (mine / "runs.csv").write_text("my precious data\n")
    with pytest.raises(OutputError, match=r"mydata holds files that hera-sym mc did not write"):
        mc.run_campaign(camp, mine, workers=1)
    (mine / "notes.txt").write_text("mine")
    (mine / "runs.csv").unlink()
    with pytest.raises(OutputError, match=r"notes.txt"):
        mc.run_campaign(camp, mine, workers=1)
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    monkeypatch.chdir(mine)
    with pytest.raises(OutputError, match=r"is the current folder or holds it"):
        mc.run_campaign(camp, ".", workers=1)
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    out = tmp_path / "out"
    first = mc.run_campaign(camp, out, workers=1)
    (out / ".statistics.json.host-1.x.tmp").write_text("{")  # left by a kill
    again = mc.run_campaign(camp.with_overrides(runs=3), out, workers=1, resume=True)
    assert len(again.records) == 3 and again.records[:2] == first.records


def test_a_resume_without_plot_leaves_no_figures_of_fewer_runs(tmp_path):
    """The figures go with the statistics: a resume to more runs without --plot removed
    nothing, so the 2-run figures stayed beside the 3-run statistics (found by a review)."""
    from hera_sym.cli.main import main

    path = write_campaign(tmp_path, runs=2)
    out = tmp_path / "out"
    assert main(["mc", str(path), "--workers", "1", "--out", str(out), "--plot",
                 "--no-progress"]) == 0
    figures = sorted(out.glob("fig1*.png"))
    assert len(figures) == 3
    assert main(["mc", str(path), "--runs", "3", "--workers", "1", "--out", str(out),
                 "--resume", "--no-progress"]) == 0
    assert not list(out.glob("fig1*.png"))
    assert json.loads((out / mc.STATISTICS_FILE).read_text())["runs"] == 3


def test_an_extension_stopped_before_its_end_leaves_no_statistics_of_fewer_runs(
        reference, tmp_path, monkeypatch):
    """A resume to more runs rewrote campaign.json (its new run count) at once but kept the
    finished campaign's statistics.json and runs.csv until its end: stopped on the way (Ctrl-C
    here, raised by the executor before any run), the folder said 24 runs in campaign.json
    and gave the statistics of 10. The summaries now go when the runs start; the records
    stay, and the resume after the stop writes them again."""
    path, ref = reference
    out = tmp_path / "out"
    c = load_campaign(path)
    first = mc.run_campaign(c.with_overrides(runs=10), out, workers=1)
    assert (out / mc.STATISTICS_FILE).is_file() and (out / mc.TABLE_FILE).is_file()
    before = (out / mc.RECORDS_FILE).read_bytes()

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(mc, "execute", interrupted)
        with pytest.raises(KeyboardInterrupt):
            mc.run_campaign(c, out, workers=1, resume=True)
    assert not (out / mc.STATISTICS_FILE).exists() and not (out / mc.TABLE_FILE).exists()
    assert (out / mc.RECORDS_FILE).read_bytes() == before  # the 10 records are kept
    res = mc.run_campaign(c, out, workers=1, resume=True)
    assert res.statistics["executed"] == RUNS - 10 and first.statistics["runs"] == 10
    assert stable(res.statistics) == stable(ref.statistics)
    assert json.loads((out / mc.STATISTICS_FILE).read_text())["runs"] == RUNS
