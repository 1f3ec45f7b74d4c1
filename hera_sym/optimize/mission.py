"""Optimal missions (numeric driver of :mod:`hera_sym.optimize.mission_ocp`): the bounds of a
mission, the warm start from the TECS-flown profile, the IPOPT solve, the figures of the
optimum and their sensitivities to the design.

The baseline is the mission's TECS-flown scenario (the shipped ``mission``, Table 2) with the
deck's power split: its trajectory warm-starts the free split's solve (the deck split's starts
from the free split's optimum, :func:`warm_start_from`) and, for a mission it flies
(:func:`baseline_difference`), its fuel is the comparison the report makes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from hera_sym.analysis.envelope import ceilings, operating_speed_limit
from hera_sym.control.closed_loop import closed_loop
from hera_sym.core.errors import HeraError
from hera_sym.core.interrupts import raise_pending
from hera_sym.core.units import DEG
from hera_sym.model.plant import PARAMS
from hera_sym.optimize.mission_model import PATH_CONTROLS, PATH_OUTPUTS, PATH_STATES
from hera_sym.optimize.mission_ocp import (
    NLP_PARAMS,
    PATH_CONSTRAINTS,
    SMOOTHING,
    STATE_SCALE,
    mission_nlp,
)
from hera_sym.sim.scenarios import Scenario, load_scenario, schedule_phases
from hera_sym.sim.simulator import simulator

ALPHA_RANGE = (-5.0 * DEG, 15.0 * DEG)  # [rad], inside the aerodynamic tables' data
SPEED_RANGE = (40.0, 250.0)  # [m/s]
BASELINE_SCENARIO = "mission"  # the TECS-flown Table 2 profile
# how closely a mission must match the baseline's flight to be compared with it: its start
# and end altitudes [m] and speeds [m/s], fuel loads [kg], range [-, relative: the TECS flies
# 444.97 km of the 445 km profile] and its time window holding the flight's duration [s]
BASELINE_MATCH = {"altitude_m": 1.0, "speed_mps": 0.1, "fuel_kg": 0.1, "range": 1e-3,
                  "time_s": 1.0}
# parameters whose sensitivities the report gives: the design (PARAMS names) and the
# objective's weights (d objective / d weight is the mass burnt or the time, by the envelope
# theorem: a check of the multipliers)
DESIGN = PARAMS.names
WEIGHTS = ("w_kerosene", "w_hydrogen", "w_time")
# d objective / d the start's fuel load [objective unit per kg], from the bounds' multipliers
FUEL_LOADS = {"kerosene_kg": "m_ker", "hydrogen_kg": "m_H2"}


class MissionError(HeraError):
    """A mission that cannot be flown (the message names the constraint that binds)."""


@dataclass
class MissionSolution:
    """An optimal mission.

    Attributes
    ----------
    split : ``"deck"`` or ``"free"``
    status : IPOPT's return status; ``success`` True when it solved
    iterations, solve_time_s
    objective : the objective's value in its unit (kg, J, currency or s)
    t : (N+1,) times of the interval ends [s]; ``z`` (6, N+1) :data:`PATH_STATES` there
    tc : (3N,) times of the collocation points [s]; ``zc`` (6, 3N), ``v`` (nu, 3N)
        :data:`PATH_CONTROLS`, ``w`` dict name -> (3N,) :data:`PATH_OUTPUTS` there
    fuel_kerosene_kg, fuel_h2_kg, co2_kg, time_s, range_km, cruise_altitude_m,
    min_speed_ratio_stall
    sensitivities : d objective / d design parameter (per unit of each PARAMS entry),
        d objective / d weight of :data:`WEIGHTS` (the objective's unit per unit weight) and
        d objective / d the start's fuel load (:data:`FUEL_LOADS`: per kg of kerosene, of
        hydrogen, the other load held)
    smoothing_share : the smoothness term's share of the NLP's objective at the optimum [-]
    x : the scaled NLP solution (a warm start)
    """

    split: str
    status: str
    success: bool
    iterations: int
    solve_time_s: float
    objective: float
    t: np.ndarray
    z: np.ndarray
    tc: np.ndarray
    zc: np.ndarray
    v: np.ndarray
    w: dict
    fuel_kerosene_kg: float
    fuel_h2_kg: float
    co2_kg: float
    time_s: float
    range_km: float
    cruise_altitude_m: float
    min_speed_ratio_stall: float
    sensitivities: dict = field(default_factory=dict)
    x: np.ndarray = None
    smoothing_share: float = 0.0
    lam_g: np.ndarray = None
    lam_x: np.ndarray = None

    def state(self, name):
        """A path state at the interval ends (:data:`PATH_STATES` name)."""
        return self.z[PATH_STATES.index(name)]

    def figures(self):
        """The summary's figures of this solution (SI; masses in kg)."""
        return {"status": self.status, "iterations": self.iterations,
                "solve_time_s": self.solve_time_s, "objective": self.objective,
                "fuel_kerosene_kg": self.fuel_kerosene_kg, "fuel_h2_kg": self.fuel_h2_kg,
                "co2_kg": self.co2_kg, "time_s": self.time_s, "range_km": self.range_km,
                "cruise_altitude_m": self.cruise_altitude_m,
                "min_speed_ratio_stall": self.min_speed_ratio_stall,
                "smoothing_share": self.smoothing_share}


