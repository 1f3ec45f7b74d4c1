"""Monte Carlo campaigns of the closed loop (paper Sect. 5): sampling, execution, records,
resume and statistics (numeric driver; the figures are in :mod:`hera_sym.plots.campaign`).

One run
    The sample of run ``i`` is drawn from numpy ``SeedSequence(seed, spawn_key=(i, k))``, one
    stream per drawn variable ``k``: it depends on the seed and the run index only, never on
    the order the runs are executed in, the number of workers or the executor.
    The aircraft is trimmed level at V_0 = (V/V_S)_0 V_S(h_0, m_0) and commanded to
    h_final and V_final = (V/V_S)_final V_S(h_final, m_0), m_0 the initial mass. V_S is the
    closed loop's own stall-speed table (:func:`hera_sym.control.envelope_schedule.stall_speed`, the
    envelope calculator's NLP solution tabulated over altitude and mass) -- the same function
    that gives the closed loop's ``V_S`` output, so (V/V_S)_0 is exactly 1.3 in the ratio the
    run observes. Along a run ``speed_ratio_stall`` = V / V_S(h(t), m(t)) (current altitude and
    mass).

Observed per run (:func:`observe`)
    ``speed_ratio_min`` (min of V/V_S over the run), ``speed_ratio_final`` (at the end),
    ``altitude_ratio_max`` (max h / h_final), ``settling_time_s`` (the earliest time after
    which abs(h - h_final) <= max(f abs(h_final - h_0), h_min) and abs(V - V_end) <= dV hold
    to the end, V_end the speed at the end: the protection may hold the speed above a low
    command; NaN when that time is less than ``settling_hold_s`` before the end), fuel used
    and the time the protection was engaged (sigma_Vmin above the threshold), with the bands
    and the threshold from the campaign's ``[observe]`` table.

Execution
    In process (one worker), a local process pool (default: one worker per core; each worker
    builds or loads the compiled simulator once, at its start) or a Dask distributed cluster
    (``scheduler="tcp://host:port"``; Dask is the optional extra ``hera-sym[mc]``; every worker
    needs hera installed and the dataset at the same path). Each finished run is appended to
    ``runs.jsonl`` in the output folder as one JSON line and flushed; a failed run (trim
    infeasible, integrator error, non-finite state, a table left, a tank dry, any exception)
    is recorded with its reason and never stops the campaign. ``resume=True`` runs only the
    indices missing from the records (a line cut by a kill is dropped). Statistics are always
    computed from the records read back from the file, sorted by run index, so they are the
    same bit for bit however the runs were executed or interrupted.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import socket
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from hera_sym.campaigns import records as record_files
from hera_sym.campaigns.definition import MAX_RUNS
from hera_sym.campaigns.execution import (  # noqa: F401 -- IN_FLIGHT_PER_WORKER: re-exported
    IN_FLIGHT_PER_WORKER,
    ExecutionError,
    WorkersLost,
    default_workers,
)
from hera_sym.campaigns.execution import execute as run_tasks
from hera_sym.control import envelope_schedule as es
from hera_sym.control.closed_loop import CL_STATES
from hera_sym.control.parameters import CONTROLLER, load_controller
from hera_sym.core.errors import DataError, HeraError
from hera_sym.core.interrupts import raise_pending
from hera_sym.core.jit import jit_enabled
from hera_sym.core.outputs import (
    check_output_folder,
    folder_lock,
    write_manifest,
    write_text_whole,
)
from hera_sym.model.data import json_safe
from hera_sym.model.plant import PARAMS, Aircraft
from hera_sym.sim.scenarios import Phase, Scenario
from hera_sym.sim.simulator import simulator

RECORDS_FILE = "runs.jsonl"  # one JSON object per finished run, appended
CAMPAIGN_FILE = "campaign.json"  # the campaign's definition and fingerprint
OWNER = "hera-sym mc"  # the command that writes a campaign's folder (the messages name it)
STATISTICS_FILE = "statistics.json"  # written whole at the end
TABLE_FILE = "runs.csv"  # every run (sorted by index), written whole at the end
# the figures (hera_sym.plots.campaign), drawn with --plot
FIGURE_FILES = {"pdf": "fig17_pdf.png", "running_mean": "fig18_running_mean.png",
                "histogram": "fig19_histogram.png"}
# every name a campaign writes into its folder: a folder holding anything else is refused
CAMPAIGN_OUTPUTS = (RECORDS_FILE, CAMPAIGN_FILE, STATISTICS_FILE, TABLE_FILE,
                    *FIGURE_FILES.values())
OBSERVED = ("speed_ratio_min", "speed_ratio_final", "altitude_ratio_max")
# the closed-loop outputs observe() reads: a run evaluates only these (and the scan's own)
OBSERVED_OUTPUTS = ("speed_ratio_stall", "h", "V", "sigma_vmin", "fuel_kerosene", "fuel_h2")
OTHER_OBSERVED = ("settling_time_s", "fuel_kg", "protection_time_s")
EXTENSION_STEP_S = 300.0  # a run not settled at its end is continued this much at a time [s]
MEAN_ERROR = 0.002  # sample size: absolute error of the mean of V/V_S (0.2 % of V_S) ...
CONFIDENCE = 0.95  # ... at this confidence
PERCENTILE = 1.0  # the low percentile of Table 3 [%]
PERCENTILE_ERROR = 0.005  # ... estimated within +-0.5 % of probability


class CampaignError(ExecutionError):
    """The campaign cannot run (output folder, resume mismatch). A pool whose workers kept
    dying raises :class:`hera_sym.campaigns.execution.WorkersLost`, an ExecutionError too."""


# -- sampling ------------------------------------------------------------------------------
def draw_sample(campaign, index):
    """The drawn variables of run ``index`` (a dict, SI with unit suffixes), from the
    campaign's seed and the index only.

    With ``climb_only`` the pair (h_0, h_final) is drawn again until h_0 <= h_final (for two
    uniform distributions on one interval: uniform over the triangle).
    """
    names = list(campaign.sample)

    def rng(k):
        return np.random.default_rng(np.random.SeedSequence(campaign.seed,
                                                            spawn_key=(int(index), k)))

    out = {}
    for k, name in enumerate(names):
        if name in ("h_0_m", "h_final_m"):
            continue
        out[name] = campaign.sample[name].draw(rng(k))
    g = rng(len(names))  # one stream for the altitude pair (redrawn together)
    for _ in range(100000):
        h0 = campaign.sample["h_0_m"].draw(g)
        hf = campaign.sample["h_final_m"].draw(g)
        if not campaign.climb_only or h0 <= hf:
            break
    else:
        raise DataError(f"{campaign.path}: climb_only: no h_0 <= h_final after 100000 draws")
    sample = {"index": int(index), "h_0_m": h0, "h_final_m": hf, **out}
    sample["duration_s"] = campaign.run_duration(h0, hf)
    return sample


# -- one run -------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunSetup:
    """What a worker needs besides the sample (small and picklable).

    Attributes
    ----------
    dataset : dataset folder (None: the bundled one)
    controller : controller parameters in ``CONTROLLER`` order (SI)
    initial_speed_ratio : (V/V_S)_0 [-]
    output_step_s : output grid [s]
    observe : the campaign's ``[observe]`` table
    params : design parameters in ``PARAMS`` order (SI; None: the dataset's)
    envelope_folder, gains_folder : the closed loop's tables (None: the dataset's own), so
        that a design study flies each design with the tables made for it
    """

    dataset: str | None
    controller: tuple
    initial_speed_ratio: float
    output_step_s: float
    observe: tuple  # sorted (key, value) pairs
    params: tuple | None = None
    envelope_folder: str | None = None
    gains_folder: str | None = None


class Runner:
    """The simulator of one process and the runs it executes (built once per process and
    table folders)."""
    def __init__(self, dataset=None, envelope_folder=None, gains_folder=None):
        self.ac = Aircraft.load(dataset)
        self.sim = simulator(self.ac, envelope_folder, gains_folder,
                             outputs=OBSERVED_OUTPUTS)  # what observe() reads
        self.tables = self.sim.cl.envelope.tables

    def stall_speed(self, altitude, mass):
        """V_S [m/s] of the closed loop's envelope table at altitude [m] and mass [kg]."""

        return float(es.stall_speed(self.tables, altitude, mass))

    def run(self, setup, sample, keep_result=False):
        """Simulate one sample; returns its record (``error`` set when it failed)."""

        t_wall = time.perf_counter()
        c = np.asarray(setup.controller, float)
        p = self.ac.p_default if setup.params is None else np.asarray(setup.params, float)
        zero_fuel = float(PARAMS.unpack(p)["zero_fuel_mass"])
        h0, hf, m = sample["h_0_m"], sample["h_final_m"], sample["mass_kg"]
        rec = {"index": sample["index"], "sample": {k: v for k, v in sample.items()
                                                    if k != "index"},
               "commands": {}, "observables": {}, "error": None}
        res = None
        try:
            vs0, vsf = self.stall_speed(h0, m), self.stall_speed(hf, m)
            v0 = setup.initial_speed_ratio * vs0
            vf = sample["speed_ratio_final"] * vsf
            rec["commands"] = {"V_S_0_mps": vs0, "V_S_final_mps": vsf, "V_0_mps": v0,
                               "V_final_mps": vf}
            fuel = m - zero_fuel
            m_h2 = fuel * sample["hydrogen_share"]
            m_ker = fuel - m_h2
            over = self.ac.over_capacity(m_ker, m_h2)
            if over:
                name, val, cap = over
                raise HeraError(f"mass: {m:.1f} kg needs {val:.0f} kg of {name}, more than the "
                                f"tank capacity {cap:g} kg")
            scen = Scenario(name=f"mc-{sample['index']}", description="", path=None,
                            duration_s=sample["duration_s"], output_step_s=setup.output_step_s,
                            speed_mps=v0, altitude_m=h0, mass_kg=m,
                            phases=(Phase(altitude_m=hf, speed_mps=vf),))
            x0, _ = self.sim.initial_state(v0, h0, m, c, p)
            x0 = np.array(x0, float)
            # the trim depends on the total mass only; the split is the sample's
            xv = CL_STATES.view(x0)
            xv.m_ker, xv.m_H2 = m_ker, m_h2
            res = self.sim.run(scen, c, p, x0=x0)
            settings = dict(setup.observe)
            planned_end = float(res.t[-1])
            budget = settings["settling_extension_s"]  # a run not settled at its end goes on
            while not res.error and res.t[-1] - planned_end < budget - 1e-9 and \
                    not observe(res, sample, settings)["settled"]:
                step = min(EXTENSION_STEP_S, budget - (res.t[-1] - planned_end))
                more = self.sim.run(replace(scen, name=f"{scen.name}-continued",
                                            duration_s=step), c, p, x0=res.x[-1])
                if more.error:  # the run as it was, unsettled: its extension could not go on
                    rec["extension_stopped"] = f"{more.error} (continuing from t = " \
                                               f"{res.t[-1]:.1f} s)"
                    break
                if more.t.size < 2:  # a step shorter than the output grid: nothing to add
                    break
                res = res.continued(more)
            if res.error:
                rec["error"] = res.error
            else:
                rec["observables"] = {**observe(res, sample, settings),
                                      "extended_s": float(res.t[-1] - planned_end)}
        except HeraError as err:
            raise_pending()  # an interrupt that CasADi reported as a failure: no record
            rec["error"] = str(err)
        except Exception as err:  # noqa: BLE001 -- a run never stops the campaign
            raise_pending()
            rec["error"] = f"{type(err).__name__}: {_first_line(err)}"
        rec["wall_time_s"] = time.perf_counter() - t_wall
        rec["worker"] = f"{socket.gethostname()}:{os.getpid()}"
        rec = json_safe(rec)
        return (rec, res) if keep_result else rec


