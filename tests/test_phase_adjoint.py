"""The tuner's phases on the CVODE phase driver (hera_sym.optimize.phase_adjoint,
hera_sym.sim.cvode.CvodePhase): the same final state, quadratures and adjoint as CasADi's
CVODES integrator; the reverse sweep along the kept trajectory or after running forward again;
failures and interrupts named; and the fallbacks to CasADi's integrator."""

from __future__ import annotations

import ctypes
import dataclasses
import signal
import subprocess

import casadi as ca
import numpy as np
import pytest

from hera_sym.core.cbuild import find_compiler
from hera_sym.core.jit import _c_source
from hera_sym.optimize import tecs_cost
from hera_sym.optimize.phase_adjoint import PhaseFunction
from hera_sym.optimize.tecs_cost import PHASE_PARAMS, TrainingCost, phase_libraries
from hera_sym.optimize.tecs_tuner import TuningProblem, load_training_set
from hera_sym.sim import cvode

TIGHT = {"abstol": 1e-11, "reltol": 1e-11}
NAMES = ("K", "K_TP", "K_TI")


@pytest.fixture(scope="module")
def problem(ac):
    return TuningProblem(ac, load_training_set())


def _phase_point(pb, j=0, k=0):
    """A state (the start's trim, the integrators at their guess) and the parameters of
    phase ``k`` of training scenario ``j``."""
    sc = pb.cost_data[j]
    r, w, span = sc["phases"][k]
    x0 = np.concatenate([sc["x_act"], sc["xi_guess"]])
    p = np.concatenate([np.asarray(r, float), pb.c, np.asarray(sc["p"], float),
                        np.asarray(w, float), [span]])
    assert p.size == len(PHASE_PARAMS)
    return x0, p


def _phase(pb, options=TIGHT, library=None):
    libs = phase_libraries(pb.cl)
    sens = [PHASE_PARAMS.names.index(n) for n in NAMES]
    return PhaseFunction("phase_under_test", libs["cvode"], library or libs["phase"],
                         {**tecs_cost.PHASE_OPTIONS, **options}, sens)


def _casadi_phase(pb, options=TIGHT):
    return tecs_cost.phase_integrator(pb.cl, options)


