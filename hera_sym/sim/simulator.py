"""Closed-loop simulation: the closed loop integrated by CVODES (numeric driver).

:class:`Simulator` builds its CasADi integrators once per closed loop, on a normalized time
grid (the chunk length is a parameter): one for a full chunk and, built once each, one per
point count of a run's last, shorter chunk (nothing past a run's end is integrated); every run
and phase reuses them: scenario, setpoints, controller parameters and the initial trim enter as
parameters and initial state. With the direct driver (SUNDIALS' CVODE on the compiled closed
loop, :mod:`hera_sym.sim.cvode`) a run integrates a phase in one call (at most
:data:`SEGMENT_OUTPUTS` points) that evaluates the outputs at every point in C (the table
queries once a CVODE step and where it stops: ``hera_cvode_scan``) and stops right after the
point where the phase ends or the run fails; on CasADi's integrator it integrates
400-point chunks and evaluates their outputs in one mapped call. Either way the points are then
scanned for the phase's end condition, non-finite states, tables left and empty tanks. A
failure stops the run with a one-line reason naming the time, the state and the cause, and
keeps the results up to then.

Outputs: :class:`SimulationResult` with the time histories of the states and of the named
outputs of the closed loop (``hera_sym.control.closed_loop.CL_OUTPUTS``; every one by default,
a subset with ``Simulator(outputs=...)``), CSV with unit-bearing headers, and the summary of
``hera-sym sim --json`` (of a simulator with every output).
"""

from __future__ import annotations

import csv
import math
import re
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import casadi as ca
import numpy as np

from hera_sym.analysis.trim import trim
from hera_sym.control.closed_loop import (
    CL_OUTPUTS,
    CL_PARAMS,
    CL_STATES,
    SETPOINTS,
    SPAN,
    closed_loop,
)
from hera_sym.control.parameters import CONTROLLER
from hera_sym.core.bspline_kernels import SOURCE_KEY, kernels_of, stable_key_text
from hera_sym.core.buffered import Buffered
from hera_sym.core.caching import built_once
from hera_sym.core.call_jacobian import jacobian_function
from hera_sym.core.errors import DataError, HeraError, casadi_reason, in_context
from hera_sym.core.interrupts import guard, raise_pending
from hera_sym.core.jit import compiled_libraries, jit_enabled, merged
from hera_sym.core.signals import NamedVector, Signal
from hera_sym.core.smoothness import nonsmooth_operations
from hera_sym.model.plant import PARAMS, STATES, SUPERVISORY
from hera_sym.model.tables import out_of_range
from hera_sym.sim import cvode, start
from hera_sym.sim.scenarios import check_output_points

CHUNK_OUTPUTS = 400  # output points per call of CasADi's integrator (then scanned in Python)
# ... and at most per call of the direct driver, which scans in C and stops where the phase
# ends: a phase is one call (each call starts CVODE again at order 1 with a small step)
SEGMENT_OUTPUTS = 4000
# disable_internal_warnings: CVODES prints nothing; a failure is reported in one line
DEFAULT_OPTIONS = {"abstol": 1e-6, "reltol": 1e-7, "max_num_steps": 100000,
                   "disable_internal_warnings": True}
SATURATED = 0.5  # an activation above this counts as engaged (for the summary times)
START_ACTIVE = 0.05  # a protection activation at t = 0 from which a run notes its start
START_NOTE = "the start is not quiet"  # how that note begins
END_NOTE = " by the end ("  # in the note of targets not met at the run's end, before its time
_I_H_C, _I_MIN_ALTITUDE = SETPOINTS.index("h_c"), CONTROLLER.index("min_altitude")
# the outputs a run's own checks read (the failure scan, phase ends, the start note)
SCAN_OUTPUTS = ("h", "V", "fuel_kerosene", "fuel_h2", "V_c_eff")
# the outputs the direct driver's scan reads in C, in its order (cvode.DirectCvode.attach_outputs)
END_OUTPUTS = ("h", "V", "V_c_eff", "fuel_kerosene", "fuel_h2")
# the outputs the start note reads, at t = 0 only
START_OUTPUTS = ("V", "sigma_vmin", "sigma_vmax", "V_min", "V_max", "accel_c", "accel_c_raw")
# setpoints that may ramp within an integrator call (a scenario's [schedule]): their rates
RAMPED = {"h_c": "h_c_rate", "V_c": "V_c_rate", "Phi_c": "Phi_c_rate"}
_SPLIT_INDICES = list(SETPOINTS.indices(SUPERVISORY.names))  # the setpoints' power split
RAMPS = NamedVector("r_rate", [
    Signal("h_c_rate", "m/s", 0.0, "rate of the altitude setpoint within a call"),
    Signal("V_c_rate", "m/s^2", 0.0, "rate of the airspeed setpoint within a call"),
    Signal("Phi_c_rate", "1/s", 0.0, "rate of the supervisory power split within a call"),
])
# the integrator's parameters: the closed loop's inputs, the setpoints' rates and the chunk
# length
SIM_PARAMS = CL_PARAMS + RAMPS + SPAN


