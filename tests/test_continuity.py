"""The plant's expression graph contains no non-smooth operation and no linear table."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from graph_check import call_count, embedded_interpolants, nonsmooth_operations

from hera_sym.core.smoothness import TABLE

PLANT_TABLES = {"CL", "CD", "CM", "P_TE_max", "P_EM_max", "Phi", "thrust", "fuel_kerosene",
                "fuel_hydrogen"}


@pytest.mark.parametrize("name", ["f", "outputs"])
def test_plant_graph_is_smooth(ac, name):
    fun = getattr(ac, name)
    assert fun.class_name() == "SXFunction"
    assert nonsmooth_operations(fun) == []


@pytest.mark.parametrize("name", ["f", "outputs"])
def test_plant_calls_only_bspline_tables(ac, name):
    fun = getattr(ac, name)
    assert call_count(fun) > 0  # the tables are embedded calls, so the check is not vacuous
    interps = embedded_interpolants(fun)
    assert interps, "no interpolant found"
    assert set(interps.values()) == {TABLE}  # hera's cubic B-splines, no linear table
    if name == "f":
        # every aerodynamic and propulsion table enters the right-hand side (tables on the
        # same breakpoints through their group's multi-output B-spline)
        held = {ac.tables.interpolants[n][0].name() for n in PLANT_TABLES}
        assert held <= set(interps)
        assert {"CL_CD_CM", "P_TE_max_P_EM_max"} <= held


def test_trim_residual_and_jacobians_are_smooth(ac):
    from hera_sym.analysis import equilibrium as eq
    from hera_sym.analysis.linearize import jacobian_function

    for fun in (eq.residual_function(ac, "speed"), jacobian_function(ac)):
        assert nonsmooth_operations(fun) == []


# -- negative and positive controls of the helper ------------------------------------------
def _sx(expr_builder, n=2):
    x = ca.SX.sym("x", n)
    return ca.Function("probe", [x], [expr_builder(x)])


@pytest.mark.parametrize(
    ("label", "builder"),
    [
        ("fmax", lambda x: ca.fmax(x[0], x[1])),
        ("fmin", lambda x: ca.fmin(x[0], x[1])),
        ("fabs", lambda x: ca.fabs(x[0]) + x[1]),
        ("sign", lambda x: ca.sign(x[0]) * x[1]),
        ("floor", lambda x: ca.floor(x[0]) + x[1]),
        ("if_else", lambda x: ca.if_else(x[0] > x[1], x[0], 2 * x[1])),
        ("comparison", lambda x: (x[0] < x[1]) * x[0]),
    ],
)
def test_helper_flags_nonsmooth_operations(label, builder):
    problems = nonsmooth_operations(_sx(builder))
    assert problems, label


def test_helper_flags_fmax_by_name():
    problems = nonsmooth_operations(_sx(lambda x: ca.fmax(x[0], x[1])))
    assert any("OP_FMAX" in p for p in problems)


def test_helper_flags_nested_nonsmooth_function():
    y = ca.SX.sym("y")
    inner = ca.Function("inner", [y], [ca.fabs(y)], {"never_inline": True})  # kept as a call
    x = ca.SX.sym("x")
    outer = ca.Function("outer", [x], [inner(x) * x])
    assert call_count(outer) == 1
    assert _scan_top_level_only(outer) == []  # the fabs is only inside the call
    problems = nonsmooth_operations(outer)
    assert any("inner" in p and "OP_FABS" in p for p in problems)
    xm = ca.MX.sym("x")
    outer_mx = ca.Function("outer_mx", [xm], [inner(xm) * xm])
    assert any("inner" in p and "OP_FABS" in p for p in nonsmooth_operations(outer_mx))


def _scan_top_level_only(fun):
    from graph_check import NONSMOOTH_OPS

    return [k for k in range(fun.n_instructions()) if fun.instruction_id(k) in NONSMOOTH_OPS]


def test_helper_flags_linear_interpolant_and_accepts_bspline():
    grid = np.linspace(0.0, 4.0, 6)
    lin = ca.interpolant("lin_table", "linear", [grid], grid**2)
    bsp = ca.interpolant("bsp_table", "bspline", [grid], grid**2)
    x = ca.SX.sym("x")
    with_lin = ca.Function("with_lin", [x], [lin(x) + bsp(x)])
    problems = nonsmooth_operations(with_lin)
    assert any("lin_table" in p and "LinearInterpolant" in p for p in problems)
    assert not any("bsp_table" in p for p in problems)
    with_bsp = ca.Function("with_bsp", [x], [ca.tanh(bsp(x)) + ca.sqrt(x * x + 1.0)])
    assert nonsmooth_operations(with_bsp) == []


def test_helper_flags_a_bspline_that_is_not_a_table_s(ac):
    """A ``casadi.bspline`` does not tell its degree: one that is not hera's (a linear one,
    say) is refused, a table's is not, and neither are its derivatives."""
    knots = [[0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 4.0]]
    xm = ca.MX.sym("x")
    linear = ca.Function("linear_bspline", [xm],
                         [ca.bspline(xm, ca.DM(np.arange(5.0)), knots, [1], 1, {})],
                         {"never_inline": True})
    x = ca.SX.sym("x", 2)
    assert any("linear_bspline" in p and "degree is not known" in p
               for p in nonsmooth_operations(ca.Function("probe", [x], [linear(x[0])])))
    table = ac.tables.interpolants["CL"][0]
    cd = table(ca.vertcat(x[0], x[1]))[1]
    assert nonsmooth_operations(ca.Function("probe", [x], [cd])) == []
    assert nonsmooth_operations(ca.Function("probe", [x], [ca.jacobian(cd, x)])) == []


def test_helper_accepts_smooth_replacements():
    from hera_sym.core.smooth import ramp, smooth_abs, smooth_clip, smooth_max, smooth_min, step

    fun = _sx(lambda x: ramp(x[0], 0.1) + smooth_max(x[0], x[1], 0.1)
              + smooth_min(x[0], x[1], 0.1) + smooth_clip(x[0], -1.0, 1.0, 0.1)
              + step(x[1], 0.2) + smooth_abs(x[0], 0.1))
    assert nonsmooth_operations(fun) == []


def test_helper_on_mx_function():
    x = ca.MX.sym("x", 2)
    smooth = ca.Function("mx_smooth", [x], [ca.sin(x[0]) * ca.exp(x[1])])
    assert nonsmooth_operations(smooth) == []
    rough = ca.Function("mx_rough", [x], [ca.fmax(x[0], x[1])])
    assert any("OP_FMAX" in p for p in nonsmooth_operations(rough))
