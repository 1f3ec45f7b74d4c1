"""Write ``notebooks/04_mission_simulation.ipynb`` (stored without outputs).

    python notebooks/make_04.py

The notebook imports the installed ``hera_sym`` package, simulates every shipped scenario
(paper Sect. 4) and draws it in the paper's layouts with ``hera_sym.plots.scenario``. With
``HERA_SMALL=1`` in the environment (the tests) the mission is cut after its first descent
phase, the envelope is solved on fewer altitudes and the time histories are drawn at a lower
resolution, so the notebook runs in well under a minute.
"""

from pathlib import Path

from nbbuild import write

OUT = Path(__file__).resolve().parent / "04_mission_simulation.ipynb"

CELLS = [
    ("md", r"""
# 04 — Closed-loop TECS simulations (paper Sect. 4, Figs. 6, 8–16)

The TECS closed loop of `hera_sym.control.closed_loop` (commands generator with the envelope
protection of Eq. 22–25, TECS core of Eq. 15–21 with the control authority allocation, the
scheduled inner loops and the actuated 3-DoF plant) is one `casadi.Function`; the simulator
integrates it with SUNDIALS' CVODE and is built once. Each shipped scenario (`tables/scenarios/*.toml`)
is a sequence of altitude/airspeed setpoints started from a level trim.

For each scenario of the paper this notebook runs the simulation, draws it in the paper's
layout (`hera_sym.plots.scenario`), states what the paper shows, and prints what we see — every
number below is computed from the result in this run, not typed in. Units: SI; angles in
degrees on the plots, thrust in kN, power in kW.

Set `HERA_SMALL=1` (what the tests do) for a shortened mission and a coarser envelope.
"""),
    ("code", r"""
%matplotlib inline
import dataclasses
import os
import time

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display

from hera_sym.analysis.envelope import envelope
from hera_sym.model.plant import Aircraft
from hera_sym.sim.scenarios import load_scenario, shipped_scenarios
from hera_sym.plots import scenario as sp
from hera_sym.sim.simulator import simulator

SMALL = os.environ.get("HERA_SMALL", "").strip() not in ("", "0")
plt.rcParams["figure.dpi"] = 60 if SMALL else 90

ac = Aircraft.load()
t0 = time.perf_counter()
sim = simulator(ac)
c = sim.controller()  # built once, reused for every scenario
print(f"simulator ready in {time.perf_counter() - t0:.1f} s; "
      f"shipped scenarios: {', '.join(shipped_scenarios())}")


def show(fig):
    # display a figure explicitly and close it (works whatever the matplotlib backend is)
    display(fig)
    plt.close(fig)


def say(text):
    display(Markdown(text))


def run(name, **changes):
    scen = load_scenario(name)
    if changes:
        scen = dataclasses.replace(scen, **changes)
    res = sim.run(scen, c)
    s = res.summary()
    print(f"{name}: {s['duration_s']:.0f} s simulated in {res.wall_time_s:.2f} s, "
          f"range {s['range_km']:.1f} km, error: {res.error or 'none'}")
    for note in res.notes:
        print("  note:", note)
    return res, s


def deg(a):
    return float(np.degrees(a))


def time_above(res, name, level=0.5):
    # time [s] during which an output exceeds `level`
    dt = np.diff(res.t, prepend=res.t[0])
    return float(np.sum(dt[res.y[name] > level]))


def swing_deg(res, name, window=20.0, mask=None):
    # largest peak-to-peak [deg] of an angle output within any `window` [s] (where `mask`)
    t, a = res.t, np.degrees(res.y[name])
    mask = np.ones(len(t), bool) if mask is None else mask
    starts = np.arange(t[0], t[-1], window / 2)
    sw = [np.ptp(a[m]) for m in (mask & (t >= s) & (t < s + window) for s in starts)
          if m.sum() > 1]
    return float(max(sw)) if sw else 0.0


def settle_time(t, x, target, band):
    # last time [s] at which |x - target| leaves `band` (0 when always inside)
    out = np.nonzero(np.abs(x - target) > band)[0]
    return float(t[out[-1]]) if out.size else 0.0
"""),
    ("md", r"""
## 4.1 Decoupling of speed and altitude (Fig. 6)

**Paper.** From a level trim, a step in airspeed alone must not change the steady-state
altitude, and a step in altitude alone must not change the steady-state speed (two runs of
two minutes). Elevator and throttle move at the same time, and the specific energy rate
$\dot E = \gamma + \dot V/g$ and the distribution rate $\dot L = \dot V/g - \gamma$ have the
same error dynamics. Shipped: $\Delta V_c = +2$ m/s and $\Delta h_c = +10$ m at 105 m/s,
3000 m.
"""),
    ("code", r"""
dec = {}
for name in ("decoupling-speed", "decoupling-altitude"):
    res, s = run(name)
    dec[name] = res
    show(sp.decoupling_figure(res))

rs, ra = dec["decoupling-speed"], dec["decoupling-altitude"]
h0s, v0a = rs.y["h"][0], ra.y["V"][0]
vcs, hca = sp.speed_command(rs)[-1], sp.altitude_command(ra)[-1]
say(f"**We see.** Speed step: V ends {rs.y['V'][-1] - vcs:+.3f} m/s from V_c and settles "
    f"within 5 % of the step after {settle_time(rs.t, rs.y['V'], vcs, 0.1):.0f} s; the "
    f"altitude moves by at most {np.max(np.abs(rs.y['h'] - h0s)):.2f} m and ends "
    f"{rs.y['h'][-1] - h0s:+.3f} m from its start. Altitude step: h ends "
    f"{ra.y['h'][-1] - hca:+.3f} m from h_c and settles within 0.5 m after "
    f"{settle_time(ra.t, ra.y['h'], hca, 0.5):.0f} s; the speed moves by at most "
    f"{np.max(np.abs(ra.y['V'] - v0a)):.3f} m/s and ends {ra.y['V'][-1] - v0a:+.4f} m/s from "
    f"its start. Throttle and elevator both start moving at once (largest throttle change "
    f"{np.ptp(rs.y['delta_T']):.3f} and elevator change {np.degrees(np.ptp(rs.y['delta_e'])):.2f}"
    f" deg in the speed step), and Ė and L̇ follow their commands with the same lag.")
"""),
    ("md", r"""
## 4.2 Climb with stall protection (Fig. 8)

**Paper.** Climb from 1000 m to 6000 m with $V_c = 82$ m/s, a speed that is below the level
stall speed at the target altitude: the protection (Eq. 23–25) overrides the command and keeps
a margin above $V_{min}$, so the aircraft accelerates. The paper reports that the thrust
command *never saturates*, that $\theta$ is held at its 15° limit and $\gamma_c$ at
$\gamma_{max}$; at the end of the climb (about 500 s) the altitude overshoots and the speed
drops close to the stall speed, recovering at about 700 s. Fig. 8b shows the fuels burnt
(Eq. 26) and the shaft power per thermal engine and electric motor.
"""),
    ("code", r"""
res, s = run("climb-stall-protection")
show(sp.profile_figure(res))
show(sp.powerplant_figure(res))
show(sp.caa_figure(res))
y, t = res.y, res.t
reach = t[np.argmax(y["h"] >= 6000.0 - 10.0)]
at_lim = time_above(res, "theta_c", np.radians(15.0) - 1e-3)
sat_time = time_above(res, "sat_hi")
paper = ("**Unlike the paper**, the thrust command is saturated high for "
         f"{sat_time:.0f} s of the climb (SoECP engaged {s['soecp_time_s']:.0f} s): with γ_c "
         "at γ_max the climb needs full throttle here."
         if sat_time > 60.0 else
         f"As in the paper, the thrust command saturates for only {sat_time:.0f} s.")
over = s["max_altitude_m"] - 6000.0
say(f"**We see.** The aircraft reaches 6000 m (within 10 m) at {reach:.0f} s, overshoots by "
    f"{over:.2f} m and ends at {s['final_speed_mps']:.1f} m/s: the protection holds "
    f"V/V_S ≥ {s['min_speed_ratio_stall']:.3f} (σ_Vmin ends at {y['sigma_vmin'][-1]:.2f}, "
    f"which keeps V {y['V'][-1] - 82.0:.1f} m/s above the command). θ_c sits at its 15° limit "
    f"for {at_lim:.0f} s; θ peaks at {s['max_theta_deg']:.2f}°. {paper} "
    + ("The paper's end-of-climb altitude overshoot and speed dip toward V_S do not appear. "
       if over < 20.0 else "") +
    f"Fuel burnt: {s['fuel_kerosene_kg']:.1f} kg of kerosene and {s['fuel_h2_kg']:.1f} kg of "
    "hydrogen.")
"""),
    ("md", r"""
## 4.3 Climb tracking the maximum rate of climb (Figs. 9–10)

**Paper.** The same climb with the speed command following the best-climb speed $V_y(h, m)$
from 90 m/s. The speed command is tracked accurately, the throttle is mostly saturated at its
maximum (the thrust command matches $T_{max}$), and the Speed-on-Elevator Control Priority
(SoECP) engages smoothly as $T_c$ saturates with $\gamma_c > \frac12 \dot E$ (Fig. 10). The
electric motor runs at full power, boosting the thermal engine.
"""),
    ("code", r"""
roc_res, s = run("climb-max-roc")
show(sp.profile_figure(roc_res))
show(sp.powerplant_figure(roc_res))
show(sp.caa_figure(roc_res))
y, t = roc_res.y, roc_res.t
climb = (y["h"] < 5900.0) & (t > 30.0)
err = y["V"][climb] - y["V_c_eff"][climb]
sw = swing_deg(roc_res, "theta_c", mask=climb)
chatter = (f"**Unlike the paper**, the pitch command chatters: it swings by up to {sw:.1f}° "
           "within 20 s while the SoECP and saturation activations switch. " if sw > 2.0 else
           f"The pitch command is smooth (at most {sw:.1f}° of swing within 20 s). ")
say(f"**We see.** During the climb V − V_y has RMS {np.sqrt(np.mean(err**2)):.2f} m/s "
    f"(max |V − V_y| {np.max(np.abs(err)):.2f} m/s); the throttle is above 0.95 for "
    f"{100 * np.mean(y['delta_T'][climb] > 0.95):.0f} % of the climb, SoECP is engaged "
    f"{s['soecp_time_s']:.0f} s, and P_EM reaches {np.max(y['P_EM']) / 1e3:.0f} kW of "
    f"{np.max(y['P_EM_max']) / 1e3:.0f} kW (Φ {np.mean(y['Phi'][climb]):.2f} on average: the "
    f"thermal engine is at full power too). {chatter}The raw thrust command reaches "
    f"{np.max(y['T_c_raw'] / y['T_max']):.2f} × T_max before level-off. After level-off V "
    f"ends {y['V'][-1] - y['V_c_eff'][-1]:+.2f} m/s from V_y (σ_Vmin = "
    f"{y['sigma_vmin'][-1]:.2f}).")
"""),
    ("md", r"""
## 4.4 Descent with path-on-elevator priority (Figs. 11–12)

**Paper.** Descent from 6000 m to 1000 m keeping $V_c = 100$ m/s, then level. The thrust
saturates at idle with $\gamma_c < 0$ and $\gamma_c < \frac12\dot E$, so the Path-on-Elevator
Control Priority (PoECP) engages: the flight path is followed within the envelope and the
airspeed is let wander (it rises as the aircraft descends). The dynamic descent-rate limit
bends the altitude trace near the target. The thermal engine keeps its idle power (kerosene
still burns), the electric motor is off (no hydrogen).
"""),
    ("code", r"""
res, s = run("descent")
show(sp.profile_figure(res))
show(sp.powerplant_figure(res))
show(sp.caa_figure(res))
y, t = res.y, res.t
idle = y["sat_lo"] > 0.5
ratio = y["V"] / y["V_max"]
k = int(np.argmax(ratio))
over = (f"**Unlike the paper** (airspeed within the envelope), V exceeds V_max by "
        f"{100 * (ratio[k] - 1):.1f} % at {t[k]:.0f} s ({y['V'][k]:.1f} m/s against "
        f"{y['V_max'][k]:.1f} m/s at {y['h'][k]:.0f} m, σ_Vmax = {y['sigma_vmax'][k]:.2f}): "
        "under path priority the overspeed recovery acts through the speed command, which "
        "the elevator no longer follows. " if ratio[k] > 1.0 else
        f"V stays below V_max (V/V_max ≤ {ratio[k]:.3f}). ")
say(f"**We see.** Thrust saturated at idle for {time_above(res, 'sat_lo'):.0f} s; PoECP above "
    f"0.5 for {s['poecp_time_s']:.0f} s (mean PoECP {np.mean(y['poecp'][idle]):.2f}, mean SoECP "
    f"{np.mean(y['soecp'][idle]):.2f} while at idle). The speed rises to "
    f"{np.max(y['V']):.1f} m/s (V_c 100 m/s); {over}While at idle γ averages "
    f"{deg(np.mean(y['gamma'][idle])):.2f}° against γ_c {deg(np.mean(y['gamma_c'][idle])):.2f}° "
    f"(descent-rate limit {np.mean(y['hdot_lim'][idle]):.1f} m/s). Largest swing of θ within "
    f"20 s: {swing_deg(res, 'theta'):.1f}°. Lowest altitude {s['min_altitude_m']:.1f} m "
    f"(undershoot {1000.0 - s['min_altitude_m']:.2f} m), final speed "
    f"{s['final_speed_mps']:.2f} m/s. At idle the kerosene flow is "
    f"{np.mean(y['mdot_ker'][idle]) * 3600:.0f} kg/h and the hydrogen flow "
    f"{np.mean(y['mdot_h2'][idle]) * 3600:.2f} kg/h (P_EM ≤ {np.max(y['P_EM'][idle]) / 1e3:.1f} "
    "kW): the thermal engine idles, the motor is off.")
"""),
    ("md", r"""
## 4.5 Reference mission (Table 2, Figs. 13–15)

**Paper.** Two-segment climb (500 → 1500 m at 100 m/s, → 6000 m at 110 m/s), acceleration
to 140 m/s and cruise, two-segment descent (→ 3000 m at 120 m/s, → 500 m at 90 m/s), level to
the end: about 400 km in about an hour. Full throttle with SoECP in the climbs, PoECP at the
start of the cruise and for most of the descents; $\Phi$ between 0.6 and 0.7 when the thrust
does not saturate, the electric motor boosting at full throttle and off at idle (Fig. 15).
"""),
    ("code", r"""
scen = load_scenario("mission")
# HERA_SMALL: stop a little after the first descent phase started
changes = {"duration_s": 2400.0} if SMALL else {}
mis, s = run("mission", **changes)
show(sp.profile_figure(mis))
show(sp.powerplant_figure(mis))
show(sp.caa_figure(mis))
show(sp.range_figure(mis))
y, t = mis.y, mis.t
free = (y["sat_hi"] + y["sat_lo"]) < 0.5
full, idle = y["sat_hi"] > 0.5, y["sat_lo"] > 0.5
starts = [0.0] + list(sp.phase_changes(mis))
rows = []
for k, t_start in enumerate(starts):
    ph = mis.phase == k
    rows.append(f"| {k + 1} | {scen.phases[k].altitude_m:.0f} | "
                f"{scen.phases[k].speed_mps:.0f} | {t_start:.0f} | {y['h'][ph][-1]:.1f} | "
                f"{y['V'][ph][-1]:.2f} | {np.max(y['V'][ph] / y['V_max'][ph]):.3f} | "
                f"{np.mean(y['soecp'][ph]):.2f} | {np.mean(y['poecp'][ph]):.2f} |")
say("| phase | h_c [m] | V_c [m/s] | starts at [s] | h at its end [m] | V at its end [m/s] "
    "| max V/V_max [-] | mean SoECP [-] | mean PoECP [-] |"
    "\n|---|---|---|---|---|---|---|---|---|\n" + "\n".join(rows))
say(f"**We see.** {len(starts)} of {len(scen.phases)} phases in {s['duration_s']:.0f} s, "
    f"range {s['range_km']:.0f} km; fuel {s['fuel_kerosene_kg']:.0f} kg kerosene and "
    f"{s['fuel_h2_kg']:.1f} kg hydrogen. Φ averages {s['hybridization_mean']:.3f} while the "
    f"thrust is not saturated (range {np.min(y['Phi'][free]):.3f}–{np.max(y['Phi'][free]):.3f})"
    f", {np.mean(y['Phi'][full]) if full.any() else float('nan'):.3f} at full throttle (the "
    f"motor at {np.mean(y['P_EM'][full]) / 1e3 if full.any() else float('nan'):.0f} kW, the "
    f"thermal engine at full power too) and "
    f"{np.mean(y['Phi'][idle]) if idle.any() else float('nan'):.3f} at idle. SoECP engaged "
    f"{s['soecp_time_s']:.0f} s, PoECP {s['poecp_time_s']:.0f} s; θ within "
    f"[{s['min_theta_deg']:.1f}°, {s['max_theta_deg']:.1f}°]; V/V_S ≥ "
    f"{s['min_speed_ratio_stall']:.2f}.")
"""),
    ("md", r"""
## Trajectories on the flight envelope (Fig. 16)

**Paper.** The fastest climb (S–E) follows the contours of maximum rate of climb; the
mission's climb and cruise (S–A–B–C) flies the first segment at almost constant speed,
accelerates in the second until it reaches 110 m/s and then climbs at constant speed, and
accelerates to the cruise speed at 6000 m. The envelope is drawn for the initial mass.
"""),
    ("code", r"""
env = envelope(ac, float(roc_res.y["mass"][0]), n_altitudes=12 if SMALL else 40)
show(sp.envelope_trajectories(ac, [sp.trajectory(roc_res, "fastest climb (Sect. 4.3)"),
                                   sp.trajectory(mis, "mission climb and cruise (Sect. 4.5)")],
                              env=env))
vy_end = np.interp(roc_res.y["h"][-1], env.altitude, env.best_climb_speed)
say(f"**We see.** The fastest climb ends at {roc_res.y['V'][-1]:.1f} m/s at "
    f"{roc_res.y['h'][-1]:.0f} m, where the envelope's V_y is {vy_end:.1f} m/s; the mission "
    f"trace reaches its cruise point at {mis.y['V'][mis.phase == 2][-1]:.1f} m/s.")
"""),
    ("md", r"""
## The integrator

The simulator drives SUNDIALS' CVODE directly on its compiled closed loop
(`hera_sym.sim.cvode`: a small C driver calls the generated ODE and Jacobian through pointers);
`driver="casadi"` flies the same compiled functions with CasADi's CVODES integrator, which
wraps every call in its own bookkeeping. Both take the same tolerances and output grid; their
step heuristics differ, so the trajectories agree to the integration tolerance, not to the
last bit. Both fly the mission's trajectory here (only the run's own checks evaluated), in
turn, and the cell prints their gap and their times in this run.
"""),
    ("code", r"""
from statistics import median

traj = {d: simulator(ac, outputs=(), driver=d) for d in ("direct", "casadi")}
scen = load_scenario("mission")
if SMALL:  # the first two phases
    scen = dataclasses.replace(scen, duration_s=900.0)
runs = {d: s.run(scen, c) for d, s in traj.items()}
gap_h = np.max(np.abs(runs["direct"].y["h"] - runs["casadi"].y["h"]))
gap_v = np.max(np.abs(runs["direct"].y["V"] - runs["casadi"].y["V"]))
times = {d: [] for d in traj}
for _ in range(3 if SMALL else 7):
    for d, s in traj.items():
        t0 = time.perf_counter()
        s.run(scen, c)
        times[d].append(time.perf_counter() - t0)
say(f"**We see.** {scen.duration_s:.0f} s of the mission: the direct driver "
    f"({traj['direct'].driver}) and CasADi's integrator are at most {gap_h * 1000:.1f} mm "
    f"and {gap_v * 1000:.2f} mm/s apart; medians in this run "
    f"{median(times['direct']) * 1e3:.1f} ms against {median(times['casadi']) * 1e3:.1f} ms "
    "(a shared machine: see `docs/benchmarks.md` for the benchmark).")
"""),
    ("md", r"""
## Files

`scenario_figures(ac, res, folder)` writes the figures suited to a scenario (the layouts
above) as PNG and returns their paths; `hera-sym sim SCENARIO --plot` uses it.
"""),
    ("code", r"""
import tempfile

with tempfile.TemporaryDirectory() as folder:
    paths = sp.scenario_figures(ac, dec["decoupling-speed"], folder)
    paths += sp.scenario_figures(ac, mis, folder, env=env)
    for p in paths:
        print(f"{p.stat().st_size:>8d}  {p.name}")
"""),
]


def main():
    write(CELLS, OUT)


if __name__ == "__main__":
    main()