@dataclass
class SimulationResult:
    """Time histories of one run.

    Attributes
    ----------
    scenario : str
    t : (N,) time [s]
    x : (N, nx) closed-loop states (``hera_sym.control.closed_loop.CL_STATES``)
    y : dict name -> (N,) outputs in the units of ``hera_sym.control.closed_loop.CL_OUTPUTS``
    setpoints : (N, 5) the setpoints in force at each time, as columns in ``SETPOINTS`` order
        (h_c [m], V_c [m/s], track_vy [-], Phi_c [-], split_command [-])
    phase : (N,) index of the phase in force
    error : str, empty when the run finished
    notes : list of str (e.g. a phase whose targets were not reached)
    wall_time_s : float, integration and output evaluation
    """

    scenario: str
    t: np.ndarray
    x: np.ndarray
    y: dict
    setpoints: np.ndarray
    phase: np.ndarray
    error: str = ""
    notes: list = field(default_factory=list)
    wall_time_s: float = 0.0
    nonsmooth_ops: int = 0

    def continued(self, more):
        """This run followed by ``more``, a run started from this one's last state (its time
        counted from this one's end; its first point, this one's last, is not repeated)."""
        t0 = self.t[-1]
        error = more.error and f"{more.error} (the time counted from the continuation at " \
            f"t = {t0:.1f} s)"
        # the end notes: this run's end is not the joined run's; the continuation's, at the
        # joined run's end time
        ends = [re.sub(re.escape(END_NOTE) + r"[^)]* s\)", f"{END_NOTE}{t0 + more.t[-1]:g} s)",
                       n, count=1) for n in more.notes if END_NOTE in n]
        kept = [n for n in self.notes if END_NOTE not in n]
        kept += [n for n in more.notes if not n.startswith(START_NOTE) and END_NOTE not in n]
        return replace(
            self, t=np.concatenate([self.t, t0 + more.t[1:]]),
            x=np.concatenate([self.x, more.x[1:]]),
            y={n: np.concatenate([v, more.y[n][1:]]) for n, v in self.y.items()},
            setpoints=np.concatenate([self.setpoints, more.setpoints[1:]]),
            phase=np.concatenate([self.phase, more.phase[1:]]), error=error,
            notes=kept + ends,
            wall_time_s=self.wall_time_s + more.wall_time_s)

    def state(self, name):
        """Time history of one closed-loop state (by name, ``CL_STATES``)."""
        return CL_STATES.view(self.x.T)[name]

    def setpoint(self, name):
        """Time history of one setpoint in force (by name: ``h_c`` [m], ``V_c`` [m/s],
        ``track_vy`` [-]); ``setpoints`` holds them as columns in ``SETPOINTS`` order."""
        return SETPOINTS.view(self.setpoints.T)[name]

    def summary(self):
        """The ``hera-sym sim --json`` object (SI; angles in degrees where the key says so)."""
        y, t = self.y, self.t
        sat = y["sat_hi"] + y["sat_lo"]
        free = sat < 1.0 - SATURATED
        dt = np.diff(t, prepend=t[0])
        phi = float(np.sum(y["Phi"][free] * dt[free]) / np.sum(dt[free])) if np.any(
            free[1:]) else float("nan")
        return {
            "scenario": self.scenario,
            "duration_s": float(t[-1] - t[0]),
            "range_km": float((self.state("x_E")[-1] - self.state("x_E")[0]) / 1e3),
            "fuel_kerosene_kg": float(y["fuel_kerosene"][0] - y["fuel_kerosene"][-1]),
            "fuel_h2_kg": float(y["fuel_h2"][0] - y["fuel_h2"][-1]),
            "hybridization_mean": phi,
            "min_speed_ratio_stall": float(np.min(y["speed_ratio_stall"])),
            "max_altitude_m": float(np.max(y["h"])),
            "min_altitude_m": float(np.min(y["h"])),
            "final_altitude_m": float(y["h"][-1]),
            "final_speed_mps": float(y["V"][-1]),
            "max_theta_deg": math.degrees(float(np.max(y["theta"]))),
            "min_theta_deg": math.degrees(float(np.min(y["theta"]))),
            "soecp_time_s": float(np.sum(dt[y["soecp"] > SATURATED])),
            "poecp_time_s": float(np.sum(dt[y["poecp"] > SATURATED])),
            "nonsmooth_ops": int(self.nonsmooth_ops),
            "error": self.error or None,
            "notes": list(self.notes),
            "wall_time_s": float(self.wall_time_s),
        }

    def write_csv(self, path):
        """All outputs and states, then every setpoint in force (:data:`SETPOINTS`: ``V_c``
        is 0 where ``track_vy`` = 1 makes the speed command V_y) and the phase index, one row
        per time, header ``name [unit]``."""
        names = list(self.y)
        header = ["t [s]"] + [f"{n} [{CL_OUTPUTS.unit(n)}]" for n in names] + \
            [f"{s.name} [{s.unit}]" for s in CL_STATES if s.name not in self.y] + \
            [f"{s.name} [{s.unit}]" for s in SETPOINTS] + ["phase [-]"]
        extra = [i for i, s in enumerate(CL_STATES) if s.name not in self.y]
        path = Path(path)
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            for k in range(len(self.t)):
                # ten digits each: the times of a six-hour run on a 0.01 s grid, and a ramped
                # setpoint's, stay exact (six had rounded 10000.75 s to 10000.8)
                w.writerow([f"{self.t[k]:.10g}"] + [f"{self.y[n][k]:.10g}" for n in names]
                           + [f"{self.x[k, i]:.10g}" for i in extra]
                           + [f"{v:.10g}" for v in self.setpoints[k]]
                           + [str(int(self.phase[k]))])
        return path


class SimulationError(RuntimeError):
    """Raised by :meth:`Simulator.run` with ``strict=True``; carries the partial result."""
    def __init__(self, message, result):
        super().__init__(message)
        self.result = result


