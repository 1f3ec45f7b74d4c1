"""One phase of a training scenario as a CasADi function with its own adjoint (numeric driver).

CasADi's CVODES integrator differentiates a phase by integrating it twice more: once forward
again with checkpoints, and once more between the checkpoints on the way back, each backward
step evaluating the reverse derivative twice (the backward right-hand side and the parameter
quadratures). :class:`PhaseFunction` runs the phase on :class:`hera_sym.sim.cvode.CvodePhase`
instead: the nominal run keeps its trajectory, and the reverse derivative integrates the
adjoint back along it, one reverse evaluation per right-hand side, nothing recomputed.

``F(x0, ps, pr) -> (xf, qf)`` with the phase parameters split in two: ``ps`` the ones the
gradient is taken in (the tuned controller parameters) and ``pr`` the rest, declared not
differentiable (setpoints, plant parameters, cost settings, the length: data of the
scenario). Each :class:`PhaseFunction` owns one driver and keeps the trajectory of its last
call: a scenario gets one per phase, so that its reverse sweep finds every phase's.

A run that fails (CVODE's step limit, say), forward or backward, raises nothing into CasADi:
CasADi prints an exception raised in a callback, with a dump of its inputs, before its caller
sees it. The call returns NaN instead and keeps its reason, which the caller takes with
:meth:`PhaseFunction.take_failures` and reports in one line.
"""

from __future__ import annotations

import threading

import casadi as ca
import numpy as np

from hera_sym.sim.cvode import CvodePhase


class PhaseFunction(ca.Callback):
    """``(x0 [nx], ps [ns], pr [np - ns]) -> (xf [nx], qf [nq])``: the phase from ``x0``,
    its parameters ``p`` with ``p[sens] = ps`` and the others ``pr`` in order.

    Parameters
    ----------
    name : the function's name
    driver_library, phase_library : paths of the compiled CVODE driver and phase library
    options : CVODE options (abstol, reltol, max_num_steps)
    sens : indices into the phase parameters of ``ps``

    A call (or a call of its reverse) that fails returns NaN outputs and keeps the reason for
    :meth:`take_failures` (per calling thread: CasADi runs a callback on its caller's thread).
    """

    def __init__(self, name, driver_library, phase_library, options, sens):
        ca.Callback.__init__(self)
        self.drv = CvodePhase(driver_library, phase_library, options, sens)
        self.sens = np.asarray(sens, dtype=int)
        self.rest = np.setdiff1d(np.arange(self.drv.np), self.sens)
        self._kept = None  # (x0, p) of the trajectory the driver holds
        # a forward run and its key, or a key's check and the backward run, as one step: two
        # threads on one phase would otherwise go back along each other's trajectories
        self._lock = threading.Lock()
        self._reverses = []  # every reverse handed to CasADi, alive as long as this
        self._failures = threading.local()  # per thread: its first failed run of each kind
        self.construct(name, {"is_diff_in": [True, True, False]})

    def get_n_in(self):
        return 3

    def get_n_out(self):
        return 2

    def get_name_in(self, i):
        return ("x0", "ps", "pr")[i]

    def get_name_out(self, i):
        return ("xf", "qf")[i]

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense((self.drv.nx, self.sens.size, self.rest.size)[i], 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense((self.drv.nx, self.drv.nq)[i], 1)

    def parameters(self, ps, pr):
        """The phase's parameter vector from its two parts."""
        p = np.empty(self.drv.np)
        p[self.sens] = np.asarray(ps, float).ravel()
        p[self.rest] = np.asarray(pr, float).ravel()
        return p

    def eval(self, arg):
        x0 = np.array(arg[0], float).ravel()
        p = self.parameters(arg[1], arg[2])
        with self._lock:
            try:
                xf, qf = self._forward(x0, p)
            except Exception as err:  # noqa: BLE001 - kept for the caller (module docstring)
                self.fail(err)
                return [np.full(self.drv.nx, np.nan), np.full(self.drv.nq, np.nan)]
        return [xf, qf]

    def fail(self, err, kind="forward"):
        """Keep the reason of ``err`` as this thread's failed run of ``kind`` (``forward``
        or ``backward``; the first of each since the last :meth:`take_failures`)."""
        kept = getattr(self._failures, "kept", None)
        if kept is None:
            kept = self._failures.kept = {}
        kept.setdefault(kind, str(err))

    def take_failures(self):
        """``{kind: reason}`` of this thread's first failed run of each kind (``forward``,
        ``backward``) since the last take (empty: none); the record is cleared."""
        kept = getattr(self._failures, "kept", None) or {}
        self._failures.kept = {}
        return kept

    def _forward(self, x0, p):
        self._kept = None  # a run that fails leaves no trajectory
        out = self.drv.forward(x0, p)
        self._kept = (x0.tobytes(), p.tobytes())
        return out

    def backward(self, x0, p, adj_xf, adj_qf):
        """``(adj_x0, adj_ps)`` at ``(x0, p)``: along the kept trajectory when it is this
        point's (the nominal call just before, as in a reverse sweep), else after running
        forward again."""
        x0 = np.array(x0, float).ravel()
        p = np.array(p, float).ravel()
        with self._lock:
            if self._kept != (x0.tobytes(), p.tobytes()):
                self._forward(x0, p)
            return self.drv.backward(adj_xf, adj_qf)

    def has_reverse(self, nadj):
        return nadj == 1

    def get_reverse(self, nadj, name, inames, onames, opts):
        rev = _PhaseReverse(name, self, inames, onames)
        self._reverses.append(rev)  # a graph built on it calls it later: keep it alive
        return rev


class _PhaseReverse(ca.Callback):
    """``(x0, ps, pr, out_xf, out_qf, adj_xf, adj_qf) -> (adj_x0, adj_ps, adj_pr)`` of a
    :class:`PhaseFunction` (``adj_pr`` is zero: ``pr`` is declared not differentiable); a
    failed backward run gives NaN and is kept as the phase's failure."""

    def __init__(self, name, phase, inames, onames):
        ca.Callback.__init__(self)
        self.phase, self._names = phase, (list(inames), list(onames))
        self.construct(name, {})

    def get_n_in(self):
        return 7

    def get_n_out(self):
        return 3

    def get_name_in(self, i):
        return self._names[0][i]

    def get_name_out(self, i):
        return self._names[1][i]

    def get_sparsity_in(self, i):
        ph = self.phase
        return ph.get_sparsity_in(i) if i < 3 else ph.get_sparsity_out((i - 3) % 2)

    def get_sparsity_out(self, i):
        return self.phase.get_sparsity_in(i)

    def eval(self, arg):
        ph = self.phase
        p = ph.parameters(arg[1], arg[2])
        try:
            adj_x0, adj_ps = ph.backward(arg[0], p, arg[5], arg[6])
        except Exception as err:  # noqa: BLE001 - kept for the caller (module docstring)
            ph.fail(err, "backward")
            adj_x0, adj_ps = np.full(ph.drv.nx, np.nan), np.full(ph.sens.size, np.nan)
        return [adj_x0, adj_ps, np.zeros(ph.rest.size)]
