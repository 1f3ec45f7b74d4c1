"""Gradient-based tuning of the TECS core through the simulation (numeric driver).

A *training set* (``tables/training/*.toml``, validated on load) lists scenarios of fixed-time
setpoint phases started from level trims, the cost's weights and shape, the parameters to tune
and their bounds. :class:`TuningProblem` prepares the trims and the bumpless starts once and
builds the cost of :mod:`hera_sym.optimize.tecs_cost` (one CVODES integrator, reused for every phase
of every scenario); :func:`tune` minimizes it with scipy's L-BFGS-B on the exact gradient (the
integrator's adjoint or forward sensitivities), within the bounds, on parameters scaled to
[0, 10] by their bounds (a first step of unit length moves a tenth of the range). The result
is a complete controller file (:func:`hera_sym.control.parameters.write_controller`) that
``hera-sym sim``, ``hera-sym mc`` and ``hera-sym fmu`` read with ``--controller``.

Training-set file (keys carry their unit as a suffix; angles in degrees where the key says
``_deg``)::

    name = "tecs-core"
    tune = ["K", "K_TP", "K_TI"]          # the default parameters (hera-sym tune --params)

    [bounds]                              # every parameter hera-sym tune may move
    K = { lower = 0.02, upper = 0.15, unit = "1/s" }

    [weights]                             # the cost's weights (tuning_cost.TERMS), one place
    tracking = 1.0 ...

    [cost]                                # the shape of the integrands
    altitude_tolerance_m = 1.0            # scale of an altitude error that should stay put
    speed_tolerance_mps = 0.2             # ... of a speed error
    stall_sharpness = 200.0               # k of the smooth minimum of V/V_S [-]
    stall_margin_target = 1.08            # V/V_S below which the barrier acts [-]
    theta_min_deg = -5.0 ...              # comfort limits, angle tolerance, rate references

    [[scenario]]
    name = "speed-step-mid"
    weight = 1.0                          # optional, default 1
    weights = { tracking = 2.0 }          # optional: this scenario's weights instead
    cost = { speed_tolerance_mps = 10.0 } # optional: this scenario's [cost] values instead
    [scenario.initial]                    # level trim
    altitude_m = 3000.0
    speed_mps = 105.0                     # or speed_ratio_stall = 1.3 (of V_S(h, m))
    mass_kg = 26000.0
    [[scenario.phase]]                    # fixed-time phases, in order
    duration_s = 90.0
    altitude_m = 3000.0
    speed_mps = 108.0                     # or speed_ratio_stall (of V_S at this altitude)
    speed_scored = true                   # false: the protection sets the speed; its error
                                          # counts neither as tracking nor as coupling

A variable whose setpoint has been stepped (by more than its tolerance) is *tracked*, its
error normalized by the largest step so far; one never stepped *should stay put*, its error
normalized by the tolerance (the cross-coupling of Sect. 4.1). A scenario's altitudes (start
and phases) must not lie below the starting controller's floor ``min_altitude``: the
controller floors its altitude command there, and the error below it no parameter removes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hera_sym.analysis.trim import trim
from hera_sym.control import envelope_schedule as es
from hera_sym.control.closed_loop import CL_STATES, INTEGRATORS, SETPOINTS, closed_loop
from hera_sym.control.parameters import CONTROLLER, write_controller
from hera_sym.core import toml_files as tf
from hera_sym.core.errors import DataError, HeraError, casadi_reason
from hera_sym.core.interrupts import guard, raise_pending
from hera_sym.core.units import DEG
from hera_sym.model.actuated import ACTUATED_STATES
from hera_sym.model.data import DEFAULT_DATASET
from hera_sym.optimize.tecs_cost import COST_SETTINGS, TERMS, ScenarioFailure, TrainingCost
from hera_sym.sim.scenarios import Phase, Scenario

TRAINING_DIR = DEFAULT_DATASET.parent / "training"  # tables/training, shipped in the wheel
DEFAULT_TRAINING = "tecs-core"
# what hera-sym tune may move: the TECS core, the commands generator, the protection's shape
TUNABLE = ("K", "K_TP", "K_TI", "k_V", "V_min_offset", "V_max_offset", "dV_min", "dV_max",
           "stall_recovery", "overspeed_recovery")
COST_KEYS = {  # key -> (unit, lowest, highest)
    "altitude_tolerance_m": ("m", 1e-3, 1e3),
    "speed_tolerance_mps": ("m/s", 1e-4, 50.0),
    "stall_sharpness": ("-", 1.0, 2000.0),
    "stall_margin_target": ("-", 1.0, 2.0),
    # the comfort limits at least 1 deg from level: a value in radians under [deg] (0.26 for
    # 15 deg) is refused, not scored as a 0.26 deg limit
    "theta_min_deg": ("deg", -45.0, -1.0),
    "theta_max_deg": ("deg", 1.0, 45.0),
    "gamma_min_deg": ("deg", -45.0, -1.0),
    "gamma_max_deg": ("deg", 1.0, 45.0),
    "angle_tolerance_deg": ("deg", 1e-3, 10.0),
    "elevator_rate_ref_deg_s": ("deg/s", 1e-3, 100.0),
    "throttle_rate_ref_per_s": ("1/s", 1e-4, 10.0),
}
MAX_DURATION_S = 3600.0
# the optimizer's variables: each parameter scaled to [0, BOX] by its bounds, so L-BFGS-B's
# first step (of unit length) moves a tenth of the range, not from corner to corner
BOX = 10.0
FAILURE_PENALTY = 10.0  # cost of a trial point that fails (or is not finite) [x the start's]
# [-] k (r_lo - r_ref) at most, r_lo a scenario's lowest speed ratio: its stall integrand
# exp(-k (V/V_S - r_ref)) is at least exp(-300) = 5e-131 there, 445 above exp's underflow
STALL_HEADROOM = 300.0
TRAINING_OUTPUT_STEP_S = 0.5  # output grid when a training scenario is flown by the simulator


class TuningError(HeraError):
    """The tuning problem cannot be set up or solved (one line)."""


# -- the training set ----------------------------------------------------------------------
@dataclass(frozen=True)
class TrainingScenario(Scenario):
    """A training scenario: a :class:`hera_sym.sim.scenarios.Scenario` (the one scenario
    model: a level trim at speed [m/s], altitude [m] and mass [kg], then phases, here all
    fixed-time, ``until="time"``, so the cost is differentiable) with its weight in the set
    and its cost weights and shape; ``hera-sym sim``'s simulator flies it as it is."""
    weight: float = 1.0
    weights: dict = field(default_factory=dict)
    cost: dict = field(default_factory=dict)


