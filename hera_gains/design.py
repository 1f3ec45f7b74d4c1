"""Inner-loop design at one point: throttle PI (analytic) and pitch PID (optimization).

Throttle PI -- analytic (IMC / SIMC rule). On the first-order plant
``k/(tau s + 1)`` with a delay theta, the PI ``K_P (1 + 1/(T_I s))`` with
``K_P = tau / (k (lambda + theta))`` and ``T_I = min(tau, 4 (lambda + theta))`` cancels the
power-plant lag and leaves ``L = e^{-theta s} / ((lambda + theta) s)``: for theta = 0 the closed
loop is exactly ``1/(lambda s + 1)`` (phase margin 90 deg, infinite gain margin), the
known answer the tests check. The throttle target is the time constant lambda.

Pitch PID -- model-following optimization. The loop gains are found by minimizing the
time-weighted integral squared error between the closed-loop step response theta/theta_c and
the reference model of :class:`hera_gains.spec.PitchTarget`,
``J = int (1 + c t) (theta(t) - theta_ref(t))^2 dt / int (1 + c t) dt``, with exterior
penalties that hold the phase and gain margins above the design cushion of
:class:`hera_gains.spec.RobustnessFloor` and a barrier on closed-loop stability, over the
logarithms of the three gains (positive by construction) with Nelder-Mead. Each evaluation is
cheap because the plant frequency response is computed once per point and the closed-loop
matrix is affine in the gains. Every point starts from the same gains normalized by the
elevator control power M_delta (-dq_dot/d delta_e): ``K = K_norm / M_delta``, since the loop
gain of a pitch loop scales with M_delta K; this is also what keeps the optimum, and hence
the gain surfaces, smooth over the grid.

Why: python-control has neither a PID auto-tuner nor a fixed-structure tuner (systune); a
low-dimensional model-following problem with margin constraints is the classical way to ask
"the same response everywhere" of a fixed-structure controller, and it is verified with
python-control's own ``step_info``, ``stability_margins`` and ``disk_margins``
(:func:`verify`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hera_gains.plants import Gains

OMEGA = np.logspace(-3.0, 2.5, 600)  # frequency grid of the optimizer's margins [rad/s]
DISK_OMEGA = np.logspace(-2.5, 2.5, 250)  # frequency grid of python-control's disk_margins
STEP_POINTS = 1201  # samples of the python-control step responses over the horizon
# starting gains normalized by the elevator power: (K_P M, K_I M, K_D M) [1/s^2, 1/s^3, 1/s]
PITCH_START_NORMALIZED = (12.0, 1.0, 9.0)


def throttle_pi(thrust_gain_n, power_time_constant_s, time_constant_s, delay_s=0.0):
    """Throttle PI by the IMC/SIMC rule (module docstring).

    Parameters
    ----------
    thrust_gain_n : dT/d delta_T [N]
    power_time_constant_s : power-plant lag tau [s]
    time_constant_s : desired closed-loop time constant lambda [s]
    delay_s : loop delay theta [s]

    Returns
    -------
    (K_dTP [1/N], K_dTI [1/(N*s)])
    """
    if not thrust_gain_n > 0:
        raise ValueError(f"thrust gain {thrust_gain_n} N must be positive")
    lam = time_constant_s + delay_s
    kp = power_time_constant_s / (thrust_gain_n * lam)
    ti = min(power_time_constant_s, 4.0 * lam)
    return kp, kp / ti


# -- fast numerics used inside the optimizer ------------------------------------------------
def step_response(a, b, c, t):
    """Unit-step response ``y(t)`` of ``x' = a x + b u, y = c x`` (x(0) = 0, 1-D b, c).

    By eigendecomposition of the balanced matrix (exact, vectorized); if its eigenvectors are
    still ill-conditioned, by exact zero-order-hold stepping on ``t``. Returns
    ``(y, eigenvalues)``.
    """
    from scipy.linalg import matrix_balance  # heavy import: scipy

    _, (scale, _perm) = matrix_balance(a, permute=False, separate=True)
    ab = a / scale[:, None] * scale[None, :]
    lam, vec = np.linalg.eig(ab)
    if np.linalg.cond(vec) < 1e8 and np.min(np.abs(lam)) > 1e-12:
        r = ((c * scale) @ vec) * np.linalg.solve(vec, b / scale)
        e = np.expm1(np.outer(t, lam)) / lam
        return (e @ r).real, lam
    return _step_zoh(a, b, c, t), lam


def _step_zoh(a, b, c, t):
    from scipy.linalg import expm  # heavy import: scipy

    n = a.shape[0]
    y = np.zeros(len(t))
    x = np.zeros(n)
    cache = {}
    for k in range(1, len(t)):
        h = round(float(t[k] - t[k - 1]), 12)
        if h not in cache:
            m = np.zeros((n + 1, n + 1))
            m[:n, :n] = a * h
            m[:n, n] = b * h
            em = expm(m)
            cache[h] = (em[:n, :n], em[:n, n])
        phi, gam = cache[h]
        x = phi @ x + gam
        y[k] = c @ x
    return y


@dataclass
class Margins:
    """Classical and disk margins of a loop transfer function.

    phase_margin_deg (at the gain crossover with the smallest abs(PM)), crossover_radps,
    gain_margin_db: distance in dB from 0 dB at the phase crossover closest to it, in either
    direction (the crossover python-control reports; inf if none), gain_margin_upper: True
    when that margin is a gain increase (abs(L) < 1 there), False for a gain reduction margin
    of a conditionally stable loop, disk_margin (balanced, skew 0) [-],
    disk_gain_margin_db, disk_phase_margin_deg.
    """

    phase_margin_deg: float
    gain_margin_db: float
    crossover_radps: float
    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin_deg: float
    gain_margin_upper: bool = True

    def as_dict(self):
        """JSON-friendly dict (inf stays inf; the writer maps it to null)."""
        return dict(self.__dict__)


def disk_from_alpha(alpha):
    """Disk gain margin [dB] and disk phase margin [deg] of the balanced disk margin."""
    if alpha >= 2.0:
        return math.inf, 90.0
    return (20.0 * math.log10((1 + alpha / 2) / (1 - alpha / 2)),
            math.degrees(2.0 * math.atan(alpha / 2)))


def grid_margins(loop, omega=OMEGA):
    """:class:`Margins` of the loop frequency response ``loop`` sampled on ``omega``."""
    mag = np.abs(loop)
    pm, wc = math.inf, math.nan
    lm = np.log(mag)
    for i in np.nonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))[0]:
        f = lm[i] / (lm[i] - lm[i + 1])
        z = loop[i] + f * (loop[i + 1] - loop[i])
        p = (math.degrees(np.angle(z)) + 360.0) % 360.0 - 180.0
        if abs(p) < abs(pm):
            pm, wc = p, float(omega[i] * (omega[i + 1] / omega[i]) ** f)
    gm = math.inf
    im = loop.imag
    for i in np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]:
        f = im[i] / (im[i] - im[i + 1])
        re = loop[i].real + f * (loop[i + 1].real - loop[i].real)
        if re < 0:
            g = -20.0 * math.log10(-re)
            if abs(g) < abs(gm):
                gm = g
    alpha = float(1.0 / np.max(np.abs((1 - loop) / (2 * (1 + loop)))))
    dgm, dpm = disk_from_alpha(alpha)
    return Margins(pm, abs(gm), wc, alpha, dgm, dpm, bool(gm >= 0))


def reference_step(target, t):
    """Step response of the pitch reference model on the time grid ``t``."""
    wn, z = target.reference_wn_radps, target.reference_zeta
    a = np.array([[0.0, 1.0], [-wn * wn, -2.0 * z * wn]])
    return step_response(a, np.array([0.0, wn * wn]), np.array([1.0, 0.0]), t)[0]


def cost_time_grid(horizon_s):
    """Time grid of the pitch cost: 50 ms for the first 10 s, coarser after [s]."""
    fine = np.linspace(0.0, min(10.0, horizon_s), 201)
    if horizon_s <= 10.0:
        return fine
    return np.concatenate([fine, np.linspace(10.0, horizon_s, 81)[1:]])


class PitchProblem:
    """The pitch-PID design problem at one point, with the throttle loop closed.

    Parameters
    ----------
    plant : :class:`hera_gains.plants.PointPlant`
    throttle : (K_dTP, K_dTI) of the closed throttle loop
    spec : :class:`hera_gains.spec.DesignSpec`
    """

    def __init__(self, plant, throttle, spec):
        self.plant, self.spec = plant, spec
        self.base = Gains(K_dTP=throttle[0], K_dTI=throttle[1])
        t = cost_time_grid(spec.horizon_s)
        self.t = t
        w = (1.0 + spec.time_weight_per_s * t) * np.gradient(t)
        self.weights = w / w.sum()
        self.ref = reference_step(spec.pitch, t)
        # closed-loop matrices are affine in the pitch gains: A = A0 + sum g_k A_k
        names = ("K_thetaP", "K_thetaI", "K_thetaD")
        s0 = plant.loops(self.base)
        self.a0 = s0.a
        self.b0 = s0.b[:, 0]
        self.c_theta = s0.c[0]
        self.da, self.db = [], []
        for n in names:
            s1 = plant.loops(self.base.replace(**{n: 1.0}))
            self.da.append(s1.a - s0.a)
            self.db.append(s1.b[:, 0] - s0.b[:, 0])
        # plant frequency response with the throttle loop closed: inject -> theta, q
        g = s0.sub(["delta_e_inject"], ["theta", "q"]).freqresp(OMEGA)
        self.g_theta, self.g_q = g[:, 0, 0], g[:, 1, 0]
        self.nfev = 0

    def loop(self, kp, ki, kd):
        """Loop transfer ``L(j omega)`` on :data:`OMEGA` for the pitch gains."""
        return -((kp + ki / (1j * OMEGA)) * self.g_theta + kd * self.g_q)

    def closed_step(self, kp, ki, kd):
        """theta/theta_c step on the cost grid and the closed-loop eigenvalues."""
        a = self.a0 + kp * self.da[0] + ki * self.da[1] + kd * self.da[2]
        b = self.b0 + kp * self.db[0] + ki * self.db[1] + kd * self.db[2]
        return step_response(a, b, self.c_theta, self.t)

    def cost(self, log_gains):
        """Objective of the optimizer (module docstring)."""
        self.nfev += 1
        kp, ki, kd = np.exp(log_gains)
        y, lam = self.closed_step(kp, ki, kd)
        worst = float(np.max(lam.real))
        if worst > -1e-4 or not np.all(np.isfinite(y)):
            return 1e3 * (1.0 + max(worst, 0.0)) + 1e3
        m = grid_margins(self.loop(kp, ki, kd))
        fl = self.spec.floor
        j = float(np.sum(self.weights * (y - self.ref) ** 2))
        j += (max(0.0, fl.design_phase_margin_deg - m.phase_margin_deg) / 5.0) ** 2
        j += max(0.0, fl.design_gain_margin_db - m.gain_margin_db) ** 2
        return j

    def start(self):
        """Starting gains: :data:`PITCH_START_NORMALIZED` divided by M_delta."""
        return np.array(PITCH_START_NORMALIZED) / self.plant.elevator_power

    def solve(self, start=None):
        """Optimize; returns ``(Gains, cost, nfev)`` (throttle gains included)."""
        from scipy.optimize import minimize  # heavy import: scipy

        x0 = np.log(self.start() if start is None else np.asarray(start, float))
        best = None
        for scale in (1.0, 0.5, 2.0):
            res = minimize(self.cost, x0 + math.log(scale), method="Nelder-Mead",
                           options={"xatol": 1e-4, "fatol": 1e-9, "maxiter": 1500,
                                    "initial_simplex": _simplex(x0 + math.log(scale))})
            if best is None or res.fun < best.fun:
                best = res
            if best.fun < 0.1:  # converged inside the constraints: no restart needed
                break
        kp, ki, kd = np.exp(best.x)
        return (self.base.replace(K_thetaP=float(kp), K_thetaI=float(ki),
                                  K_thetaD=float(kd)), float(best.fun), self.nfev)


def _simplex(x0, step=0.3):
    return np.vstack([x0] + [x0 + step * e for e in np.eye(len(x0))])


def design_point(plant, spec, start=None):
    """Design both loops at one point; returns ``(Gains, info dict)``."""
    thr = throttle_pi(plant.thrust_gain_n, plant.power_time_constant_s,
                      spec.throttle.time_constant_s, plant.delay_s)
    prob = PitchProblem(plant, thr, spec)
    gains, cost, nfev = prob.solve(start)
    return gains, {"cost": cost, "evaluations": nfev}


# -- verification with python-control ------------------------------------------------------
def _step_metrics(y, t, target):
    import control  # heavy import: python-control

    # final value 1: both loops have integral action (the DC gain of the closed loop is 1)
    info = control.step_info(y, timepts=t, final_output=1.0,
                             SettlingTimeThreshold=target.settling_band)
    return {"rise_time_s": float(info["RiseTime"]),
            "settling_time_s": float(info["SettlingTime"]),
            "overshoot_pct": float(info["Overshoot"]), "peak": float(info["Peak"]),
            "peak_time_s": float(info["PeakTime"]),
            "steady_state": float(info["SteadyStateValue"])}


def control_margins(loop_sys, omega=DISK_OMEGA):
    """:class:`Margins` of a ``LinearSystem`` loop by python-control (stability_margins,
    disk_margins)."""
    import control  # heavy import: python-control

    sys = loop_sys.to_control()
    gm, pm, _sm, _wpc, wgc, _wms = control.stability_margins(sys)
    dm, dgm, dpm = control.disk_margins(sys, omega)
    gm_db = 20.0 * math.log10(gm) if math.isfinite(gm) and gm > 0 else math.inf
    return Margins(float(pm), abs(float(gm_db)), float(wgc), float(dm), float(dgm), float(dpm),
                   bool(gm_db >= 0))


def verify(plant, gains, spec):
    """Check ``gains`` on ``plant`` against the target and the floor with python-control.

    Returns a dict: ``pitch`` and ``throttle`` (step metrics, margins, pass flags),
    ``closed_loop_poles`` ([re, im] of the loop with both closed), ``stable``,
    ``meets_floor``, ``meets_target``, ``failures`` (list of one-line reasons).
    """
    import control  # heavy import: python-control

    sysall = plant.loops(gains)
    poles = np.linalg.eigvals(sysall.a)
    stable = bool(np.max(poles.real) < 0.0)
    fl = spec.floor
    out = {"closed_loop_poles": [[float(p.real), float(p.imag)] for p in
                                 sorted(poles, key=lambda z: (z.real, z.imag))],
           "stable": stable}
    failures = [] if stable else [f"closed loop unstable (pole at {np.max(poles.real):.3g})"]
    loops = {"pitch": ("theta_c", "theta", spec.pitch),
             "throttle": ("T_c", "thrust", spec.throttle)}
    meets_floor, meets_target = stable, stable
    for name, (inp, outp, target) in loops.items():
        rec = {}
        m = control_margins(plant.loop_transfer(gains, name))
        rec["margins"] = m.as_dict()
        if stable:
            t = np.linspace(0.0, spec.horizon_s, STEP_POINTS)
            outs = [outp, "delta_e"] if name == "pitch" else [outp]
            resp = control.step_response(sysall.sub([inp], outs).to_control(), t,
                                         squeeze=False)
            y = resp.outputs[:, 0, :]
            rec["step"] = _step_metrics(y[0], t, target)
            if name == "pitch":
                # elevator per radian of theta step [rad/rad]: the largest deflection
                rec["elevator_per_theta_step"] = {"peak_abs": float(np.max(np.abs(y[1]))),
                                                  "final": float(y[1][-1])}
        else:
            rec["step"] = None
        floor_ok = (stable and m.phase_margin_deg >= fl.min_phase_margin_deg
                    and m.gain_margin_db >= fl.min_gain_margin_db)
        if stable and m.phase_margin_deg < fl.min_phase_margin_deg:
            failures.append(f"{name}: phase margin {m.phase_margin_deg:.1f} deg < "
                            f"{fl.min_phase_margin_deg:g} deg")
        if stable and m.gain_margin_db < fl.min_gain_margin_db:
            failures.append(f"{name}: gain margin {m.gain_margin_db:.1f} dB < "
                            f"{fl.min_gain_margin_db:g} dB")
        tgt_ok = stable
        if stable:
            s = rec["step"]
            lo, hi = target.rise_time_s
            checks = [
                (lo <= s["rise_time_s"] <= hi,
                 f"rise time {s['rise_time_s']:.2f} s outside [{lo:g}, {hi:g}] s"),
                (s["overshoot_pct"] <= target.max_overshoot_pct,
                 f"overshoot {s['overshoot_pct']:.1f} % > {target.max_overshoot_pct:g} %"),
                (s["settling_time_s"] <= target.max_settling_time_s,
                 f"settling time {s['settling_time_s']:.1f} s > "
                 f"{target.max_settling_time_s:g} s"),
            ]
            for ok, msg in checks:
                if not ok:
                    tgt_ok = False
                    failures.append(f"{name}: {msg}")
        rec["meets_floor"] = bool(floor_ok)
        rec["meets_target"] = bool(tgt_ok)
        meets_floor &= floor_ok
        meets_target &= tgt_ok
        out[name] = rec
    out["meets_floor"] = bool(meets_floor)
    out["meets_target"] = bool(meets_target)
    out["failures"] = failures
    return out
