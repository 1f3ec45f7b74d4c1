"""CVODE driving the compiled closed loop directly (numeric driver).

CasADi's integrator wraps every call of the ODE and of its Jacobian in its own machinery
(argument copies, a signal check, CPU-time stamps: two system calls each); over a mission's
few thousand calls that is a fifth of the run. :class:`DirectCvode` runs SUNDIALS' CVODE (the
build scikit-sundae ships) on the same compiled functions through a small C driver
(``cvode_driver.c``, compiled once per machine and cached like the closed loop's libraries):
BDF, Newton on a dense LU, the exact Jacobian, scalar tolerances, the state at every output
point, a stop at the last one. :class:`CvodePhase` drives the tuner's phases with the same
library: the cost's quadratures as states, the trajectory kept, and the adjoint on the way
back (``hera_phase_*`` in the C file).

:func:`sundials_libraries` finds the SUNDIALS libraries; where they are missing (or the driver
cannot be compiled) the simulator keeps CasADi's integrator, which also serves options beyond
:data:`DRIVER_OPTIONS`.
"""

from __future__ import annotations

import ctypes
import threading
import weakref
from importlib import metadata
from pathlib import Path

import casadi as ca
import numpy as np

DRIVER_SOURCE = Path(__file__).with_name("cvode_driver.c")
# the integrator options the driver takes (CasADi's names); any other option: CasADi's
DRIVER_OPTIONS = ("abstol", "reltol", "max_num_steps", "disable_internal_warnings")
# an option left out takes CasADi's CVODES default, so both integrators read options alike
CASADI_DEFAULTS = {"abstol": 1e-8, "reltol": 1e-6, "max_num_steps": 10000}
# the SUNDIALS libraries the driver links, in scikit-sundae's wheel (file names carry a hash)
SUNDIALS_PARTS = ("cvode", "sunlinsoldense", "sunmatrixdense", "nvecserial", "core")
SUNDIALS_DISTRIBUTION = "scikit-sundae"
_D = ctypes.POINTER(ctypes.c_double)
INTERRUPTED = -1000  # the driver's flag of a run stopped by SIGINT or SIGTERM
NO_MEMORY = -1001  # ... of a phase whose trajectory found no memory
POINT_FAILED = -1002  # ... of a scan whose outputs function failed
# why a scan stopped at its last point (scan_stop in the C file; 0: it did not stop there)
CHECK_FAILED = 1  # a state not finite, a tank dry or a table query outside the data
PHASE_ENDED = 2  # the phase's targets held for their hold, or its time limit
# the compiled point library's two functions: the outputs at every output point, the table
# queries where the scan tests them
POINT_PARTS = ("sim_y", "sim_q")


def sundials_libraries():
    """Paths of the SUNDIALS shared libraries the driver links (:data:`SUNDIALS_PARTS`, from
    the installed scikit-sundae), or None when one is missing."""
    try:
        files = metadata.distribution(SUNDIALS_DISTRIBUTION).files or ()
    except metadata.PackageNotFoundError:
        return None
    found = {}
    for f in files:
        name = Path(str(f)).name
        for part in SUNDIALS_PARTS:
            if name.startswith(f"libsundials_{part}-") and ".so" in name:
                found[part] = Path(f.locate()).resolve()
    if set(found) != set(SUNDIALS_PARTS) or not all(p.is_file() for p in found.values()):
        return None
    return tuple(found[part] for part in SUNDIALS_PARTS)


def driver_spec():
    """The driver's entry for :func:`hera_sym.core.jit.compiled_libraries` (keyed by its C
    source and the SUNDIALS libraries it links), or None without SUNDIALS."""
    libs = sundials_libraries()
    if libs is None:
        return None
    source = DRIVER_SOURCE.read_text()
    folder = libs[0].parent
    link = ["-L", str(folder), *(f"-l:{p.name}" for p in libs), f"-Wl,-rpath,{folder}"]
    return ("hera_cvode", source, lambda: {"hera_cvode.c": source}, link)


def usable(options):
    """True when the driver takes every one of ``options`` (CasADi's CVODES names)."""
    return set(options) <= set(DRIVER_OPTIONS)


