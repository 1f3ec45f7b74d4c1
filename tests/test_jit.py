"""The compiled libraries (hera_sym.core.jit): hot units take their own flags, which key the
library, and compute what the others do; the simulator's hot units are the ones a run
evaluates at every step and output point."""

from __future__ import annotations

import dataclasses
import fcntl
import os
import signal
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from hera_sym.core import jit
from hera_sym.core.cbuild import CompilerGroup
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
    popen = subprocess.Popen

    def recording_popen(cmd, *a, **k):  # every process started (subprocess.run's too)
        if tuple(cmd) != CompilerGroup.WATCHDOG:  # the compilers' group's leader
            commands.append(list(cmd))
        return popen(cmd, *a, **k)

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
                        lambda specs, salt="", optional=(), stable=None: asked.append(specs))
    assert sim_module._compiled_closed_loop(sim.cl, *sim._sources) is None
    (specs,) = asked
    hot = {k: (set(v[4]) if len(v) > 4 else set()) for k, v in specs.items()}
    assert hot["ode"] == {"hera_cl_dae.c"}  # the Jacobian (49 a mission) compiles quickly
    assert hot["point"] == {"hera_cl_point.c"}
    units = dict(specs["ode"][2]())  # made one at a time: the ODE first
    assert list(units) == ["hera_cl_dae.c", "hera_cl_jac.c"]
    assert units["hera_cl_jac.c"][0].name() == "jac_cl_dae"


def _limiter_arguments(rng, n):
    """Arguments of hypot, log1p and tanh in and around the shortcuts' ranges (|x| > 2^27 |y|,
    |x| < 2^-54, |x| >= 22), of every magnitude and sign, and the special values."""
    mag = np.ldexp(1.0 + rng.random(n), rng.integers(-300, 300, n)) * rng.choice([-1.0, 1.0], n)
    ratio = np.ldexp(1.0 - 0.5 * rng.random(n), -rng.integers(20, 70, n))  # around 2^-27
    y = mag * ratio * rng.choice([-1.0, 1.0], n)
    small = np.ldexp(1.0 + rng.random(n), -rng.integers(40, 1070, n)) * rng.choice([-1, 1], n)
    big = (10.0 + 30.0 * rng.random(n)) * rng.choice([-1.0, 1.0], n)  # tanh around 22
    tail = -np.concatenate([700.0 + 60.0 * rng.random(n // 2), 1e4 * rng.random(n - n // 2)])
    special = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, 1e308, 2.0 ** -54, 22.0,
                        -22.0, -746.0, -745.13])
    a, b = np.meshgrid(special, special)
    return (np.concatenate([mag, y, a.ravel()]), np.concatenate([y, mag, b.ravel()]),
            np.concatenate([small, mag, special]), np.concatenate([big, mag, special]),
            np.concatenate([tail, -mag, special]))


def test_the_shortcut_helpers_give_the_libm_s_results_to_the_bit(tmp_path, monkeypatch):
    """CasADi's C code of hypot, log1p, tanh and exp is rewritten (jit.fast_helpers) with
    shortcuts where the correctly rounded result is known; compiled, the functions give the
    same bits as CasADi's virtual machine (the C library's own functions) over random
    arguments in and around the shortcuts' ranges, and at the special values."""
    monkeypatch.setenv("HERA_CACHE", str(tmp_path))
    x, y, z, t, e = (ca.SX.sym(n) for n in "xyzte")
    f = ca.Function("limiters", [x, y, z, t, e],
                    [ca.hypot(x, y), ca.log1p(z), ca.tanh(t), ca.exp(e)])
    src = jit._c_source(f, "u_limiters.c")
    assert "134217728.0 * ay" in src and "fabs(x) < 5.5511151231257827e-17" in src
    assert "hera_tanh(" in src
    assert "=hera_exp(" in src
    assert jit._HELPERS["hypot"][0] not in src  # CasADi's own helper was replaced
    lib = jit.compiled_libraries({"lib": ("limiters", f, lambda: {"u_limiters.c": (f,)},
                                          (), ("u_limiters.c",))})
    compiled = ca.external("limiters", lib["lib"])
    args = _limiter_arguments(np.random.default_rng(11), 200_000)
    n = min(a.size for a in args)
    args = [a[:n] for a in args]
    got = [np.array(v).ravel() for v in compiled.map(n)(*args)]
    want = [np.array(v).ravel() for v in f.map(n)(*args)]
    for g, w in zip(got, want, strict=True):
        assert np.array_equal(g.view(np.int64), w.view(np.int64)) or \
            np.array_equal(g, w, equal_nan=True) and \
            np.array_equal(np.signbit(g), np.signbit(w))
    assert np.any(np.abs(args[0]) > 2.0 ** 27 * np.abs(args[1]))  # the shortcuts were taken
    assert np.any(np.abs(args[2]) < 2.0 ** -54) and np.any(np.abs(args[3]) >= 22.0)
    assert np.any(args[4] < -746.0) and np.any((args[4] > -746.0) & (got[3] == 0.0))


def test_a_helper_of_another_form_is_left_as_it_is():
    src = "#include <math.h>\ncasadi_real casadi_hypot(casadi_real x, casadi_real y) {\n" \
          "  return sqrt(x*x+y*y);\n}\n"
    assert jit.fast_helpers(src) == src


def test_rewritten_code_is_not_rewritten_again():
    x = ca.SX.sym("x")
    src = jit._c_source(ca.Function("f", [x], [ca.tanh(ca.hypot(x, 1.0))]), "u_f.c")
    assert jit.fast_helpers(src) == src and src.count("hera_tanh(") == 2


def test_a_unit_that_does_not_compile_leaves_no_library_and_a_warning(tmp_path, monkeypatch):
    """A failed compile in either lane: no library is written (the others' units compiled
    or not), the caller gets None and a warning, and CasADi's VM is used."""
    monkeypatch.setenv("HERA_CACHE", str(tmp_path))
    f = _tiny()

    def units():
        yield "u_tiny.c", (f,)
        yield "u_broken.c", "this is not C;\n"
        yield "u_tiny2.c", (f,)

    with pytest.warns(UserWarning, match="not compiled"):
        assert jit.compiled_libraries({"lib": ("broken", f, units)}) is None
    assert not list((tmp_path / "jit").glob("*.so"))
    assert not [p for p in (tmp_path / "jit").iterdir() if p.is_dir()]  # no build folder left


def test_the_rewritten_code_compiles_as_c89_and_names_are_left_alone(tmp_path):
    """The shortcuts keep CasADi's pre-C99 branch (decimal constants, no C99 calls there),
    and only the calls on the right of an assignment are rewritten, not a name that reads
    like one."""
    from hera_sym.core.cbuild import find_compiler

    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [ca.tanh(x) + ca.exp(x) + ca.hypot(x, 2.0) + ca.log1p(x)],
                    ["in_exp(x)"], ["tanh(y)"])
    src = jit._c_source(f, "u_f.c")
    assert '"in_exp(x)"' in src and '"tanh(y)"' in src and "=hera_exp(" in src
    path = tmp_path / "u_f.c"
    path.write_text(src)
    subprocess.run([*find_compiler(), "-std=c89", "-Werror=implicit-function-declaration", "-c",
                    str(path), "-o",
                    str(tmp_path / "u_f.o")], check=True, capture_output=True)


