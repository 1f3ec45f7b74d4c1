"""Figures: the level-flight envelope of Fig. 16 and trim curves.

Numeric drivers only. Figures are built with matplotlib's object-oriented API (no pyplot, no
backend switch), so they work in scripts, the CLI and notebooks alike (a notebook displays
the returned Figure); matplotlib is imported lazily so the CLI starts fast.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hera_sym.analysis.trim import trim_batch
from hera_sym.core.outputs import staged_file


def new_figure(**kw):
    """A matplotlib ``Figure`` built without pyplot (notebooks keep their backend, nothing is
    left open); ``kw`` go to ``Figure``."""
    from matplotlib.figure import Figure  # heavy import: matplotlib

    return Figure(**kw)


def save_figure(fig, path, dpi):
    """Write ``fig`` to ``path`` (its folder made; the format from its suffix: .png, .svg,
    .pdf) whole or not at all (:func:`hera_sym.core.outputs.staged_file`: a kill while the
    file is written leaves the one before, never a truncated image), the same bytes for the
    same figure (no date); returns ``fig``."""
    if path is not None:
        path = Path(path)
        fmt = path.suffix.lstrip(".").lower() or "png"
        # no creation date in an SVG or PDF: the same figure gives the same bytes
        meta = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}.get(fmt)
        from matplotlib import rc_context  # heavy import: matplotlib

        # the SVG's element ids from a fixed salt, not a random one
        with staged_file(path) as tmp, rc_context({"svg.hashsalt": "hera"}):
            fig.savefig(tmp, dpi=dpi, format=fmt, metadata=meta)
    return fig


def roc_map(ac, env, speeds=None, n_alt=30):
    """Full-throttle rate of climb [m/s] on a (V, h) grid; NaN where no steady flight."""
    speeds = np.linspace(50.0, 200.0, 61) if speeds is None else np.asarray(speeds, float)
    alts = np.linspace(0.0, env.absolute_ceiling.value, n_alt)
    vv, hh = np.meshgrid(speeds, alts)
    res = trim_batch(ac, vv.ravel(), hh.ravel(), env.mass, throttle=1.0)
    roc = (vv.ravel() * np.sin(res["gamma"]))
    vs = np.interp(hh.ravel(), env.altitude, env.stall_speed)
    bad = ~res["converged"] | (vv.ravel() < vs)
    roc[bad] = np.nan
    return vv, hh, roc.reshape(vv.shape)


def envelope_figure(ac, env, path=None, trajectories=None, roc=None):
    """The level-flight envelope in the (V, h) plane (paper Fig. 16).

    Parameters
    ----------
    env : :class:`hera_sym.analysis.envelope.Envelope`
    path : file to write (.png, with an .svg beside it; or .svg, .pdf), or None
    trajectories : optional list of ``(label, V [m/s] array, h [m] array)`` drawn on top
    roc : optional precomputed ``roc_map`` result

    Returns the matplotlib Figure.
    """
    fig = new_figure(figsize=(7.5, 5.5), layout="constrained")
    ax = fig.subplots()
    vv, hh, rr = roc if roc is not None else roc_map(ac, env)
    rr = np.where(vv <= np.interp(hh, env.altitude, env.max_speed), rr, np.nan)
    levels = np.arange(1.0, np.nanmax(rr) + 1.0, 1.0)
    cs = ax.contour(vv, hh, rr, levels=levels, cmap="viridis", linewidths=0.8)
    ax.clabel(cs, fmt="%.0f m/s", fontsize=7)
    h = env.altitude
    ax.plot(env.stall_speed, h, "r-", lw=2, label="stall speed $V_S$ (1 g)")
    ax.plot(env.min_level_speed, h, "r:", lw=1.2, label="min level speed ($\\delta_T\\leq1$)")
    ax.plot(env.max_thrust_speed, h, "b--", lw=1.2, label="thrust-limited $V_{max}$")
    ax.plot(env.operating_speed, h, "k-.", lw=1.0, label="$V_{MO}$ / $M_{MO}$")
    ax.plot(env.max_speed, h, "b-", lw=2, label="$V_{max}$")
    ax.plot(env.best_climb_speed, h, "g-", lw=1.2, label="best climb speed $V_y$")
    sc = env.service_ceiling.value
    ax.axhline(sc, color="m", lw=1.5, label=f"service ceiling {sc:.0f} m (200 ft/min)")
    ax.axhline(env.absolute_ceiling.value, color="m", lw=0.8, ls="--",
               label=f"absolute ceiling {env.absolute_ceiling.value:.0f} m")
    for label, v, alt in trajectories or []:
        ax.plot(v, alt, lw=2, label=label)
        ax.plot(v[0], alt[0], "ko", ms=4)
    ax.set_xlabel("true airspeed V [m/s]")
    ax.set_ylabel("altitude h [m]")
    ax.set_title(f"Level-flight envelope, m = {env.mass:.0f} kg; contours: max rate of climb")
    ax.set_xlim(40.0, 200.0)
    ax.set_ylim(0.0, env.absolute_ceiling.value * 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    save_figure(fig, path, 130)
    if path is not None and Path(path).suffix.lower() == ".png":
        save_figure(fig, Path(path).with_suffix(".svg"), 130)
    return fig


def trim_curves_figure(ac, speeds, altitudes, mass, path=None):
    """alpha, elevator and throttle versus V at a few altitudes (level flight)."""
    fig = new_figure(figsize=(7, 8), layout="constrained")
    axs = fig.subplots(3, 1, sharex=True)
    for h in altitudes:
        res = trim_batch(ac, speeds, h, mass)
        ok = res["success"]
        lab = f"h = {h:.0f} m"
        axs[0].plot(speeds[ok], np.degrees(res["alpha"][ok]), label=lab)
        axs[1].plot(speeds[ok], np.degrees(res["delta_e"][ok]), label=lab)
        axs[2].plot(speeds[ok], res["delta_T"][ok], label=lab)
    axs[0].set_ylabel("alpha [deg]")
    axs[1].set_ylabel("elevator [deg]")
    axs[2].set_ylabel("throttle [-]")
    axs[2].set_xlabel("true airspeed V [m/s]")
    axs[0].set_title(f"Level-flight trim, m = {mass:.0f} kg")
    for a in axs:
        a.grid(alpha=0.3)
    axs[0].legend(fontsize=8)
    return save_figure(fig, path, 130)
