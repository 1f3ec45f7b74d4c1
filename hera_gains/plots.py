"""Plots of a gain schedule: gain surfaces (paper Figs. 23-24), margins map, corner steps.

Figures are built with matplotlib's object-oriented API (no pyplot, so a notebook or script
keeps its backend; display or save the returned Figure), as in ``hera_sym.plots.envelope``.
Every function takes a :class:`hera_gains.grid.GridResult` or a
:class:`hera_sym.control.gain_schedule.GainSet`
(anything with ``speeds_mps``, ``altitudes_m``, ``gains``, ``status``, ``records``,
``mass_kg``) and returns a matplotlib figure; :func:`write_plots` saves them all.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hera_gains.design import reference_step
from hera_gains.plants import Gains, point_plant
from hera_gains.spec import DEFAULT_SPEC
from hera_sym.analysis.trim import trim
from hera_sym.control.gain_schedule import GAIN_NAMES, GAIN_UNITS
from hera_sym.model.plant import Aircraft
from hera_sym.model.tables import bspline_interpolant
from hera_sym.plots.envelope import save_figure

_TEX = {"K_thetaP": r"$K_{\theta P}$", "K_thetaI": r"$K_{\theta I}$",
        "K_thetaD": r"$K_{\theta D}$", "K_dTP": r"$K_{\delta TP}$", "K_dTI": r"$K_{\delta TI}$"}


def _figure(**kw):
    from matplotlib.figure import Figure  # heavy import: matplotlib

    return Figure(**kw)


def surface_figure(gs, name, fine=41):
    """3-D surface of one gain over (V, h): the B-spline through the table (as the controller
    interpolates it), designed points as dots and filled points as crosses."""

    v, h = np.asarray(gs.speeds_mps), np.asarray(gs.altitudes_m)
    f = bspline_interpolant(f"gain_{name}", [v, h], np.asarray(gs.gains[name]))
    vv, hh = np.meshgrid(np.linspace(v[0], v[-1], fine), np.linspace(h[0], h[-1], fine),
                         indexing="ij")
    pts = np.vstack([vv.ravel(), hh.ravel()])
    zz = np.array(f.map(pts.shape[1])(pts)).reshape(vv.shape)
    fig = _figure(figsize=(6.4, 4.8))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(vv, hh / 1000.0, zz, cmap="viridis", alpha=0.85, linewidth=0)
    vg, hg = np.meshgrid(v, h, indexing="ij")
    z = np.asarray(gs.gains[name])
    des = np.asarray(gs.status) == "designed"
    ax.scatter(vg[des], hg[des] / 1000.0, z[des], c="k", s=10, label="designed")
    if (~des).any():
        ax.scatter(vg[~des], hg[~des] / 1000.0, z[~des], c="r", marker="x", s=18,
                   label="filled")
    ax.set_xlabel("airspeed V [m/s]")
    ax.set_ylabel("altitude h [km]")
    from matplotlib.ticker import ScalarFormatter  # heavy import: matplotlib

    fmt = ScalarFormatter(useMathText=True)
    fmt.set_powerlimits((-2, 3))
    ax.zaxis.set_major_formatter(fmt)
    ax.set_zlabel(f"{_TEX[name]} [{GAIN_UNITS[name]}]", labelpad=10)
    ax.set_title(f"Scheduled gain {_TEX[name]} at {gs.mass_kg:g} kg")
    ax.legend(loc="upper left", fontsize="small")
    fig.tight_layout()
    return fig


def _field(gs, loop, key):
    out = np.full(len(gs.records), np.nan)
    for k, r in enumerate(gs.records):
        c = r.get("check")
        if c and c.get(loop):
            val = c[loop]["margins"].get(key)
            out[k] = np.nan if val is None else val
    return out.reshape(len(gs.speeds_mps), len(gs.altitudes_m))


def margins_figure(gs, spec=DEFAULT_SPEC):
    """Margins over the grid with the tabulated gains: pitch and throttle phase margin,
    pitch gain margin and pitch disk margin. Points outside the envelope are hatched (their
    values, where a trim exists, are shown for information)."""
    from matplotlib.patches import Rectangle  # heavy import: matplotlib

    v, h = np.asarray(gs.speeds_mps), np.asarray(gs.altitudes_m)
    fl = spec.floor
    # colour scale from the floor (red) to comfortably above it (green), the same for all grids
    panels = [("pitch", "phase_margin_deg", "pitch phase margin [deg]",
               fl.min_phase_margin_deg, (fl.min_phase_margin_deg, 90.0)),
              ("pitch", "gain_margin_db", "pitch gain margin [dB]", fl.min_gain_margin_db,
               (fl.min_gain_margin_db, 30.0)),
              ("pitch", "disk_margin", "pitch disk margin [-]", None, (0.4, 1.6)),
              ("throttle", "phase_margin_deg", "throttle phase margin [deg]",
               fl.min_phase_margin_deg, (fl.min_phase_margin_deg, 90.0))]
    fig = _figure(figsize=(11, 7.5))
    axes = fig.subplots(2, 2, sharex=True, sharey=True)
    des = np.asarray(gs.status) == "designed"
    for ax, (loop, key, title, floor, lim) in zip(axes.ravel(), panels, strict=True):
        z = _field(gs, loop, key)
        m = ax.pcolormesh(v, h / 1000.0, z.T, shading="nearest", cmap="RdYlGn", vmin=lim[0],
                          vmax=lim[1])
        fig.colorbar(m, ax=ax)
        for i in range(len(v)):
            for j in range(len(h)):
                if np.isfinite(z[i, j]):
                    ax.text(v[i], h[j] / 1000.0, f"{z[i, j]:.{2 if key == 'disk_margin' else 0}f}",
                            ha="center", va="center", fontsize=6,
                            color="k" if des[i, j] else "0.45")
                if not des[i, j]:
                    ax.add_patch(Rectangle((v[i] - 0.5 * _step(v), h[j] / 1000 - 0.5 *
                                                _step(h) / 1000), _step(v), _step(h) / 1000,
                                               fill=False, hatch="///", ec="0.5", lw=0))
        ttl = title + (f" (floor {floor:g})" if floor is not None else "")
        ax.set_title(ttl, fontsize="medium")
    for ax in axes[-1]:
        ax.set_xlabel("airspeed V [m/s]")
    for ax in axes[:, 0]:
        ax.set_ylabel("altitude h [km]")
    fig.suptitle(f"Inner-loop margins with the tabulated gains at {gs.mass_kg:g} kg "
                 "(hatched: outside the envelope, filled gains)")
    fig.tight_layout()
    return fig


def _step(a):
    return float(np.min(np.diff(a))) if len(a) > 1 else 1.0


def corner_points(gs):
    """The designed points at the corners of the designed region: the slowest and fastest
    designed speeds at the lowest and highest altitude with designed points."""
    des = np.asarray(gs.status) == "designed"
    rows = [j for j in range(len(gs.altitudes_m)) if des[:, j].any()]
    out = []
    for j in (rows[0], rows[-1]):
        ii = np.flatnonzero(des[:, j])
        for i in (ii[0], ii[-1]):
            p = (float(gs.speeds_mps[i]), float(gs.altitudes_m[j]))
            if p not in out:
                out.append(p)
    return out


def corner_steps_figure(gs, dataset=None, spec=DEFAULT_SPEC, points=None, horizon_s=15.0):
    """theta/theta_c, delta_e and T/T_c unit-step responses at the corners of the designed
    region, with the tabulated gains, overlaid with the pitch reference model."""
    import control  # heavy import: python-control


    ac = Aircraft.load(dataset)
    points = corner_points(gs) if points is None else points
    t = np.linspace(0.0, horizon_s, 751)
    fig = _figure(figsize=(7.5, 8.5))
    axes = fig.subplots(3, 1, sharex=True)
    for v, h in points:
        rec = gs.record(v, h)
        g = Gains(**rec["gains"])
        op = trim(ac, speed=v, altitude=h, mass=gs.mass_kg)
        sys = point_plant(ac, op, spec).loops(g)
        lab = f"V {v:g} m/s, h {h:g} m"
        r = control.step_response(sys.sub(["theta_c"], ["theta", "delta_e"]).to_control(), t,
                                  squeeze=False)
        axes[0].plot(t, r.outputs[0, 0], label=lab)
        axes[1].plot(t, r.outputs[1, 0])
        r = control.step_response(sys.sub(["T_c"], ["thrust"]).to_control(), t)
        axes[2].plot(t, r.outputs)
    axes[0].plot(t, reference_step(spec.pitch, t), "k--", lw=1, label="reference model")
    tau = spec.throttle.time_constant_s
    axes[2].plot(t, 1 - np.exp(-t / tau), "k--", lw=1, label=f"first order, {tau:g} s")
    axes[0].set_ylabel(r"$\theta/\theta_c$ [-]")
    axes[1].set_ylabel(r"$\delta_e/\theta_c$ [rad/rad]")
    axes[2].set_ylabel(r"$T/T_c$ [-]")
    axes[2].set_xlabel("time [s]")
    axes[0].legend(fontsize="small")
    axes[2].legend(fontsize="small")
    for ax in axes:
        ax.grid(True, alpha=0.4)
    fig.suptitle("Unit steps at the corners of the designed region (other loop closed)")
    fig.tight_layout()
    return fig


def write_plots(gs, folder, dataset=None, spec=DEFAULT_SPEC):
    """Save every gain surface, the margins map and the corner steps as PNG in ``folder``,
    each whole or not at all (:func:`hera_sym.plots.envelope.save_figure`: a kill while one is
    written leaves the file before, never a truncated PNG)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    figs = [(f"surface_{n}.png", surface_figure(gs, n)) for n in GAIN_NAMES]
    figs.append(("margins_map.png", margins_figure(gs, spec)))
    figs.append(("corner_steps.png", corner_steps_figure(gs, dataset, spec)))
    for fname, fig in figs:
        save_figure(fig, folder / fname, 110)
        files.append(folder / fname)
    return files
