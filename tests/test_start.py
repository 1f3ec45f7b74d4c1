"""The run's start on the compiled library (hera_sym.sim.start) against the same solves on
CasADi's VM: the same trims and bumpless starts to rounding, the same refusals, the same
Jacobians; and a run from the compiled start flies the run from the VM's."""

import numpy as np
import pytest
from readme import assert_quoted

from hera_sym.analysis import equilibrium as eq
from hera_sym.analysis.trim import RESIDUAL_TOL, trim
from hera_sym.control.closed_loop import CL_STATES, SETPOINTS, StartError
from hera_sym.core.errors import TrimError
from hera_sym.model.atmosphere import density
from hera_sym.sim import start
from hera_sym.sim.scenarios import load_scenario, shipped_scenarios
from hera_sym.sim.simulator import Simulator, simulator

# where a trim is flown: speeds [m/s], altitudes [m], masses [kg] of the shipped envelope
POINTS = [(v, h, m) for v in (100.0, 115.0, 130.0, 150.0) for h in (500.0, 3000.0, 7000.0)
          for m in (23000.0, 26500.0)]


@pytest.fixture(scope="module")
def sim(ac):
    s = simulator(ac, outputs=())
    if s._compiled_start is None:
        pytest.fail("the compiled simulator has no compiled start")
    return s


def _vm_start(sim, speed, altitude, mass, c):
    op = trim(sim.cl.aircraft, speed=speed, altitude=altitude, mass=mass)
    return sim.cl.initial_state(op, c), op


def test_the_compiled_start_is_the_vm_s_to_rounding(sim):
    """Every start of the shipped envelope's corners: the state within 1e-12 (relative to
    each entry's scale, 1 for angles), the trim converged below the accepted residual, and
    its outputs within 1e-10 relative."""
    c = sim.controller()
    worst = 0.0
    for v, h, m in POINTS:
        x_c, op_c = sim.initial_state(v, h, m, c)
        x_v, op_v = _vm_start(sim, v, h, m, c)
        assert op_c.success and op_c.residual_norm < RESIDUAL_TOL
        gap = np.abs(x_c - x_v) / np.maximum(np.abs(x_v), 1.0)
        worst = max(worst, float(gap.max()))
        for key, val in op_v.outputs.items():
            assert op_c.outputs[key] == pytest.approx(val, rel=1e-10, abs=1e-10), key
        assert op_c.warnings == op_v.warnings and op_c.advisories == op_v.advisories
    assert worst < 1e-12
    assert_quoted("a start agrees with the same solves on CasADi's VM (`hera-sym trim`, "
                  "`ClosedLoop.initial_state`) to 1e-12 in each state (relative above 1, "
                  "absolute below), not to the bit")


def test_the_simulator_starts_on_the_compiled_calls_alone(sim, monkeypatch):
    """With the VM's trim and bumpless calls made to fail, the simulator's start still runs:
    it reads none of them."""
    def vm(*_, **__):
        raise AssertionError("the VM's start was called")

    monkeypatch.setattr(eq, "rootfinder_call", vm)
    monkeypatch.setattr(eq, "post_call", vm)
    monkeypatch.setattr(type(sim.cl), "_start_calls", vm)
    x0, op = sim.initial_state(105.0, 3000.0, 26000.0, sim.controller())
    assert op.success and np.all(np.isfinite(x0))


def test_the_compiled_bumpless_start_zeroes_every_rate(sim):
    c = sim.controller()
    x0, op = sim.initial_state(105.0, 3000.0, 26000.0, c)
    r = SETPOINTS.pack({"h_c": 3000.0, "V_c": 105.0})
    xdot = CL_STATES.view(np.array(sim.cl.f(x0, r, c, op.p)[0]).ravel())
    for name in ("u", "w", "q", "theta", "delta_e", "delta_T", "xi_e", "xi_dT"):
        assert abs(xdot[name]) < 1e-9, name


def test_the_compiled_start_refuses_what_the_vm_refuses(sim):
    """Below the stall: the same TrimError; at 73.22 m/s (a pitch beyond theta_c_max): the
    same StartError message."""
    c = sim.controller()
    ac = sim.cl.aircraft
    with pytest.raises(TrimError) as vm:
        trim(ac, speed=40.0, altitude=3000.0, mass=26000.0)
    with pytest.raises(TrimError) as comp:
        sim.initial_state(40.0, 3000.0, 26000.0, c)
    assert str(comp.value) == str(vm.value) and comp.value.limit == vm.value.limit == "stall"
    msgs = []
    for start_of in (lambda: _vm_start(sim, 73.22, 3000.0, ac.default_mass(), c),
                     lambda: sim.initial_state(73.22, 3000.0, ac.default_mass(), c)):
        with pytest.raises(StartError) as err:
            start_of()
        msgs.append(str(err.value))
    assert msgs[0] == msgs[1] and "theta_c_max" in msgs[0]


