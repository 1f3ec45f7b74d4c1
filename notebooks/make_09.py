"""Write ``notebooks/09_design_study.ipynb`` (stored without outputs).

    python notebooks/make_09.py

The notebook runs the shipped hybridization study (``hera-sym study``): twelve designs of the
electric and thermal power scales, each with its own envelope and gain tables, its optimal and
TECS-flown Table 2 missions and a stall-protection campaign; it reads the answer to "what does
30 % more electric power do" off the results, draws the trade, Pareto and contour figures,
checks one exact gradient against a finite difference and minimizes the mission fuel with the
gradient-based optimizer. About three minutes on two cores; ``HERA_SMALL=1`` (the tests) runs
the study's quick form (three designs) and skips the optimizer.
"""

from pathlib import Path

from nbbuild import write

OUT = Path(__file__).resolve().parent / "09_design_study.ipynb"

CELLS = [
    ("md", r"""
# 09 — Design studies of the hybridization, each design flown by its own controller

The paper's toolchain exists "for simulation-based design workflows" and ends by calling for
parametric investigations of the power plant's hybridization. `hera-sym study` runs one: for
every design of a study file (here the electric motors' and the gas turbines' rated power
scaled), the whole chain, consistent with that design:

1. the flight envelope at MTOM (stall speed, service ceiling, best climb rate) with exact
   gradients from the envelope NLP's multipliers;
2. the design's own envelope tables and inner-loop gain tables (its protection and its inner
   loops belong to the aircraft they fly);
3. the Table 2 mission flown by the TECS, and the optimal mission of `hera-sym optimize` (free
   power split) with the exact gradient of its fuel, flown again by the TECS;
4. a stall-protection Monte Carlo of the design's closed loop.

A design whose chain fails is recorded with its reason; the study goes on. Set `HERA_SMALL=1`
for the quick form.
"""),
    ("code", r"""
%matplotlib inline
import os
import tempfile
from pathlib import Path

import numpy as np

from hera_study import chain as ch
from hera_study.definition import load_study
from hera_study.plots import contour_figure, pareto_figure, trade_figure
from hera_study.runner import run_study, study_setup
from hera_sym.model.plant import PARAMS, Aircraft

SMALL = os.environ.get("HERA_SMALL", "").strip() not in ("", "0")
study = load_study(quick=SMALL)
out = Path(tempfile.mkdtemp(prefix="hera-study-"))
res = run_study(study, out, workers=2)
print(f"{len(res['designs'])} designs, {len(res['feasible'])} feasible, "
      f"{len(res['failed'])} failed, in {res['wall_time_s']:.0f} s on two workers")
"""),
    ("md", r"""
## The designs

One row per design: the optimal mission's fuel mass and CO2, the TECS-flown Table 2 fuel, the
service ceiling and stall speed at MTOM, the least V/V_S of the campaign, and whether every
constraint of the study file holds.
"""),
    ("code", r"""
names = [v.name for v in study.variables]
print("  ".join(f"{n:>21}" for n in names) + "   opt fuel  opt CO2  TECS fuel  ceiling   V_S  MC V/V_S")
for d in res["designs"]:
    f = d["figures"]
    if d["error"]:
        print("  ".join(f"{d['design'][n]:>21}" for n in names) + f"   failed: {d['error']}")
        continue
    print("  ".join(f"{d['design'][n]:>21}" for n in names)
          + f"   {f['mission_fuel_kerosene_kg'] + f['mission_fuel_h2_kg']:8.1f} "
            f"{f['mission_co2_kg']:8.1f} {f['tecs_fuel_kerosene_kg'] + f['tecs_fuel_h2_kg']:10.1f} "
            f"{f['service_ceiling_m']:8.0f} {f['stall_speed_mps']:5.1f} "
            f"{f['campaign_speed_ratio_min']:9.3f}" + ("" if d["feasible"] else "  infeasible"))
"""),
    ("md", r"""
## 30 % more electric power

Compare the design with the motors' rated power ×1.3 with the dataset's (×1.0), the turbines as
they are.
"""),
    ("code", r"""
def design_at(**values):
    for d in res["designs"]:
        if all(abs(d["design"].get(k, 1.0) - v) < 1e-9 for k, v in values.items()):
            return d
    raise KeyError(values)

base = design_at(electric_power_scale=1.0, thermal_power_scale=1.0)
more = design_at(electric_power_scale=1.3, thermal_power_scale=1.0)
fb, fm = base["figures"], more["figures"]
fuel = lambda f: f["mission_fuel_kerosene_kg"] + f["mission_fuel_h2_kg"]
print(f"optimal mission fuel {fuel(fb):.1f} -> {fuel(fm):.1f} kg "
      f"({100 * (fuel(fm) / fuel(fb) - 1):+.1f} %), CO2 {fb['mission_co2_kg']:.0f} -> "
      f"{fm['mission_co2_kg']:.0f} kg ({100 * (fm['mission_co2_kg'] / fb['mission_co2_kg'] - 1):+.1f} %)")
print(f"service ceiling at MTOM {fb['service_ceiling_m']:.0f} -> {fm['service_ceiling_m']:.0f} m; "
      f"stall speed {fb['stall_speed_mps']:.2f} -> {fm['stall_speed_mps']:.2f} m/s (aerodynamic)")
print(f"stall protection, least V/V_S of the campaign: {fb['campaign_speed_ratio_min']:.3f} -> "
      f"{fm['campaign_speed_ratio_min']:.3f}")
"""),
    ("code", r"""
trade_figure(study, res)
"""),
    ("code", r"""
pareto_figure(study, res)
"""),
    ("code", r"""
fig = contour_figure(study, res)
fig if fig is not None else print("one continuous variable: no contour map")
"""),
    ("md", r"""
## An exact gradient against a finite difference

The gradient of the service ceiling with respect to the electric power scale is the envelope
NLP's multiplier of that parameter; two re-solves check it.
"""),
    ("code", r"""
ac = Aircraft.load()
p = ac.p_default.copy()
k = PARAMS.index("electric_power_scale")
_, g = ch.envelope_figures(ac, p, ("electric_power_scale",))
vals = []
for sign in (1, -1):
    q = p.copy()
    q[k] += sign * 1e-3
    vals.append(ch.envelope_figures(ac, q, ())[0]["service_ceiling_m"])
fd = (vals[0] - vals[1]) / 2e-3
print(f"d ceiling / d electric power scale: {g['service_ceiling_m']['electric_power_scale']:.1f} m "
      f"(multiplier), {fd:.1f} m (finite difference)")
assert abs(g["service_ceiling_m"]["electric_power_scale"] - fd) < 1e-3 * abs(fd)
"""),
    ("md", r"""
## The optimum, verified in closed loop

SLSQP minimizes the optimal mission's fuel over the continuous variables with its exact
gradient, within the study's bounds and its differentiable constraints; the optimum's whole
chain (its own tables, both missions, the campaign) then checks it.
"""),
    ("code", r"""
if not SMALL:
    from hera_study.optimizer import optimize_study
    from hera_study.runner import RECORDS_FILE, record_problem
    from hera_sym.campaigns.records import scan_records

    records = scan_records(out / RECORDS_FILE, record_problem)[0]
    opt = optimize_study(study, study_setup(study, out), records)
    v = opt["verified"]
    print(f"{opt['status']} after {opt['iterations']} iterations: {opt['design']}")
    print(f"predicted fuel {opt['predicted']['mission_objective']:.1f} kg, verified "
          f"{v['figures']['mission_objective']:.1f} kg; feasible in closed loop: {v['feasible']}")
"""),
]

if __name__ == "__main__":
    write(CELLS, OUT)