@dataclass(frozen=True)
class TrainingSet:
    """A training set (see the module docstring): scenarios, weights, cost shape, bounds."""
    name: str
    description: str
    path: Path
    tune: tuple
    bounds: dict  # name -> (lower, upper) in the parameter's SI unit
    weights: dict  # tuning_cost.TERMS -> weight
    cost: dict  # COST_KEYS -> value in the key's unit
    scenarios: tuple = field(default_factory=tuple)


def _weights(path, where, raw, required):
    tf.check_keys(path, where, raw, TERMS, TERMS if required else ())
    return {k: tf.check_number(path, f"{where} {k}", v, 0.0, 1e6, "-") for k, v in raw.items()}


def _cost(path, where, raw, required):
    tf.check_keys(path, where, raw, tuple(COST_KEYS), tuple(COST_KEYS) if required else ())
    return {k: tf.check_number(path, f"{where} {k}", v, *COST_KEYS[k][1:], COST_KEYS[k][0])
            for k, v in raw.items()}


def _speed(path, where, raw, altitude, mass, stall_speed):
    if ("speed_mps" in raw) == ("speed_ratio_stall" in raw):
        raise DataError(f"{path}: {where}: give either speed_mps or speed_ratio_stall")
    if "speed_mps" in raw:
        return tf.check_number(path, f"{where} speed_mps", raw["speed_mps"], 20.0, 300.0, "m/s")
    ratio = tf.check_number(path, f"{where} speed_ratio_stall", raw["speed_ratio_stall"], 0.5,
                         3.0, "-")
    return ratio * stall_speed(altitude, mass)


