"""``make demo``: the main job on the bundled dataset.

Trims and linearizes the aircraft at a few operating points (printing the trim and the
short-period and phugoid modes), solves the level-flight envelope, regenerates nothing in
``tables/``, and writes the figures to ``out/``: trim curves and the (V, h) envelope.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from hera_sym.envelope import envelope
from hera_sym.linearize import matrices, modes
from hera_sym.plant import Aircraft
from hera_sym.plots import envelope_figure, trim_curves_figure
from hera_sym.trim import trim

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
        op = trim(ac, speed=v, altitude=h, mass=args.mass)
        sp, ph = modes(matrices(ac, op.x, op.u, op.p)[0])
        o = op.outputs
        print(f"{v:6.0f} {h:6.0f} {math.degrees(op.alpha):6.2f} {math.degrees(op.elevator):6.2f} "
              f"{op.throttle:5.3f} {o['Phi']:5.3f} {o['thrust'] / 1e3:7.2f} "
              f"{o['mdot_ker'] * 3600:6.1f} {o['mdot_h2'] * 3600:5.1f} {sp.wn_radps:6.3f} "
              f"{sp.zeta:7.3f} {ph.period_s:6.1f} {ph.zeta:7.3f}")
    env = envelope(ac, args.mass)
    print(f"stall speed at sea level {env.stall_speed[0]:.1f} m/s, best climb speed "
          f"{env.best_climb_speed[0]:.1f} m/s ({env.max_roc[0]:.1f} m/s), service ceiling "
          f"{env.service_ceiling.value:.0f} m, absolute ceiling {env.absolute_ceiling.value:.0f} m")
    args.out.mkdir(parents=True, exist_ok=True)
    f1 = args.out / "trim_curves.png"
    trim_curves_figure(ac, np.arange(60.0, 180.0, 2.0), [0.0, 3000.0, 6000.0, 8000.0],
                       args.mass, f1)
    f2 = args.out / "envelope.png"
    envelope_figure(ac, env, f2)
    for f in (f1, f2, f2.with_suffix(".svg")):
        print(f"wrote {f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