def _first_line(err, n=200):
    text = str(err)
    return text.splitlines()[0][:n] if text else ""


def observe(res, sample, settings):
    """The observables of one finished run (see the module docstring).

    Parameters
    ----------
    res : :class:`hera_sym.sim.simulator.SimulationResult`
    sample : the run's sample (``h_0_m``, ``h_final_m`` [m])
    settings : the campaign's ``[observe]`` values

    Returns
    -------
    dict: ``speed_ratio_min`` [-], ``speed_ratio_min_time_s`` [s], ``speed_ratio_final``
    [-], ``altitude_ratio_max`` [-], ``max_altitude_m``, ``final_altitude_m`` [m],
    ``final_speed_mps`` [m/s], ``settling_time_s`` [s] (NaN: not settled), ``settled``,
    ``fuel_kerosene_kg``, ``fuel_h2_kg``, ``fuel_kg`` [kg], ``protection_time_s`` [s],
    ``sigma_vmin_max`` [-].
    """
    t, y = res.t, res.y
    r, h, v = y["speed_ratio_stall"], y["h"], y["V"]
    h0, hf = sample["h_0_m"], sample["h_final_m"]
    i_min = int(np.argmin(r))
    band_h = max(settings["settling_altitude_fraction"] * abs(hf - h0),
                 settings["settling_altitude_min_m"])
    inside = (np.abs(h - hf) <= band_h) & (np.abs(v - v[-1]) <= settings["settling_speed_mps"])
    out = np.nonzero(~inside)[0]
    if out.size == 0:
        t_settle = float(t[0])
    elif out[-1] + 1 < t.size:
        t_settle = float(t[out[-1] + 1])
    else:
        t_settle = math.inf
    settled = t_settle <= t[-1] - settings["settling_hold_s"] + 1e-9
    dt = np.diff(t, prepend=t[0])
    sigma = y["sigma_vmin"]
    ker = float(y["fuel_kerosene"][0] - y["fuel_kerosene"][-1])
    h2 = float(y["fuel_h2"][0] - y["fuel_h2"][-1])
    return {
        "speed_ratio_min": float(r[i_min]), "speed_ratio_min_time_s": float(t[i_min]),
        "speed_ratio_final": float(r[-1]),
        "altitude_ratio_max": float(np.max(h) / hf),
        "max_altitude_m": float(np.max(h)), "final_altitude_m": float(h[-1]),
        "final_speed_mps": float(v[-1]),
        "settling_time_s": t_settle if settled else math.nan, "settled": bool(settled),
        "fuel_kerosene_kg": ker, "fuel_h2_kg": h2, "fuel_kg": ker + h2,
        "protection_time_s": float(np.sum(dt[sigma > settings["protection_threshold"]])),
        "sigma_vmin_max": float(np.max(sigma)),
    }


