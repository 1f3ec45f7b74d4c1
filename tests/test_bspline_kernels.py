"""The tables' C kernels (hera_sym.core.bspline_kernels): the same cubic B-splines as CasADi's
interpolants, values and Jacobians, in every table group the closed loop reads; the
compiled closed loop calls them and nothing else of C; and the simulator flies the same
trajectory with them as on CasADi's virtual machine."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from graph_check import nonsmooth_operations

from hera_sym.core import bspline_kernels as bk
from hera_sym.core.cbuild import find_compiler
from hera_sym.model.tables import TableSet
from hera_sym.sim.scenarios import load_scenario
from hera_sym.sim.simulator import Simulator, simulator


def _table_sets(ac):
    cl = simulator(ac).cl
    return {"plant": ac.tables, "envelope": cl.envelope.tables, "gains": cl.gains}


def _groups(ts):
    """The distinct interpolants of a TableSet (one per group of tables)."""
    seen = {}
    for fun, _ in ts.interpolants.values():
        seen.setdefault(hash(fun), fun)
    return list(seen.values())


def _evaluated(fun):
    """(value, Jacobian) of fun's kernels, compiled for the test (CasADi's jit on a wrapper
    that inlines the kernels' C)."""
    val, jac = bk.kernel(fun)
    x = ca.SX.sym("x", fun.size1_in(0))
    cc = find_compiler()  # the one hera compiles with (a clear error when there is none)
    return ca.Function(f"probe_{fun.name()}", [x], [val(x), jac(x, 0)],
                       {"jit": True, "compiler": "shell", "jit_cleanup": True,
                        "jit_options": {"compiler": cc[0], "flags": ["-O1", *cc[1:]]}})


@pytest.mark.parametrize("which", ["plant", "envelope", "gains"])
def test_kernels_equal_the_interpolants_in_value_and_jacobian(ac, which, tmp_path,
                                                              monkeypatch):
    monkeypatch.chdir(tmp_path)  # CasADi's jit writes its files in the current folder
    rng = np.random.default_rng(7)
    for fun in _groups(_table_sets(ac)[which]):
        _, axes, values = bk._TABLES[hash(fun)]
        probe, jac = _evaluated(fun), fun.jacobian()
        lo = np.array([a[0] for a in axes])
        hi = np.array([a[-1] for a in axes])
        scale = np.abs(values).max()
        worst_v, worst_j, jac_scale = 0.0, 0.0, 0.0
        # random points, the breakpoints themselves (span edges) and the ends
        points = [lo + (hi - lo) * rng.random(len(axes)) for _ in range(60)]
        points += [np.array([a[min(k, len(a) - 1)] for a in axes]) for k in range(0, 80, 7)]
        points += [lo, hi]
        for q in points:
            v, j = probe(q)
            worst_v = max(worst_v, float(np.abs(v.full() - fun(q).full()).max()))
            ref = jac(q, 0).full()
            worst_j = max(worst_j, float(np.abs(j.full() - ref).max()))
            jac_scale = max(jac_scale, float(np.abs(ref).max()))
        # the same coefficients (the VM's B-spline and the kernel): rounding apart
        assert worst_v <= 4e-15 * scale, (fun.name(), worst_v / scale)
        assert worst_j <= 1e-13 * jac_scale, (fun.name(), worst_j / jac_scale)


def test_kernel_jacobian_is_the_derivative_of_its_value(ac, tmp_path, monkeypatch):
    """Against central differences of the kernel itself, on the 3-D thrust table."""
    monkeypatch.chdir(tmp_path)
    fun = ac.tables.interpolants["thrust"][0]
    probe = _evaluated(fun)
    _, axes, _ = bk._TABLES[hash(fun)]
    q = np.array([a[0] + 0.37 * (a[-1] - a[0]) for a in axes])
    h = np.array([1e-6 * (a[-1] - a[0]) for a in axes])
    fd = [(probe(q + h[k] * e)[0].full() - probe(q - h[k] * e)[0].full()).ravel() / (2 * h[k])
          for k, e in enumerate(np.eye(len(axes)))]
    np.testing.assert_allclose(probe(q)[1].full(), np.column_stack(fd), rtol=1e-6)