def load_training_set(name_or_path=None, stall_speed=None):
    """A :class:`TrainingSet` from a shipped name (default ``tecs-core``) or a ``.toml`` path.

    ``stall_speed(h [m], m [kg]) -> V_S [m/s]`` converts ``speed_ratio_stall`` entries
    (default: the bundled envelope's stall-speed table). Raises
    :class:`~hera_sym.core.errors.DataError` with one line naming the file and the key.
    """
    name_or_path = DEFAULT_TRAINING if name_or_path is None else str(name_or_path)
    path = tf.resolve(name_or_path, TRAINING_DIR, "training set")
    raw = tf.read_toml(path, "training-set file")
    if stall_speed is None:
        stall_speed = _bundled_stall_speed()
    tf.check_keys(path, "top level", raw,
                  ("name", "description", "tune", "bounds", "weights", "cost", "scenario"),
                  ("tune", "bounds", "weights", "cost", "scenario"))
    bounds = {}
    tf.check_keys(path, "[bounds]", raw["bounds"], TUNABLE)
    for key, entry in raw["bounds"].items():
        unit = CONTROLLER.unit(key)
        tf.check_keys(path, f"[bounds] {key}", entry, ("lower", "upper", "unit"),
                   ("lower", "upper", "unit"))
        if entry["unit"] != unit:
            raise DataError(f"{path}: [bounds] {key}: unit '{entry['unit']}', expected '{unit}'")
        sig = CONTROLLER.signal(key)
        lo, hi = (tf.check_number(path, f"[bounds] {key}.{end}", entry[end], sig.lower,
                                  sig.upper, unit) for end in ("lower", "upper"))
        if not lo < hi:
            raise DataError(f"{path}: [bounds] {key}: lower {lo:g} is not below upper {hi:g}")
        bounds[key] = (lo, hi)
    tune = raw["tune"]
    if not isinstance(tune, list) or not tune or not all(isinstance(t, str) for t in tune):
        raise DataError(f"{path}: tune: expected a list of parameter names")
    for k, t in enumerate(tune):
        if t not in bounds:
            raise DataError(f"{path}: tune: '{t}' has no [bounds] entry (bounded: "
                            f"{', '.join(bounds)})")
        if t in tune[:k]:
            raise DataError(f"{path}: tune: '{t}' is named twice")
    weights = _weights(path, "[weights]", raw["weights"], required=True)
    cost = _cost(path, "[cost]", raw["cost"], required=True)
    scen_raw = raw["scenario"]
    if not isinstance(scen_raw, list) or not scen_raw:
        raise DataError(f"{path}: expected at least one [[scenario]] table")
    scenarios, names = [], set()
    for i, s in enumerate(scen_raw):
        where = f"scenario {i + 1}"
        tf.check_keys(path, where, s, ("name", "description", "weight", "weights", "cost",
                                       "initial", "phase"), ("name", "initial", "phase"))
        name = tf.check_name(path, f"{where}.name", s["name"])
        if name in names:
            raise DataError(f"{path}: {where}: name '{name}' is used twice")
        names.add(name)
        where = f"scenario '{name}'"
        ini = s["initial"]
        tf.check_keys(path, f"{where} [initial]", ini,
                      ("speed_mps", "speed_ratio_stall", "altitude_m", "mass_kg"),
                      ("altitude_m", "mass_kg"))
        h0 = tf.check_number(path, f"{where} altitude_m", ini["altitude_m"], -500.0, 15000.0, "m")
        m0 = tf.check_number(path, f"{where} mass_kg", ini["mass_kg"], 100.0, 1e6, "kg")
        v0 = _speed(path, f"{where} [initial]", ini, h0, m0, stall_speed)
        phases_raw = s["phase"]
        if not isinstance(phases_raw, list) or not phases_raw:
            raise DataError(f"{path}: {where}: expected at least one [[scenario.phase]]")
        phases = []
        for k, p in enumerate(phases_raw):
            pw = f"{where} phase {k + 1}"
            tf.check_keys(path, pw, p, ("duration_s", "altitude_m", "speed_mps",
                                        "speed_ratio_stall", "speed_scored"),
                          ("duration_s", "altitude_m"))
            alt = tf.check_number(path, f"{pw} altitude_m", p["altitude_m"], -500.0, 15000.0, "m")
            scored = p.get("speed_scored", True)
            if not isinstance(scored, bool):
                raise DataError(f"{path}: {pw} speed_scored: {scored!r}, expected true or false")
            phases.append(Phase(
                until="time",
                duration_s=tf.check_number(path, f"{pw} duration_s", p["duration_s"], 1.0,
                                        MAX_DURATION_S, "s"),
                altitude_m=alt, speed_mps=_speed(path, pw, p, alt, m0, stall_speed),
                speed_scored=scored))
        scenarios.append(TrainingScenario(
            name=name, description=tf.check_text(path, f"{where} description",
                                                 s.get("description", "")),
            path=path, duration_s=float(sum(ph.duration_s for ph in phases)),
            output_step_s=TRAINING_OUTPUT_STEP_S,
            weight=tf.check_number(path, f"{where} weight", s.get("weight", 1.0), 0.0, 1e6, "-"),
            weights={**weights, **_weights(path, f"{where} weights", s.get("weights", {}),
                                           required=False)},
            cost={**cost, **_cost(path, f"{where} cost", s.get("cost", {}), required=False)},
            speed_mps=v0, altitude_m=h0, mass_kg=m0, phases=tuple(phases)))
    if not any(sc.weight * sum(sc.weights.values()) > 0.0 for sc in scenarios):
        raise DataError(f"{path}: every cost weight is 0 ([weights], the scenarios' weight and "
                        "weights): the cost is 0 whatever the parameters, nothing to tune")
    return TrainingSet(name=tf.data_name(path, raw),
                       description=tf.check_text(path, "description", raw.get("description", "")),
                       path=path,
                       tune=tuple(tune), bounds=bounds, weights=weights, cost=cost,
                       scenarios=tuple(scenarios))


def shipped_training_sets():
    """Names of the training sets shipped with hera (sorted)."""
    return tf.shipped(TRAINING_DIR)


def _bundled_stall_speed():
    tables = es.load_envelope_tables(DEFAULT_DATASET)
    return lambda h, m: float(es.stall_speed(tables, h, m))