_RUNNERS = {}  # (dataset, table folders) -> Runner, one per process
_LOCK = threading.Lock()  # a Runner's buffers are not thread-safe (threaded Dask workers)


def runner(dataset=None, envelope_folder=None, gains_folder=None):
    """This process's :class:`Runner` of ``dataset`` and the table folders (built at the
    first call)."""
    key = (dataset, envelope_folder, gains_folder)
    with _LOCK:
        if key not in _RUNNERS:
            _RUNNERS[key] = Runner(*key)
        return _RUNNERS[key]


def run_one(setup, sample):
    """Execute one sample in this process (the task every executor runs); returns its
    record."""
    r = runner(setup.dataset, setup.envelope_folder, setup.gains_folder)
    with _LOCK:
        return r.run(setup, sample)


def run_setup(campaign, controller, dataset=None):
    """The :class:`RunSetup` of ``campaign`` flown with ``controller`` (array in
    ``CONTROLLER`` order) on ``dataset`` (None: the bundled one)."""
    return RunSetup(dataset=None if dataset is None else str(dataset),
                    controller=tuple(float(v) for v in controller),
                    initial_speed_ratio=campaign.initial_speed_ratio,
                    output_step_s=campaign.output_step_s,
                    observe=tuple(sorted(campaign.observe.items())))


