"""hera_gains: scheduled inner-loop gain design on top of hera_sym (python-control).

For each (V, h) point of a grid inside the envelope: trim, linearize, form the SISO plants the
inner loops see (:mod:`hera_gains.plants`), design the throttle PI and the pitch PID to one
target response and robustness floor (:mod:`hera_gains.spec`, :mod:`hera_gains.design`),
regularize and fill the gain surfaces (:mod:`hera_gains.smoothing`), and write the gain set
(:mod:`hera_gains.export`). ``hera-sym gains`` is :mod:`hera_gains.cli`. The set is read back,
by the controller too, with :mod:`hera_sym.control.gain_schedule` (``hera_gains`` writes,
``hera_sym`` reads; ``hera_sym`` never imports ``hera_gains``).

Quick start::

    from hera_gains import design_grid, write_all
    from hera_sym.control.gain_schedule import load_gain_schedule

    res = design_grid(speeds, altitudes)          # GridResult
    write_all(res, "my_gains")                    # the whole set, or nothing
    ts = load_gain_schedule("my_gains")           # ts("K_thetaP", V, h)

The names below are imported from their submodules at first use (python-control, which the
design needs, takes seconds to import), so ``hera-sym --help`` stays fast.
"""

import importlib

_EXPORTS = {
    "DesignSpec": "hera_gains.spec", "DEFAULT_SPEC": "hera_gains.spec",
    "Gains": "hera_gains.plants", "point_plant": "hera_gains.plants",
    "design_point": "hera_gains.design", "throttle_pi": "hera_gains.design",
    "verify": "hera_gains.design",
    "design_record": "hera_gains.point", "check_record": "hera_gains.point",
    "design_grid": "hera_gains.grid", "GridResult": "hera_gains.grid",
    "write_all": "hera_gains.export",
    "check_between": "hera_gains.schedule",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'hera_gains' has no attribute {name!r}")
