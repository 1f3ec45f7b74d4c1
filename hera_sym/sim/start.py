"""A run's start compiled: the level trim and the bumpless start as C, called from Python.

Every run of the simulator starts at a level trim at its speed, altitude and mass
(:func:`hera_sym.analysis.trim.trim`, variant ``speed``), then solves the bumpless start's
four controller integrators (:meth:`hera_sym.control.closed_loop.ClosedLoop.initial_state`)
and reads the start note's outputs. On CasADi's virtual machine that was the largest fixed
part of a short run (docs/benchmarks.md, item 15). Here the functions those solves evaluate
are compiled, the tables as C kernels (:mod:`hera_sym.core.bspline_kernels`), in one library
of the simulator's build:

* the trim's residual with its Jacobian, and its outputs at the solution (``post``);
* the bumpless start's residual with its Jacobian, and the outputs its guess reads;
* the start note's outputs (:data:`hera_sym.sim.simulator.START_OUTPUTS`).

The solves stay CasADi's own (``fast_newton`` for the trim, ``newton`` for the bumpless start,
the same options), on the compiled residuals (``casadi.external`` finds each Jacobian in the
library by its name). The compiled code agrees with the VM to rounding, not to the bit: a
start differs from the VM's in its last bits (within 1e-12), and the shipped scenarios flown
from the two starts stay within a centimetre and 1 mm/s (CVODE's steps follow the last bits;
tests/test_start.py). Everything else (``hera-sym trim``, the envelope, the gain tables,
the tuner, the FMU) trims on the VM, as before.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import casadi as ca

from hera_sym.analysis import equilibrium as eq
from hera_sym.control.closed_loop import START_NEWTON_OPTS
from hera_sym.core.bspline_kernels import kernels_of
from hera_sym.core.buffered import Buffered
from hera_sym.core.call_jacobian import jacobian_function
from hera_sym.core.jit import merged

TRIM_VARIANT = "speed"  # a run starts in level flight at its speed: a given-(V, gamma) trim
UNIT = "hera_start.c"  # the library's one C unit (the tables' kernels in it once)
# what this module makes of the key functions (which functions, their Jacobians' variables)
# keys the library too: a change here compiles it again
SOURCE_KEY = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]


def key_functions(cl, start_outputs):
    """The functions the start library is generated from (what keys it): the trim's
    residual and post function, the bumpless start's residual and guess outputs, and
    ``start_outputs`` (the simulator's ``sim_start``)."""
    ac = cl.aircraft
    return (eq.residual_function(ac, TRIM_VARIANT), eq.post_function(ac, TRIM_VARIANT),
            cl.start_residual(), cl.start_guess(), start_outputs)


def library_key(cl, start_outputs):
    """What keys the start's library (:func:`hera_sym.core.jit.compiled_libraries`): the
    :func:`key_functions` and :data:`SOURCE_KEY`."""
    return (*key_functions(cl, start_outputs), f"hera_sym.sim.start {SOURCE_KEY}")


def units(cl, start_outputs):
    """The library's one unit ``(file name, functions)``, made when the build comes to it
    (a generator: the units before it compile meanwhile): each residual with its Jacobian
    (``jac_<name>``), the tables as C kernels, common subexpressions merged."""
    trim_r, post, init_r, guess, outs = key_functions(cl, start_outputs)

    def with_jacobian(f, wrt):
        plain = kernels_of(f)
        return merged(plain), merged(jacobian_function(plain, wrt), f"jac_{f.name()}")

    yield UNIT, (*with_jacobian(trim_r, "zfree"), merged(kernels_of(post)),
                 *with_jacobian(init_r, "x"), merged(kernels_of(guess)), merged(kernels_of(outs)))


class CompiledStart:
    """The start's calls on the compiled library ``path`` (loaded once per simulator), to be
    evaluated, not differentiated: the library holds each residual's Jacobian in its
    unknowns only, so these rootfinders' sensitivities to their parameters read zero (what
    differentiates a start, :mod:`hera_sym.optimize.tecs_cost`, uses the VM's):

    * :attr:`trim_calls`: ``{"speed": (rootfinder, post)}``, what
      :func:`~hera_sym.analysis.trim.trim` takes as ``calls``;
    * :attr:`bumpless_calls`: (guess outputs, rootfinder), what
      :meth:`~hera_sym.control.closed_loop.ClosedLoop.initial_state` takes as ``calls``;
    * :attr:`outputs`: the start note's outputs ``(x, r, c, p) -> (y0,)``.
    """

    def __init__(self, cl, start_outputs, path):
        trim_r, post, init_r, guess, outs = key_functions(cl, start_outputs)

        def ext(f):
            return ca.external(f.name(), path)

        root = ca.rootfinder(f"{trim_r.name()}_compiled", "fast_newton", ext(trim_r),
                             eq.NEWTON_OPTS)
        self.trim_calls = {TRIM_VARIANT: (
            Buffered(root, ("zfree0", "P"), ("zfree",)),
            Buffered(ext(post), ("zfree", "P"), ("x", "u", "r", "y", "q")))}
        init = ca.rootfinder(f"{init_r.name()}_compiled", "newton", ext(init_r),
                             START_NEWTON_OPTS)
        self.bumpless_calls = (Buffered(ext(guess), ("x", "r", "c", "p"), ("y",)),
                               Buffered(init, ("x0", "p"), ("x",)))
        self.outputs = Buffered(ext(outs), ("x", "r", "c", "p"), ("y0",))
