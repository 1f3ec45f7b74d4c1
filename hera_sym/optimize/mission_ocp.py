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
    point : the nonlinear terms of one collocation point (:func:`_point_terms`)
    hessian : the Lagrangian's Hessian IPOPT is given (:meth:`_lagrangian_hessian`)
    trajectory : ``(w, P) -> (T, Z, Zc, U, outputs)`` unscaled (s; PATH_STATES,
        PATH_CONTROLS, PATH_OUTPUTS units)
    objective_function, smoothness, constraint_function : ``(w, P) ->`` f, its smoothness
        term, g (the NLP's own, scaled)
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
        _, wout = self.model.map(m)(Zc, Uf, ca.repmat(p, 1, m))  # the outputs, for reports
        self.n_path = len(PATH_CONSTRAINTS) if free_split else 5
        # what is nonlinear in the NLP: per collocation point, -(T/N) z_dot / s_z (its share
        # of the collocation defects) and the path constraints
        self.point = _point_terms(self.model, free_split, nu, n, self.n_path)
        rhs, paths = self.point.map(m)(parts["Zc"], parts["U"], ca.repmat(parts["T"], 1, m),
                                       ca.repmat(p, 1, m))
        defects, continuity = [], []
        for k in range(n):
            cols = [Z[:, k]] + [Zc[:, DEGREE * k + j] for j in range(DEGREE)]
            for j in range(1, DEGREE + 1):
                slope = sum(c_mat[r, j] * cols[r] for r in range(DEGREE + 1))
                defects.append(slope / sz + rhs[:, DEGREE * k + j - 1])
            end = sum(d_vec[r] * cols[r] for r in range(DEGREE + 1))
            continuity.append((Z[:, k + 1] - end) / sz)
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
        self.hessian = self._lagrangian_hessian(len(NLP_PARAMS), g.size1())
        if opts.pop("structured_hessian", True):
            opts["hess_lag"] = self.hessian
        self.solver = ca.nlpsol("mission", "ipopt", {"x": w, "p": par, "f": f, "g": g}, opts)
        self.trajectory = ca.Function("trajectory", [w, par], [T, Z, Zc, U, wout])
        self.objective_function = ca.Function("objective", [w, par], [f])
        self.smoothness = ca.Function("smoothness", [w, par], [pv["w_smooth"] * smooth])
        self.constraint_function = ca.Function("constraints", [w, par], [g])

    def _lagrangian_hessian(self, n_par, n_g):
        """The Hessian of the Lagrangian (upper triangle), assembled from one small Hessian
        per collocation point: the defects' collocation part and the continuity conditions
        are linear, the objective is linear but for the controls' smoothness (a constant
        second difference), so every curvature sits in a point's (z, v, T) block. CasADi's
        own Hessian of the whole NLP gives the same matrix (tested) at several times the
        cost (it differentiates the mapped model once per colour of a pattern coupled
        through T)."""
        m, nu, nz = DEGREE * self.N, self.nu, len(PATH_STATES)
        ny = nz + nu + 1
        y, lam_d, lam_p = ca.SX.sym("y", ny), ca.SX.sym("ld", nz), ca.SX.sym("lp", self.n_path)
        p = ca.SX.sym("p", len(PARAMS))
        rhs, path = self.point(y[:nz], y[nz:nz + nu], y[-1], p)
        hess = ca.hessian(ca.dot(lam_d, rhs) + ca.dot(lam_p, path), y)[0]
        pairs = [(a, b) for b in range(ny) for a in range(b + 1)]
        block = ca.Function("point_hessian", [y, p, lam_d, lam_p],
                            [ca.cse(ca.vertcat(*[hess[a, b] for a, b in pairs]))])
        z0, u0 = self.layout["Zc"][0].start, self.layout["U"][0].start
        rows, cols, src = [], [], []
        for c in range(m):
            glob = [z0 + nz * c + i for i in range(nz)] + [u0 + nu * c + i for i in range(nu)]
            glob.append(self.layout["T"][0].start)
            for t, (a, b) in enumerate(pairs):
                i, j = sorted((glob[a], glob[b]))
                rows.append(i)
                cols.append(j)
                src.append(c * len(pairs) + t)
        smooth = {}  # Hessian of sum((U[:, c+1] - U[:, c])^2) over the scaled controls
        for i in range(nu):
            for c in range(m - 1):
                a, b = u0 + nu * c + i, u0 + nu * (c + 1) + i
                for key, val in (((a, a), 2.0), ((b, b), 2.0), ((a, b), -2.0)):
                    smooth[key] = smooth.get(key, 0.0) + val
        keys = sorted(set(zip(rows, cols, strict=True)) | set(smooth), key=lambda k: (k[1], k[0]))
        sp = ca.Sparsity.triplet(self.size, self.size, [k[0] for k in keys], [k[1] for k in keys])
        index = {k: sp.get_nz(k[0], k[1]) for k in keys}
        gather = ca.DM.triplet([index[(i, j)] for i, j in zip(rows, cols, strict=True)], src,
                               [1.0] * len(src), sp.nnz(), m * len(pairs))
        second = np.zeros(sp.nnz())
        for key, val in smooth.items():
            second[index[key]] += val
        x, par = ca.MX.sym("x", self.size), ca.MX.sym("p", n_par)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_g)
        pv = NLP_PARAMS.unpack(par)
        pp = PARAMS.vertcat({k: pv[k] for k in PARAMS.names})
        zc = ca.reshape(x[self.layout["Zc"][0]], nz, m)
        uc = ca.reshape(x[self.layout["U"][0]], nu, m)
        t = ca.repmat(x[self.layout["T"][0]], 1, m)
        ld = ca.reshape(lam_g[: nz * m], nz, m)  # the defects of each point, in point order
        lp = ca.reshape(lam_g[self.n_dynamics:], self.n_path, m)
        local = block.map(m)(ca.vertcat(zc, uc, t), ca.repmat(pp, 1, m), ld, lp)
        values = ca.mtimes(gather, ca.vec(local)) + ca.DM(second) * (lam_f * pv["w_smooth"] / m)
        return ca.Function("nlp_hess_l", [x, par, lam_f, lam_g], [ca.MX(sp, values)],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])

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


