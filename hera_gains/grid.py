"""Grid driver: trim, linearize, design and check the inner loops over a (V, h) grid.

For each point of the full grid at one mass:

1. envelope: a point is flyable when a level trim exists (``hera_sym.analysis.trim.trim``, which
   refuses stall, throttle > 1, elevator and data-range violations) and V >= 1.1 V_S
   (``hera_sym.analysis.envelope.stall_speed`` at that altitude and mass); otherwise it is recorded
   as
   ``outside`` with the reason;
2. design (:func:`hera_gains.design.design_point`) on the linear model of
   :mod:`hera_gains.plants`, verified with python-control (:func:`hera_gains.design.verify`); a
   flyable point whose design misses the floor or the target is ``failed``, with the reasons;
3. tables: the designed gains are regularized and the other points filled by the rule of
   :mod:`hera_gains.smoothing`; the tabulated gains are checked again at every trimmable point,
   and the smoothing weight is reduced (down to 0: designed gains kept exactly) until every
   designed point still meets the floor and the target with its tabulated gains.

Points are processed by a ``multiprocessing.Pool`` (two workers by default); every worker
loads the aircraft once (``Aircraft.load`` is cached, in memory and on disk). The per-point
work is :mod:`hera_gains.point`. Workers ignore Ctrl-C, die quietly on SIGTERM and end with
the command, however it ends (:mod:`hera_sym.core.workers`): the parent alone handles an
interrupt, stops the pool and reports it in one line (``hera-sym gains`` exits 130 or 143).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from threadpoolctl import threadpool_limits

from hera_gains.plants import Gains
from hera_gains.point import check_record, design_record
from hera_gains.smoothing import smooth_fill_log
from hera_gains.spec import DEFAULT_SPEC
from hera_sym.analysis.envelope import EnvelopeError, stall_speed
from hera_sym.control.gain_schedule import GAIN_NAMES
from hera_sym.core.errors import HeraError
from hera_sym.core.workers import start_worker
from hera_sym.model.data import dataset_fingerprint, json_safe
from hera_sym.model.plant import PARAMS, Aircraft

SUMMARY_DIGITS = 8  # significant digits of the floats of the summary (and records.json)
_INTERRUPTS = {signal.SIGINT, signal.SIGTERM}

_AC = None  # the aircraft of this (worker) process


class GridError(HeraError):
    """A grid cannot be designed (no flyable point, bad grid)."""


_BLAS_LIMIT = None


def _init_worker(dataset, single_thread_blas=False, parent=None):
    """Load the aircraft in a worker; with several workers, one BLAS thread each (two
    processes each running a two-thread BLAS on two cores oversubscribe them: measured
    24 s instead of 17 s for the default grid). A pool worker (``parent``: the command's
    process id) ignores SIGINT, takes the default action on SIGTERM and ends with its parent
    (:func:`hera_sym.core.workers.start_worker`), then unblocks both signals (the parent
    blocked them around the fork, so no signal reaches a worker before this)."""
    global _AC, _BLAS_LIMIT

    if parent is not None:
        start_worker(parent)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _INTERRUPTS)
    if single_thread_blas:
        # load every BLAS the tasks use first: the limit only reaches loaded libraries
        import control  # noqa: F401
        import scipy.linalg  # noqa: F401
        import scipy.optimize  # noqa: F401

        _BLAS_LIMIT = threadpool_limits(limits=1, user_api="blas")
    _AC = Aircraft.load(dataset)


def _design_task(args):
    i, v, h, m, vs, spec, p, start = args
    return i, design_record(_AC, v, h, m, vs, spec, p, start)


def _check_task(args):
    i, v, h, m, spec, gains, p = args
    return i, check_record(_AC, v, h, m, spec, gains, p)


def _round(a):
    return np.vectorize(lambda x: float(f"{x:.12g}"))(np.asarray(a, float))


@dataclass
class GridResult:
    """Outcome of :func:`design_grid`.

    Attributes
    ----------
    speeds_mps, altitudes_m : breakpoints; mass_kg : design mass
    records : list of point records, airspeed slowest (``records[i * nh + j]``)
    gains : {name: (nV, nh) array} tabulated (regularized and filled) gains
    status : (nV, nh) array of 'designed' / 'failed' / 'outside'
    smoothing_weight : the weight finally used; elapsed_s : wall time
    """

    speeds_mps: np.ndarray
    altitudes_m: np.ndarray
    mass_kg: float
    spec: object
    records: list
    gains: dict
    status: np.ndarray
    smoothing_weight: float
    elapsed_s: float = 0.0
    jobs: int = 1
    files: list = field(default_factory=list)
    dataset_sha256: str = ""
    params: tuple | None = None  # the design parameters (PARAMS order), None: the dataset's

    def record(self, speed, altitude):
        """The record of the grid point (speed, altitude)."""
        i = int(np.argmin(np.abs(self.speeds_mps - speed)))
        j = int(np.argmin(np.abs(self.altitudes_m - altitude)))
        return self.records[i * len(self.altitudes_m) + j]

    def summary(self):
        """The JSON object of ``hera-sym gains --json`` (see :mod:`hera_gains.cli`)."""
        return summarize(self)


def _pool_map(fn, tasks, jobs, dataset, progress, label):
    """Run ``fn`` over ``tasks`` (each returns (index, result)) on ``jobs`` processes."""
    out = [None] * len(tasks)
    bar = _progress_bar(progress, label, len(tasks))
    try:
        if jobs <= 1:
            _init_worker(dataset)
            for t in tasks:
                i, r = fn(t)
                out[i] = r
                bar.advance()
        else:
            # workers start with SIGINT and SIGTERM blocked and set their own handlers
            # before unblocking them; a signal meanwhile waits for the parent
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, _INTERRUPTS)
            try:
                pool = mp.Pool(jobs, initializer=_init_worker,
                               initargs=(dataset, True, os.getpid()))
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            with pool:  # leaving it (also by an exception) terminates the workers
                for i, r in pool.imap_unordered(fn, tasks, chunksize=1):
                    out[i] = r
                    bar.advance()
    finally:
        bar.close()
    return out


class _NoBar:
    def advance(self):
        pass

    def close(self):
        pass


class _RichBar:
    def __init__(self, label, total):
        self.p = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                          TimeElapsedColumn(), console=Console(file=sys.stderr),
                          transient=True)
        self.p.start()
        self.task = self.p.add_task(label, total=total)

    def advance(self):
        self.p.advance(self.task)

    def close(self):
        self.p.stop()


def _progress_bar(progress, label, total):
    return _RichBar(label, total) if progress else _NoBar()


def design_grid(speeds, altitudes, mass=None, dataset=None, spec=DEFAULT_SPEC, jobs=2,
                progress=False, params=None, start=None):
    """Design the inner-loop gains over the (speeds x altitudes) grid at ``mass``.

    Parameters
    ----------
    speeds, altitudes : 1-D increasing breakpoints [m/s], [m] (at least 4 each)
    mass : total mass [kg] (default: the dataset's zero-fuel mass plus its default fuel load)
    dataset : dataset folder (default: bundled tables/uera)
    spec : :class:`hera_gains.spec.DesignSpec`
    jobs : worker processes (1 = serial, in this process)
    progress : show a rich progress bar on stderr
    params : design parameters (``PARAMS`` order, SI; default the dataset's): the gains of
        that design (a design study's); the default mass then has its zero-fuel mass
    start : optional ``start(speed, altitude) -> (K_thetaP, K_thetaI, K_thetaD)``: where each
        point's pitch design starts (a design study starts from the dataset's own gain set:
        a neighbouring design's optimum is near, and the optimizer needs about half the
        evaluations); default the normalized start of :mod:`hera_gains.design`

    Returns
    -------
    GridResult
    """

    t0 = time.perf_counter()
    speeds = np.asarray(speeds, float)
    altitudes = np.asarray(altitudes, float)
    dataset = None if dataset is None else str(dataset)
    ac = Aircraft.load(dataset)  # before the pool: forked workers inherit it
    p = None if params is None else tuple(float(v) for v in params)
    if mass is None:
        mass = ac.default_mass() if p is None else (
            ac.default_mass() - ac.zero_fuel_mass + PARAMS.unpack(p)["zero_fuel_mass"])
    mass = float(mass)
    vs = {}
    for h in altitudes:
        try:
            vs[h] = stall_speed(ac, h, mass, p).speed
        except EnvelopeError:
            vs[h] = math.nan  # the trim then decides alone
    nv, nh = len(speeds), len(altitudes)
    tasks = [(i * nh + j, float(v), float(h), mass, vs[h], spec, p,
              None if start is None else tuple(float(g) for g in start(float(v), float(h))))
             for i, v in enumerate(speeds) for j, h in enumerate(altitudes)]
    records = _pool_map(_design_task, tasks, jobs, dataset, progress, "designing")
    status = np.array([r["status"] for r in records]).reshape(nv, nh)
    known = status == "designed"
    if not known.any():
        reasons = sorted({r["reason"].split(":")[0] for r in records})
        raise GridError(f"no grid point could be designed at {mass:g} kg ({'; '.join(reasons)})")
    raw = {n: np.array([r["design"]["gains"][n] if r["status"] == "designed" else np.nan
                        for r in records]).reshape(nv, nh) for n in GAIN_NAMES}
    trimmable = [k for k, r in enumerate(records) if "trim" in r]
    mu = float(spec.smoothing)
    while True:
        # rounded to the 12 significant digits of the CSV tables: every file carries, and
        # every check uses, exactly the tabulated numbers
        tab = {n: _round(smooth_fill_log(raw[n], known, mu)) for n in GAIN_NAMES}
        ctasks = [(k, tasks[k][1], tasks[k][2], mass, spec,
                   Gains(**{n: float(tab[n].flat[k]) for n in GAIN_NAMES}), p)
                  for k in trimmable]
        res = _pool_map(_check_task, [(i,) + t[1:] for i, t in enumerate(ctasks)], jobs,
                        dataset, progress, f"checking (smoothing {mu:g})")
        checks = {ctasks[i][0]: c for i, c in enumerate(res)}
        bad = [k for k in np.flatnonzero(known.ravel())
               if not (checks[k] and checks[k]["meets_floor"] and checks[k]["meets_target"])]
        if not bad or mu == 0.0:
            break
        mu = mu / 4.0 if mu > spec.smoothing / 20.0 else 0.0
    for k, r in enumerate(records):
        r["gains"] = {n: float(tab[n].flat[k]) for n in GAIN_NAMES}
        r["filled"] = r["status"] != "designed"
        r["check"] = checks.get(k)
        c = r["check"]
        r["pass"] = bool(r["status"] == "designed" and c and c["meets_floor"]
                         and c["meets_target"])
        if r["status"] == "designed" and not r["pass"]:
            r["reason"] = "tabulated gains miss: " + "; ".join(c["failures"] if c else [])
    return GridResult(speeds_mps=speeds, altitudes_m=altitudes, mass_kg=mass, spec=spec,
                      records=records, gains=tab, status=status, smoothing_weight=mu,
                      elapsed_s=time.perf_counter() - t0, jobs=jobs,
                      dataset_sha256=dataset_fingerprint(dataset), params=p)


def _finite(values):
    vals = [v for v in values if v is not None and math.isfinite(v)]
    return vals


def loop_statistics(checks, loop):
    """Extremes of one loop's margins and step metrics over a list of check dicts."""
    pm = _finite([c[loop]["margins"]["phase_margin_deg"] for c in checks])
    gm = [c[loop]["margins"]["gain_margin_db"] for c in checks]
    dm = _finite([c[loop]["margins"]["disk_margin"] for c in checks])
    steps = [c[loop]["step"] for c in checks if c[loop]["step"]]
    tr = _finite([s["rise_time_s"] for s in steps])
    return {
        "min_phase_margin_deg": min(pm) if pm else None,
        "min_gain_margin_db": min(gm) if gm else None,
        "min_disk_margin": min(dm) if dm else None,
        "max_overshoot_pct": max([s["overshoot_pct"] for s in steps], default=None),
        "rise_time_s": {"min": min(tr) if tr else None, "max": max(tr) if tr else None},
        "max_settling_time_s": max(_finite([s["settling_time_s"] for s in steps]),
                                   default=None),
    }


def summarize(result):
    """Summary dict of a :class:`GridResult` (JSON keys of ``hera-sym gains``)."""
    recs = result.records
    designed = [r for r in recs if r["status"] == "designed"]
    checks = [r["check"] for r in designed if r["check"]]
    loops = {lp: loop_statistics(checks, lp) for lp in ("pitch", "throttle")}

    def worst(key, fn):
        vals = [loops[lp][key] for lp in loops if loops[lp][key] is not None]
        return fn(vals) if vals else None

    not_designed = [{"speed_mps": r["speed_mps"], "altitude_m": r["altitude_m"],
                     "status": r["status"], "reason": r["reason"]}
                    for r in recs if not r["pass"]]
    tr_min = worst("rise_time_s", lambda v: min(x["min"] for x in v if x["min"] is not None))
    tr_max = worst("rise_time_s", lambda v: max(x["max"] for x in v if x["max"] is not None))
    n_out = sum(r["status"] == "outside" for r in recs)
    n_fail = sum(r["status"] == "failed" for r in recs)
    change = [abs(r["gains"][n] / r["design"]["gains"][n] - 1.0) for r in designed
              for n in GAIN_NAMES]
    return json_safe({
        "grid": {"speeds_mps": [float(v) for v in result.speeds_mps],
                 "altitudes_m": [float(h) for h in result.altitudes_m]},
        "mass_kg": result.mass_kg,
        "points": {"total": len(recs), "designed": sum(r["pass"] for r in recs),
                   "failed": len(not_designed), "outside_envelope": n_out,
                   "missed_target": n_fail, "reasons": not_designed},
        "min_phase_margin_deg": worst("min_phase_margin_deg", min),
        "min_gain_margin_db": worst("min_gain_margin_db", min),
        "min_disk_margin": worst("min_disk_margin", min),
        "max_overshoot_pct": worst("max_overshoot_pct", max),
        "rise_time_s": {"min": tr_min, "max": tr_max},
        "loops": loops,
        "smoothing_weight": result.smoothing_weight,
        "max_smoothing_change_pct": 100.0 * max(change, default=0.0),
        "fill_rule": "thin-plate (second-difference) fill in log space, see hera_gains.smoothing",
        "elapsed_s": result.elapsed_s,
        "jobs": result.jobs,
        "files": [str(f) for f in result.files],
    }, digits=SUMMARY_DIGITS)