# -- the problem ---------------------------------------------------------------------------
def stall_reference(scenario, stall_speed):
    """r_ref [-] of ``scenario``'s stall integrand exp(-k (V/V_S - r_ref)) (the smooth minimum
    of V/V_S is the same number for any r_ref, :mod:`hera_sym.optimize.tecs_cost`).

    1, the formula's own, unless the scenario's lowest speed ratio r_lo (its start's or a
    phase's setpoint, V / V_S(h, m0) with ``stall_speed(h [m], m [kg]) -> V_S [m/s]``) lies more
    than :data:`STALL_HEADROOM`/k above it; then r_lo - STALL_HEADROOM/k. With r_ref = 1 a
    run above 1 + 745/k all along (1.37 at the sharpest k accepted) integrates to 0 in double
    precision, and its smooth minimum, cost and gradient are not finite.
    """
    k, m = scenario.cost["stall_sharpness"], scenario.mass_kg
    ratios = [scenario.speed_mps / stall_speed(scenario.altitude_m, m)]
    ratios += [ph.speed_mps / stall_speed(ph.altitude_m, m) for ph in scenario.phases]
    return max(1.0, min(ratios) - STALL_HEADROOM / k)


def phase_settings(training, scenario, stall_ref=1.0):
    """The :data:`hera_sym.optimize.tecs_cost.COST_SETTINGS` of each phase (arrays, SI);
    ``stall_ref``: the scenario's :func:`stall_reference`."""
    cost = scenario.cost
    tol_h, tol_v = cost["altitude_tolerance_m"], cost["speed_tolerance_mps"]
    shape = {"stall_sharpness": cost["stall_sharpness"], "stall_reference": stall_ref,
             "theta_min": cost["theta_min_deg"] * DEG, "theta_max": cost["theta_max_deg"] * DEG,
             "gamma_min": cost["gamma_min_deg"] * DEG, "gamma_max": cost["gamma_max_deg"] * DEG,
             "angle_tolerance": cost["angle_tolerance_deg"] * DEG,
             "elevator_rate_ref": cost["elevator_rate_ref_deg_s"] * DEG,
             "throttle_rate_ref": cost["throttle_rate_ref_per_s"]}
    out = []
    h_prev, v_prev = scenario.altitude_m, scenario.speed_mps
    step_h = step_v = 0.0
    h_dir = 0.0
    for ph in scenario.phases:
        dh, dv = ph.altitude_m - h_prev, ph.speed_mps - v_prev
        if abs(dh) > tol_h:
            h_dir = math.copysign(1.0, dh)
        step_h, step_v = max(step_h, abs(dh)), max(step_v, abs(dv))
        tracked_h, tracked_v = step_h > tol_h, step_v > tol_v
        scored = 1.0 if ph.speed_scored else 0.0
        out.append(COST_SETTINGS.pack({
            **shape, "h_scale": max(step_h, tol_h), "V_scale": max(step_v, tol_v),
            "track_h": float(tracked_h), "hold_h": float(not tracked_h),
            "track_V": scored * tracked_v, "hold_V": scored * (not tracked_v),
            "h_dir": h_dir}))
        h_prev, v_prev = ph.altitude_m, ph.speed_mps
    return out


@dataclass
class Evaluation:
    """The cost at one parameter vector.

    Attributes
    ----------
    theta : tuned parameters (SI, in the problem's order)
    total : J [-]
    per_scenario : {scenario: J_s [-]} (weighted)
    terms : {scenario: {term: value [-]}} (weighted, :data:`hera_sym.optimize.tecs_cost.TERMS`)
    speed_ratio_smooth_min : {scenario: smooth minimum of V/V_S [-]}
    """

    theta: np.ndarray
    total: float
    per_scenario: dict
    terms: dict
    speed_ratio_smooth_min: dict

    def as_dict(self):
        """Plain data for JSON."""
        return {"total": self.total, "per_scenario": self.per_scenario, "terms": self.terms,
                "speed_ratio_smooth_min": self.speed_ratio_smooth_min}


# the tightest tolerances the exact gradient is offered at, whichever driver runs: below them
# CasADi's CVODES adjoint (the fallback where the phase driver cannot run) gives up with
# CV_TOO_MUCH_WORK at CVodeB's step limit (measured on a 100 s near-stall scenario: 1e-12
# works, 1e-13 fails; the phase driver goes on to 1e-14, its gradient within 6e-9 of the
# one at 1e-12)
MIN_RELTOL = 1e-12
MIN_ABSTOL = 1e-12


def _check_tolerances(options):
    for key, least in (("reltol", MIN_RELTOL), ("abstol", MIN_ABSTOL)):
        v = (options or {}).get(key)
        if v is not None and not v >= least:
            raise TuningError(f"integrator {key} {v:g}: below {least:g} the adjoint solve "
                              "of CasADi's CVODES (the fallback integrator) stops at CVodeB's "
                              f"step limit; use {least:g} or looser")


