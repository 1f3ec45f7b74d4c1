"""``hera-sym study --optimize``: minimize one differentiable figure over the study's
continuous design variables subject to its differentiable constraints, with exact gradients,
then verify the optimum's whole chain in closed loop (numeric driver).

The differentiable figures (:data:`hera_study.figures.DIFFERENTIABLE`) need no tables: the
envelope boundaries are solves of the envelope NLP at the design's parameters and the optimal
mission's objective is a solve of the mission NLP (``p`` its parameter, warm-started from the
previous iterate's optimum); their gradients are the NLPs' parametric sensitivities
(:mod:`hera_study.chain`). SLSQP (scipy) works on the variables scaled to [0, 1] within the
study's bounds, from the best feasible design of the sample (the sample's centre when none is
feasible). The optimum is then run through the whole chain (its own envelope and gain tables,
the TECS-flown and optimal missions, the campaign) and reported beside the prediction; the
constraints that are not differentiable (the campaign's, the closed loop's) are checked there.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from hera_study import chain as ch
from hera_study.figures import DIFFERENTIABLE
from hera_study.results import violations
from hera_sym.core.errors import HeraError
from hera_sym.model.plant import Aircraft
from hera_sym.optimize import mission as om
from hera_sym.optimize.missions import load_mission

MAX_ITERATIONS = 30  # SLSQP iterations
TOLERANCE = 1e-6  # SLSQP's ftol on the scaled objective


class _Evaluator:
    """The differentiable figures and their gradients at a design, cached by the design."""

    def __init__(self, study, setup, base_design):
        self.ac = Aircraft.load(setup.dataset)
        self.study, self.setup = study, setup
        chain = setup.chain_table
        self.mission = load_mission(chain["mission"]).with_objective(chain["objective"])
        self.names = study.continuous
        self.base = dict(base_design)
        self.cache, self.x0, self.j_ref, self.evaluations = {}, None, None, 0

    def design(self, values):
        return {**self.base, **dict(zip(self.names, (float(v) for v in values), strict=True))}

    def __call__(self, values):
        key = tuple(float(v) for v in values)
        if key in self.cache:
            return self.cache[key]
        self.evaluations += 1
        ac, design = self.ac, self.design(values)
        p, share, _ = ch.design_point(ac, design, self.setup.fixed, self.mission)
        ker, h2 = ch.fuel_load(self.mission, share)
        mission = replace(self.mission, start={**self.mission.start, "kerosene_kg": ker,
                                               "hydrogen_kg": h2})
        figs, grads = ch.envelope_figures(ac, p, self.names)
        if self.x0 is None:
            sol = om.solve(ac, mission, True, p=p)
            self.j_ref = sol.objective
        else:
            sol = om.solve(ac, mission, True, p=p, x0=self.x0, j_ref=self.j_ref)
        self.x0 = sol.x
        figs["mission_objective"] = sol.objective
        grads["mission_objective"] = ch.mission_gradient(sol, self.names, ker + h2)
        self.cache[key] = (figs, grads)
        return figs, grads


def optimize_study(study, setup, records):
    """Minimize ``study.minimize``; returns the JSON-ready optimum: ``design``, ``predicted``
    (the differentiable figures there), ``gradient``, ``status``, ``iterations``,
    ``evaluations``, ``start`` (the design it started from) and ``verified`` (the chain's
    record of the optimum: ``figures``, ``feasible``, ``violations``, ``error``)."""
    from scipy.optimize import minimize  # heavy: only with --optimize

    names = study.continuous
    if not names:
        raise HeraError(f"{study.path}: --optimize: the study has no continuous variable")
    lo = np.array([study.variable(n).low for n in names])
    hi = np.array([study.variable(n).high for n in names])
    feasible = [r for r in records if not r.get("error")
                and not violations(r, study.constraints)
                and r["figures"].get(study.minimize) is not None]
    if feasible:
        start_rec = min(feasible, key=lambda r: (r["figures"][study.minimize], r["index"]))
        base = start_rec["design"]
    else:
        base = dict(study.designs[0]) if study.designs else {}
        base.update({n: 0.5 * (a + b) for n, a, b in zip(names, lo, hi, strict=True)})
    u0 = np.clip((np.array([base[n] for n in names]) - lo) / (hi - lo), 0.0, 1.0)
    ev = _Evaluator(study, setup, {k: v for k, v in base.items() if k not in names})

    def values(u):
        return lo + np.asarray(u, float) * (hi - lo)

    f_ref = abs(ev(values(u0))[0][study.minimize]) or 1.0

    def objective(u):
        figs, grads = ev(values(u))
        g = np.array([grads[study.minimize].get(n, 0.0) for n in names])
        return figs[study.minimize] / f_ref, g * (hi - lo) / f_ref

    cons = []
    for name, (cmin, cmax) in study.constraints.items():
        if name not in DIFFERENTIABLE:
            continue
        for bound, sign in ((cmin, 1.0), (cmax, -1.0)):
            if bound is None:
                continue
            scale = abs(bound) or 1.0

            def fun(u, name=name, bound=bound, sign=sign, scale=scale):
                return sign * (ev(values(u))[0][name] - bound) / scale

            def jac(u, name=name, sign=sign, scale=scale):
                g = ev(values(u))[1][name]
                return sign * np.array([g.get(n, 0.0) for n in names]) * (hi - lo) / scale

            cons.append({"type": "ineq", "fun": fun, "jac": jac})
    if "zero_fuel_mass" in names:  # the mission's start mass at most the MTOM (linear)
        k = names.index("zero_fuel_mass")
        room = ev.ac.mtom - sum(ch.fuel_load(ev.mission, 0.0))

        def start_mass(u, k=k, room=room):
            return (room - values(u)[k]) / room

        def start_mass_jac(u, k=k, room=room):
            g = np.zeros(len(names))
            g[k] = -(hi[k] - lo[k]) / room
            return g

        cons.append({"type": "ineq", "fun": start_mass, "jac": start_mass_jac})
    res = minimize(objective, u0, jac=True, method="SLSQP", bounds=[(0.0, 1.0)] * len(names),
                   constraints=cons, options={"maxiter": MAX_ITERATIONS, "ftol": TOLERANCE})
    design = ev.design(values(res.x))
    figs, grads = ev(values(res.x))
    verified = ch.evaluate(setup, {"index": len(study.designs), **design})
    viol = [] if verified.get("error") else violations(verified, study.constraints)
    return {"design": {n: design[n] for n in names}, "fixed_design": ev.base,
            "predicted": figs, "gradient": grads[study.minimize], "status": res.message,
            "success": bool(res.success), "iterations": int(res.nit),
            "evaluations": ev.evaluations, "start": {n: float(base[n]) for n in names},
            "verified": {"figures": verified.get("figures") or {},
                         "feasible": not verified.get("error") and not viol,
                         "violations": viol, "error": verified.get("error"),
                         "stage_s": verified.get("stage_s"),
                         "difference": _difference(figs, verified.get("figures") or {},
                                                   study.minimize)}}


def _difference(predicted, verified, name):
    """verified - predicted of the figure ``name`` (NaN when the chain did not reach it)."""
    v = verified.get(name)
    return math.nan if v is None else float(v) - float(predicted[name])

