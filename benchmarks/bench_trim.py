"""Trim and linearization speed: single trim, linearization, batch, 50 x 50 grid, CLI.

Each figure is a median over repeats next to a peer measured in the same run; ``ratio`` is
peer time / hera time (above 1: hera is faster). Run with ``.venv/bin/python
benchmarks/bench_trim.py`` or ``.venv/bin/python benchmarks/run.py trim``.

Peers
-----
* single trim: ``scipy.optimize.fsolve`` on the same three trim equations, the residual
  evaluated numerically through ``equilibrium.residual_function(ac, "speed")``, from the same
  initial guess; once with fsolve's own forward-difference Jacobian (no analytic Jacobian) and
  once with an exact CasADi Jacobian built here (``fprime``).
* linearization: central finite differences of ``ac.f`` (20 numeric calls, A and B only; the
  hera side also returns C and D).
* batch and grid: a Python loop of single ``trim`` (and ``matrices``) calls.
* CLI: ``python -c "import casadi"`` as a subprocess, the start-up floor.
"""

from __future__ import annotations

import importlib
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from timing import median_time, report, verdict  # noqa: E402

from hera_sym.model.plant import Aircraft  # noqa: E402

# ``hera_sym.analysis.trim`` and ``hera_sym.analysis.linearize`` are shadowed by functions of the
# same name in
# the package namespace, so fetch the modules explicitly.
trim_mod = importlib.import_module("hera_sym.analysis.trim")
eq = importlib.import_module("hera_sym.analysis.equilibrium")
lin = importlib.import_module("hera_sym.analysis.linearize")

V0, H0 = 100.0, 3000.0
N_BATCH = 100  # points of the batch trim + linearization figure
N_GRID = 50  # grid side: N_GRID x N_GRID points
N_LOOP = 100  # points of the single-trim loop peer of the grid