# -- records -------------------------------------------------------------------------------
def read_records(path):
    """The records of a ``runs.jsonl`` file (complete, well-formed lines only: see
    :func:`scan_records`; the first record of an index wins). Returns a list sorted by run
    index; [] when the file does not exist."""
    return scan_records(path)[0]


def scan_records(path):
    """``(records, dropped)`` of a ``runs.jsonl`` file: the well-formed run records
    (:func:`record_problem`), sorted by run index, and how many complete lines were not one
    (:func:`hera_sym.campaigns.records.scan_records`)."""
    return record_files.scan_records(path, record_problem)


def record_problem(rec):
    """Why ``rec`` (a decoded ``runs.jsonl`` line) is not a well-formed run record, or None:
    an object with an ``index`` in [0, MAX_RUNS), a ``sample`` object of numbers, and either
    an ``error`` text or ``observables``, an object of numbers, booleans and nulls holding at
    least the Table 3 observables as numbers."""
    if not isinstance(rec, dict):
        return "not a JSON object"
    i = rec.get("index")
    if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < MAX_RUNS:
        return f"index {i!r} is not a run index"
    sample = rec.get("sample")
    if not isinstance(sample, dict) or not all(_is_number(v) for v in sample.values()):
        return "sample is not an object of numbers"
    err = rec.get("error")
    if err:
        return None if isinstance(err, str) else "error is not text"
    obs = rec.get("observables")
    if not isinstance(obs, dict) or not all(v is None or isinstance(v, bool) or _is_number(v)
                                            for v in obs.values()):
        return "observables is not an object of numbers"
    if not all(_is_number(obs.get(k)) for k in OBSERVED):
        return f"observables lack one of {', '.join(OBSERVED)}"
    return None


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


# -- executors ---------------------------------------------------------------------------
@dataclass(frozen=True)
class CampaignJob:
    """The Monte Carlo as a job of :mod:`hera_sym.campaigns.execution` (small, picklable)."""

    setup: RunSetup
    preload = ("hera_sym.campaigns.montecarlo",)
    key = "mc"

    def prepare(self):
        runner(self.setup.dataset, self.setup.envelope_folder, self.setup.gains_folder)

    def run(self, sample):
        return run_one(self.setup, sample)


def execute(setup, samples, on_record, workers=None, scheduler=None, count=None):
    """Run ``samples`` and call ``on_record(record)`` as each finishes (in completion order);
    see :func:`hera_sym.campaigns.execution.execute` (a generator of samples is drawn one
    sample at a time; ``scheduler``: a Dask address; ``workers``: local processes, 1 in this
    process)."""
    run_tasks(CampaignJob(setup), samples, on_record, workers=workers, scheduler=scheduler,
              count=count)