class Simulator:
    """A closed-loop simulator built once per closed loop and reused for every run.

    Parameters
    ----------
    cl : hera_sym.control.closed_loop.ClosedLoop
    options : dict, CVODES options (default :data:`DEFAULT_OPTIONS`)
    chunk_outputs : output points per call of CasADi's integrator (the direct driver takes a
        phase a call, at most :data:`SEGMENT_OUTPUTS` points)
    outputs : names of the closed loop's outputs the results hold (default: every one); the
        run's own checks need :data:`SCAN_OUTPUTS` at every point, which are always added
        (the start note's :data:`START_OUTPUTS` are evaluated at t = 0 only). A caller that
        reads a few (a campaign's observables) spares the evaluation of the rest.
    driver : ``"direct"`` (default): SUNDIALS' CVODE on the compiled closed loop through
        :mod:`hera_sym.sim.cvode`, where it can be built and takes the options; else, or with
        ``"casadi"``, CasADi's CVODES integrator. :attr:`driver` says which one runs.
    """

    def __init__(self, cl, options=None, chunk_outputs=CHUNK_OUTPUTS, jit=None, outputs=None,
                 driver="direct"):
        self.cl = cl
        if outputs is None:
            self.output_names = tuple(cl.output_names)
        else:
            unknown = sorted(set(outputs) - set(cl.output_names))
            if unknown:
                raise ValueError(f"outputs: {', '.join(unknown)} are not closed-loop outputs")
            self.output_names = tuple(dict.fromkeys((*outputs, *SCAN_OUTPUTS)))
        self.options = dict(DEFAULT_OPTIONS if options is None else options)
        self.m = int(chunk_outputs)
        self.segment = SEGMENT_OUTPUTS  # output points per call of the direct driver
        x, r, c, p = cl.x_sym, cl.r_sym, cl.c_sym, cl.p_sym
        span = ca.SX.sym("span")  # chunk length [s]: the ODE runs on tau in [0, 1]
        pp = SIM_PARAMS.vertcat({**SETPOINTS.unpack(r), **CONTROLLER.unpack(c),
                                 **PARAMS.unpack(p), **RAMPS.unpack(RAMPS.sym()),
                                 "span": span})
        ac = cl.aircraft
        xs = CL_STATES.unpack(x)
        xp = STATES.vertcat({k: xs[k] for k in STATES.names})
        rs = SETPOINTS.unpack(r)  # the range check of the plant as it flies: with the split
        q = ac.range_queries(xp, ca.vertcat(xs["delta_e"], xs["delta_T"]), p,
                             SUPERVISORY.vertcat({n: rs[n] for n in SUPERVISORY.names}))
        # ... and the envelope tables' queries of the closed loop (their altitude, mass and
        # speed-ratio axes), after the plant's: a run leaving them stops as one leaving the
        # plant's data does
        labels, exprs, lows, highs = cl.envelope_queries
        q = ca.vertcat(q, *exprs)
        self.query_labels = (*ac.query_labels, *labels)
        self.query_low = np.concatenate([ac.query_low, lows])
        self.query_high = np.concatenate([ac.query_high, highs])
        # one function for every output and table query of a point: one call per chunk
        point = ca.Function("sim_point", [x, r, c, p],
                            [ca.vertcat(*(cl.y_sym[n] for n in self.output_names)), q],
                            ["x", "r", "c", "p"], ["y", "q"])
        self._sources = (point, pp, span)  # what the compiled library is generated from
        jit = jit_enabled() if jit is None else jit
        if driver not in ("direct", "casadi"):
            raise ValueError(f"driver: {driver!r} is not 'direct' or 'casadi'")
        want_direct = driver == "direct" and cvode.usable(self.options)
        # the start note's values at t = 0 (one evaluation a run)
        start_fn = ca.Function("sim_start", [x, r, c, p], ca.cse([ca.vertcat(
            *(cl.y_sym[n] for n in START_OUTPUTS))]), ["x", "r", "c", "p"], ["y0"])
        libs = _compiled_closed_loop(cl, point, pp, span, want_direct,
                                     start_fn) if jit else None
        self._direct = self._direct_library = self._compiled_start = None
        self._start_fn, self._start_library = start_fn, None
        self._start = Buffered(start_fn, ("x", "r", "c", "p"), ("y0",))
        if libs is not None:  # ODE, its Jacobian and the outputs as compiled C
            if "cvode" in libs:
                self._direct_library = libs["cvode"]  # the CVODE driver
                try:
                    self._direct = self.direct_driver(libs["ode"], libs["point"])
                except (OSError, ValueError, MemoryError) as err:
                    warnings.warn(f"the CVODE driver {libs['cvode']} did not load ({err}); "
                                  "CasADi's integrator is used", stacklevel=2)
            if "start" in libs:  # the trim and the bumpless start (hera_sym.sim.start)
                try:
                    self._compiled_start = start.CompiledStart(cl, start_fn, libs["start"])
                except (OSError, RuntimeError) as err:  # casadi.external's failures
                    warnings.warn(f"the start's library {libs['start']} did not load "
                                  f"({err}); the start runs on CasADi's VM", stacklevel=2)
                else:
                    self._start_library = libs["start"]
                    self._start = self._compiled_start.outputs
            self._dae = ca.external("cl_dae", libs["ode"])
            point = cvode.joined_point(libs["point"])
            libs = (libs["ode"], libs["point"])
        else:  # CasADi's virtual machine, on the graphs with common subexpressions merged
            self._dae = merged(_dae_plain(cl, pp, span))
            point = ca.Function("sim_point", [x, r, c, p], ca.cse(point(x, r, c, p)),
                                ["x", "r", "c", "p"], ["y", "q"])
        self.compiled = libs is not None
        self.libraries = libs  # (ODE + Jacobian library, outputs library) paths, or None
        self.driver = "direct" if self._direct is not None else "casadi"  # what integrates
        self._integrators = {}  # output points per call -> CasADi's integrator
        self._point_fn, self._short_outputs = point, {}
        self.outputs = point.map(self.m)  # (x, r, c, p) -> (y [ny, m], q [nq, m])
        # numpy in, numpy out (Function.buffer): no DM is built per call
        self._outputs = Buffered(self.outputs, ("x", "r", "c", "p"), ("y", "q"))
        self._point = Buffered(point, ("x", "r", "c", "p"), ("y", "q"))

        self.nonsmooth_ops = len(nonsmooth_operations(cl.f))

    def direct_driver(self, ode_library, point_library):
        """The direct driver (:class:`hera_sym.sim.cvode.DirectCvode`) of the compiled ODE
        ``ode_library`` with the outputs of ``point_library`` at its points (what
        :meth:`run` integrates and scans with)."""
        drv = cvode.DirectCvode(self._direct_library, ode_library, self.options)
        drv.attach_outputs(point_library, self.query_low, self.query_high,
                           [self.output_names.index(n) for n in END_OUTPUTS])
        return drv

    def generated_functions(self):
        """The CasADi functions the closed loop's compiled libraries hold
        (:func:`compiled_functions`: ODE, Jacobian, outputs, table queries), built again for
        inspection (the smoothness proof; the start's library holds
        :func:`hera_sym.sim.start.units`)."""
        return compiled_functions(self.cl, *self._sources)

    @property
    def integrator(self):
        """CasADi's integrator of a full chunk (``x0``, ``p`` -> ``xf`` at :attr:`m` points),
        e.g. to map it over runs."""
        return self._casadi_integrator(self.m).fun

    def _integrator(self, n):
        """The integrator call ``(x0=, p=) -> (xf,)`` of ``n`` output points (n <= m; built
        once per n): the full chunk has :attr:`m`, the last chunk of a run only as many as
        are left, so that nothing past the run's end is integrated or scanned. Its
        ``counts()`` are the last call's steps, right-hand sides and Jacobians."""
        if self._direct is not None:
            return self._direct.integrator(n)
        return self._casadi_integrator(n)

    def _casadi_integrator(self, n):
        if n not in self._integrators:
            grid = np.linspace(0.0, 1.0, n + 1)[1:]
            f = ca.integrator(f"closed_loop_sim_{n}" if n != self.m else "closed_loop_sim",
                              "cvodes", self._dae, 0.0, grid, self.options)
            self._integrators[n] = _Integrated(f, ("x0", "p"), ("xf",))
        return self._integrators[n]

    def controller(self, controller_file=None):
        """The controller parameters (array in ``CONTROLLER`` order): the dataset's defaults,
        or overridden by the keys of ``controller_file`` (TOML)."""
        return self.cl.controller_defaults(controller_file)

    def initial_state(self, speed, altitude, mass, c, p=None):
        """Closed-loop state at the level trim (speed [m/s], altitude [m], mass [kg]) and the
        trim; on the compiled start (:mod:`hera_sym.sim.start`) where the closed loop is
        compiled."""
        comp = self._compiled_start
        op = trim(self.cl.aircraft, speed=speed, altitude=altitude, mass=mass, p=p,
                  calls=None if comp is None else comp.trim_calls)
        return self.cl.initial_state(op, c, calls=None if comp is None else
                                     comp.bumpless_calls), op

    def run(self, scenario, c=None, p=None, x0=None, strict=False):
        """Simulate a :class:`hera_sym.sim.scenarios.Scenario`; returns a
        :class:`SimulationResult` (``error`` set if the run stopped early, or a
        :class:`SimulationError` with ``strict``). Ctrl-C or SIGTERM during the run raises
        (:mod:`hera_sym.core.interrupts`), never a result."""
        with guard():
            return self._run(scenario, c, p, x0, strict)

    def _run(self, scenario, c, p, x0, strict):
        cl = self.cl
        n_total = check_output_points(f"scenario {scenario.name}", scenario.duration_s,
                                      scenario.output_step_s)
        c = cl.controller_defaults() if c is None else np.asarray(c, float)
        p = cl.params.defaults if p is None else np.asarray(p, float)
        mass = scenario.mass_kg if scenario.mass_kg is not None else \
            cl.aircraft.default_mass()
        fuels = None
        if scenario.kerosene_kg is not None:
            fuels = _fuel_load(cl.aircraft, scenario, p)
            mass = float(PARAMS.unpack(p)["zero_fuel_mass"]) + sum(fuels.values())
        notes = self._below_floor(scenario, c)
        t_wall = time.perf_counter()
        if x0 is None:
            try:
                x0, _ = self.initial_state(scenario.speed_mps, scenario.altitude_m, mass, c, p)
            except HeraError as err:  # the start comes from the scenario: name it
                where = scenario.path if scenario.path is not None else \
                    f"scenario {scenario.name}"
                raise in_context(err, f"{where}: [initial]") from None
            if fuels is not None:  # the trim depends on the total mass only
                x0 = CL_STATES.pack(fuels, base=x0)
        dt = scenario.output_step_s
        ts, xs, ys, rs, ph = [np.array([0.0])], [x0[None, :]], [], [], []
        t, x, k = 0.0, np.asarray(x0, float), 0
        phase_start, reached_at = 0.0, None
        r = self._setpoint(scenario.phases[0])
        first, q0 = self._point(x=x, r=r, c=c, p=p)
        # a start that fails the run's checks (a given x0 outside the data, say) stops the
        # run at t = 0, its point kept
        _, error = self._failure(0, np.zeros(1), x[:, None], first, q0)
        (y0,) = self._start(x=x, r=r, c=c, p=p)
        notes += self._start_notes(dict(zip(START_OUTPUTS, np.ravel(y0), strict=True)))
        ys.append(first)  # outputs as rows [ny, n], one column a point
        rs.append(r[None, :])
        ph.append(np.array([0]))
        done = 0  # output points after t = 0 so far
        settings = {}  # phase index -> (setpoints, their rates)
        while done < n_total and not error:
            phase = scenario.phases[k]
            if k not in settings:
                settings[k] = (self._setpoint(phase), self._rates(phase))
            r, rates = settings[k]
            if t > phase_start and np.any(rates):  # a ramp goes on from where it has got to
                r = r.copy()
                for name, rate in RAMPED.items():
                    r[SETPOINTS.index(name)] += RAMPS.unpack(rates)[rate] * (t - phase_start)
            # the last chunk ends at the run's end
            n = min(self.m if self._direct is None else self.segment, n_total - done)
            if phase.until == "time" and k < len(scenario.phases) - 1:  # ... a phase at its end
                left = math.ceil((phase_start + phase.duration_s - t) / dt - 1e-9)
                n = min(n, max(left, 1))
            span = n * dt
            tt = dt * np.arange(done + 1, done + n + 1)
            pp = sim_params(r, c, p, rates, span)  # the call's ODE ramps from r
            if np.any(rates):  # the setpoints in force at each output time
                r = np.repeat(r[:, None], n, axis=1)
                for name, rate in RAMPED.items():
                    r[SETPOINTS.index(name)] += RAMPS.unpack(rates)[rate] * (tt - t)
            failed, first = "", 0
            if self._direct is not None:  # integrated and scanned in C, up to a stop
                xf, y, q, reached, stopped, failed = self._segment()(
                    x, pp, tt, r, c, p, self._end_test(scenario, k, phase, phase_start),
                    math.nan if reached_at is None else reached_at)
                n = xf.shape[1]
                tt = tt[:n]
                r = r[:, :n] if r.ndim == 2 else r
                # the C test passed every point but the last (the table queries where it
                # tested them: hera_cvode_scan): only that one is read again, when a check
                # failed there (below)
                first, reached_at = max(n - 1, 0), None if math.isnan(reached) else reached
            else:
                try:
                    (xf,) = self._integrator(n)(x0=x, p=pp)
                except RuntimeError as err:
                    failed, n = casadi_reason(err), 0
                else:
                    y, q = self._eval_outputs(xf, r, c, p)
            if failed:
                raise_pending()  # an interrupt inside CVODE comes back as an RHS failure
                t_a, x_a = (float(tt[n - 1]), xf[:, n - 1]) if n else (t, x)
                t_b = t + span if self._direct is None else t_a + dt
                error = (f"integration failed between t = {t_a:.1f} s and {t_b:.1f} s "
                         f"(h = {self._h(x_a):.1f} m, V = {self._v(x_a):.2f} m/s): {failed}")
                if not n:
                    break
            if self._direct is not None and not failed and stopped != cvode.CHECK_FAILED:
                # the C test passed every point: the phase ended at the last one, or it goes on
                n_keep, stop_reason = n, ""
                next_phase = {"advance": True} if stopped == cvode.PHASE_ENDED else {}
            else:  # the points to name a failure (or CasADi's chunk) are scanned here
                n_keep, stop_reason, next_phase = self._scan(scenario, k, phase, tt, xf, y, q,
                                                             phase_start, reached_at, first)
            reached_at = next_phase.get("reached_at", reached_at)
            ts.append(tt[:n_keep])
            xs.append(xf[:, :n_keep].T)
            ys.append(y[:, :n_keep])
            rs.append(r.T[:n_keep] if r.ndim == 2 else np.repeat(r[None, :], n_keep, axis=0))
            ph.append(np.full(n_keep, k))
            if stop_reason or error:
                error = stop_reason or error
                break
            done += n_keep
            t = float(tt[n_keep - 1])
            x = xf[:, n_keep - 1]
            if next_phase.get("advance"):
                k += 1
                phase_start, reached_at = t, None
                error = self._switch_failure(scenario, k, t, x,
                                             r[:, n_keep - 1] if r.ndim == 2 else r, c, p)
        if not error and k < len(scenario.phases) - 1:
            notes.append(f"phase {k + 1} of {len(scenario.phases)} was in force at the end "
                         f"({scenario.duration_s:g} s): later phases never started")
        tcat = np.concatenate(ts)
        keep = slice(int(np.searchsorted(tcat, scenario.duration_s + 1e-9, side="right")))
        yarr = np.concatenate(ys, axis=1)[:, keep]  # each output one contiguous row
        rarr = np.concatenate(rs)[keep]
        if not error and k == len(scenario.phases) - 1 and yarr.shape[1]:
            notes += self._missed_targets(scenario, yarr[:, -1], rarr[-1], c)
        res = SimulationResult(
            scenario=scenario.name, t=tcat[keep], x=np.concatenate(xs)[keep],
            y={n: yarr[i] for i, n in enumerate(self.output_names)},
            setpoints=rarr, phase=np.concatenate(ph)[keep], error=error,
            notes=notes, wall_time_s=time.perf_counter() - t_wall,
            nonsmooth_ops=self.nonsmooth_ops)
        if error and strict:
            raise SimulationError(error, res)
        return res

    # -- helpers ----------------------------------------------------------------------------
    @staticmethod
    def _start_notes(y0):
        """A note when the envelope protection is already active at t = 0 (activation at
        least :data:`START_ACTIVE`): the start is bumpless for the loops, not quiet for the
        protection, which commands an acceleration of its own from the first instant."""
        out = []
        for key, what, limit in (("sigma_vmin", "low-speed", "V_min"),
                                 ("sigma_vmax", "high-speed", "V_max")):
            if y0[key] >= START_ACTIVE:
                out.append(f"{START_NOTE}: at t = 0 the {what} protection is active "
                           f"({key} = {y0[key]:.2f} at V/{limit} = {y0['V'] / y0[limit]:.3f}) "
                           f"and commands (Vdot/g) {y0['accel_c'] - y0['accel_c_raw']:+.3f} "
                           "beyond the setpoint's")
        return out

    @staticmethod
    def _below_floor(scenario, c):
        """The controller floors the altitude command at ``min_altitude``: a phase that ends
        on its targets below it would never end (its later phases never start), refused in
        one line; another setpoint below it (a timed phase, the last one, a schedule's) gets
        a note, as the aircraft holds the floor instead. Returns the notes."""
        floor = float(CONTROLLER.view(c).min_altitude)
        where = scenario.path if scenario.path is not None else f"scenario {scenario.name}"
        last = len(scenario.phases) - 1
        low = [i for i, phase in enumerate(scenario.phases) if phase.altitude_m < floor]
        for i in low:
            phase = scenario.phases[i]
            if phase.until == "targets" and i < last:
                raise DataError(f"{where}: [[phase]] {i + 1} altitude_m = "
                                f"{phase.altitude_m:g} m is below the controller's floor "
                                f"min_altitude = {floor:g} m: its targets are never met")
        if scenario.schedule:  # each step's start, and the series' end (the last step ramps)
            t_last = last * scenario.output_step_s
            end = scenario.phases[-1].altitude_m + scenario.phases[-1].altitude_rate_mps * (
                scenario.duration_s - t_last)
            points = [(i * scenario.output_step_s, ph.altitude_m)
                      for i, ph in enumerate(scenario.phases)] + [(scenario.duration_s, end)]
            below = [(t, h) for t, h in points if h < floor]
            if not below:
                return []
            which, h_low = f"at t = {below[0][0]:g} s", below[0][1]
        else:
            if not low:
                return []
            which, h_low = f"of phase {low[0] + 1}", scenario.phases[low[0]].altitude_m
        return [f"the altitude setpoint {which} ({h_low:g} m) is below the controller's floor "
                f"min_altitude = {floor:g} m: the aircraft holds the floor instead"]

    def _switch_failure(self, scenario, k, t, x, r, c, p):
        """The run's check of the state ``x`` at the switch time ``t`` under phase ``k``'s
        setpoints, when its power split differs from the one in force (``r``): the split
        moves the table queries at the same state, and the next output point comes a step
        later. A stop reason, or ``""``."""
        r_new = self._setpoint(scenario.phases[k])
        if np.array_equal(r_new[_SPLIT_INDICES], r[_SPLIT_INDICES]):
            return ""
        y, q = self._point(x=x, r=r_new, c=c, p=p)
        return self._failure(k, np.array([t]), x[:, None], y, q)[1]

    @staticmethod
    def _rates(phase):
        return RAMPS.pack({"h_c_rate": phase.altitude_rate_mps,
                           "V_c_rate": phase.speed_rate_mps2,
                           "Phi_c_rate": phase.split_rate_per_s})

    @staticmethod
    def _setpoint(phase):
        split = {} if phase.split is None else {"Phi_c": phase.split, "split_command": 1.0}
        return SETPOINTS.pack({"h_c": phase.altitude_m,
                               "V_c": phase.speed_mps if phase.speed_mps is not None else 0.0,
                               "track_vy": 1.0 if phase.track_vy else 0.0, **split})

    def _segment(self):
        """The direct driver's scan (:meth:`hera_sym.sim.cvode.DirectCvode.scan`):
        integration, outputs and the stop test in C, at most :attr:`segment` output points a
        call; its ``counts()`` are the last call's steps, right-hand sides, Jacobians and
        output points."""
        return self._direct.scan()

    def _missed_targets(self, scenario, y_end, r_end, c):
        """The note of a last phase ending on its targets that are not met at the run's end,
        or none: the phase test's criterion at its last point (outputs ``y_end``, setpoints
        ``r_end``): h within the altitude tolerance of the altitude setpoint in force there
        (a schedule's ramped value; the controller's floor ``min_altitude`` of ``c`` where
        the setpoint lies below it, which has its own note), V within the speed tolerance of
        the effective speed command V_c_eff. The run goes on to its duration either way: the
        note says where it ended."""
        phase, n = scenario.phases[-1], len(scenario.phases)
        if phase.until != "targets":
            return []
        names = self.output_names
        h, v, v_c = (float(y_end[names.index(k)]) for k in ("h", "V", "V_c_eff"))
        h_c = max(float(r_end[_I_H_C]), float(c[_I_MIN_ALTITUDE]))
        missed = []
        if abs(h - h_c) > phase.altitude_tolerance_m:
            missed.append(f"h = {h:.1f} m against {h_c:g} m (tolerance "
                          f"{phase.altitude_tolerance_m:g} m)")
        if abs(v - v_c) > phase.speed_tolerance_mps:
            missed.append(f"V = {v:.2f} m/s against V_c_eff = {v_c:.2f} m/s (tolerance "
                          f"{phase.speed_tolerance_mps:g} m/s)")
        if not missed:
            return []
        what = ("the schedule's setpoints were not met" if scenario.schedule else
                f"phase {n} of {n} did not meet its targets")
        return [f"{what}{END_NOTE}{scenario.duration_s:g} s): " + "; ".join(missed)]

    @staticmethod
    def _end_test(scenario, k, phase, phase_start):
        """The phase's end test for the scan in C (``scan_stop`` in ``cvode_driver.c``):
        none for the last phase, the time limit alone for a timed one (its call ends at the
        first point past the limit but one, and a limit within 1e-9 s after a point ends the
        phase there, as the Python scan decides), else its targets, tolerances, hold and time
        limit."""
        if k == len(scenario.phases) - 1:
            return (0.0, 0.0, 0.0, 0.0, 0.0, math.inf)
        if phase.until == "time":
            return (0.0, 0.0, 0.0, 0.0, 0.0, phase_start + phase.duration_s)
        return (1.0, phase.altitude_m, phase.altitude_tolerance_m, phase.speed_tolerance_mps,
                phase.hold_s, phase_start + phase.duration_s)

    def _eval_outputs(self, xf, r, c, p):
        """Outputs [ny, n] and table queries [nq, n] at the n <= m columns of ``xf``."""
        return self._output_map(xf.shape[1])(x=xf, r=r, c=c, p=p)

    def _output_map(self, n):
        """The outputs mapped over ``n`` points (built once per n, as the integrators)."""
        if n == self.m:
            return self._outputs
        if n not in self._short_outputs:
            self._short_outputs[n] = Buffered(self._point_fn.map(n), ("x", "r", "c", "p"),
                                               ("y", "q"))
        return self._short_outputs[n]

    @staticmethod
    def _h(x):
        return -CL_STATES.view(x).z_E

    @staticmethod
    def _v(x):
        xs = CL_STATES.view(x)
        return math.hypot(xs.u, xs.w)

    def _scan(self, scenario, k, phase, tt, xf, y, q, phase_start, reached_at, first=0):
        """How many outputs of the chunk to keep, a stop reason, and phase changes; the points
        before ``first`` are known to pass (the direct driver tested them in C, the table
        queries once a CVODE step and back to the last test where it stops: its call stops
        at the first point that fails or ends the phase, and ``reached_at`` is then its
        own)."""
        if first:
            kept, reason, info = self._scan(scenario, k, phase, tt[first:], xf[:, first:],
                                            y[:, first:], q[:, first:], phase_start,
                                            reached_at)
            return first + kept, reason, info
        names = self.output_names
        h, v = y[names.index("h")], y[names.index("V")]
        n_fail, reason = self._failure(k, tt, xf, y, q)
        # phase end
        last = k == len(scenario.phases) - 1
        n_end, info = None, {}
        if not last:
            if phase.until == "time":
                hit = np.nonzero(tt >= phase_start + phase.duration_s - 1e-9)[0]
                if hit.size:
                    n_end = int(hit[0])
            else:
                v_c = y[names.index("V_c_eff")]
                ok = (np.abs(h - phase.altitude_m) <= phase.altitude_tolerance_m) & \
                    (np.abs(v - v_c) <= phase.speed_tolerance_mps)
                since = _held_since(tt, ok, reached_at)
                hit = np.nonzero(ok & (tt >= since + phase.hold_s - 1e-9))[0]
                if hit.size:
                    n_end = int(hit[0])
                info["reached_at"] = float(since[-1]) if ok[-1] else None
                if math.isfinite(phase.duration_s):
                    hit = np.nonzero(tt >= phase_start + phase.duration_s - 1e-9)[0]
                    if hit.size and (n_end is None or hit[0] < n_end):
                        n_end = int(hit[0])
        if n_fail is not None and (n_end is None or n_fail <= n_end):
            return n_fail, reason, info  # the points before the failing one
        if n_end is not None:
            info["advance"] = True
            return n_end + 1, "", info
        return len(tt), "", info


    def _failure(self, k, tt, xf, y, q):
        """The first of the points (times ``tt``, states ``xf``, outputs ``y``, queries ``q``,
        one column a point, in phase ``k``) at which a run's check fails: a state not finite,
        a tank dry, a table query outside the data; ``(index, reason)``, or ``(None, "")``."""
        names = self.output_names
        bad = ~np.all(np.isfinite(xf), axis=0)
        ker, h2 = y[names.index("fuel_kerosene")], y[names.index("fuel_h2")]
        dry = (ker < 0.0) | (h2 < 0.0)
        out = (q < self.query_low[:, None]) | (q > self.query_high[:, None])
        fail = bad | dry | np.any(out, axis=0)
        if not np.any(fail):
            return None, ""
        j = int(np.argmax(fail))
        what = ("a state is not finite" if bad[j] else
                "the kerosene tank ran dry" if ker[j] < 0.0 else
                "the hydrogen tank ran dry" if h2[j] < 0.0 else
                "a table query left the data: " + "; ".join(out_of_range(
                    self.query_labels, q[:, j], self.query_low, self.query_high)[:2]))
        h, v = y[names.index("h")], y[names.index("V")]
        return j, (f"stopped at t = {tt[j]:.1f} s (h = {h[j]:.1f} m, V = {v[j]:.2f} m/s, "
                   f"phase {k + 1}): {what}")


