"""Jacobians and reverse derivatives through the tables' calls (hera_sym.core.call_jacobian):
the same numbers as CasADi's own, from one call of each table's Jacobian instead of one per
direction."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from hera_sym.control.closed_loop import SETPOINTS
from hera_sym.control.parameters import CONTROLLER
from hera_sym.core.call_jacobian import (
    NotSeparable,
    call_jacobians,
    jacobian_function,
    reverse_function,
)
from hera_sym.model.plant import PARAMS
from hera_sym.sim.simulator import SIM_PARAMS, _dae_plain, simulator


def _calls(f):
    """Names of the functions an SX function calls, with repeats."""
    nodes = f.instructions_sx()
    return [nodes[k].which_function().name() for k in range(f.n_instructions())
            if f.instruction_id(k) == ca.OP_CALL]


@pytest.fixture(scope="module")
def plain(ac):
    sim = simulator(ac)
    _, pp, span = sim._sources
    return sim, _dae_plain(sim.cl, pp, span)


def test_a_table_of_a_table_is_differentiated_through_both():
    table = ca.interpolant("T", "bspline", [np.linspace(0, 1, 6), np.linspace(-1, 1, 5)],
                           np.sin(np.arange(30.0)))
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p")
    y = table(ca.vertcat(x[0] ** 2, ca.tanh(x[1]))) * x[0]
    z = table(ca.vertcat(0.5 + 0.1 * y, x[1] / 3)) * p  # its argument holds the first call
    f = ca.Function("f", [x, p], [ca.vertcat(y, z)], ["x", "p"], ["o"])
    mine = ca.Function("mine", [x, p], [call_jacobians(f, ["o"], "x")["o"]])
    ref = ca.Function("ref", [x, p], [ca.jacobian(f(x, p), x)])
    for point in ([0.3, 0.4], [0.8, -0.7], [0.1, 0.9]):
        np.testing.assert_allclose(np.array(mine(point, 2.0)), np.array(ref(point, 2.0)),
                                   rtol=1e-12, atol=1e-12)


def test_the_closed_loops_jacobian_equals_casadis_with_fewer_calls(plain):
    sim, f = plain
    jac = jacobian_function(f, "x")
    assert jac.name() == "jac_cl_dae" and jac.name_out() == f.jacobian().name_out()
    assert jac.nnz_out("jac_ode_p") == 0  # the parameters are not differentiated
    ref = f.jacobian()
    c = sim.controller()
    for speed, altitude, mass, h_c, v_c in ((100.0, 3000.0, 24000.0, 3100.0, 105.0),
                                            (80.0, 500.0, 27000.0, 2000.0, 90.0),
                                            (150.0, 7000.0, 23000.0, 6800.0, 140.0)):
        x0, op = sim.initial_state(speed, altitude, mass, c)
        x0 = x0 * (1.0 + 0.01 * np.sin(np.arange(x0.size)))  # off the trim: every term acts
        pp = SIM_PARAMS.pack({**SETPOINTS.unpack(SETPOINTS.pack({"h_c": h_c, "V_c": v_c})),
                              **CONTROLLER.unpack(c), **PARAMS.unpack(op.p), "span": 7.0})
        args = [0.0, x0, [], pp, [], 0, [], [], []]
        a = np.array(jac(*args)[jac.index_out("jac_ode_x")])
        b = np.array(ref(*args)[ref.index_out("jac_ode_x")])
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10 * np.abs(b).max())
    values = [n for n in _calls(f)]
    derivatives = [n for n in _calls(jac) if n.startswith("jac_")]
    assert sorted(derivatives) == sorted(f"jac_{n}" for n in values)  # one per value call
    casadis = [n for n in _calls(ref) if not n.startswith("jac_") and n not in values]
    assert len(casadis) > len(derivatives)  # CasADi's: one call per direction and sweep


def test_a_call_of_several_inputs_falls_back_to_casadis_jacobian():
    x = ca.SX.sym("x", 2)
    a, b = ca.MX.sym("a"), ca.MX.sym("b")
    two = ca.Function("two", [a, b], [a * ca.sin(b)], {"never_inline": True})
    f = ca.Function("f", [x], [two(x[0], x[1]) * x[0]], ["x"], ["o"])
    with pytest.raises(NotSeparable):
        call_jacobians(f, ["o"], "x")
    jac = jacobian_function(f, "x")
    ref = ca.Function("ref", [x], [ca.jacobian(f(x), x)])
    np.testing.assert_allclose(np.array(jac([0.3, 0.4], 0)), np.array(ref([0.3, 0.4])),
                               rtol=1e-14)


def _chained():
    """Two calls of one table, the second's argument holding the first, over two inputs."""
    table = ca.interpolant("T", "bspline", [np.linspace(0, 1, 6), np.linspace(-1, 1, 5)],
                           np.sin(np.arange(30.0)))
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    y = table(ca.vertcat(x[0] ** 2, ca.tanh(x[1]))) * x[0]
    z = table(ca.vertcat(0.5 + 0.1 * y, x[1] / 3)) * p[0] + p[1] * y
    return ca.Function("f", [x, p], [ca.vertcat(y, z), z * x[1]], ["x", "p"], ["o", "q"])