def test_the_driver_integrates_the_phase_as_casadis_cvodes(problem):
    x0, p = _phase_point(problem)
    ph = _phase(problem)
    xf, qf = (np.array(v).ravel() for v in ph(x0, p[ph.sens], p[ph.rest]))
    ref = _casadi_phase(problem)(x0=x0, p=p)
    np.testing.assert_allclose(xf, np.array(ref["xf"]).ravel(), rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(qf, np.array(ref["qf"]).ravel(), rtol=1e-7, atol=1e-12)
    counts = ph.drv.counts()["forward"]
    assert counts["steps"] > 100 and counts["rhs"] >= counts["steps"] and counts["jac"] >= 1


def _gradient_function(fun, nx, n_p):
    """d(w . [xf; qf])/d(x0, p) of a phase function fun(x0, p) -> (xf, qf) by CasADi's reverse
    mode (one sweep)."""
    x0, p = ca.MX.sym("x0", nx), ca.MX.sym("p", n_p)
    xf, qf = fun(x0, p)
    w = ca.MX.sym("w", xf.numel() + qf.numel())
    scalar = ca.dot(w, ca.vertcat(xf, qf))
    return ca.Function("g", [x0, p, w], [scalar, ca.gradient(scalar, x0),
                                         ca.gradient(scalar, p)])


def test_the_adjoint_is_casadis_adjoint(problem):
    """Random seeds on every output: the gradients in the initial state and the sensitive
    parameters agree with CVODES' adjoint (both interpolate the states between steps by cubic
    Hermite), at the default tolerances: with these seeds CVodeB stops at its step limit at
    1e-9 and tighter, while the driver goes on."""
    x0, p = _phase_point(problem)
    tol = {}
    ph = _phase(problem, tol)
    mine = _gradient_function(lambda x, q: ph(x, q[ph.sens.tolist()], q[ph.rest.tolist()]),
                              x0.size, p.size)
    integ = _casadi_phase(problem, tol)
    ref = _gradient_function(lambda x, q: (lambda s: (s["xf"], s["qf"]))(integ(x0=x, p=q)),
                             x0.size, p.size)
    w = np.random.default_rng(2).standard_normal(x0.size + 6)
    a, b = mine(x0, p, w), ref(x0, p, w)
    assert float(a[0]) == pytest.approx(float(b[0]), rel=1e-8)
    gx, gx_ref = np.array(a[1]).ravel(), np.array(b[1]).ravel()
    np.testing.assert_allclose(gx, gx_ref, rtol=1e-5, atol=1e-7 * np.abs(gx_ref).max())
    gp, gp_ref = np.array(a[2]).ravel()[ph.sens], np.array(b[2]).ravel()[ph.sens]
    np.testing.assert_allclose(gp, gp_ref, rtol=1e-5)
    rest = np.array(a[2]).ravel()[ph.rest]
    assert not rest.any()  # declared not differentiable: no gradient there
    back = ph.drv.counts()["backward"]
    assert back["steps"] > 100 and back["rhs"] >= back["steps"]


def test_the_reverse_runs_forward_again_for_another_point(problem):
    """The reverse sweep uses the kept trajectory when it is its point's; after a call at
    another point it integrates its own point again first: the same numbers."""
    x0, p = _phase_point(problem)
    ph = _phase(problem, options={})
    g = _gradient_function(lambda x, q: ph(x, q[ph.sens.tolist()], q[ph.rest.tolist()]),
                           x0.size, p.size)
    w = np.linspace(-1.0, 1.0, x0.size + 6)
    kept = [np.array(v) for v in g(x0, p, w)]
    other = p.copy()
    other[ph.sens[0]] *= 1.1
    xf0, qf0 = ph.drv.forward(x0, p)
    ph.drv.forward(x0, other)  # the driver now holds another trajectory
    ph._kept = (x0.tobytes(), other.tobytes())
    adj_x0, adj_ps = ph.backward(x0, p, w[:x0.size], w[x0.size:])
    np.testing.assert_array_equal(adj_x0, kept[1].ravel())
    np.testing.assert_array_equal(adj_ps, kept[2].ravel()[ph.sens])
    np.testing.assert_array_equal(ph.drv.forward(x0, p)[0], xf0)


def test_no_backward_run_without_a_forward_run(problem):
    ph = _phase(problem, options={})
    with pytest.raises(RuntimeError, match="no forward run"):
        ph.drv.backward(np.zeros(ph.drv.nx), np.zeros(ph.drv.nq))


def test_a_failure_in_cvode_is_named_and_the_tuner_says_where(problem, ac):
    x0, p = _phase_point(problem)
    ph = _phase(problem, options={"max_num_steps": 5})
    with pytest.raises(RuntimeError, match='CVode returned "CV_TOO_MUCH_WORK"'):
        ph.drv.forward(x0, p)
    pb = TuningProblem(ac, load_training_set(), integrator_options={"max_num_steps": 5})
    assert pb.cost.driver == "direct"
    from hera_sym.optimize.tecs_tuner import TuningError

    with pytest.raises(TuningError, match="CV_TOO_MUCH_WORK"):
        pb.gradient(pb.theta0)


def test_options_it_does_not_take_and_no_sundials_keep_casadis_integrator(problem,
                                                                          monkeypatch):
    pb = problem
    assert pb.cost.driver == "direct"
    for options in ({"quad_err_con": False}, {"steps_per_checkpoint": 50}):
        cost = TrainingCost(pb.cl, pb.cost_data[:1], NAMES, options)
        assert cost.driver == "casadi", options
    assert TrainingCost(pb.cl, pb.cost_data[:1], NAMES, driver="casadi").driver == "casadi"
    with pytest.raises(ValueError, match="driver"):
        TrainingCost(pb.cl, pb.cost_data[:1], NAMES, driver="fast")
    monkeypatch.setattr(cvode, "driver_spec", lambda: None)
    cost = TrainingCost(pb.cl, pb.cost_data[:1], NAMES)
    assert cost.driver == "casadi"
    j, g = cost.adjoint(pb.theta0, pb.c)
    j_d, g_d = pb.cost.adjoint(pb.theta0, pb.c)
    assert j == pytest.approx(pb.cost.evaluate(pb.theta0, pb.c)[2][0].sum(), rel=1e-6)
    assert np.all(np.isfinite(g)) and np.abs(g).max() > 0


def _signalling_phase_library(pb, folder, which, after=3):
    """The tuner's phase library with its dae (``which`` = "dae") or its reverse derivative
    ("adj") raising SIGINT in C on its ``after``-th call."""
    dae, jac, adj = tecs_cost.compiled_phase_functions(pb.cl)
    target = {"dae": dae, "adj": adj}[which]
    name = target.name()
    sources = []
    for f in (dae, jac, adj):
        src = _c_source(f, f"sig_{f.name()}.c")
        if f is target:
            src = (f"#include <signal.h>\n#define {name} {name}_inner\n" + src
                   + f"\n#undef {name}\nstatic int calls = 0;\n"
                   "int signalling_calls(void) { return calls; }\n"
                   f"int {name}(const double** arg, double** res, long long int* iw, "
                   "double* w, int mem) {\n"
                   f"  if (++calls == {after}) raise(SIGINT);\n"
                   f"  return {name}_inner(arg, res, iw, w, mem);\n}}\n")
        path = folder / f"sig_{f.name()}.c"
        path.write_text(src)
        sources.append(str(path))
    lib = folder / f"signalling_{which}.so"
    subprocess.run([*find_compiler(), "-O0", "-fPIC", "-shared", *sources, "-o", str(lib),
                    "-lm"], check=True, capture_output=True)
    return lib


@pytest.mark.parametrize("which", ["dae", "adj"])
def test_an_interrupt_inside_the_phase_driver_stops_it_at_once(problem, tmp_path, which):
    """SIGINT raised in C by the dae (forward) or the reverse derivative (backward) while the
    driver integrates, from the main thread: CVODE stops within a step's few calls and the
    call raises KeyboardInterrupt; the handlers are Python's again."""
    lib = _signalling_phase_library(problem, tmp_path, which)
    x0, p = _phase_point(problem)
    ph = _phase(problem, options={}, library=str(lib))
    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        ph.drv.forward(x0, p)
        ph.drv.backward(np.ones(ph.drv.nx), np.ones(ph.drv.nq))
    assert ctypes.CDLL(str(lib)).signalling_calls() <= 5
    assert signal.getsignal(signal.SIGINT) is before


def test_the_quoted_floor_and_gradient_check_are_this_codes(problem):
    """The tuning guide's counts of the first training phase ("about": to 5 %, as a step
    or two moves from one machine's arithmetic to another's) and the bounds of ``hera-sym
    tune --check-gradient`` on the shipped set (differences at 1e-12)."""
    from readme import assert_quoted

    from hera_sym.optimize.tecs_tuner import gradient_check

    problem.gradient(problem.theta0)
    c = problem.cost.scenarios[0].phases[0].drv.counts()
    f, b = c["forward"], c["backward"]
    for got, about in ((f["steps"], 290), (f["rhs"], 340), (b["steps"], 330), (b["rhs"], 410)):
        assert abs(got - about) <= 0.05 * about, (got, about)
    assert (f["jac"], b["jac"]) == (5, 6)
    assert_quoted("the cost is about 290 steps (about 340 right-hand sides, 5 Jacobians), the "
                  "adjoint about 330 steps (about 410 reverse evaluations, 6 Jacobians)")
    rows = {r["name"]: r["relative_error"] for r in gradient_check(problem, problem.theta0)}
    assert rows["K"] < 1e-4 and rows["K_TP"] < 1e-5 and rows["K_TI"] < 1e-5, rows
    assert_quoted("the shipped set's start checks to below 1e-4 for K (the differences' own "
                  "truncation error) and below 1e-5 for K_TP and K_TI")


def test_two_threads_on_one_phase_go_back_along_their_own_runs(problem):
    """Two threads differentiating one scenario (its phase functions shared) at two points, in
    turn many times: every gradient is its own point's (a forward run and its key, and a key's
    check and the backward run, are each one step under the phase's lock)."""
    import threading

    sc = problem.cost.scenarios[0]
    points = [problem.theta0, 1.2 * problem.theta0]
    serial = [np.array(sc.adjoint(th, problem.c)[1]) for th in points]
    got, errors = {0: [], 1: []}, []

    def work(i):
        try:
            for _ in range(8):
                got[i].append(np.array(sc.adjoint(points[i], problem.c)[1]))
        except Exception as err:  # noqa: BLE001 - reported below
            errors.append(err)

    threads = [threading.Thread(target=work, args=(i,)) for i in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for i in (0, 1):
        for g in got[i]:
            np.testing.assert_array_equal(g, serial[i])


def test_a_failed_run_leaves_no_trajectory_to_go_back_along(problem):
    """After a good call at A and a failed one at B (NaN out, its reason kept), a reverse
    sweep at A runs A again."""
    x0, p = _phase_point(problem)
    ph = _phase(problem, options={})
    ph(x0, p[ph.sens], p[ph.rest])
    w = np.linspace(-1.0, 1.0, x0.size + 6)
    reference = ph.backward(x0, p, w[:x0.size], w[x0.size:])
    bad = x0.copy()
    bad[0] = np.nan
    assert all(np.all(np.isnan(np.array(o))) for o in ph(bad, p[ph.sens], p[ph.rest]))
    assert list(ph.take_failures()) == ["forward"]
    assert ph._kept is None
    again = ph.backward(x0, p, w[:x0.size], w[x0.size:])
    for a, b in zip(again, reference, strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_driver_refuses_arrays_of_the_wrong_size(problem):
    x0, p = _phase_point(problem)
    drv = _phase(problem, options={}).drv
    with pytest.raises(ValueError, match="x0: 13 values, expected 14"):
        drv.forward(x0[:-1], p)
    with pytest.raises(ValueError, match="p: "):
        drv.forward(x0, p[:-1])
    drv.forward(x0, p)
    with pytest.raises(ValueError, match="adj_qf"):
        drv.backward(np.zeros(drv.nx), np.zeros(drv.nq + 1))


def test_a_failed_phase_prints_nothing_and_the_tuner_names_it(ac, capfd):
    """A run that fails in the phase driver (the step limit), forward or on its way back, is
    one line naming the scenario, the phase and CVODE's flag, and nothing on stderr: no
    traceback, no CasADi dump of the callback's inputs."""
    from hera_sym.optimize.tecs_tuner import TuningError

    ts = load_training_set()
    ts = dataclasses.replace(ts, scenarios=ts.scenarios[:1])
    pb = TuningProblem(ac, ts, integrator_options={"max_num_steps": 5})
    capfd.readouterr()
    messages = []
    for call in (pb.value, pb.gradient):
        with pytest.raises(TuningError) as err:
            call(pb.theta0)
        messages.append(str(err.value))
    assert capfd.readouterr().err == ""
    for msg in messages:
        assert "training scenario 'speed-up-low-heavy': phase 1: CVode returned " \
               '"CV_TOO_MUCH_WORK"' in msg, msg
    x0, p = _phase_point(pb)
    ph = _phase(pb, options={})
    xf, qf = ph(x0, p[ph.sens], p[ph.rest])

    def backward(adj_xf, adj_qf):
        raise RuntimeError('CVode backward returned "CV_TOO_MUCH_WORK"')

    ph.drv.backward = backward
    out = ph.reverse(1)(x0, p[ph.sens], p[ph.rest], xf, qf, np.ones(x0.size),
                        np.ones(ph.drv.nq))  # the reverse as CasADi calls it
    assert all(np.all(np.isnan(np.array(o))) for o in out[:2])  # NaN out, the reason kept
    assert ph.take_failures() == {"backward": 'CVode backward returned "CV_TOO_MUCH_WORK"'}
    assert ph.take_failures() == {}
    assert capfd.readouterr().err == ""
