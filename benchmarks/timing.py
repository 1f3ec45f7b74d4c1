"""Small timing helpers shared by the benchmarks: medians over repeats."""

import statistics
import time


def median_time(fn, repeat=7, number=1):
    """Median wall time [s] of ``number`` calls of ``fn``, over ``repeat`` repeats, per call."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return statistics.median(times)


def report(label, seconds, peer_label=None, peer_seconds=None, unit="ms"):
    """Print one figure, with its peer and the ratio when given."""
    scale = {"ms": 1e3, "s": 1.0, "us": 1e6}[unit]
    line = f"{label:<48} {seconds * scale:10.3f} {unit}"
    if peer_label is not None:
        line += (f"   | {peer_label}: {peer_seconds * scale:.3f} {unit}"
                 f"   ratio {peer_seconds / seconds:.1f}x")
    print(line, flush=True)


def verdict(label, seconds, limit, unit="ms"):
    """Print whether a figure meets its target (``seconds < limit``); return True if it does."""
    scale = {"ms": 1e3, "s": 1.0, "us": 1e6}[unit]
    ok = seconds < limit
    print(f"  target {label}: {seconds * scale:.3f} {unit} < {limit * scale:g} {unit}   "
          f"{'PASS' if ok else 'FAIL'}", flush=True)
    return ok
