"""Write ``notebooks/03_gain_scheduling.ipynb`` (stored without outputs).

    python notebooks/make_03.py

The notebook imports the installed ``hera_sym`` and ``hera_gains`` packages. With ``HERA_SMALL=1``
in the environment (the tests) it designs a 4 x 4 grid in a few seconds; without it, the
default 10 x 9 grid of ``hera-sym gains`` (about half a minute on two cores).
"""

from pathlib import Path

from nbbuild import write

OUT = Path(__file__).resolve().parent / "03_gain_scheduling.ipynb"

CELLS = [
    ("md", r"""
# 03 — Scheduled inner-loop gains (paper Sect. 3, Eq. 20–21, Appendix C, Figs. 23–24)

The TECS core (Eq. 20–21) commands a thrust $T_c$ and a pitch attitude $\theta_c$; two
aircraft-dependent inner loops turn them into throttle and elevator:

$$\delta_T = K_{\delta TP}\,(T_c - T) + K_{\delta TI}\int (T_c - T)\,dt, \qquad
\delta_e = K_{\theta P}\,(\theta - \theta_c) + K_{\theta I}\int(\theta - \theta_c)\,dt
 + K_{\theta D}\, q$$

(errors are actual − commanded, $\delta_e > 0$ trailing edge down, so all gains are positive;
the derivative acts on the measured pitch rate $q$, not on the error). The paper tunes them in
MATLAB "by first linearizing the open-loop plant about each trim point, then defining the
transfer function of each linearized plant, and finally setting the desired response for a
step command". `hera_gains` does the same with CasADi and python-control:

1. **trim and linearize** at every $(V, h)$ grid point inside the envelope (level trim exists,
   $V \ge 1.1\,V_S$, $\delta_T \le 1$);
2. **plants**: the airframe block $[u, w, q, \theta]$ with the elevator lag, the power-plant
   lag between $\delta_T$ and thrust and a 40 ms loop delay; each loop sees the other one
   closed with its command held;
3. **throttle PI**: analytic IMC/SIMC design on $T/\delta_T = (\partial T/\partial\delta_T)/
   (\tau_P s + 1)$ — the same first-order thrust response everywhere;
4. **pitch PID**: model-following optimization of the step response against one reference
   model, with the phase and gain margins held above the floor;
5. **tables**: regularize and fill (thin-plate in log space) and check the tabulated gains
   again with python-control.

Set `HERA_SMALL=1` for a coarse grid (what the tests do).
"""),
    ("code", r"""
%matplotlib inline
import os
import tempfile
import time

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display

from hera_sym.control.gain_schedule import GAIN_NAMES, load_gain_set
from hera_gains.cli import parse_range
from hera_gains.export import write_all
from hera_gains.grid import design_grid
from hera_gains.plots import corner_points, corner_steps_figure, margins_figure, surface_figure
from hera_gains.schedule import check_between, designed_cell_centres
from hera_gains.spec import DEFAULT_ALTITUDES, DEFAULT_SPEC, DEFAULT_SPEEDS

SMALL = os.environ.get("HERA_SMALL", "").strip() not in ("", "0")
SPEEDS = parse_range("80:140:20" if SMALL else DEFAULT_SPEEDS, "--speeds")
ALTITUDES = parse_range("0:6000:2000" if SMALL else DEFAULT_ALTITUDES, "--altitudes")


def show(fig):
    # display a figure explicitly and close it (works whatever the matplotlib backend is)
    display(fig)
    plt.close(fig)


spec = DEFAULT_SPEC
print("pitch target:", spec.pitch)
print("throttle target:", spec.throttle)
print("robustness floor:", spec.floor, f"| loop delay {spec.loop_delay_s} s")
"""),
    ("md", r"""
## Design the grid

`design_grid` is what `hera-sym gains` runs: two worker processes, one record per point.
`write_all` writes the whole gain set (tables, records, `.mat`, JSBSim XML) into a folder
beside the target and renames it into place. The set goes to a temporary folder here (the
committed defaults in `tables/uera/gains/` are written by `make tables`, which runs
`hera-sym gains --out tables/uera/gains`). `hera_sym.control.gain_schedule` reads it back, as the
controller will.
"""),
    ("code", r"""
t0 = time.perf_counter()
result = design_grid(SPEEDS, ALTITUDES, jobs=2)
tmp = tempfile.TemporaryDirectory(prefix="hera_gains_")   # removed when the kernel exits
folder = os.path.join(tmp.name, "gains")
files = write_all(result, folder)
summary = result.summary()
p = summary["points"]
print(f"{p['total']} points in {time.perf_counter() - t0:.1f} s: designed {p['designed']}, "
      f"outside the envelope {p['outside_envelope']}, missed the target {p['missed_target']}")
for r in p["reasons"]:
    print(f"  V {r['speed_mps']:5.0f} m/s  h {r['altitude_m']:5.0f} m  {r['status']}: "
          f"{r['reason']}")
for name, lp in summary["loops"].items():
    print(f"{name:>9}: min PM {lp['min_phase_margin_deg']:.1f} deg, min GM "
          f"{lp['min_gain_margin_db']:.1f} dB, min disk margin {lp['min_disk_margin']:.2f}, "
          f"max overshoot {lp['max_overshoot_pct']:.1f} %, rise time "
          f"{lp['rise_time_s']['min']:.2f}-{lp['rise_time_s']['max']:.2f} s")
gs = load_gain_set(folder)   # read back exactly what the controller will read
"""),
    ("md", r"""
## Gain surfaces (Figs. 23–24)

Each surface is the cubic B-spline through the table, evaluated on a fine mesh — the surface
the controller flies with. Dots are designed points, crosses filled ones (outside the
envelope). The pitch gains grow as the elevator control power $M_{\delta_e} \propto
\bar q S c / I_{yy}$ falls: slow and high. The throttle gains follow $1/(\partial T /
\partial\delta_T)$, which grows with airspeed and with the altitude lapse of the power.
"""),
    ("code", r"""
for name in ("K_thetaP", "K_thetaI"):    # the paper's Figs. 23 and 24
    show(surface_figure(gs, name))
"""),
    ("code", r"""
for name in ("K_thetaD", "K_dTP", "K_dTI"):
    show(surface_figure(gs, name))
"""),
    ("md", r"""
## Margins map

Margins of each loop broken at its actuator command (other loop closed), with the tabulated
gains. The pitch design sits on its 50° cushion above the 45° floor nearly everywhere: the
optimizer buys as much bandwidth as the phase margin allows. Hatched cells are outside the
envelope; where a trim still exists (between $V_S$ and $1.1\,V_S$) their filled gains are
checked too and shown in grey.
"""),
    ("code", r"""
show(margins_figure(gs, spec))
"""),
    ("md", r"""
## The same response across the envelope

Unit steps at the corners of the designed region, overlaid with the pitch reference model
and the first-order thrust target. The thrust response is the same everywhere by
construction (the PI cancels the power-plant lag); the pitch response keeps its rise and
overshoot within the target. Its slow tail is the speed mode excited by a pitch step at
constant thrust, which the TECS energy loop removes in the full autopilot.
"""),
    ("code", r"""
print("corners:", corner_points(gs))
show(corner_steps_figure(gs, spec=spec))
rows = []
for v, h in corner_points(gs):
    c = gs.record(v, h)["check"]
    s = c["pitch"]["step"]
    rows.append((v, h, s["rise_time_s"], s["overshoot_pct"], s["settling_time_s"],
                 c["pitch"]["margins"]["phase_margin_deg"],
                 c["pitch"]["margins"]["gain_margin_db"]))
print(" V [m/s]  h [m]  rise [s]  overshoot [%]  settling 5% [s]  PM [deg]  GM [dB]")
for r in rows:
    print("{:8.0f} {:6.0f} {:9.2f} {:14.1f} {:16.1f} {:9.1f} {:8.1f}".format(*r))
"""),
    ("md", r"""
## Between grid points

The controller interpolates the tables with CasADi B-splines. At the centre of every grid
cell whose four corners were designed, trim the aircraft, interpolate the gains and check
them with python-control against the same floor and target.
"""),
    ("code", r"""
cells = designed_cell_centres(gs)
checks = [r for r in check_between(cells, folder=folder, spec=spec) if r["flyable"]]
pm = [r["check"]["pitch"]["margins"]["phase_margin_deg"] for r in checks]
gm = [r["check"]["pitch"]["margins"]["gain_margin_db"] for r in checks]
ok = [r["check"]["meets_floor"] for r in checks]
tgt = [r["check"]["meets_target"] for r in checks]
print(f"{len(checks)} off-grid points: min pitch PM {min(pm):.1f} deg, min pitch GM "
      f"{min(gm):.1f} dB, floor met at {sum(ok)}, target met at {sum(tgt)}")
assert all(ok), [r for r in checks if not r["check"]["meets_floor"]]
"""),
    ("md", r"""
## Files

`hera-sym gains` writes the same files: one CSV table per gain in the dataset format
(`airspeed [m/s],altitude [m],K_thetaP [-]`), `records.json` with every point's trim, plant
poles and zeros, gains, closed-loop poles, margins, step metrics and pass/fail, `gains.mat` for
Simulink 2-D Lookup Table blocks (rows = airspeed breakpoints) and `gains_jsbsim.xml`, a JSBSim
`<system>` with one `<table>` per gain.
"""),
    ("code", r"""
for f in files:
    print(f"{os.path.getsize(f):>8d}  {f}")
"""),
]


def main():
    write(CELLS, OUT)


if __name__ == "__main__":
    main()