class TuningProblem:
    """The training set's cost as a function of the tuned parameters, with exact gradients.

    Parameters
    ----------
    ac : hera_sym.model.plant.Aircraft
    training : :class:`TrainingSet`
    names : parameters to tune (default ``training.tune``); each needs a ``[bounds]`` entry
    controller : the starting controller (array in ``CONTROLLER`` order; default: the
        dataset's defaults); the parameters not tuned keep its values
    integrator_options : CVODES options of the phase integrator (tolerances)
    """

    def __init__(self, ac, training, names=None, controller=None, integrator_options=None):
        self.ac, self.training = ac, training
        _check_tolerances(integrator_options)
        self.names = tuple(training.tune if names is None else names)
        if not self.names:
            raise TuningError("no parameter to tune")
        for n in self.names:
            if n not in TUNABLE:
                raise TuningError(f"parameter '{n}' cannot be tuned (tunable: "
                                  f"{', '.join(TUNABLE)})")
            if n not in training.bounds:
                raise TuningError(f"parameter '{n}' has no bounds in {training.path} [bounds]")
        if len(set(self.names)) != len(self.names):
            raise TuningError(f"a parameter is named twice in {', '.join(self.names)}")
        self.cl = cl = closed_loop(ac)
        self.c = np.asarray(cl.controller_defaults() if controller is None else controller,
                            float).copy()
        self.lower = np.array([training.bounds[n][0] for n in self.names])
        self.upper = np.array([training.bounds[n][1] for n in self.names])
        self.theta0 = np.array([CONTROLLER.view(self.c)[n] for n in self.names])
        outside = [f"{n} = {v:g}" for n, v, lo, hi in zip(self.names, self.theta0, self.lower,
                                                             self.upper, strict=True)
                   if not lo <= v <= hi]
        if outside:
            raise TuningError(f"the starting controller has {outside[0]}, outside its bounds "
                              f"in {training.path}")
        _check_floor(training, self.c)
        _check_envelope_top(training, cl)
        data = []
        for sc in training.scenarios:
            try:
                op = trim(ac, speed=sc.speed_mps, altitude=sc.altitude_m, mass=sc.mass_kg)
                x0 = CL_STATES.unpack(cl.initial_state(op, self.c))
            except HeraError as err:
                where = f"{training.path}: " if training.path else ""
                raise TuningError(f"{where}training scenario '{sc.name}': {err}") from None
            ref = stall_reference(sc, lambda h, m: float(cl.envelope.stall_speed(h, m)))
            phases = [(SETPOINTS.pack({"h_c": ph.altitude_m, "V_c": ph.speed_mps}), w,
                       ph.duration_s)
                      for ph, w in zip(sc.phases, phase_settings(training, sc, ref),
                                       strict=True)]
            data.append({
                "name": sc.name,
                "x_act": ACTUATED_STATES.pack({n: x0[n] for n in ACTUATED_STATES.names}),
                "xi_guess": INTEGRATORS.pack({n: x0[n] for n in INTEGRATORS.names}),
                "p": op.p, "duration": sc.duration_s, "weight": sc.weight,
                "weights": sc.weights, "stall_sharpness": sc.cost["stall_sharpness"],
                "stall_target": sc.cost["stall_margin_target"], "stall_reference": ref,
                "phases": phases})
        self.scenario_names = tuple(sc.name for sc in training.scenarios)
        self.cost_data = data  # the numbers of every scenario (TrainingCost's input)
        self.integrator_options = integrator_options
        self.cost = TrainingCost(cl, data, self.names, integrator_options)
        self.evaluations = 0
        self.gradient_evaluations = 0

    def controller(self, theta):
        """The full controller (``CONTROLLER`` order) with ``theta`` in the tuned entries."""
        c = self.c.copy()
        for n, v in zip(self.names, np.asarray(theta, float), strict=True):
            CONTROLLER.view(c)[n] = v
        return c

    def _call(self, fn, theta):
        """``fn(theta, c)``, whose first two outputs (the cost, and the costs per scenario or
        the gradient) must be finite; a failure as a TuningError naming the file, the point,
        the scenarios and the reason."""
        try:
            out = fn(np.asarray(theta, float), self.c)
        except RuntimeError as err:
            raise_pending()  # Ctrl-C or SIGTERM inside CVODES: an interrupt, not a failure
            reason = err if isinstance(err, ScenarioFailure) else casadi_reason(err)
            raise self._failure(theta, reason) from None
        if not all(np.all(np.isfinite(v)) for v in out[:2]):
            raise self._failure(theta, "the cost or its gradient is not finite")
        return out

    def _failure(self, theta, reason):
        where = f"{self.training.path}: " if self.training.path else ""
        pars = ", ".join(f"{n} = {v:.6g}" for n, v in zip(self.names, theta, strict=True))
        return TuningError(f"{where}the training simulation failed at {pars}: {reason}")

    def evaluate(self, theta):
        """:class:`Evaluation` of the cost at ``theta`` (one simulation of the set)."""

        self.evaluations += 1
        total, j_s, terms, r_min = self._call(self.cost.evaluate, theta)
        return Evaluation(
            theta=np.asarray(theta, float).copy(), total=float(total),
            per_scenario={n: float(v) for n, v in zip(self.scenario_names, j_s.ravel(),
                                                      strict=True)},
            terms={n: {t: float(terms[i, k]) for k, t in enumerate(TERMS)}
                   for i, n in enumerate(self.scenario_names)},
            speed_ratio_smooth_min={n: float(v) for n, v in zip(self.scenario_names,
                                                                r_min.ravel(), strict=True)})

    def value(self, theta):
        """J(theta) [-] alone."""
        self.evaluations += 1
        return self._call(self.cost.evaluate, theta)[0]

    def gradient(self, theta, mode="adjoint"):
        """(J, dJ/dtheta) from the integrator's sensitivities: ``mode`` ``adjoint`` (one
        backward solve per phase) or ``forward`` (one sensitivity system per parameter)."""
        if mode not in ("adjoint", "forward"):
            raise ValueError(f"mode {mode!r}: expected 'adjoint' or 'forward'")
        fn = self.cost.adjoint if mode == "adjoint" else self.cost.forward
        self.gradient_evaluations += 1
        return self._call(fn, theta)

    def fd_gradient(self, theta, rel_step=1e-3, central=True, tolerance=None):
        """Finite-difference gradient: central (2n simulations) or forward (n + 1), with the
        step ``rel_step * max(|theta_i|, 1e-3)`` in each parameter's unit; ``tolerance``: the
        simulations' abstol and reltol (default the problem's)."""
        theta = np.asarray(theta, float)
        g = np.zeros(theta.size)
        value = self.value
        if tolerance is not None:
            opts = {**(self.integrator_options or {}), "abstol": tolerance,
                    "reltol": tolerance}
            _check_tolerances(opts)
            cost = TrainingCost(self.cl, self.cost_data, self.names, opts)

            def value(th):
                self.evaluations += 1
                return self._call(cost.evaluate, th)[0]
        j0 = None if central else value(theta)
        for i in range(theta.size):
            h = rel_step * max(abs(theta[i]), 1e-3)
            tp = theta.copy()
            tp[i] += h
            if central:
                tm = theta.copy()
                tm[i] -= h
                g[i] = (value(tp) - value(tm)) / (2.0 * h)
            else:
                g[i] = (value(tp) - j0) / h
        return g


