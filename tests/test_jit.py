"""The compiled libraries (hera_sym.core.jit): hot units take their own flags, which key the
library, and compute what the others do; the simulator's hot units are the ones a run
evaluates at every step and output point."""

from __future__ import annotations

import subprocess

import casadi as ca
import numpy as np

from hera_sym.core import jit
from hera_sym.sim import simulator as sim_module
from hera_sym.sim.simulator import simulator


def _tiny():
    x = ca.SX.sym("x", 3)
    return ca.Function("tiny", [x], [ca.vertcat(ca.sin(x[0]) * x[1] + ca.exp(x[2]) / 3.0,
                                                ca.sqrt(x[1] ** 2 + x[2] ** 2))])


def test_hot_units_are_compiled_with_their_flags_and_key_their_library(tmp_path,
                                                                      monkeypatch):
    monkeypatch.setenv("HERA_CACHE", str(tmp_path))
    commands = []
    run, popen = subprocess.run, subprocess.Popen

    def recording_run(cmd, *a, **k):
        commands.append(list(cmd))
        return run(cmd, *a, **k)

    def recording_popen(cmd, *a, **k):
        commands.append(list(cmd))
        return popen(cmd, *a, **k)

    monkeypatch.setattr(jit.subprocess, "run", recording_run)
    monkeypatch.setattr(jit.subprocess, "Popen", recording_popen)
    f = _tiny()
    units = {"u_tiny.c": (f,)}
    cold = jit.compiled_libraries({"lib": ("tiny", f, lambda: units)})
    cold_compiles = [c for c in commands if "-c" in c]
    commands.clear()
    hot = jit.compiled_libraries({"lib": ("tiny", f, lambda: units, (), ("u_tiny.c",))})
    hot_compiles = [c for c in commands if "-c" in c]
    assert cold["lib"] != hot["lib"]  # the flags key the library
    assert len(cold_compiles) == len(hot_compiles) == 1
    assert all(flag in cold_compiles[0] for flag in jit.JIT_FLAGS)
    assert all(flag in hot_compiles[0] for flag in jit.HOT_FLAGS)
    assert not any(flag in hot_compiles[0] for flag in jit.JIT_FLAGS
                   if flag not in jit.HOT_FLAGS)
    # cached: asked again, nothing is compiled
    commands.clear()
    assert jit.compiled_libraries({"lib": ("tiny", f, lambda: units, (),
                                           ("u_tiny.c",))}) == hot
    assert commands == []
    # the same results to the bit (no flag there allows fused or reordered arithmetic)
    rng = np.random.default_rng(7)
    for _ in range(20):
        x = rng.uniform(-3.0, 3.0, 3)
        a = np.array(ca.external("tiny", cold["lib"])(x))
        b = np.array(ca.external("tiny", hot["lib"])(x))
        assert np.array_equal(a, b)


def test_the_simulator_s_hot_units_are_its_right_hand_side_and_outputs(ac, monkeypatch):
    sim = simulator(ac)  # built before the patch
    asked = []
    monkeypatch.setattr(sim_module, "compiled_libraries",
                        lambda specs, salt="", optional=(): asked.append(specs))
    assert sim_module._compiled_closed_loop(sim.cl, *sim._sources) is None
    (specs,) = asked
    hot = {k: (set(v[4]) if len(v) > 4 else set()) for k, v in specs.items()}
    assert hot["ode"] == {"hera_cl_dae.c"}  # the Jacobian (49 a mission) compiles quickly
    assert hot["point"] == {"hera_cl_point.c"}
    units = specs["ode"][2]()
    assert set(units) == {"hera_cl_dae.c", "hera_cl_jac.c"}
