"""The SISO plants the inner loops see, from the linearized aircraft at a trim point.

Model of one point (all SI, angles in rad)::

    delta_e,cmd --> [delay] --> [1/(tau_e s + 1)] --> delta_e --+
                                                                 +--> airframe --> theta, q, T
    delta_T,cmd --> [delay] --> [1/(tau_P s + 1)] --> delta_T --+

* every matrix is a block of the exact Jacobians of the actuated plant
  (``hera_sym.model.actuated``, the plant the closed loop integrates) at the trim:
* airframe: the rigid-body block ``[u, w, q, theta]`` (inputs: the actuator positions
  delta_e, delta_T; outputs theta, q and thrust). Dropped states: x_E (unobservable),
  z_E (the height mode through the density gradient, time constant > 1000 s, an outer-loop
  matter) and the fuel masses (hours): they are frozen at the scheduled point.
* thrust: the thrust output of the linearization, ``T = C_T x + D_T u``; its D entry
  ``dT/d delta_T`` [N] at fixed airspeed is the static gain of the power plant, whose response
  is the lag ``power_time_constant`` of ``aircraft.toml`` [actuators] between delta_T and the
  shaft power. The throttle PI is designed on ``T/delta_T = (dT/d delta_T)/(tau_P s + 1)`` and
  checked on the full coupled model (thrust also changes with airspeed).
* actuators: the actuated plant's first-order lags ``elevator_time_constant`` and
  ``power_time_constant`` (its smooth position and rate limits have unit slope at a trim).
* delay: ``DesignSpec.loop_delay_s`` as a Pade approximant on both commands.

How the other loop is treated: each loop is designed and checked with the other inner loop
closed and its command held (T_c = T_trim while theta steps; theta_c = theta_trim while
thrust steps) and the TECS outer loops open. The throttle plant used for its design does not
depend on the pitch gains, so the throttle PI is designed first and the pitch plant then
includes the closed throttle loop: no iteration between the loops is needed.

Signs follow the controller convention (errors are actual - commanded)::

    delta_e = K_thetaP (theta - theta_c) + K_thetaI int(theta - theta_c) dt + K_thetaD q
    delta_T = K_dTP (T_c - T) + K_dTI int(T_c - T) dt

with delta_e > 0 trailing edge down (nose-down moment), so all five gains are positive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hera_sym.model.actuated import actuated_plant
from hera_sym.model.plant import STATE_NAMES

AIRFRAME_STATES = ("u", "w", "q", "theta")
ACT_STATES = AIRFRAME_STATES + ("delta_e", "delta_T")  # the actuated states the loops see
ACT_OUTPUTS = ("theta", "q", "thrust", "delta_e", "delta_T")

LOOP_INPUTS = ("theta_c", "T_c", "delta_e_inject", "delta_T_inject")
LOOP_OUTPUTS = ("theta", "q", "thrust", "delta_e", "delta_T", "pitch_ctrl", "throttle_ctrl")


@dataclass(frozen=True)
class Gains:
    """Inner-loop gains in the units of :data:`hera_gains.spec.GAIN_UNITS`."""
    K_thetaP: float = 0.0
    K_thetaI: float = 0.0
    K_thetaD: float = 0.0
    K_dTP: float = 0.0
    K_dTI: float = 0.0

    def as_dict(self):
        """``{name: value}`` in the order of :data:`hera_gains.spec.GAIN_NAMES`."""
        return {"K_thetaP": self.K_thetaP, "K_thetaI": self.K_thetaI,
                "K_thetaD": self.K_thetaD, "K_dTP": self.K_dTP, "K_dTI": self.K_dTI}

    def replace(self, **kw):
        """A copy with some gains changed."""
        d = self.as_dict()
        d.update(kw)
        return Gains(**d)


@dataclass
class LinearSystem:
    """A numeric state-space model with named inputs and outputs (numpy arrays)."""
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    inputs: tuple
    outputs: tuple

    def sub(self, inputs, outputs):
        """The subsystem from the named inputs to the named outputs."""
        ii = [self.inputs.index(n) for n in inputs]
        oo = [self.outputs.index(n) for n in outputs]
        return LinearSystem(self.a, self.b[:, ii], self.c[oo, :], self.d[np.ix_(oo, ii)],
                            tuple(inputs), tuple(outputs))

    def to_control(self, name=None):
        """``control.StateSpace`` with the same input and output names."""
        import control  # heavy import: python-control

        return control.ss(self.a, self.b, self.c, self.d, inputs=list(self.inputs),
                          outputs=list(self.outputs), name=name)

    def freqresp(self, omega):
        """Frequency response ``G(j omega)``, shape ``(len(omega), n_out, n_in)``."""
        n = self.a.shape[0]
        eye = np.eye(n)
        out = np.empty((len(omega), self.c.shape[0], self.b.shape[1]), complex)
        for k, w in enumerate(omega):
            out[k] = self.c @ np.linalg.solve(1j * w * eye - self.a, self.b) + self.d
        return out


def pade_ss(delay_s, order):
    """State-space (A, B, C, D) of the Pade approximant of ``exp(-delay_s s)``."""
    if delay_s <= 0.0 or order <= 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    import control  # heavy import: python-control
    from scipy.signal import tf2ss  # heavy import: scipy

    num, den = control.pade(delay_s, order)
    return tuple(np.atleast_2d(np.asarray(m, float)) for m in tf2ss(num, den))


@dataclass
class PointPlant:
    """The linear model of one grid point (see the module docstring).

    Attributes
    ----------
    speed_mps, altitude_m, mass_kg : the trim point
    a_air [4x4], b_air [4x2], c_air [3x4], d_air [3x2] : airframe block, outputs
        (theta [rad], q [rad/s], thrust [N]), inputs (delta_e [rad], delta_T [-])
    a_full [8x8] : the full state matrix (for the mode report)
    thrust_gain_n : dT/d delta_T at fixed airspeed [N]
    elevator_time_constant_s, power_time_constant_s, delay_s : lags [s]
    pade_order : order of the delay approximant
    a_act [6x6], b_act [6x2], c_act [5x6] : the actuated plant on the states
        (u, w, q, theta, delta_e, delta_T), inputs (delta_e_cmd, delta_T_cmd), outputs
        (theta, q, thrust, delta_e, delta_T): exact Jacobians of ``hera_sym.model.actuated``
        (assembled from the airframe block and the lags when not given)
    """

    speed_mps: float
    altitude_m: float
    mass_kg: float
    a_air: np.ndarray
    b_air: np.ndarray
    c_air: np.ndarray
    d_air: np.ndarray
    a_full: np.ndarray
    thrust_gain_n: float
    elevator_time_constant_s: float
    power_time_constant_s: float
    delay_s: float
    pade_order: int
    a_act: np.ndarray | None = None
    b_act: np.ndarray | None = None
    c_act: np.ndarray | None = None

    def __post_init__(self):
        if self.a_act is None:  # an analytic plant given by its airframe block alone
            self.a_act, self.b_act, self.c_act = self.assembled_actuated()

    def assembled_actuated(self):
        """(a_act, b_act, c_act) assembled by hand from the airframe block and the two
        first-order lags: for analytic test plants, and to cross-check the Jacobians of
        the actuated plant (:func:`point_plant` does not use it)."""
        na = self.a_air.shape[0]
        a = np.zeros((na + 2, na + 2))
        b = np.zeros((na + 2, 2))
        a[:na, :na] = self.a_air
        a[:na, na:] = self.b_air
        for k, tau in enumerate((self.elevator_time_constant_s, self.power_time_constant_s)):
            a[na + k, na + k] = -1.0 / tau
            b[na + k, k] = 1.0 / tau
        c = np.zeros((5, na + 2))
        c[:3, :na] = self.c_air
        c[:3, na:] = self.d_air
        c[3, na] = 1.0
        c[4, na + 1] = 1.0
        return a, b, c

    @property
    def elevator_power(self):
        """Pitch acceleration per radian of elevator, -dq_dot/d delta_e [1/s^2] (> 0 for a
        conventional aircraft: delta_e > 0 pitches nose down)."""
        return float(-self.b_air[AIRFRAME_STATES.index("q"), 0])

    def augmented(self):
        """Airframe with delays and actuator lags: inputs (delta_e_cmd, delta_T_cmd),
        outputs (theta, q, thrust, delta_e, delta_T). Strictly proper. Built once."""
        cached = self.__dict__.get("_augmented")
        if cached is None:
            cached = self.__dict__["_augmented"] = self._build_augmented()
        return cached

    def _build_augmented(self):
        # the loop delay (a Pade approximant per command) in front of the actuated plant
        ad, bd, cd, dd = pade_ss(self.delay_s, self.pade_order)
        nd = ad.shape[0]
        na = self.a_act.shape[0]
        n = na + 2 * nd
        a = np.zeros((n, n))
        b = np.zeros((n, 2))
        a[:na, :na] = self.a_act
        for k in range(2):
            i0 = na + k * nd
            a[i0:i0 + nd, i0:i0 + nd] = ad
            b[i0:i0 + nd, k] = bd[:, 0]
            a[:na, i0:i0 + nd] = np.outer(self.b_act[:, k], cd[0])
            b[:na, k] = self.b_act[:, k] * dd[0, 0]
        c = np.zeros((5, n))
        c[:, :na] = self.c_act
        return LinearSystem(a, b, c, np.zeros((5, 2)), ("delta_e_cmd", "delta_T_cmd"),
                            ("theta", "q", "thrust", "delta_e", "delta_T"))

    def loops(self, gains, close=("pitch", "throttle")):
        """The inner loops around :meth:`augmented` with ``gains``.

        ``close`` names the loops whose controller output drives the plant; a loop not
        closed still computes its controller output (``pitch_ctrl``, ``throttle_ctrl``), so
        the loop transfer of a loop broken at its command is ``-G(inject -> ctrl)``.

        States: plant, then the pitch and throttle integrators. Inputs: :data:`LOOP_INPUTS`
        (commands as perturbations from trim, and signals added to each actuator command).
        Outputs: :data:`LOOP_OUTPUTS`.
        """
        p = self.augmented()
        n = p.a.shape[0]
        c_th, c_q, c_t = p.c[0], p.c[1], p.c[2]
        g = gains
        # controller outputs as linear maps of [x_plant, xi_theta, xi_T] and [theta_c, T_c]
        kx = np.zeros((2, n + 2))
        kr = np.zeros((2, 2))
        kx[0, :n] = g.K_thetaP * c_th + g.K_thetaD * c_q
        kx[0, n] = g.K_thetaI
        kr[0, 0] = -g.K_thetaP
        kx[1, :n] = -g.K_dTP * c_t
        kx[1, n + 1] = g.K_dTI
        kr[1, 1] = g.K_dTP
        s = np.diag([1.0 if "pitch" in close else 0.0, 1.0 if "throttle" in close else 0.0])
        a = np.zeros((n + 2, n + 2))
        a[:n, :] = p.b @ s @ kx
        a[:n, :n] += p.a
        a[n, :n] = c_th  # xi_theta' = theta - theta_c
        a[n + 1, :n] = -c_t  # xi_T' = T_c - T
        b = np.zeros((n + 2, 4))
        b[:n, 0:2] = p.b @ s @ kr
        b[:n, 2:4] = p.b
        b[n, 0] = -1.0
        b[n + 1, 1] = 1.0
        c = np.zeros((7, n + 2))
        c[0:5, :n] = p.c
        c[5:7, :] = kx
        d = np.zeros((7, 4))
        d[5:7, 0:2] = kr
        return LinearSystem(a, b, c, d, LOOP_INPUTS, LOOP_OUTPUTS)

    def loop_transfer(self, gains, loop):
        """Loop transfer ``L`` of ``loop`` ('pitch' or 'throttle') broken at its actuator
        command, the other loop closed; the closed loop is stable iff ``1 + L`` has no
        zeros in the right half plane (negative-feedback convention)."""
        other = {"pitch": ("throttle",), "throttle": ("pitch",)}[loop]
        sys = self.loops(gains, close=other)
        inj = {"pitch": "delta_e_inject", "throttle": "delta_T_inject"}[loop]
        ctrl = {"pitch": "pitch_ctrl", "throttle": "throttle_ctrl"}[loop]
        s = sys.sub([inj], [ctrl])
        return LinearSystem(s.a, s.b, -s.c, -s.d, s.inputs, s.outputs)

    def airframe_pitch_tf(self):
        """theta/delta_e of the airframe alone (throttle held, no lags) as
        ``control.StateSpace``: the classical attitude transfer function for the record."""
        import control  # heavy import: python-control

        return control.ss(self.a_air, self.b_air[:, [0]], self.c_air[[0], :],
                          self.d_air[[0], [0]])


def point_plant(ac, op, spec):
    """:class:`PointPlant` at the operating point ``op`` of aircraft ``ac``.

    Every matrix is a block of the exact Jacobians of the actuated plant
    (:mod:`hera_sym.model.actuated`) at the trim, actuators at the trim inputs. ``spec`` is a
    :class:`hera_gains.spec.DesignSpec` (for the loop delay).
    """
    plant = actuated_plant(ac)
    x, u = plant.trim_state(op)
    a, b, c, d = plant.linear(x, u, op.p, outputs=ACT_OUTPUTS)
    idx = plant.states.indices(ACT_STATES)
    air = idx[:len(AIRFRAME_STATES)]
    pos = idx[len(AIRFRAME_STATES):]
    act = ac.const["actuators"]
    return PointPlant(
        speed_mps=float(op.speed), altitude_m=float(op.altitude), mass_kg=float(op.mass),
        a_air=a[np.ix_(air, air)], b_air=a[np.ix_(air, pos)], c_air=c[np.ix_(range(3), air)],
        d_air=c[np.ix_(range(3), pos)], a_full=a[:len(STATE_NAMES), :len(STATE_NAMES)],
        thrust_gain_n=float(c[ACT_OUTPUTS.index("thrust"), pos[1]]),
        elevator_time_constant_s=float(act["elevator_time_constant"]),
        power_time_constant_s=float(act["power_time_constant"]),
        delay_s=float(spec.loop_delay_s), pade_order=int(spec.pade_order),
        a_act=a[np.ix_(idx, idx)], b_act=b[idx, :], c_act=c[:, idx])