def test_the_library_s_jacobians_are_the_vm_s(sim):
    """The trim's and the bumpless start's residual Jacobians in the library (what CasADi's
    Newton solves read) equal CasADi's own on the VM to 1e-9 relative."""
    import casadi as ca
    ac, c = sim.cl.aircraft, sim.controller()
    path = sim._start_library
    x0, op = sim.initial_state(120.0, 4000.0, 25000.0, c)
    pp = eq.pack_op("speed", {"V": 120.0, "gamma": 0.0, "altitude": 4000.0,
                              "m_ker": op.x[6], "m_H2": op.x[7]}, op.p)
    zf = eq.pack_free("speed", {"alpha": op.alpha, "delta_e": op.elevator,
                                "delta_T": op.throttle})
    vm_r = eq.residual_function(ac, "speed")
    par = np.concatenate([x0[:10], SETPOINTS.pack({"h_c": 4000.0, "V_c": 120.0}), c, op.p])
    vm_g = sim.cl.start_residual()
    for vm, args in ((vm_r, (zf, pp)), (vm_g, (x0[10:], par))):
        ref = np.array(vm.jacobian()(*args, 0)[0])  # d residual / d unknowns
        mine = np.array(ca.external(f"jac_{vm.name()}", path)(*args, 0)[0])
        assert ref.shape == (vm.size1_out(0), vm.size1_in(0)) == mine.shape
        assert np.allclose(mine, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_a_run_from_the_compiled_start_flies_the_vm_s(ac, sim):
    """Every shipped scenario from the compiled start and from the VM's (the state given):
    the same points, errors and notes, within a centimetre and 1 mm/s (the mission, the
    longest, moves by millimetres: CVODE's steps follow the start's last bits)."""
    c = sim.controller()
    for name in shipped_scenarios():
        sc = load_scenario(name)
        mass = sc.mass_kg if sc.mass_kg is not None else ac.default_mass()
        x_vm, _ = _vm_start(sim, sc.speed_mps, sc.altitude_m, mass, c)
        a, b = sim.run(sc, c), sim.run(sc, c, x0=x_vm)
        assert a.error == b.error == "" and a.notes == b.notes and np.array_equal(a.t, b.t)
        assert np.max(np.abs(a.y["h"] - b.y["h"])) < 1e-2, name
        assert np.max(np.abs(a.y["V"] - b.y["V"])) < 1e-3, name
    assert_quoted("the shipped scenarios flown from the two starts stay within a centimetre "
                  "and 1 mm/s of each other")


def test_without_the_library_the_start_is_the_vm_s(ac):
    """A simulator on the VM (jit off) starts on the VM: the very trim() and initial_state."""
    vm = Simulator(simulator(ac, outputs=()).cl, jit=False, driver="casadi")
    assert vm._compiled_start is None
    c = vm.controller()
    x, _ = vm.initial_state(105.0, 3000.0, 26000.0, c)
    assert np.array_equal(x, _vm_start(vm, 105.0, 3000.0, 26000.0, c)[0])


def test_the_start_unit_holds_each_residual_with_its_jacobian(ac, sim):
    (unit, funs), = start.units(sim.cl, sim._start_fn)
    names = [f.name() for f in funs]
    assert unit == start.UNIT
    assert names[:2] == ["trim_residual_speed", "jac_trim_residual_speed"]
    assert names[3:5] == ["cl_init_residual", "jac_cl_init_residual"]


def test_the_guess_s_density_of_one_point_is_the_array_s_to_the_bit():
    h = np.linspace(-500.0, 20000.0, 4001)
    assert np.array_equal(np.array([density(float(a)) for a in h]),
                          np.asarray(density(h), float).ravel())


def test_a_start_library_that_does_not_build_leaves_the_start_on_the_vm(ac, monkeypatch):
    """A compile failure of the start's unit alone: a warning, the closed loop compiled with
    its driver, and every start on the VM (the very trim() and initial_state)."""
    cl = simulator(ac, outputs=()).cl  # built (and cached) before the patch
    monkeypatch.setattr(start, "library_key", lambda cl, outs: "a start no cache holds")
    monkeypatch.setattr(start, "units", lambda cl, outs: iter([(start.UNIT, "not C at all")]))
    with pytest.warns(UserWarning, match="going on without it"):
        s = Simulator(cl, outputs=())
    assert s.compiled and s.driver == "direct" and s._compiled_start is None
    c = s.controller()
    x, _ = s.initial_state(105.0, 3000.0, 26000.0, c)
    assert np.array_equal(x, _vm_start(s, 105.0, 3000.0, 26000.0, c)[0])
    assert s.run(load_scenario("decoupling-speed"), c).error == ""