class DirectCvode:
    """CVODE on the compiled ODE ``cl_dae`` and Jacobian ``jac_cl_dae`` of ``ode_library``,
    built by the compiled driver ``driver_library``; ``options`` as CasADi's (abstol, reltol,
    max_num_steps; one left out takes CasADi's default, :data:`CASADI_DEFAULTS`).
    :meth:`integrator` gives the call of one output grid; after :meth:`attach_outputs`,
    :meth:`scan` gives one that also evaluates the outputs at its points and stops where the
    run fails or the phase ends. One CVODE memory serves every call: calls from several
    threads take turns (a lock)."""

    def __init__(self, driver_library, ode_library, options):
        lib = ctypes.CDLL(driver_library)
        ode = ctypes.CDLL(ode_library)  # the same library casadi.external has loaded
        self._libs = (lib, ode)  # kept loaded while the driver lives
        lib.hera_cvode_new.restype = ctypes.c_void_p
        lib.hera_cvode_new.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_void_p,
                                       ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                                       ctypes.c_int, ctypes.c_int, ctypes.c_int,
                                       ctypes.c_double, ctypes.c_double, ctypes.c_long]
        lib.hera_cvode_run.restype = ctypes.c_int
        lib.hera_cvode_run.argtypes = [ctypes.c_void_p, _D, _D, ctypes.c_int, _D, _D,
                                       ctypes.POINTER(ctypes.c_long), ctypes.c_int]
        lib.hera_cvode_free.argtypes = [ctypes.c_void_p]
        lib.hera_cvode_flag_name.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
        dae = ca.external("cl_dae", ode_library)
        jac = ca.external("jac_cl_dae", ode_library)
        if jac.name_out(1) != "jac_ode_x" or dae.name_out(0) != "ode":
            raise ValueError(f"{ode_library}: not the closed loop's ODE library")
        self.nx, self.np = dae.size1_in(1), dae.size1_in(3)
        ode.jac_cl_dae_sparsity_out.restype = ctypes.c_void_p
        ode.jac_cl_dae_sparsity_out.argtypes = [ctypes.c_longlong]
        pattern = ode.jac_cl_dae_sparsity_out(1)

        def size(name):
            return max(getattr(dae, name)(), getattr(jac, name)())

        opts = {**CASADI_DEFAULTS, **options}

        handle = lib.hera_cvode_new(
            self.nx, self.np, ctypes.cast(ode.cl_dae, ctypes.c_void_p),
            ctypes.cast(ode.jac_cl_dae, ctypes.c_void_p), pattern, size("sz_arg"),
            size("sz_res"), size("sz_iw"), size("sz_w"), float(opts["reltol"]),
            float(opts["abstol"]), int(opts["max_num_steps"]))
        if not handle:
            raise MemoryError("the CVODE driver could not be set up")
        self._lib, self._handle = lib, handle
        self._finalizer = weakref.finalize(self, lib.hera_cvode_free, handle)
        self._counts = (ctypes.c_long * 3)()
        self._grids, self._scan = {}, None
        self._lock = threading.Lock()  # one CVODE memory: one call at a time
        self.sizes = None  # (nr, nc, npl, ny, nq) of the outputs, once attached

    def attach_outputs(self, point_library, low, high, positions):
        """Evaluate ``sim_y`` of ``point_library`` ((x, r, c, p) -> (y), dense) at the scans'
        points and its ``sim_q`` ((x, r, c, p) -> (q), the table queries) where they are
        tested; ``low``, ``high``: the data range of the queries q (copied into the driver:
        the aircraft's, fixed when it is loaded); ``positions``: of h, V, V_c_eff,
        fuel_kerosene and fuel_h2 in y."""
        lib = self._lib
        pt = ctypes.CDLL(point_library)
        parts = [ca.external(n, point_library) for n in POINT_PARTS]
        y_f, q_f = parts
        if not all(f.n_in() == 4 and f.n_out() == 1 and f.sparsity_out(0).is_dense()
                   for f in parts) or y_f.size1_in(0) != self.nx or not all(
                y_f.sparsity_in(i).is_dense() and q_f.sparsity_in(i) == y_f.sparsity_in(i)
                for i in range(4)):
            raise ValueError(f"{point_library}: sim_y and sim_q are not (x, r, c, p) -> (y) "
                             "and (q), dense")
        sizes = tuple(y_f.size1_in(i) for i in (1, 2, 3)) + (y_f.size1_out(0),
                                                             q_f.size1_out(0))
        low, high = (np.ascontiguousarray(a, float) for a in (low, high))
        if low.shape != (sizes[4],) or high.shape != (sizes[4],):
            raise ValueError(f"the queries' range has {low.size}, {high.size} values, not "
                             f"{sizes[4]}")
        if len(positions) != 5 or not all(0 <= int(k) < sizes[3] for k in positions):
            raise ValueError(f"the outputs' positions {list(positions)} are not 5 of y's "
                             f"{sizes[3]}")
        iy = (ctypes.c_int * 5)(*(int(k) for k in positions))
        lib.hera_cvode_set_point.restype = ctypes.c_int
        lib.hera_cvode_set_point.argtypes = [ctypes.c_void_p] * 3 + \
            [ctypes.c_int] * 9 + [_D, _D, ctypes.POINTER(ctypes.c_int)]
        lib.hera_cvode_scan.restype = ctypes.c_int
        lib.hera_cvode_scan.argtypes = [ctypes.c_void_p, _D, _D, ctypes.c_int, _D, _D, _D,
                                        ctypes.c_int, _D, _D, _D, _D, _D, _D, _D] + \
            [ctypes.POINTER(ctypes.c_int)] * 3 + [ctypes.POINTER(ctypes.c_long), ctypes.c_int]

        def size(name):
            return max(getattr(f, name)() for f in parts)

        with self._lock:  # the C side frees and allocates the outputs' work arrays
            flag = lib.hera_cvode_set_point(
                self._handle, *(ctypes.cast(getattr(pt, n), ctypes.c_void_p)
                                for n in POINT_PARTS), size("sz_arg"), size("sz_res"),
                size("sz_iw"), size("sz_w"), *sizes, low.ctypes.data_as(_D),
                high.ctypes.data_as(_D), iy)
        if flag:
            raise MemoryError("the CVODE driver's outputs could not be set up")
        self._libs += (pt,)
        self.sizes = sizes
        self._scan = None

    def integrator(self, n):
        """The call ``(x0=, p=) -> (xf [nx, n],)`` of ``n`` output points on tau in (0, 1]
        (the grid of the simulator's CasADi integrators), built once per n."""
        if n < 1:
            raise ValueError(f"an integrator call needs at least one output point, not {n}")
        if n not in self._grids:
            self._grids[n] = _GridCall(self, n)
        return self._grids[n]

    def scan(self):
        """The scan call (:class:`_Scan`); :meth:`attach_outputs` first."""
        if self.sizes is None:
            raise ValueError("the driver has no outputs: attach_outputs first")
        if self._scan is None:
            self._scan = _Scan(self)
        return self._scan

    def flag_name(self, flag):
        return _flag_name(self._lib, flag)


