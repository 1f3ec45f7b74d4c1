"""Ctrl-C and SIGTERM stay interrupts wherever they land, also inside CVODES.

CasADi runs the Python handler of a signal that arrives while CVODES runs, drops the
exception and reports a right-hand-side failure instead. The signal here is sent from inside
the right-hand side itself (a Python callback in the ODE, on its third evaluation), so it is
delivered while the integrator runs every time: no sleep, no race.
"""

from __future__ import annotations

import os
import signal

import casadi as ca
import numpy as np
import pytest

from hera_sym.cli.main import main
from hera_sym.core import interrupts
from hera_sym.core.interrupts import Terminated

SIGNALS = [(signal.SIGINT, KeyboardInterrupt, 130, "interrupted"),
           (signal.SIGTERM, Terminated, 143, "terminated")]


class _SignalInRhs(ca.Callback):
    """f(x) = 0, and the signal ``sig`` to this process on the ``after``-th evaluation."""

    def __init__(self, sig, after):
        ca.Callback.__init__(self)
        self.sig, self.after, self.calls = sig, after, 0
        self.construct("signal_in_rhs", {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):  # CVODES asks for it; it is zero
        x, out = ca.MX.sym(inames[0]), ca.MX.sym(inames[1])
        return ca.Function(name, [x, out], [ca.MX(1, 1)], inames, onames, opts)

    def eval(self, arg):
        self.calls += 1
        if self.calls == self.after:
            try:  # the handler runs here and raises; CasADi's own check does the same:
                os.kill(os.getpid(), self.sig)  # whatever the handler raised, it stops the
                for _ in range(100):             # right-hand side as a KeyboardInterrupt
                    pass
            except BaseException:
                pass
            raise KeyboardInterrupt
        return [ca.DM(0.0)]


def signalling_integrator(sig, nx, npar, grid, after=3):
    """A CVODES integrator ``(x0 [nx], p [npar]) -> xf [nx, len(grid)]`` whose right-hand
    side sends ``sig`` to this process while CVODES runs (the callback is kept on it)."""
    cb = _SignalInRhs(sig, after)
    x, p = ca.MX.sym("x", nx), ca.MX.sym("p", npar)
    ode = 1e-3 * (ca.sum1(p) * 0.0 - x) + cb(x[0])
    F = ca.integrator("signalling", "cvodes", {"x": x, "p": p, "ode": ode}, 0.0, grid,
                      {"disable_internal_warnings": True})
    F.callback = cb
    return F


@pytest.fixture
def sigterm_raises():
    """SIGTERM raises :class:`Terminated` in this test (as the command line sets it)."""
    old = signal.signal(signal.SIGTERM, interrupts.raise_terminated)
    yield
    signal.signal(signal.SIGTERM, old)


@pytest.mark.parametrize("sig,exc,code,word", SIGNALS)
def test_casadi_swallows_a_signal_and_the_guard_raises_it(sig, exc, code, word,
                                                          sigterm_raises):
    F = signalling_integrator(sig, 2, 1, np.linspace(0.0, 1.0, 11)[1:])
    with pytest.raises(RuntimeError, match="CV_RHSFUNC_FAIL"):  # what CasADi makes of it
        F(x0=[1.0, 0.0], p=0.0)
    F = signalling_integrator(sig, 2, 1, np.linspace(0.0, 1.0, 11)[1:])
    with pytest.raises(exc), interrupts.guard():
        try:
            F(x0=[1.0, 0.0], p=0.0)
        except RuntimeError:
            interrupts.raise_pending()
            pytest.fail("the interrupt was not raised")


def test_guard_turns_an_error_after_a_swallowed_interrupt_into_the_interrupt():
    from hera_sym.core.errors import HeraError

    F = signalling_integrator(signal.SIGINT, 1, 1, [1.0])
    with pytest.raises(KeyboardInterrupt), interrupts.guard():
        try:
            F(x0=1.0, p=0.0)
        except RuntimeError:
            raise HeraError("solver failed") from None  # e.g. a trim that did not converge
    assert interrupts.pending() == signal.SIGINT
    with interrupts.guard():  # a new outermost guard starts clean
        assert interrupts.pending() is None


def _patch_integrator(sim, sig):
    """Make every integrator of ``sim`` signal on its third right-hand side (its runs on
    CasADi's integrator, the direct driver set aside: an interrupt inside that one is
    tests/test_cvode_driver.py's); undo it with :func:`_unpatch_integrator`."""
    from hera_sym.core.buffered import Buffered
    from hera_sym.sim.simulator import SIM_PARAMS

    nx = sim.cl.x_sym.shape[0]

    def integrator(n):
        F = signalling_integrator(sig, nx, len(SIM_PARAMS.names),
                                  np.linspace(0.0, 1.0, n + 1)[1:])
        sim._keep = F
        return Buffered(F, ("x0", "p"), ("xf",))
    sim._integrator = integrator  # shadows the method
    sim._set_aside, sim._direct = sim._direct, None


def _unpatch_integrator(sim):
    del sim._integrator
    sim._direct = sim.__dict__.pop("_set_aside")


@pytest.fixture(scope="module")
def built(ac):
    from hera_sym.sim.simulator import simulator

    s = simulator(ac)
    return s, s.controller()  # (simulator, controller defaults)


@pytest.mark.parametrize("sig,exc,code,word", SIGNALS)
def test_simulator_raises_the_interrupt_instead_of_a_failed_result(built, sig, exc, code, word,
                                                                   sigterm_raises):
    from hera_sym.sim.scenarios import load_scenario

    sim, c = built
    _patch_integrator(sim, sig)
    try:
        with pytest.raises(exc):
            sim.run(load_scenario("mission"), c)
    finally:
        _unpatch_integrator(sim)
    assert sim.run(load_scenario("decoupling-speed"), c).error == ""  # and it runs on after


@pytest.mark.parametrize("sig,exc,code,word", SIGNALS)
def test_hera_sim_interrupted_in_cvodes_exits_130_143_and_writes_nothing(
        ac, built, monkeypatch, tmp_path, capsys, sig, exc, code, word):
    import hera_sym.cli.sim as cli_sim

    sim, c = built
    _patch_integrator(sim, sig)
    monkeypatch.setattr(cli_sim, "simulator", lambda *a, **k: sim)
    try:
        rc = main(["sim", "mission", "--out", str(tmp_path / "out")])
    finally:
        _unpatch_integrator(sim)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == code and err == [f"hera-sym sim: {word}"], err
    assert list(tmp_path.iterdir()) == []  # no result folder, no temporary left


def test_campaign_in_process_interrupted_in_cvodes_keeps_no_failed_record(tmp_path):
    """``hera-sym mc --workers 1``: the signal inside the third run's integration stops the
    campaign; the two finished runs are recorded, the interrupted one is not recorded as a
    failure, and a resume finishes with no failure."""
    import hera_sym.campaigns.montecarlo as mc
    from hera_sym.campaigns.definition import load_campaign

    camp = load_campaign("stall-protection").with_overrides(runs=5, seed=3)
    out = tmp_path / "out"
    runner = mc.runner(None)  # the bundled dataset, as run_campaign uses it

    def progress(done, total):
        if done == 2:
            _patch_integrator(runner.sim, signal.SIGINT)

    try:
        with pytest.raises(KeyboardInterrupt), interrupts.guard():
            mc.run_campaign(camp, out, workers=1, progress=progress)
    finally:
        _unpatch_integrator(runner.sim)
    recs = mc.read_records(out / mc.RECORDS_FILE)
    assert len(recs) == 2 and all(not r.get("error") for r in recs)
    res = mc.run_campaign(camp, out, workers=1, resume=True)
    assert res.statistics["failed"] == 0 and res.statistics["executed"] == 3


@pytest.mark.parametrize("sig,exc,code,word", SIGNALS[:1])
def test_tuner_raises_the_interrupt_instead_of_rejecting_the_point(ac, sig, exc, code, word):
    from hera_sym.optimize.tecs_tuner import TuningProblem

    F = signalling_integrator(sig, 1, 1, [1.0])
    pb = TuningProblem.__new__(TuningProblem)  # only _call is exercised
    pb.names = ("K",)
    pb.c = np.zeros(1)
    with pytest.raises(exc), interrupts.guard():
        pb._call(lambda theta, c: F(x0=1.0, p=0.0), np.array([0.1]))


def test_hera_tune_interrupted_in_cvodes_writes_no_controller(monkeypatch, tmp_path, capsys):
    """The signal lands in the integrator of the second cost evaluation: exit 130, one line,
    no controller file (before, the untuned start was written and reported converged)."""
    calls, training = _second_cost_evaluation_signals(monkeypatch, tmp_path)
    out = tmp_path / "tuned.toml"
    rc = main(["tune", str(training), "--out", str(out), "--max-iter", "3"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 130 and err == ["hera-sym tune: interrupted"], err
    assert len(calls) == 2 and not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["train.toml"]


def test_casadi_interrupt_lines_are_dropped_and_the_rest_kept():
    import io

    from hera_sym.core.interrupts import _WithoutCasadiInterruptLines

    sink = io.StringIO()
    f = _WithoutCasadiInterruptLines(sink)
    for piece in ("rhs fail", "ed: KeyboardInterrupt\n", "psetup failed: KeyboardInterrupt\n",
                  "hera-sym sim: interrupted\n", "integration failed: CV_TOO_MUCH_WORK"):
        f.write(piece)
        f.flush()
    f.drain()
    assert sink.getvalue() == "hera-sym sim: interrupted\nintegration failed: CV_TOO_MUCH_WORK"


def _second_cost_evaluation_signals(monkeypatch, folder):
    """Make the tuner's second cost evaluation run an integrator that sends SIGINT from its
    right-hand side; returns (the list of evaluations made, a tiny training-set file)."""
    from test_tecs_tuning import HEAD, SPEED_STEP  # the tuner tests' tiny training set

    from hera_sym.optimize import tecs_tuner

    real = tecs_tuner.TuningProblem._call
    calls = []
    F = signalling_integrator(signal.SIGINT, 1, 1, [1.0])

    def patched(self, fn, theta):
        calls.append(1)
        if len(calls) == 2:
            return real(self, lambda th, c: F(x0=1.0, p=0.0), theta)
        return real(self, fn, theta)

    monkeypatch.setattr(tecs_tuner.TuningProblem, "_call", patched)
    path = folder / "train.toml"
    path.write_text(HEAD.replace("{target}", "1.08") + SPEED_STEP)
    return calls, path


def test_tune_from_python_is_interruptible_in_cvodes(ac, monkeypatch, tmp_path):
    """Called from Python (no command line around it), tune() guards itself: the signal in
    the integrator of the second cost evaluation stops it instead of being taken for a
    failed trial point (which L-BFGS-B would step around)."""
    from hera_sym.optimize import tecs_tuner

    calls, path = _second_cost_evaluation_signals(monkeypatch, tmp_path)
    problem = tecs_tuner.TuningProblem(ac, tecs_tuner.load_training_set(path))
    with pytest.raises(KeyboardInterrupt):
        tecs_tuner.tune(problem, max_iter=3)
    assert len(calls) == 2


def test_a_signal_while_the_tuner_computes_on_threads_stops_it(ac):
    """Ctrl-C while the scenarios run on two threads (sent from inside one scenario's
    evaluation, on a worker thread, so it always lands mid-work): the main thread raises the
    interrupt, and no worker thread is left behind."""
    import threading

    from hera_sym.optimize.tecs_tuner import TuningProblem, load_training_set

    pb = TuningProblem(ac, load_training_set())
    assert len(pb.cost.groups) == 2
    busy = pb.cost.scenarios[pb.cost.groups[1][0]]
    real = busy.adjoint

    def signalling(theta, c):
        os.kill(os.getpid(), signal.SIGINT)
        return real(theta, c)

    busy.adjoint = signalling
    before = threading.active_count()
    with pytest.raises(KeyboardInterrupt), interrupts.guard():
        pb.gradient(pb.theta0)
    assert threading.active_count() == before
