"""Figures of a Monte Carlo campaign in the paper's Sect. 5 layouts (Figs. 17-19).

Each function takes the observables of the finished runs (``CampaignResult.arrays()`` or
:func:`hera_sym.campaigns.montecarlo.observed_arrays`) and returns a matplotlib ``Figure`` built
without pyplot (:func:`hera_sym.plots.envelope.new_figure`), optionally written to ``path``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hera_sym.campaigns.montecarlo import (
    FIGURE_FILES,
    MEAN_ERROR,
    PERCENTILE,
    running_statistics,
)
from hera_sym.plots.envelope import new_figure, save_figure


def _save(fig, path):
    return save_figure(fig, path, 120)


def _ref(reference, key, stat):
    return (reference or {}).get(key, {}).get(stat)


def pdf_figure(arrays, reference=None, path=None, bins=40):
    """Probability densities of (V/V_S)_min and (V/V_S)_final (Fig. 17): normalized
    histograms and Gaussian kernel density estimates, with the means (ours solid, the
    reference's dashed).

    Parameters
    ----------
    arrays : dict with ``speed_ratio_min`` and ``speed_ratio_final`` arrays [-]
    reference : optional campaign ``reference`` table (paper Table 3)
    path : optional PNG file
    """
    from scipy.stats import gaussian_kde  # heavy import: scipy

    fig = new_figure(figsize=(7.0, 4.2), layout="constrained")
    ax = fig.subplots()
    a, b = arrays["speed_ratio_min"], arrays["speed_ratio_final"]
    lo = float(min(np.min(a), np.min(b))) - 0.01
    hi = float(max(np.max(a), np.max(b))) + 0.01
    edges = np.linspace(lo, hi, bins + 1)
    grid = np.linspace(lo, hi, 400)
    for key, x, color, label in (("speed_ratio_min", a, "C0", "$(V/V_S)_{min}$"),
                                 ("speed_ratio_final", b, "C1", "$(V/V_S)_{final}$")):
        ax.hist(x, bins=edges, density=True, color=color, alpha=0.35,
                label=f"{label} (n = {x.size})")
        if x.size > 2 and np.ptp(x) > 0:
            ax.plot(grid, gaussian_kde(x)(grid), color=color, lw=1.8)
        ax.axvline(np.mean(x), color=color, lw=1.2, label=f"mean {np.mean(x):.3f}")
        m = _ref(reference, key, "mean")
        if m is not None:
            ax.axvline(m, color=color, lw=1.2, ls="--", label=f"paper mean {m:.3f}")
    ax.set_xlabel("$V/V_S$ [-]")
    ax.set_ylabel("probability density [-]")
    ax.set_title("Stall-protection Monte Carlo: densities of $V/V_S$ (cf. paper Fig. 17)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def running_mean_figure(arrays, reference=None, path=None, key="speed_ratio_min",
                        band=MEAN_ERROR):
    """Progressive mean of (V/V_S)_min over the runs with its 95 % confidence interval and
    the +-``band`` error band around the final mean (Fig. 18); below, the progressive
    first percentile.

    Parameters
    ----------
    arrays : dict with ``key`` [-] in run-index order
    band : half width of the desired error band [-] (0.002: 0.2 % of V_S)
    """
    x = arrays[key]
    rs = running_statistics(x)
    fig = new_figure(figsize=(7.0, 5.5), layout="constrained")
    ax, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
    n = rs["n"]
    mu = rs["mean"][-1]
    ax.fill_between(n, rs["mean"] - rs["half_width"], rs["mean"] + rs["half_width"],
                    color="C0", alpha=0.2, label="95 % confidence interval of the mean")
    ax.plot(n, rs["mean"], "C0", lw=1.5, label=f"progressive mean $\\mu$ (final {mu:.4f})")
    ax.axhspan(mu - band, mu + band, color="C2", alpha=0.15,
               label=f"$\\pm${band:g} band around the final mean")
    ax.set_title("Stochastic convergence of $(V/V_S)_{min}$ (cf. paper Fig. 18)")
    _with_reference(ax, _ref(reference, key, "mean"), "paper mean {:.3f}",
                    "mean of $(V/V_S)_{min}$ [-]")
    ax2.plot(n, rs["p1"], "C3", lw=1.3, label=f"progressive P{PERCENTILE:g} "
             f"(final {rs['p1'][-1]:.4f})")
    ax2.set_xlabel("number of runs [-]")
    _with_reference(ax2, _ref(reference, key, "p1"), "paper P1 {:.2f}", "P1 [-]")
    return _save(fig, path)


def _with_reference(ax, value, label, ylabel):
    """The paper's value as a dashed line (when known), the y label, a grid, the legend."""
    if value is not None:
        ax.axhline(value, color="k", ls="--", lw=1, label=label.format(value))
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def histogram_figure(arrays, path=None, bins=(24, 24)):
    """Bivariate histogram of (V/V_S)_min against h_max/h_final in percent of the runs
    (Fig. 19); the bins below the first percentile P1 of (V/V_S)_min in another colour map.

    Parameters
    ----------
    arrays : dict with ``speed_ratio_min`` and ``altitude_ratio_max`` [-]
    bins : (bins along (V/V_S)_min, bins along h_max/h_final)
    """
    x, y = arrays["speed_ratio_min"], arrays["altitude_ratio_max"]
    p1 = float(np.percentile(x, PERCENTILE))
    ylo, yhi = float(np.min(y)), float(np.max(y))
    if yhi - ylo < 1e-6:  # no overshoot at all: a thin band around the value
        ylo, yhi = ylo - 5e-4, yhi + 5e-4
    xlo, xhi = float(np.min(x)), float(np.max(x))
    if xhi - xlo < 1e-6:
        xlo, xhi = xlo - 5e-3, xhi + 5e-3
    h, xe, ye = np.histogram2d(x, y, bins=bins, range=[[xlo, xhi], [ylo, yhi]])
    pct = 100.0 * h / max(x.size, 1)
    xc = 0.5 * (xe[:-1] + xe[1:])
    below = xc < p1
    fig = new_figure(figsize=(7.0, 5.0), layout="constrained")
    ax = fig.subplots()
    hi_part = np.ma.masked_where((pct == 0) | below[:, None], pct)
    lo_part = np.ma.masked_where((pct == 0) | ~below[:, None], pct)
    top = float(max(pct.max(), 1e-9))
    m1 = ax.pcolormesh(xe, ye, hi_part.T, cmap="Blues", shading="flat", vmin=0.0, vmax=top)
    if np.any(~np.ma.getmaskarray(lo_part)):
        ax.pcolormesh(xe, ye, lo_part.T, cmap="Reds", shading="flat", vmin=0.0, vmax=top)
    ax.axvline(p1, color="C3", lw=1.2, ls="--", label=f"P1 of $(V/V_S)_{{min}}$ = {p1:.4f}")
    fig.colorbar(m1, ax=ax, label="occurrences [% of the runs]")
    ax.set_xlabel("$(V/V_S)_{min}$ [-]")
    ax.set_ylabel("$h_{max}/h_{final}$ [-]")
    ax.set_title("Occurrences vs $(V/V_S)_{min}$ and $h_{max}/h_{final}$ (cf. paper Fig. 19); "
                 "red: below P1", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    return _save(fig, path)


def campaign_figures(arrays, folder, reference=None):
    """Write Figs. 17-19 into ``folder``; returns the written paths."""
    folder = Path(folder)
    pdf_figure(arrays, reference, folder / FIGURE_FILES["pdf"])
    running_mean_figure(arrays, reference, folder / FIGURE_FILES["running_mean"])
    histogram_figure(arrays, folder / FIGURE_FILES["histogram"])
    return [folder / f for f in FIGURE_FILES.values()]
