"""Figures of a closed-loop simulation in the layouts of the paper's Sect. 4 (Figs. 6, 8-16).

Numeric drivers only: every function takes a :class:`hera_sym.sim.simulator.SimulationResult`
``res`` (its ``t`` [s], ``y`` outputs in the units of
``hera_sym.control.closed_loop.CL_OUTPUTS``, ``setpoints`` and ``phase``) and returns a
matplotlib ``Figure`` built without pyplot (no backend switch; a notebook displays the
returned Figure), written to ``path`` (str or Path) when one is given.

=============================  ============================================================
:func:`decoupling_figure`      Fig. 6: V, h with setpoints, delta_e, delta_T, E_dot, L_dot
:func:`profile_figure`         Figs. 8a, 9a, 11a, 13a: h, V (V_c, V_S, V_min), theta, gamma,
                               thrust against its command and limits
:func:`powerplant_figure`      Figs. 8b, 9b, 11b, 13b: delta_T, delta_e, mass, consumed
                               fuels, shaft power per thermal engine and per electric motor
:func:`caa_figure`             Figs. 10, 12, 14: thrust command and limits, gamma_c against
                               (Vdot/g)_c, protection and control-authority activations
:func:`range_figure`           Fig. 15: altitude and hybridization factor against range
:func:`envelope_trajectories`  Fig. 16: trajectories on the level-flight envelope
:func:`scenario_figures`       the figures suited to one scenario, written as files
=============================  ============================================================

Plots show SI units except angles (degrees), thrust [kN], power [kW], range [km]; every axis
label carries its unit. Phase changes are drawn as thin vertical lines. The control authority
test ``gamma_c > (Vdot/g)_c`` compares two dimensionless quantities, so the CAA figure plots
both as they are (gamma_c in rad, which is the same number as the dimensionless potential
energy rate); all other angles are in degrees.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hera_sym.analysis.envelope import envelope
from hera_sym.plots.envelope import envelope_figure, new_figure, save_figure

# Decoupling-type scenario: setpoint changes at most this large (Sect. 4.1, Fig. 6).
DECOUPLING_MAX_DH = 100.0  # [m]
DECOUPLING_MAX_DV = 10.0  # [m/s]
TRAJECTORY_MIN_DH = 500.0  # [m] altitude span that earns an envelope trace (Fig. 16)
DPI = 130


# -- helpers -------------------------------------------------------------------------------
def _panels(res, rows, height):
    """``(y, t, fig, axs)``: the result's outputs and times, and a figure of ``rows`` panels
    over one time axis, 8 in wide and ``height`` in tall."""
    fig = new_figure(figsize=(8, height), layout="constrained")
    return res.y, res.t, fig, fig.subplots(rows, 1, sharex=True)


def _deg(a):
    return np.degrees(np.asarray(a, float))


def _save(fig, path):
    return save_figure(fig, path, DPI)


def phase_changes(res):
    """Times [s] at which a new phase comes into force."""
    k = np.nonzero(np.diff(np.asarray(res.phase)))[0]
    return res.t[k + 1]


def _finish(axs, res, xlabel="time t [s]"):
    """Grid, legends, phase lines and the time label on a column of axes."""
    changes = phase_changes(res)
    for ax in axs:
        for tc in changes:
            ax.axvline(tc, color="0.6", lw=0.6, ls=":")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="best")
    axs[-1].set_xlabel(xlabel)
    axs[-1].set_xlim(res.t[0], res.t[-1])


def _title(fig, res, what):
    fig.suptitle(f"{res.scenario}: {what}", fontsize=10)


def speed_command(res):
    """The airspeed command in force [m/s]: the scenario's V_c, or V_y(h, m) while a phase
    tracks the best-climb speed (``V_c_eff``, the commands generator's own value)."""
    return np.asarray(res.y["V_c_eff"], float)


def altitude_command(res):
    """The altitude setpoint in force [m] (the scenario's h_c)."""
    return np.asarray(res.setpoint("h_c"), float)


def consumed_fuel(res):
    """Consumed kerosene and hydrogen since the start [kg] (paper Eq. 26)."""
    ker, h2 = np.asarray(res.y["fuel_kerosene"]), np.asarray(res.y["fuel_h2"])
    return ker[0] - ker, h2[0] - h2


def range_km(res):
    """Ground distance flown since the start [km] (x_E - x_E(0))."""
    x = np.asarray(res.state("x_E"), float)
    return (x - x[0]) / 1e3


# -- Fig. 6 ----------------------------------------------------------------------------------
def decoupling_figure(res, path=None):
    """Decoupling of speed and altitude (paper Sect. 4.1, Fig. 6).

    Six panels: airspeed V and its command V_c [m/s]; altitude h and h_c [m]; elevator
    delta_e [deg] and throttle delta_T [-]; the specific energy rate E_dot = gamma + Vdot/g
    and the energy distribution rate L_dot = Vdot/g - gamma [-], each with its command.

    Parameters
    ----------
    res : hera_sym.sim.simulator.SimulationResult
    path : str or Path, optional
        File to write (the format follows the suffix).

    Returns
    -------
    matplotlib.figure.Figure
    """
    y, t = res.y, res.t
    fig = new_figure(figsize=(10, 8), layout="constrained")
    axs = fig.subplots(3, 2, sharex=True)
    a = axs[0, 0]
    a.plot(t, y["V"], label="V")
    a.plot(t, speed_command(res), "k--", lw=1, label="V_c")
    a.set_ylabel("airspeed V [m/s]")
    a = axs[0, 1]
    a.plot(t, y["h"], label="h")
    a.plot(t, altitude_command(res), "k--", lw=1, label="h_c")
    a.set_ylabel("altitude h [m]")
    a = axs[1, 0]
    a.plot(t, _deg(y["delta_e"]), label="δ_e")
    a.set_ylabel("elevator δ_e [deg]")
    a = axs[1, 1]
    a.plot(t, y["delta_T"], label="δ_T")
    a.set_ylabel("throttle δ_T [-]")
    a = axs[2, 0]
    a.plot(t, y["E_dot"], label="Ė")
    a.plot(t, y["E_dot_c"], "k--", lw=1, label="Ė_c")
    a.set_ylabel("energy rate Ė = γ + V̇/g [-]")
    a = axs[2, 1]
    a.plot(t, y["L_dot"], label="L̇")
    a.plot(t, y["L_dot_c"], "k--", lw=1, label="L̇_c")
    a.set_ylabel("distribution rate L̇ = V̇/g − γ [-]")
    for col in range(2):
        _finish(axs[:, col], res)
    _title(fig, res, "speed/altitude decoupling (Fig. 6)")
    return _save(fig, path)


# -- Figs. 8a, 9a, 11a, 13a ------------------------------------------------------------------
def profile_figure(res, path=None):
    """Flight profile of a climb, descent or mission (paper Figs. 8a, 9a, 11a, 13a).

    Five panels against time: altitude h with h_c [m]; airspeed V with V_c, the 1-g stall
    speed V_S and the protection's minimum speed V_min [m/s]; pitch attitude theta with its
    command theta_c [deg]; flight-path angle gamma with gamma_c and the limit gamma_max
    [deg]; thrust T with its command T_c and the power plant's T_max and T_idle at the
    current speed and altitude [kN].
    """
    y, t, fig, axs = _panels(res, 5, 11)
    a = axs[0]
    a.plot(t, y["h"], label="h")
    a.plot(t, altitude_command(res), "k--", lw=1, label="h_c")
    a.set_ylabel("altitude h [m]")
    a = axs[1]
    a.plot(t, y["V"], label="V")
    vy = bool(np.any(res.setpoint("track_vy") > 0.5))
    a.plot(t, speed_command(res), "k--", lw=1, label="V_c = V_y(h, m)" if vy else "V_c")
    a.plot(t, y["V_S"], "r-", lw=1, label="V_S (stall, 1 g)")
    a.plot(t, y["V_min"], "r:", lw=1.2, label="V_min (protection)")
    a.set_ylabel("airspeed V [m/s]")
    a = axs[2]
    a.plot(t, _deg(y["theta"]), label="θ")
    a.plot(t, _deg(y["theta_c"]), "k--", lw=1, label="θ_c")
    a.set_ylabel("pitch attitude θ [deg]")
    a = axs[3]
    a.plot(t, _deg(y["gamma"]), label="γ")
    a.plot(t, _deg(y["gamma_c"]), "k--", lw=1, label="γ_c")
    a.plot(t, _deg(y["gamma_max"]), "r:", lw=1.2, label="γ_max(h, V, m)")
    a.set_ylabel("flight-path angle γ [deg]")
    a = axs[4]
    a.plot(t, y["thrust"] / 1e3, label="T")
    a.plot(t, y["T_c"] / 1e3, "k--", lw=1, label="T_c")
    a.plot(t, y["T_max"] / 1e3, "r:", lw=1.2, label="T_max (δ_T = 1)")
    a.plot(t, y["T_idle"] / 1e3, "b:", lw=1.2, label="T_idle (δ_T = 0)")
    a.set_ylabel("thrust T [kN]")
    _finish(axs, res)
    _title(fig, res, "flight profile")
    return _save(fig, path)


# -- Figs. 8b, 9b, 11b, 13b ------------------------------------------------------------------
def powerplant_figure(res, path=None):
    """Inputs, masses and powers of a climb, descent or mission (paper Figs. 8b-13b).

    Five panels against time: throttle delta_T [-]; elevator delta_e [deg]; aircraft mass
    [kg]; consumed kerosene and hydrogen (Eq. 26) [kg]; shaft power of one thermal engine
    P_TE (including its idle power to on-board systems, so above zero at idle) and of one
    electric motor P_EM, with their maxima at the current flight condition [kW].
    """
    y, t, fig, axs = _panels(res, 5, 11)
    axs[0].plot(t, y["delta_T"], label="δ_T")
    axs[0].set_ylabel("throttle δ_T [-]")
    axs[0].set_ylim(-0.05, 1.05)
    axs[1].plot(t, _deg(y["delta_e"]), label="δ_e")
    axs[1].set_ylabel("elevator δ_e [deg]")
    axs[2].plot(t, y["mass"], label="m")
    axs[2].set_ylabel("mass m [kg]")
    c_ker, c_h2 = consumed_fuel(res)
    axs[3].plot(t, c_ker, label="kerosene C_ker")
    axs[3].plot(t, c_h2, label="hydrogen C_H2")
    axs[3].set_ylabel("consumed fuel [kg]")
    a = axs[4]
    idle = y["P_TE"] - y["P_TE_prop"]  # thermal idle power to on-board systems [W]
    (te,) = a.plot(t, y["P_TE"] / 1e3, label="P_TE (per thermal engine, incl. idle power)")
    a.plot(t, (y["P_TE_max"] + idle) / 1e3, ":", color=te.get_color(), lw=1.2,
           label="P_TE,max + idle power")
    (em,) = a.plot(t, y["P_EM"] / 1e3, label="P_EM (per electric motor)")
    a.plot(t, y["P_EM_max"] / 1e3, ":", color=em.get_color(), lw=1.2, label="P_EM,max")
    a.set_ylabel("shaft power [kW]")
    _finish(axs, res)
    _title(fig, res, "inputs, masses and powers")
    return _save(fig, path)


# -- Figs. 10, 12, 14 ------------------------------------------------------------------------
def caa_figure(res, path=None):
    """Control Authority Allocation (paper Figs. 10, 12, 14).

    Four panels against time: the thrust command T_c (and before its saturation) with the
    limits T_max, T_idle [kN]; the flight-path command gamma_c [rad] against the acceleration
    command (Vdot/g)_c [-] (SoECP engages when gamma_c > (Vdot/g)_c, i.e. gamma_c > Ė_c/2,
    while the thrust saturates); the airspeed protection activations sigma_Vmin, sigma_Vmax
    (Eq. 24-25) [-]; the saturation and priority activations sat_hi, sat_lo, SoECP, PoECP [-].
    """
    y, t, fig, axs = _panels(res, 4, 9)
    a = axs[0]
    a.plot(t, y["T_c"] / 1e3, label="T_c")
    a.plot(t, y["T_c_raw"] / 1e3, color="0.5", lw=0.8, ls="--", label="T_c before saturation")
    a.plot(t, y["T_max"] / 1e3, "r:", lw=1.2, label="T_max")
    a.plot(t, y["T_idle"] / 1e3, "b:", lw=1.2, label="T_idle")
    lo = min(float(np.min(y["T_idle"])), 0.0) / 1e3
    hi = float(np.max(y["T_max"])) / 1e3
    a.set_ylim(lo - 0.1 * (hi - lo), hi + 0.15 * (hi - lo))  # raw command may run far off
    a.set_ylabel("thrust command T_c [kN]")
    a = axs[1]
    a.plot(t, y["gamma_c"], label="γ_c")
    a.plot(t, y["accel_c"], label="(V̇/g)_c")
    a.axhline(0.0, color="k", lw=0.5)
    a.set_ylabel("γ_c [rad], (V̇/g)_c [-]")
    a = axs[2]
    a.plot(t, y["sigma_vmin"], label="σ_Vmin (stall protection)")
    a.plot(t, y["sigma_vmax"], label="σ_Vmax (overspeed protection)")
    a.set_ylabel("protection activation [-]")
    a = axs[3]
    a.plot(t, y["soecp"], lw=2, label="SoECP (speed priority)")
    a.plot(t, y["poecp"], lw=2, label="PoECP (path priority)")
    a.plot(t, y["sat_hi"], "k--", lw=0.8, label="thrust saturated high")
    a.plot(t, y["sat_lo"], "k:", lw=0.8, label="thrust saturated low")
    a.set_ylabel("CAA activation [-]")
    for a in axs[2:]:
        a.set_ylim(-0.05, 1.05)
    _finish(axs, res)
    _title(fig, res, "control authority allocation")
    return _save(fig, path)


# -- Fig. 15 ---------------------------------------------------------------------------------
def range_figure(res, path=None, phi_band=(0.6, 0.7)):
    """Altitude and hybridization factor against range (paper Fig. 15).

    Parameters
    ----------
    res : hera_sym.sim.simulator.SimulationResult
    path : str or Path, optional
    phi_band : (float, float), optional
        Band of Phi [-] shaded for reference (the paper's 60-70 % when the thrust does not
        saturate); None for no band.

    Returns
    -------
    matplotlib.figure.Figure
    """
    y = res.y
    x = range_km(res)
    fig = new_figure(figsize=(8, 6), layout="constrained")
    axs = fig.subplots(2, 1, sharex=True)
    axs[0].plot(x, y["h"], label="h")
    axs[0].plot(x, altitude_command(res), "k--", lw=1, label="h_c")
    axs[0].set_ylabel("altitude h [m]")
    axs[1].plot(x, y["Phi"], label="Φ = P_EM / (P_TE,prop + P_EM)")
    if phi_band is not None:
        axs[1].axhspan(*phi_band, color="g", alpha=0.12,
                       label=f"{phi_band[0]:g}-{phi_band[1]:g} (paper, thrust not saturated)")
    axs[1].set_ylabel("hybridization Φ [-]")
    axs[1].set_ylim(-0.05, 1.05)
    k = np.nonzero(np.diff(np.asarray(res.phase)))[0] + 1
    for a in axs:
        for xc in x[k]:
            a.axvline(xc, color="0.6", lw=0.6, ls=":")
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="best")
    axs[1].set_xlabel("range x_E [km]")
    axs[1].set_xlim(x[0], x[-1])
    _title(fig, res, f"altitude and hybridization vs range ({x[-1]:.0f} km, Fig. 15)")
    return _save(fig, path)