def _point_terms(model, free_split, nu, n, n_path):
    """``(z_hat, v_hat, T_hat, p) -> (-(T/N) z_dot / s_z, path constraints)`` at one
    collocation point, in the NLP's scaled variables (the path constraints scaled as
    :data:`PATH_CONSTRAINTS` are bounded)."""
    zh, vh, th = ca.SX.sym("z", len(PATH_STATES)), ca.SX.sym("v", nu), ca.SX.sym("T")
    p = ca.SX.sym("p", len(PARAMS))
    sz = ca.DM(STATE_SCALE)
    z = zh * sz
    v = vh * ca.DM(CONTROL_SCALE[:nu])
    zdot, w = model(z, v if free_split else ca.vertcat(v, 0.0), p)
    wo = PATH_OUTPUTS.unpack(w)
    zs = PATH_STATES.unpack(z)
    paths = PATH_CONSTRAINTS.vertcat({
        "q_dot": wo["q_dot"] / Q_DOT_SCALE, "speed_ratio_stall": zs["V"] / wo["V_S"],
        "cas": wo["cas"] / 100.0, "mach": wo["mach"], "theta": wo["theta"],
        "electric_margin": (wo["P_EM_max"] - wo["P_EM"]) / POWER_SCALE,
        "electric_power": wo["P_EM"] / POWER_SCALE,
        "thermal_margin": (wo["P_TE_max"] - wo["P_TE_prop"]) / POWER_SCALE,
        "thermal_power": wo["P_TE_prop"] / POWER_SCALE})[:n_path]
    rhs = -(th * TIME_SCALE / n) * zdot / sz
    return ca.Function("point_terms", [zh, vh, th, p], [rhs, paths],
                       ["z", "v", "T", "p"], ["rhs", "paths"])


@built_once
def mission_nlp(ac, envelope, intervals, free_split):
    """The :class:`MissionNLP` (built once per arguments)."""
    return MissionNLP(ac, envelope, intervals, free_split)
