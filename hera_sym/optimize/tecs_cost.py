"""Symbolic cost of the TECS tuning problem and its exact gradient (expressions only).

The cost of one training scenario is integrated *with* the closed loop: its integrands are
quadratures of the same CVODES integrator that integrates ``hera_sym.control.closed_loop``'s
right-hand side, so the gradient with respect to the controller parameters comes from the
integrator's own sensitivities (forward: one sensitivity system per tuned parameter;
adjoint: one backward solve), through the bumpless start (a rootfinder, differentiated by
the implicit function theorem) and through every phase. Nothing here is numeric: the
drivers (training set, optimizer, files) are in :mod:`hera_sym.optimize.tecs_tuner`.

Integrands (per unit time; ``e_h = (h - h_c)/h_scale``, ``e_V = (V - V_c)/V_scale``)::

    tracking  = track_h e_h^2 + track_V e_V^2            (the stepped variables)
    coupling  = hold_h e_h^2 + hold_V e_V^2              (the variable that should stay put)
    overshoot = h_dir^2 ramp(h_dir (h - h_c)/h_scale)^2  (beyond the altitude target)
    stall     = exp(-k (V/V_S - 1))                      (smooth minimum of V/V_S, below)
    comfort   = [ramp(theta - theta_max)^2 + ramp(theta_min - theta)^2
                 + ramp(gamma - gamma_max)^2 + ramp(gamma_min - gamma)^2] / angle_tol^2
    activity  = (delta_e_dot / elevator_rate_ref)^2 + (delta_T_dot / throttle_rate_ref)^2

Scenario cost from the integrals ``Q`` over its duration ``T`` (:func:`scenario_terms`)::

    J = w_tracking Q_tracking/T + w_coupling Q_coupling/T + w_overshoot Q_overshoot/T
        + w_stall (ramp(r_target - r_min)/0.01)^2 + w_comfort Q_comfort/T
        + w_activity Q_activity/T,     r_min = 1 - ln(Q_stall/T)/k

``r_min`` is a smooth minimum of V/V_S over the run (log-mean-exp; it lies above the true
minimum by at most ln(T/t_dwell)/k). The weights are data (the training-set file).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hera_sym.control.closed_loop import CL_PARAMS, CL_STATES, INIT_PARAMS, SETPOINTS, SPAN
from hera_sym.control.parameters import CONTROLLER
from hera_sym.core.signals import NamedVector, Signal
from hera_sym.core.smooth import ramp
from hera_sym.model.actuated import ACTUATED_STATES
from hera_sym.model.plant import PARAMS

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
        "stall": ca.exp(-s["stall_sharpness"] * (y["speed_ratio_stall"] - 1.0)),
        "comfort": comfort,
        "activity": activity,
    }


def phase_integrator(cl, options=None):
    """CVODES integrator of one fixed-time phase with the cost as quadratures.

    ``F(x0, p) -> (xf, qf)`` on the normalized time tau in [0, 1] (the phase length is the
    parameter ``span`` [s]); ``p`` is :data:`PHASE_PARAMS` (setpoints, every controller
    parameter, the plant's parameters, the cost settings, the length), ``qf`` the integrals
    of :data:`QUADRATURES` [s]. Built on CasADi's virtual machine with common subexpressions
    merged; its forward and adjoint derivatives are CVODES sensitivities.
    """
    w, span = COST_SETTINGS.sym(), SPAN.sym()
    r, c, p = cl.r_sym, cl.c_sym, cl.p_sym
    pp = PHASE_PARAMS.vertcat({**SETPOINTS.unpack(r), **CONTROLLER.unpack(c),
                               **PARAMS.unpack(p), **COST_SETTINGS.unpack(w), "span": span})
    q = QUADRATURES.vertcat(cost_integrands(cl, w))
    nx = cl.x_sym.shape[0]
    both = ca.cse(span * ca.vertcat(cl.xdot_sym, q))
    opts = {"abstol": 1e-8, "reltol": 1e-8, "max_num_steps": 200000, "quad_err_con": True,
            "disable_internal_warnings": True}  # a failure is reported in one line
    opts.update(options or {})
    return ca.integrator("tuning_phase", "cvodes",
                         {"x": cl.x_sym, "p": pp, "ode": both[:nx], "quad": both[nx:]},
                         0.0, 1.0, opts)


def scenario_terms(q, duration, weights, stall_sharpness, stall_target):
    """The weighted cost terms of one scenario (MX or numbers).

    Parameters
    ----------
    q : dict of the integrals of :data:`QUADRATURES` over the scenario [s]
    duration : T [s]
    weights : dict of the weights of :data:`TERMS` [-]
    stall_sharpness : k [-] of the smooth minimum of V/V_S
    stall_target : (V/V_S) below which the smooth minimum is penalized [-]

    Returns
    -------
    (terms, r_min): dict of the weighted :data:`TERMS` [-] and the smooth minimum of V/V_S
    """
    r_min = 1.0 - ca.log(q["stall"] / duration) / stall_sharpness
    short = ramp(stall_target - r_min, 0.2 * STALL_MARGIN_UNIT) / STALL_MARGIN_UNIT
    terms = {n: weights[n] * q[n] / duration for n in TERMS if n != "stall"}
    terms["stall"] = weights["stall"] * short ** 2
    return {n: terms[n] for n in TERMS}, r_min


class TrainingCost:
    """The training set's cost as one MX ``casadi.Function`` and its exact gradients.

    Parameters
    ----------
    cl : hera_sym.control.closed_loop.ClosedLoop
    scenarios : list of dict, one per scenario, numbers only:
        ``x_act`` (actuated state of the start trim), ``xi_guess`` (integrators at the start,
        the Newton guess), ``p`` (plant parameters), ``duration`` [s], ``weight`` [-],
        ``weights`` (dict of the :data:`TERMS`), ``stall_sharpness``, ``stall_target`` [-],
        ``phases``: list of (r, w, span) (setpoints, cost settings, length [s])
    names : tuned controller parameters (in this order in ``theta``)
    integrator : optional prebuilt :func:`phase_integrator` (reused across training sets)

    Attributes
    ----------
    f : casadi.Function ``(theta, c) -> (J, J_s, terms, r_min)``: the total cost, the
        weighted cost per scenario, the weighted terms (scenarios x :data:`TERMS`) and the
        smooth minimum of V/V_S per scenario; ``c`` holds every controller parameter (the
        tuned ones are replaced by ``theta``)
    """

    def __init__(self, cl, scenarios, names, integrator=None):
        self.names = tuple(names)
        for n in self.names:
            if n not in CONTROLLER:
                raise KeyError(n)
        self.integrator = phase_integrator(cl) if integrator is None else integrator
        start = cl.start_rootfinder()
        theta = ca.MX.sym("theta", len(self.names))
        cb = ca.MX.sym("c", len(CONTROLLER))
        cv = CONTROLLER.unpack(cb)
        cv.update({n: theta[i] for i, n in enumerate(self.names)})
        c = CONTROLLER.vertcat(cv)
        js, rows, rmins = [], [], []
        for sc in scenarios:
            xa = np.asarray(sc["x_act"], float)
            xs = ACTUATED_STATES.unpack(xa)
            h0, v0 = -float(xs["z_E"]), float(np.hypot(xs["u"], xs["w"]))
            par0 = INIT_PARAMS.vertcat({**xs,
                                        **SETPOINTS.unpack(SETPOINTS.pack(
                                            {"h_c": h0, "V_c": v0})),
                                        **CONTROLLER.unpack(c),
                                        **PARAMS.unpack(np.asarray(sc["p"], float))})
            xi0 = start(x0=np.asarray(sc["xi_guess"], float), p=par0)["x"]
            x = ca.vertcat(xa, xi0)
            q = 0
            for r, w, span in sc["phases"]:
                pp = PHASE_PARAMS.vertcat({**SETPOINTS.unpack(np.asarray(r, float)),
                                           **CONTROLLER.unpack(c),
                                           **PARAMS.unpack(np.asarray(sc["p"], float)),
                                           **COST_SETTINGS.unpack(np.asarray(w, float)),
                                           "span": float(span)})
                sol = self.integrator(x0=x, p=pp)
                x, q = sol["xf"], q + sol["qf"]
            terms, r_min = scenario_terms(QUADRATURES.unpack(q), sc["duration"],
                                          sc["weights"], sc["stall_sharpness"],
                                          sc["stall_target"])
            row = ca.vertcat(*[terms[n] for n in TERMS])
            rows.append(sc["weight"] * row)
            js.append(sc["weight"] * ca.sum1(row))
            rmins.append(r_min)
        j_s = ca.vertcat(*js)
        total = ca.sum1(j_s)
        self.f = ca.Function("training_cost", [theta, cb],
                             [total, j_s, ca.horzcat(*rows).T, ca.vertcat(*rmins)],
                             ["theta", "c"], ["J", "J_s", "terms", "r_min"])
        n = len(self.names)
        # forward: n sensitivity directions through every integrator call (jtimes, forward);
        # adjoint: one reverse sweep (jtimes, transposed) -- CVODES backward solves
        self.gradient_forward = ca.Function(
            "training_cost_grad_fwd", [theta, cb],
            [total, ca.jtimes(total, theta, ca.MX.eye(n), False).T], ["theta", "c"],
            ["J", "grad"])
        self.gradient_adjoint = ca.Function(
            "training_cost_grad_adj", [theta, cb],
            [total, ca.jtimes(total, theta, ca.MX.ones(1, 1), True)], ["theta", "c"],
            ["J", "grad"])
