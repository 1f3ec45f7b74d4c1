"""Write ``notebooks/02_flight_envelope.ipynb`` (stored without outputs).

    python notebooks/make_02.py

The notebook imports the installed ``hera_sym`` package. With ``HERA_SMALL=1`` in the
environment (the tests) it runs on coarse grids in a few seconds; without it, on full grids.
"""

from pathlib import Path

from nbbuild import write

OUT = Path(__file__).resolve().parent / "02_flight_envelope.ipynb"

CELLS = [
    ("md", r"""
# 02 — Flight envelope of the hybrid-electric regional aircraft

The flight envelope is the set of steady, wings-level flight conditions the aircraft can hold.
Its boundaries feed the envelope protection of the controller (paper Sect. 4.2–4.3, Eq. 23–25)
and define the Monte Carlo box of Sect. 5. Here every boundary is **one solve of a small NLP on
the plant itself**: the three steady force and moment equations ($\dot u = \dot w = \dot q = 0$
at $q = 0$) are constraints, and the objective picks the boundary — minimum speed (stall),
maximum speed at $\delta_T \le 1$, maximum flight-path angle $\gamma_{max}$, maximum rate of
climb, maximum altitude (ceilings). Because it is an NLP in CasADi, the derivative of each
boundary with respect to the design parameters comes out of the solver's multipliers.

Contents:

1. the level-flight envelope of the paper's **Fig. 16** (without the trajectories);
2. stall speed $V_S$ and $\gamma_{max}$ versus altitude for three masses, with the paper's
   observations checked numerically;
3. **design sensitivities** of the service ceiling and of the stall speed, checked against
   finite-difference re-solves;
4. the smooth **envelope tables** the controller reads, compared with direct solves.

Units: SI everywhere — speeds are true airspeed in m/s, altitudes in m (ISA), masses in kg,
angles in rad inside the code (the plots show degrees), powers in W. Set `HERA_SMALL=1` to run on
coarse grids (this is what the tests do); leave it unset for full-resolution figures.
"""),
    ("code", r"""
%matplotlib inline
import math
import os
import time

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display

from hera_sym import Aircraft
from hera_sym.model.atmosphere import density
from hera_sym.analysis.envelope import (DESIGN_PARAMS, SERVICE_ROC, ceilings, envelope, max_speed,
                               solve_boundary, stall_speed)
from hera_sym.control.envelope_schedule import (gamma_max, load_envelope_tables, protection_max_speed,
                                        protection_min_speed)
from hera_sym.plots.envelope import envelope_figure, roc_map
from hera_sym.analysis.trim import trim_batch

SMALL = os.environ.get("HERA_SMALL", "").strip() not in ("", "0")
N_ALT = 8 if SMALL else 40            # altitudes of the Fig. 16 envelope
N_ALT_MASS = 8 if SMALL else 30       # altitudes per mass in section 2
ROC_SPEEDS = np.linspace(50.0, 200.0, 21 if SMALL else 91)   # ROC map grid [m/s]
ROC_N_ALT = 10 if SMALL else 40

RHO0 = float(density(0.0))            # ISA sea-level density [kg/m^3]


def show(fig):
    # display a figure explicitly and close it (works whatever the matplotlib backend is)
    display(fig)
    plt.close(fig)


t_start = time.perf_counter()
ac = Aircraft.load()                  # bundled dataset tables/uera
prop = ac.const["propulsion"]
units = int(prop["units"])
print(f"MTOM = {ac.mtom:.0f} kg, zero-fuel mass m_0 = {ac.zero_fuel_mass:.0f} kg, "
      f"S = {ac.p_default[1]} m^2")
print(f"{units} units of P_TE = {prop['thermal_power_sl'] / 1e3:.0f} kW + "
      f"P_EM = {prop['electric_power'] / 1e3:.0f} kW")
print("design parameters p_default =", ac.p_default,
      "[m_0 kg, S m^2, lift scale, thermal power scale, electric power scale]")
print("small run" if SMALL else "full run")
"""),
    ("md", r"""
## 1. Level-flight envelope (paper Fig. 16)

At mass 26 000 kg. The curves, all at steady flight and 1 g:

* **stall speed** $V_S(h)$ (red): the smallest speed of level flight, reached at $C_{L,max}$;
  it grows with altitude because the true airspeed needed for the same dynamic pressure grows
  as $1/\sqrt{\rho}$;
* **maximum speed** $V_{max}(h)$ (solid blue): the smaller of the thrust-limited level speed
  at full throttle (dashed blue) and the operating limits $V_{MO}$ (a calibrated airspeed,
  hence a true airspeed growing with altitude) and $M_{MO}$ (dash-dot);
* **service ceiling** (magenta): the altitude where the best rate of climb has fallen to
  200 ft/min = 1.02 m/s (the paper's definition, Sect. 5), and the **absolute ceiling**
  (dashed) where it is zero and the minimum and maximum speeds meet;
* **contours of the maximum rate of climb** $V \sin\gamma$ at full throttle [m/s], computed
  only at steady points with $V \ge V_S$, and the **best-climb speed** $V_y$ (green) — the
  ridge of the contours that the paper's fastest climb (Sect. 4.3, trajectory S–E) follows.

Near the ceiling the minimum level speed (dotted red) leaves the stall line: thrust, not lift,
runs out first there.
"""),
    ("code", r"""
MASS = 26000.0  # [kg]
t0 = time.perf_counter()
env = envelope(ac, MASS, n_altitudes=N_ALT)
roc = roc_map(ac, env, speeds=ROC_SPEEDS, n_alt=ROC_N_ALT)
fig = envelope_figure(ac, env, roc=roc)
show(fig)
print(f"envelope + ROC map in {time.perf_counter() - t0:.1f} s")

s = env.summary()
for key in ("stall_speed_sl_mps", "max_roc_sl_mps", "gamma_max_sl_deg", "service_ceiling_m",
            "absolute_ceiling_m"):
    print(f"{key:22s} {s[key]:9.2f}")
print(f"{'max_speed_sl_mps':22s} {env.max_speed[0]:9.2f}  (thrust limit "
      f"{env.max_thrust_speed[0]:.1f}, V_MO {env.operating_speed[0]:.1f})")
print(f"{'best_climb_speed_sl':22s} {env.best_climb_speed[0]:9.2f}")
"""),
    ("md", r"""
Sanity checks of the figure (the notebook fails if one breaks): the speeds are ordered
$V_S \le V_y \le V_{max}$ below the service ceiling, the stall speed at sea level lies in the
paper's range, and the service ceiling is below the absolute ceiling, where the best rate of
climb is (by definition) 200 ft/min and 0.
"""),
    ("code", r"""
below = env.altitude <= env.service_ceiling.value
assert np.all(env.stall_speed[below] <= env.best_climb_speed[below])
assert np.all(env.best_climb_speed[below] <= env.max_speed[below])
assert np.all(np.diff(env.stall_speed) > 0.0), "V_S must grow with altitude"
assert 60.0 < env.stall_speed[0] < 75.0, env.stall_speed[0]
assert env.service_ceiling.value < env.absolute_ceiling.value
vy_sc = solve_boundary(ac, "roc", MASS, env.service_ceiling.value)
print(f"best ROC at the service ceiling: {vy_sc.value:.4f} m/s "
      f"(200 ft/min = {SERVICE_ROC:.4f} m/s)")
assert abs(vy_sc.value - SERVICE_ROC) < 1e-4
"""),
    ("md", r"""
## 2. Stall speed and maximum flight-path angle versus altitude and mass

**Stall speed.** In 1-g level flight the lift equals the weight,
$\tfrac12 \rho V^2 S\, C_{L,max} \approx m g$, so

$$V_S = \sqrt{\frac{2 m g}{\rho\, S\, C_{L,max}}}, \qquad
  V_S \sqrt{\rho} = \text{const at fixed mass}, \qquad V_S \propto \sqrt{m}.$$

$V_S\sqrt{\rho/\rho_0}$ is the *equivalent* stall speed (the reading of the airspeed indicator,
up to compressibility): one number per mass. Thrust helps a little ($T \sin\alpha$ carries some
weight), but the drag it balances scales with the dynamic pressure too, so the relation stays
exact in this model.

**Maximum flight-path angle.** In a steady climb $\sin\gamma = (T - D)/W$. A propeller at
(nearly) constant power gives $T \approx \eta P / V$, which grows as the speed falls, so the
excess thrust — and $\gamma_{max}$ — is largest at the slow end of the envelope: "the
theoretical limit $\gamma_{max}$ in climb (occurring at stall speed), decreasing with altitude"
(Sect. 4.2). It decreases with altitude because the thermal engine's power lapses with air
density, and with mass because $W$ grows. Strictly, the best angle sits at an angle of attack a
little below the stall angle, and in a climb the wing carries $W\cos\gamma - T\sin\alpha < W$,
so $V_{\gamma_{max}}$ is within a few per cent of the 1-g $V_S$ at low altitude; near the
ceiling it moves up towards the minimum-power speed.

Three masses: zero-fuel mass, a mid mass and MTOM.
"""),
    ("code", r"""
masses = [ac.zero_fuel_mass, 24800.0, ac.mtom]  # [kg]
envs = {m: envelope(ac, m, n_altitudes=N_ALT_MASS) for m in masses}

fig, axs = plt.subplots(1, 3, figsize=(16, 4.8))
for m, e in envs.items():
    sigma = np.array([float(density(h)) for h in e.altitude]) / RHO0
    line, = axs[0].plot(e.stall_speed, e.altitude / 1e3, lw=2, label=f"$V_S$, m = {m:.0f} kg")
    axs[0].plot(e.stall_speed * np.sqrt(sigma), e.altitude / 1e3, "--", color=line.get_color(),
                label=r"$V_S\sqrt{\sigma}$ (equivalent)")
    axs[1].plot(np.degrees(e.gamma_max), e.altitude / 1e3, lw=2, color=line.get_color(),
                label=f"m = {m:.0f} kg")
    axs[2].plot(e.gamma_max_speed / e.stall_speed, e.altitude / 1e3, lw=2,
                color=line.get_color(), label=f"m = {m:.0f} kg")
axs[0].set_xlabel("speed [m/s]")
axs[0].set_title("stall speed (true and equivalent airspeed)")
axs[1].set_xlabel(r"$\gamma_{max}$ [deg]")
axs[1].set_title(r"maximum flight-path angle, $\delta_T = 1$")
axs[2].set_xlabel(r"$V_{\gamma_{max}} / V_S$ [-]")
axs[2].set_title(r"speed of $\gamma_{max}$ relative to the 1-g stall speed")
axs[2].axvline(1.0, color="k", lw=0.8)
for ax in axs:
    ax.set_ylabel("altitude h [km]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
fig.tight_layout()
show(fig)
"""),
    ("md", r"""
The flight-path angle at full throttle over the whole speed range, for MTOM at a few
altitudes (one mapped Newton solve, `trim_batch(..., throttle=1)`): each curve starts at the
slowest steady point (a little below the 1-g $V_S$ at sea level, since the wing carries less
than $W$ in a climb), peaks close to $V/V_S = 1$ — at altitude after a short rise, where the drag
near $C_{L,max}$ grows fast — and falls towards high speed. The marker is the NLP's
$\gamma_{max}$.
"""),
    ("code", r"""
e = envs[ac.mtom]
alts = [0.0, 3000.0, 6000.0, 9000.0] if not SMALL else [0.0, 6000.0]
ratio = np.linspace(0.9, 2.4, 30 if SMALL else 120)
fig, ax = plt.subplots(figsize=(7.5, 4.5))
for h in alts:
    vs = stall_speed(ac, h, ac.mtom).value
    tb = trim_batch(ac, ratio * vs, h, ac.mtom, throttle=1.0)
    g = np.where(tb["success"], np.degrees(tb["gamma"]), np.nan)
    line, = ax.plot(ratio, g, label=f"h = {h:.0f} m, $V_S$ = {vs:.1f} m/s")
    gm = solve_boundary(ac, "gamma_max", ac.mtom, h)
    ax.plot(gm.speed / vs, math.degrees(gm.value), "o", color=line.get_color())
ax.set_xlabel(r"$V / V_S$ [-]")
ax.set_ylabel(r"$\gamma$ at $\delta_T = 1$ [deg]")
ax.set_title(f"Full-throttle climb angle, m = {ac.mtom:.0f} kg")
ax.grid(alpha=0.3)
ax.legend(fontsize=8)
fig.tight_layout()
show(fig)
"""),
    ("md", r"""
The paper's observations, checked numerically (the cell fails if the physics breaks):

* $\gamma_{max}$ decreases monotonically with altitude, and with mass;
* $\gamma_{max}$ occurs at (close to) the stall speed: $0.95 \le V_{\gamma_{max}}/V_S \le 1.10$
  up to 6000 m, and much closer to $V_S$ than the best-climb speed $V_y$ is;
* $V_S\sqrt{\rho}$ is constant over altitude at fixed mass (relative spread below 0.5 %);
* $V_S \propto \sqrt m$: the equivalent stall speeds of the three masses scale as $\sqrt m$
  (within 0.5 %).
"""),
    ("code", r"""
eas = {}
print(f"{'mass [kg]':>10s} {'V_S,e [m/s]':>12s} {'spread':>9s} {'V_S,e/sqrt(m)':>14s} "
      f"{'gamma_max(0) [deg]':>19s} {'V_gmax/V_S (h<=6 km)':>22s}")
for m, e in envs.items():
    rho = np.array([float(density(h)) for h in e.altitude])
    ve = e.stall_speed * np.sqrt(rho / RHO0)   # equivalent stall speed [m/s]
    spread = (ve.max() - ve.min()) / ve.mean()
    eas[m] = ve.mean()
    low = e.altitude <= 6000.0
    r = e.gamma_max_speed[low] / e.stall_speed[low]
    print(f"{m:10.0f} {ve.mean():12.3f} {spread:9.1e} {ve.mean() / math.sqrt(m):14.5f} "
          f"{math.degrees(e.gamma_max[0]):19.2f} {r.min():10.3f} .. {r.max():.3f}")
    assert np.all(np.diff(e.gamma_max) < 0.0), "gamma_max must decrease with altitude"
    assert np.all((r >= 0.95) & (r <= 1.10)), r
    dv_gamma = e.gamma_max_speed[low] - e.stall_speed[low]
    dv_climb = e.best_climb_speed[low] - e.stall_speed[low]
    assert np.all(np.abs(dv_gamma) < 0.5 * dv_climb), "gamma_max should sit near V_S, not V_y"
    assert spread < 5e-3, f"V_S sqrt(rho) not constant at {m} kg: spread {spread:.2e}"
g0 = [envs[m].gamma_max[0] for m in masses]
assert np.all(np.diff(g0) < 0.0), "gamma_max must decrease with mass"
for m in masses[1:]:
    ratio_v, ratio_m = eas[m] / eas[masses[0]], math.sqrt(m / masses[0])
    print(f"V_S,e({m:.0f}) / V_S,e({masses[0]:.0f}) = {ratio_v:.5f}, "
          f"sqrt(mass ratio) = {ratio_m:.5f}")
    assert abs(ratio_v / ratio_m - 1.0) < 5e-3
h6 = stall_speed(ac, 6000.0, MASS).value
print(f"V_S at 6000 m, {MASS:.0f} kg: {h6:.1f} m/s (the paper's 82 m/s climb of Sect. 4.2 "
      f"ends slightly below the level-flight stall speed)")
"""),
    ("md", r"""
## 3. Design sensitivities of the envelope

Each boundary is the optimal value $J^*(p)$ of an NLP whose parameters include the design
vector `p = ac.p_default` = [zero-fuel mass $m_0$ kg, wing area $S$ m², lift scale (multiplies
the $C_L$ table) -, thermal power scale -, electric power scale -]. By the envelope theorem,
$dJ^*/dp = \partial \mathcal L / \partial p$ at the optimum, which IPOPT/CasADi return as the
multipliers `lam_p`: one solve gives the boundary *and* its gradient. `Boundary.sensitivities`
reports them as $d(\text{value})/d(\text{parameter})$ in SI, keyed by `DESIGN_PARAMS`:

| key | per | meaning |
|---|---|---|
| `mass_kg` | kg | of mass added to $m_0$ at fixed fuel (= per kg of total mass) |
| `wing_area_m2` | m² | of wing area |
| `lift_scale` | unit | of the $C_L$ multiplier (1.0 = the table) |
| `thermal_power_w` | W | of rated thermal-engine power **per unit** (sea level) |
| `electric_power_w` | W | of rated electric-motor power **per unit** |

Below: the service ceiling at 26 000 kg (m per ...), and the sea-level stall speed at MTOM
(m/s per ...).
"""),
    ("code", r"""
service, absolute = ceilings(ac, MASS)
vs_sl = stall_speed(ac, 0.0, ac.mtom)
per = {"mass_kg": "per kg", "wing_area_m2": "per m^2", "lift_scale": "per unit of scale",
       "thermal_power_w": "per W of each engine", "electric_power_w": "per W of each motor"}
print(f"service ceiling {service.value:.1f} m at {MASS:.0f} kg;  "
      f"V_S {vs_sl.value:.3f} m/s at sea level, {ac.mtom:.0f} kg")
print(f"{'parameter':18s} {'d ceiling [m]':>14s} {'d V_S [m/s]':>14s}")
for k in DESIGN_PARAMS:
    print(f"{k:18s} {service.sensitivities[k]:14.5g} {vs_sl.sensitivities[k]:14.5g}  {per[k]}")
"""),
    ("md", r"""
The stall speed is aerodynamic — power does not appear in it (its power sensitivities are zero
to round-off) — and the NLP's gradient reproduces the textbook derivatives of
$V_S = \sqrt{2mg/(\rho S C_{L,max})}$: $\partial V_S/\partial S = -V_S/(2S)$ and
$\partial V_S/\partial m = V_S/(2m)$. The ceiling, on the other hand, is set by the power that
is left at altitude.

**How much ceiling does 100 kW of power buy?** The linear prediction is sensitivity × $10^5$ W.
We compare it with a re-solve of the ceiling at the changed design: for the electric motor
`p[4]` += 100 kW / 765 kW (the scale multiplies the rated power of each unit, so this is
+100 kW per motor, +200 kW installed), likewise `p[3]` for the thermal engines; for the wing
area `p[1]` += 1 m²; for the mass the total mass argument += 100 kg. A small-step central
difference (1 % of each step) checks the gradient itself; the difference between it and the
one-sided large step is the curvature of the boundary.
"""),
    ("code", r"""
P_TE, P_EM = prop["thermal_power_sl"], prop["electric_power"]
p0 = np.asarray(ac.p_default, float)


def resolve(kind, index=None, step=0.0, dmass=0.0):
    # boundary value after changing p[index] by step (or the total mass by dmass)
    p = p0.copy()
    if index is not None:
        p[index] += step
    if kind == "ceiling":
        return ceilings(ac, MASS + dmass, p=p)[0].value
    return stall_speed(ac, 0.0, ac.mtom + dmass, p=p).value


# (label, sensitivity key, change in SI units, index into p (None: total mass), change of p[index])
cases = [
    ("+100 kW electric per unit", "electric_power_w", 1e5, 4, 1e5 / P_EM),
    ("+100 kW thermal per unit", "thermal_power_w", 1e5, 3, 1e5 / P_TE),
    ("+1 m^2 wing area", "wing_area_m2", 1.0, 1, 1.0),
    ("+100 kg mass", "mass_kg", 100.0, None, 100.0),
]
rows = []
for kind, base in (("ceiling", service), ("stall", vs_sl)):
    u = "m" if kind == "ceiling" else "m/s"
    print(f"\n{'service ceiling' if kind == 'ceiling' else 'sea-level stall speed'} "
          f"[{u}]: linear prediction (sensitivity x change) vs re-solve")
    print(f"  {'change':28s} {'linear':>10s} {'re-solve':>10s} {'ratio':>7s} "
          f"{'d/dp central':>13s} {'d/dp NLP':>13s}")
    for label, key, dsi, idx, dp in cases:
        lin = base.sensitivities[key] * dsi
        if idx is None:
            fd = resolve(kind, dmass=dp) - base.value
            small = (resolve(kind, dmass=0.01 * dp) - resolve(kind, dmass=-0.01 * dp)) \
                / (0.02 * dsi)
        else:
            fd = resolve(kind, idx, dp) - base.value
            small = (resolve(kind, idx, 0.01 * dp) - resolve(kind, idx, -0.01 * dp)) \
                / (0.02 * dsi)
        ratio = f"{fd / lin:7.3f}" if abs(lin) > 1e-9 else f"{'-':>7s}"
        print(f"  {label:28s} {lin:10.4g} {fd:10.4g} {ratio} {small:13.5g} "
              f"{base.sensitivities[key]:13.5g}")
        rows.append((kind, key, lin, fd, small, base.sensitivities[key]))
"""),
    ("md", r"""
Checks: the NLP gradient agrees with the small-step central difference to 0.5 % (or to
round-off where it is zero), the 100 kW / 1 m² / 100 kg predictions agree with the re-solves
to 5 %, and the stall-speed gradient matches the closed-form derivatives.
"""),
    ("code", r"""
for kind, key, lin, fd, small, sens in rows:
    scale = max(abs(sens), abs(small))
    if kind == "stall" and key.endswith("power_w"):
        assert abs(sens) < 1e-9 and abs(small) < 1e-9, (kind, key, sens, small)
        continue
    assert abs(small - sens) <= 5e-3 * scale, (kind, key, small, sens)
    assert abs(fd - lin) <= 0.05 * abs(lin), (kind, key, fd, lin)
S = p0[1]
assert abs(vs_sl.sensitivities["wing_area_m2"] / (-vs_sl.value / (2 * S)) - 1) < 1e-3
assert abs(vs_sl.sensitivities["mass_kg"] / (vs_sl.value / (2 * ac.mtom)) - 1) < 1e-3
e_m = service.sensitivities["electric_power_w"] * 1e5
t_m = service.sensitivities["thermal_power_w"] * 1e5
print(f"100 kW per unit buys {e_m:.0f} m of service ceiling as electric power and "
      f"{t_m:.0f} m as thermal power")
assert e_m > t_m > 0.0
"""),
    ("md", r"""
Reading the numbers: a kilowatt of electric power buys about three times as much ceiling as a
kilowatt of (sea-level rated) thermal power, because near the ceiling the thermal engine has
lapsed to about a quarter of its rating ($\sigma^{1.25}$, see `tables/README.md`) while the
electric motor keeps about 85 % of its own (fuel-cell lapse $1.5\cdot10^{-5}$ per m); extra wing
area lowers the stall speed and raises the ceiling (more lift at the same dynamic pressure,
lower induced drag); extra mass costs ceiling, about 0.4 m per kg here. The one-sided 100 kW
re-solve is a little below the linear prediction: the ceiling is concave in power (diminishing
returns).

Note on the mass parameter: `mass_kg` is the derivative with respect to `p[0]` *at fixed fuel
masses*, i.e. with respect to the total mass. `solve_boundary(..., mass, p=p)` takes the
**total** mass and derives the fuel as `mass - p[0]`, so changing `p[0]` alone at a fixed total
mass re-splits the fuel and leaves the boundary unchanged; to check `mass_kg` change the mass
argument, as done above.
"""),
    ("md", r"""
## 4. The controller's envelope tables

The envelope protection needs $V_{min}(h, m)$, $V_{max}(h, m)$, $V_y(h, m)$ and
$\gamma_{max}(h, V, m)$ inside the closed loop, where an NLP solve is not an option. Each limit
is tabulated alone (`hera-sym envelope --write-tables DIR`) on a grid of 0–10 000 m and five masses
from $m_0$ to MTOM: the 1-g stall speed $V_S$, the full-throttle minimum level speed, the
thrust-limited maximum speed, $V_y$, and $\gamma_{max}$ over $V/V_S$. They are read back as
B-spline interpolants (`load_envelope_tables`). The protection's $V_{min}$ is the smooth max of
$V_S$ and the minimum level speed (they differ only near the ceiling), its $V_{max}$ the smooth
min of the thrust limit and $V_{MO}/M_{MO}$ (computed from the atmosphere), so no table has to
follow a corner. Compared here with direct solves at points off the grid:
"""),
    ("code", r"""
ts = load_envelope_tables(ac.dataset.path)
points = [(500.0, 23500.0), (3700.0, 25300.0), (6500.0, 26900.0), (8300.0, 27400.0)]
if SMALL:
    points = points[::2]
print(f"{'h [m]':>7s} {'m [kg]':>7s} | {'V_min tab/NLP [m/s]':>20s} | "
      f"{'V_max tab/NLP [m/s]':>20s} | {'V_y tab/NLP [m/s]':>18s} | "
      f"{'gamma_max(V_y) tab/trim [deg]':>30s}")
for h, m in points:
    vs = max(stall_speed(ac, h, m).value, solve_boundary(ac, "min_level", m, h).value)
    vmax = max_speed(ac, h, m)[0]
    vy = solve_boundary(ac, "roc", m, h).speed
    g_vy = trim_batch(ac, vy, h, m, throttle=1.0)["gamma"][0]
    tab = {"V_min": float(protection_min_speed(ts, h, m)),
           "V_max": float(protection_max_speed(ts, h, m)), "V_y": float(ts("V_y", h, m))}
    g_tab = float(gamma_max(ts, h, vy, m))
    print(f"{h:7.0f} {m:7.0f} | {tab['V_min']:9.2f} {vs:9.2f} | {tab['V_max']:9.2f} "
          f"{vmax:9.2f} | {tab['V_y']:8.2f} {vy:8.2f} | {math.degrees(g_tab):14.3f} "
          f"{math.degrees(g_vy):14.3f}")
    assert abs(tab["V_min"] / vs - 1.0) < 0.01
    assert abs(tab["V_max"] / vmax - 1.0) < 0.005
    assert abs(tab["V_y"] / vy - 1.0) < 0.02
    assert abs(g_tab - g_vy) < math.radians(0.5)
print(f"\nnotebook ran in {time.perf_counter() - t_start:.1f} s")
"""),
    ("md", r"""
The tables reproduce the solves to about 1e-5 (V_S, V_y) and 0.1 % (the minimum level and
thrust-limited speeds, near the ceiling) and a few hundredths of a degree in flight-path angle;
the smooth max/min sits 0.17 m/s on the safe side where the two limits meet. Regenerate them
after any change to the aircraft data.
"""),
]


def main():
    write(CELLS, OUT)


if __name__ == "__main__":
    main()
