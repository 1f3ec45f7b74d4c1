"""Benchmark of ``hera-sym gains``: time per grid point and for the default grid.

Figures (medians, each next to a peer measured in the same run):

* one grid point, trim + linearization + design + python-control check, against the
  python-control check alone (``step_info``, ``stability_margins``, ``disk_margins``);
* one evaluation of the optimizer's cost (closed-loop step by eigendecomposition, margins
  from the plant frequency response computed once per point), against the same evaluation
  done with python-control (``step_response`` + ``stability_margins``), i.e. what an
  optimizer built directly on python-control would pay per iteration;
* the default grid (10 x 9 points) on two processes, against the serial (one-process) run.
  Target: under 60 s on the 2-core machine.

``HERA_BENCH_REPEAT`` (default 1) sets the repeats of the grid runs (they take tens of
seconds each).
"""

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import median_time, report  # noqa: E402

POINTS = [(80.0, 0.0), (120.0, 4000.0), (150.0, 8000.0)]
TARGET_S = 60.0


def main():
    import control
    import numpy as np

    from hera_gains.cli import parse_range
    from hera_gains.design import PitchProblem, design_point, verify
    from hera_gains.grid import design_grid
    from hera_gains.plants import point_plant
    from hera_gains.point import design_record
    from hera_gains.spec import DEFAULT_ALTITUDES, DEFAULT_SPEC, DEFAULT_SPEEDS
    from hera_sym.analysis.trim import trim
    from hera_sym.model.plant import Aircraft

    spec = DEFAULT_SPEC
    ac = Aircraft.load()
    mass = ac.default_mass()
    from hera_sym.analysis.envelope import stall_speed

    vs = {h: stall_speed(ac, h, mass).speed for _, h in POINTS}
    plants = [point_plant(ac, trim(ac, speed=v, altitude=h, mass=mass), spec) for v, h in POINTS]
    gains = [design_point(p, spec)[0] for p in plants]

    def one_point():
        for v, h in POINTS:
            design_record(ac, v, h, mass, vs[h], spec)

    def checks_only():
        for p, g in zip(plants, gains, strict=True):
            verify(p, g, spec)

    n = len(POINTS)
    t_point = median_time(one_point, repeat=5) / n
    t_check = median_time(checks_only, repeat=5) / n
    report("grid point: trim+linearize+design+check", t_point,
           "python-control check only", t_check)

    prob = PitchProblem(plants[1], (gains[1].K_dTP, gains[1].K_dTI), spec)
    x = np.log([gains[1].K_thetaP, gains[1].K_thetaI, gains[1].K_thetaD])
    sys_l = plants[1].loop_transfer(gains[1], "pitch").to_control()
    sys_c = plants[1].loops(gains[1]).sub(["theta_c"], ["theta"]).to_control()
    t_grid = np.linspace(0.0, spec.horizon_s, 601)

    def pc_eval():
        control.step_response(sys_c, t_grid)
        control.stability_margins(sys_l)

    t_fast = median_time(lambda: prob.cost(x), repeat=7, number=50)
    t_pc = median_time(pc_eval, repeat=7, number=5)
    report("optimizer cost evaluation (numpy)", t_fast, "python-control step+margins", t_pc,
           unit="us")

    speeds = parse_range(DEFAULT_SPEEDS, "--speeds")
    alts = parse_range(DEFAULT_ALTITUDES, "--altitudes")
    rep = int(os.environ.get("HERA_BENCH_REPEAT", "1"))
    t2 = median_time(lambda: design_grid(speeds, alts, jobs=2), repeat=rep)
    t1 = median_time(lambda: design_grid(speeds, alts, jobs=1), repeat=rep)
    npts = len(speeds) * len(alts)
    report(f"default grid {len(speeds)}x{len(alts)}, 2 processes", t2, "serial (1 process)", t1,
           unit="s")
    report("  per grid point, 2 processes", t2 / npts, "serial", t1 / npts)
    verdict = "met" if t2 < TARGET_S else "MISSED"
    print(f"  target: default grid under {TARGET_S:g} s on 2 cores: {verdict} ({t2:.1f} s)",
          flush=True)


if __name__ == "__main__":
    main()
