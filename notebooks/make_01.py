"""Write ``notebooks/01_trim_and_linearization.ipynb`` (stored without outputs).

    python notebooks/make_01.py

The notebook imports the installed ``hera_sym`` package. With ``HERA_SMALL=1`` in the
environment (the tests) it runs on coarse grids in a few seconds; without it, on full grids.
"""

from pathlib import Path

from nbbuild import write

OUT = Path(__file__).resolve().parent / "01_trim_and_linearization.ipynb"

CELLS = [
    ("md", r"""
# 01 — Trim and linearization of the hybrid-electric regional aircraft

This notebook shows the steady flight of the UERA-class aircraft of the paper (Table 1) and the
data behind it:

1. **trim curves** — angle of attack, elevator and throttle versus true airspeed at several
   altitudes (one mapped Newton solve for the whole grid, `trim_batch`);
2. **aerodynamic tables** — $C_D$, $C_L$ and $C_M$ versus $\alpha$ for several elevator
   deflections, as in the paper's Figs. 20–21 (Appendix A);
3. **thrust deck** — thrust per propeller over (V, $P_{sh}$) at sea level and 6000 m, maximum
   available thrust over (V, h) at $\delta_T = 1$, and the hybridization factor $\Phi(\delta_T)$,
   as in Fig. 22 (Appendix B);
4. **longitudinal modes** — short period and phugoid (natural frequency, damping ratio, period)
   over speed, from the exact CasADi Jacobians at each trim point.

Units: SI everywhere (m, s, kg, N, W, rad) except where a name says otherwise; the plots show
angles in degrees, as the tables do. The data are the representative dataset in `tables/uera/`
(see `tables/README.md` for every assumption behind them).

Set the environment variable `HERA_SMALL=1` to run on coarse grids (this is what the tests do);
leave it unset for the full-resolution figures.
"""),
    ("code", r"""
%matplotlib inline
import math
import os

import matplotlib.pyplot as plt
import numpy as np

from hera_sym import Aircraft, TrimError, trim_batch
from hera_sym.analysis.linearize import linearize, matrices, modes
from hera_sym.analysis.trim import trim

SMALL = os.environ.get("HERA_SMALL", "").strip() not in ("", "0")
plt.rcParams.update({"figure.dpi": 90, "axes.grid": True, "grid.alpha": 0.3})

ac = Aircraft.load()          # bundled dataset tables/uera (B-spline fits cached on disk)
units = int(ac.const["propulsion"]["units"])
mass = 26000.0                # total mass used throughout [kg]
geo, prop = ac.const["geometry"], ac.const["propulsion"]
print(f"S = {geo['wing_area']} m^2, b = {geo['wing_span']} m, c = {geo['mean_chord']} m, "
      f"MTOM = {ac.mtom:.0f} kg, m_0 = {ac.zero_fuel_mass:.0f} kg")
print(f"{units} units of P_TE = {prop['thermal_power_sl'] / 1e3:.0f} kW + "
      f"P_EM = {prop['electric_power'] / 1e3:.0f} kW, eta_GB = {prop['gearbox_efficiency']}")
print("small run" if SMALL else "full run")
"""),
    ("md", r"""
## One trim point and its linear model

`trim` returns an `OperatingPoint` (it unpacks as `x, u = op`); `linearize` returns a
`control.StateSpace` whose states and inputs carry their units. Cruise of the paper's mission
(Table 2, phase C): 6000 m, 140 m/s true airspeed, level flight.
"""),
    ("code", r"""
op = trim(ac, speed=140.0, altitude=6000.0, mass=mass)
x, u = op
s = op.summary()
for key in ("alpha_deg", "elevator_deg", "throttle", "hybridization", "thrust_n", "mach",
            "cas_mps", "fuel_flow_kerosene_kgps", "fuel_flow_h2_kgps", "residual_norm"):
    print(f"{key:26s} {s[key]: .5g}")

sys_lin = linearize(ac, op)
print("states:", ", ".join(f"{n} [{sys_lin.signal_units[n]}]" for n in sys_lin.state_labels))
print("inputs:", ", ".join(f"{n} [{sys_lin.signal_units[n]}]" for n in sys_lin.input_labels))
for m in modes(matrices(ac, x, u)[0]):
    print(f"{m.name:13s} wn = {m.wn_radps:.3f} rad/s, zeta = {m.zeta:.3f}, "
          f"period = {m.period_s:.1f} s")
"""),
    ("md", r"""
A request the aircraft cannot fly raises `TrimError`, whose message names the violated limit
and by how much (here a speed below the 1-g stall speed, and a level flight beyond the
available power).
"""),
    ("code", r"""
for request in (dict(speed=55.0, altitude=0.0), dict(speed=200.0, altitude=6000.0)):
    try:
        trim(ac, mass=mass, **request)
    except TrimError as err:
        print(f"[{err.limit}] {err}")
"""),
    ("md", r"""
## Trim curves

Level flight ($\gamma = 0$) at mass 26 000 kg. All points are solved at once by `trim_batch`
(one mapped Newton rootfinder). Points that did not converge, or that need
$\delta_T \notin [0, 1]$ or an angle of attack beyond the stall angle of the $C_L$ table, are
masked (`success` is False) — so the left end of each curve is the stall speed and the right
end is the maximum level speed at full throttle. The dotted lines on the throttle panel mark
the operating limit $\min(V_{MO}, M_{MO})$ (250 kt CAS, Mach 0.55) as a true airspeed at each
altitude; the aircraft can fly faster than that at sea level, but is not allowed to.
"""),
    ("code", r"""
def plant_outputs(alpha, delta_e, delta_T, speed, altitude, mass, gamma=0.0):
    # Plant outputs (dict of arrays) at steady states built from trim variables:
    # x = [V cos(alpha), V sin(alpha), q = 0, x_E = 0, z_E = -h, theta = alpha + gamma, m_ker, m_H2]
    alpha, delta_e, delta_T, speed, altitude, mass, gamma = np.broadcast_arrays(
        *(np.asarray(v, float) for v in (alpha, delta_e, delta_T, speed, altitude, mass, gamma)))
    m_ker, m_h2 = ac.fuel_split(mass)
    xs = np.vstack([speed * np.cos(alpha), speed * np.sin(alpha), 0 * speed, 0 * speed,
                    -altitude, alpha + gamma, m_ker, m_h2])
    us = np.vstack([delta_e, delta_T])
    res = ac.outputs.map(speed.size)(x=xs, u=us, p=ac.p_default)
    return {k: np.array(v).ravel() for k, v in res.items()}


n_speed = 16 if SMALL else 80
altitudes = [0.0, 6000.0] if SMALL else [0.0, 3000.0, 6000.0, 8000.0, 10000.0]
speeds = np.linspace(55.0, 200.0, n_speed)
VV, HH = np.meshgrid(speeds, altitudes)
tb = trim_batch(ac, VV.ravel(), HH.ravel(), mass)
ok = tb["success"]
outs = plant_outputs(tb["alpha"], tb["delta_e"], tb["delta_T"], tb["speed"], tb["altitude"],
                     tb["mass"])
print(f"{ok.sum()} of {ok.size} points trimmed")


def masked(values):
    return np.where(ok, values, np.nan).reshape(VV.shape)


panels = [(np.degrees(tb["alpha"]), r"$\alpha$ [deg]"),
          (np.degrees(tb["delta_e"]), r"$\delta_e$ [deg]"),
          (tb["delta_T"], r"$\delta_T$ [-]"),
          (outs["Phi"], r"$\Phi = P_{EM}/(P_{TE}+P_{EM})$ [-]")]
fig, axs = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
v_mo, m_mo = ac.const["limits"]["max_operating_cas"], ac.const["limits"]["max_operating_mach"]
cas, mach = outs["cas"].reshape(VV.shape), outs["mach"].reshape(VV.shape)
for ax, (vals, label) in zip(axs.flat, panels):
    for i, h in enumerate(altitudes):
        line, = ax.plot(speeds, masked(vals)[i], label=f"h = {h:.0f} m")
        # operating limit as TAS: CAS and Mach grow monotonically with V at fixed h
        v_lim = min(np.interp(v_mo, cas[i], speeds, right=np.inf),
                    np.interp(m_mo, mach[i], speeds, right=np.inf))
        if ax is axs[1, 0] and v_lim < speeds[-1]:
            ax.axvline(v_lim, color=line.get_color(), ls=":", lw=1)
    ax.set_ylabel(label)
for ax in axs[1]:
    ax.set_xlabel("true airspeed V [m/s]")
axs[0, 0].legend()
fig.suptitle(f"Level-flight trim, m = {mass:.0f} kg (dotted: $V_{{MO}}$ = {v_mo} m/s CAS "
             f"or $M_{{MO}}$ = {m_mo})")
fig.tight_layout()
plt.show()
"""),
    ("md", r"""
The throttle curves have the classical bucket shape of a propeller aircraft: the minimum
shaft power is needed near the speed of maximum $C_L^{3/2}/C_D$, and the drag rise at low speed
(induced drag, then stall) and at high speed (parasite drag) both need more power. The
hybridization factor sits at 0.6–0.7 while the electric motor is below its power limit and falls
once it saturates at high throttle (the thermal engine then supplies all the extra power).
"""),
    ("md", r"""
## Aerodynamic tables (paper Figs. 20–21)

Straight from the data (`ac.dataset.tables`, the breakpoints of the CSV files, angles in
degrees as in Appendix A). Drag and lift versus $\alpha$ for several elevator deflections
(Fig. 20), pitching moment about the reference point (Fig. 21). The elevator limits of
`aircraft.toml` are −25° / +20°; the data reach ±30° with the deflection effect saturating
smoothly. The grey band is the flyable range of $\alpha$ (zero lift to the stall angle).
"""),
    ("code", r"""
tab = ac.dataset.tables
alpha_deg, de_deg = tab["CL"].axes
de_show = [-25.0, -15.0, -5.0, 0.0, 10.0, 20.0]
cols = [int(np.argmin(np.abs(de_deg - d))) for d in de_show]
colors = plt.cm.coolwarm(np.linspace(0.0, 1.0, len(cols)))
j0 = int(np.argmin(np.abs(de_deg)))
cl0, cd0 = tab["CL"].values[:, j0], tab["CD"].values[:, j0]
i_max = int(np.argmax(cl0))
a_stall = alpha_deg[i_max]
a_zero = np.interp(0.0, cl0[:i_max + 1], alpha_deg[:i_max + 1])  # zero-lift angle [deg]

fig, axs = plt.subplots(1, 3, figsize=(15, 4.5))
for name, ax, label in (("CD", axs[0], "$C_D$ [-]"), ("CL", axs[1], "$C_L$ [-]"),
                        ("CM", axs[2], "$C_M$ [-]")):
    for j, c in zip(cols, colors):
        ax.plot(alpha_deg, tab[name].values[:, j], ".-", ms=3, color=c,
                label=fr"$\delta_e$ = {de_deg[j]:g}°")
    ax.axvspan(a_zero, a_stall, color="0.9", zorder=0)
    ax.set_xlabel(r"angle of attack $\alpha$ [deg]")
    ax.set_ylabel(label)
ins = axs[0].inset_axes([0.12, 0.45, 0.42, 0.45])  # zoom on the attached-flow polar
for j, c in zip(cols, colors):
    ins.plot(alpha_deg, tab["CD"].values[:, j], ".-", ms=2, color=c)
ins.set_xlim(-5.0, 16.0)
ins.set_ylim(0.0, 0.15)
ins.tick_params(labelsize=7)
axs[0].set_title("drag (Fig. 20 left)")
axs[1].set_title("lift (Fig. 20 right)")
axs[2].set_title("pitching moment (Fig. 21)")
axs[2].axhline(0.0, color="k", lw=0.8)
axs[1].legend(fontsize=8)
fig.tight_layout()
plt.show()

att = (alpha_deg >= a_zero) & (alpha_deg <= a_stall)
k = int(np.argmax(cl0[att] / cd0[att]))
print(f"C_L,max = {cl0.max():.3f} at alpha = {a_stall:g} deg (delta_e = 0); "
      f"C_L/C_D max = {(cl0[att] / cd0[att])[k]:.1f} at alpha = {alpha_deg[att][k]:g} deg")
"""),
    ("md", r"""
Reading the plots: the lift is linear up to about 12°, rounds off to $C_{L,max} \approx 1.6$
near 15° and falls towards the flat-plate value beyond (Beard's blending); negative
(trailing-edge-up) elevator reduces lift. Drag is a parabolic polar in the attached range and
grows like a flat plate ($1.9 \sin^2\alpha$) after the stall. $C_M$ falls with $\alpha$
(static stability) and breaks nose-down after the stall; trailing-edge-up elevator
($\delta_e < 0$) gives nose-up moment, which is why the trim elevator above is negative.
"""),
    ("md", r"""
## Thrust deck (paper Fig. 22)

(a, b) Thrust of one propeller [kN] over true airspeed and shaft power per unit
$P_{sh} = \eta_{GB}(P_{TE} + P_{EM})$, straight from the thrust table (an actuator disk with at
most 85 % efficiency), at sea level and at 6000 m. The dashed line is the maximum shaft power
$\eta_{GB}(P_{TE,max} + P_{EM,max})$ at that altitude: the deck above it is never reached.
"""),
    ("code", r"""
tt = tab["thrust"]
v_ax, p_ax, h_ax = tt.axes
pmask = (p_ax >= 0.0) & (p_ax <= 3.2e6)
vmask = v_ax <= 220.0
v_line = np.linspace(10.0, 220.0, 12 if SMALL else 60)
levels = np.arange(0.0, tt.values[np.ix_(vmask, pmask)].max() / 1e3 + 2.5, 2.5)  # [kN]
fig, axs = plt.subplots(1, 2, figsize=(13, 4.8), sharey=True)
for ax, h, lab in zip(axs, (0.0, 6000.0), ("(a) sea level", "(b) h = 6000 m")):
    kh = int(np.argmin(np.abs(h_ax - h)))
    thr = tt.values[np.ix_(vmask, pmask, [kh])][:, :, 0] / 1e3
    cs = ax.contourf(v_ax[vmask], p_ax[pmask] / 1e6, thr.T, levels=levels, cmap="viridis")
    cl = ax.contour(v_ax[vmask], p_ax[pmask] / 1e6, thr.T, levels=levels[::4], colors="k",
                    linewidths=0.4)
    ax.clabel(cl, fmt="%.0f", fontsize=7)
    full = plant_outputs(0.0, 0.0, 1.0, v_line, h, mass)
    ax.plot(v_line, full["P_sh"] / 1e6, "w--", lw=2, label=r"$P_{sh}$ at $\delta_T = 1$")
    fig.colorbar(cs, ax=ax, label="thrust per propeller [kN]")
    ax.set_title(lab)
    ax.set_xlabel("true airspeed V [m/s]")
    ax.legend(loc="upper right")
axs[0].set_ylabel("shaft power per unit $P_{sh}$ [MW]")
fig.tight_layout()
plt.show()
"""),
    ("md", r"""
(c) Maximum available thrust per propulsive unit $T_{max}(V, h)$: the plant's thrust output at
$\delta_T = 1$, i.e. through the whole chain — thermal lapse $P_{TE,max}(h, M)$, electric motor
$P_{EM,max}$, gearbox, and the propeller table. (d) Hybridization factor $\Phi(\delta_T)$ from
the plant at two flight conditions, and the table averaged over the envelope's altitudes and
Mach numbers (the paper's Fig. 22d is such an average); on the right, the thermal and electric
shaft powers per unit at 6000 m: the motor is off at idle and reaches its maximum (boost) at
full throttle.
"""),
    ("code", r"""
nv, nh = (14, 9) if SMALL else (70, 41)
vg, hg = np.meshgrid(np.linspace(20.0, 200.0, nv), np.linspace(0.0, 10000.0, nh))
full = plant_outputs(0.0, 0.0, 1.0, vg.ravel(), hg.ravel(), mass)
tmax = (full["thrust"] / units).reshape(vg.shape) / 1e3

fig, axs = plt.subplots(1, 3, figsize=(16, 4.6))
cs = axs[0].contourf(vg, hg / 1e3, tmax, levels=20, cmap="viridis")
cl = axs[0].contour(vg, hg / 1e3, tmax, levels=10, colors="k", linewidths=0.4)
axs[0].clabel(cl, fmt="%.0f", fontsize=7)
fig.colorbar(cs, ax=axs[0], label="$T_{max}$ per unit [kN]")
axs[0].set_xlabel("true airspeed V [m/s]")
axs[0].set_ylabel("altitude h [km]")
axs[0].set_title(r"(c) maximum available thrust, $\delta_T = 1$")

dts = np.linspace(0.0, 1.0, 26 if SMALL else 201)
for h, v in ((0.0, 100.0), (6000.0, 140.0)):
    o = plant_outputs(0.0, 0.0, dts, v, h, mass)
    axs[1].plot(dts, o["Phi"], label=f"plant, h = {h:.0f} m, V = {v:.0f} m/s")
ph = tab["Phi"]
th_ax, hp_ax, m_ax = ph.axes
# the table reaches past idle and full throttle and below sea level (rows for trim
# diagnostics); average the physical part only
sel_t = (th_ax >= -1e-9) & (th_ax <= 1.0 + 1e-9)
sel_h = (hp_ax >= 0.0) & (hp_ax <= 8000.0)
sel_m = (m_ax >= 0.2) & (m_ax <= 0.5)
phi_avg = ph.values[np.ix_(sel_t, sel_h, sel_m)].mean(axis=(1, 2))
axs[1].plot(th_ax[sel_t], phi_avg, "k.-", lw=2, label="table, mean over 0–8 km, M 0.2–0.5")
axs[1].set_xlabel(r"throttle $\delta_T$ [-]")
axs[1].set_ylabel(r"$\Phi$ [-]")
axs[1].set_title(r"(d) hybridization factor")
axs[1].legend(fontsize=8)

o = plant_outputs(0.0, 0.0, dts, 140.0, 6000.0, mass)
axs[2].plot(dts, o["P_TE"] / 1e3, label="$P_{TE}$ thermal engine")
axs[2].plot(dts, o["P_EM"] / 1e3, label="$P_{EM}$ electric motor")
axs[2].axhline(o["P_EM_max"][0] / 1e3, color="C1", ls=":", label="$P_{EM,max}$")
axs[2].axhline(o["P_TE_max"][0] / 1e3, color="C0", ls=":", label="$P_{TE,max}$(6000 m, M)")
axs[2].set_xlabel(r"throttle $\delta_T$ [-]")
axs[2].set_ylabel("shaft power per unit [kW]")
axs[2].set_title("power split, h = 6000 m, V = 140 m/s")
axs[2].legend(fontsize=8)
fig.tight_layout()
plt.show()
print(f"T_max per unit: {tmax[0, 0]:.1f} kN at V = {vg[0, 0]:.0f} m/s, sea level; "
      f"{tmax[-1, -1]:.1f} kN at V = {vg[-1, -1]:.0f} m/s, {hg[-1, -1]:.0f} m")
"""),
    ("md", r"""
The maximum thrust falls with speed (a propeller at constant power: $T \approx \eta P / V$) and
with altitude (the thermal engine's power lapses as $\sigma^{1.25}$, the fuel-cell-fed motor's
only slightly). $\Phi$ rises from zero at idle to about 0.66 within a few per cent of
throttle, stays at 0.6–0.7 through the cruise range, and falls as $P_{EM}$ reaches its cap — higher at altitude,
where the thermal engine has lapsed and the motor's share of the maximum power is larger.

## Longitudinal modes over speed

At each trimmed point of the altitude grid (level flight, 26 000 kg) the 8×8 state matrix is the
exact CasADi Jacobian (`matrices`); `modes` picks the short period (fast complex pair) and the
phugoid (slow complex pair) on the rigid-body block $[u, w, q, \theta, z_E]$. The period is
$2\pi/\omega_d$ with $\omega_d$ the damped frequency.
"""),
    ("code", r"""
n_mode = 10 if SMALL else 50
alt_modes = [0.0, 6000.0] if SMALL else [0.0, 3000.0, 6000.0, 8000.0]
vm, hm = np.meshgrid(np.linspace(60.0, 190.0, n_mode), alt_modes)
tm = trim_batch(ac, vm.ravel(), hm.ravel(), mass)
m_ker, m_h2 = ac.fuel_split(mass)
names = ("short_period", "phugoid")
res = {n: np.full((3, tm["speed"].size), np.nan) for n in names}  # wn, zeta, period
for i in np.nonzero(tm["success"])[0]:
    a, v = tm["alpha"][i], tm["speed"][i]
    xi = [v * math.cos(a), v * math.sin(a), 0.0, 0.0, -tm["altitude"][i], a, m_ker, m_h2]
    ui = [tm["delta_e"][i], tm["delta_T"][i]]
    for md in modes(matrices(ac, xi, ui)[0]):
        res[md.name][:, i] = md.wn_radps, md.zeta, md.period_s

fig, axs = plt.subplots(2, 3, figsize=(15, 7.5), sharex=True)
labels = (r"$\omega_n$ [rad/s]", r"$\zeta$ [-]", "period [s]")
for r, name in enumerate(names):
    for c in range(3):
        ax = axs[r, c]
        for k, h in enumerate(alt_modes):
            vals = res[name][c].reshape(vm.shape)[k]
            ax.plot(vm[k], vals, ".-", ms=3, label=f"h = {h:.0f} m")
        ax.set_ylabel(labels[c])
        ax.set_title(name.replace("_", " "))
v_lan = np.linspace(vm.min(), vm.max(), 20)
axs[1, 2].plot(v_lan, math.sqrt(2.0) * math.pi * v_lan / 9.80665, "k--", lw=1,
               label=r"Lanchester $\sqrt{2}\,\pi V/g$")
axs[1, 2].legend()
for ax in axs[1]:
    ax.set_xlabel("true airspeed V [m/s]")
axs[0, 0].legend()
fig.suptitle(f"Longitudinal modes, level flight, m = {mass:.0f} kg")
fig.tight_layout()
plt.show()
"""),
    ("md", r"""
The short-period frequency grows about linearly with speed (with $\sqrt{\bar q}$) and falls
with altitude at a given true airspeed; its damping ratio is about 0.33–0.48 (falling with
altitude, and dropping near the stall where the lift slope collapses), with no stability
augmentation. The phugoid period follows Lanchester's $\sqrt{2}\,\pi V/g$ closely (about 62 s at
140 m/s) and its damping is light (a few per cent), as expected for a clean, efficient airframe;
both modes are stable over the whole trimmed range. These linear models are what `hera_gains/`
uses to design the scheduled inner-loop gains.
"""),
]


def main():
    write(CELLS, OUT)


if __name__ == "__main__":
    main()
