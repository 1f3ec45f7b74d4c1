"""Prove that a CasADi expression graph is smooth: no switching operation, no linear table.

Used by the tests (the plant, the trim, the closed loop) and by ``hera-sym sim --json``, which
reports the count of non-smooth operations of the closed loop it integrated::

    from hera_sym.core.smoothness import nonsmooth_operations
    assert nonsmooth_operations(fun) == []

The walk covers the function itself and, recursively, every function it embeds
(``Function.find_functions``). SX and MX functions are scanned instruction by instruction
(``Function.instruction_id``). hera's tables are cubic B-splines, MX functions of one
``casadi.bspline`` each (:func:`hera_sym.model.tables.bspline_interpolant`, registered in
:mod:`hera_sym.core.bspline_kernels`), or their C kernels, which the compiled closed loop
calls; CasADi's interpolants must be B-splines (``BSplineInterpolant``), never ``linear``
ones; any other C function is refused, since its code cannot be walked.
"""

from __future__ import annotations

import re

import casadi as ca

from hera_sym.core.bspline_kernels import is_kernel, is_registered, registered_tables

# Operations that are discontinuous or have a discontinuous first derivative.
NONSMOOTH_OP_NAMES = (
    "OP_IF_ELSE_ZERO", "OP_FMIN", "OP_FMAX", "OP_FABS", "OP_SIGN", "OP_FLOOR", "OP_CEIL",
    "OP_LT", "OP_LE", "OP_EQ", "OP_NE", "OP_NOT", "OP_AND", "OP_OR", "OP_FMOD",
    "OP_REMAINDER", "OP_COPYSIGN", "OP_LOW", "OP_FIND", "OP_MMIN", "OP_MMAX", "OP_NORM1",
    "OP_NORMINF", "OP_BILIN",
)
NONSMOOTH_OPS = {getattr(ca, n): n for n in NONSMOOTH_OP_NAMES if hasattr(ca, n)}

SCANNED_CLASSES = ("SXFunction", "MXFunction")
SMOOTH_INTERPOLANTS = ("BSplineInterpolant",)
# containers whose embedded function is itself returned by find_functions and scanned
CONTAINER_CLASSES = ("Map", "ThreadMap", "OmpMap")


def _scan_instructions(fun, inside_interpolants=frozenset()):
    """Names of the non-smooth operations in one SX or MX function (no recursion), and its
    B-splines (``casadi.bspline``, whose degree the graph does not tell) unless they are
    known to be cubic (:func:`_cubic`)."""
    found = []
    for k in range(fun.n_instructions()):
        op = fun.instruction_id(k)
        if op in NONSMOOTH_OPS:
            found.append(f"{fun.name()}: instruction {k} is {NONSMOOTH_OPS[op]}")
        elif op == ca.OP_BSPLINE and not _cubic(fun, inside_interpolants):
            found.append(f"{fun.name()}: instruction {k} is a B-spline that is not one of the "
                         "tables' (its degree is not known)")
    return found


# the names CasADi gives a function's derivatives (Jacobian, forward and reverse, nested)
_DERIVATIVE = re.compile(r"^(?:(?:jac|fwd\d+|adj\d+)_)+(?P<base>.+)$")


def _cubic(fun, inside_interpolants):
    """Whether the B-splines of the MX function ``fun`` are cubic: it is one of hera's
    tables (registered: :func:`hera_sym.model.tables.bspline_interpolant` makes them of
    degree 3) or a derivative CasADi made of one (named after it), or it is part of one of
    CasADi's B-spline interpolants (hashes ``inside_interpolants``). Read off what exists,
    nothing is built."""
    if is_registered(fun) or hash(fun) in inside_interpolants:
        return True
    match = _DERIVATIVE.match(fun.name())
    return bool(match) and match["base"] in {f.name() for f, _, _ in registered_tables()}


def nonsmooth_operations(fun):
    """List of problems that make ``fun`` non-smooth; empty if the whole graph is smooth.

    Parameters
    ----------
    fun : casadi.Function
        An SX or MX function.

    Returns
    -------
    list of str
        One entry per offending instruction, per non-B-spline interpolant and per embedded
        function of a kind that cannot be inspected.
    """
    problems = []
    if fun.class_name() not in SCANNED_CLASSES:
        return [f"{fun.name()}: cannot inspect a {fun.class_name()}"]
    subs = fun.find_functions()
    # the functions inside CasADi's B-spline interpolants (their own evaluation)
    inside = {hash(g) for sub in subs if sub.class_name() in SMOOTH_INTERPOLANTS
              for g in sub.find_functions()}
    problems += _scan_instructions(fun, inside)
    for sub in subs:
        cls = sub.class_name()
        if cls in SCANNED_CLASSES:
            problems += _scan_instructions(sub, inside)
        elif cls in SMOOTH_INTERPOLANTS or cls in CONTAINER_CLASSES or is_kernel(sub):
            continue
        elif "Interpolant" in cls:
            problems.append(f"{sub.name()}: embedded {cls} (only B-spline interpolants are "
                            "smooth)")
        else:
            problems.append(f"{sub.name()}: cannot inspect an embedded {cls}")
    return problems


def call_count(fun):
    """Number of OP_CALL instructions of ``fun`` (embedded function calls)."""
    return sum(fun.instruction_id(k) == ca.OP_CALL for k in range(fun.n_instructions()))


TABLE = "cubic B-spline table"  # embedded_interpolants' kind of hera's own tables


def embedded_interpolants(fun):
    """The tables embedded (at any depth) in ``fun``, by name: :data:`TABLE` for hera's own
    (registered cubic B-splines), the class name of CasADi's interpolants."""
    return {sub.name(): TABLE if is_registered(sub) else sub.class_name()
            for sub in fun.find_functions()
            if is_registered(sub) or "Interpolant" in sub.class_name()}
