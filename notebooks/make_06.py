"""Write ``notebooks/06_tecs_tuning.ipynb`` (stored without outputs).

    python notebooks/make_06.py

The notebook imports the installed ``hera_sym`` package, checks the exact gradient of the
training cost against finite differences, tunes the TECS core gains (K, K_TP, K_TI) on the
shipped ``tecs-core`` training set, draws the responses before and after, and validates the
tuned controller on the Monte Carlo stall-protection campaign (same seed, default vs tuned).
With ``HERA_SMALL=1`` in the environment (the tests) the training set is cut to three short
scenarios, the optimizer to three iterations and the campaign to 20 runs, so the notebook
runs in about a minute.
"""

from pathlib import Path

from nbbuild import write

OUT = Path(__file__).resolve().parent / "06_tecs_tuning.ipynb"

CELLS = [
    ("md", r"""
# 06 — Gradient-based tuning of the TECS core through the simulation

The paper tunes the TECS core gains heuristically and names it "a limitation for strictly
optimal performance" (Sect. 3 and 6). Here the closed loop is a symbolic CasADi function, so
the gradient of a *simulated* response with respect to the controller parameters is exact:
the cost is integrated with the closed loop (its integrands as extra states of the same CVODE
run), and its gradient comes from the adjoint integrated back along that run's own steps
(`hera_sym.optimize.phase_adjoint`; or from CasADi's forward sensitivities), through the
bumpless start at the trim and through every phase.

The cost (`hera_sym.optimize.tecs_cost`, weights in `tables/training/tecs-core.toml`) sums, per
scenario and averaged over time: the normalized tracking error of the stepped setpoints, the
cross-coupling of the variable that should stay put (Sect. 4.1), the altitude overshoot, a
barrier on a smooth minimum of V/V_S, the θ and γ comfort limits and the control activity.
The optimizer is scipy's L-BFGS-B on the exact gradient, within the bounds of the training
set. The validation uses runs the optimizer never saw: the Monte Carlo campaign of Sect. 5.

Set `HERA_SMALL=1` (what the tests do) for a three-scenario training set, three iterations and
a 20-run campaign.
"""),
    ("code", r"""
%matplotlib inline
import dataclasses
import os
import tempfile
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display

from hera_sym.campaigns.definition import load_campaign
from hera_sym.control.parameters import CONTROLLER, load_controller
from hera_sym.campaigns.montecarlo import run_campaign
from hera_sym.model.plant import Aircraft
from hera_sym.sim.scenarios import load_scenario
from hera_sym.sim.simulator import simulator
from hera_sym.optimize.tecs_tuner import TuningProblem, load_training_set, tune
from hera_sym.optimize.tecs_cost import TERMS

SMALL = os.environ.get("HERA_SMALL", "").strip() not in ("", "0")
plt.rcParams["figure.dpi"] = 60 if SMALL else 90
WORK = Path(tempfile.mkdtemp(prefix="hera-06-"))

ac = Aircraft.load()
training = load_training_set()  # the shipped tecs-core set
if SMALL:
    keep = ("speed-up-low-heavy", "climb-step-high-light", "near-stall-level")
    training = dataclasses.replace(training, scenarios=tuple(
        dataclasses.replace(sc, phases=tuple(dataclasses.replace(p, duration_s=min(
            p.duration_s, 60.0)) for p in sc.phases))
        for sc in training.scenarios if sc.name in keep))
t0 = time.perf_counter()
problem = TuningProblem(ac, training)
print(f"training set '{training.name}': {len(training.scenarios)} scenarios, "
      f"{sum(sc.duration_s for sc in training.scenarios):.0f} s simulated per cost; "
      f"tuned: {', '.join(problem.names)}; set up in {time.perf_counter() - t0:.1f} s")
for sc in training.scenarios:
    ph = " -> ".join(f"{p.altitude_m:.0f} m / {p.speed_mps:.1f} m/s ({p.duration_s:.0f} s)"
                     for p in sc.phases)
    print(f"  {sc.name:<26} start {sc.altitude_m:.0f} m, {sc.speed_mps:.1f} m/s, "
          f"{sc.mass_kg:.0f} kg; {ph}")
"""),
    ("md", r"""
## The exact gradient against finite differences

One cost and gradient from the adjoint, one from the forward sensitivities, and central
finite differences (2n simulations of the set) at the default gains, at the default
integrator tolerances (1e-8) and at 1e-12 (what `hera-sym tune --check-gradient` compares
with). At 1e-8 the finite differences carry the integration's error divided by their step
and are only good to about 1e-4; at 1e-12 they agree with the exact gradient to better than
1e-4 (the test suite repeats the check at 1e-12 on a near-stall scenario).
"""),
    ("code", r"""
th0 = problem.theta0
t0 = time.perf_counter(); j_adj, g_adj = problem.gradient(th0, "adjoint"); t_adj = time.perf_counter() - t0
t0 = time.perf_counter(); j_fwd, g_fwd = problem.gradient(th0, "forward"); t_fwd = time.perf_counter() - t0
t0 = time.perf_counter(); g_fd = problem.fd_gradient(th0, central=True); t_fd = time.perf_counter() - t0
g_tight = problem.fd_gradient(th0, central=True, tolerance=1e-12)
rows = ["| parameter | adjoint | forward | central FD, 1e-8 | central FD, 1e-12 | "
        "rel. diff (adjoint vs FD at 1e-8 / 1e-12) |", "|---|---|---|---|---|---|"]
for n, a, b, c, d in zip(problem.names, g_adj, g_fwd, g_fd, g_tight):
    rows.append(f"| {n} | {a:.6e} | {b:.6e} | {c:.6e} | {d:.6e} | "
                f"{abs(a - c) / abs(c):.1e} / {abs(a - d) / abs(d):.1e} |")
display(Markdown("\n".join(rows)))
print(f"J = {j_adj:.6f}; cost+gradient: adjoint {t_adj:.2f} s, forward {t_fwd:.2f} s, "
      f"central FD {t_fd:.2f} s")
"""),
    ("md", r"""
## Tuning

L-BFGS-B on the exact (adjoint) gradient, parameters scaled by their bounds. The history is
the cost after each iteration.
"""),
    ("code", r"""
res = tune(problem, max_iter=3 if SMALL else 30)
tuned_file = res.write(WORK / "tuned-controller.toml")
print(f"{res.status}: {res.iterations} iterations, {res.evaluations} evaluations, "
      f"{res.wall_time_s:.1f} s; wrote {tuned_file}")
for n, u, a, b, lo, hi in zip(res.names, res.units, res.theta0, res.theta, res.lower, res.upper):
    print(f"  {n:<5} {a:8.4g} -> {b:8.4g} {u:<4} bounds [{lo:g}, {hi:g}]")
fig, ax = plt.subplots(figsize=(6, 3.2))
ax.semilogy([h["iteration"] for h in res.history], [h["cost"] for h in res.history], "o-")
ax.set_xlabel("iteration [-]"); ax.set_ylabel("training cost J [-]")
ax.set_title("cost history"); ax.grid(True, which="both", alpha=0.3)
plt.show()
"""),
    ("code", r"""
rows = ["| scenario | J before | J after | " + " | ".join(TERMS) + " (after) | smooth min V/V_S |",
        "|---|---|---|" + "---|" * len(TERMS) + "---|"]
for n in res.before.per_scenario:
    t = res.after.terms[n]
    rows.append(f"| {n} | {res.before.per_scenario[n]:.4f} | {res.after.per_scenario[n]:.4f} | "
                + " | ".join(f"{t[k]:.2e}" for k in TERMS)
                + f" | {res.before.speed_ratio_smooth_min[n]:.3f} → "
                  f"{res.after.speed_ratio_smooth_min[n]:.3f} |")
rows.append(f"| **total** | **{res.before.total:.4f}** | **{res.after.total:.4f}** |"
            + " |" * len(TERMS) + " |")
display(Markdown("\n".join(rows)))
"""),
    ("md", r"""
## Responses before and after (shipped scenarios, not in the training set)

The decoupling steps of Sect. 4.1 (a +2 m/s speed step and a +10 m altitude step at 3000 m,
105 m/s; the training set has its own steps elsewhere) and, at full size, the stall-protection
climb of Sect. 4.2, simulated by `hera-sym sim`'s simulator with the default and the tuned
controller file.
"""),
    ("code", r"""
sim = simulator(ac)
c_default = sim.controller()
c_tuned = load_controller(ac.dataset.path, tuned_file)
names = ["decoupling-speed", "decoupling-altitude"] + ([] if SMALL else ["climb-stall-protection"])
runs = {n: {lab: sim.run(load_scenario(n), c) for lab, c in (("default", c_default),
                                                             ("tuned", c_tuned))}
        for n in names}
fig, axes = plt.subplots(len(names), 3, figsize=(12, 3.0 * len(names)), squeeze=False)
for row, n in zip(axes, names):
    for lab, st in (("default", "--"), ("tuned", "-")):
        r = runs[n][lab]
        row[0].plot(r.t, r.y["h"], st, label=lab)
        row[1].plot(r.t, r.y["V"], st, label=lab)
        row[2].plot(r.t, np.degrees(r.y["theta"]), st, label=lab)
    row[0].set_ylabel("h [m]"); row[1].set_ylabel("V [m/s]"); row[2].set_ylabel("θ [deg]")
    row[0].set_title(n)
    for a in row:
        a.set_xlabel("t [s]"); a.grid(alpha=0.3)
    row[0].legend()
fig.tight_layout()
plt.show()
"""),
    ("code", r"""
def decoupling(res, held, target):
    y = res.y[held]
    return float(np.max(np.abs(y - target))), float(abs(y[-1] - target))

lines = []
for lab in ("default", "tuned"):
    hs = decoupling(runs["decoupling-speed"][lab], "h", 3000.0)
    vs = decoupling(runs["decoupling-altitude"][lab], "V", 105.0)
    t_h = runs["decoupling-altitude"][lab]
    lines.append(f"- **{lab}**: speed step moves the altitude by at most {hs[0]:.3f} m "
                 f"({hs[1]:.4f} m at the end); altitude step moves the speed by at most "
                 f"{vs[0]:.4f} m/s ({vs[1]:.5f} m/s at the end); altitude error after 60 s "
                 f"{abs(t_h.y['h'][np.searchsorted(t_h.t, 60.0)] - 3010.0):.3f} m")
if not SMALL:
    for lab in ("default", "tuned"):
        s = runs["climb-stall-protection"][lab].summary()
        lines.append(f"- climb-stall-protection, {lab}: min V/V_S {s['min_speed_ratio_stall']:.3f}, "
                     f"θ max {s['max_theta_deg']:.2f}°, final {s['final_altitude_m']:.1f} m")
display(Markdown("\n".join(lines)))
"""),
    ("md", r"""
## Validation on the Monte Carlo campaign (runs the optimizer never saw)

The stall-protection campaign of Sect. 5 (`tables/campaigns/stall-protection.toml`), same seed
and the same drawn runs, once with the default and once with the tuned controller: Table 3
statistics side by side with the paper's, the altitude overshoot h_max/h_final and the
settling times. Target of the tuning: P1 of (V/V_S)_min ≥ 1.05 and its minimum ≥ 1.03 (paper
1.03 and 1.01), no larger 99th percentile of h_max/h_final.
"""),
    ("code", r"""
campaign = load_campaign()
runs_mc = 20 if SMALL else campaign.runs
stats, arrays = {}, {}
for lab, ctl in (("default", None), ("tuned", tuned_file)):
    camp = dataclasses.replace(campaign.with_overrides(runs=runs_mc),
                               controller=None if ctl is None else Path(ctl).resolve())
    t0 = time.perf_counter()
    out = run_campaign(camp, WORK / f"mc-{lab}", workers=1 if SMALL else None)
    stats[lab], arrays[lab] = out.statistics, out.arrays()
    print(f"{lab}: {out.statistics['finished']} runs finished, {out.statistics['failed']} "
          f"failed, {time.perf_counter() - t0:.0f} s")
ref = campaign.reference
rows = ["| observable | statistic | paper | default | tuned |", "|---|---|---|---|---|"]
for key in ("speed_ratio_min", "speed_ratio_final"):
    for st in ("mean", "std", "p1", "min"):
        paper = ref.get(key, {}).get(st)
        rows.append(f"| {key} | {st} | {'' if paper is None else f'{paper:.4g}'} | "
                    f"{stats['default'][key][st]:.4f} | {stats['tuned'][key][st]:.4f} |")
for lab_q, q in (("p50", 50), ("p99", 99), ("max", 100)):
    rows.append(f"| h_max/h_final | {lab_q} | | "
                + " | ".join(f"{np.percentile(arrays[l]['altitude_ratio_max'], q):.6f}"
                             for l in ("default", "tuned")) + " |")
for lab_q, q in (("p50", 50), ("p90", 90), ("max", 100)):
    rows.append(f"| settling time [s] | {lab_q} | | "
                + " | ".join(f"{np.nanpercentile(arrays[l]['settling_time_s'], q):.0f}"
                             for l in ("default", "tuned")) + " |")
rows.append("| unsettled runs | | | " + " | ".join(str(stats[l]["unsettled"])
                                                  for l in ("default", "tuned")) + " |")
display(Markdown("\n".join(rows)))
"""),
    ("code", r"""
fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
for lab, st in (("default", "step"), ("tuned", "step")):
    a = arrays[lab]
    axes[0].hist(a["speed_ratio_min"], bins=40, histtype=st, density=True, label=lab)
    axes[1].hist(a["altitude_ratio_max"], bins=40, histtype=st, density=True, label=lab)
    axes[2].hist(a["settling_time_s"][np.isfinite(a["settling_time_s"])], bins=40,
                 histtype=st, density=True, label=lab)
axes[0].axvline(1.05, color="k", lw=0.8, ls=":"); axes[0].axvline(1.03, color="r", lw=0.8, ls=":")
axes[0].set_xlabel("(V/V_S)_min [-]"); axes[1].set_xlabel("h_max/h_final [-]")
axes[2].set_xlabel("settling time [s]")
for a in axes:
    a.set_ylabel("density"); a.grid(alpha=0.3); a.legend()
fig.tight_layout()
plt.show()
p1 = stats["tuned"]["speed_ratio_min"]["p1"]; mn = stats["tuned"]["speed_ratio_min"]["min"]
p99 = {l: np.percentile(arrays[l]["altitude_ratio_max"], 99) for l in ("default", "tuned")}
verdict = ("meets" if p1 >= 1.05 and mn >= 1.03 and p99["tuned"] <= p99["default"] + 1e-6
           else "does not meet")
display(Markdown(f"Tuned controller on {runs_mc} runs: P1 of (V/V_S)_min = {p1:.4f}, minimum "
                 f"{mn:.4f}; 99th percentile of h_max/h_final {p99['tuned']:.6f} (default "
                 f"{p99['default']:.6f}): it **{verdict}** the target (P1 ≥ 1.05, min ≥ 1.03, "
                 "no larger overshoot)."))
"""),
]

if __name__ == "__main__":
    write(CELLS, OUT)