# -- Fig. 16 ---------------------------------------------------------------------------------
def climb_and_cruise(res):
    """Index mask of the samples up to the first descending phase after a climb (the paper
    shows only the climb and cruise phases of the mission in Fig. 16); all samples when
    the scenario never descends after climbing."""
    h_c = altitude_command(res)
    phase = np.asarray(res.phase)
    keep = np.ones(len(res.t), bool)
    ks = np.unique(phase)
    firsts = [h_c[np.argmax(phase == k)] for k in ks]
    start = float(res.y["h"][0])
    climbed = False
    prev = start
    for k, hc in zip(ks, firsts, strict=True):
        if hc > prev + 1.0:
            climbed = True
        elif hc < prev - 1.0 and climbed:
            keep = phase < k
            break
        prev = hc
    return keep


def trajectory(res, label=None, mask=None):
    """``(label, V [m/s], h [m], phase)`` of a result for :func:`envelope_trajectories`;
    ``mask`` selects samples (default :func:`climb_and_cruise`)."""
    mask = climb_and_cruise(res) if mask is None else np.asarray(mask, bool)
    return (label or res.scenario, np.asarray(res.y["V"])[mask], np.asarray(res.y["h"])[mask],
            np.asarray(res.phase)[mask])


def envelope_trajectories(ac, results, env=None, path=None, mass=None, roc=None):
    """Simulated trajectories on the level-flight envelope (paper Fig. 16).

    Each trajectory starts at a dot marked S; the end of each phase is marked with a letter
    (A, B, C, ...; E for a single-phase run), as the paper marks setpoints A-B-C.

    Parameters
    ----------
    ac : hera_sym.model.plant.Aircraft
    results : sequence of SimulationResult or of ``(label, V, h, phase)`` tuples (see
        :func:`trajectory`; results are cut to their climb and cruise phases)
    env : hera_sym.analysis.envelope.Envelope, optional
        Computed for ``mass`` (default: the first result's initial mass [kg]) when None.
    path : str or Path, optional
    mass : float, optional
        Mass [kg] of the envelope when ``env`` is None.
    roc : optional precomputed :func:`hera_sym.plots.envelope.roc_map`

    Returns
    -------
    matplotlib.figure.Figure
    """
    trajs = [trajectory(r) if hasattr(r, "y") else r for r in results]
    if env is None:
        if mass is None:
            first = next((r for r in results if hasattr(r, "y")), None)
            mass = float(first.y["mass"][0]) if first is not None else ac.default_mass()
        env = envelope(ac, mass)
    fig = envelope_figure(ac, env, None, trajectories=[tr[:3] for tr in trajs], roc=roc)
    ax = fig.axes[0]
    for _, v, h, ph in trajs:
        ax.annotate("S", (v[0], h[0]), xytext=(-10, -10), textcoords="offset points",
                    fontsize=9, fontweight="bold")
        ends = list(np.nonzero(np.diff(ph))[0]) + [len(v) - 1]
        letters = "E" if len(ends) == 1 else "ABCDEFGHIJKLMNOPQRSTUVWXYZ"
        for j, letter in zip(ends, letters, strict=False):  # letters run out after Z
            ax.plot(v[j], h[j], "ks", ms=4)
            ax.annotate(letter, (v[j], h[j]), xytext=(5, 4), textcoords="offset points",
                        fontsize=9, fontweight="bold")
    ax.set_title(f"Simulated trajectories on the level-flight envelope, m = {env.mass:.0f} kg "
                 "(Fig. 16)", fontsize=9)
    return _save(fig, path)


