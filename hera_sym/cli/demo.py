"""``make demo``: the main job on the bundled dataset.

Trims and linearizes the aircraft at a few operating points (printing the trim and the
short-period and phugoid modes), solves the level-flight envelope, flies the paper's reference
mission (Sect. 4.5, Table 2) in closed loop with the TECS, regenerates nothing in ``tables/``,
and writes the figures to ``out/``: trim curves, the (V, h) envelope, the mission in the
paper's figure layouts and its trajectory on the envelope (Fig. 16).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from hera_sym.analysis.envelope import envelope
from hera_sym.analysis.linearize import matrices, modes
from hera_sym.analysis.trim import trim
from hera_sym.model.plant import Aircraft
from hera_sym.plots.envelope import envelope_figure, trim_curves_figure
from hera_sym.plots.scenario import scenario_figures
from hera_sym.sim.scenarios import load_scenario
from hera_sym.sim.simulator import simulator

POINTS = [(80.0, 0.0), (100.0, 1500.0), (110.0, 3000.0), (140.0, 6000.0), (120.0, 8000.0)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out"))
    ap.add_argument("--mass", type=float, default=None,
                    help="mass [kg] (default: the dataset's default mass)")
    args = ap.parse_args(argv)
    ac = Aircraft.load()
    if args.mass is None:
        args.mass = ac.default_mass()
    print(f"UERA-class hybrid-electric aircraft, dataset {ac.dataset.path}")
    print(f"{'V':>6} {'h':>6} {'alpha':>6} {'elev':>6} {'thr':>5} {'Phi':>5} {'T':>7} "
          f"{'ker':>6} {'H2':>5} {'SP wn':>6} {'SP zeta':>7} {'Ph T':>6} {'Ph zeta':>7}")
    print(f"{'[m/s]':>6} {'[m]':>6} {'[deg]':>6} {'[deg]':>6} {'[-]':>5} {'[-]':>5} "
          f"{'[kN]':>7} {'[kg/h]':>6} {'[kg/h]':>5} {'[r/s]':>6} {'[-]':>7} {'[s]':>6} "
          f"{'[-]':>7}")
    for v, h in POINTS:
        print(trim_row(ac, v, h, args.mass))
    env = envelope(ac, args.mass)
    print(envelope_line(env))
    args.out.mkdir(parents=True, exist_ok=True)
    f1 = args.out / "trim_curves.png"
    trim_curves_figure(ac, np.arange(60.0, 180.0, 2.0), [0.0, 3000.0, 6000.0, 8000.0],
                       args.mass, f1)
    f2 = args.out / "envelope.png"
    envelope_figure(ac, env, f2)
    files = [f1, f2, f2.with_suffix(".svg")]
    files += _mission(ac, env, args.out)
    for f in files:
        print(f"wrote {f}")
    return 0


def trim_row(ac, v, h, mass):
    """The demo's trim-table row at speed ``v`` [m/s], altitude ``h`` [m], ``mass`` [kg]."""
    op = trim(ac, speed=v, altitude=h, mass=mass)
    sp, ph = modes(matrices(ac, op.x, op.u, op.p)[0])
    o = op.outputs
    return (f"{v:6.0f} {h:6.0f} {math.degrees(op.alpha):6.2f} {math.degrees(op.elevator):6.2f} "
            f"{op.throttle:5.3f} {o['Phi']:5.3f} {o['thrust'] / 1e3:7.2f} "
            f"{o['mdot_ker'] * 3600:6.1f} {o['mdot_h2'] * 3600:5.1f} {sp.wn_radps:6.3f} "
            f"{sp.zeta:7.3f} {ph.period_s:6.1f} {ph.zeta:7.3f}")


def envelope_line(env):
    """The demo's envelope line (:func:`hera_sym.analysis.envelope.envelope` result)."""
    return (f"stall speed at sea level {env.stall_speed[0]:.1f} m/s, best climb speed "
            f"{env.best_climb_speed[0]:.1f} m/s ({env.max_roc[0]:.1f} m/s), service ceiling "
            f"{env.service_ceiling.value:.0f} m, absolute ceiling "
            f"{env.absolute_ceiling.value:.0f} m")


def mission_line(s):
    """The demo's mission line from a run's summary (:meth:`SimulationResult.summary`)."""
    return (f"mission (Table 2): {s['duration_s']:.0f} s, {s['range_km']:.0f} km, "
            f"{s['fuel_kerosene_kg']:.0f} kg kerosene + {s['fuel_h2_kg']:.1f} kg H2, "
            f"hybridization {s['hybridization_mean']:.3f} (thrust not saturated), min V/V_S "
            f"{s['min_speed_ratio_stall']:.2f}, SoECP {s['soecp_time_s']:.0f} s, PoECP "
            f"{s['poecp_time_s']:.0f} s, {s['nonsmooth_ops']} non-smooth operations")


def _mission(ac, env, out):
    """Fly the reference mission, print its summary, write its figures (list of paths)."""
    sim = simulator(ac)
    c = sim.controller()
    res = sim.run(load_scenario("mission"), c)
    print(mission_line(res.summary()))
    if res.error:
        print(f"mission stopped early: {res.error}")
    path = out / "mission.csv"
    res.write_csv(path)
    return [path] + [Path(p) for p in scenario_figures(ac, res, out, env=env)]


if __name__ == "__main__":
    raise SystemExit(main())