def objective_weights(mission, objective=None):
    """``(w_kerosene [1/kg], w_hydrogen [1/kg], w_time [1/s])`` of the objective (the
    objective's unit per kg and per s)."""
    obj = mission.objective if objective is None else objective
    fu = mission.fuels
    if obj.startswith("ci:"):
        return 1.0, 1.0, float(obj[3:]) / 60.0
    return {"fuel": (1.0, 1.0, 0.0), "kerosene": (1.0, 0.0, 0.0),
            "energy": (fu["kerosene_lhv_j_per_kg"], fu["hydrogen_lhv_j_per_kg"], 0.0),
            "co2": (fu["co2_per_kerosene"], 0.0, 0.0),
            "cost": (fu["kerosene_price_per_kg"], fu["hydrogen_price_per_kg"], 0.0),
            "time": (0.0, 0.0, 1.0)}[obj]


def objective_value(mission, d_ker, d_h2, t, objective=None):
    """The objective [its unit] of a flight that burns ``d_ker``, ``d_h2`` [kg] in ``t`` [s]."""
    wk, wh, wt = objective_weights(mission, objective)
    return wk * d_ker + wh * d_h2 + wt * t


def nlp_parameters(mission, p, j_ref, smoothing=SMOOTHING):
    """The NLP's parameter vector (:data:`NLP_PARAMS`)."""
    wk, wh, wt = objective_weights(mission)
    vals = dict(zip(PARAMS.names, np.asarray(p, float), strict=True))
    vals.update(w_kerosene=wk, w_hydrogen=wh, w_time=wt, J_ref=j_ref, w_smooth=smoothing)
    return NLP_PARAMS.pack(vals)


