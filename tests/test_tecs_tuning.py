"""hera-sym tune: the training set's loader, the exact gradient against central finite
differences, a tiny optimization within its bounds, and the controller file it writes."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest
from readme import assert_quoted

from hera_sym.cli.main import main
from hera_sym.control.parameters import CONTROLLER, load_controller
from hera_sym.core.errors import DataError
from hera_sym.model.plant import Aircraft
from hera_sym.optimize import tecs_cost
from hera_sym.optimize.phase_adjoint import PhaseFunction
from hera_sym.optimize.tecs_cost import TrainingCost, balanced
from hera_sym.optimize.tecs_tuner import (
    TUNABLE,
    TuningProblem,
    load_training_set,
    shipped_training_sets,
    tune,
)

HEAD = """
name = "tiny"
tune = ["K_TP", "K_TI"]
[bounds]
K = { lower = 0.02, upper = 0.12, unit = "1/s" }
K_TP = { lower = 0.8, upper = 1.6, unit = "-" }
K_TI = { lower = 0.3, upper = 0.9, unit = "1/s" }
V_min_offset = { lower = 0.0, upper = 4.0, unit = "-" }
[weights]
tracking = 1.0
coupling = 1.0
overshoot = 10.0
stall = 1.0
comfort = 1.0
activity = 0.1
[cost]
altitude_tolerance_m = 1.0
speed_tolerance_mps = 0.2
stall_sharpness = 200.0
stall_margin_target = {target}
theta_min_deg = -5.0
theta_max_deg = 15.0
gamma_min_deg = -5.0
gamma_max_deg = 12.0
angle_tolerance_deg = 1.0
elevator_rate_ref_deg_s = 2.0
throttle_rate_ref_per_s = 0.05
"""
SPEED_STEP = """
[[scenario]]
name = "speed-step"
[scenario.initial]
altitude_m = 3000.0
speed_mps = 105.0
mass_kg = 26000.0
[[scenario.phase]]
duration_s = 40.0
altitude_m = 3000.0
speed_mps = 108.0
"""
NEAR_STALL = """
[[scenario]]
name = "near-stall"
[scenario.initial]
altitude_m = 1000.0
speed_ratio_stall = 1.3
mass_kg = 26500.0
[[scenario.phase]]
duration_s = 15.0
altitude_m = 1010.0
speed_ratio_stall = 1.3
[[scenario.phase]]
duration_s = 25.0
altitude_m = 1010.0
speed_ratio_stall = 1.0
speed_scored = false
"""


@pytest.fixture(scope="module")
def ac():
    return Aircraft.load()


def _write(tmp_path, body, target=1.08, name="train.toml"):
    path = tmp_path / name
    path.write_text(HEAD.replace("{target}", repr(target)) + body)
    return path


def test_shipped_training_set_loads():
    assert "tecs-core" in shipped_training_sets()
    ts = load_training_set()
    assert set(ts.tune) == {"K", "K_TP", "K_TI"}
    assert set(ts.bounds) == set(TUNABLE)
    kinds = " ".join(sc.name for sc in ts.scenarios)
    for word in ("speed", "climb", "stall-protection", "poecp", "near-stall"):
        assert word in kinds
    for sc in ts.scenarios:  # every phase has a fixed length: differentiable
        assert sc.duration_s == pytest.approx(sum(p.duration_s for p in sc.phases))


@pytest.mark.parametrize("edit, words", [
    (("[weights]\n", "[weights]\nbogus = 1.0\n"), ("[weights]", "bogus")),
    (('K_TI = { lower = 0.3, upper = 0.9, unit = "1/s" }\n', ""), ("tune", "K_TI")),
    (('unit = "1/s" }\nK_TP', 'unit = "1/min" }\nK_TP'), ("[bounds] K", "1/min")),
    (("duration_s = 40.0", "duration_s = -4.0"), ("speed-step", "duration_s")),
    (("speed_mps = 108.0", "speed_kts = 210.0"), ("speed-step", "speed_kts")),
    # found by a review: each was accepted and tuned on
    (('tune = ["K_TP", "K_TI"]', 'tune = ["K_TP", "K_TP"]'), ("tune", "'K_TP' is named twice")),
    (("theta_max_deg = 15.0", "theta_max_deg = 0.26"), ("[cost] theta_max_deg", "0.26")),
    (("gamma_min_deg = -5.0", "gamma_min_deg = -0.087"), ("[cost] gamma_min_deg",)),
    (("tracking = 1.0\ncoupling = 1.0\novershoot = 10.0\nstall = 1.0\ncomfort = 1.0\n"
      "activity = 0.1", "tracking = 0.0\ncoupling = 0.0\novershoot = 0.0\nstall = 0.0\n"
      "comfort = 0.0\nactivity = 0.0"), ("every cost weight is 0",)),
    (('name = "speed-step"', 'name = "speed-step"\nweight = 0.0'), ("every cost weight is 0",)),
])
def test_training_set_errors_name_file_and_key(tmp_path, edit, words):
    path = _write(tmp_path, SPEED_STEP)
    path.write_text(path.read_text().replace(*edit, 1))
    with pytest.raises(DataError) as err:
        load_training_set(path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg
    for w in words:
        assert w in msg


def test_gradient_matches_central_differences(ac, tmp_path):
    """Adjoint and forward sensitivities (through the bumpless start and both phases, with the
    stall barrier active) agree with central differences to better than 2e-6 per parameter
    (the tuning guide's bound; the figures themselves, 4e-7 to 1e-6, move with the last bits
    of the machine's arithmetic)."""
    ts = load_training_set(_write(tmp_path, NEAR_STALL, target=1.25))
    names = ("K", "K_TP", "K_TI", "V_min_offset")
    pb = TuningProblem(ac, ts, names, integrator_options={"abstol": 1e-12, "reltol": 1e-12})
    ev = pb.evaluate(pb.theta0)
    assert ev.terms["near-stall"]["stall"] > 1e-3  # the barrier contributes
    j_adj, g_adj = pb.gradient(pb.theta0, "adjoint")
    j_fwd, g_fwd = pb.gradient(pb.theta0, "forward")
    fd = pb.fd_gradient(pb.theta0, rel_step=1e-3)
    # the cost and the adjoint run compiled, the forward sensitivities on CasADi's VM: the same
    # arithmetic to rounding, in another order
    assert j_adj == pytest.approx(ev.total, rel=1e-12) and j_fwd == pytest.approx(ev.total,
                                                                                   rel=1e-9)
    for g in (g_adj, g_fwd):
        rel = np.abs(g - fd) / np.abs(fd)
        assert np.all(rel < 2e-6), dict(zip(names, rel, strict=True))
    assert_quoted("adjoint and forward sensitivities agree with the differences to better "
                  "than 2e-6 for each parameter")


def test_the_compiled_phase_gives_the_vms_cost_and_gradient(ac, tmp_path, monkeypatch):
    """The compiled phase library (its Jacobian holds d/dx only, its reverse derivative every
    parameter), on the CVODE phase driver (its own adjoint) and on CasADi's CVODES, gives the
    cost and the adjoint gradient of CasADi's VM."""
    ts = load_training_set(_write(tmp_path, NEAR_STALL, target=1.25))
    names = ("K", "K_TP", "K_TI", "V_min_offset")
    tight = {"abstol": 1e-11, "reltol": 1e-11}
    direct = TuningProblem(ac, ts, names, integrator_options=tight)
    casadi = TrainingCost(direct.cl, direct.cost_data, names, tight, driver="casadi")
    monkeypatch.setenv("HERA_JIT", "0")
    vm = TuningProblem(ac, ts, names, integrator_options=tight)
    assert direct.cost.driver == "direct" and casadi.driver == vm.cost.driver == "casadi"
    assert isinstance(direct.cost.scenarios[0].phases[0], PhaseFunction)
    assert casadi.scenarios[0].phases[0].oracle().class_name() == "External"
    assert vm.cost.scenarios[0].phases[0].oracle().class_name() == "SXFunction"
    # the library reads the tables through their C kernels only (none of CasADi's
    # interpolants), its reverse derivative one Jacobian kernel call per table call
    from hera_sym.core.bspline_kernels import is_kernel, is_registered

    funs = tecs_cost.compiled_phase_functions(direct.cl)
    assert [f.name() for f in funs] == ["tuning_dae", "jac_tuning_dae", "adj1_tuning_dae"]
    for f in funs:
        embedded = [g for g in f.find_functions() if g.class_name() == "JitFunction"]
        assert embedded and all(is_kernel(g) for g in embedded), f.name()
        assert not any(is_registered(g) or "Interpolant" in g.class_name()
                       for g in f.find_functions())  # no table but through its kernel
    j_v, g_v = vm.gradient(vm.theta0)
    for j, g in (direct.gradient(direct.theta0), casadi.adjoint(direct.theta0, direct.c)):
        assert j == pytest.approx(j_v, rel=1e-8)  # the tolerance, amplified by the barrier
        np.testing.assert_allclose(g, g_v, rtol=1e-6)


def test_the_scenarios_run_on_threads_with_one_threads_results(ac):
    """The shipped set on two threads (two groups of about equal simulated time; each
    scenario with its own integrator) gives bit for bit the cost, the terms and the adjoint
    gradient of one thread, call after call."""
    pb = TuningProblem(ac, load_training_set())
    threaded = TrainingCost(pb.cl, pb.cost_data, pb.names, threads=2)
    serial = TrainingCost(pb.cl, pb.cost_data, pb.names, threads=1)
    assert len(threaded.groups) == 2 and len(serial.groups) == 1
    integrators = {id(p) for s in threaded.scenarios for p in s.phases}
    assert len(integrators) == sum(s.k for s in threaded.scenarios)
    reference = [serial.evaluate(pb.theta0, pb.c), serial.adjoint(pb.theta0, pb.c)]
    for _ in range(2):
        got = [threaded.evaluate(pb.theta0, pb.c), threaded.adjoint(pb.theta0, pb.c)]
        for a, b in zip(got, reference, strict=True):
            for x, y in zip(a, b, strict=True):
                np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_forward_functions_are_built_before_the_threads_start(ac, tmp_path, monkeypatch):
    """CasADi's symbolic construction is not thread-safe (two threads building forward
    functions on the one shared dae crashed a kernel): every scenario's forward-sensitivity
    function is built on the calling thread before any group computes, and only once; the
    threaded forward gradient equals the serial one."""
    ts = load_training_set(_write(tmp_path, SPEED_STEP + NEAR_STALL, target=1.25))
    pb = TuningProblem(ac, ts, ("K_TP", "K_TI"))
    cost = TrainingCost(pb.cl, pb.cost_data, pb.names, threads=2)
    assert len(cost.groups) == 2
    built, computed = [], []
    build, run = tecs_cost._Scenario.build_forward, tecs_cost._Scenario.forward

    def recording_build(self):
        built.append((threading.current_thread() is threading.main_thread(),
                      self._forward is None))
        build(self)

    def recording_run(self, theta, c):
        computed.append(all(s._forward is not None for s in cost.scenarios))
        return run(self, theta, c)

    monkeypatch.setattr(tecs_cost._Scenario, "build_forward", recording_build)
    monkeypatch.setattr(tecs_cost._Scenario, "forward", recording_run)
    first = cost.forward(pb.theta0, pb.c)
    second = cost.forward(pb.theta0, pb.c)
    assert all(main for main, _ in built) and len(built) == 4
    assert [fresh for _, fresh in built] == [True, True, False, False]
    assert computed == [True] * 4
    serial = TrainingCost(pb.cl, pb.cost_data, pb.names, threads=1).forward(pb.theta0, pb.c)
    for got in (first, second):
        assert got[0] == serial[0]
        np.testing.assert_array_equal(got[1], serial[1])


def test_balanced_groups_share_the_load():
    loads = [90, 90, 90, 90, 90, 90, 450, 250, 400, 500, 200, 200]
    groups = balanced(loads, 2)
    assert sorted(i for g in groups for i in g) == list(range(12))
    totals = [sum(loads[i] for i in g) for g in groups]
    assert abs(totals[0] - totals[1]) <= max(loads[i] for i in range(12) if loads[i] < 200)
    assert balanced([5.0], 4) == [[0]]  # no empty group


def test_tiny_tuning_lowers_cost_within_bounds_and_file_runs(ac, tmp_path, capsys,
                                                             monkeypatch):
    path = _write(tmp_path, SPEED_STEP)
    out = tmp_path / "tuned.toml"
    monkeypatch.chdir(tmp_path)
    assert main(["tune", str(path), "--max-iter", "3", "--out", str(out), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["cost_after"] < rep["cost_before"]
    assert [p["name"] for p in rep["parameters"]] == ["K_TP", "K_TI"]
    for p in rep["parameters"]:
        assert p["lower"] <= p["tuned"] <= p["upper"]
    assert rep["scenarios"][0]["name"] == "speed-step"
    assert rep["history"][0]["cost"] == pytest.approx(rep["cost_before"])
    # the file holds every key and loads; the tuned values round-trip, the rest are defaults
    c = load_controller(ac.dataset.path, out)
    c0 = load_controller(ac.dataset.path)
    for p in rep["parameters"]:
        assert c[CONTROLLER.index(p["name"])] == pytest.approx(p["tuned"], rel=1e-12)
    others = [i for i, n in enumerate(CONTROLLER.names) if n not in ("K_TP", "K_TI")]
    np.testing.assert_allclose(c[others], c0[others], rtol=1e-15)
    assert main(["sim", "decoupling-altitude", "--controller", str(out), "--out",
                 str(tmp_path / "sim"), "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert sim["error"] is None and abs(sim["final_altitude_m"] - 3010.0) < 0.5


def test_tune_rejects_unknown_parameter(tmp_path, capsys):
    path = _write(tmp_path, SPEED_STEP)
    assert main(["tune", str(path), "--params", "K,thrust_width", "--out",
                 str(tmp_path / "x.toml")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "thrust_width" in err
    assert not (tmp_path / "x.toml").exists()


def test_optimizer_stops_on_a_bound(ac, tmp_path):
    """A speed step alone wants a faster commands generator (K about 0.036 1/s) than
    K <= 0.032 allows: the result ends on the upper bound, never past it."""
    path = _write(tmp_path, SPEED_STEP)
    path.write_text(path.read_text().replace("lower = 0.02, upper = 0.12", "lower = 0.02, "
                                             "upper = 0.032"))
    ts = load_training_set(path)
    c = load_controller(ac.dataset.path)
    CONTROLLER.view(c).K = 0.025
    pb = TuningProblem(ac, ts, ("K",), controller=c)
    res = tune(pb, max_iter=5)
    assert res.theta[0] == pytest.approx(0.032, abs=1e-12)
    assert res.at_bounds() == ["K"]
    assert res.after.total < res.before.total


def test_max_iter_0_evaluates_the_start_and_writes_nothing(ac, tmp_path, capsys,
                                                           monkeypatch):
    """``--max-iter 0``: the cost and its exact gradient at the start, checked against
    central differences with ``--check-gradient``; no controller file (and ``--out`` with it
    is refused, one line)."""
    path = _write(tmp_path, SPEED_STEP)
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["tune", str(path), "--max-iter", "0", "--check-gradient", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written
    assert rep["cost"] > 0.0 and [p["name"] for p in rep["parameters"]] == ["K_TP", "K_TI"]
    assert rep["scenarios"][0]["cost"] == pytest.approx(rep["cost"], rel=1e-12)
    for p, c in zip(rep["parameters"], rep["gradient_check"], strict=True):
        assert p["gradient"] == pytest.approx(c["central_difference"], rel=1e-4, abs=1e-9)
        assert c["relative_error"] < 1e-4
    assert any(abs(p["gradient"]) > 1e-6 for p in rep["parameters"])  # not a flat start
    assert main(["tune", str(path), "--max-iter", "0"]) == 0
    text = capsys.readouterr().out
    assert "no file written" in text and "dJ/dparameter" in text
    assert main(["tune", str(path), "--max-iter", "0", "--out", "x.toml"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--max-iter 0" in err[0]
    assert main(["tune", str(path), "--max-iter", "-1"]) == 2
    assert "--max-iter -1" in capsys.readouterr().err


LONG_NEAR_STALL = NEAR_STALL.replace("duration_s = 15.0", "duration_s = 40.0").replace(
    "duration_s = 25.0", "duration_s = 60.0")


def test_a_tight_tolerance_gradient_check_on_a_100_s_near_stall_scenario(ac, tmp_path,
                                                                            monkeypatch):
    """At the tightest tolerance offered (1e-12) the adjoint gradient of a 100 s scenario
    that ends commanded at V_S agrees with central differences; a tighter one is refused
    with its reason instead of failing in CVodeB's step limit."""
    from hera_sym.optimize.tecs_tuner import MIN_RELTOL, TuningError

    ts = load_training_set(_write(tmp_path, LONG_NEAR_STALL, target=1.25))
    assert ts.scenarios[0].duration_s == 100.0
    names = ("K", "K_TP", "K_TI", "V_min_offset")
    pb = TuningProblem(ac, ts, names, integrator_options={"abstol": MIN_RELTOL,
                                                          "reltol": MIN_RELTOL})
    _, g = pb.gradient(pb.theta0, "adjoint")
    fd = pb.fd_gradient(pb.theta0, rel_step=1e-3)
    rel = np.abs(g - fd) / np.maximum(np.abs(fd), 1e-12)
    assert np.all(rel < 1e-4), dict(zip(names, rel, strict=True))
    with pytest.raises(TuningError, match="reltol 1e-13: below 1e-12 the adjoint solve"):
        TuningProblem(ac, ts, names, integrator_options={"abstol": 1e-12, "reltol": 1e-13})
    # the limit is the fallback's (CasADi's CVodeB): the phase driver goes on to 1e-14
    import hera_sym.optimize.tecs_tuner as tuner

    monkeypatch.setattr(tuner, "_check_tolerances", lambda options: None)
    tighter = TuningProblem(ac, ts, names, integrator_options={"abstol": 1e-14,
                                                               "reltol": 1e-14})
    assert tighter.cost.driver == "direct"
    _, g14 = tighter.gradient(tighter.theta0, "adjoint")
    assert np.all(np.abs(g14 - g) / np.abs(g) < 6e-9)


def test_a_training_scenario_is_a_scenario_the_simulator_flies(ac, tmp_path):
    """One scenario model for simulation and training: a training scenario is a Scenario
    (fixed-time phases), and the simulator flies it as it flies any other."""
    from hera_sym.sim.scenarios import Scenario
    from hera_sym.sim.simulator import simulator

    ts = load_training_set(_write(tmp_path, SPEED_STEP))
    sc = ts.scenarios[0]
    assert isinstance(sc, Scenario) and sc.duration_s == 40.0
    res = simulator(ac).run(sc)
    assert res.error == "" and res.t[-1] == pytest.approx(40.0)
    assert abs(res.y["V"][-1] - 108.0) < 1.0  # the phase's speed step is flown


# -- a start or a trial point that fails (a review's findings) -----------------------------
STALL_QUADRATURE = tecs_cost.TERMS.index("stall")


def _nan_stall_integral(monkeypatch, when):
    """The CVODE phase driver's forward run, its stall integral NaN where ``when(p)`` (``p``
    the phase's parameters, :data:`tecs_cost.PHASE_PARAMS`)."""
    from hera_sym.sim import cvode

    run = cvode.CvodePhase.forward

    def forward(self, x0, p):
        xf, qf = run(self, x0, p)
        if when(np.asarray(p, float)):
            qf = qf.copy()
            qf[STALL_QUADRATURE] = np.nan
        return xf, qf

    monkeypatch.setattr(cvode.CvodePhase, "forward", forward)


def _refused(argv, capfd, out):
    """``hera-sym tune argv`` fails in one line, writing no file: that line."""
    assert main(argv) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert not out.exists()
    return err[0]


def test_a_start_whose_gradient_fails_is_refused_and_nothing_is_written(tmp_path, capfd,
                                                                         monkeypatch):
    """The start's gradient fails (the phase driver's backward run stops): no 'convergence'
    at iteration 0 with the start written, but one line naming the file, the scenario and
    the cause."""
    from hera_sym.sim import cvode

    def backward(self, adj_xf, adj_qf):
        raise RuntimeError('CVode backward returned "CV_TOO_MUCH_WORK"')

    monkeypatch.setattr(cvode.CvodePhase, "backward", backward)
    path, out = _write(tmp_path, SPEED_STEP), tmp_path / "tuned.toml"
    line = _refused(["tune", str(path), "--max-iter", "3", "--out", str(out)], capfd, out)
    for word in (str(path), "training scenario 'speed-step'", "adjoint gradient",
                 'CVode backward returned "CV_TOO_MUCH_WORK"', "the starting controller"):
        assert word in line, line


def test_a_start_whose_cost_is_not_finite_is_refused(tmp_path, capfd, monkeypatch):
    """A NaN cost at the start (its penalty NaN too, and 'never worse than the start' never
    true) is refused in one line naming the scenario and the term; no file."""
    _nan_stall_integral(monkeypatch, lambda p: True)
    path, out = _write(tmp_path, SPEED_STEP), tmp_path / "tuned.toml"
    line = _refused(["tune", str(path), "--max-iter", "3", "--out", str(out)], capfd, out)
    for word in (str(path), "training scenario 'speed-step'", "not finite", "stall nan",
                 "the starting controller"):
        assert word in line, line


def test_a_run_whose_every_trial_point_fails_writes_nothing(ac, tmp_path, capfd, monkeypatch):
    """Every point but the start has a NaN cost: each is a failed trial (as one the
    integrator cannot follow), no iteration succeeds, and no controller file is written."""
    tuned = [tecs_cost.PHASE_PARAMS.names.index(n) for n in ("K_TP", "K_TI")]
    start = load_controller(ac.dataset.path)[[CONTROLLER.index(n) for n in ("K_TP", "K_TI")]]
    _nan_stall_integral(monkeypatch, lambda p: not np.array_equal(p[tuned], start))
    path, out = _write(tmp_path, SPEED_STEP), tmp_path / "tuned.toml"
    line = _refused(["tune", str(path), "--max-iter", "3", "--out", str(out)], capfd, out)
    for word in (str(path), "no iteration succeeded", "not finite", "stall nan"):
        assert word in line, line


def test_a_trial_point_whose_cost_is_not_finite_is_rejected(ac, tmp_path):
    """The first trial point away from the start returns a NaN cost and gradient: it is
    rejected as a failed one, the optimizer backs off and the result is finite and better."""
    pb = TuningProblem(ac, load_training_set(_write(tmp_path, SPEED_STEP)))
    real, bad = pb.cost.adjoint, []

    def adjoint(theta, c):
        j, g = real(theta, c)
        if not bad and not np.allclose(theta, pb.theta0, rtol=1e-12, atol=0.0):
            bad.append(np.array(theta))
            return float("nan"), g * np.nan
        return j, g

    pb.cost.adjoint = adjoint
    res = tune(pb, max_iter=3)
    assert bad and "1 trial points failed" in res.status, res.status
    assert np.isfinite(res.after.total) and res.after.total < res.before.total
    assert all(np.isfinite(h["cost"]) for h in res.history)
    assert res.iterations >= 1 and not np.array_equal(res.theta, bad[0])


def test_a_sharp_stall_minimum_far_above_the_stall_is_finite(ac, tmp_path):
    """At the sharpest k the training file accepts (2000), a scenario flown at about 1.4 V_S
    has exp(-k (V/V_S - 1)) below the smallest double all along: its smooth minimum of V/V_S,
    the cost and the gradient are still finite, the minimum lies just above the flown one and
    below the one at k = 200 (a smooth minimum falls as k grows)."""
    from hera_sym.sim.simulator import simulator

    path = _write(tmp_path, SPEED_STEP)
    soft = TuningProblem(ac, load_training_set(path))
    path.write_text(path.read_text().replace("stall_sharpness = 200.0",
                                             "stall_sharpness = 2000.0"))
    ts = load_training_set(path)
    sharp = TuningProblem(ac, ts)
    ev = sharp.evaluate(sharp.theta0)
    r_min = ev.speed_ratio_smooth_min["speed-step"]
    assert np.isfinite(ev.total) and ev.terms["speed-step"]["stall"] < 1e-12
    flown = float(np.min(simulator(ac).run(ts.scenarios[0]).y["speed_ratio_stall"]))
    assert 2000.0 * (flown - 1.0) > 745.0  # exp(-k (V/V_S - 1)) underflows everywhere
    assert flown - 1e-4 <= r_min <= flown + np.log(40.0 / 0.01) / 2000.0, (flown, r_min)
    assert r_min < soft.evaluate(soft.theta0).speed_ratio_smooth_min["speed-step"]
    j, g = sharp.gradient(sharp.theta0)
    assert j == pytest.approx(ev.total, rel=1e-12) and np.all(np.isfinite(g))


@pytest.mark.parametrize("edit, where, limit", [
    (("altitude_m = 3000.0\nspeed_mps = 105.0", "altitude_m = 50.0\nspeed_mps = 105.0"),
     "[initial] altitude_m = 50 m", "below the controller's floor min_altitude = 100 m"),
    (("altitude_m = 3000.0\nspeed_mps = 108.0", "altitude_m = 50.0\nspeed_mps = 108.0"),
     "phase 1 altitude_m = 50 m", "below the controller's floor min_altitude = 100 m"),
    # above the envelope tables' top (10 km) the protection and the stall speed that
    # speed_ratio_stall reads held the top's values (a commanded 1.05 V_S was 0.95 of the
    # aircraft's at 11.5 km), and the training set was tuned on them (found by a review)
    (("altitude_m = 3000.0\nspeed_mps = 105.0", "altitude_m = 10500.0\nspeed_mps = 130.0"),
     "[initial] altitude_m = 10500 m", "above the envelope tables' top, 10000 m"),
    (("altitude_m = 3000.0\nspeed_mps = 108.0", "altitude_m = 11500.0\nspeed_mps = 108.0"),
     "phase 1 altitude_m = 11500 m", "above the envelope tables' top, 10000 m"),
])
def test_a_training_altitude_the_controller_cannot_fly_is_refused(ac, tmp_path, edit, where,
                                                                  limit):
    """Below the controller's floor min_altitude (it floors its altitude command there: an
    error no parameter can remove) or above the envelope tables: refused in one line naming
    the file, the scenario, the point and the limit (the floor of the controller in use)."""
    from hera_sym.optimize.tecs_tuner import TuningError

    path = _write(tmp_path, SPEED_STEP)
    path.write_text(path.read_text().replace(*edit, 1))
    ts = load_training_set(path)
    with pytest.raises(TuningError) as err:
        TuningProblem(ac, ts)
    msg = str(err.value)
    assert "\n" not in msg
    for word in (str(path), "training scenario 'speed-step'", where, limit):
        assert word in msg, msg
    if "floor" in limit:
        c = load_controller(ac.dataset.path)
        CONTROLLER.view(c).min_altitude = 20.0
        TuningProblem(ac, ts, controller=c)  # under a lower floor the scenario is fine
