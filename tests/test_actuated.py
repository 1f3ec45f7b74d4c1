"""hera_sym.model.actuated: the actuated plant, and the design plants tuning derives from it."""

import math
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
from graph_check import nonsmooth_operations

from hera_gains.plants import point_plant
from hera_gains.spec import DEFAULT_SPEC
from hera_sym.analysis.linearize import LIN_OUTPUTS, matrices
from hera_sym.analysis.trim import trim
from hera_sym.model.actuated import (
    ACTUATED_STATES,
    COMMANDS,
    ActuatedPlant,
    actuated_plant,
    actuator_rates,
)
from hera_sym.model.plant import STATE_NAMES


@pytest.fixture(scope="module")
def plant(ac):
    return actuated_plant(ac)


def test_built_once_and_named(ac, plant):
    assert actuated_plant(ac) is plant
    assert plant.states.names == STATE_NAMES + ("delta_e", "delta_T")
    assert plant.inputs.names == ("delta_e_cmd", "delta_T_cmd")
    assert plant.f.size1_in(0) == 10 and plant.f.size1_in(1) == 2


def test_trim_is_an_equilibrium_of_the_actuated_plant(ac, plant, cruise_op):
    x, u = plant.trim_state(cruise_op)
    xdot = np.array(plant.f(x, u, cruise_op.p)).ravel()
    ref = np.array(ac.f(cruise_op.x, cruise_op.u, cruise_op.p)).ravel()
    # the airframe part is the plant's own right-hand side at the actuator positions
    assert np.array_equal(xdot[:8], ref)
    # actuators at rest: the command clips are far from their limits here
    assert abs(ACTUATED_STATES.view(xdot).delta_e) < 2e-4  # [rad/s]
    assert abs(ACTUATED_STATES.view(xdot).delta_T) < 2e-5  # [1/s]


def test_lag_time_constants_from_the_jacobian(ac, plant, cruise_op):
    x, u = plant.trim_state(cruise_op)
    a, b = (np.array(m) for m in plant.jacobians(x, u, cruise_op.p))
    act = ac.const["actuators"]
    ie, it = ACTUATED_STATES.index("delta_e"), ACTUATED_STATES.index("delta_T")
    assert a[ie, ie] == pytest.approx(-1.0 / act["elevator_time_constant"], rel=1e-3)
    assert a[it, it] == pytest.approx(-1.0 / act["power_time_constant"], rel=1e-3)
    assert b[ie, 0] == pytest.approx(-a[ie, ie], rel=1e-3)
    assert b[it, 1] == pytest.approx(-a[it, it], rel=1e-3)
    # the airframe block is the plant's Jacobian, the actuator columns the plant's B
    pa, pb = matrices(ac, cruise_op.x, cruise_op.u, cruise_op.p)[:2]
    assert np.array_equal(a[:8, :8], pa)
    assert np.array_equal(a[:8, [ie, it]], pb)


def test_position_limits_hold_for_saturated_commands(ac, plant, cruise_op):
    """A command far past the limits drives the actuator to the limit, never past it."""
    lim = ac.const["limits"]
    de_max, de_min = math.radians(lim["max_elevator"]), math.radians(lim["min_elevator"])
    for cmd, lo, hi in ((5.0, de_max - 0.02, de_max), (-5.0, de_min, de_min + 0.02)):
        rates, targets = actuator_rates(ac.const, {"delta_e": 0.0, "delta_T": 0.5},
                                        {"delta_e_cmd": cmd, "delta_T_cmd": 7.0})
        assert lo <= float(targets["delta_e_target"]) <= hi
        assert 0.98 <= float(targets["delta_T_target"]) <= 1.0
    rates, targets = actuator_rates(ac.const, {"delta_e": 0.0, "delta_T": 0.5},
                                    {"delta_e_cmd": 0.0, "delta_T_cmd": -3.0})
    assert 0.0 <= float(targets["delta_T_target"]) <= 0.02
    # integrate the lag alone from inside the limits with a saturating command
    pos = ca.SX.sym("pos", 2)
    cmd = ca.SX.sym("cmd", 2)
    r, _ = actuator_rates(ac.const, {"delta_e": pos[0], "delta_T": pos[1]},
                          {"delta_e_cmd": cmd[0], "delta_T_cmd": cmd[1]})
    sim = ca.integrator("lag", "cvodes", {"x": pos, "p": cmd, "ode": ca.vertcat(r["delta_e"],
                                                                             r["delta_T"])},
                        0.0, np.linspace(0.05, 10.0, 200), {"abstol": 1e-12, "reltol": 1e-12})
    traj = np.array(sim(x0=[0.0, 0.5], p=[2.0, 3.0])["xf"])
    assert np.all(traj[0] <= de_max + 1e-9) and np.all(traj[1] <= 1.0 + 1e-9)
    assert traj[0, -1] == pytest.approx(de_max, abs=0.01)
    assert traj[1, -1] == pytest.approx(1.0, abs=0.01)