def bounds(nlp, ac, mission):
    """``(lbx, ubx, lbg, ubg)`` of ``mission`` for ``nlp`` (scaled as its variables)."""
    n, m, nu = nlp.N, 3 * nlp.N, nlp.nu
    pth, st, en = mission.path, mission.start, mission.end
    h_top = pth["altitude_max_m"]
    if math.isfinite(pth["cruise_altitude_m"]):
        h_top = min(h_top, pth["cruise_altitude_m"])
    lo = PATH_STATES.pack({"V": SPEED_RANGE[0], "gamma": pth["gamma_min"],
                           "h": pth["altitude_min_m"], "x": 0.0,
                           "m_ker": pth["kerosene_reserve_kg"],
                           "m_H2": pth["hydrogen_reserve_kg"]})
    hi = PATH_STATES.pack({"V": SPEED_RANGE[1], "gamma": pth["gamma_max"], "h": h_top,
                           "x": mission.range_m, "m_ker": st["kerosene_kg"],
                           "m_H2": st["hydrogen_kg"]})
    z_lo, z_hi = np.repeat(lo[:, None], n + 1, 1), np.repeat(hi[:, None], n + 1, 1)
    first = PATH_STATES.pack({"V": st["speed_mps"], "gamma": 0.0, "h": st["altitude_m"],
                              "x": 0.0, "m_ker": st["kerosene_kg"], "m_H2": st["hydrogen_kg"]})
    z_lo[:, 0] = z_hi[:, 0] = first
    last = {"V": en["speed_mps"], "gamma": 0.0, "h": en["altitude_m"], "x": mission.range_m}
    for k, val in last.items():
        z_lo[PATH_STATES.index(k), n] = z_hi[PATH_STATES.index(k), n] = val
    _, _, de_min, de_max = ac.operating_limits()
    u_lo = PATH_CONTROLS.pack({"alpha": ALPHA_RANGE[0], "delta_e": de_min, "delta_T": 0.0,
                               "Phi": 0.0})[:nu]
    u_hi = PATH_CONTROLS.pack({"alpha": ALPHA_RANGE[1], "delta_e": de_max, "delta_T": 1.0,
                               "Phi": 1.0})[:nu]
    zc_lo, zc_hi = np.repeat(lo[:, None], m, 1), np.repeat(hi[:, None], m, 1)
    lbx = nlp.pack(mission.time_min_s, z_lo, zc_lo, np.repeat(u_lo[:, None], m, 1))
    ubx = nlp.pack(mission.time_max_s, z_hi, zc_hi, np.repeat(u_hi[:, None], m, 1))
    vmo, mmo, _, _ = ac.operating_limits()
    c_lo = PATH_CONSTRAINTS.pack({"q_dot": 0.0, "speed_ratio_stall": pth["speed_ratio_stall_min"],
                                  "cas": -np.inf, "mach": -np.inf, "theta": pth["theta_min"],
                                  "electric_margin": 0.0, "electric_power": 0.0,
                                  "thermal_margin": 0.0, "thermal_power": 0.0})
    c_hi = PATH_CONSTRAINTS.pack({"q_dot": 0.0, "speed_ratio_stall": np.inf, "cas": vmo / 100.0,
                                  "mach": mmo, "theta": pth["theta_max"],
                                  "electric_margin": np.inf, "electric_power": np.inf,
                                  "thermal_margin": np.inf, "thermal_power": np.inf})
    c_lo, c_hi = c_lo[: nlp.n_path], c_hi[: nlp.n_path]
    lbg = np.concatenate([np.zeros(nlp.n_dynamics), np.tile(c_lo, m)])
    ubg = np.concatenate([np.zeros(nlp.n_dynamics), np.tile(c_hi, m)])
    return lbx, ubx, lbg, ubg


def fly_baseline(ac, envelope_folder=None, gains_folder=None, scenario=BASELINE_SCENARIO,
                 p=None):
    """The TECS-flown baseline (a :class:`~hera_sym.sim.simulator.SimulationResult`) of the
    design parameters ``p`` (default: the dataset's)."""
    sim = simulator(ac, envelope_folder, gains_folder)
    res = sim.run(load_scenario(scenario), None, p)
    if res.error:
        raise MissionError(f"the baseline scenario '{scenario}' did not fly: {res.error}")
    return res


