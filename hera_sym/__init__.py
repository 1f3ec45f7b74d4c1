"""hera_sym: the hybrid-electric regional aircraft and its controller as CasADi expressions.

Quick start::

    from hera_sym import Aircraft
    from hera_sym.linearize import linearize
    from hera_sym.trim import trim

    ac = Aircraft.load()                      # bundled UERA dataset
    op = trim(ac, speed=100.0, altitude=3000.0, mass=26000.0)
    sys = linearize(ac, op)                   # control.StateSpace with named states

The package namespace holds only names that do not shadow a submodule, so
``import hera_sym.trim`` and ``import hera_sym.linearize`` always give the modules.
"""

from hera_sym.errors import DataError, HeraError, TrimError
from hera_sym.plant import Aircraft
from hera_sym.trim import OperatingPoint, trim_batch

__all__ = [
    "Aircraft",
    "DataError",
    "HeraError",
    "OperatingPoint",
    "TrimError",
    "trim_batch",
]
