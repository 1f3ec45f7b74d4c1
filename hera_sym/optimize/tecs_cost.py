"""The cost of the TECS tuning problem and its exact gradient, as CasADi functions.

The cost of one training scenario is integrated *with* the closed loop: its integrands are
quadratures of the same run that integrates ``hera_sym.control.closed_loop``'s right-hand
side, so the gradient with respect to the controller parameters comes from that run's own
sensitivities (adjoint: one backward solve per phase, on the CVODE phase driver of
:mod:`hera_sym.optimize.phase_adjoint` along the run's kept steps, or CasADi's CVODES
adjoint; forward: one sensitivity system per tuned parameter, CasADi's), through the
bumpless start (a rootfinder, differentiated by the implicit function theorem) and through
every phase. The phase runs compiled (:func:`phase_libraries`) and the scenarios on parallel
threads (:class:`TrainingCost`); the drivers (training set, optimizer, files) are in
:mod:`hera_sym.optimize.tecs_tuner`.

Integrands (per unit time; ``e_h = (h - h_c)/h_scale``, ``e_V = (V - V_c)/V_scale``)::

    tracking  = track_h e_h^2 + track_V e_V^2            (the stepped variables)
    coupling  = hold_h e_h^2 + hold_V e_V^2              (the variable that should stay put)
    overshoot = h_dir^2 ramp(h_dir (h - h_c)/h_scale)^2  (beyond the altitude target)
    stall     = exp(-k (V/V_S - r_ref))                  (smooth minimum of V/V_S, below)
    comfort   = [ramp(theta - theta_max)^2 + ramp(theta_min - theta)^2
                 + ramp(gamma - gamma_max)^2 + ramp(gamma_min - gamma)^2] / angle_tol^2
    activity  = (delta_e_dot / elevator_rate_ref)^2 + (delta_T_dot / throttle_rate_ref)^2

Scenario cost from the integrals ``Q`` over its duration ``T`` (:func:`scenario_terms`)::

    J = w_tracking Q_tracking/T + w_coupling Q_coupling/T + w_overshoot Q_overshoot/T
        + w_stall (ramp(r_target - r_min)/0.01)^2 + w_comfort Q_comfort/T
        + w_activity Q_activity/T,     r_min = r_ref - ln(Q_stall/T)/k

``r_min`` is a smooth minimum of V/V_S over the run (log-mean-exp; it lies above the true
minimum by at most ln(T/t_dwell)/k), the same number for any reference ``r_ref``: the tuner
takes 1 (``1 - ln((1/T) int exp(-k (V/V_S - 1)) dt)/k``) unless the scenario flies so far
above the stall that the integrand would underflow to 0 (:func:`hera_sym.optimize.tecs_tuner.
stall_reference`). The weights are data (the training-set file).

A scenario that fails to simulate, or whose cost or gradient is not finite, raises
:class:`ScenarioFailure` (one line: the scenario, the phase, the reason).
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor

import casadi as ca
import numpy as np

from hera_sym.control.closed_loop import CL_PARAMS, CL_STATES, INIT_PARAMS, SETPOINTS, SPAN
from hera_sym.control.parameters import CONTROLLER
from hera_sym.core.bspline_kernels import SOURCE_KEY, kernels_of, stable_key_text
from hera_sym.core.call_jacobian import jacobian_function, reverse_function
from hera_sym.core.errors import casadi_reason
from hera_sym.core.interrupts import deferred, pending
from hera_sym.core.jit import compiled_libraries, jit_enabled, merged
from hera_sym.core.signals import NamedVector, Signal
from hera_sym.core.smooth import ramp
from hera_sym.model.actuated import ACTUATED_STATES
from hera_sym.model.plant import PARAMS
from hera_sym.optimize.phase_adjoint import PhaseFunction
from hera_sym.sim import cvode

# settings of the integrands in one phase (numbers from the training set, set at run time)
COST_SETTINGS = NamedVector("w", [
    Signal("h_scale", "m", description="normalization of the altitude error in this phase"),
    Signal("V_scale", "m/s", description="normalization of the speed error in this phase"),
    Signal("track_h", "-", description="1: the altitude setpoint was stepped (its error is "
           "tracking), else 0", lower=0.0, upper=1.0),
    Signal("track_V", "-", description="1: the speed setpoint was stepped, else 0", lower=0.0,
           upper=1.0),
    Signal("hold_h", "-", description="1: the altitude should stay put (its error is "
           "cross-coupling), else 0", lower=0.0, upper=1.0),
    Signal("hold_V", "-", description="1: the speed should stay put, else 0", lower=0.0,
           upper=1.0),
    Signal("h_dir", "-", description="side of an altitude overshoot: +1 climb, -1 descent, "
           "0 none", lower=-1.0, upper=1.0),
    Signal("stall_sharpness", "-", description="k of the smooth minimum of V/V_S"),
    Signal("stall_reference", "-", default=1.0, description="r_ref: the stall integrand is "
           "exp(-k (V/V_S - r_ref)), the same smooth minimum for any r_ref (it keeps the "
           "integrand from underflowing far above the stall)"),
    Signal("theta_min", "rad", description="comfort limit: lowest pitch angle"),
    Signal("theta_max", "rad", description="comfort limit: highest pitch angle"),
    Signal("gamma_min", "rad", description="comfort limit: lowest flight-path angle"),
    Signal("gamma_max", "rad", description="comfort limit: highest flight-path angle"),
    Signal("angle_tolerance", "rad", description="normalization of a comfort-limit excess"),
    Signal("elevator_rate_ref", "rad/s", description="normalization of the elevator rate"),
    Signal("throttle_rate_ref", "1/s", description="normalization of the throttle rate"),
])
TERMS = ("tracking", "coupling", "overshoot", "stall", "comfort", "activity")
QUADRATURES = NamedVector("q", [Signal(n, "s", description=f"time integral of the {n} "
                                       "integrand") for n in TERMS])
# the phase integrator's parameters: the closed loop's inputs, the cost settings, the length
PHASE_PARAMS = CL_PARAMS + COST_SETTINGS + SPAN
STALL_MARGIN_UNIT = 0.01  # [-] a shortfall of this much below the target margin costs w_stall
COMFORT_WIDTH = 0.1  # [angle_tolerance] softplus width of the comfort-limit excess
OVERSHOOT_WIDTH = 0.01  # [-] softplus width of the normalized overshoot


def cost_integrands(cl, w):
    """The integrands as SX expressions of the closed loop's symbols and the settings ``w``.

    Parameters
    ----------
    cl : hera_sym.control.closed_loop.ClosedLoop
    w : SX column of :data:`COST_SETTINGS`

    Returns
    -------
    dict name -> SX (the :data:`TERMS`), each per unit time [-]
    """
    y, s = cl.y_sym, COST_SETTINGS.unpack(w)
    r = SETPOINTS.unpack(cl.r_sym)
    e_h = (y["h"] - r["h_c"]) / s["h_scale"]
    e_v = (y["V"] - r["V_c"]) / s["V_scale"]
    over = s["h_dir"] ** 2 * ramp(s["h_dir"] * e_h, OVERSHOOT_WIDTH) ** 2
    width = COMFORT_WIDTH * s["angle_tolerance"]
    comfort = (ramp(y["theta"] - s["theta_max"], width) ** 2
               + ramp(s["theta_min"] - y["theta"], width) ** 2
               + ramp(y["gamma"] - s["gamma_max"], width) ** 2
               + ramp(s["gamma_min"] - y["gamma"], width) ** 2) / s["angle_tolerance"] ** 2
    xdot = CL_STATES.unpack(cl.xdot_sym)
    activity = (xdot["delta_e"] / s["elevator_rate_ref"]) ** 2 \
        + (xdot["delta_T"] / s["throttle_rate_ref"]) ** 2
    return {
        "tracking": s["track_h"] * e_h ** 2 + s["track_V"] * e_v ** 2,
        "coupling": s["hold_h"] * e_h ** 2 + s["hold_V"] * e_v ** 2,
        "overshoot": over,
        "stall": ca.exp(-s["stall_sharpness"] * (y["speed_ratio_stall"]
                                                 - s["stall_reference"])),
        "comfort": comfort,
        "activity": activity,
    }


def phase_dae(cl):
    """The phase's ODE and cost integrands in CVODES' dae signature (``tuning_dae``): on the
    normalized time tau in [0, 1], ``p`` :data:`PHASE_PARAMS`, ``quad`` the integrands of
    :data:`QUADRATURES`."""
    w, span = COST_SETTINGS.sym(), SPAN.sym()
    r, c, p = cl.r_sym, cl.c_sym, cl.p_sym
    pp = PHASE_PARAMS.vertcat({**SETPOINTS.unpack(r), **CONTROLLER.unpack(c),
                               **PARAMS.unpack(p), **COST_SETTINGS.unpack(w), "span": span})
    q = QUADRATURES.vertcat(cost_integrands(cl, w))
    t, empty = ca.SX.sym("t"), ca.SX(0, 1)
    return ca.Function("tuning_dae", [t, cl.x_sym, empty, pp, empty],
                       [span * cl.xdot_sym, empty, span * q, empty],
                       ["t", "x", "z", "p", "u"], ["ode", "alg", "quad", "zero"])


def compiled_phase_functions(cl):
    """What the compiled phase library holds, the tables as C kernels
    (:mod:`hera_sym.core.bspline_kernels`) and common subexpressions merged: the dae
    ``tuning_dae``, its Jacobian ``jac_tuning_dae`` (d/dx only: the parameters' block is
    structurally zero; CVODES' Newton iterations, forward and backward, use d/dx) and its
    reverse derivative ``adj1_tuning_dae`` (the adjoint's right-hand side and the parameter
    sensitivities; every parameter differentiated), both through
    :mod:`hera_sym.core.call_jacobian` (one call of a table's Jacobian kernel per table)."""
    plain = kernels_of(phase_dae(cl))
    jac = jacobian_function(plain, "x")
    return (merged(plain), merged(jac, "jac_tuning_dae"),
            merged(reverse_function(plain), "adj1_tuning_dae"))


def phase_libraries(cl, compiled=None):
    """Paths ``{"phase": ..., "cvode": ...}`` of the compiled phase library
    (:func:`compiled_phase_functions`, cached by :mod:`hera_sym.core.jit`) and of the CVODE
    driver (:mod:`hera_sym.sim.cvode`; left out without SUNDIALS or when it does not build),
    or None when ``compiled`` is False, ``HERA_JIT=0`` or there is no compiler."""
    if compiled is None:
        compiled = jit_enabled()
    if not compiled:
        return None

    def units():
        dae, jac, adj = compiled_phase_functions(cl)
        return {"hera_tune_adj.c": (adj,), "hera_tune_jac.c": (jac,), "hera_tune_dae.c": (dae,)}

    specs = {"phase": ("hera_tune_phase", phase_dae(cl), units)}
    driver = cvode.driver_spec()
    if driver is not None:
        specs["cvode"] = driver
    return compiled_libraries(specs, salt=SOURCE_KEY, optional=("cvode",),
                              stable=stable_key_text)


def phase_dae_function(cl, compiled=None, libraries=None):
    """The phase's dae as a function for CVODES (built once, shared by every integrator of a
    training set): the compiled library's ``tuning_dae`` (``libraries`` from
    :func:`phase_libraries`, else found there with ``compiled``; CasADi's CVODES takes its
    Jacobian and reverse derivative from the library too), or :func:`phase_dae` on CasADi's
    virtual machine with common subexpressions merged (forward and adjoint derivatives) when
    there is no library."""
    libs = phase_libraries(cl, compiled) if libraries is None else libraries
    return merged(phase_dae(cl)) if not libs else ca.external("tuning_dae", libs["phase"])


# the phase integrators' options (a failure is reported in one line); a caller's override them
PHASE_OPTIONS = {"abstol": 1e-8, "reltol": 1e-8, "max_num_steps": 200000,
                 "quad_err_con": True, "disable_internal_warnings": True}


def phase_integrator(cl, options=None, compiled=None, dae=None):
    """CVODES integrator of one fixed-time phase with the cost as quadratures.

    ``F(x0, p) -> (xf, qf)`` on the normalized time tau in [0, 1] (the phase length is the
    parameter ``span`` [s]); ``p`` is :data:`PHASE_PARAMS` (setpoints, every controller
    parameter, the plant's parameters, the cost settings, the length), ``qf`` the integrals
    of :data:`QUADRATURES` [s]. ``dae``: a prebuilt :func:`phase_dae_function` (else built
    here, ``compiled`` as there). ``options`` update :data:`PHASE_OPTIONS`.
    """
    opts = {**PHASE_OPTIONS, **(options or {})}
    dae = phase_dae_function(cl, compiled) if dae is None else dae
    return ca.integrator("tuning_phase", "cvodes", dae, 0.0, 1.0, opts)


def direct_usable(options):
    """True when the CVODE phase driver takes ``options`` (:data:`PHASE_OPTIONS` updated by
    them): tolerances and the step limit, the quadratures in the error test."""
    opts = {**PHASE_OPTIONS, **(options or {})}
    return bool(opts.pop("quad_err_con")) and cvode.usable(opts)


def scenario_terms(q, duration, weights, stall_sharpness, stall_target, stall_reference=1.0):
    """The weighted cost terms of one scenario (MX or numbers).

    Parameters
    ----------
    q : dict of the integrals of :data:`QUADRATURES` over the scenario [s]
    duration : T [s]
    weights : dict of the weights of :data:`TERMS` [-]
    stall_sharpness : k [-] of the smooth minimum of V/V_S
    stall_target : (V/V_S) below which the smooth minimum is penalized [-]
    stall_reference : r_ref [-] of the stall integrand, exp(-k (V/V_S - r_ref))

    Returns
    -------
    (terms, r_min): dict of the weighted :data:`TERMS` [-] and the smooth minimum of V/V_S
    """
    r_min = stall_reference - ca.log(q["stall"] / duration) / stall_sharpness
    short = ramp(stall_target - r_min, 0.2 * STALL_MARGIN_UNIT) / STALL_MARGIN_UNIT
    terms = {n: weights[n] * q[n] / duration for n in TERMS if n != "stall"}
    terms["stall"] = weights["stall"] * short ** 2
    return {n: terms[n] for n in TERMS}, r_min


NAMED_FAILURES = 3  # failed scenarios a ScenarioFailure's message names


class ScenarioFailure(RuntimeError):
    """Training scenarios that failed to simulate, or whose cost or gradient is not finite:
    ``scenarios`` (their names, in the set's order) and ``reasons`` (one line each); the
    message names at most :data:`NAMED_FAILURES` of them."""

    def __init__(self, scenarios, reasons):
        self.scenarios, self.reasons = tuple(scenarios), tuple(reasons)
        parts = [f"training scenario '{n}': {r}" for n, r in
                 zip(self.scenarios[:NAMED_FAILURES], self.reasons, strict=False)]
        more = len(self.scenarios) - NAMED_FAILURES
        super().__init__("; ".join(parts) + (f"; and {more} more" if more > 0 else ""))


def balanced(loads, bins):
    """Indices of ``loads`` in ``bins`` groups of about equal total load: the largest first,
    each to the group with the least load so far (the longest-processing-time rule). Groups
    are in order, each sorted; an empty group is dropped."""
    groups, totals = [[] for _ in range(bins)], [0.0] * bins
    for i in sorted(range(len(loads)), key=lambda i: (-loads[i], i)):
        b = min(range(bins), key=lambda b: totals[b])
        groups[b].append(i)
        totals[b] += loads[i]
    return [sorted(g) for g in groups if g]


class TrainingCost:
    """The training set's cost and its exact gradients, the scenarios on parallel threads.

    Each scenario is one MX ``casadi.Function`` (the bumpless start, its phases, its
    weighted terms) with integrators of its own: with ``driver="direct"`` (the default, when
    the phase is compiled, the CVODE driver built and the options its own) one
    :class:`~hera_sym.optimize.phase_adjoint.PhaseFunction` per phase (the adjoint along the
    nominal run's trajectory), else one CasADi CVODES integrator for its phases;
    :attr:`driver` says which. The scenarios are split into ``threads``
    groups of about equal work (:func:`balanced`: by their simulated time at first, then by
    their measured times in the previous call), evaluated on Python threads
    (CasADi releases the interpreter while it computes), each group's scenarios one after
    another. A scenario's numbers depend on nothing but its own calls (CVODES' adjoint memory
    is not quite history-free: a CasADi thread map over one shared integrator gave gradients
    that moved at 1e-6 from call to call), and the sums run in the scenarios' order, so the
    results are the same bits on any number of threads.

    Parameters
    ----------
    cl : hera_sym.control.closed_loop.ClosedLoop
    scenarios : list of dict, one per scenario: ``name``, and numbers:
        ``x_act`` (actuated state of the start trim), ``xi_guess`` (integrators at the start,
        the Newton guess), ``p`` (plant parameters), ``duration`` [s], ``weight`` [-],
        ``weights`` (dict of the :data:`TERMS`), ``stall_sharpness``, ``stall_target``,
        ``stall_reference`` [-] (the last as in every phase's cost settings),
        ``phases``: list of (r, w, span) (setpoints, cost settings, length [s])
    names : tuned controller parameters (in this order in ``theta``)
    options : CVODES options of the phase integrators (tolerances)
    compiled : compile the phase (default: unless ``HERA_JIT=0``); the forward-sensitivity
        gradient always runs on CasADi's VM (it needs forward derivatives of the dae)
    threads : parallel groups (default: the cores this process may use, at most the
        scenarios)
    driver : ``"direct"`` or ``"casadi"`` (CasADi's CVODES integrator and its adjoint)

    Methods return numbers: :meth:`evaluate` ``(J, J_s, terms, r_min)``, :meth:`adjoint` and
    :meth:`forward` ``(J, grad)``; ``c`` holds every controller parameter (the tuned ones are
    replaced by ``theta``). Scenarios that fail to simulate, or whose cost or gradient is not
    finite, raise one :class:`ScenarioFailure` naming them (the others still run, unless an
    interrupt is on its way).
    """

    def __init__(self, cl, scenarios, names, options=None, compiled=None, threads=None,
                 driver="direct"):
        self.names = tuple(names)
        for n in self.names:
            if n not in CONTROLLER:
                raise KeyError(n)
        if driver not in ("direct", "casadi"):
            raise ValueError(f"driver: {driver!r} is not 'direct' or 'casadi'")
        # one dae for every integrator; each scenario integrates with integrators (CVODE
        # memories) of its own, the forward sensitivities with one on the VM dae
        self.cl, self._vm_dae = cl, None
        libs = phase_libraries(cl, compiled)
        dae = phase_dae_function(cl, libraries=libs)
        direct = None
        if driver == "direct" and libs and "cvode" in libs and direct_usable(options):
            opts = {**PHASE_OPTIONS, **(options or {})}
            sens = [PHASE_PARAMS.names.index(n) for n in self.names]

            def direct(name):
                return PhaseFunction(name, libs["cvode"], libs["phase"], opts, sens)
        self.driver = "casadi" if direct is None else "direct"
        self.scenarios = [_Scenario(cl, sc, self.names, options, dae, self._vm, direct)
                          for sc in scenarios]
        self.threads = threads or len(os.sched_getaffinity(0))
        self.groups = balanced([sc["duration"] for sc in scenarios], self.threads)
        self._seconds = {}  # method -> wall time [s] of each scenario in its last call

    def _vm(self):
        """The phase's dae on CasADi's VM, built at first use (forward sensitivities)."""
        if self._vm_dae is None:
            self._vm_dae = phase_dae_function(self.cl, compiled=False)
        return self._vm_dae

    def _run(self, method, theta, c):
        """``method`` of every scenario, in the scenarios' order; the groups are balanced by
        the scenarios' times in the last call of ``method`` (by their durations before)."""
        if method in self._seconds:
            self.groups = balanced(self._seconds[method], self.threads)
        seconds = [0.0] * len(self.scenarios)

        def group(indices):
            results = []
            for i in indices:
                t0 = time.perf_counter()
                try:
                    results.append(getattr(self.scenarios[i], method)(theta, c))
                except ScenarioFailure as err:
                    if pending() is not None:  # an interrupt, not a failure: stop at once
                        raise
                    results.append(err)
                seconds[i] = time.perf_counter() - t0
            return results

        if len(self.groups) == 1:
            parts = [group(self.groups[0])]
        else:
            pool = None
            try:
                # every thread is started and known to the pool before an interrupt lands: one
                # that came between a thread's start and its registration left the thread
                # running past the call (the pool's shutdown joins only those it knows)
                with deferred():
                    pool = ThreadPoolExecutor(len(self.groups))
                    futures = [pool.submit(group, g) for g in self.groups]
                parts = [f.result() for f in futures]
            finally:
                if pool is not None:  # no thread outlives the call, interrupted or not (a
                    with deferred():  # second Ctrl-C waits for the join, then is raised)
                        pool.shutdown(wait=True)
        self._seconds[method] = seconds
        out = [None] * len(self.scenarios)
        for indices, results in zip(self.groups, parts, strict=True):
            for i, r in zip(indices, results, strict=True):
                out[i] = r
        failures = [r for r in out if isinstance(r, ScenarioFailure)]
        if failures:
            raise ScenarioFailure([n for f in failures for n in f.scenarios],
                                  [r for f in failures for r in f.reasons])
        return out

    def evaluate(self, theta, c):
        """``(J, J_s, terms, r_min)``: the total cost [-], the weighted cost per scenario,
        the weighted terms (scenarios x :data:`TERMS`) and the smooth minimum of V/V_S per
        scenario, in the scenarios' order."""
        rows, r_min = zip(*self._run("evaluate", theta, c), strict=True)
        terms = np.array(rows)
        j_s = terms.sum(axis=1)
        return float(sum(j_s)), j_s, terms, np.array(r_min)

    def adjoint(self, theta, c):
        """``(J, dJ/dtheta)`` by one reverse sweep per scenario (a backward solve per phase:
        :attr:`driver`'s)."""
        return self._gradient("adjoint", theta, c)

    def forward(self, theta, c):
        """``(J, dJ/dtheta)`` by forward sensitivities (n directions through every integrator
        call), on CasADi's VM."""
        # built here, on this thread, before any thread computes: CasADi's symbolic
        # construction (reference counts, a function's cache of its derivatives) is not
        # thread-safe, and two threads building on the one shared dae crashed the process
        for s in self.scenarios:
            s.build_forward()
        return self._gradient("forward", theta, c)

    def _gradient(self, method, theta, c):
        rows, grads = zip(*self._run(method, theta, c), strict=True)
        grad = np.zeros(len(self.names))
        for g in grads:
            grad = grad + g
        return float(sum(np.array(rows).sum(axis=1))), grad


class _Scenario:
    """One scenario's functions and its own integrators."""

    def __init__(self, cl, sc, names, options, dae, vm_dae, direct=None):
        self.cl, self.data, self.names, self.options = cl, _scenario_data(sc), names, options
        self.name = sc["name"]
        self.k, self._vm_dae = len(sc["phases"]), vm_dae
        self._direct = []  # the phase functions that keep their failures (the phase driver's)
        if direct is None:  # one CasADi integrator for every phase
            integrator = phase_integrator(cl, options, dae=dae)
            self.phases = [integrator] * self.k
            phase = _integrated(integrator)
        else:  # a phase function each: each keeps its phase's trajectory for the adjoint
            self.phases = self._direct = [direct(f"tuning_phase_{j}") for j in range(self.k)]
            sens = self.phases[0].sens
            rest = self.phases[0].rest.tolist()

            def phase(j, x, pp):
                return self.phases[j](x, pp[sens.tolist()], pp[rest])
        # one graph for the cost and its gradient: the gradient's reverse sweep reuses the
        # cost's nominal integrations (a call of a Function that holds them would integrate
        # them once more to differentiate)
        theta, cb, data, row, r_min = self._graph(phase)
        self._f = ca.Function("training_scenario", [theta, cb, *data], [row, r_min])
        total = ca.sum1(row)
        self._adjoint = ca.Function("training_scenario_grad_adj", [theta, cb, *data],
                                    [row, ca.jtimes(total, theta, ca.MX.ones(1, 1), True)])
        self._forward = None

    def evaluate(self, theta, c):
        (row, r_min), kept = self._called(self._f, theta, c)
        return self._checked(row, None, kept), float(r_min)

    def adjoint(self, theta, c):
        (row, g), kept = self._called(self._adjoint, theta, c)
        return self._checked(row, g, kept)

    def forward(self, theta, c):
        """``(row, grad)`` by forward sensitivities; :meth:`build_forward` first."""
        (row, g), kept = self._called(self._forward, theta, c)
        return self._checked(row, g, kept)

    def _failure(self, reason):
        return ScenarioFailure([self.name], [reason])

    def _called(self, fn, theta, c):
        """``(outputs, kept)``: ``fn``'s outputs at ``(theta, c)`` and each phase's failed runs
        (the phase driver's, kept by its function: ``{kind: reason}``); CasADi's own error as
        a :class:`ScenarioFailure`."""
        for ph in self._direct:
            ph.take_failures()  # a record left by a call that raised before it was taken
        try:
            out = fn(theta, c, *self.data)
        except RuntimeError as err:
            raise self._failure(casadi_reason(err)) from None
        return out, [ph.take_failures() for ph in self._direct]

    def _checked(self, row, grad, kept):
        """``row`` (and ``grad``) as arrays; a :class:`ScenarioFailure` for the first of, in
        the order of their causes: a phase's failed forward run, a cost term not finite, a
        phase's failed backward run, a gradient entry not finite."""
        self._raise_kept(kept, "forward")
        row = np.array(row, float).ravel()
        bad = [f"{t} {v:g}" for t, v in zip(TERMS, row, strict=True) if not np.isfinite(v)]
        if bad:
            raise self._failure(f"the cost is not finite ({', '.join(bad)})")
        if grad is None:
            return row
        self._raise_kept(kept, "backward")
        grad = np.array(grad, float).ravel()
        bad = [f"d/d{n} {v:g}" for n, v in zip(self.names, grad, strict=True)
               if not np.isfinite(v)]
        if bad:
            raise self._failure(f"the gradient is not finite ({', '.join(bad)})")
        return row, grad

    def _raise_kept(self, kept, kind):
        for j, runs in enumerate(kept):
            if kind in runs:
                raise self._failure(f"phase {j + 1}: {runs[kind]}")

    def build_forward(self):
        """The forward-sensitivity function, built at first use, on the VM (call it from
        one thread)."""
        if self._forward is None:
            theta, cb, data, row, _ = self._graph(_integrated(
                phase_integrator(self.cl, self.options, dae=self._vm_dae())))
            self._forward = ca.Function(
                "training_scenario_grad_fwd", [theta, cb, *data],
                [row, ca.jtimes(ca.sum1(row), theta, ca.MX.eye(len(self.names)), False).T])

    def _graph(self, phase):
        """The scenario of ``k`` phases as MX, phase ``j`` integrated by ``phase(j, x0, p)
        -> (xf, qf)``: ``(theta, c, data, row, r_min)``, the symbols
        ``theta`` and ``c``, the symbols ``data`` = (x_act, xi_guess, p, R, W, S, settings,
        weights) (the numbers of :func:`_scenario_data`: ``R``, ``W``, ``S`` the phases'
        setpoints, cost settings and lengths [s] as columns, ``settings`` (duration [s],
        weight, stall_sharpness, stall_target, stall_reference)), the weighted terms [6] and
        r_min."""
        k = self.k
        # the bumpless start's rootfinder is shared: a Newton solve from the given guess has
        # no memory between calls, and each concurrent call checks out a memory of its own
        start = self.cl.start_rootfinder()
        theta = ca.MX.sym("theta", len(self.names))
        cb = ca.MX.sym("c", len(CONTROLLER))
        xa = ca.MX.sym("x_act", len(ACTUATED_STATES))
        xi_guess = ca.MX.sym("xi", len(CL_STATES) - len(ACTUATED_STATES))  # the integrators
        p = ca.MX.sym("p", len(PARAMS))
        rr, ww = ca.MX.sym("R", len(SETPOINTS), k), ca.MX.sym("W", len(COST_SETTINGS), k)
        spans, settings = ca.MX.sym("S", 1, k), ca.MX.sym("settings", 5)
        weights = ca.MX.sym("weights", len(TERMS))
        cv = CONTROLLER.unpack(cb)
        cv.update({n: theta[i] for i, n in enumerate(self.names)})
        c = CONTROLLER.vertcat(cv)
        xs = ACTUATED_STATES.unpack(xa)
        hold = {**SETPOINTS.unpack(SETPOINTS.pack({"h_c": 0.0, "V_c": 0.0})),
                "h_c": -xs["z_E"], "V_c": ca.hypot(xs["u"], xs["w"])}
        par0 = INIT_PARAMS.vertcat({**xs, **hold, **CONTROLLER.unpack(c),
                                    **PARAMS.unpack(p)})
        x = ca.vertcat(xa, start(x0=xi_guess, p=par0)["x"])
        q = 0
        for j in range(k):
            pp = PHASE_PARAMS.vertcat({**SETPOINTS.unpack(rr[:, j]), **CONTROLLER.unpack(c),
                                       **PARAMS.unpack(p), **COST_SETTINGS.unpack(ww[:, j]),
                                       "span": spans[0, j]})
            x, qf = phase(j, x, pp)
            q = q + qf
        duration, weight, sharpness, target, reference = (settings[i] for i in range(5))
        terms, r_min = scenario_terms(QUADRATURES.unpack(q), duration,
                                      dict(zip(TERMS, ca.vertsplit(weights), strict=True)),
                                      sharpness, target, reference)
        row = weight * ca.vertcat(*[terms[n] for n in TERMS])
        return theta, cb, (xa, xi_guess, p, rr, ww, spans, settings, weights), row, r_min


def _integrated(integrator):
    """A CasADi phase integrator as ``phase(j, x0, p) -> (xf, qf)`` (every phase alike)."""
    def phase(j, x, pp):
        sol = integrator(x0=x, p=pp)
        return sol["xf"], sol["qf"]
    return phase


def _scenario_data(sc):
    """The numeric inputs of a scenario function for one scenario (numbers of
    :class:`TrainingCost`'s ``scenarios``)."""
    r, w, span = (np.column_stack([np.asarray(ph[i], float) for ph in sc["phases"]])
                  for i in range(3))
    return (np.asarray(sc["x_act"], float), np.asarray(sc["xi_guess"], float),
            np.asarray(sc["p"], float), r, w, span,
            np.array([sc["duration"], sc["weight"], sc["stall_sharpness"],
                      sc["stall_target"], sc["stall_reference"]], float),
            np.array([sc["weights"][n] for n in TERMS], float))