def baseline_difference(mission, run):
    """Why ``mission`` is not the flight of the baseline ``run`` (:func:`fly_baseline`), as
    text naming the first difference, or None when it is: the same start and end altitudes
    and speeds, fuel loads and range, and a time window that holds the flight's duration
    (tolerances :data:`BASELINE_MATCH`). Only such a mission is compared with the baseline."""
    tol, y, st, en = BASELINE_MATCH, run.y, mission.start, mission.end
    x = run.state("x_E")
    flown = ((st, "start", "altitude_m", y["h"][0], "m", tol["altitude_m"]),
             (st, "start", "speed_mps", y["V"][0], "m/s", tol["speed_mps"]),
             (st, "start", "kerosene_kg", y["fuel_kerosene"][0], "kg", tol["fuel_kg"]),
             (st, "start", "hydrogen_kg", y["fuel_h2"][0], "kg", tol["fuel_kg"]),
             (en, "end", "altitude_m", y["h"][-1], "m", tol["altitude_m"]),
             (en, "end", "speed_mps", y["V"][-1], "m/s", tol["speed_mps"]))
    for table, section, key, value, unit, within in flown:
        if abs(table[key] - float(value)) > within:
            return (f"[{section}] {key} {table[key]:g} {unit}, the baseline's "
                    f"{float(value):.4g} {unit}")
    flown_m = float(x[-1] - x[0])
    if abs(mission.range_m - flown_m) > tol["range"] * flown_m:
        return (f"[route] range_km {mission.range_m / 1e3:g} km, the baseline's "
                f"{flown_m / 1e3:.1f} km")
    duration = float(run.t[-1] - run.t[0])
    if not (mission.time_min_s - tol["time_s"] <= duration
            <= mission.time_max_s + tol["time_s"]):
        return (f"[route] time window {mission.time_min_s:g}-{mission.time_max_s:g} s, "
                f"without the baseline's {duration:.0f} s")
    return None


def warm_start(nlp, run, duration=None):
    """The scaled NLP variables sampled from a flown run (the TECS-flown baseline): its
    states and its actuator positions at the collocation times of its own duration (or
    ``duration`` [s])."""
    t_end = run.t[-1] if duration is None else duration
    t_nodes, t_col = nlp.tau_nodes * t_end, nlp.tau * t_end
    y = run.y
    series = {"V": y["V"], "gamma": y["gamma"], "h": y["h"], "x": run.state("x_E"),
              "m_ker": y["fuel_kerosene"], "m_H2": y["fuel_h2"]}
    z = np.array([np.interp(t_nodes, run.t, series[s]) for s in PATH_STATES.names])
    zc = np.array([np.interp(t_col, run.t, series[s]) for s in PATH_STATES.names])
    ctrl = {"alpha": y["alpha"], "delta_e": run.state("delta_e"),
            "delta_T": run.state("delta_T"), "Phi": y["Phi"]}
    v = np.array([np.interp(t_col, run.t, ctrl[s]) for s in PATH_CONTROLS.names[: nlp.nu]])
    return nlp.pack(t_end, z, zc, v)


def warm_start_from(nlp, solution):
    """The scaled variables of ``nlp`` from another solution of the same mission (e.g. the
    deck split's NLP from the free split's optimum: its Phi dropped)."""
    u = solution.v[: nlp.nu] if solution.v.shape[0] >= nlp.nu else np.vstack(
        [solution.v, solution.w["Phi"][None, :]])
    return nlp.pack(solution.time_s, solution.z, solution.zc, u)


