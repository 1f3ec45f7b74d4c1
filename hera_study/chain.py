"""One design through the whole chain, consistent with that design (numeric driver).

For a design (its design parameters ``p``, hydrogen share and controller file):

1. **Checks**: the mission's fuel load fits the tanks and the start mass is at most the MTOM.
2. **Envelope** at MTOM (:mod:`hera_sym.analysis.envelope`): V_S at sea level, the service
   ceiling, the best sea-level rate of climb, each with its exact gradient with respect to the
   design variables (the envelope NLP's ``lam_p``).
3. **Tables of the design**: its envelope tables (:func:`write_envelope_tables` with ``p``,
   up to its absolute ceiling at MTOM)
   and its inner-loop gain tables (:func:`hera_gains.grid.design_grid` with ``p``, on the
   chain's grid at the design's default mass), each folder written whole under
   ``tables/<key>/``; ``key`` is a hash of what the tables depend on (the dataset, ``p``, the
   grid), so designs that differ only in the hydrogen share or the controller share them, and
   a resumed study finds the folders finished before the kill.
4. **Closed loop of the design**: the simulator built on those tables (compiled once per
   table set, cached by its C source), flown with the design's ``p`` and controller.
5. **The Table 2 mission flown by the TECS** (the chain's scenario, the design's fuel split).
6. **The optimal mission** (:func:`hera_sym.optimize.mission.solve`, free power split,
   warm-started from step 5's flight) with the exact gradient of its objective (``lam_p`` for
   the design parameters, the bounds' multipliers for the fuel split), then the optimum flown
   by the design's TECS. The optimizer's NLP is the same for every design (built once per
   process; ``p`` is its parameter): its stall-speed constraint scales the dataset's V_S table
   by sqrt(S_0 / S / lift_scale), the design's aerodynamic stall.
7. **The stall-protection campaign** (``campaign_runs`` runs of the chain's campaign, the
   same samples for every design) flown by the design's closed loop.

Every failure (a gain grid that cannot be designed, an infeasible mission, a run error) ends
the chain there and is recorded with its reason; the figures computed before it are kept.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import math
import os
import socket
import time
from dataclasses import dataclass, replace
from pathlib import Path

from threadpoolctl import threadpool_limits

from hera_gains.cli import parse_range
from hera_gains.export import write_all
from hera_gains.grid import design_grid
from hera_study.figures import ENVELOPE
from hera_sym.analysis.envelope import ceilings, solve_boundary
from hera_sym.analysis.envelope_tables import ALTITUDES, write_envelope_tables
from hera_sym.campaigns.definition import load_campaign
from hera_sym.campaigns.montecarlo import (
    Runner,
    campaign_statistics,
    carried,
    draw_sample,
    run_setup,
)
from hera_sym.control import envelope_schedule as es
from hera_sym.control.closed_loop import closed_loop
from hera_sym.control.gain_schedule import RECORDS_FILE as GAIN_RECORDS
from hera_sym.control.gain_schedule import load_gain_schedule
from hera_sym.control.parameters import load_controller
from hera_sym.core.caching import built_once
from hera_sym.core.errors import HeraError
from hera_sym.core.interrupts import raise_pending
from hera_sym.core.outputs import MANIFEST, staged_folder
from hera_sym.model.data import dataset_fingerprint, json_safe
from hera_sym.model.plant import PARAMS, Aircraft
from hera_sym.optimize import mission as om
from hera_sym.optimize.mission_ocp import mission_nlp
from hera_sym.optimize.missions import load_mission
from hera_sym.sim.scenarios import load_scenario
from hera_sym.sim.simulator import simulator

OWNER = "hera-sym study"  # the command that writes a design's envelope tables
# bump when what the tables of a design hold changes: 3, the tables' B-splines are fitted
# exactly (hera_sym.model.tables.bspline_interpolant), which moves the gains by 4e-11
TABLES_VERSION = "3"
# bump when what a design's evaluation computes changes (a study's fingerprint holds it, so
# a resume does not mix records of two): 2, the chain's controller is flown; 3, a campaign
# sample above the design's envelope tables is left out and counted, not flown and failed;
# 4, every run starts on the compiled start (hera_sym.sim.start: the same start to rounding,
# not to the bit); 5, the tables' B-splines fitted exactly (the dataset's gains 4e-11 apart)
EVALUATION_VERSION = "5"
PITCH_GAINS = ("K_thetaP", "K_thetaI", "K_thetaD")
MIN_TABLE_ALTITUDES = 4  # a cubic B-spline table needs four breakpoints


@dataclass(frozen=True)
class StudySetup:
    """What a worker needs besides the design (small and picklable).

    Attributes
    ----------
    dataset : dataset folder (None: the bundled one)
    tables_dir : folder of the designs' tables (``<out>/tables``)
    chain : the study's ``[chain]`` table as sorted (key, value) pairs
    fixed : design parameters held at other values than the dataset's, sorted pairs
    variables : the design variables' names (what the gradients are taken with respect to)
    """

    dataset: str | None
    tables_dir: str
    chain: tuple
    fixed: tuple
    variables: tuple

    @property
    def chain_table(self):
        return dict(self.chain)


def design_point(ac, design, fixed=(), mission=None, controller=""):
    """``(p, hydrogen_share, controller_file)`` of a design dict: the design parameters in
    ``PARAMS`` order (the dataset's, then ``fixed``, then the design's), the hydrogen share
    of the fuel load (default the mission's) and the controller file: the design's own, else
    ``controller`` (the chain's, a resolved path; "" the dataset's)."""
    vals = dict(zip(PARAMS.names, ac.p_default, strict=True))
    fixed = dict(fixed)
    share = None
    for src in (fixed, design):
        for k, v in src.items():
            if k in vals:
                vals[k] = float(v)
            elif k == "hydrogen_share":
                share = float(v)
    if share is None:
        st = mission.start
        share = st["hydrogen_kg"] / (st["kerosene_kg"] + st["hydrogen_kg"])
    return PARAMS.pack(vals), share, str(design.get("controller") or controller or "")


def fuel_load(mission, share):
    """``(kerosene_kg, hydrogen_kg)``: the mission's total fuel load split by ``share``."""
    total = mission.start["kerosene_kg"] + mission.start["hydrogen_kg"]
    return total * (1.0 - share), total * share


def tables_key(dataset, p, chain):
    """What a design's tables depend on, hashed: the dataset's files (``dataset``: its folder,
    None the bundled one), the design parameters and the gain grid (hex, 16 digits)."""
    ident = {"dataset": dataset_fingerprint(dataset),
             "p": [float(v) for v in p], "speeds": chain["gain_speeds_mps"],
             "altitudes": chain["gain_altitudes_m"], "version": TABLES_VERSION}
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:16]