def _altitudes(training):
    """Yield ``(scenario, where, altitude [m])`` of every start and phase of ``training``."""
    for sc in training.scenarios:
        yield sc, "[initial]", sc.altitude_m
        for k, ph in enumerate(sc.phases):
            yield sc, f"phase {k + 1}", ph.altitude_m


def _check_floor(training, c):
    """Refuse a training altitude (a start's or a phase's) below the floor ``min_altitude``
    [m] of the controller ``c``: the controller floors its altitude command there, so the
    cost would score an error that no parameter can remove."""
    floor = float(CONTROLLER.view(c).min_altitude)
    where = f"{training.path}: " if training.path else ""
    for sc, what, h in _altitudes(training):
        if h < floor:
            raise TuningError(f"{where}training scenario '{sc.name}': {what} altitude_m = "
                              f"{h:g} m is below the controller's floor min_altitude = "
                              f"{floor:g} m, where it floors its altitude command: an "
                              "error no parameter can remove")


def _check_envelope_top(training, cl):
    """Refuse a training altitude (a start's or a phase's) above the top of the closed loop
    ``cl``'s envelope tables [m]: there the protection and the stall speed the training set's
    ``speed_ratio_stall`` reads hold the top's values (V_S 10 % low at 11.5 km), and a
    simulation stops there (its range check)."""
    labels, _, _, highs = cl.envelope_queries
    tops = [hi for lab, hi in zip(labels, highs, strict=True) if lab.endswith(".altitude [m]")]
    top = min(tops) if tops else math.inf
    where = f"{training.path}: " if training.path else ""
    for sc, what, h in _altitudes(training):
        if h > top:
            raise TuningError(f"{where}training scenario '{sc.name}': {what} altitude_m = "
                              f"{h:g} m is above the envelope tables' top, {top:g} m: the "
                              "protection and V_S are not tabulated there (regenerate the "
                              "tables higher, or train lower)")


