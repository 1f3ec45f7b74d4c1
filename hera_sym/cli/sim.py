"""``hera-sym sim``: closed-loop TECS simulation of a scenario."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hera_sym.cli.common import check_file_flag, check_writable, reader_gone
from hera_sym.core.errors import HeraError
from hera_sym.core.outputs import MANIFEST, check_output_folder, staged_folder
from hera_sym.model.data import json_safe
from hera_sym.model.plant import Aircraft
from hera_sym.plots.scenario import scenario_figures
from hera_sym.sim.scenarios import load_scenario
from hera_sym.sim.simulator import simulator

SIM_DIR = "hera_sim"  # default output folder under the current directory: ./hera_sim/<name>
OWNER = "hera-sym sim"  # the command its output folders name in their manifest


def _sim_args(sp):
    sp.add_argument("scenario", help="a shipped scenario name (decoupling-speed, "
                    "decoupling-altitude, climb-stall-protection, climb-max-roc, descent, "
                    "mission) or a scenario .toml file")
    sp.add_argument("--out", default=None, metavar="DIR",
                    help=f"folder for the time histories (CSV), the summary (JSON) and the "
                         f"plots (default ./{SIM_DIR}/<scenario>); written whole or not at all")
    sp.add_argument("--controller", default=None, metavar="FILE",
                    help="TOML file overriding controller parameters (see the dataset's "
                         "controller.toml)")
    sp.add_argument("--plot", action="store_true",
                    help="also draw the paper's figure layouts (PNG) into the output folder")
    sp.add_argument("--poles", action="store_true",
                    help="print the closed-loop poles at the initial trim")


def _sim_run(args):
    scenario = load_scenario(args.scenario)  # its name is a plain file name (checked there)
    out_dir = Path(args.out) if args.out else Path(SIM_DIR) / scenario.name
    check_output_folder(out_dir, OWNER, f"--out {out_dir}")
    check_writable(out_dir.absolute().parent, f"--out {out_dir}")
    check_file_flag("--controller", args.controller, "controller file")
    ac = Aircraft.load(args.dataset)
    sim = simulator(ac)
    c = sim.controller(args.controller)
    res = sim.run(scenario, c)
    out = res.summary()
    if args.poles:
        lam = sim.cl.poles(res.x[0], res.setpoints[0], c)
        lam = lam[np.argsort(-lam.real)]
        out["poles"] = [{"real": float(z.real), "imag": float(z.imag)} for z in lam]
    with staged_folder(out_dir, OWNER, f"--out {out_dir}") as tmp:
        res.write_csv(tmp / "timeseries.csv")
        (tmp / "summary.json").write_text(json.dumps(json_safe(out), indent=2) + "\n")
        if args.plot:
            scenario_figures(ac, res, tmp)
    out["files"] = sorted(str(out_dir / f.name) for f in out_dir.iterdir()
                          if f.name != MANIFEST)
    if res.error:
        if args.json:
            try:
                print(json.dumps(json_safe(out), indent=2, allow_nan=False, default=str),
                      flush=True)
            except BrokenPipeError:  # the reader left: the failure is still said, exit 2
                reader_gone()
        raise SimulationFailed(f"{res.error} (results up to then in {out_dir})")
    if args.json:
        return out
    lines = [f"{scenario.name}: {scenario.description}",
             f"  {out['duration_s']:.0f} s simulated in {out['wall_time_s']:.2f} s, range "
             f"{out['range_km']:.1f} km, fuel {out['fuel_kerosene_kg']:.1f} kg kerosene + "
             f"{out['fuel_h2_kg']:.2f} kg H2",
             f"  altitude {out['min_altitude_m']:.1f} to {out['max_altitude_m']:.1f} m, final "
             f"{out['final_altitude_m']:.1f} m at {out['final_speed_mps']:.2f} m/s",
             f"  min V/V_S {out['min_speed_ratio_stall']:.3f}, theta {out['min_theta_deg']:.2f}"
             f" to {out['max_theta_deg']:.2f} deg, hybridization {out['hybridization_mean']:.3f}"
             " (thrust not saturated)",
             f"  SoECP {out['soecp_time_s']:.0f} s, PoECP {out['poecp_time_s']:.0f} s, "
             f"non-smooth operations in the closed loop: {out['nonsmooth_ops']}"]
    lines += [f"  note: {n}" for n in out["notes"]]
    if args.poles:
        lines.append("  closed-loop poles at the initial trim [1/s]: " + ", ".join(
            f"{p['real']:.4g}{p['imag']:+.4g}j" for p in out["poles"]))
    lines.append(f"  wrote {len(out['files'])} files to {out_dir}")
    return "\n".join(lines)


class SimulationFailed(HeraError):
    """A simulation stopped early (the results up to then are written)."""


COMMAND = ("closed-loop TECS simulation of a scenario", _sim_args, _sim_run)
