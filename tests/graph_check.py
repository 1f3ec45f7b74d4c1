"""The expression-graph walk of the tests lives in :mod:`hera_sym.core.smoothness` (``hera-sym
sim`` reports
its count too); this module keeps the tests' import name."""

from hera_sym.core.smoothness import (  # noqa: F401
    NONSMOOTH_OP_NAMES,
    NONSMOOTH_OPS,
    call_count,
    embedded_interpolants,
    nonsmooth_operations,
)
