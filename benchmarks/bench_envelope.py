"""Envelope benchmarks: one envelope (40 altitudes), the envelope tables over (h, m), and the
``hera-sym envelope`` CLI wall time. Peer: the brute-force way, a scan of full-throttle and level
trims over 200 speeds per altitude (what a hand-written loop does), at the same altitudes."""

import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import median_time, report  # noqa: E402

from hera_sym import Aircraft  # noqa: E402
from hera_sym.analysis.envelope import envelope  # noqa: E402
from hera_sym.analysis.envelope_tables import compute_envelope_tables  # noqa: E402
from hera_sym.analysis.trim import trim_batch  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
HERA = Path(sys.executable).with_name("hera-sym")


def scan_envelope(ac, mass, altitudes, n_speeds=200):
    """Peer: V_S, V_max, max ROC, V_y, gamma_max by scanning trims over speed."""
    v = np.linspace(55.0, 200.0, n_speeds)
    out = []
    for h in altitudes:
        lvl = trim_batch(ac, v, h, mass)
        full = trim_batch(ac, v, h, mass, throttle=1.0)
        ok = lvl["success"]
        roc = np.where(full["converged"], v * np.sin(full["gamma"]), -np.inf)
        out.append((v[ok].min() if ok.any() else np.nan, v[ok].max() if ok.any() else np.nan,
                    roc.max(), v[np.argmax(roc)], full["gamma"].max()))
    return out


def main():
    ac = Aircraft.load()
    env = envelope(ac, 26000.0)  # warm-up (builds the NLP once)
    alts = env.altitude
    t_env = median_time(lambda: envelope(ac, 26000.0, n_altitudes=40), repeat=3)
    scan_envelope(ac, 26000.0, alts[:2])
    t_scan = median_time(lambda: scan_envelope(ac, 26000.0, alts), repeat=3)
    report("envelope, 40 altitudes (NLP, exact)", t_env, "trim scan, 200 speeds (0.7 m/s "
           "resolution)", t_scan, unit="s")
    print(f"  target < 5 s: {'PASS' if t_env < 5.0 else 'MISS'}")
    t0 = time.perf_counter()
    data = compute_envelope_tables(ac)
    t_tab = time.perf_counter() - t0
    n = data["V_S"][1].size
    print(f"envelope tables ({n} (h, m) points + {data['gamma_max'][1].size} gamma_max "
          f"points): {t_tab:.2f} s (one run)")
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run([str(HERA), "envelope", "--mass", "26000", "--json"], check=True,
                       capture_output=True, cwd=ROOT)
        walls.append(time.perf_counter() - t0)
    peer = []
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import casadi"], check=True, capture_output=True)
        peer.append(time.perf_counter() - t0)
    report("hera-sym envelope --json (wall)", float(np.median(walls)), "python -c 'import casadi'",
           float(np.median(peer)), unit="s")
    print(f"  target < 8 s: {'PASS' if np.median(walls) < 8.0 else 'MISS'}")


if __name__ == "__main__":
    main()
