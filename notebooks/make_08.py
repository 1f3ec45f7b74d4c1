"""Write ``notebooks/08_mission_optimization.ipynb`` (stored without outputs).

    python notebooks/make_08.py

The notebook solves the shipped Table 2 mission for the least fuel with the deck's power split
and with a free split (``hera-sym optimize``), compares them with the TECS-flown profile, flies
the deck-split optimum with the TECS, checks one sensitivity against a finite difference and
re-solves for the least CO2. About 20 s; ``HERA_SMALL=1`` (the tests) skips the CO2 re-solve.
"""

from pathlib import Path

from nbbuild import write

OUT = Path(__file__).resolve().parent / "08_mission_optimization.ipynb"

CELLS = [
    ("md", r"""
# 08 — Fuel-optimal missions and energy management, flown by the TECS

The paper flies a hand-written setpoint sequence (Table 2) and closes by saying that a high
hybridization can save fossil fuel. Here the same aircraft model answers the question behind
it: what is the least fuel for that mission (same start and end states, same range, within the
hour), how should the power be split between the gas turbines and the electric motors along
it, and can the TECS fly the optimum?

The optimizer (`hera_sym.optimize.mission`) flies the plant's own equations and tables as a
point mass with quasi-steady pitch (the elevator trims the moment at every collocation point),
by direct collocation with IPOPT, warm-started from the TECS-flown profile. Set `HERA_SMALL=1`
to skip the last re-solve.
"""),
    ("code", r"""
%matplotlib inline
import os

import numpy as np
from IPython.display import Markdown, display

from hera_sym.model.plant import PARAMS, Aircraft
from hera_sym.optimize import mission as om
from hera_sym.optimize.mission_report import comparison_table, optimize_mission
from hera_sym.optimize.missions import load_mission
from hera_sym.plots.mission import power_figure, range_figure

SMALL = os.environ.get("HERA_SMALL", "").strip() not in ("", "0")
ac = Aircraft.load()
mission = load_mission("table2")
report = optimize_mission(ac, mission)
s = report.summary
print(f"free split: {s['status']} in {s['iterations']} iterations, {s['solve_time_s']:.2f} s; "
      f"deck split: {s['deck_split']['iterations']} iterations")
display(Markdown(comparison_table(s)))
print(f"the free split saves {s['free_split_saving_pct']:.1f} % of the deck split's fuel")
"""),
    ("md", r"""
## Along the range (the layout of the paper's Fig. 15)

The TECS-flown profile climbs to 6000 m, cruises at 140 m/s and descends; the deck-split
optimum climbs gradually while it accelerates, cruise-climbs and descends late and steeply at
idle throttle. The
free split runs the motors at their limit once the climb is done (Φ = 1): hydrogen through the
fuel cells gives three to four times the shaft energy per kilogram of kerosene through the gas
turbine.
"""),
    ("code", r"""
range_figure(report)
"""),
    ("code", r"""
power_figure(report)
"""),
    ("md", r"""
## The optimum flown in closed loop

Each optimum becomes a scenario whose setpoints are the optimum's h(t) and V(t) (a
`[schedule]`); for the free split its Φ(t) is also the power plant's supervisory command
(`Phi_c`, `split_command`). The TECS flies both on the full plant; the fuel is compared where
the range is flown.
"""),
    ("code", r"""
for what, cl in (("free split", s["closed_loop"]), ("deck split", s["deck_split"]["closed_loop"])):
    print(f"{what}: closed-loop fuel {cl['fuel_kerosene_kg'] + cl['fuel_h2_kg']:.1f} kg, "
          f"{cl['difference_pct']:+.2f} % of the optimum's; min V/V_S "
          f"{cl['min_speed_ratio_stall']:.2f}; theta {cl['min_theta_deg']:.1f} to "
          f"{cl['max_theta_deg']:.1f} deg; largest altitude lag {cl['max_altitude_error_m']:.0f} m")
    assert abs(cl["difference_pct"]) < 1.0
"""),
    ("md", r"""
## Sensitivity of the optimum to the design

The derivative of the least fuel with respect to the zero-fuel mass comes from the NLP's
multipliers; a re-solve with 100 kg more checks it.
"""),
    ("code", r"""
free = report.free
p = ac.p_default.copy()
p[PARAMS.index("zero_fuel_mass")] += 100.0
heavier = om.solve(ac, mission, True, p=p, x0=free.x)
print(f"d fuel / d zero-fuel mass: {free.sensitivities['zero_fuel_mass'] * 1e3:.2f} kg per "
      f"tonne (multipliers); {(heavier.objective - free.objective) * 10:.2f} kg per tonne "
      "(re-solve, +100 kg)")
"""),
    ("md", r"""
## The least CO2 instead

Only kerosene emits CO2 on board, so the least-CO2 optimum shifts even more power to the
motors.
"""),
    ("code", r"""
if not SMALL:
    co2 = om.solve(ac, mission.with_objective("co2"), True, x0=free.x)
    print(f"least CO2: {co2.co2_kg:.1f} kg CO2 ({co2.fuel_kerosene_kg:.1f} kg kerosene, "
          f"{co2.fuel_h2_kg:.1f} kg H2) against {free.co2_kg:.1f} kg for the least fuel")
"""),
]

if __name__ == "__main__":
    write(CELLS, OUT)
