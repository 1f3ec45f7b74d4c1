"""Figures of a design study (numeric drivers; matplotlib without pyplot):

* ``study_trade.png`` -- the figures a designer asks about (optimal-mission fuel and CO2, the
  TECS-flown fuel, service ceiling, V_S, the campaign's least V/V_S) against the first
  continuous variable, one line per level of the second; constraint limits dashed, infeasible
  designs hollow, the best design starred, the optimizer's optimum crossed;
* ``study_pareto.png`` -- kerosene against hydrogen and CO2 against time of the optimal
  missions, the feasible designs' Pareto fronts drawn (ringed); an axis whose values differ
  by round-off only is drawn as one value;
* ``study_contours.png`` -- the minimized figure over the first two continuous variables
  (triangulated over the designs), the constraints' limits as lines, best and optimum marked.

Units as in :data:`hera_study.figures.FIGURES`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hera_study.figures import PARETO, PARETO_TOLERANCE, label, variable_unit
from hera_sym.plots.envelope import new_figure, save_figure

FIGURE_FILES = ("study_trade.png", "study_pareto.png", "study_contours.png")  # draw_all's
TRADE = ("mission_fuel_kg", "mission_co2_kg", "tecs_fuel_kg", "service_ceiling_m",
         "stall_speed_mps", "campaign_speed_ratio_min")
# the trade figure's panel labels: what each figure is, its unit once (hera_study.figures.label
# gives the key and its unit: "mission_co2_kg [kg]")
TRADE_LABELS = {"mission_fuel_kg": "optimal mission fuel [kg]",
                "mission_co2_kg": "optimal mission CO2 [kg]",
                "tecs_fuel_kg": "Table 2 by TECS, fuel [kg]",
                "service_ceiling_m": "service ceiling at MTOM [m]",
                "stall_speed_mps": "stall speed V_S at MTOM [m/s]",
                "campaign_speed_ratio_min": "campaign's least (V/V_S)_min [-]"}
FLAT_SPAN = 0.01  # an axis of one value (see _flat_axis) spans it +- 1 % (+- 1 at zero)


def _save(fig, path):
    """Write ``fig`` to ``path`` (PNG) whole or not at all; returns it."""
    return save_figure(fig, path, 100)


def _optimum(results):
    """The optimizer's optimum of ``results``, or None when there is none (no ``--optimize``,
    or it failed: ``{"error": ...}`` has no design to mark)."""
    opt = results.get("optimum")
    return opt if opt and "design" in opt else None


def _value(d, name):
    f = d["figures"]
    if name in ("mission_fuel_kg", "tecs_fuel_kg"):
        pre = name.split("_")[0]
        a, b = f.get(f"{pre}_fuel_kerosene_kg"), f.get(f"{pre}_fuel_h2_kg")
        return np.nan if a is None or b is None else a + b
    v = f.get(name)
    return np.nan if v is None else float(v)


def _flat_axis(ax, axis):
    """Draw ``axis`` (``"x"`` or ``"y"``) of ``ax`` as the one value it holds when everything
    drawn on it (its data limits: marks and constraint lines) spreads less than
    :data:`hera_study.figures.PARETO_TOLERANCE` (relative; the Pareto fronts' equal: solver
    round-off): no offset label such as ``1e-8+3.600000036e3``, limits :data:`FLAT_SPAN`
    around the value. Call it once all is drawn; returns True when it did."""
    lo, hi = getattr(ax.dataLim, f"interval{axis}")
    if not (np.isfinite(lo) and np.isfinite(hi)) or \
            hi - lo > PARETO_TOLERANCE * max(abs(lo), abs(hi)):
        return False
    mid = 0.5 * (lo + hi)
    half = FLAT_SPAN * abs(mid) or 1.0
    getattr(ax, f"set_{axis}lim")(mid - half, mid + half)
    ax.ticklabel_format(axis=axis, useOffset=False)
    return True


def trade_figure(study, results, path=None):
    """The trade figure (module docstring); returns the Figure, or None for a study without
    a continuous variable."""
    cont = study.continuous
    if not cont:  # a study of controller files alone: nothing to draw against
        return None
    x_name = cont[0]
    y_var = cont[1] if len(cont) > 1 else None
    fig = new_figure(figsize=(13, 7.5), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    designs = results["designs"]
    levels = sorted({d["design"].get(y_var) for d in designs}) if y_var else [None]
    best = (results.get("best") or {}).get("index")
    for ax, name in zip(axes, TRADE, strict=True):
        for k, lv in enumerate(levels):
            ds = sorted([d for d in designs if y_var is None or d["design"].get(y_var) == lv],
                        key=lambda d: d["design"][x_name])
            x = np.array([d["design"][x_name] for d in ds], float)
            y = np.array([_value(d, name) for d in ds])
            col = f"C{k}"
            ax.plot(x, y, "-", color=col, label=None if lv is None else f"{y_var} = {lv:g}")
            ok = np.array([d["feasible"] for d in ds], bool)
            ax.plot(x[ok], y[ok], "o", color=col)
            ax.plot(x[~ok], y[~ok], "o", mfc="none", color=col)
            for d, xv, yv in zip(ds, x, y, strict=True):
                if d["index"] == best:
                    ax.plot(xv, yv, "*", ms=14, color="gold", mec="k", zorder=5)
        lim = study.constraints.get(name)
        if lim:
            for b in lim:
                if b is not None:
                    ax.axhline(b, ls="--", color="r", lw=1)
        ax.set_xlabel(f"{x_name} [{variable_unit(x_name)}]")
        ax.set_ylabel(TRADE_LABELS[name])
        ax.grid(alpha=0.3)
    opt = _optimum(results)
    if opt and x_name in opt["design"]:
        v = opt["verified"]["figures"]
        xo = opt["design"][x_name]
        for ax, name in zip(axes, TRADE, strict=True):
            yo = _value({"figures": v}, name)
            if np.isfinite(yo):
                ax.plot(xo, yo, "X", ms=11, color="k", zorder=6)
    for ax in axes:
        _flat_axis(ax, "y")
    if y_var:
        axes[0].legend(fontsize=8)
    fig.suptitle(f"study {study.name}: hollow = infeasible, star = best feasible"
                 + (", X = optimum (verified in closed loop)" if opt else "")
                 + "; dashed = constraint")
    return _save(fig, path)


def pareto_figure(study, results, path=None):
    """The Pareto figure (module docstring); returns the Figure."""
    fig = new_figure(figsize=(11, 4.5), layout="constrained")
    axes = fig.subplots(1, 2)
    by_index = {d["index"]: d for d in results["designs"]}
    for ax, (x, y) in zip(axes, PARETO, strict=True):
        for d in results["designs"]:
            xv, yv = _value(d, x), _value(d, y)
            ax.plot(xv, yv, "o", color="C0" if d["feasible"] else "0.6",
                    mfc="C0" if d["feasible"] else "none")
        front = results["pareto"].get(f"{x}__{y}", [])
        if front:  # ringed: a front of one design is a point, which a line alone would hide
            fx = [_value(by_index[i], x) for i in front]
            fy = [_value(by_index[i], y) for i in front]
            ax.plot(fx, fy, "r-", marker="o", ms=11, mfc="none", mew=1.5, lw=1.5,
                    label="Pareto front (feasible)")
            ax.legend(fontsize=8)
        ax.set_xlabel(label(x))
        ax.set_ylabel(label(y))
        ax.grid(alpha=0.3)
        _flat_axis(ax, "x")
        _flat_axis(ax, "y")
    fig.suptitle(f"study {study.name}: optimal missions (filled = feasible)")
    return _save(fig, path)


def contour_figure(study, results, path=None):
    """The contour figure (module docstring), or None with fewer than two continuous
    variables or three designs that reached the minimized figure."""
    cont = study.continuous
    if len(cont) < 2:
        return None
    a, b = cont[:2]
    ds = [d for d in results["designs"] if np.isfinite(_value(d, study.minimize))]
    if len(ds) < 3:
        return None
    x = np.array([d["design"][a] for d in ds], float)
    y = np.array([d["design"][b] for d in ds], float)
    if np.ptp(x) == 0 or np.ptp(y) == 0:
        return None
    fig = new_figure(figsize=(7, 5.5), layout="constrained")
    ax = fig.subplots()
    z = np.array([_value(d, study.minimize) for d in ds])
    cs = ax.tricontourf(x, y, z, levels=12, cmap="viridis")
    fig.colorbar(cs, ax=ax, label=label(study.minimize, study.chain["objective"]))
    for k, (name, (lo, hi)) in enumerate(study.constraints.items()):
        v = np.array([_value(d, name) for d in ds])
        ok = np.isfinite(v)
        for bound in (lo, hi):
            if bound is None or ok.sum() < 3 or not (v[ok].min() < bound < v[ok].max()):
                continue
            ax.tricontour(x[ok], y[ok], v[ok], levels=[bound], colors=f"C{k + 1}",
                          linestyles="--")
            ax.plot([], [], "--", color=f"C{k + 1}", label=f"{name} = {bound:g}")
    feas = np.array([d["feasible"] for d in ds], bool)
    ax.plot(x[feas], y[feas], "wo", mec="k", label="feasible design")
    ax.plot(x[~feas], y[~feas], "o", mfc="none", mec="w", label="infeasible design")
    best = results.get("best")
    if best and a in best["design"] and b in best["design"]:
        ax.plot(best["design"][a], best["design"][b], "*", ms=16, color="gold", mec="k",
                label="best design")
    opt = _optimum(results)
    if opt:
        ax.plot(opt["design"][a], opt["design"][b], "X", ms=12, color="r", mec="k",
                label="optimum")
    ax.set_xlabel(a)
    ax.set_ylabel(b)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{study.minimize} ({study.chain['objective']}) over the designs")
    return _save(fig, path)


def draw_all(study, results, out):
    """Write the study's figures into ``out``; returns the paths written."""
    out = Path(out)
    paths = []
    for name, fn in zip(FIGURE_FILES, (trade_figure, pareto_figure, contour_figure),
                        strict=True):
        if fn(study, results, out / name) is not None:
            paths.append(out / name)
    return paths