def test_multi_output_groups_read_each_table(ac):
    """A group's outputs are its tables in order, each the value of its own data."""
    for name in ("CL", "CD", "CM", "P_TE_max", "P_EM_max"):
        tab = ac.dataset.tables[name]
        idx = tuple(len(a) // 3 for a in tab.axes)
        at = [a[i] for a, i in zip(tab.axes, idx, strict=True)]
        assert float(ac.tables.raw(name, at)) == pytest.approx(tab.values[idx], rel=1e-12,
                                                               abs=1e-12)
    fun, k = ac.tables.interpolants["CD"]
    assert (fun.name(), k) == ("CL_CD_CM", 1)
    assert fun is ac.tables.interpolants["CM"][0]


def test_the_compiled_closed_loop_calls_the_kernels_and_no_other_c(ac):
    funs = simulator(ac).generated_functions()
    for f in funs:
        embedded = [g for g in f.find_functions() if g.class_name() == "JitFunction"]
        assert embedded and all(bk.is_kernel(g) for g in embedded), f.name()
        assert not any(bk.is_registered(g) or "Interpolant" in g.class_name()
                       for g in f.find_functions())  # no table but through its kernel
    # a C function that is not a kernel cannot be walked: the proof refuses it
    x = ca.SX.sym("x")
    foreign = ca.Function.jit("foreign", "r[0] = x[0] < 0 ? 0 : x[0];", ["x"], ["r"],
                              {"jit": False})
    problems = nonsmooth_operations(ca.Function("g", [x], [foreign(x)]))
    assert problems and "JitFunction" in problems[0]


def test_kernels_fly_the_virtual_machines_trajectory(ac):
    """The compiled simulator (kernels) and CasADi's VM (its interpolants) on the
    decoupling-speed scenario: the same trajectory."""
    compiled = simulator(ac, driver="casadi")  # the same integrator as the VM's
    assert compiled.compiled
    vm = Simulator(compiled.cl, jit=False)
    sc = load_scenario("decoupling-speed")
    a, b = compiled.run(sc), vm.run(sc)
    # 1e-11 m apart here (as with the interpolants compiled): the same right-hand side to
    # rounding, so CVODES takes the same steps
    for name, tol in (("z_E", 1e-7), ("x_E", 1e-7), ("u", 1e-8), ("w", 1e-8)):  # m, m/s
        gap = np.abs(a.state(name) - b.state(name)).max()
        assert gap < tol, (name, gap)


def test_a_table_set_registers_its_data(ac):
    ts = TableSet({"CL": ac.dataset.tables["CL"]})
    fun, k = ts.interpolants["CL"]
    assert bk.is_registered(fun) and k == 0
    _, axes, values = bk._TABLES[hash(fun)]
    assert values.shape == (*ac.dataset.tables["CL"].values.shape, 1)


def test_single_tables_read_the_grouped_values_to_the_last_bit(ac):
    """``TableSet(grouped=False)`` (the mission NLP's tables): one B-spline a table, the
    grouped B-splines' values exactly, at random points inside each table."""
    from hera_sym.optimize.mission_model import single_tables

    single = single_tables(ac)
    rng = np.random.default_rng(7)
    for name in ("CL", "CD", "CM", "P_TE_max", "P_EM_max"):
        fun, _ = single.interpolants[name]
        assert fun.name() == name and fun is not ac.tables.interpolants[name][0]
        tab = ac.dataset.tables[name]
        for _ in range(20):
            at = [rng.uniform(a[0], a[-1]) for a in tab.axes]
            assert float(single.raw(name, at)) == float(ac.tables.raw(name, at))


def test_a_graph_the_swap_cannot_take_apart_keeps_casadis_interpolants(ac):
    """A call of several inputs (here a two-input function around a table) is left as it
    is: the function comes back unchanged, still smooth, still evaluable."""
    fun = ac.tables.interpolants["CL"][0]
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    two = ca.Function("two", [a, b], [fun(ca.vertcat(a, b))[0]], {"never_inline": True})
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [two(x[0], x[1])])
    assert bk.kernels_of(f) is f
    x0 = [4.0, -2.0]
    assert float(bk.kernels_of(f)(x0)) == float(fun(x0)[0])
    # the same table called directly is swapped
    g = ca.Function("g", [x], [fun(x)[0]])
    assert bk.kernels_of(g) is not g
    assert any(bk.is_kernel(h) for h in bk.kernels_of(g).find_functions())


def test_outside_its_knots_a_kernel_holds_the_edge_value(ac, tmp_path, monkeypatch):
    """Beyond an edge (never queried: the clips keep every query inside) the value is the
    edge's and its derivative along that axis 0, consistently; along the others it is the
    edge's derivative."""
    monkeypatch.chdir(tmp_path)
    fun = ac.tables.interpolants["CL"][0]
    probe = _evaluated(fun)
    _, axes, _ = bk._TABLES[hash(fun)]
    inside = np.array([axes[0][-1], 0.3 * axes[1][0] + 0.7 * axes[1][-1]])
    for beyond in (inside + [5.0, 0.0], inside + [500.0, 0.0]):
        v, j = probe(beyond)
        v_edge, j_edge = probe(inside)
        np.testing.assert_array_equal(v.full(), v_edge.full())
        assert np.all(j.full()[:, 0] == 0.0)
        np.testing.assert_array_equal(j.full()[:, 1], j_edge.full()[:, 1])