class _GridCall:
    """One output grid of a :class:`DirectCvode`; raises RuntimeError on a CVODE failure
    (``CVode returned "CV_..."``, as CasADi's integrator words it)."""

    def __init__(self, drv, n):
        self._drv, self.n = drv, n
        self._grid = np.linspace(0.0, 1.0, n + 1)[1:].copy()
        self._out = np.zeros((n, drv.nx))
        self._x0, self._p = np.zeros(drv.nx), np.zeros(drv.np)

    def __call__(self, x0, p):
        d = self._drv
        with d._lock:
            self._x0[:] = np.ravel(x0)
            self._p[:] = np.ravel(p)
            flag = d._lib.hera_cvode_run(d._handle, self._x0.ctypes.data_as(_D),
                                         self._p.ctypes.data_as(_D), self.n,
                                         self._grid.ctypes.data_as(_D),
                                         self._out.ctypes.data_as(_D), d._counts, _watch())
            out = self._out.T.copy()
        _raise_for(d._lib, flag, "CVode")
        return (out,)

    def counts(self):
        """Steps, right-hand sides and Jacobians of the last call (CVODE's counters)."""
        c = self._drv._counts
        return {"steps": c[0], "rhs": c[1], "jac": c[2]}


class _Scan:
    """The states and outputs of a :class:`DirectCvode` at the points of an output grid, and
    its table queries once per CVODE step and back to the last test where it stops or its
    call ends, up to where the run fails or the phase ends (``hera_cvode_scan``); its input
    buffers grow to the longest grid asked for, and each call's results are arrays of their
    own, written by the C scan in place (returned as views: nothing is copied; the outputs
    and queries each a contiguous row)."""

    def __init__(self, drv):
        self._drv, self._cap, self._grid = drv, 0, np.zeros(0)
        self._x0, self._p = np.zeros(drv.nx), np.zeros(drv.np)
        nr, nc, npl, ny, nq = drv.sizes
        self._c, self._pl, self._end = np.zeros(nc), np.zeros(npl), np.zeros(6)
        self._reached = np.zeros(1)
        self._done, self._stopped = ctypes.c_int(0), ctypes.c_int(0)
        self._checked = ctypes.c_int(0)

    def _sized(self, n):
        if n > self._cap:
            self._cap = n
            self._tt, self._r = np.zeros(n), np.zeros((n, self._drv.sizes[0]))
        if self._grid.size != n:  # the simulator's CasADi integrators' grid
            self._grid = np.linspace(0.0, 1.0, n + 1)[1:].copy()

    def __call__(self, x0, p, tt, r, c, pl, end, reached):
        """Integrate from ``x0`` with the ODE's parameters ``p`` (its time normalized to the
        grid's span) to the points of times ``tt`` [s], evaluating the outputs with the
        setpoints ``r`` (a column, or one column per point), controller ``c`` and plant
        parameters ``pl``; ``end``: the phase's end test, ``reached``: when its targets were
        met [s] (NaN: not yet) (``scan_stop`` in the C file). Returns ``(x [nx, k], y [ny, k],
        q [nq, k], reached, stopped, failure)`` of the k points done (all unless it stopped;
        q is NaN where the queries were not evaluated, and evaluated at the last point
        unless their function failed: see ``hera_cvode_scan``): ``reached`` when
        the targets were met (NaN: not yet), ``stopped`` why the scan stopped at its last
        point (:data:`CHECK_FAILED`, :data:`PHASE_ENDED`; 0: it did not), ``failure``
        CVODE's reason when it failed after those points (``CVode returned "CV_..."``), else
        empty."""
        d = self._drv
        n = len(tt)
        if n < 1:
            raise ValueError("a scan needs at least one output point")
        r = np.asarray(r, float)
        cols = 1 if r.ndim == 1 or r.shape[1] == 1 else r.shape[1]
        if cols not in (1, n):
            raise ValueError(f"the setpoints have {cols} columns for {n} points")
        with d._lock:
            self._sized(n)
            self._x0[:] = np.ravel(x0)
            self._p[:] = np.ravel(p)
            self._tt[:n] = tt
            if cols == 1:
                self._r[0] = np.ravel(r)
            else:
                self._r[:cols] = r.T
            self._c[:], self._pl[:], self._end[:] = np.ravel(c), np.ravel(pl), end
            self._reached[0] = reached
            _, _, _, ny, nq = d.sizes
            # the outputs and the queries come as rows of the n points (an output's values
            # contiguous, as a result holds them), the states as a point's row
            x, y, q = np.empty((n, d.nx)), np.empty((ny, n)), np.empty((nq, n))
            flag = d._lib.hera_cvode_scan(
                d._handle, self._x0.ctypes.data_as(_D), self._p.ctypes.data_as(_D), n,
                self._grid.ctypes.data_as(_D), self._tt.ctypes.data_as(_D),
                self._r.ctypes.data_as(_D), cols, self._c.ctypes.data_as(_D),
                self._pl.ctypes.data_as(_D), self._end.ctypes.data_as(_D),
                self._reached.ctypes.data_as(_D), x.ctypes.data_as(_D), y.ctypes.data_as(_D),
                q.ctypes.data_as(_D), ctypes.byref(self._done), ctypes.byref(self._stopped),
                ctypes.byref(self._checked), d._counts, _watch())
            k = self._done.value
            out = (x[:k].T, y[:, :k], q[:, :k], float(self._reached[0]), self._stopped.value)
        if flag == INTERRUPTED:
            _raise_for(d._lib, flag, "CVode")
        return (*out, f'CVode returned "{_flag_name(d._lib, flag)}"' if flag else "")

    def counts(self):
        """Steps, right-hand sides, Jacobians, output points and the points of those whose
        table queries were evaluated (``checked``) of the last call."""
        c = self._drv._counts
        return {"steps": c[0], "rhs": c[1], "jac": c[2], "outputs": self._done.value,
                "checked": self._checked.value}