def _timed_once(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def _xu_from_batch(ac, res, p):
    """States [8, n] and inputs [2, n] of ``trim_batch`` results (numeric state_from_trim)."""
    a, v, gm, h = res["alpha"], res["speed"], res["gamma"], res["altitude"]
    m_ker, m_h2 = ac.fuel_split(res["mass"], p[0])
    zero = np.zeros_like(a)
    x = np.vstack([v * np.cos(a), v * np.sin(a), zero, zero, -h, a + gm,
                   np.broadcast_to(m_ker, a.shape), np.broadcast_to(m_h2, a.shape)])
    u = np.vstack([res["delta_e"], res["delta_T"]])
    return x, u


# -- 1. single trim -----------------------------------------------------------------------
def bench_single_trim(ac):
    from scipy.optimize import fsolve

    print("-- single trim at V = 100 m/s, h = 3000 m (given V, gamma = 0)", flush=True)
    p = np.asarray(ac.p_default, float)
    mass = ac.default_mass()
    pp = trim_mod._op_params(ac, "speed", V0, 0.0, None, H0, mass, p)
    guess = trim_mod._initial_guess(ac, "speed", V0, 0.0, None, H0, mass, p)
    res_fn = eq.residual_function(ac, "speed")
    g = eq.rootfinder(ac, "speed")
    zs, ps = ca.SX.sym("z", 3), ca.SX.sym("P", res_fn.size1_in(1))
    jac_fn = ca.Function("trim_jac", [zs, ps], [ca.jacobian(res_fn(zs, ps), zs)])

    def resid(z):
        return np.array(res_fn(z, pp)).ravel()

    def jac(z):
        return np.array(jac_fn(z, pp))

    def hera_trim():
        return trim_mod.trim(ac, speed=V0, altitude=H0)

    def hera_newton():
        return np.array(g(guess, pp)).ravel()

    def peer_fd():
        return fsolve(resid, guess, xtol=1e-12, full_output=True)

    def peer_jac():
        return fsolve(resid, guess, fprime=jac, xtol=1e-12, full_output=True)

    t_first, op = _timed_once(hera_trim)
    z_ref = np.array([op.alpha, op.elevator, op.throttle])
    z_fd, info_fd, *_ = peer_fd()
    z_jac, info_jac, *_ = peer_jac()
    print(f"  agreement |z_fsolve - z_hera|: no-Jac {np.max(np.abs(z_fd - z_ref)):.1e}, "
          f"Jac {np.max(np.abs(z_jac - z_ref)):.1e}; residual evals fsolve {info_fd['nfev']} "
          f"(no-Jac) / {info_jac['nfev']} + {info_jac['njev']} Jac; hera residual "
          f"{op.residual_norm:.1e}", flush=True)
    print(f"  (first trim() call in this process: {t_first * 1e3:.1f} ms)", flush=True)

    t_trim = median_time(hera_trim, repeat=7, number=40)
    t_newton = median_time(hera_newton, repeat=7, number=100)
    t_fd = median_time(peer_fd, repeat=7, number=40)
    t_jac = median_time(peer_jac, repeat=7, number=40)
    report("trim() complete (guess, Newton, outputs, checks)", t_trim,
           "fsolve, no analytic Jacobian", t_fd)
    report("trim() complete", t_trim, "fsolve + CasADi Jacobian", t_jac)
    report("rootfinder call only (Newton, same guess)", t_newton,
           "fsolve, no analytic Jacobian", t_fd)
    report("rootfinder call only", t_newton, "fsolve + CasADi Jacobian", t_jac)
    print("  target: none set for a single trim (compare with the peers)", flush=True)
    return op


# -- 2. linearization ----------------------------------------------------------------------
def bench_linearization(ac, op):
    print("-- linearization at the same trim point (8 states, 2 inputs)", flush=True)
    x, u, p = op.x, op.u, op.p
    nx, nu = x.size, u.size
    f = ac.f

    def fd():
        a = np.empty((nx, nx))
        b = np.empty((nx, nu))
        for j in range(nx):
            e = 1e-5 * max(1.0, abs(x[j]))
            xp, xm = x.copy(), x.copy()
            xp[j] += e
            xm[j] -= e
            a[:, j] = (np.array(f(xp, u, p)).ravel() - np.array(f(xm, u, p)).ravel()) / (2 * e)
        for j in range(nu):
            e = 1e-6
            up, um = u.copy(), u.copy()
            up[j] += e
            um[j] -= e
            b[:, j] = (np.array(f(x, up, p)).ravel() - np.array(f(x, um, p)).ravel()) / (2 * e)
        return a, b

    def hera_matrices():
        return lin.matrices(ac, x, u, p)

    def hera_ss():
        return lin.linearize(ac, op)

    a_ad, b_ad = hera_matrices()[0:2]
    a_fd, b_fd = fd()
    err = max(np.max(np.abs(a_fd - a_ad)) / max(1.0, np.max(np.abs(a_ad))),
              np.max(np.abs(b_fd - b_ad)) / max(1.0, np.max(np.abs(b_ad))))
    t_first, _ = _timed_once(hera_ss)  # imports python-control
    print(f"  agreement finite differences vs AD (max abs / max(1, |M|)): {err:.1e}; first "
          f"linearize() call (imports python-control): {t_first * 1e3:.0f} ms", flush=True)
    t_mat = median_time(hera_matrices, repeat=7, number=200)
    t_ss = median_time(hera_ss, repeat=7, number=50)
    t_fd = median_time(fd, repeat=7, number=50)
    report("matrices() -> A, B, C, D (exact AD)", t_mat, "central FD of ac.f (A, B)", t_fd)
    report("linearize() -> control.StateSpace", t_ss, "central FD of ac.f (A, B)", t_fd)
    print("  target: none set for a single linearization (compare with the peer)", flush=True)


# -- 3. batch trim + linearization -------------------------------------------------------
def bench_batch(ac):
    n = N_BATCH
    side = int(round(np.sqrt(n)))
    vv, hh = np.meshgrid(np.linspace(90.0, 150.0, side), np.linspace(0.0, 6000.0, side))
    v, h = vv.ravel(), hh.ravel()
    n = v.size
    print(f"-- batch: trim + linearization of {n} points (V 90..150 m/s x h 0..6000 m)",
          flush=True)
    p = np.asarray(ac.p_default, float)
    jmap = lin.jacobian_function(ac).map(n)
    pmat = np.tile(p[:, None], (1, n))

    def hera_batch():
        res = trim_mod.trim_batch(ac, v, h, p=p)
        x, u = _xu_from_batch(ac, res, p)
        return res, [np.array(m) for m in jmap(x, u, pmat)]

    def peer_loop():
        for k in range(n):
            op = trim_mod.trim(ac, speed=v[k], altitude=h[k], p=p, check=False)
            lin.matrices(ac, op.x, op.u, op.p)

    t_first, (res, mats) = _timed_once(hera_batch)
    # check the mapped A against the single-point A at one point
    k = n // 2
    op = trim_mod.trim(ac, speed=v[k], altitude=h[k], p=p, check=False)
    a1 = lin.matrices(ac, op.x, op.u, op.p)[0]
    a_map = mats[0][:, k * a1.shape[1]:(k + 1) * a1.shape[1]]
    print(f"  {int(res['success'].sum())}/{n} points feasible; mapped A vs single A at one "
          f"point: {np.max(np.abs(a_map - a1)):.1e}; first call (builds the map for n={n}): "
          f"{t_first * 1e3:.0f} ms", flush=True)
    t_batch = median_time(hera_batch, repeat=7) / n
    t_loop = median_time(peer_loop, repeat=5) / n
    report("trim_batch + mapped jacobians, per point", t_batch,
           "loop trim()+matrices(), per point", t_loop)
    return verdict("batch trim + linearization per point", t_batch, 2e-3)


# -- 4. 50 x 50 grid -------------------------------------------------------------------------
def bench_grid(ac):
    n = N_GRID * N_GRID
    print(f"-- grid: {N_GRID} x {N_GRID} trims with trim_batch (V 80..160 m/s x h 0..8000 m)",
          flush=True)
    vv, hh = np.meshgrid(np.linspace(80.0, 160.0, N_GRID), np.linspace(0.0, 8000.0, N_GRID))
    v, h = vv.ravel(), hh.ravel()
    sub = np.linspace(0, n - 1, N_LOOP).round().astype(int)

    def hera_grid():
        return trim_mod.trim_batch(ac, v, h)

    def peer_loop():
        for k in sub:
            trim_mod.trim(ac, speed=v[k], altitude=h[k], check=False)

    t_first, res = _timed_once(hera_grid)
    print(f"  {int(res['success'].sum())}/{n} points feasible; first call (builds the map for "
          f"n={n}): {t_first:.2f} s", flush=True)
    t_grid = median_time(hera_grid, repeat=5)
    t_loop = median_time(peer_loop, repeat=5) / len(sub) * n
    report(f"trim_batch {N_GRID}x{N_GRID} grid, total", t_grid,
           f"loop of trim() on {len(sub)} pts, x{n // len(sub)}", t_loop, unit="s")
    ok = verdict(f"{N_GRID}x{N_GRID} grid total", t_grid, 5.0, unit="s")
    _grid_breakdown(ac, v, h)
    return ok


def _grid_breakdown(ac, v, h):
    """Where the time of ``trim_batch`` goes (uses its private helpers; skipped if they move)."""
    try:
        n = v.size
        p = np.asarray(ac.p_default, float)
        m = np.full(n, ac.default_mass())
        gm = np.zeros(n)
        m_ker, m_h2 = ac.fuel_split(m, p[0])
        pp = np.vstack([gm, v, h, m_ker, m_h2, np.tile(p[:, None], (1, n))])
        g0 = np.zeros((3, n))

        def guesses():
            g0[0], g0[1] = trim_mod._guess(ac, v, h, m, gm, p)  # vectorized over points
            g0[2, :] = 0.5

        guesses()
        g_thr = eq.rootfinder_map(ac, "speed", n)
        g_ser = eq.rootfinder(ac, "speed").map(n)
        rmap = eq.residual_function(ac, "speed").map(n)
        zf = np.array(g_thr(g0, pp))
        g_ser(g0, pp)
        t_g = median_time(guesses, repeat=3)
        t_thr = median_time(lambda: g_thr(g0, pp), repeat=3)
        t_ser = median_time(lambda: g_ser(g0, pp), repeat=3)
        t_res = median_time(lambda: rmap(zf, pp), repeat=3)
    except Exception as err:  # pragma: no cover - only if the library internals change
        print(f"  breakdown skipped: {err!r}", flush=True)
        return
    print(f"  breakdown: initial guesses (numpy) {t_g * 1e3:.0f} ms, mapped Newton "
          f"(thread x2) {t_thr * 1e3:.0f} ms [serial map {t_ser * 1e3:.0f} ms], residual "
          f"check {t_res * 1e3:.1f} ms", flush=True)


# -- 5. CLI -----------------------------------------------------------------------------------
def bench_cli():
    print("-- CLI: hera-sym trim --speed 100 --altitude 3000 --json (subprocess wall time)",
          flush=True)
    exe = Path(sys.executable).parent / "hera-sym"
    hera = str(exe) if exe.exists() else shutil.which("hera-sym")
    if hera is None:
        print("  hera console script not found; skipped", flush=True)
        return None
    cmd = [hera, "trim", "--speed", "100", "--altitude", "3000", "--json"]
    floor = [sys.executable, "-c", "import casadi"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        print(f"  hera-sym trim failed ({out.returncode}): {out.stderr.strip()}", flush=True)
        return False
    json.loads(out.stdout)

    def run_cli():
        subprocess.run(cmd, capture_output=True, check=True)

    def run_floor():
        subprocess.run(floor, capture_output=True, check=True)

    t_cli = median_time(run_cli, repeat=5)
    t_floor = median_time(run_floor, repeat=5)
    report("hera-sym trim --json, wall", t_cli, "python -c 'import casadi'", t_floor, unit="s")
    return verdict("CLI wall time", t_cli, 2.0, unit="s")


def main():
    t0 = time.perf_counter()
    print("(ratio = peer time / hera time; above 1 means hera is faster)", flush=True)
    t_load, ac = _timed_once(Aircraft.load)
    print(f"Aircraft.load(): {t_load * 1e3:.0f} ms", flush=True)
    op = bench_single_trim(ac)
    bench_linearization(ac, op)
    results = {"batch": bench_batch(ac), "grid": bench_grid(ac), "cli": bench_cli()}
    passed = [k for k, v in results.items() if v]
    failed = [k for k, v in results.items() if v is False]
    print(f"targets: {len(passed)} pass ({', '.join(passed) or '-'}), {len(failed)} fail "
          f"({', '.join(failed) or '-'}); bench_trim took {time.perf_counter() - t0:.1f} s",
          flush=True)


if __name__ == "__main__":
    main()
