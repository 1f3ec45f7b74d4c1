"""Figures of an optimal mission (numeric drivers): the paper's Fig. 15 layout (altitude, speed
and the power split against range) for the TECS-flown Table 2 profile, the deck-split optimum,
its closed-loop flight and the free-split optimum; and the powers of the free split.

Every function takes a :class:`hera_sym.optimize.mission_report.MissionReport` and returns a
matplotlib ``Figure`` (built without pyplot), written to ``path`` when one is given; the paths
on the flight envelope (Fig. 16) as well. Units:
altitude [m], speed [m/s], range [km], power [kW].
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hera_sym.optimize.mission_model import PATH_STATES
from hera_sym.plots.envelope import new_figure, save_figure
from hera_sym.plots.scenario import envelope_trajectories


def _save(fig, path):
    return save_figure(fig, path, 110)


def _compared(report):
    """Whether the report compares its mission with the Table 2 profile (the mission is that
    flight: :func:`hera_sym.optimize.mission.baseline_difference`); another mission's figures
    leave the profile out."""
    return report.summary.get("baseline") is not None


def _runs(report):
    """(label, range [km], h [m], V [m/s], Phi [-], style) of each flight."""
    out = []
    flights = (("Table 2, TECS, deck split", report.baseline, "k-"),
               ("deck-split optimum, TECS", report.flown_deck, "C0:"),
               ("free-split optimum, TECS", report.flown, "C3:"))
    for label, run, style in flights[0 if _compared(report) else 1:]:
        x = run.state("x_E") - run.state("x_E")[0]
        upto = x <= report.mission.range_m + 1e-6  # to the mission's range
        out.append((label, x[upto] / 1e3, run.y["h"][upto], run.y["V"][upto],
                    run.y["Phi"][upto], style))
    for label, sol, style in (("deck-split optimum", report.deck, "C0-"),
                              ("free-split optimum", report.free, "C3-")):
        # the interval ends (the start and end states among them) and the collocation points
        t = np.concatenate([sol.t, sol.tc])
        order = np.argsort(t, kind="stable")

        def both(name, sol=sol, order=order):
            i = PATH_STATES.index(name)
            return np.concatenate([sol.z[i], sol.zc[i]])[order]

        phi = np.concatenate([np.interp(sol.t, sol.tc, sol.w["Phi"]), sol.w["Phi"]])[order]
        out.append((label, both("x") / 1e3, both("h"), both("V"), phi, style))
    return out


def range_figure(report, path=None):
    """Altitude, speed and the power split Phi against range (the layout of Fig. 15)."""
    fig = new_figure(figsize=(8.0, 7.5))
    axs = fig.subplots(3, 1, sharex=True)
    for label, x, h, v, phi, style in _runs(report):
        axs[0].plot(x, h, style, label=label, lw=1.2)
        axs[1].plot(x, v, style, lw=1.2)
        axs[2].plot(x, phi, style, lw=1.2)
    axs[0].set_ylabel("altitude h [m]")
    axs[1].set_ylabel("true airspeed V [m/s]")
    axs[2].set_ylabel("power split Φ [-]")
    axs[2].set_xlabel("range [km]")
    axs[0].legend(fontsize=8, loc="lower center")
    for ax in axs:
        ax.grid(alpha=0.3)
    fig.suptitle(f"mission '{report.mission.name}': objective {report.mission.objective}")
    return _save(fig, path)


def power_figure(report, path=None):
    """Thermal and electric power per unit of the free-split and deck-split optima, with their
    limits, against range."""
    fig = new_figure(figsize=(8.0, 5.0))
    axs = fig.subplots(2, 1, sharex=True)
    for ax, sol, what in ((axs[0], report.deck, "deck split"),
                          (axs[1], report.free, "free split")):
        x = sol.zc[PATH_STATES.index("x")] / 1e3
        ax.plot(x, sol.w["P_TE_prop"] / 1e3, "C1-", label="P_TE,prop")
        ax.plot(x, sol.w["P_TE_max"] / 1e3, "C1:", label="P_TE,max")
        ax.plot(x, sol.w["P_EM"] / 1e3, "C2-", label="P_EM")
        ax.plot(x, sol.w["P_EM_max"] / 1e3, "C2:", label="P_EM,max")
        ax.set_ylabel(f"{what}: power per unit [kW]")
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0.0, top=1.05 * float(np.max(sol.w["P_TE_max"])) / 1e3)
    axs[0].legend(fontsize=8, ncol=4)
    axs[1].set_xlabel("range [km]")
    return _save(fig, path)


def envelope_figure(ac, report, path=None):
    """The flights' paths (V, h) on the level-flight envelope at the start mass (the layout of
    Fig. 16): the Table 2 profile (when the mission is its flight) and both optima; S marks
    the start, E the end."""
    runs = [(label, v, h, np.zeros(len(v), int)) for label, _, h, v, _, _ in _runs(report)
            if not label.endswith(", TECS")]  # the closed-loop flights overlie their optima
    start = report.baseline if _compared(report) else report.flown  # the mission's start
    mass = float(start.y["mass"][0])
    return envelope_trajectories(ac, runs, path=path, mass=mass)


def mission_figures(ac, report, folder):
    """The three figures as PNG files in ``folder``; returns their paths."""
    folder = Path(folder)
    paths = [folder / "mission_range.png", folder / "mission_power.png",
             folder / "mission_envelope.png"]
    range_figure(report, paths[0])
    power_figure(report, paths[1])
    envelope_figure(ac, report, paths[2])
    return paths