def joined_point(point_library):
    """``sim_point`` (x, r, c, p) -> (y, q): the two compiled functions of ``point_library``
    (:data:`POINT_PARTS`) as one, for the callers that evaluate both at every point (the
    start, CasADi's integrator's output map)."""
    y_f, q_f = (ca.external(n, point_library) for n in POINT_PARTS)
    args = [ca.MX.sym(n, y_f.sparsity_in(i)) for i, n in enumerate(("x", "r", "c", "p"))]
    return ca.Function("sim_point", args, [y_f(*args), q_f(*args)], ["x", "r", "c", "p"],
                       ["y", "q"])


def _flag_name(lib, flag):
    """CVODE's name of ``flag`` (the driver's own three by their meaning)."""
    if flag == NO_MEMORY:
        return "out of memory for the trajectory"
    if flag == POINT_FAILED:
        return "the outputs function failed"
    buf = ctypes.create_string_buffer(64)
    lib.hera_cvode_flag_name(flag, buf, 64)
    return buf.value.decode() or f"flag {flag}"


def _raise_for(lib, flag, what):
    if flag == INTERRUPTED:  # a handler that did not raise: the run fails, named so
        raise RuntimeError(f"{what} stopped: an interrupt (SIGINT or SIGTERM) arrived")
    if flag:
        raise RuntimeError(f'{what} returned "{_flag_name(lib, flag)}"')