def _held_since(tt, ok, carried):
    """At each point (times ``tt`` [s]), since when the targets have been met without a break
    (``ok``: met at the point) [s], NaN where not met; ``carried``: since when they were met
    at the point before the first (None: not met there)."""
    n = tt.size
    starts = ok & ~np.r_[carried is not None, ok[:-1]]
    last = np.maximum.accumulate(np.where(starts, np.arange(n), -1))
    since = np.where(last >= 0, tt[np.maximum(last, 0)],
                     np.nan if carried is None else carried)
    return np.where(ok, since, np.nan)


def sim_params(r, c, p, rates, span):
    """The integrator's parameter vector (:data:`SIM_PARAMS`) of setpoints ``r``, controller
    ``c``, plant ``p`` (arrays in ``SETPOINTS``, ``CONTROLLER``, ``PARAMS`` order), the
    setpoints' ``rates`` (``RAMPS``) and the chunk length ``span`` [s]: their concatenation,
    the order in which ``SIM_PARAMS`` is made of them."""
    return np.concatenate([np.ravel(r), np.ravel(c), np.ravel(p), np.ravel(rates), [span]])


class _Integrated(Buffered):
    """CasADi's integrator through its numpy buffer, with the counts of its last call (the
    buffer's statistics hold the steps of the last call but the right-hand sides and
    Jacobians of every call so far: those are taken as the call's difference)."""

    def __init__(self, fun, inputs, outputs):
        super().__init__(fun, inputs, outputs)
        self._before = self._after = (0, 0)

    def __call__(self, **args):
        with self.lock:  # the call and its statistics
            self._before = self._after
            try:
                return super().__call__(**args)
            finally:
                st = self.stats()
                self._after = (st.get("n_call_daeF", 0), st.get("n_call_jacF", 0))
                self._steps = st.get("nsteps", 0)

    def counts(self):
        (r0, j0), (r1, j1) = self._before, self._after
        return {"steps": getattr(self, "_steps", 0), "rhs": r1 - r0, "jac": j1 - j0}


