"""Grid driver: trim, linearize, design and check the inner loops over a (V, h) grid.

For each point of the full grid at one mass:

1. envelope: a point is flyable when a level trim exists (``hera_sym.trim.trim``, which
   refuses stall, throttle > 1, elevator and data-range violations) and V >= 1.1 V_S
   (``hera_sym.envelope.stall_speed`` at that altitude and mass); otherwise it is recorded as
   ``outside`` with the reason;
2. design (:func:`tuning.design.design_point`) on the linear model of
   :mod:`tuning.plants`, verified with python-control (:func:`tuning.design.verify`); a
   flyable point whose design misses the floor or the target is ``failed``, with the reasons;
3. tables: the designed gains are regularized and the other points filled by the rule of
   :mod:`tuning.smoothing`; the tabulated gains are checked again at every trimmable point,
   and the smoothing weight is reduced (down to 0: designed gains kept exactly) until every
   designed point still meets the floor and the target with its tabulated gains.

Points are processed by a ``multiprocessing.Pool`` (two workers by default); every worker
loads the aircraft once (``Aircraft.load`` is cached, in memory and on disk).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from hera_sym.errors import HeraError, TrimError
from tuning.spec import DEFAULT_SPEC, GAIN_NAMES, STALL_SPEED_FACTOR

_AC = None  # the aircraft of this (worker) process


class GridError(HeraError):
    """A grid cannot be designed (no flyable point, bad grid)."""


_BLAS_LIMIT = None


def _init_worker(dataset, single_thread_blas=False):
    """Load the aircraft in a worker; with several workers, one BLAS thread each (two
    processes each running a two-thread BLAS on two cores oversubscribe them: measured
    24 s instead of 17 s for the default grid)."""
    global _AC, _BLAS_LIMIT
    from hera_sym.plant import Aircraft

    if single_thread_blas:
        # load every BLAS the tasks use first: the limit only reaches loaded libraries
        import control  # noqa: F401
        import scipy.linalg  # noqa: F401
        import scipy.optimize  # noqa: F401
        from threadpoolctl import threadpool_limits

        _BLAS_LIMIT = threadpool_limits(limits=1, user_api="blas")
    _AC = Aircraft.load(dataset)


def _complex_list(values):
    return [[float(np.real(v)), float(np.imag(v))] for v in
            sorted(np.atleast_1d(values), key=lambda z: (np.real(z), np.imag(z)))]


def _trim_record(op, ac):
    s = op.summary()
    keys = ("speed_mps", "altitude_m", "mass_kg", "alpha_deg", "theta_deg", "elevator_deg",
            "throttle", "thrust_n", "drag_n", "cas_mps", "mach", "lift_coefficient")
    rec = {k: s[k] for k in keys}
    rec["dynamic_pressure_pa"] = op.outputs["qbar"]
    rec["warnings"] = list(op.advisories) + list(op.warnings)  # V_MO/M_MO, data range
    return rec


def _plant_record(plant):
    import control

    from hera_sym.linearize import modes

    air = plant.airframe_pitch_tf()
    return {
        "airframe_theta_per_delta_e": {
            "poles": _complex_list(np.linalg.eigvals(plant.a_air)),
            "zeros": _complex_list(control.zeros(air)),
            "dc_gain": float(np.real(control.dcgain(air))),
        },
        "modes": [m.as_dict() for m in modes(plant.a_full)],
        "elevator_power_per_s2": plant.elevator_power,
        "thrust_per_delta_T": {"gain_n": plant.thrust_gain_n,
                               "poles": [[-1.0 / plant.power_time_constant_s, 0.0]],
                               "time_constant_s": plant.power_time_constant_s},
        "elevator_time_constant_s": plant.elevator_time_constant_s,
        "loop_delay_s": plant.delay_s,
    }


def _trim(ac, speed, altitude, mass):
    from hera_sym.trim import trim

    return trim(ac, speed=speed, altitude=altitude, mass=mass)


def design_record(ac, speed, altitude, mass, stall_speed, spec):
    """Trim, envelope check, plant and design of one grid point: the point's record (dict).

    ``status`` is ``designed`` (meets floor and target), ``failed`` (flyable, design misses;
    ``reason`` lists why) or ``outside`` (no level trim, or V < 1.1 V_S; ``reason``).
    """
    from tuning.design import design_point, verify
    from tuning.plants import point_plant

    rec = {"speed_mps": float(speed), "altitude_m": float(altitude), "mass_kg": float(mass),
           "stall_speed_mps": _num(stall_speed), "status": None, "reason": ""}
    try:
        op = _trim(ac, speed, altitude, mass)
    except TrimError as err:
        rec.update(status="outside", reason=f"no level trim ({err.limit}): {err}")
        return rec
    rec["trim"] = _trim_record(op, ac)
    plant = point_plant(ac, op, spec)
    rec["plant"] = _plant_record(plant)
    vmin = STALL_SPEED_FACTOR * stall_speed
    if math.isfinite(vmin) and speed < vmin:
        rec.update(status="outside",
                   reason=f"below {STALL_SPEED_FACTOR:g} V_S: {speed:g} m/s < "
                          f"{vmin:.2f} m/s (V_S {stall_speed:.2f} m/s at {altitude:g} m)")
        return rec
    t0 = time.perf_counter()
    gains, info = design_point(plant, spec)
    check = verify(plant, gains, spec)
    brief = {k: v for k, v in check.items() if k != "closed_loop_poles"}
    rec["design"] = {"gains": gains.as_dict(), "cost": info["cost"],
                     "evaluations": info["evaluations"],
                     "time_s": time.perf_counter() - t0, "check": brief}
    if check["meets_floor"] and check["meets_target"]:
        rec["status"] = "designed"
    else:
        rec.update(status="failed", reason="design misses: " + "; ".join(check["failures"]))
    return rec


def check_record(ac, speed, altitude, mass, spec, gains):
    """python-control check of tabulated ``gains`` at a point; None if it cannot be
    trimmed."""
    from tuning.design import verify
    from tuning.plants import point_plant

    try:
        op = _trim(ac, speed, altitude, mass)
    except TrimError:
        return None
    return verify(point_plant(ac, op, spec), gains, spec)


def _design_task(args):
    i, v, h, m, vs, spec = args
    return i, design_record(_AC, v, h, m, vs, spec)


def _check_task(args):
    i, v, h, m, spec, gains = args
    return i, check_record(_AC, v, h, m, spec, gains)


def _round(a):
    return np.vectorize(lambda x: float(f"{x:.12g}"))(np.asarray(a, float))


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None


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

    def record(self, speed, altitude):
        """The record of the grid point (speed, altitude)."""
        i = int(np.argmin(np.abs(self.speeds_mps - speed)))
        j = int(np.argmin(np.abs(self.altitudes_m - altitude)))
        return self.records[i * len(self.altitudes_m) + j]

    def summary(self):
        """The JSON object of ``hera gains --json`` (see :mod:`tuning.cli`)."""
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
            import multiprocessing as mp

            with mp.Pool(jobs, initializer=_init_worker, initargs=(dataset, True)) as pool:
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
        import sys

        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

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
                progress=False):
    """Design the inner-loop gains over the (speeds x altitudes) grid at ``mass``.

    Parameters
    ----------
    speeds, altitudes : 1-D increasing breakpoints [m/s], [m] (at least 4 each)
    mass : total mass [kg] (default: the dataset's default fuel load)
    dataset : dataset folder (default: bundled tables/uera)
    spec : :class:`tuning.spec.DesignSpec`
    jobs : worker processes (1 = serial, in this process)
    progress : show a rich progress bar on stderr

    Returns
    -------
    GridResult
    """
    from hera_sym.envelope import EnvelopeError, stall_speed
    from hera_sym.plant import Aircraft
    from tuning.plants import Gains
    from tuning.smoothing import smooth_fill_log

    t0 = time.perf_counter()
    speeds = np.asarray(speeds, float)
    altitudes = np.asarray(altitudes, float)
    dataset = None if dataset is None else str(dataset)
    ac = Aircraft.load(dataset)  # before the pool: forked workers inherit it
    mass = ac.default_mass() if mass is None else float(mass)
    vs = {}
    for h in altitudes:
        try:
            vs[h] = stall_speed(ac, h, mass).speed
        except EnvelopeError:
            vs[h] = math.nan  # the trim then decides alone
    nv, nh = len(speeds), len(altitudes)
    tasks = [(i * nh + j, float(v), float(h), mass, vs[h], spec)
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
                   Gains(**{n: float(tab[n].flat[k]) for n in GAIN_NAMES})) for k in trimmable]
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
    from tuning.schedule import dataset_fingerprint

    return GridResult(speeds_mps=speeds, altitudes_m=altitudes, mass_kg=mass, spec=spec,
                      records=records, gains=tab, status=status, smoothing_weight=mu,
                      elapsed_s=time.perf_counter() - t0, jobs=jobs,
                      dataset_sha256=dataset_fingerprint(dataset))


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
    """Summary dict of a :class:`GridResult` (JSON keys of ``hera gains``)."""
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
    from tuning.export import _clean

    return _clean({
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
        "fill_rule": "thin-plate (second-difference) fill in log space, see tuning.smoothing",
        "elapsed_s": result.elapsed_s,
        "jobs": result.jobs,
        "files": [str(f) for f in result.files],
    })