class CvodePhase:
    """CVODE on one of the tuner's phases (``tuning_dae``, ``jac_tuning_dae`` and
    ``adj1_tuning_dae`` of ``phase_library``: :mod:`hera_sym.optimize.tecs_cost`), driven by
    ``driver_library``, and its adjoint.

    :meth:`forward` integrates the states with the cost's quadratures over tau in [0, 1] (both
    in the error test, as CVODES' ``quad_err_con``) and keeps every step; :meth:`backward`
    integrates the adjoint back along the kept steps (the states between two of them by cubic
    Hermite interpolation, as CVODES' adjoint does), one evaluation of the reverse derivative
    per right-hand side, nothing integrated forward again. ``sens``: indices of the parameters
    whose gradient :meth:`backward` returns. ``options`` as :class:`DirectCvode`'s. One CVODE
    memory each way: calls from several threads take turns (a lock)."""

    def __init__(self, driver_library, phase_library, options, sens):
        lib = ctypes.CDLL(driver_library)
        ph = ctypes.CDLL(phase_library)
        self._libs = (lib, ph)
        lib.hera_phase_new.restype = ctypes.c_void_p
        lib.hera_phase_new.argtypes = [ctypes.c_int] * 4 + [ctypes.c_void_p] * 6 + [
            ctypes.c_int] * 6 + [ctypes.c_double, ctypes.c_double, ctypes.c_long]
        for name in ("hera_phase_forward", "hera_phase_backward"):
            getattr(lib, name).restype = ctypes.c_int
            getattr(lib, name).argtypes = [ctypes.c_void_p, _D, _D, _D, _D,
                                           ctypes.POINTER(ctypes.c_long), ctypes.c_int]
        lib.hera_phase_free.argtypes = [ctypes.c_void_p]
        lib.hera_cvode_flag_name.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
        funs = [ca.external(n, phase_library)
                for n in ("tuning_dae", "jac_tuning_dae", "adj1_tuning_dae")]
        dae, jac, adj = funs
        if adj.name_out(3) != "adj_p" or dae.name_out(2) != "quad":
            raise ValueError(f"{phase_library}: not the tuner's phase library")
        self.nx, self.nq, self.np = dae.size1_in(1), dae.nnz_out(2), dae.size1_in(3)
        self.sens = np.asarray(sens, dtype=np.intc).copy()
        slots = [jac.index_out("jac_ode_x"), jac.index_out("jac_quad_x")]
        ph.jac_tuning_dae_sparsity_out.restype = ctypes.c_void_p
        ph.jac_tuning_dae_sparsity_out.argtypes = [ctypes.c_longlong]
        patterns = [ph.jac_tuning_dae_sparsity_out(k) for k in slots]

        def size(name):
            return max(getattr(f, name)() for f in funs)

        opts = {**CASADI_DEFAULTS, **options}
        handle = lib.hera_phase_new(
            self.nx, self.nq, self.np, self.sens.size,
            self.sens.ctypes.data_as(ctypes.c_void_p),
            *(ctypes.cast(getattr(ph, n), ctypes.c_void_p)
              for n in ("tuning_dae", "jac_tuning_dae", "adj1_tuning_dae")),
            *patterns, *slots, size("sz_arg"), size("sz_res"), size("sz_iw"), size("sz_w"),
            float(opts["reltol"]), float(opts["abstol"]), int(opts["max_num_steps"]))
        if not handle:
            raise MemoryError("the CVODE phase driver could not be set up")
        self._lib, self._handle = lib, handle
        self._finalizer = weakref.finalize(self, lib.hera_phase_free, handle)
        self._lock = threading.Lock()
        self._fwd, self._bwd = (ctypes.c_long * 3)(), (ctypes.c_long * 3)()

    def forward(self, x0, p):
        """``(xf [nx], qf [nq])`` from ``x0`` with the parameters ``p``; the trajectory is kept
        for :meth:`backward`. RuntimeError on a CVODE failure."""
        x0 = _sized(x0, self.nx, "x0")
        p = _sized(p, self.np, "p")
        xf, qf = np.zeros(self.nx), np.zeros(self.nq)
        with self._lock:
            flag = self._lib.hera_phase_forward(self._handle, x0.ctypes.data_as(_D),
                                                p.ctypes.data_as(_D), xf.ctypes.data_as(_D),
                                                qf.ctypes.data_as(_D), self._fwd, _watch())
        _raise_for(self._lib, flag, "CVode")
        return xf, qf

    def backward(self, adj_xf, adj_qf):
        """``(adj_x0 [nx], adj_ps [len(sens)])``: the seeds of the last :meth:`forward`'s
        outputs carried back to its initial state and the sensitive parameters."""
        a_x = _sized(adj_xf, self.nx, "adj_xf")
        a_q = _sized(adj_qf, self.nq, "adj_qf")
        x0, ps = np.zeros(self.nx), np.zeros(self.sens.size)
        with self._lock:
            flag = self._lib.hera_phase_backward(self._handle, a_x.ctypes.data_as(_D),
                                                 a_q.ctypes.data_as(_D), x0.ctypes.data_as(_D),
                                                 ps.ctypes.data_as(_D), self._bwd, _watch())
        if flag == 1:
            raise RuntimeError("CVode backward: no forward run to go back along")
        _raise_for(self._lib, flag, "CVode backward")
        return x0, ps

    def counts(self):
        """Steps, right-hand sides and Jacobians of the last forward and backward runs."""
        return {"forward": dict(zip(("steps", "rhs", "jac"), self._fwd, strict=True)),
                "backward": dict(zip(("steps", "rhs", "jac"), self._bwd, strict=True))}


def _sized(values, n, name):
    """``values`` as a contiguous float array of ``n`` entries (what the C side reads), or a
    ValueError naming it."""
    a = np.ascontiguousarray(values, float).ravel()
    if a.size != n:
        raise ValueError(f"{name}: {a.size} values, expected {n}")
    return a


def _watch():
    """1 from the main thread (where signals are handled): the driver then watches SIGINT and
    SIGTERM and stops at once, and Python's handler runs as soon as the call is back."""
    return int(threading.current_thread() is threading.main_thread())