def _dae_plain(cl, pp, span):
    """The closed-loop ODE in CVODES' dae signature, in normalized time (``span`` the chunk
    length [s], a parameter): the setpoints of :data:`RAMPED` move at their rates
    (:data:`RAMPS`, in ``pp``) from the call's start, r(t) = r + rate * tau * span (rates 0:
    the setpoints the call starts with, exactly)."""
    t, empty = ca.SX.sym("t"), ca.SX(0, 1)
    pv, rv = SIM_PARAMS.unpack(pp), SETPOINTS.unpack(cl.r_sym)
    moved = SETPOINTS.vertcat({**rv, **{n: rv[n] + pv[rate] * (t * span)
                                        for n, rate in RAMPED.items()}})
    ode = span * ca.substitute(cl.xdot_sym, cl.r_sym, moved)
    return ca.Function("cl_dae", [t, cl.x_sym, empty, pp, empty], [ode, empty, empty, empty],
                       ["t", "x", "z", "p", "u"], ["ode", "alg", "quad", "zero"])


def compiled_functions(cl, point, pp, span):
    """The four functions the compiled closed loop is generated from, common subexpressions
    merged: the ODE ``cl_dae``, its Jacobian ``jac_cl_dae``, the outputs ``sim_y`` and the
    table queries ``sim_q`` (what the smoothness proof walks for the compiled libraries)."""
    return (*_ode_functions(cl, pp, span), *_point_functions(point))


