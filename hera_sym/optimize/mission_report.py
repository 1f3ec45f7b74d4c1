"""``hera-sym optimize`` as a library call: the baseline, both optimal missions, the deck-split
optimum flown by the TECS, and the output folder's files (numeric driver).

:func:`optimize_mission` returns the summary (the command's ``--json`` object, keys in
:data:`SUMMARY_KEYS`) and the objects the files are written from; :func:`write_outputs` writes
them into a folder staged by the caller.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hera_sym.control.closed_loop import closed_loop
from hera_sym.optimize import mission as om
from hera_sym.optimize.mission_model import PATH_CONTROLS, PATH_OUTPUTS, PATH_STATES
from hera_sym.optimize.mission_ocp import mission_nlp

SUMMARY_KEYS = ("mission", "objective", "objective_value", "status", "iterations", "solve_time_s",
                "fuel_kerosene_kg", "fuel_h2_kg", "co2_kg", "time_s", "range_km",
                "cruise_altitude_m", "closed_loop", "baseline", "deck_split", "sensitivities")


@dataclass
class MissionReport:
    """What one ``hera-sym optimize`` computed."""

    mission: object
    summary: dict
    baseline: object  # the TECS-flown Table 2 run (the warm start; compared only when the
    # mission is its flight: summary["baseline"] not None)
    deck: om.MissionSolution
    free: om.MissionSolution
    flown: object  # the free-split optimum flown by the TECS (its split commanded)
    flown_deck: object  # the deck-split optimum flown by the TECS
    scenario: object  # the free-split optimum as a scenario
    scenario_deck: object


def _run_figures(mission, run):
    s = run.summary()
    return {"fuel_kerosene_kg": s["fuel_kerosene_kg"], "fuel_h2_kg": s["fuel_h2_kg"],
            "co2_kg": mission.fuels["co2_per_kerosene"] * s["fuel_kerosene_kg"],
            "time_s": s["duration_s"], "range_km": s["range_km"],
            "cruise_altitude_m": s["max_altitude_m"],
            "min_speed_ratio_stall": s["min_speed_ratio_stall"],
            "objective": om.objective_value(mission, s["fuel_kerosene_kg"], s["fuel_h2_kg"],
                                            s["duration_s"])}


def optimize_mission(ac, mission, envelope_folder=None, gains_folder=None):
    """Solve ``mission`` with the free split (warm-started from the TECS-flown baseline) and
    with the deck's split (warm-started from the free split's optimum), fly both optima with
    the TECS (the free one with its split as the power plant's supervisory command), and
    summarize (a :class:`MissionReport`). The headline figures are the free split's (the
    answer to "the least fuel for this mission"). The baseline's figures and the saving
    against it are given only for a mission the baseline flies
    (:func:`~hera_sym.optimize.mission.baseline_difference`); otherwise they are None and
    ``baseline_note`` says why (the baseline still warm-starts the free split's solve). A fuel
    load the aircraft cannot carry is refused first
    (:func:`~hera_sym.optimize.mission.check_fuel_load`)."""
    om.check_fuel_load(ac, mission)  # before any flight: the tanks and the MTOM
    baseline = om.fly_baseline(ac, envelope_folder, gains_folder)
    differs = om.baseline_difference(mission, baseline)
    free = om.solve(ac, mission, True, run=baseline, envelope_folder=envelope_folder,
                    gains_folder=gains_folder)
    # the deck split's NLP has several local optima (its Phi table switches near idle
    # throttle): from the free split's optimum it finds a better one (344.4 kg against
    # 348.1 kg from the TECS-flown profile on the shipped mission), in 69 iterations not 89
    deck_nlp = mission_nlp(ac, closed_loop(ac, envelope_folder, gains_folder).envelope,
                           mission.intervals, False)
    deck = om.solve(ac, mission, False, x0=om.warm_start_from(deck_nlp, free),
                    j_ref=_run_figures(mission, baseline)["objective"],
                    envelope_folder=envelope_folder, gains_folder=gains_folder)
    flown, closed = om.fly_optimum(ac, mission, free, envelope_folder, gains_folder)
    flown_deck, closed_deck = om.fly_optimum(ac, mission, deck, envelope_folder, gains_folder)
    base = None if differs else _run_figures(mission, baseline)
    figures = free.figures()  # its numeric objective under its own key: "objective" names it
    summary = {"mission": mission.name, "objective": mission.objective,
               "objective_value": figures.pop("objective"),
               **{k: v for k, v in figures.items() if k != "min_speed_ratio_stall"},
               "min_speed_ratio_stall": free.min_speed_ratio_stall,
               "closed_loop": {"split": "free", **closed},
               "baseline": base,
               "baseline_note": None if differs is None else (
                   f"{mission.source or mission.name}: not the Table 2 profile's flight "
                   f"({differs}): no comparison with it"),
               "deck_split": {**deck.figures(), "closed_loop": {"split": "deck", **closed_deck}},
               "free_split_saving_pct": 100.0 * (deck.objective - free.objective)
               / deck.objective,
               "saving_vs_baseline_pct": None if base is None else
               100.0 * (base["objective"] - free.objective) / base["objective"],
               "sensitivities": {"free_split": free.sensitivities,
                                 "deck_split": deck.sensitivities}}
    return MissionReport(mission, summary, baseline, deck, free, flown, flown_deck,
                         om.optimum_scenario(mission, free), om.optimum_scenario(mission, deck))


def comparison_table(summary):
    """The three-way comparison as a Markdown table (the documentation's and the command's): the
    Table 2 profile flown by the TECS with the deck's split, the optimum with the deck's split
    and the optimum with the free split (the first row only when the summary compares the
    mission with the baseline)."""
    rows = [("Table 2 profile, TECS, deck split", summary["baseline"]),
            ("optimum, deck split", summary["deck_split"]),
            ("optimum, free split", summary)]
    rows = [(label, f) for label, f in rows if f is not None]
    lines = ["| flight | kerosene [kg] | H2 [kg] | CO2 [kg] | time [s] | range [km] |",
             "|---|---|---|---|---|---|"]
    for label, f in rows:
        lines.append(f"| {label} | {f['fuel_kerosene_kg']:.1f} | {f['fuel_h2_kg']:.1f} | "
                     f"{f['co2_kg']:.1f} | {f['time_s']:.0f} | {f['range_km']:.1f} |")
    return "\n".join(lines)


def write_trajectory_csv(solution, path):
    """The optimum at its collocation points, one row per point, header ``name [unit]``:
    the time, :data:`PATH_STATES`, the controls flown and :data:`PATH_OUTPUTS` (Phi once)."""
    controls = list(PATH_CONTROLS)[: solution.v.shape[0]]
    outputs = [s for s in PATH_OUTPUTS if s.name not in {c.name for c in controls}]
    header = ["t [s]"] + [f"{s.name} [{s.unit}]" for s in list(PATH_STATES) + controls + outputs]
    rows = np.vstack([solution.tc[None, :], solution.zc, solution.v,
                      np.array([solution.w[s.name] for s in outputs])])
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in rows.T:
            w.writerow([f"{v:.10g}" for v in row])


def scenario_toml(scenario, t, h, v, phi=None):
    """The text of a scenario file that flies a setpoint schedule (the optimum's h(t), V(t)
    and, for the free split, Phi_c(t))."""
    def arr(a, fmt):
        return "[" + ", ".join(fmt.format(x) for x in a) + "]"
    return "\n".join([
        f"# {scenario.description}; hera-sym sim <this file> flies it with the TECS",
        f'name = "{scenario.name}"',
        f'description = "{scenario.description}"',
        f"duration_s = {scenario.duration_s!r}",
        f"output_step_s = {scenario.output_step_s!r}",
        "", "[initial]",
        f"speed_mps = {scenario.speed_mps!r}",
        f"altitude_m = {scenario.altitude_m!r}",
        f"kerosene_kg = {scenario.kerosene_kg!r}",
        f"hydrogen_kg = {scenario.hydrogen_kg!r}",
        "", "[schedule]",
        f"time_s = {arr(t, '{:.6f}')}",
        f"altitude_m = {arr(h, '{:.4f}')}",
        f"speed_mps = {arr(v, '{:.5f}')}"]
        + ([] if phi is None else [f"split = {arr(np.clip(phi, 0.0, 1.0), '{:.6f}')}"]) + [""])


def write_outputs(report, folder):
    """The output folder's data files: ``trajectory.csv`` and ``scenario.toml`` (the
    free-split optimum and the schedule that flies it, its split commanded),
    ``trajectory_deck.csv`` and ``scenario_deck.toml`` (the deck split's); the summary and the
    figures (:mod:`hera_sym.plots.mission`) are the caller's."""
    folder = Path(folder)
    for sol, sc, suffix in ((report.free, report.scenario, ""),
                            (report.deck, report.scenario_deck, "_deck")):
        write_trajectory_csv(sol, folder / f"trajectory{suffix}.csv")
        t, h, v, phi = om.schedule_series(sol, sc.duration_s)
        (folder / f"scenario{suffix}.toml").write_text(scenario_toml(sc, t, h, v, phi))
