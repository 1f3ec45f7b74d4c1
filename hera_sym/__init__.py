"""hera_sym: the hybrid-electric regional aircraft and its controller as CasADi expressions.

Quick start::

    from hera_sym import Aircraft, trim, linearize
    ac = Aircraft.load()                      # bundled UERA dataset (tables/uera)
    op = trim(ac, speed=100.0, altitude=3000.0, mass=26000.0)
    sys = linearize(ac, op)                   # control.StateSpace with named states
"""

from hera_sym.errors import DataError, HeraError, TrimError
from hera_sym.linearize import linearize
from hera_sym.plant import Aircraft
from hera_sym.trim import OperatingPoint, trim, trim_batch

__all__ = [
    "Aircraft",
    "DataError",
    "HeraError",
    "OperatingPoint",
    "TrimError",
    "linearize",
    "trim",
    "trim_batch",
]