# -- per scenario ----------------------------------------------------------------------------
def is_decoupling(res):
    """True for a small-step scenario shown in the Fig. 6 layout: every setpoint within
    DECOUPLING_MAX_DH [m] and DECOUPLING_MAX_DV [m/s] of the initial state, no V_y
    tracking."""
    h0, v0 = float(res.y["h"][0]), float(res.y["V"][0])
    sp = np.asarray(res.setpoints, float)
    return bool(np.all(sp[:, 2] < 0.5)
                and np.max(np.abs(sp[:, 0] - h0)) <= DECOUPLING_MAX_DH
                and np.max(np.abs(sp[:, 1] - v0)) <= DECOUPLING_MAX_DV)


def scenario_figures(ac, res, folder, env=None, fmt="png"):
    """Write the figures suited to a scenario and return their paths.

    A small-step scenario (:func:`is_decoupling`) gets the Fig. 6 layout
    (``<scenario>_decoupling``). Any other gets the profile (``_profile``, Figs. 8a-13a),
    the power plant (``_powerplant``, Figs. 8b-13b) and the CAA (``_caa``, Figs. 10-14)
    layouts; one with three phases or more also altitude and Phi against range (``_range``,
    Fig. 15); one spanning more than TRAJECTORY_MIN_DH [m] of altitude also its trajectory
    on the envelope (``_envelope``, Fig. 16, climb and cruise phases only).

    Parameters
    ----------
    ac : hera_sym.model.plant.Aircraft
    res : hera_sym.sim.simulator.SimulationResult
    folder : str or Path
        Created if missing.
    env : hera_sym.analysis.envelope.Envelope, optional
        Envelope for the Fig. 16 trace (computed at the initial mass when needed and None).
    fmt : str
        File format suffix (``png``, ``svg``, ``pdf``).

    Returns
    -------
    list of pathlib.Path
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    name = res.scenario.replace("/", "_") or "scenario"
    out = []

    def write(kind, fn, *args):
        path = folder / f"{name}_{kind}.{fmt}"
        fn(*args, path=path)
        out.append(path)

    if len(res.t) < 2:
        return out
    if is_decoupling(res):
        write("decoupling", decoupling_figure, res)
        return out
    write("profile", profile_figure, res)
    write("powerplant", powerplant_figure, res)
    write("caa", caa_figure, res)
    if len(np.unique(res.phase)) >= 3:
        write("range", range_figure, res)
    span = float(np.max(res.y["h"]) - np.min(res.y["h"]))
    if span > TRAJECTORY_MIN_DH and math.isfinite(span):
        write("envelope", envelope_trajectories, ac, [res], env)
    return out