# -- statistics ----------------------------------------------------------------------------
def describe(values, percentile=PERCENTILE):
    """Mean, standard deviation (ddof = 1), the ``percentile``-th percentile (numpy's linear
    interpolation), minimum and maximum of ``values``, and their count ``n``; NaN for an
    empty sample (std: fewer than two values)."""
    x = np.asarray(values, float)
    n = int(x.size)
    if n == 0:
        return {"mean": math.nan, "std": math.nan, "p1": math.nan, "min": math.nan,
                "max": math.nan, "n": 0}
    return {"mean": float(np.mean(x)), "std": float(np.std(x, ddof=1)) if n > 1 else math.nan,
            "p1": float(np.percentile(x, percentile)), "min": float(np.min(x)),
            "max": float(np.max(x)), "n": n}


def sample_size(values, mean_error=MEAN_ERROR, confidence=CONFIDENCE, percentile=PERCENTILE,
                percentile_error=PERCENTILE_ERROR):
    """The sample size of Sect. 5 from a pilot sample ``values``.

    Mean: n = (z s / E)^2 with s the pilot's standard deviation, E = ``mean_error`` (absolute,
    in the unit of the values: 0.002 is 0.2 % of V_S for V/V_S) and z the two-sided normal
    quantile of ``confidence``. First percentile: n = z^2 p (1 - p) / E_p^2 with p =
    ``percentile`` / 100 and E_p = ``percentile_error`` (the estimated percentile lies
    between the p - E_p and p + E_p quantiles at that confidence; distribution-free).

    Returns
    -------
    dict: ``pilot_runs``, ``std``, ``z``, ``runs_for_mean``, ``runs_for_percentile``,
    ``required_runs`` (the larger).
    """
    from scipy.stats import norm  # heavy import: scipy

    x = np.asarray(values, float)
    z = float(norm.ppf(0.5 + confidence / 2.0))
    s = float(np.std(x, ddof=1)) if x.size > 1 else math.nan
    p = percentile / 100.0
    n_mean = math.ceil((z * s / mean_error) ** 2) if math.isfinite(s) else None
    n_pct = math.ceil(z * z * p * (1.0 - p) / percentile_error ** 2)
    return {"pilot_runs": int(x.size), "std": s, "z": z, "mean_error": mean_error,
            "percentile_error": percentile_error, "runs_for_mean": n_mean,
            "runs_for_percentile": n_pct,
            "required_runs": max(n_mean or 0, n_pct)}


def running_statistics(values, percentile=PERCENTILE, confidence=CONFIDENCE):
    """Progressive statistics of ``values`` in run order (Fig. 18).

    Returns
    -------
    dict of arrays over n = 1..N: ``n``, ``mean``, ``std`` (ddof = 1; NaN at n = 1),
    ``half_width`` (z std / sqrt(n), the half width of the confidence interval of the mean)
    and ``p1`` (the running ``percentile``-th percentile).
    """
    from scipy.stats import norm  # heavy import: scipy

    x = np.asarray(values, float)
    n = np.arange(1, x.size + 1, dtype=float)
    mean = np.cumsum(x) / n
    ref = x.mean() if x.size else 0.0
    d = x - ref
    s1, s2 = np.cumsum(d), np.cumsum(d * d)
    with np.errstate(invalid="ignore", divide="ignore"):
        var = (s2 - s1 * s1 / n) / (n - 1.0)
    std = np.sqrt(np.maximum(var, 0.0))
    std[:1] = np.nan
    z = float(norm.ppf(0.5 + confidence / 2.0))
    p1 = np.array([np.percentile(x[:k], percentile) for k in range(1, x.size + 1)])
    return {"n": n.astype(int), "mean": mean, "std": std, "half_width": z * std / np.sqrt(n),
            "p1": p1}


def observed_arrays(records):
    """Arrays of the finished runs' observables, in run-index order: ``index`` and every
    observable key of the records (NaN where missing)."""
    ok = [r for r in sorted(records, key=lambda r: r["index"]) if not r.get("error")]
    keys = list(ok[0]["observables"]) if ok else list(OBSERVED)
    out = {"index": np.array([r["index"] for r in ok], int)}
    for k in keys:
        out[k] = np.array([np.nan if r["observables"].get(k) is None else
                           float(r["observables"][k]) for r in ok], float)
    return out