def test_an_interrupt_during_the_build_stops_its_compilers(tmp_path, monkeypatch):
    """An interrupt while the units are made (here: raised by the next unit, the first one's
    compiler running, a command that would take a minute) ends the running compilers and
    leaves no library and no build folder, at once."""
    import sys
    import time

    monkeypatch.setenv("HERA_CACHE", str(tmp_path))
    monkeypatch.setattr(jit, "find_compiler",
                        lambda: [sys.executable, "-c", "import time; time.sleep(60)"])
    started, popen = [], subprocess.Popen

    def recording_popen(cmd, *a, **k):
        proc = popen(cmd, *a, **k)
        if tuple(cmd) != CompilerGroup.WATCHDOG:  # a compiler, not the group's leader
            started.append(proc)
        return proc

    monkeypatch.setattr(jit.subprocess, "Popen", recording_popen)
    f = _tiny()

    def units():
        yield "u_tiny.c", (f,)
        deadline = time.perf_counter() + 10.0
        while not started and time.perf_counter() < deadline:  # its compiler has started
            time.sleep(0.01)
        raise KeyboardInterrupt

    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        jit.compiled_libraries({"lib": ("slow", f, units)})
    assert time.perf_counter() - t0 < 20.0
    assert started and all(proc.poll() is not None for proc in started)  # none outlives it
    assert not list((tmp_path / "jit").glob("*.so"))
    assert not [p for p in (tmp_path / "jit").iterdir() if p.is_dir()]


def test_an_empty_hera_cache_is_the_default_cache_not_the_current_folder(monkeypatch,
                                                                         tmp_path):
    """``HERA_CACHE=`` (set, empty) had put the compiled libraries and fitted B-splines into
    the current folder; it is the default folder, as unset. ``~`` is the home folder."""
    from pathlib import Path

    from hera_sym.core.cbuild import cache_dir

    monkeypatch.delenv("HERA_CACHE", raising=False)
    default = cache_dir()
    assert default == Path.home() / ".cache" / "hera"
    for empty in ("", "  "):
        monkeypatch.setenv("HERA_CACHE", empty)
        assert cache_dir() == default
    monkeypatch.setenv("HERA_CACHE", "~/hera-cache")
    assert cache_dir() == Path.home() / "hera-cache"
    monkeypatch.setenv("HERA_CACHE", str(tmp_path))
    assert cache_dir() == tmp_path


