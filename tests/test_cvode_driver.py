"""The simulator's CVODE driver (hera_sym.sim.cvode): SUNDIALS' CVODE on the compiled closed
loop without CasADi's integrator in between."""

import numpy as np
import pytest

from hera_sym.control.closed_loop import closed_loop
from hera_sym.sim import cvode
from hera_sym.sim.scenarios import load_scenario
from hera_sym.sim.simulator import Simulator, simulator


@pytest.fixture(scope="module")
def pair(ac):
    """The trajectory simulators of the two drivers and the controller defaults."""
    direct = simulator(ac, outputs=())
    casadi = simulator(ac, outputs=(), driver="casadi")
    return direct, casadi, direct.controller()


def test_sundials_is_found_and_the_simulator_runs_the_direct_driver(pair):
    direct, casadi, _ = pair
    libs = cvode.sundials_libraries()
    assert libs is not None and all(p.is_file() for p in libs)
    assert direct.driver == "direct" and casadi.driver == "casadi"


@pytest.mark.parametrize("name", ["mission", "decoupling-altitude", "descent"])
def test_the_direct_driver_flies_the_trajectory_of_casadis_integrator(pair, name):
    """Same ODE, Jacobian, tolerances and output grid: the two CVODE implementations (CasADi's
    CVODES and SUNDIALS 7.9's CVODE, with their own step heuristics) agree to well within the
    tolerance-level accuracy the tight-solve test asks of each (0.1 m, 0.01 m/s), phase by
    phase."""
    direct, casadi, c = pair
    sc = load_scenario(name)
    a, b = direct.run(sc, c), casadi.run(sc, c)
    assert a.error == b.error == ""
    assert np.array_equal(a.t, b.t) and np.array_equal(a.phase, b.phase)
    assert np.max(np.abs(a.y["h"] - b.y["h"])) < 0.02
    assert np.max(np.abs(a.y["V"] - b.y["V"])) < 2e-3
    assert np.max(np.abs(a.y["fuel_kerosene"] - b.y["fuel_kerosene"])) < 1e-3


def test_a_call_reports_cvodes_counts(pair):
    direct, _, c = pair
    sc = load_scenario("decoupling-speed")
    x0, _ = direct.initial_state(sc.speed_mps, sc.altitude_m, direct.cl.aircraft.default_mass(),
                                 c)
    seen = {}
    integrator = direct._integrator

    def counting(n):
        f = integrator(n)

        def call(**kw):
            out = f(**kw)
            seen.setdefault("counts", []).append(f.counts())
            return out
        return call

    direct._integrator = counting
    try:
        res = direct.run(sc, c)
    finally:
        del direct._integrator
    assert res.error == ""
    counts = seen["counts"]
    assert counts and all(k["steps"] > 0 and k["rhs"] >= k["steps"] and k["jac"] >= 1
                          for k in counts)


def test_a_failure_in_cvode_stops_the_run_with_cvodes_reason(ac):
    s = simulator(ac, options={"abstol": 1e-6, "reltol": 1e-7, "max_num_steps": 3})
    assert s.driver == "direct"
    res = s.run(load_scenario("decoupling-altitude"), s.controller())
    assert res.error.startswith("integration failed between t = 0.0 s")
    assert 'CVode returned "CV_TOO_MUCH_WORK"' in res.error
    assert len(res.t) == 1


def test_options_the_driver_does_not_take_go_to_casadis_integrator(ac):
    cl = closed_loop(ac)
    s = Simulator(cl, {"abstol": 1e-6, "reltol": 1e-7, "linear_solver": "csparse"},
                  outputs=())
    assert s.driver == "casadi"
    assert s.run(load_scenario("decoupling-speed"), s.controller()).error == ""


def test_without_sundials_the_simulator_keeps_casadis_integrator(ac, monkeypatch):
    monkeypatch.setattr(cvode, "sundials_libraries", lambda: None)
    s = Simulator(closed_loop(ac), outputs=("theta",))
    assert s.driver == "casadi" and s.compiled
    assert s.run(load_scenario("decoupling-speed"), s.controller()).error == ""


def test_an_unknown_driver_is_refused(ac):
    with pytest.raises(ValueError, match="driver: 'scipy' is not 'direct' or 'casadi'"):
        Simulator(closed_loop(ac), driver="scipy")


def test_the_driver_source_ships_with_the_package():
    assert cvode.DRIVER_SOURCE.is_file()
    assert "hera_cvode_run" in cvode.DRIVER_SOURCE.read_text()