def campaign_statistics(records, campaign):
    """Table 3 and more from the records (finished runs only; failures counted and listed).

    Returns
    -------
    dict with ``campaign``, ``runs`` (recorded), ``finished``, ``failed``, ``unsettled``,
    ``below_stall`` (runs with (V/V_S)_min < 1), ``seed``, for each of
    ``speed_ratio_min``, ``speed_ratio_final``, ``altitude_ratio_max``, ``settling_time_s``
    (settled runs), ``fuel_kg`` and ``protection_time_s`` the object {mean, std, p1, min, max,
    n}, ``reference`` (the campaign's published values), ``sample_size`` (this campaign as
    the pilot, for each ratio and overall), ``failures`` [{index, error}], ``extended`` (runs
    continued past their planned end to settle) and ``unsettled_runs`` [{index, h_final_m,
    final_altitude_m, duration_s}] (still not settled when the extension ran out: their final
    ratios are where they stopped, not where they would settle).
    """
    records = sorted(records, key=lambda r: r["index"])
    arr = observed_arrays(records)
    failures = [{"index": r["index"], "error": r["error"]} for r in records if r.get("error")]
    out = {"campaign": campaign.name, "runs": len(records), "finished": int(arr["index"].size),
           "failed": len(failures), "seed": campaign.seed}
    settled = arr.get("settled", np.zeros(0))
    out["unsettled"] = int(np.sum(settled == 0.0))
    out["below_stall"] = int(np.sum(arr["speed_ratio_min"] < 1.0)) if arr["index"].size else 0
    for k in OBSERVED:
        out[k] = describe(arr[k]) if k in arr else describe([])
    for k in OTHER_OBSERVED:
        v = arr.get(k, np.zeros(0))
        out[k] = describe(v[np.isfinite(v)])
    sizes = {k: sample_size(arr[k]) for k in ("speed_ratio_min", "speed_ratio_final")
             if k in arr}
    out["sample_size"] = {
        **sizes, "required_runs": max([s["required_runs"] for s in sizes.values()] or [0])}
    out["reference"] = campaign.reference
    out["failures"] = failures
    out["extended"] = int(np.sum(arr.get("extended_s", np.zeros(0)) > 0.0))
    out["unsettled_runs"] = [
        {"index": r["index"], "h_final_m": r["sample"]["h_final_m"],
         "final_altitude_m": r["observables"].get("final_altitude_m"),
         "duration_s": r["sample"]["duration_s"] + r["observables"].get("extended_s", 0.0)}
        for r in records if not r.get("error") and r["observables"].get("settled") is False]
    return out


# -- the campaign --------------------------------------------------------------------------
@dataclass
class CampaignResult:
    """A finished campaign.

    Attributes
    ----------
    statistics : dict (:func:`campaign_statistics` plus ``wall_time_s``, ``executed``,
        ``workers``, ``executor``, ``out``, ``files``)
    records : list of dict, sorted by run index
    out : the output folder
    """

    statistics: dict
    records: list
    out: Path

    def arrays(self):
        """:func:`observed_arrays` of the records."""
        return observed_arrays(self.records)


def fingerprint(campaign, controller, dataset):
    """Identity of a campaign's samples and observables (hex digest): its definition, the
    controller and the dataset folder by its path and by the contents of the tables the
    closed loop flies (its TOML and CSV files and its gains', so that a resume after a table
    changed in place is refused, not mixed), and whether the closed loop runs compiled
    (:func:`hera_sym.core.jit.jit_enabled`: a resume with ``HERA_JIT=0`` would mix records of
    two integrators)."""
    root = Path(dataset)
    data = hashlib.sha256()
    for path in sorted([*root.glob("*.toml"), *root.glob("*.csv"), *root.glob("gains/*.csv")]):
        data.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    ident = {"campaign": campaign.definition(), "dataset": str(dataset),
             "data": data.hexdigest(), "compiled": jit_enabled(),
             "controller": {n: float(v) for n, v in zip(CONTROLLER.names, controller,
                                                         strict=True)}}
    return hashlib.sha256(json.dumps(json_safe(ident), sort_keys=True).encode()).hexdigest()


def carried(ac, sample, p):
    """True when the aircraft ``ac`` with the design parameters ``p`` (``PARAMS``) can carry
    the ``sample``'s mass: its fuel (the mass less the zero-fuel mass) not negative and, split
    by the sample's hydrogen share, within both tanks."""
    fuel = sample["mass_kg"] - float(PARAMS.unpack(p)["zero_fuel_mass"])
    h2 = fuel * sample["hydrogen_share"]
    return fuel >= 0.0 and ac.over_capacity(fuel - h2, h2) is None