def test_an_interrupted_build_leaves_no_compiler_child_running(tmp_path, monkeypatch):
    """The compiler driver's children (gcc's cc1) end with it: stopping the lanes killed the
    driver alone, and its cc1 ran on, orphaned (found by a review of the FMU export, which
    had the same leak). Interrupted once the child runs (its pid written: no race)."""
    import time

    from processes import endless_compiler, ends_soon, runs

    monkeypatch.setenv("HERA_CACHE", str(tmp_path / "cache"))
    cc, pidfile = endless_compiler(tmp_path)
    monkeypatch.setattr(jit, "find_compiler", lambda: [str(cc)])
    f = _tiny()

    def units():
        yield "u_tiny.c", (f,)
        deadline = time.monotonic() + 10.0
        while not pidfile.exists() and time.monotonic() < deadline:  # the cc1 runs
            time.sleep(0.01)
        raise KeyboardInterrupt

    try:
        with pytest.raises(KeyboardInterrupt):
            jit.compiled_libraries({"lib": ("slow", f, units)})
        assert pidfile.exists()
        assert ends_soon(int(pidfile.read_text())), "the compiler's child outlived the build"
    finally:
        if pidfile.exists() and runs(int(pidfile.read_text())):
            os.kill(int(pidfile.read_text()), signal.SIGKILL)


def test_two_optional_libraries_that_fail_leave_the_required_one(tmp_path, monkeypatch):
    """One optional library fails to compile and, in the retry without it, another fails to
    link: both are left out, each with its warning, and the required one is built."""
    monkeypatch.setenv("HERA_CACHE", str(tmp_path))
    f = _tiny()
    specs = {"need": ("need", f, lambda: {"u_need.c": (f,)}),
             "nocc": ("nocc", "two-a", lambda: {"u_nocc.c": "this is not C;\n"}),
             "nold": ("nold", "two-b", lambda: {"u_nold.c": "int hera_nold(void) { return 3; }\n"},
                      ("-l:libnot-there.so",))}
    with pytest.warns(UserWarning, match="going on without it") as seen:
        libs = jit.compiled_libraries(specs, optional=("nocc", "nold"))
    assert sorted(libs) == ["need"] and Path(libs["need"]).is_file()
    said = " ".join(str(w.message) for w in seen)
    assert "nocc-" in said and "nold-" in said and "VM is used" not in said


@pytest.mark.parametrize("where", ["compile", "link"])
def test_an_optional_library_that_fails_drops_only_itself(tmp_path, monkeypatch, where):
    """Two optional libraries and a required one built together: the one whose unit does not
    compile (or whose link fails) is left out with a warning naming it, the other optional
    one and the required one are built, and only the failed one is not tried again."""
    monkeypatch.setenv("HERA_CACHE", str(tmp_path))
    f = _tiny()
    bad, link = (("this is not C;\n", ()) if where == "compile" else
                 ("int hera_ok(void) { return 1; }\n", ("-l:libnot-there.so",)))
    specs = {"need": ("need", f, lambda: {"u_need.c": (f,)}),
             "good": ("good", "int hera_good(void) { return 2; }\n",
                      lambda: {"u_good.c": "int hera_good(void) { return 2; }\n"}),
             "bad": ("bad", bad + where, lambda: {"u_bad.c": bad}, link)}
    with pytest.warns(UserWarning, match=r"bad-\w+\.so not compiled .*going on without it"):
        libs = jit.compiled_libraries(specs, optional=("good", "bad"))
    assert sorted(libs) == ["good", "need"]
    assert all(Path(p).is_file() for p in libs.values())
    assert [Path(p).name.split("-")[0] for p in jit._FAILED if str(tmp_path) in str(p)] == ["bad"]