def test_rate_limit_where_the_data_gives_one(ac):
    assert ac.const["actuators"]["elevator_rate_limit"] == 40.0  # [deg/s], aircraft.toml
    const = {k: dict(v) for k, v in ac.const.items()}
    const["actuators"]["elevator_rate_limit"] = 30.0
    rates, _ = actuator_rates(const, {"delta_e": 0.0, "delta_T": 0.5},
                              {"delta_e_cmd": math.radians(15.0), "delta_T_cmd": 0.5})
    assert 0.99 * math.radians(30.0) < float(rates["delta_e"]) < math.radians(30.0)
    # without the key there is no limit: the plain lag
    del const["actuators"]["elevator_rate_limit"]
    free, _ = actuator_rates(const, {"delta_e": 0.0, "delta_T": 0.5},
                             {"delta_e_cmd": math.radians(15.0), "delta_T_cmd": 0.5})
    tau = const["actuators"]["elevator_time_constant"]
    assert float(free["delta_e"]) == pytest.approx(math.radians(15.0) / tau, rel=1e-4)
    # a small step is not slowed: the limiter has unit slope at rest
    small, _ = actuator_rates(const, {"delta_e": 0.0, "delta_T": 0.5},
                              {"delta_e_cmd": 1e-5, "delta_T_cmd": 0.5})
    tau = const["actuators"]["elevator_time_constant"]
    assert float(small["delta_e"]) == pytest.approx(1e-5 / tau, rel=1e-6)


def test_actuated_plant_is_smooth(ac):
    plant = ActuatedPlant(ac)
    assert nonsmooth_operations(plant.f) == []
    assert nonsmooth_operations(plant.outputs) == []


def test_commands_and_states_are_named_vectors():
    assert COMMANDS.unit("delta_e_cmd") == "rad"
    assert ACTUATED_STATES.unit("delta_T") == "-"


@pytest.mark.parametrize("speed, altitude", [(110.0, 3000.0), (140.0, 6000.0), (85.0, 500.0)])
def test_design_plant_from_jacobians_agrees_with_hand_assembly(ac, speed, altitude):
    """tuning's design plant is a block of the actuated plant's Jacobians; it agrees with
    the airframe Jacobian and the two lags assembled by hand."""
    op = trim(ac, speed=speed, altitude=altitude, mass=ac.default_mass())
    pp = point_plant(ac, op, DEFAULT_SPEC)
    a, b, c, d = matrices(ac, op.x, op.u, op.p)
    idx = [STATE_NAMES.index(s) for s in ("u", "w", "q", "theta")]
    rows = [LIN_OUTPUTS.index(k) for k in ("theta", "q", "thrust")]
    assert np.array_equal(pp.a_air, a[np.ix_(idx, idx)])
    assert np.array_equal(pp.b_air, b[idx, :])
    assert np.array_equal(pp.c_air, c[np.ix_(rows, idx)])
    assert np.array_equal(pp.d_air, d[rows, :])
    assert pp.thrust_gain_n == d[LIN_OUTPUTS.index("thrust"), 1]
    hand = replace(pp, a_act=None, b_act=None, c_act=None)  # assembled from the blocks
    w = np.logspace(-2, 2, 30)
    g1, g2 = pp.augmented().freqresp(w), hand.augmented().freqresp(w)
    assert np.max(np.abs(g1 - g2) / (np.abs(g2) + 1e-9)) < 1e-3