def check_campaign(campaign, ac, controller):
    """Refuse a campaign whose ranges leave the aircraft's or the controller's limits (one
    line naming the campaign file and the key)."""

    where = campaign.path or campaign.name
    lo, hi = campaign.sample["mass_kg"].bounds()
    m0 = ac.zero_fuel_mass
    if lo < m0 or hi > ac.mtom:
        raise DataError(f"{where}: [sample.mass_kg]: [{lo:.10g}, {hi:.10g}] kg leaves the "
                        f"aircraft's [{m0:.10g}, {ac.mtom:.10g}] kg (zero-fuel mass to MTOM)")
    # the heaviest sample's fuel (its mass less the zero-fuel mass) in the tanks, at the
    # campaign's extreme hydrogen shares
    s_lo, s_hi = campaign.sample["hydrogen_share"].bounds()
    for ker, h2 in (((hi - m0) * (1.0 - s_lo), 0.0), (0.0, (hi - m0) * s_hi)):
        over = ac.over_capacity(ker, h2)
        if over:
            fuel, load, cap = over
            raise DataError(f"{where}: [sample.mass_kg]: up to {hi:.10g} kg on a zero-fuel "
                            f"mass of {m0:.10g} kg needs {load:.0f} kg of {fuel} (hydrogen "
                            f"share {s_lo if fuel == 'kerosene' else s_hi:g}), more than the "
                            f"tank holds ({cap:g} kg)")
    floor = CONTROLLER.view(controller).min_altitude
    lo_f = campaign.sample["h_final_m"].bounds()[0]
    if lo_f <= 0.0:  # the observed altitude ratio is max(h) / h_final
        raise DataError(f"{where}: [sample.h_final_m]: low {lo_f:g} m: the altitude ratio "
                        "max(h) / h_final needs a final altitude above 0 m")
    if lo_f < floor:
        raise DataError(f"{where}: [sample.h_final_m]: low {lo_f:g} m is below the controller's "
                        f"altitude floor min_altitude = {floor:g} m (never followed)")
    alt_lo, alt_hi = ac.dataset.tables["thrust"].ranges[2]
    env_lo, env_hi = es.altitude_range(ac.dataset.path)  # the protection's own tables
    for key in ("h_0_m", "h_final_m"):
        a, b = campaign.sample[key].bounds()
        if a < alt_lo or b > alt_hi:
            raise DataError(f"{where}: [sample.{key}]: [{a:g}, {b:g}] m leaves the propulsion "
                            f"data [{alt_lo:g}, {alt_hi:g}] m")
        if a < env_lo or b > env_hi:
            raise DataError(f"{where}: [sample.{key}]: [{a:g}, {b:g}] m leaves the envelope "
                            f"tables' altitudes [{env_lo:g}, {env_hi:g}] m (a run there stops "
                            "outside the data)")


def run_campaign(campaign, out, workers=None, scheduler=None, resume=False, dataset=None,
                 progress=None):
    """Run (or resume) a campaign into the folder ``out``.

    Parameters
    ----------
    campaign : :class:`hera_sym.campaigns.definition.Campaign`
    out : output folder (created); holds ``runs.jsonl``, ``campaign.json``,
        ``statistics.json``, ``runs.csv``
    workers : local worker processes (default: the cores; 1: in this process)
    scheduler : Dask scheduler address (``tcp://host:port``) instead of the local pool
    resume : continue the records in ``out`` (same campaign definition, any ``runs``);
        without it ``out`` must not hold records yet
    dataset : dataset folder (default: the bundled one)
    progress : optional callable ``progress(done, total)`` after each recorded run

    Returns
    -------
    :class:`CampaignResult`
    """

    t0 = time.perf_counter()
    ac = Aircraft.load(dataset)
    controller = load_controller(ac.dataset.path, campaign.controller)
    check_campaign(campaign, ac, controller)
    out = Path(out)
    # the campaign's own folder: new, empty, or one its manifest says a campaign wrote (a
    # user's runs.csv there was overwritten, the current folder taken)
    check_output_folder(out, OWNER, f"--out {out}")
    out.mkdir(parents=True, exist_ok=True)
    with folder_lock(out, "campaign", "--out"):  # two campaigns never mix their records
        write_manifest(out, OWNER, CAMPAIGN_OUTPUTS)
        stats, records = _run_locked(campaign, out, ac, controller, workers, scheduler,
                                     resume, dataset, progress, t0)
    return CampaignResult(stats, records, out)