def test_a_library_is_found_whatever_casadi_cached_in_the_process(ac, tmp_path, monkeypatch):
    """A key function calling a table: once the table's interpolant has been differentiated
    (as a trim on the VM does), its serialization and so the quick key change; the library
    is found by its stable key, not compiled again, and the new quick name links to it. Two
    tables with the same name and other data key two libraries."""
    from hera_sym.core.bspline_kernels import stable_key_text
    from hera_sym.model.tables import TableSet

    monkeypatch.setenv("HERA_CACHE", str(tmp_path))
    ts = TableSet({"CL": ac.dataset.tables["CL"]})
    fun, _ = ts.interpolants["CL"]
    x = ca.SX.sym("x", fun.size1_in(0))
    f = ca.Function("key_cl", [x], [2.0 * fun(x)])
    specs = {"lib": ("stable", f, lambda: {"u_cl.c": (f,)})}
    first = jit.compiled_libraries(specs, stable=stable_key_text)["lib"]
    quick_before = jit._library_path(tmp_path / "jit", "stable", f, jit.find_compiler(), "")
    ca.Function("d", [x], [ca.jacobian(fun(x), x)])  # CasADi caches the table's derivatives
    quick_after = jit._library_path(tmp_path / "jit", "stable", f, jit.find_compiler(), "")
    assert quick_after != quick_before and Path(first).is_file()

    def no_build(*_):
        raise AssertionError("compiled again")

    monkeypatch.setattr(jit, "_build_libraries", no_build)
    again = jit.compiled_libraries(specs, stable=stable_key_text)["lib"]
    assert again == first and quick_after.resolve() == Path(first).resolve()
    assert jit.compiled_libraries(specs, stable=stable_key_text)["lib"] == str(quick_after)
    # the same table's name and breakpoints with other values: another stable key
    table = ac.dataset.tables["CL"]
    changed = dataclasses.replace(table, values=table.values * (1.0 + 1e-15))
    g, _ = TableSet({"CL": changed}).interpolants["CL"]
    assert stable_key_text(ca.Function("key_cl", [x], [2.0 * g(x)])) != stable_key_text(f)
    same = TableSet({"CL": table}).interpolants["CL"][0]  # a new interpolant of the same data
    assert stable_key_text(ca.Function("key_cl", [x], [2.0 * same(x)])) == stable_key_text(f)


_KILLED_BUILD = """
import sys
import casadi as ca
from hera_sym.core import jit
x = ca.SX.sym("x", 3)
f = ca.Function("tiny", [x], [ca.sin(x) * x[0]])
jit.find_compiler = lambda: [sys.argv[1]]
jit.compiled_libraries({"lib": ("slow", f, lambda: {"u_tiny.c": (f,)})})
"""


def test_a_build_killed_outright_takes_its_compilers_with_it(tmp_path, monkeypatch):
    """SIGKILL leaves no handler to stop the compilers: they ran on, orphaned, until their
    compile ended (a worker outliving its parent). Their group's watchdog sees the pipe from
    the killed process close and kills the group, the compiler's child (gcc's cc1) too.
    Killed once that child runs (its pid written: no race). The build folder it leaves in
    the cache is removed by the next build (no process holds its lock); a running build's
    is not."""
    import sys

    from processes import endless_compiler, ends_soon, kill_when_compiling, runs

    cc, pidfile = endless_compiler(tmp_path)
    env = {**os.environ, "HERA_CACHE": str(tmp_path / "cache")}
    monkeypatch.setenv("HERA_CACHE", str(tmp_path / "cache"))
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_BUILD, str(cc)], env=env,
                            stderr=subprocess.PIPE)
    try:
        kill_when_compiling(proc, pidfile)
        assert ends_soon(int(pidfile.read_text())), "the compiler's child outlived the build"
        jit_dir = tmp_path / "cache" / "jit"
        left = [p for p in jit_dir.iterdir() if p.is_dir()]
        assert len(left) == 1 and left[0].name.startswith("build-"), left
        # a running build's folder stays (its lock held, here by this process), and so does
        # one whose build has not taken its lock yet
        live, new = jit_dir / "build-live", jit_dir / "build-new"
        live.mkdir()
        new.mkdir()
        fd = os.open(live / ".lock", os.O_RDWR | os.O_CREAT)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            jit.compiled_libraries({"lib": ("tiny", _tiny(), lambda: {"u.c": (_tiny(),)})})
            assert sorted(p.name for p in jit_dir.iterdir() if p.is_dir()) == \
                ["build-live", "build-new"]
        finally:
            os.close(fd)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
        if pidfile.exists() and runs(int(pidfile.read_text())):
            os.kill(int(pidfile.read_text()), signal.SIGKILL)


def test_a_forked_child_does_not_keep_the_compilers_group_alive():
    """A child forked (not exec'd) while a compilers' group is open got a copy of the pipe
    its watchdog waits on: the group outlived this process as long as the child lived (a
    review found it; multiprocessing forks by default on Linux). The child now drops it."""
    import threading

    group = CompilerGroup()
    child = os.fork()
    if child == 0:  # the child: live on, as a pool worker would
        try:
            signal.pause()
        finally:
            os._exit(0)
    try:
        closing = threading.Thread(target=group.close)
        closing.start()
        closing.join(30.0)
        assert not closing.is_alive(), "the forked child kept the watchdog waiting"
        assert group._leader.poll() is not None
    finally:
        os.kill(child, signal.SIGKILL)
        os.waitpid(child, 0)


def test_a_stopped_group_starts_no_compiler():
    """After kill() a group has no watchdog: a compiler started in it would outlive this
    process, so none is (its process group would still have taken it)."""
    group = CompilerGroup()
    group.kill()
    with pytest.raises(OSError, match="stopped"):
        group.popen(["true"])
    group.close()