def solve(ac, mission, free_split=False, p=None, x0=None, run=None, envelope_folder=None,
          gains_folder=None, j_ref=None, smoothing=SMOOTHING):
    """The optimal mission (a :class:`MissionSolution`).

    ``p``: design parameters (default the aircraft's); ``x0``: a scaled warm start (a previous
    solution's ``x``, or :func:`warm_start_from` another split's), else ``run`` (a flown
    baseline, flown here when None) sampled;
    ``j_ref``: the objective's scale (default: the baseline's objective value). Raises
    :class:`MissionError` naming the binding constraint when IPOPT finds no feasible path.
    """
    p = ac.p_default if p is None else np.asarray(p, float)
    _check_reachable(ac, mission, p)
    cl = closed_loop(ac, envelope_folder, gains_folder)
    nlp = mission_nlp(ac, cl.envelope, mission.intervals, free_split)
    if x0 is None or j_ref is None:
        run = fly_baseline(ac, envelope_folder, gains_folder, p=p) if run is None else run
        x0 = warm_start(nlp, run) if x0 is None else x0
        if j_ref is None:
            s = run.summary()
            j_ref = objective_value(mission, s["fuel_kerosene_kg"], s["fuel_h2_kg"],
                                    s["duration_s"])
    j_ref = float(j_ref) if j_ref and math.isfinite(j_ref) and j_ref > 0 else 1.0
    lbx, ubx, lbg, ubg = bounds(nlp, ac, mission)
    x0 = np.clip(np.asarray(x0, float), lbx, ubx)
    par = nlp_parameters(mission, p, j_ref, smoothing)
    t0 = time.perf_counter()
    sol = nlp.solver(x0=x0, p=par, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    wall = time.perf_counter() - t0
    raise_pending()  # an interrupt IPOPT turned into a stop is the interrupt, not infeasibility
    stats = nlp.solver.stats()
    x = np.array(sol["x"]).ravel()
    if not stats["success"]:
        raise MissionError(infeasibility(nlp, ac, mission, x, par, lbx, ubx, lbg, ubg,
                                         stats["return_status"]))
    return _solution(nlp, mission, x, sol, par, j_ref, stats, wall)


def fuel_load_problem(ac, p, kerosene_kg, hydrogen_kg):
    """Why the design ``p`` cannot start with this fuel load [kg], or None: ``(key, text)``,
    ``key`` the mission file's ``[start]`` key(s) it comes from and ``text`` what is wrong: a
    load above its tank (:meth:`~hera_sym.model.plant.Aircraft.over_capacity`) or a start mass
    (the zero-fuel mass and the fuel) above the MTOM."""
    over = ac.over_capacity(kerosene_kg, hydrogen_kg)
    if over:
        fuel, load, cap = over
        return f"{fuel}_kg", f"{load:.0f} kg of {fuel} is more than the tank holds ({cap:g} kg)"
    mass = float(PARAMS.unpack(p)["zero_fuel_mass"]) + kerosene_kg + hydrogen_kg
    if mass > ac.mtom * (1 + 1e-12):
        return "kerosene_kg, hydrogen_kg", (f"the start mass {mass:.0f} kg (zero-fuel mass and "
                                            f"fuel) is above the MTOM {ac.mtom:g} kg")
    return None


def check_fuel_load(ac, mission, p=None):
    """Refuse with a one-line :class:`MissionError` naming the mission file and its
    ``[start]`` key a fuel load the design ``p`` (default the aircraft's) cannot start with
    (:func:`fuel_load_problem`). ``hera-sym optimize`` checks it before any flight or solve
    (:func:`solve` does not: an optimizer's iterate may pass over the MTOM on its way)."""
    p = ac.p_default if p is None else p
    problem = fuel_load_problem(ac, p, mission.start["kerosene_kg"],
                                mission.start["hydrogen_kg"])
    if problem:
        raise MissionError(f"{mission.source or mission.name}: [start] {problem[0]}: "
                           f"{problem[1]}")


def _check_reachable(ac, mission, p):
    """Refuse, before any solve, with a one-line :class:`MissionError`: a range the operating
    limits cannot cover in the time window, and a fixed cruise altitude above the service
    ceiling at the start mass."""
    cruise = mission.path["cruise_altitude_m"]
    if math.isfinite(cruise):
        mass = (float(PARAMS.unpack(p)["zero_fuel_mass"]) + mission.start["kerosene_kg"]
                + mission.start["hydrogen_kg"])
        service = ceilings(ac, mass, p)[0].value
        if cruise > service:
            raise MissionError(f"{mission.source or mission.name}: [path] cruise_altitude_m "
                               f"{cruise:.0f} m is above the service ceiling {service:.0f} m "
                               f"at the start mass {mass:.0f} kg")
    top = mission.path["altitude_max_m"]
    fastest = max(operating_speed_limit(ac, h) for h in np.linspace(
        mission.path["altitude_min_m"], top, 25))
    needed = mission.range_m / mission.time_max_s
    if needed > fastest:
        raise MissionError(f"{mission.source or mission.name}: the range "
                           f"{mission.range_m / 1e3:.0f} km in at most {mission.time_max_s:.0f}"
                           f" s needs a mean speed of {needed:.1f} m/s, above the operating "
                           f"limits V_MO/M_MO ({fastest:.1f} m/s at most in the altitude band)")


def _solution(nlp, mission, x, sol, par, j_ref, stats, wall):
    T, Z, Zc, U, W = (np.array(a) for a in nlp.trajectory(x, par))
    T = float(T.ravel()[0])
    d_ker, d_h2 = Z[4, 0] - Z[4, -1], Z[5, 0] - Z[5, -1]
    w = {s.name: W[i] for i, s in enumerate(PATH_OUTPUTS)}
    lam_p = np.array(sol["lam_p"]).ravel()
    # lam_p = d(f + lam_g' g)/dp at the solution: the objective's sensitivity to a parameter
    # (the constraints held), in the objective's unit after J_ref
    sens = {n: -float(lam_p[NLP_PARAMS.index(n)]) * j_ref for n in DESIGN + WEIGHTS}
    sens.update(fuel_load_sensitivities(nlp, np.array(sol["lam_x"]).ravel(), j_ref))
    ratio = Zc[0] / w["V_S"]
    smooth_share = float(nlp.smoothness(x, par)) / float(nlp.objective_function(x, par))
    return MissionSolution(
        split="free" if nlp.free_split else "deck", status=stats["return_status"],
        success=bool(stats["success"]), iterations=int(stats["iter_count"]),
        solve_time_s=wall, objective=objective_value(mission, d_ker, d_h2, T),
        t=nlp.tau_nodes * T, z=Z, tc=nlp.tau * T, zc=Zc, v=U, w=w,
        fuel_kerosene_kg=float(d_ker), fuel_h2_kg=float(d_h2),
        co2_kg=float(mission.fuels["co2_per_kerosene"] * d_ker), time_s=T,
        range_km=float(Z[3, -1] / 1e3), cruise_altitude_m=float(np.max(Zc[2])),
        min_speed_ratio_stall=float(np.min(ratio)), sensitivities=sens, x=x,
        smoothing_share=smooth_share,
        lam_g=np.array(sol["lam_g"]).ravel(), lam_x=np.array(sol["lam_x"]).ravel())


def fuel_load_sensitivities(nlp, lam_x, j_ref):
    """d objective / d the start's kerosene and hydrogen loads [objective unit per kg]
    (:data:`FUEL_LOADS`). A load enters the NLP as bounds: the fixed start state and the upper
    bound of that fuel at every later point (:func:`bounds`); each bound's multiplier is minus
    the optimum's derivative with respect to it (IPOPT's ``lam_x``: positive on an active upper
    bound), in the scaled variables. The later points' multipliers count only where the upper
    bound is the active one (a negative multiplier there belongs to the reserve)."""
    n, m = nlp.N, 3 * nlp.N
    out = {}
    for key, state in FUEL_LOADS.items():
        row = PATH_STATES.index(state)
        z, zc = np.zeros((len(PATH_STATES), n + 1)), np.zeros((len(PATH_STATES), m))
        z[row, 0] = 1.0
        first = np.flatnonzero(nlp.pack(0.0, z, zc, np.zeros((nlp.nu, m))))
        z[row, :] = 1.0
        zc[row, :] = 1.0
        later = np.setdiff1d(np.flatnonzero(nlp.pack(0.0, z, zc, np.zeros((nlp.nu, m)))),
                             first)
        lam = lam_x[first].sum() + np.clip(lam_x[later], 0.0, None).sum()
        out[key] = -float(lam) * j_ref / float(STATE_SCALE[row])
    return out


def infeasibility(nlp, ac, mission, x, par, lbx, ubx, lbg, ubg, status):
    """One line naming the constraint that binds worst at IPOPT's last point."""
    g = np.array(nlp.constraint_function(x, par)).ravel()
    viol = np.maximum(lbg - g, 0.0) + np.maximum(g - ubg, 0.0)
    nd = nlp.n_dynamics
    where = f"{mission.source or mission.name}: no feasible path ({status})"
    if viol[nd:].size and np.max(viol[nd:]) > 1e-6 and np.max(viol[nd:]) >= np.max(viol[:nd]):
        k = int(np.argmax(viol[nd:]))
        name = PATH_CONSTRAINTS.names[k % nlp.n_path]
        t = nlp.tau[k // nlp.n_path] * float(nlp.part(x, "T")[0, 0])
        return f"{where}: the path constraint '{name}' binds at t = {t:.0f} s"
    d_ker = float(nlp.part(x, "Z")[4, 0] - nlp.part(x, "Z")[4, -1])
    if np.any(np.isclose(nlp.part(x, "Z")[4:, -1],
                         [mission.path["kerosene_reserve_kg"],
                          mission.path["hydrogen_reserve_kg"]], atol=1.0)):
        return (f"{where}: the range {mission.range_m / 1e3:.0f} km cannot be flown with the "
                f"fuel on board ({mission.start['kerosene_kg']:.0f} kg kerosene, "
                f"{mission.start['hydrogen_kg']:.0f} kg hydrogen; {d_ker:.0f} kg kerosene "
                "burnt at the solver's last point)")
    return (f"{where}: the dynamics cannot join the start and end states over "
            f"{mission.range_m / 1e3:.0f} km within {mission.time_min_s:.0f}-"
            f"{mission.time_max_s:.0f} s")


def path_series(solution):
    """``(t [s], h [m], V [m/s], Phi [-] or None)`` of the optimum at the interval ends and
    collocation points, in time order; Phi (the free split's, interpolated to the interval
    ends) is None for the deck's split."""
    t = np.concatenate([solution.t, solution.tc])
    order = np.argsort(t, kind="stable")
    h = np.concatenate([solution.state("h"), solution.zc[PATH_STATES.index("h")]])[order]
    v = np.concatenate([solution.state("V"), solution.zc[PATH_STATES.index("V")]])[order]
    phi = None
    if solution.split == "free":
        col = solution.w["Phi"]
        phi = np.concatenate([np.interp(solution.t, solution.tc, col), col])[order]
    return t[order], h, v, phi


def schedule_series(solution, duration):
    """:func:`path_series` with the end state held until ``duration`` [s]."""
    t, h, v, phi = path_series(solution)
    return (np.append(t, duration), np.append(h, h[-1]), np.append(v, v[-1]),
            None if phi is None else np.append(phi, phi[-1]))


HOLD_S = 600.0  # [s] the closed-loop flight's time after the optimum's end (the TECS lags)


def optimum_scenario(mission, solution, output_step_s=1.0, hold_s=HOLD_S):
    """The optimum as a scenario the simulator flies: the mission's start and fuel load, the
    optimum's h(t) and V(t) as its setpoint schedule
    (:func:`hera_sym.sim.scenarios.schedule_phases`), then its end state held ``hold_s``
    longer (the TECS lags the schedule: the comparison is made where the range is flown)."""
    duration = output_step_s * math.floor((solution.time_s + hold_s) / output_step_s + 1e-9)
    t, h, v, phi = schedule_series(solution, duration)
    st = mission.start
    return Scenario(name=f"{mission.name}-optimum-{solution.split}",
                    description=f"the {solution.split}-split optimum of mission "
                                f"'{mission.name}' as h_c(t), V_c(t)"
                                + (", Phi_c(t)" if solution.split == "free" else "")
                                + f"; its end state held {hold_s:.0f} s",
                    path=None, duration_s=duration, output_step_s=output_step_s,
                    speed_mps=st["speed_mps"], altitude_m=st["altitude_m"], mass_kg=None,
                    phases=schedule_phases(t, h, v, duration, output_step_s, phi),
                    kerosene_kg=st["kerosene_kg"], hydrogen_kg=st["hydrogen_kg"],
                    schedule=True)


def fly_optimum(ac, mission, solution, envelope_folder=None, gains_folder=None, p=None, c=None):
    """The optimum flown by the TECS in closed loop (the free split's optimum with its split as
    the power plant's supervisory command): the run and its figures up
    to where it has flown the mission's range (fuel, time, the state there) beside the
    optimum's (``difference_pct`` of the fuel mass). ``p``, ``c``: the design and controller
    parameters (defaults: the dataset's)."""
    run = simulator(ac, envelope_folder, gains_folder).run(optimum_scenario(mission, solution),
                                                           c, p)
    y, x = run.y, run.state("x_E") - run.state("x_E")[0]
    if run.error or x[-1] < mission.range_m:
        raise MissionError(f"the TECS did not fly the optimum's {mission.range_m / 1e3:.0f} km "
                           f"({x[-1] / 1e3:.1f} km flown{': ' + run.error if run.error else ''})")
    k = int(np.searchsorted(x, mission.range_m))  # the first output point past the range
    at = {n: float(np.interp(mission.range_m, x[k - 1:k + 1], y[n][k - 1:k + 1]))
          for n in ("fuel_kerosene", "fuel_h2", "h", "V")}
    t_range = float(np.interp(mission.range_m, x[k - 1:k + 1], run.t[k - 1:k + 1]))
    d_ker = float(y["fuel_kerosene"][0]) - at["fuel_kerosene"]
    d_h2 = float(y["fuel_h2"][0]) - at["fuel_h2"]
    fuel_ol = solution.fuel_kerosene_kg + solution.fuel_h2_kg
    upto = slice(0, k + 1)
    return run, {
        "fuel_kerosene_kg": d_ker, "fuel_h2_kg": d_h2, "range_km": mission.range_m / 1e3,
        "time_s": t_range,
        "min_speed_ratio_stall": float(np.min(y["speed_ratio_stall"][upto])),
        "difference_pct": 100.0 * (d_ker + d_h2 - fuel_ol) / fuel_ol,
        "max_theta_deg": float(np.max(y["theta"][upto])) / DEG,
        "min_theta_deg": float(np.min(y["theta"][upto])) / DEG,
        "max_gamma_deg": float(np.max(y["gamma"][upto])) / DEG,
        "min_gamma_deg": float(np.min(y["gamma"][upto])) / DEG,
        "max_altitude_error_m": float(np.max(np.abs(y["h"] - run.setpoint("h_c"))[upto])),
        "final_altitude_m": at["h"], "final_speed_mps": at["V"],
        "within_limits": _within_limits(mission, y, upto), "error": None}


def _within_limits(mission, y, upto):
    """Whether the closed-loop flight kept the mission's path limits up to the range: θ and γ
    within their bands, V/V_S at or above the margin, and the thrust between its idle and
    full-throttle values (to 0.1 % of the full-throttle thrust)."""
    pth = mission.path
    theta, gamma = y["theta"][upto], y["gamma"][upto]
    slack = 1e-3 * y["T_max"][upto]
    return {
        "theta": bool(np.all((theta >= pth["theta_min"]) & (theta <= pth["theta_max"]))),
        "gamma": bool(np.all((gamma >= pth["gamma_min"]) & (gamma <= pth["gamma_max"]))),
        "speed_ratio_stall": bool(np.all(y["speed_ratio_stall"][upto]
                                         >= pth["speed_ratio_stall_min"])),
        "thrust": bool(np.all((y["thrust"][upto] >= y["T_idle"][upto] - slack)
                              & (y["thrust"][upto] <= y["T_max"][upto] + slack)))}