def _run_locked(campaign, out, ac, controller, workers, scheduler, resume, dataset,
                progress, t0):
    """The body of :func:`run_campaign`, with ``out`` locked; returns (statistics,
    records)."""
    rec_path, meta_path = out / RECORDS_FILE, out / CAMPAIGN_FILE
    fp = fingerprint(campaign, controller, ac.dataset.path)
    try:
        existing, dropped = record_files.open_records(
            out, RECORDS_FILE, CAMPAIGN_FILE, fp, resume, record_problem, "campaign")
    except record_files.RecordsError as err:
        raise CampaignError(str(err)) from None
    meta = {"fingerprint": fp, "runs": campaign.runs, "definition": campaign.definition(),
            "campaign_file": str(campaign.path) if campaign.path else None,
            "controller_file": str(campaign.controller) if campaign.controller else None,
            # the values flown (the dataset's defaults with the file's), SI: the folder says
            # what flew its runs without the files it was made from
            "controller": {n: float(v) for n, v in zip(CONTROLLER.names, controller,
                                                       strict=True)},
            "dataset": str(ac.dataset.path), "compiled": jit_enabled()}
    write_text_whole(meta_path, json.dumps(json_safe(meta), indent=2) + "\n")
    done = {r["index"] for r in existing}
    pending = [i for i in range(campaign.runs) if i not in done]
    setup = run_setup(campaign, controller, dataset)
    count = [sum(1 for i in done if i < campaign.runs)]
    if progress:
        progress(count[0], campaign.runs)

    if pending:  # the summaries of the records so far go first: a run stopped before its end
        # (Ctrl-C, a kill) leaves its records and no statistics, table or figures of fewer runs
        for name in (STATISTICS_FILE, TABLE_FILE, *FIGURE_FILES.values()):
            (out / name).unlink(missing_ok=True)
    with record_files.RecordWriter(rec_path) as writer:
        def on_record(rec):
            writer.append(rec)
            count[0] += 1
            if progress:
                progress(count[0], campaign.runs)

        execute(setup, (draw_sample(campaign, i) for i in pending), on_record,
                workers=workers, scheduler=scheduler, count=len(pending))
    records = [r for r in read_records(rec_path) if r["index"] < campaign.runs]
    stats = campaign_statistics(records, campaign)
    missing = campaign.runs - len(records)
    if missing:
        raise WorkersLost(f"{missing} runs have no record in {rec_path}; rerun with --resume")
    stats["executed"] = len(pending)
    stats["dropped_records"] = dropped  # malformed lines of runs.jsonl; their runs ran again
    stats["executor"] = "dask" if scheduler else ("local" if (workers or default_workers()) > 1
                                                  else "in-process")
    stats["workers"] = None if scheduler else (workers or default_workers())
    stats["wall_time_s"] = time.perf_counter() - t0
    stats["out"] = str(out)
    for name in FIGURE_FILES.values():  # an earlier set's figures: drawn again with --plot
        (out / name).unlink(missing_ok=True)
    write_text_whole(out / STATISTICS_FILE, json.dumps(json_safe(stats), indent=2) + "\n")
    write_text_whole(out / TABLE_FILE, records_csv(records))
    stats["files"] = [str(out / n) for n in (RECORDS_FILE, CAMPAIGN_FILE, STATISTICS_FILE,
                                              TABLE_FILE)]
    return stats, records


def records_csv(records):
    """Every record as one CSV row (header ``name [unit]``), sorted by run index."""
    cols = [("index", "-", None), ("h_0_m", "m", "sample"), ("h_final_m", "m", "sample"),
            ("speed_ratio_final_cmd", "-", "sample"), ("mass_kg", "kg", "sample"),
            ("hydrogen_share", "-", "sample"), ("duration_s", "s", "sample"),
            ("V_0_mps", "m/s", "commands"), ("V_final_mps", "m/s", "commands"),
            ("V_S_0_mps", "m/s", "commands"), ("V_S_final_mps", "m/s", "commands"),
            ("speed_ratio_min", "-", "observables"),
            ("speed_ratio_final", "-", "observables"),
            ("altitude_ratio_max", "-", "observables"),
            ("settling_time_s", "s", "observables"), ("fuel_kg", "kg", "observables"),
            ("protection_time_s", "s", "observables"),
            ("sigma_vmin_max", "-", "observables"), ("error", "-", None)]
    names = {"speed_ratio_final_cmd": "speed_ratio_final"}
    strip = {"m", "s", "kg", "mps"}

    def head(n, u):
        base = n
        for suf in ("_mps", "_m", "_kg", "_s"):
            if n.endswith(suf) and suf[1:] in strip:
                base = n[: -len(suf)]
                break
        return f"{base} [{u}]"

    lines = [",".join(head(n, u) for n, u, _ in cols)]
    for r in sorted(records, key=lambda r: r["index"]):
        row = []
        for n, _, part in cols:
            v = r.get(n) if part is None else (r.get(part) or {}).get(names.get(n, n))
            if n == "error":
                row.append('"' + str(v or "").replace('"', "'") + '"')
            else:
                row.append("" if v is None else repr(v))
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"