def test_a_reverse_derivative_through_chained_calls_equals_casadis():
    f = _chained()
    mine, ref = reverse_function(f), f.reverse(1)
    assert mine.name() == "adj1_f" and mine.name_in() == ref.name_in()
    assert mine.name_out() == ref.name_out()
    rng = np.random.default_rng(3)
    for point in ([0.3, 0.4], [0.8, -0.7], [0.1, 0.9]):
        args = [point, [2.0, -0.5], [0, 0], 0, rng.standard_normal(2), rng.standard_normal(1)]
        for a, b in zip(mine(*args), ref(*args), strict=True):
            np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-12, atol=1e-12)
    # one call of the table's Jacobian per value call, CasADi's one per direction and sweep
    assert sum(n.startswith("jac_") for n in _calls(mine)) == 2
    assert sum(n.startswith("adj") or n.startswith("fwd") for n in _calls(ref)) > 0


def test_the_tuning_phases_reverse_derivative_equals_casadis(plain, ac):
    """The tuner's phase (closed loop and cost integrands): every adjoint output, on the
    interpolants (CasADi's virtual machine), at an off-trim point with random seeds."""
    from hera_sym.optimize.tecs_cost import PHASE_PARAMS, phase_dae

    sim, _ = plain
    f = phase_dae(sim.cl)
    mine, ref = reverse_function(f), f.reverse(1)
    c = sim.controller()
    x0, op = sim.initial_state(100.0, 3000.0, 24000.0, c)
    x0 = x0 * (1.0 + 0.01 * np.sin(np.arange(x0.size)))
    pp = np.array(PHASE_PARAMS.pack({"h_c": 3100.0, "V_c": 105.0, **CONTROLLER.unpack(c),
                                     **PARAMS.unpack(op.p), "h_scale": 1.0, "V_scale": 0.2,
                                     "track_h": 1.0, "track_V": 0.0, "hold_h": 0.0,
                                     "hold_V": 1.0, "h_dir": 1.0,
                                     "stall_sharpness": 200.0, "theta_min": -0.09,
                                     "theta_max": 0.26, "gamma_min": -0.09,
                                     "gamma_max": 0.21, "angle_tolerance": 0.017,
                                     "elevator_rate_ref": 0.035, "throttle_rate_ref": 0.05,
                                     "span": 90.0})).ravel()
    nominal = f(0.0, x0, [], pp, [])
    rng = np.random.default_rng(5)
    seeds = [rng.standard_normal(f.nnz_out(i)) for i in range(f.n_out())]
    args = [0.0, x0, [], pp, [], *nominal, *seeds]
    for name, a, b in zip(ref.name_out(), mine(*args), ref(*args), strict=True):
        a, b = np.array(a).ravel(), np.array(b).ravel()
        if b.size:
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12 * np.abs(b).max(),
                                       err_msg=name)


def test_two_tables_of_one_name_are_differentiated_each_by_its_own_jacobian():
    a = ca.interpolant("T", "bspline", [np.linspace(0, 1, 6)], np.sin(np.arange(6.0)))
    b = ca.interpolant("T", "bspline", [np.linspace(0, 1, 6)], np.cos(3 * np.arange(6.0)))
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [a(x) + b(x ** 2)], ["x"], ["o"])
    jac, ref_jac = jacobian_function(f, "x"), f.jacobian()
    rev, ref_rev = reverse_function(f), f.reverse(1)
    for point in (0.2, 0.55, 0.9):
        np.testing.assert_allclose(float(jac(point, 0)), float(ref_jac(point, 0)), rtol=1e-12)
        np.testing.assert_allclose(float(rev(point, 0, 1.0)), float(ref_rev(point, 0, 1.0)),
                                   rtol=1e-12)