# -- the optimizer -------------------------------------------------------------------------
@dataclass
class TuningResult:
    """A finished tuning run.

    Attributes
    ----------
    names : tuned parameters; ``units`` their units
    theta0, theta : starting and tuned values (SI)
    lower, upper : the bounds (SI)
    before, after : :class:`Evaluation` at ``theta0`` and ``theta``
    history : list of {iteration, cost, theta} (one per optimizer iteration)
    controller : the tuned full controller (``CONTROLLER`` order)
    status : the optimizer's message; ``iterations``, ``evaluations`` (cost and gradient
        evaluations), ``gradient_mode``, ``wall_time_s``
    """

    training: str
    names: tuple
    units: tuple
    theta0: np.ndarray
    theta: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    before: Evaluation
    after: Evaluation
    history: list
    controller: np.ndarray
    status: str
    success: bool
    iterations: int
    evaluations: int
    gradient_mode: str
    wall_time_s: float

    def at_bounds(self, tol=1e-6):
        """Names of the parameters that ended on a bound."""
        span = self.upper - self.lower
        return [n for n, v, lo, hi, s in zip(self.names, self.theta, self.lower, self.upper,
                                             span, strict=True)
                if v - lo <= tol * s or hi - v <= tol * s]

    def summary(self):
        """The ``hera-sym tune --json`` object."""
        return {
            "training": self.training,
            "parameters": [{"name": n, "unit": u, "initial": float(a), "tuned": float(b),
                            "lower": float(lo), "upper": float(hi)}
                           for n, u, a, b, lo, hi in zip(self.names, self.units, self.theta0,
                                                         self.theta, self.lower, self.upper,
                                                         strict=True)],
            "at_bounds": self.at_bounds(),
            "cost_before": self.before.total, "cost_after": self.after.total,
            "scenarios": [{"name": n, "cost_before": self.before.per_scenario[n],
                           "cost_after": self.after.per_scenario[n],
                           "terms_before": self.before.terms[n],
                           "terms_after": self.after.terms[n],
                           "speed_ratio_smooth_min_before":
                               self.before.speed_ratio_smooth_min[n],
                           "speed_ratio_smooth_min_after":
                               self.after.speed_ratio_smooth_min[n]}
                          for n in self.before.per_scenario],
            "history": [{"iteration": h["iteration"], "cost": h["cost"],
                         "theta": [float(v) for v in h["theta"]]} for h in self.history],
            "status": self.status, "success": self.success, "iterations": self.iterations,
            "evaluations": self.evaluations, "gradient_mode": self.gradient_mode,
            "wall_time_s": self.wall_time_s,
        }

    def write(self, path, header=""):
        """Write the tuned controller (every key, SI) to ``path``; returns the path."""
        lines = [f"tuned by hera-sym tune on the training set '{self.training}'",
                 f"cost {self.before.total:.6g} -> {self.after.total:.6g} "
                 f"({self.iterations} iterations, {self.gradient_mode} sensitivities)"]
        lines += [f"{n}: {a:.6g} -> {b:.6g} [{u}]" for n, u, a, b in
                  zip(self.names, self.units, self.theta0, self.theta, strict=True)]
        if header:
            lines.append(header)
        return write_controller(path, self.controller, "\n".join(lines))


def gradient_check(problem, theta, mode="adjoint"):
    """The sensitivity gradient at ``theta`` beside central finite differences (2n more
    simulations, at the tightest tolerances offered, :data:`MIN_RELTOL`: at the default ones
    the differences carry the integration's error divided by the step): a list of {name,
    sensitivity, central_difference, relative_error}."""
    with guard():
        _, g = problem.gradient(theta, mode)
        fd = problem.fd_gradient(theta, tolerance=max(MIN_RELTOL, MIN_ABSTOL))
    rel = np.abs(g - fd) / np.maximum(np.abs(fd), 1e-12)
    return [{"name": n, "sensitivity": float(a), "central_difference": float(b),
             "relative_error": float(e)} for n, a, b, e in zip(problem.names, g, fd, rel,
                                                               strict=True)]


def evaluate_start(problem, gradient="adjoint"):
    """The cost and its gradient at the problem's start, without tuning (``hera-sym tune
    --max-iter 0``): a dict with ``training``, ``cost``, ``gradient_mode``, ``parameters``
    [{name, unit, value, lower, upper, gradient}], ``scenarios`` [{name, cost, terms,
    speed_ratio_smooth_min}] and ``wall_time_s``."""
    t0 = time.perf_counter()
    with guard():
        ev = problem.evaluate(problem.theta0)
        _, g = problem.gradient(problem.theta0, gradient)
    return {
        "training": problem.training.name, "cost": ev.total, "gradient_mode": gradient,
        "parameters": [{"name": n, "unit": CONTROLLER.unit(n), "value": float(v),
                        "lower": float(lo), "upper": float(hi), "gradient": float(d)}
                       for n, v, lo, hi, d in zip(problem.names, problem.theta0,
                                                  problem.lower, problem.upper, g,
                                                  strict=True)],
        "scenarios": [{"name": n, "cost": ev.per_scenario[n], "terms": ev.terms[n],
                       "speed_ratio_smooth_min": ev.speed_ratio_smooth_min[n]}
                      for n in problem.scenario_names],
        "wall_time_s": time.perf_counter() - t0}


