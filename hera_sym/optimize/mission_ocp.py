"""The mission's optimal-control problem as one NLP (symbolic): direct collocation of the
point-mass model of :mod:`hera_sym.optimize.mission_model`, solved by IPOPT.

Transcription: the time is normalized, tau = t / T in [0, 1] with the mission time T free;
``N`` intervals of equal length, on each a Lagrange polynomial through the interval's start and
three Legendre points (order 6 at the interval ends); the controls are free at each collocation
point. Every variable is scaled (:data:`STATE_SCALE`, :data:`CONTROL_SCALE`, :data:`TIME_SCALE`)
and the collocation defects are divided by the state scales.

What changes from one mission to another is not in the graph: the start and end states, the
range, the time window, the altitude band, the attitude limits and the tanks' reserves are the
bounds of the variables and constraints (numbers given to the solver), and the design
parameters, the objective's weights and its reference are the NLP's parameters, so one solver
serves every mission and its parametric sensitivities are those of the design.

NLP parameters (:data:`NLP_PARAMS`): the plant's design parameters, the weights of the kerosene
burnt [1/kg], the hydrogen burnt [1/kg] and the time [1/s], and the objective's reference value
(the objective is ``(w_ker dm_ker + w_h2 dm_h2 + w_t T) / J_ref``), and the weight of a
smoothness term on the controls (:data:`SMOOTHING`, off by default; its share of the optimum
is reported). Path constraints at every
collocation point (:data:`PATH_CONSTRAINTS`): the trimmed pitching moment, V / V_S, the
calibrated airspeed and Mach number, theta, and with the free split the electric and thermal
powers within their limits.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hera_sym.core.caching import built_once
from hera_sym.core.signals import NamedVector, Signal
from hera_sym.model.plant import PARAMS
from hera_sym.optimize.mission_model import PATH_CONTROLS, PATH_OUTPUTS, PATH_STATES, path_model

DEGREE = 3
STATE_SCALE = PATH_STATES.pack({"V": 100.0, "gamma": 0.1, "h": 1000.0, "x": 1e5,
                                "m_ker": 1000.0, "m_H2": 100.0})
CONTROL_SCALE = PATH_CONTROLS.pack({"alpha": 0.1, "delta_e": 0.1, "delta_T": 1.0, "Phi": 1.0})
TIME_SCALE = 1000.0  # [s]
NLP_PARAMS = NamedVector("P", list(PARAMS) + [
    Signal("w_kerosene", "1/kg", description="weight of the kerosene burnt"),
    Signal("w_hydrogen", "1/kg", description="weight of the hydrogen burnt"),
    Signal("w_time", "1/s", description="weight of the mission time"),
    Signal("J_ref", "-", description="the objective's reference value"),
    Signal("w_smooth", "-", description="weight of the controls' smoothness term"),
])
PATH_CONSTRAINTS = NamedVector("c", [
    Signal("q_dot", "rad/s^2", description="pitch acceleration, = 0 (elevator trims)"),
    Signal("speed_ratio_stall", "-", description="V / V_S"),
    Signal("cas", "m/s", description="calibrated airspeed, <= V_MO"),
    Signal("mach", "-", description="Mach number, <= M_MO"),
    Signal("theta", "rad", description="pitch attitude"),
    Signal("electric_margin", "W", description="P_EM,max - P_EM (free split)"),
    Signal("electric_power", "W", description="P_EM (free split)"),
    Signal("thermal_margin", "W", description="P_TE,max - P_TE,prop (free split)"),
    Signal("thermal_power", "W", description="P_TE,prop (free split)"),
])
SMOOTHING = 0.0  # default w_smooth [-]: off (1e-3 removed the deck split's chattering in the
# idle descent but ended in another local optimum, 0.15 % more fuel, in 111 iterations)
Q_DOT_SCALE = 0.01  # [rad/s^2] per unit of the scaled moment residual
POWER_SCALE = 1e6  # [W]


class MissionNLP:
    """The collocation NLP of ``N`` intervals, built once per aircraft, envelope, ``N`` and
    split mode (:func:`mission_nlp`).

    Attributes
    ----------
    solver : casadi nlpsol (IPOPT)
    layout : dict name -> (slice of the decision vector, shape): ``T``, ``Z`` (states at the
        interval ends, 6 x (N+1)), ``Zc`` (states at the collocation points, 6 x 3N), ``U``
        (controls at the collocation points, nu x 3N); all scaled
    nu : controls (3 with the deck's split, 4 with the free split)
    tau : (3N,) normalized times of the collocation points; ``tau_nodes`` (N+1,)
    model : the :func:`~hera_sym.optimize.mission_model.path_model` function
    objective_parts : ``(w) -> [dm_ker, dm_h2, T]`` (unscaled, kg, kg, s)
    path_values : ``(w, P) -> constraints (9 x 3N)`` in SI (PATH_CONSTRAINTS order)
    """

    def __init__(self, ac, envelope, intervals, free_split, ipopt=None):
        n = self.N = intervals
        self.free_split = free_split
        self.nu = nu = len(PATH_CONTROLS) if free_split else len(PATH_CONTROLS) - 1
        self.model = path_model(ac, envelope, free_split)
        nz, m = len(PATH_STATES), DEGREE * n
        tau_c = ca.collocation_points(DEGREE, "legendre")
        pts = [0.0] + list(tau_c)
        c_mat, d_vec = np.zeros((DEGREE + 1, DEGREE + 1)), np.zeros(DEGREE + 1)
        for j in range(DEGREE + 1):  # Lagrange basis: derivatives at the points, end values
            basis = np.poly1d([1.0])
            for r in range(DEGREE + 1):
                if r != j:
                    basis *= np.poly1d([1.0, -pts[r]]) / (pts[j] - pts[r])
            d_vec[j] = basis(1.0)
            der = np.polyder(basis)
            for r in range(DEGREE + 1):
                c_mat[j, r] = der(pts[r])
        self.tau_nodes = np.linspace(0.0, 1.0, n + 1)
        self.tau = np.concatenate([(k + np.array(tau_c)) / n for k in range(n)])
        sizes = {"T": (1, 1), "Z": (nz, n + 1), "Zc": (nz, m), "U": (nu, m)}
        self.layout, start = {}, 0
        for name, shape in sizes.items():
            self.layout[name] = (slice(start, start + shape[0] * shape[1]), shape)
            start += shape[0] * shape[1]
        self.size = start
        w = ca.MX.sym("w", start)
        par = ca.MX.sym("P", len(NLP_PARAMS))
        pv = NLP_PARAMS.unpack(par)
        p = PARAMS.vertcat({k: pv[k] for k in PARAMS.names})
        parts = {k: ca.reshape(w[s], *shape) for k, (s, shape) in self.layout.items()}
        sz, su = ca.DM(STATE_SCALE), ca.DM(CONTROL_SCALE[:nu])
        T = parts["T"] * TIME_SCALE
        Z = parts["Z"] * ca.repmat(sz, 1, n + 1)
        Zc = parts["Zc"] * ca.repmat(sz, 1, m)
        U = parts["U"] * ca.repmat(su, 1, m)
        Uf = U if free_split else ca.vertcat(U, ca.MX.zeros(1, m))
        zdot, wout = self.model.map(m)(Zc, Uf, ca.repmat(p, 1, m))
        defects, continuity = [], []
        for k in range(n):
            cols = [Z[:, k]] + [Zc[:, DEGREE * k + j] for j in range(DEGREE)]
            for j in range(1, DEGREE + 1):
                slope = sum(c_mat[r, j] * cols[r] for r in range(DEGREE + 1))
                defects.append((slope - T / n * zdot[:, DEGREE * k + j - 1]) / sz)
            end = sum(d_vec[r] * cols[r] for r in range(DEGREE + 1))
            continuity.append((Z[:, k + 1] - end) / sz)
        wo = {s.name: wout[i, :] for i, s in enumerate(PATH_OUTPUTS)}
        zc = {s.name: Zc[i, :] for i, s in enumerate(PATH_STATES)}
        paths = PATH_CONSTRAINTS.vertcat({
            "q_dot": wo["q_dot"] / Q_DOT_SCALE, "speed_ratio_stall": zc["V"] / wo["V_S"],
            "cas": wo["cas"] / 100.0, "mach": wo["mach"], "theta": wo["theta"],
            "electric_margin": (wo["P_EM_max"] - wo["P_EM"]) / POWER_SCALE,
            "electric_power": wo["P_EM"] / POWER_SCALE,
            "thermal_margin": (wo["P_TE_max"] - wo["P_TE_prop"]) / POWER_SCALE,
            "thermal_power": wo["P_TE_prop"] / POWER_SCALE})
        self.n_path = len(PATH_CONSTRAINTS) if free_split else 5
        paths = paths[: self.n_path, :]
        g = ca.vertcat(ca.vertcat(*defects), ca.vertcat(*continuity), ca.vec(paths))
        self.n_dynamics = nz * (DEGREE + 1) * n
        d_ker = Z[PATH_STATES.index("m_ker"), 0] - Z[PATH_STATES.index("m_ker"), n]
        d_h2 = Z[PATH_STATES.index("m_H2"), 0] - Z[PATH_STATES.index("m_H2"), n]
        f_plain = (pv["w_kerosene"] * d_ker + pv["w_hydrogen"] * d_h2
                   + pv["w_time"] * T) / pv["J_ref"]
        # the controls' smoothness: the squared differences of the scaled controls between
        # neighbouring collocation points, per point (a fuel-optimal descent at idle is a
        # singular arc: without it the controls chatter between the points)
        dU = parts["U"][:, 1:] - parts["U"][:, :-1]
        smooth = ca.sumsqr(dU) / m
        f = f_plain + pv["w_smooth"] * smooth
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.tol": 1e-8, "ipopt.max_iter": 1000, "ipopt.mu_strategy": "adaptive"}
        opts.update(ipopt or {})
        self.solver = ca.nlpsol("mission", "ipopt", {"x": w, "p": par, "f": f, "g": g}, opts)
        self.objective_parts = ca.Function("objective_parts", [w], [ca.vertcat(d_ker, d_h2, T)])
        self.path_values = ca.Function("path_values", [w, par], [paths])
        self.trajectory = ca.Function("trajectory", [w, par], [T, Z, Zc, U, wout])
        self.objective_function = ca.Function("objective", [w, par], [f])
        self.smoothness = ca.Function("smoothness", [w, par], [pv["w_smooth"] * smooth])
        self.constraint_function = ca.Function("constraints", [w, par], [g])

    def part(self, w, name):
        """The unscaled block ``name`` of the decision vector ``w``."""
        s, shape = self.layout[name]
        block = np.reshape(np.asarray(w, float).ravel()[s], shape, order="F")
        scale = {"T": np.array([[TIME_SCALE]]), "Z": STATE_SCALE[:, None],
                 "Zc": STATE_SCALE[:, None], "U": CONTROL_SCALE[: self.nu, None]}[name]
        return block * scale

    def pack(self, T, Z, Zc, U):
        """The scaled decision vector of unscaled blocks."""
        w = np.zeros(self.size)
        for name, block, scale in (("T", np.atleast_2d(T), np.array([[TIME_SCALE]])),
                                   ("Z", Z, STATE_SCALE[:, None]),
                                   ("Zc", Zc, STATE_SCALE[:, None]),
                                   ("U", U, CONTROL_SCALE[: self.nu, None])):
            s, _ = self.layout[name]
            w[s] = (np.asarray(block, float) / scale).ravel(order="F")
        return w


@built_once
def mission_nlp(ac, envelope, intervals, free_split):
    """The :class:`MissionNLP` (built once per arguments)."""
    return MissionNLP(ac, envelope, intervals, free_split)