def point_parts(point):
    """``sim_y`` (x, r, c, p) -> (y) and ``sim_q`` (x, r, c, p) -> (q): the outputs and the
    table queries of ``sim_point`` as two functions of the same expressions (the same values
    to the bit), what the point library holds: the direct driver evaluates the outputs at
    every output point and the queries where it tests them."""
    args = point.sx_in()
    y, q = point(*args)
    names = ["x", "r", "c", "p"]
    return (ca.Function("sim_y", args, [y], names, ["y"]),
            ca.Function("sim_q", args, [q], names, ["q"]))


def _point_functions(point):
    """The point library's two functions, the tables as C kernels, subexpressions merged."""
    return tuple(merged(kernels_of(f)) for f in point_parts(point))


def _ode_functions(cl, pp, span):
    plain = kernels_of(_dae_plain(cl, pp, span))  # the tables as C kernels
    return merged(plain), _jacobian_unit(plain)


def _jacobian_unit(plain):
    """``jac_cl_dae`` of the ODE ``plain`` (its tables C kernels): casadi's Jacobian
    signature, d/dx only (CVODES' Newton iteration needs d(ode)/dx, and nothing
    differentiates the simulator's integrator with respect to its parameters), each table's
    gradient from one call (hera_sym.core.call_jacobian)."""
    return merged(jacobian_function(plain, "x"), "jac_cl_dae")