def tune(problem, max_iter=30, gradient="adjoint", tol=1e-6, progress=None):
    """Minimize the training cost of ``problem`` within its bounds (scipy L-BFGS-B on the
    exact gradient; parameters scaled to [0, :data:`BOX`] by their bounds).

    Parameters
    ----------
    problem : :class:`TuningProblem`
    max_iter : largest number of L-BFGS-B iterations
    gradient : ``adjoint`` or ``forward`` sensitivities
    tol : relative cost reduction (``ftol``) and projected-gradient tolerance (``pgtol``)
    progress : optional callable ``progress(iteration, cost, theta)``

    Returns
    -------
    :class:`TuningResult`

    Raises :class:`TuningError` (one line) when the start's cost is not finite or its
    gradient fails (there is nothing to tune from), when no iteration succeeds (the result
    would be the start, not found optimal: after failed trial points or with the optimizer's
    failure) and when the optimizer's last point fails. A trial point that fails
    to simulate, or whose cost or gradient is not finite, is rejected: it costs
    :data:`FAILURE_PENALTY` times the start, and the optimizer backs off.

    Ctrl-C or SIGTERM stops the tuning (also when it lands inside CVODES, where it would
    look like a failed trial point): :mod:`hera_sym.core.interrupts`.
    """
    with guard():
        return _tune(problem, max_iter, gradient, tol, progress)


def _start(problem, theta, gradient):
    """``(Evaluation, (J, dJ/dtheta))`` at the start: the evaluation at ``problem.theta0``,
    the gradient at ``theta`` (the start as the optimizer's variables give it back); a
    TuningError when either fails or is not finite."""
    def refused(err, what):
        return TuningError(f"{err}; that is the {what} at the starting controller: nothing to "
                           "tune from")

    try:
        before = problem.evaluate(problem.theta0)
    except TuningError as err:
        raise refused(err, "cost") from None
    try:
        return before, problem.gradient(theta, gradient)
    except TuningError as err:
        raise refused(err, f"{gradient} gradient") from None


def _tune(problem, max_iter, gradient, tol, progress):
    from scipy.optimize import minimize  # heavy import: scipy

    t0 = time.perf_counter()
    lo, hi = problem.lower, problem.upper
    span = (hi - lo) / BOX  # theta = lo + span z, z in [0, BOX]
    z0 = (problem.theta0 - lo) / span
    theta_start = lo + span * np.clip(z0, 0.0, BOX)  # as fun sees the start
    before, start = _start(problem, theta_start, gradient)
    calls, failed = [0], []
    penalty = FAILURE_PENALTY * max(abs(before.total), 1.0)
    where = f"{problem.training.path}: " if problem.training.path else ""

    def fun(z):
        calls[0] += 1
        theta = lo + span * np.clip(z, 0.0, BOX)
        if np.array_equal(theta, theta_start):
            j, g = start  # computed (and checked) once
        else:
            try:
                j, g = problem.gradient(theta, gradient)
            except TuningError as err:  # a trial point the integrator cannot follow, or
                failed.append(str(err).removeprefix(where))  # its cost not finite: back off
                return penalty, np.zeros(z.size)
        return j, g * span

    history = [{"iteration": 0, "cost": before.total, "theta": problem.theta0.copy()}]
    if progress:
        progress(0, before.total, problem.theta0)

    def callback(intermediate_result):
        theta = lo + span * np.clip(intermediate_result.x, 0.0, BOX)
        history.append({"iteration": len(history), "cost": float(intermediate_result.fun),
                        "theta": theta})
        if progress:
            progress(len(history) - 1, float(intermediate_result.fun), theta)

    sol = minimize(fun, z0, jac=True, method="L-BFGS-B", bounds=[(0.0, BOX)] * z0.size,
                   callback=callback,
                   options={"maxiter": int(max_iter), "ftol": tol, "gtol": tol})
    status = str(sol.message)
    theta = lo + span * np.clip(sol.x, 0.0, BOX)
    try:
        after = problem.evaluate(theta)
    except TuningError as err:
        raise TuningError(f"{err}; that is the optimizer's last point: no result") from None
    if not after.total <= before.total:  # never hand back a worse controller
        theta, after = problem.theta0.copy(), before
    if (np.array_equal(theta, problem.theta0) or np.array_equal(theta, theta_start)) \
            and (failed or not sol.success):  # the start again, not as an optimum
        cause = f"; {len(failed)} trial points failed, the first: {failed[0]}" if failed else ""
        raise TuningError(f"{where}no iteration succeeded: the optimizer ended at the start "
                          f"(L-BFGS-B: {status.lower()}){cause}")
    if failed:
        status += f" ({len(failed)} trial points failed to simulate and were rejected)"
    return TuningResult(
        training=problem.training.name, names=problem.names,
        units=tuple(CONTROLLER.unit(n) for n in problem.names), theta0=problem.theta0.copy(),
        theta=theta, lower=lo.copy(), upper=hi.copy(), before=before, after=after,
        history=history, controller=problem.controller(theta), status=status,
        success=bool(sol.success), iterations=int(sol.nit), evaluations=calls[0],
        gradient_mode=gradient, wall_time_s=time.perf_counter() - t0)
