"""hera_sym: the hybrid-electric regional aircraft and its controller as CasADi expressions.

Quick start::

    from hera_sym import Aircraft
    from hera_sym.analysis.linearize import linearize
    from hera_sym.analysis.trim import trim

    ac = Aircraft.load()                      # bundled UERA dataset
    op = trim(ac, speed=100.0, altitude=3000.0, mass=26000.0)
    sys = linearize(ac, op)                   # control.StateSpace with named states

The package namespace holds only names that do not shadow a submodule, so
``import hera_sym.analysis.trim`` and ``import hera_sym.analysis.linearize`` always give the
modules. """

from hera_sym.analysis.trim import OperatingPoint, trim_batch
from hera_sym.core.errors import DataError, HeraError, TrimError
from hera_sym.model.plant import Aircraft

__all__ = [
    "Aircraft",
    "DataError",
    "HeraError",
    "OperatingPoint",
    "TrimError",
    "trim_batch",
]