def _compiled_closed_loop(cl, point, pp, span, direct=False, start_outputs=None):
    """Paths ``{"ode": ..., "point": ...}`` of two shared libraries (:mod:`hera_sym.core.jit`),
    and up to two more (below): the closed-loop ODE ``cl_dae`` (CVODES' dae signature, in
    normalized time) with its Jacobian ``jac_cl_dae`` (found by ``casadi.external``), and
    the per-point outputs ``sim_y`` with the table queries ``sim_q`` (:func:`point_parts`);
    each keyed by its own key function, so that a simulator with other outputs (a campaign's)
    compiles only its small outputs library. With ``direct`` and SUNDIALS found, ``"cvode"``:
    the CVODE driver (:mod:`hera_sym.sim.cvode`); with ``start_outputs`` (the start note's
    function), ``"start"``: the run's start (:mod:`hera_sym.sim.start`); both compiled in the
    same lanes, and optional (a failure there leaves them out). None when the closed loop
    cannot be compiled (the caller falls back to CasADi's VM); ``HERA_JIT=0`` (or
    ``Simulator(..., jit=False)``) skips it."""

    def ode_units():  # one at a time: the ODE compiles while its Jacobian is made
        plain = kernels_of(_dae_plain(cl, pp, span))
        yield "hera_cl_dae.c", (merged(plain),)
        yield "hera_cl_jac.c", (_jacobian_unit(plain),)

    def point_units():  # made when a lane is compiling the ODE's units
        yield "hera_cl_point.c", _point_functions(point)

    # the driver first: its C is written by hand, so it compiles while the other units are
    # made; the right-hand side and the outputs are evaluated at every step and output
    # point: hot
    driver = cvode.driver_spec() if direct else None
    specs = {} if driver is None else {"cvode": driver}
    specs["ode"] = ("hera_cl_ode", _dae_plain(cl, pp, span), ode_units, (), ("hera_cl_dae.c",))
    specs["point"] = ("hera_cl_point", point_parts(point), point_units, (), ("hera_cl_point.c",))
    if start_outputs is not None:  # evaluated once a run: cold
        specs["start"] = ("hera_cl_start", start.library_key(cl, start_outputs),
                          lambda: start.units(cl, start_outputs), (), (), (start.UNIT,))
    # the kernels' and Jacobians' code keys the libraries too; the driver and the start are
    # optional (a failure there leaves the closed loop compiled, on CasADi's integrator or
    # with the start on the VM)
    return compiled_libraries(specs, salt=SOURCE_KEY, optional=("cvode", "start"),
                              stable=stable_key_text)


def _fuel_load(ac, scenario, p):
    """The scenario's explicit fuel load {m_ker, m_H2} [kg], checked against the tanks."""
    fuels = {"m_ker": scenario.kerosene_kg, "m_H2": scenario.hydrogen_kg}
    over = ac.over_capacity(scenario.kerosene_kg, scenario.hydrogen_kg)
    if over:
        fuel, load, cap = over
        raise DataError(f"{scenario.path or scenario.name}: [initial] {fuel}_kg: {load:g} kg is "
                        f"more than the tank holds ({cap:g} kg)")
    return fuels


@built_once
def simulator(ac, envelope_folder=None, gains_folder=None, options=None, outputs=None,
              driver="direct"):
    """The :class:`Simulator` of ``ac`` (built once per folders, options, output names and
    driver, and cached); its controller parameters are :meth:`Simulator.controller`.
    ``outputs`` (a tuple of names, default every output) and ``driver``: see
    :class:`Simulator`."""
    return Simulator(closed_loop(ac, envelope_folder, gains_folder), options,
                     outputs=None if outputs is None else tuple(outputs), driver=driver)
