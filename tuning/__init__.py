"""tuning: scheduled inner-loop gain design on top of hera_sym (python-control).

For each (V, h) point of a grid inside the envelope: trim, linearize, form the SISO plants the
inner loops see (:mod:`tuning.plants`), design the throttle PI and the pitch PID to one target
response and robustness floor (:mod:`tuning.spec`, :mod:`tuning.design`), regularize and fill
the gain surfaces (:mod:`tuning.smoothing`), and write the gain set
(:mod:`tuning.export`). ``hera gains`` is :mod:`tuning.cli`. The set is read back, by the
controller too, with :mod:`hera_sym.gain_schedule` (``tuning`` writes, ``hera_sym`` reads).

Quick start::

    from tuning import design_grid, write_all
    from hera_sym.gain_schedule import load_gain_schedule

    res = design_grid(speeds, altitudes)          # GridResult
    write_all(res, "my_gains")                    # the whole set, or nothing
    ts = load_gain_schedule("my_gains")           # ts("K_thetaP", V, h)

Submodules are imported lazily so that ``hera --help`` stays fast.
"""

_EXPORTS = {
    "DesignSpec": "tuning.spec", "DEFAULT_SPEC": "tuning.spec",
    "Gains": "tuning.plants", "point_plant": "tuning.plants",
    "design_point": "tuning.design", "throttle_pi": "tuning.design", "verify": "tuning.design",
    "design_record": "tuning.point", "check_record": "tuning.point",
    "design_grid": "tuning.grid", "GridResult": "tuning.grid", "write_all": "tuning.export",
    "check_between": "tuning.schedule",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'tuning' has no attribute {name!r}")