def test_the_kernels_code_keys_the_compiled_libraries(ac, monkeypatch):
    """The libraries are keyed by their key functions' C (CasADi's interpolants) and by the
    source of the code that writes the kernels and the Jacobians: a change there compiles
    them again instead of loading a library with the old kernels."""
    import hashlib
    import sys
    from pathlib import Path

    from hera_sym.core import call_jacobian, jit

    x = ca.SX.sym("x")
    f = ca.Function("key", [x], [ca.sin(x)])
    folder, cc = Path("/nowhere"), ["cc"]
    assert jit._library_path(folder, "s", f, cc, "a") != jit._library_path(folder, "s", f, cc,
                                                                           "b")
    assert jit._library_path(folder, "s", f, cc, "a") == jit._library_path(folder, "s", f, cc,
                                                                           "a")
    # the key function is read whole: the same graph built again keys the same library, a
    # changed constant (a table's data is one) or a changed name another
    y = ca.SX.sym("x")
    same = ca.Function("key", [y], [ca.sin(y)])
    assert jit._library_path(folder, "s", same, cc, "a") == jit._library_path(folder, "s", f,
                                                                              cc, "a")
    for other in (ca.Function("key", [y], [ca.sin(1.0000000001 * y)]),
                  ca.Function("key2", [y], [ca.sin(y)])):
        assert jit._library_path(folder, "s", other, cc, "a") != \
            jit._library_path(folder, "s", f, cc, "a")
    made = hashlib.sha256(Path(bk.__file__).read_bytes()
                          + Path(call_jacobian.__file__).read_bytes()
                          + sys.byteorder.encode()).hexdigest()[:16]
    assert bk.SOURCE_KEY == made
    # the simulator asks for its libraries with that salt
    from hera_sym.sim import simulator as sim_module

    sim = simulator(ac)  # before the patch (built here, it would be cached uncompiled)
    asked = []
    monkeypatch.setattr(sim_module, "compiled_libraries",
                        lambda specs, salt="", optional=(), stable=None: asked.append(salt))
    assert sim_module._compiled_closed_loop(sim.cl, *sim._sources) is None
    assert asked == [bk.SOURCE_KEY]


def test_the_coefficients_bytes_in_the_c_source_are_the_doubles_exactly():
    """The coefficient array is written as its bytes in a string literal (the compiler reads
    it faster than decimals): decoding that literal gives back every double to the bit,
    signed zeros, subnormals and the largest ones among them."""
    import codecs
    import re

    values = np.array([0.0, -0.0, 1.0, -2.5, 5e-324, 2.2250738585072014e-308,
                       1.7976931348623157e308, 1.0 / 3.0, -123456.789e-7, np.pi])
    src = bk._bytes_array("hk_c", values)
    (lit,) = re.findall(r'\{"(.*)"\}', src)
    raw = codecs.escape_decode(lit.encode())[0]
    assert len(raw) == 8 * values.size and f"double v[{values.size}]" in src
    assert f"char b[{8 * values.size + 1}]" in src  # room for the NUL: C++ compilers too
    back = np.frombuffer(raw, dtype=np.float64)
    assert back.tobytes() == values.tobytes()


def test_every_shipped_table_s_bspline_reads_its_data_to_rounding(ac):
    """The tables' B-splines (hera_sym.model.tables.bspline_interpolant: coefficients fitted
    axis by axis) pass through their data within 1e-15 of each table's largest value, at
    every breakpoint of every plant, envelope and gain table (CasADi's own fit, replaced,
    was up to 1.2e-13 off)."""
    for which, ts in _table_sets(ac).items():
        for fun in _groups(ts):
            _, axes, values = bk._TABLES[hash(fun)]
            grid = np.meshgrid(*axes, indexing="ij")
            points = np.array([g.ravel() for g in grid])  # one column a breakpoint
            got = np.array(fun.map(points.shape[1])(points)).T  # [points, outputs]
            want = values.reshape(points.shape[1], -1) if values.ndim > len(axes) else \
                values.reshape(-1, 1)
            worst = np.abs(got - want).max() / np.abs(values).max()
            assert worst <= 1e-15, (which, fun.name(), worst)
