"""``hera-sym optimize``: the least-fuel (or CO2, cost, time) mission on the same model, with the
deck's power split and with a free split, and the optimum flown by the TECS."""

from __future__ import annotations

import json
from pathlib import Path

from hera_sym.cli.common import check_writable
from hera_sym.core.outputs import MANIFEST, check_output_folder, staged_folder
from hera_sym.model.data import json_safe
from hera_sym.model.plant import Aircraft
from hera_sym.optimize.mission_report import optimize_mission, write_outputs
from hera_sym.optimize.missions import OBJECTIVES, load_mission, shipped_missions
from hera_sym.plots.mission import mission_figures

OPT_DIR = "hera_optimize"  # default output folder under the current directory
OWNER = "hera-sym optimize"


def _args(sp):
    sp.add_argument("mission", nargs="?", default=None,
                    help=f"a shipped mission ({', '.join(shipped_missions())}; default "
                         "table2) or a mission .toml file")
    sp.add_argument("--objective", default=None,
                    help=f"override the mission's objective: {', '.join(OBJECTIVES)}")
    sp.add_argument("--out", default=None, metavar="DIR",
                    help=f"folder for the trajectories (CSV), the scenario that flies the "
                         f"optimum, the summary (JSON) and the plots (default ./{OPT_DIR}/"
                         "<mission>, or <mission>-<objective> with --objective); written "
                         "whole or not at all")
    sp.add_argument("--plot", action="store_true", help="also draw the figures (PNG)")


def default_out(mission, own_objective):
    """The default output folder of ``mission``: ``./hera_optimize/<mission>`` for its own
    objective (``own_objective``), ``<mission>-<objective>`` for another one (``ci:30`` as
    ``ci30``), so that a run with ``--objective`` does not replace the mission's own."""
    name = mission.name if mission.objective == own_objective else \
        f"{mission.name}-{mission.objective.replace(':', '')}"
    return Path(OPT_DIR) / name


def _run(args):
    mission = load_mission(args.mission)
    own = mission.objective
    if args.objective is not None:
        mission = mission.with_objective(args.objective)
    out_dir = Path(args.out) if args.out else default_out(mission, own)
    check_output_folder(out_dir, OWNER, f"--out {out_dir}")
    check_writable(out_dir.absolute().parent, f"--out {out_dir}")
    ac = Aircraft.load(args.dataset)
    report = optimize_mission(ac, mission)
    out = report.summary
    with staged_folder(out_dir, OWNER, f"--out {out_dir}") as tmp:
        write_outputs(report, tmp)
        if args.plot:
            mission_figures(ac, report, tmp)
        (tmp / "summary.json").write_text(json.dumps(json_safe(out), indent=2) + "\n")
    out["files"] = sorted(str(out_dir / f.name) for f in out_dir.iterdir()
                          if f.name != MANIFEST)
    if args.json:
        return out
    b, d, cl = out["baseline"], out["deck_split"], out["closed_loop"]
    row = "  {:<30} {:>9.1f} {:>8.1f} {:>8.1f} {:>7.0f} {:>7.1f}"
    table2 = [] if b is None else [row.format("Table 2 profile, TECS", b["fuel_kerosene_kg"],
                                              b["fuel_h2_kg"], b["co2_kg"], b["time_s"],
                                              b["range_km"])]
    lines = [f"{mission.name}: {mission.description}",
             f"  objective {mission.objective}; IPOPT: {out['status']} in {out['iterations']} "
             f"iterations, {out['solve_time_s']:.2f} s (deck split {d['iterations']}, "
             f"{d['solve_time_s']:.2f} s)",
             "  {:<30} {:>9} {:>8} {:>8} {:>7} {:>7}".format(
                 "", "kerosene", "H2", "CO2", "time", "range"),
             "  {:<30} {:>9} {:>8} {:>8} {:>7} {:>7}".format("", "kg", "kg", "kg", "s", "km"),
             *table2,
             row.format("optimum, deck split", d["fuel_kerosene_kg"], d["fuel_h2_kg"],
                        d["co2_kg"], d["time_s"], d["range_km"]),
             row.format("optimum, free split", out["fuel_kerosene_kg"], out["fuel_h2_kg"],
                        out["co2_kg"], out["time_s"], out["range_km"]),
             *_saving_lines(mission, out),
             *[f"  the {what} optimum flown by the TECS: fuel {f['difference_pct']:+.2f} % "
               f"of the optimum's over the range, min V/V_S {f['min_speed_ratio_stall']:.2f}, "
               f"theta {f['min_theta_deg']:.1f} to {f['max_theta_deg']:.1f} deg; within "
               "limits: " + ", ".join(f"{k} {'yes' if v else 'NO'}"
                                      for k, v in f["within_limits"].items())
               for what, f in (("free-split", cl), ("deck-split", d["closed_loop"]))],
             f"  wrote {len(out['files'])} files to {out_dir}"]
    return "\n".join(lines)


def _saving_lines(mission, out):
    """What the free split saves: against the deck split, and against the Table 2 profile for
    a mission it flies (otherwise the line saying why it is not compared)."""
    deck = (f"  the free split saves {out['free_split_saving_pct']:.1f} % of the deck split's "
            f"{mission.objective}")
    if out["baseline"] is None:
        return [deck, f"  {out['baseline_note']}"]
    return [f"{deck}, {out['saving_vs_baseline_pct']:.1f} % of the Table 2 profile's"]


COMMAND = ("optimal mission and power split on the same model, flown by the TECS", _args, _run)