def _complete(folder):
    return (Path(folder) / MANIFEST).is_file()


def design_tables(ac, dataset, p, chain, tables_dir):
    """The design's envelope and gain table folders (made when missing, each written whole)
    and the gain set's summary (``records.json``). Returns ``(envelope_folder, gains_folder,
    summary, made)``; ``made`` False when both were there already. Two processes asking for
    the same tables (designs that differ only in the hydrogen share or the controller) take
    turns on a lock file: the second finds them made."""
    base = Path(tables_dir) / tables_key(dataset, p, chain)
    env, gains = base / "envelope", base / "gains"
    base.parent.mkdir(parents=True, exist_ok=True)
    made = False
    with open(base.with_suffix(".lock"), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not _complete(env):
            # the tables' altitudes up to the design's absolute ceiling at MTOM: above it
            # there is no level flight to tabulate (a low-powered design's ceiling is below
            # the dataset's 10 km top)
            top = ceilings(ac, ac.mtom, p)[1].value
            alts = ALTITUDES[ALTITUDES <= top]
            if alts.size < MIN_TABLE_ALTITUDES:
                raise HeraError(f"the absolute ceiling at MTOM, {top:.0f} m, leaves fewer "
                                f"than {MIN_TABLE_ALTITUDES} altitudes of the envelope tables")
            with staged_folder(env, OWNER) as tmp:
                write_envelope_tables(ac, tmp, p=p, altitudes=alts)
            made = True
        if not _complete(gains):
            speeds = parse_range(chain["gain_speeds_mps"], "[chain] gain_speeds_mps", True,
                                 axis="airspeed")
            alts = parse_range(chain["gain_altitudes_m"], "[chain] gain_altitudes_m",
                               axis="altitude")
            import control  # noqa: F401 -- loaded before the limit (it reaches loaded BLAS)
            import scipy.linalg  # noqa: F401
            import scipy.optimize  # noqa: F401

            # one BLAS thread: the designs of a study run side by side on the cores (two
            # processes each with a two-thread BLAS oversubscribe them, as in hera_gains.grid)
            with threadpool_limits(limits=1, user_api="blas"):
                result = design_grid(speeds, alts, dataset=dataset, jobs=1, params=p,
                                     start=dataset_gains_start(ac))
            write_all(result, gains)
            made = True
    summary = json.loads((gains / GAIN_RECORDS).read_text())["summary"]
    return env, gains, summary, made


@built_once
def dataset_gains_start(ac):
    """Where a design's pitch gains start: the dataset's own gain set at (V [m/s], h [m]) (a
    callable for :func:`hera_gains.grid.design_grid`, its B-splines fitted once per aircraft),
    or None when the dataset has none."""
    folder = Path(ac.dataset.path) / "gains"
    if not (folder / GAIN_RECORDS).is_file():
        return None
    ts = load_gain_schedule(folder)

    def start(speed, altitude):
        return tuple(float(ts(n, speed, altitude)) for n in PITCH_GAINS)

    return start


def envelope_figures(ac, p, variables):
    """The envelope figures at MTOM (:data:`hera_study.figures.ENVELOPE`) and their gradients
    {figure: {variable: d figure / d variable}} with respect to the design's continuous
    ``variables`` (the zero-fuel mass and the hydrogen share do not move a figure at a fixed
    total mass: their derivatives are 0)."""
    m = ac.mtom
    stall = solve_boundary(ac, "stall", m, 0.0, p=p)
    service = ceilings(ac, m, p)[0]
    roc = solve_boundary(ac, "roc", m, 0.0, p=p)
    prop = ac.const["propulsion"]
    per_unit = {"wing_area": ("wing_area_m2", 1.0), "lift_scale": ("lift_scale", 1.0),
                "thermal_power_scale": ("thermal_power_w", prop["thermal_power_sl"]),
                "electric_power_scale": ("electric_power_w", prop["electric_power"])}
    figures, grads = {}, {}
    for name, b in zip(ENVELOPE, (stall, service, roc), strict=True):
        figures[name] = b.value
        g = {}
        for v in variables:
            if v in per_unit:
                key, rated = per_unit[v]
                g[v] = b.sensitivities[key] * rated
            elif v in ("zero_fuel_mass", "hydrogen_share"):
                g[v] = 0.0
        grads[name] = g
    return figures, grads


def mission_gradient(solution, variables, fuel_total):
    """d objective / d each continuous design variable of the optimal mission ``solution``:
    the design parameters' sensitivities, and for the hydrogen share (the total load held)
    ``fuel_total`` x (d/d hydrogen load - d/d kerosene load)."""
    s = solution.sensitivities
    g = {}
    for v in variables:
        if v in PARAMS.names:
            g[v] = s[v]
        elif v == "hydrogen_share":
            g[v] = fuel_total * (s["hydrogen_kg"] - s["kerosene_kg"])
    return g


def prepare(setup):
    """Build what every design of a process shares (a worker's preparation): the aircraft,
    the dataset's closed loop (its envelope is the optimizer's) and the optimizer's
    free-split NLP (``p`` is its parameter)."""
    ac = Aircraft.load(setup.dataset)
    mission = load_mission(setup.chain_table["mission"])
    mission_nlp(ac, closed_loop(ac).envelope, mission.intervals, True)


def evaluate(setup, design):
    """The record of one design (a dict with ``index`` and the variables): ``design``,
    ``parameters`` (PARAMS, SI), ``hydrogen_share``, ``controller``, ``figures``,
    ``gradients`` ({figure: {variable: value}}), ``stage_s`` (wall time per stage), ``error``
    (None, or the first failure's reason, with ``failed_stage``)."""
    t_wall = time.perf_counter()
    chain = setup.chain_table
    ac = Aircraft.load(setup.dataset)
    mission = load_mission(chain["mission"]).with_objective(chain["objective"])
    variables = tuple(v for v in setup.variables if v != "controller")
    spec = {k: v for k, v in design.items() if k != "index"}
    p, share, controller = design_point(ac, spec, setup.fixed, mission, chain["controller"])
    rec = {"index": int(design["index"]), "design": spec,
           "parameters": dict(zip(PARAMS.names, (float(v) for v in p), strict=True)),
           "hydrogen_share": share, "controller": controller, "figures": {},
           "gradients": {}, "stage_s": {}, "error": None, "failed_stage": None}
    stage = "checks"
    t = time.perf_counter()

    def done(name):
        nonlocal t
        rec["stage_s"][name] = time.perf_counter() - t
        t = time.perf_counter()

    try:
        ker, h2 = fuel_load(mission, share)
        problem = om.fuel_load_problem(ac, p, ker, h2)
        if problem:
            raise HeraError(f"the mission's fuel load: {problem[1]}")
        mission = replace(mission, start={**mission.start, "kerosene_kg": ker,
                                          "hydrogen_kg": h2})
        stage = "envelope"
        figs, grads = envelope_figures(ac, p, variables)
        rec["figures"].update(figs)
        rec["gradients"].update(grads)
        done("envelope")
        stage = "tables"
        env, gains, gsum, made = design_tables(ac, setup.dataset, p, chain, setup.tables_dir)
        rec["tables"] = str(env.parent)
        rec["figures"].update({
            "gain_points_designed": gsum["points"]["designed"],
            "gain_min_phase_margin_deg": gsum["min_phase_margin_deg"],
            "gain_min_gain_margin_db": gsum["min_gain_margin_db"]})
        done("tables" if made else "tables_reused")
        stage = "closed loop"
        sim = simulator(ac, str(env), str(gains))
        c = load_controller(ac.dataset.path, controller or None)
        done("build")
        stage = "tecs mission"
        scen = replace(load_scenario(chain["scenario"]), kerosene_kg=ker, hydrogen_kg=h2,
                       mass_kg=None)
        run = sim.run(scen, c, p)
        if run.error:
            raise HeraError(f"the TECS-flown {scen.name} stopped: {run.error}")
        s = run.summary()
        rec["figures"].update({
            "tecs_fuel_kerosene_kg": s["fuel_kerosene_kg"], "tecs_fuel_h2_kg": s["fuel_h2_kg"],
            "tecs_co2_kg": mission.fuels["co2_per_kerosene"] * s["fuel_kerosene_kg"],
            "tecs_min_speed_ratio_stall": s["min_speed_ratio_stall"]})
        done("tecs")
        stage = "optimal mission"
        sol = om.solve(ac, mission, True, p=p, run=run)
        rec["figures"].update({
            "mission_objective": sol.objective, "mission_fuel_kerosene_kg": sol.fuel_kerosene_kg,
            "mission_fuel_h2_kg": sol.fuel_h2_kg, "mission_co2_kg": sol.co2_kg,
            "mission_time_s": sol.time_s})
        rec["gradients"]["mission_objective"] = mission_gradient(sol, variables, ker + h2)
        rec["mission_iterations"] = sol.iterations
        _, closed = om.fly_optimum(ac, mission, sol, str(env), str(gains), p=p, c=c)
        rec["figures"]["mission_closed_loop_difference_pct"] = closed["difference_pct"]
        rec["figures"]["mission_closed_loop_within_limits"] = float(
            all(closed["within_limits"].values()))
        done("mission")
        if chain["campaign_runs"] > 0:
            stage = "campaign"
            rec["figures"].update(campaign_figures(setup.dataset, chain, c, p, env, gains))
            done("campaign")
    except HeraError as err:
        raise_pending()  # an interrupt that CasADi reported as a failure: no record
        rec["error"], rec["failed_stage"] = _first_line(err), stage
    except Exception as err:  # noqa: BLE001 -- a design never stops the study
        raise_pending()
        rec["error"] = f"{type(err).__name__}: {_first_line(err)}"
        rec["failed_stage"] = stage
    rec["wall_time_s"] = time.perf_counter() - t_wall
    rec["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return json_safe(rec)


def campaign_figures(dataset, chain, c, p, env, gains):
    """The stall-protection figures of ``chain["campaign_runs"]`` runs of the chain's campaign
    (its first runs: the same samples for every design) flown in this process by the
    design's closed loop."""
    campaign = load_campaign(chain["campaign"]).with_overrides(runs=chain["campaign_runs"])
    setup = replace(run_setup(campaign, c, dataset), params=tuple(float(v) for v in p),
                    envelope_folder=str(env), gains_folder=str(gains))
    r = Runner(setup.dataset, setup.envelope_folder, setup.gains_folder)
    # a sample whose mass this design cannot carry (below its zero-fuel mass, or more fuel
    # than its tanks hold), or whose altitudes leave its envelope tables (they end at its
    # ceiling: a run there stops at its start outside the data), is left out and counted:
    # it is not a failure of the design's flight
    lo, hi = es.altitude_range(env)
    samples = [draw_sample(campaign, i) for i in range(campaign.runs)]
    flown = [s for s in samples if carried(r.ac, s, p)
             and lo <= s["h_0_m"] <= hi and lo <= s["h_final_m"] <= hi]
    records = [r.run(setup, s) for s in flown]
    stats = campaign_statistics(records, campaign)
    ratio = stats["speed_ratio_min"]
    return {"campaign_speed_ratio_min": ratio["min"] if ratio["n"] else math.nan,
            "campaign_speed_ratio_p1": ratio["p1"] if ratio["n"] else math.nan,
            "campaign_failed_runs": stats["failed"],
            "campaign_uncarried_runs": len(samples) - len(flown)}


def _first_line(err, n=300):
    text = str(err)
    return text.splitlines()[0][:n] if text else type(err).__name__
