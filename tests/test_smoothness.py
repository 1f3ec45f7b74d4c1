"""The smoothness proof covers everything that is integrated or exported, not only the
closed-loop function: the functions the compiled library is generated from (ODE, Jacobian,
outputs), the start's library, the bumpless-start residual, the tuner's cost integrands, and
the FMU's model, forward-derivative and check functions; and the walk reaches every embedded
function, also several of the same name."""

from __future__ import annotations

import casadi as ca
import pytest
from graph_check import nonsmooth_operations

from hera_sym.control.closed_loop import closed_loop
from hera_sym.optimize.tecs_cost import COST_SETTINGS, compiled_phase_functions, cost_integrands
from hera_sym.sim.simulator import simulator


def test_the_walk_reaches_embedded_functions_of_the_same_name():
    """Two different embedded functions both named ``wrapper`` (as CasADi names the
    B-spline wrappers): a switch in either one is found, also nested."""
    x, X = ca.SX.sym("x"), ca.MX.sym("X")
    smooth = ca.Function("wrapper", [x], [ca.sin(x)])
    switch = ca.Function("wrapper", [x], [ca.fmin(x, 1.0)])
    for f in (ca.Function("f", [X], [smooth(X) + switch(X)]),
              ca.Function("g", [X], [switch(smooth(X))]),
              ca.Function("h", [X], [ca.Function("outer", [X], [switch(X)])(smooth(X))])):
        assert any("OP_FMIN" in p for p in nonsmooth_operations(f)), f.name()
    assert nonsmooth_operations(ca.Function("k", [X], [smooth(smooth(X))])) == []


def test_the_compiled_closed_loop_is_generated_from_smooth_functions(ac):
    """The shared libraries hold the C code of exactly these four functions (their cache keys
    are their sources): the ODE in CVODES' signature, its Jacobian, the outputs and the table
    queries."""
    sim = simulator(ac)
    funs = sim.generated_functions()
    assert [f.name() for f in funs] == ["cl_dae", "jac_cl_dae", "sim_y", "sim_q"]
    for f in funs:
        assert nonsmooth_operations(f) == [], f.name()


def test_the_compiled_start_is_generated_from_smooth_functions(ac):
    """The start's library (hera_sym.sim.start): the trim's and the bumpless start's
    residuals with their Jacobians, the trim's outputs, the guess's and the start note's."""
    from hera_sym.sim import start

    sim = simulator(ac)
    ((_, funs),) = start.units(sim.cl, sim._start_fn)
    assert [f.name() for f in funs] == [
        "trim_residual_speed", "jac_trim_residual_speed", "trim_post_speed",
        "cl_init_residual", "jac_cl_init_residual", "cl_start_guess", "sim_start"]
    for f in funs:
        assert nonsmooth_operations(f) == [], f.name()


def test_the_compiled_tuning_phase_is_generated_from_smooth_functions(ac):
    """The tuner's library: the phase's dae with the cost integrands, its Jacobian (d/dx) and
    its reverse derivative (the adjoint's right-hand side)."""
    funs = compiled_phase_functions(closed_loop(ac))
    assert [f.name() for f in funs] == ["tuning_dae", "jac_tuning_dae", "adj1_tuning_dae"]
    for f in funs:
        assert nonsmooth_operations(f) == [], f.name()


def test_the_start_residual_and_the_tuner_integrands_are_smooth(ac):
    cl = closed_loop(ac)
    assert nonsmooth_operations(_start_residual(cl)) == []
    w = COST_SETTINGS.sym()
    q = ca.vertcat(*cost_integrands(cl, w).values())
    args = [cl.x_sym, cl.r_sym, cl.c_sym, cl.p_sym, w]
    assert nonsmooth_operations(ca.Function("integrands", args, [q])) == []
    assert nonsmooth_operations(ca.Function("integrands_x", args,
                                            [ca.jacobian(q, cl.x_sym)])) == []


def _start_residual(cl):
    y, x = cl.y_sym, cl.x_sym
    res = ca.vertcat(y["T_c"] - y["thrust"], y["theta_c"] - y["theta"], y["delta_e_cmd"],
                     y["delta_T_cmd"])
    return ca.Function("start", [x, cl.r_sym, cl.c_sym, cl.p_sym],
                       [res, ca.jacobian(res, x), ca.jacobian(res, cl.c_sym)])


@pytest.mark.parametrize("what", ["closed-loop", "plant"])
def test_the_fmu_functions_are_smooth(ac, what):
    from hera_sym.export import fmu

    model = fmu.closed_loop_model(ac) if what == "closed-loop" else fmu.plant_model(ac)
    for f in (model.function, model.forward, model.checks):
        assert nonsmooth_operations(f) == [], f.name()
