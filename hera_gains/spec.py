"""The design specification: target responses, robustness floor and grid defaults, in one place.

Every number that decides what a "good" inner loop is lives here, with its unit in the field
name. The grid driver, the CLI, the tests and the notebook read it from here.

Target response (the same at every (V, h) point)

* pitch attitude, theta/theta_c to a unit step, throttle loop closed with T_c held: follow the
  reference model ``wn^2 / (s^2 + 2 zeta wn s + wn^2)`` (``reference_wn_radps``,
  ``reference_zeta``), and meet rise time (10-90 %) in ``rise_time_s``, overshoot
  <= ``max_overshoot_pct``, settling to within ``settling_band`` by ``max_settling_time_s``;
* thrust, T/T_c to a unit step, pitch loop closed with theta_c held: first order with time
  constant ``time_constant_s`` (rise time 2.2 tau), overshoot and settling as stated.

Robustness floor (every designed point, both loops, each loop broken at its actuator command
with the other loop closed): phase margin >= 45 deg, gain margin >= 6 dB, closed loop stable;
the disk margin (balanced, skew 0) is reported. The optimizer designs to a cushion above the
floor (``design_*``) so that regularization and interpolation between grid points keep it.

The pitch PID has no derivative filter: K_thetaD multiplies the measured pitch rate q (a
proper term, no differentiation of the error), so nothing needs filtering in the design model.

Every loop includes ``loop_delay_s`` of pure delay (flight computer frame, sensor and
actuator electronics; a 2nd-order Pade approximant) in series with the actuator lags of
``aircraft.toml``: the margins are then finite and honest rather than the infinite gain
margin of a delay-free rational model.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

# the gain-table schema lives with its reader in hera_sym (tuning writes, hera_sym reads);
# re-exported here for the design code
from hera_sym.control.gain_schedule import GAIN_DESCRIPTIONS, GAIN_NAMES, GAIN_UNITS  # noqa: F401

# default grid (hera-sym gains --speeds 70:160:10 --altitudes 0:8000:1000)
DEFAULT_SPEEDS = "70:160:10"  # true airspeed [m/s], start:stop:step, stop included
DEFAULT_ALTITUDES = "0:8000:1000"  # altitude [m]
STALL_SPEED_FACTOR = 1.1  # a point is flyable when V >= 1.1 V_S (and a level trim exists)


@dataclass(frozen=True)
class PitchTarget:
    """Target response of theta/theta_c to a unit step (see the module docstring)."""

    reference_wn_radps: float = 2.0
    reference_zeta: float = 0.8
    rise_time_s: tuple = (0.8, 2.5)
    max_overshoot_pct: float = 10.0
    max_settling_time_s: float = 10.0
    settling_band: float = 0.05


@dataclass(frozen=True)
class ThrottleTarget:
    """Target response of T/T_c to a unit step: first order with ``time_constant_s``."""

    time_constant_s: float = 0.6
    rise_time_s: tuple = (0.8, 2.0)
    max_overshoot_pct: float = 5.0
    max_settling_time_s: float = 4.0
    settling_band: float = 0.02


@dataclass(frozen=True)
class RobustnessFloor:
    """Margins every designed point must have, and the cushion the optimizer designs to."""

    min_phase_margin_deg: float = 45.0
    min_gain_margin_db: float = 6.0
    design_phase_margin_deg: float = 50.0
    design_gain_margin_db: float = 8.0


@dataclass(frozen=True)
class DesignSpec:
    """Everything the design needs besides the plant.

    Attributes
    ----------
    pitch, throttle, floor : the targets and the robustness floor
    loop_delay_s : equivalent pure delay in every loop [s] (2nd-order Pade)
    horizon_s : step-response horizon for the cost and the metrics [s]
    time_weight_per_s : the pitch cost weights the error by (1 + t * this) [1/s], so a slow
        tail (the speed mode excited by a pitch step at constant thrust) is not ignored
    smoothing : weight of the thin-plate (second-difference) penalty of the gain surfaces in
        log space, relative to the data term, on unit grid spacing [-]
    """

    pitch: PitchTarget = field(default_factory=PitchTarget)
    throttle: ThrottleTarget = field(default_factory=ThrottleTarget)
    floor: RobustnessFloor = field(default_factory=RobustnessFloor)
    loop_delay_s: float = 0.04
    pade_order: int = 2
    horizon_s: float = 30.0
    time_weight_per_s: float = 0.2
    smoothing: float = 0.05

    def as_dict(self):
        """JSON-friendly nested dict."""
        return asdict(self)


DEFAULT_SPEC = DesignSpec()
