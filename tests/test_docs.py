"""The README is the short front door and the documentation site holds the rest: the README's
length and first commands, its example running as it says, its figure reproducible,
nothing of the long README lost on the way to the site, and the paper page's numbers being
the guarded pages' numbers. (``make docs`` builds the site with warnings as errors, which runs
every page's examples; CI runs it.)"""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest
from readme import DOCS, README, ROOT, doc_pages, flat

LONG_README = "022849537da0be1dcf476388a086f14734bbcac3"  # the last commit of the long README
# sentences of the long README that the move rewrote (old -> new), the rest moved verbatim
REWRITTEN = {
    # issue 16's last session: the tables' B-splines fitted axis by axis, not by CasADi
    "- Tables are `casadi.interpolant(..., 'bspline')`, fitted once and cached on disk "
    "(`~/.cache/hera`, or `$HERA_CACHE`).":
    "- Tables are cubic not-a-knot B-splines (`casadi.bspline`, the knots of CasADi's `bspline` "
    "interpolant), their coefficients fitted axis by axis (scipy's `make_interp_spline`: the "
    "data to rounding, within 1e-15 of each table's largest value, tested), once, and cached "
    "on disk (`~/.cache/hera`, or `$HERA_CACHE`).",
    # issue 16's session, a review of the FMU export: $HERA_FMI2_HEADERS is never passed over,
    # the missing folders are made when the FMU is written, the limit pairs are checked, and
    # the variables table names the states that are outputs
    "against the FMI 2.0 headers FMPy ships (`pip install 'hera-sym[fmu]'`; or "
    "`$HERA_FMI2_HEADERS`).":
    "against the FMI 2.0 headers of `$HERA_FMI2_HEADERS` when it is set (a folder without them "
    "is an error naming the variable, not passed over), else the ones FMPy ships (`pip install "
    "'hera-sym[fmu]'`).",
    "It is written whole (temporary file renamed into place).":
    "It is written whole (temporary file renamed into place); the missing folders of `--out` "
    "are made only then, so a failed export leaves none (but for a failed build's log, below).",
    "the table queries and the fuel on board at every change of the states or inputs once "
    "initialization is over, and on leaving it;":
    "the limits a controller file must keep apart (`theta_c_max` above `theta_c_min` by at "
    "least 4 `angle_width`, `descent_rate_max` not below `descent_rate_min`: `LIMIT_PAIRS` of "
    "`hera_sym.control.parameters`, with the same message) and the table queries and the fuel "
    "on board at every change of the states, inputs or parameters once initialization is over, "
    "and on leaving it (before, start values may be set one at a time, in any order);",
    "`V`, `h`, `alpha`, `gamma`, `theta`, `q`, `x_E`, `h_dot`, `mass`, the commands `gamma_c`, "
    "`theta_c`, `T_c`, `delta_e_cmd`, `delta_T_cmd`, the actuator positions, `thrust`,":
    "`V`, `h`, `alpha`, `gamma`, the states `theta`, `q`, `x_E` and the actuator positions "
    "`delta_e`, `delta_T`, `h_dot`, `mass`, the commands `gamma_c`, `theta_c`, `T_c`, "
    "`delta_e_cmd`, `delta_T_cmd`, `thrust`,",
    "the 14 states (`u`, `w`, ..., `m_H2`, the actuators, the four integrators `xi_*`) with "
    "`der(...)`,":
    "the other 9 states (`u`, `w`, `z_E`, `m_ker`, `m_H2`, the four integrators `xi_*`) with "
    "their `der(...)`, the `der(...)` of the 5 output states,",
    # issue 16's session: the wheel ships tables/' data folders as packages of their own (no
    # build warnings, no table generator in it); an editable install reads the repository's
    "`tables/` of the repository is installed as the package `hera_sym.bundled`, and "
    "`hera_sym.model.data.DEFAULT_DATASET` finds `hera_sym/bundled/uera` with "
    "`importlib.resources`, in an editable install and a wheel alike.":
        "the data folders of the repository's `tables/` are installed as the packages "
        "`hera_sym.bundled.*`, and `hera_sym.model.data.DEFAULT_DATASET` finds "
        "`hera_sym/bundled/uera` with `importlib.resources` (in an editable install, the "
        "repository's `tables/uera`).",
    # issue 16's session: the getting-started example's batch trim ran on undefined names
    # (and three speeds with two altitudes do not broadcast): a grid made by numpy.meshgrid
    "```python from hera_sym import Aircraft, trim_batch from hera_sym.analysis.linearize "
    "import linearize, matrices, modes":
        "```python import numpy as np from hera_sym import Aircraft, trim_batch from "
        "hera_sym.analysis.linearize import linearize, matrices, modes",
    "grid = trim_batch(ac, speeds, altitudes, 26000.0) # one mapped rootfinder, nothing "
    "rebuilt":
        "speeds, altitudes = np.meshgrid(np.linspace(80.0, 160.0, 9), [0.0, 3000.0, 6000.0]) "
        "grid = trim_batch(ac, speeds.ravel(), altitudes.ravel(), 26000.0) # element-wise, "
        "one mapped # rootfinder, nothing rebuilt",
    # issue 16's session: a task the Dask cluster loses is no failed run (a resume runs it)
    "Dask retries a task on another worker and a task that still fails is recorded as a failed "
    "run.":
        "Dask retries a task on another worker, and a task it still loses gets no record: the "
        "campaign stops once the others have finished, naming it, and `--resume` runs it again.",
    "the cost is integrated as quadratures of the same CVODES integrator that integrates the "
    "closed loop, and its gradient with respect to the controller parameters comes from the "
    "integrator's adjoint (default) or forward sensitivities":
        "the cost is integrated with the closed loop, in the same CVODE run, and its gradient "
        "with respect to the controller parameters comes from that run's adjoint (default) or "
        "forward sensitivities",
    "below, the adjoint solve cannot meet the tolerance in double precision (the states reach "
    "4e3; CVodeB stops at its step limit at 1e-13), so a `TuningProblem` refuses such "
    "tolerances with that reason.":
        "below, CasADi's CVODES adjoint, the fallback where the phase driver cannot run, stops "
        "at CVodeB's step limit (at 1e-13 on that scenario; the phase driver goes on to 1e-14, "
        "its gradient within 6e-9 of the one at 1e-12), so a `TuningProblem` refuses such "
        "tolerances with that reason, whichever driver runs.",
    "tecs_cost (the training cost as CVODES quadratures, compiled, on threads), tecs_tuner":
        "tecs_cost (the training cost as CVODES quadratures, compiled, on threads), "
        "phase_adjoint (a phase with its own adjoint on the CVODE driver), tecs_tuner",
    # issue 16: the tuner's phases on the CVODE phase driver with its own adjoint
    "At the default tolerances (1e-8), over the whole training set, the differences themselves "
    "are only good to 1.5e-4–2.5e-3 (`hera-sym tune --check-gradient`), which is the point of "
    "exact gradients.":
        "At the default tolerances (1e-8), over the whole training set, the differences "
        "themselves are only good to 7.1e-5–4.6e-4 (`benchmarks/bench_tune.py`), which is the "
        "point of exact gradients; `hera-sym tune --check-gradient` therefore takes them at "
        "1e-12, where the shipped set's start checks to below 1e-4 for K (the differences' "
        "own truncation error) and below 1e-5 for K_TP and K_TI.",
    "the phase integrator runs compiled (the closed loop with the cost integrands, its Jacobian "
    "and its reverse derivative in one C library, cached like the simulator's) and the 12 "
    "scenarios run on two threads, each with an integrator of its own":
        "the phase runs compiled (the closed loop with the cost integrands, its Jacobian and "
        "its reverse derivative in one C library, cached like the simulator's) and the 12 "
        "scenarios run on two threads, each with integrators of its own",
    "The floor, from CVODES' counts on a 90 s phase: the cost is 322 steps (332 right-hand sides "
    "and 330 quadrature evaluations); the adjoint integrates forward again with checkpoints (658 "
    "right-hand sides: the steps between checkpoints are recomputed on the way back) and "
    "backward 562 steps, each with two evaluations of the reverse derivative (CasADi's backward "
    "right-hand side and its parameter quadratures are two functions of it: 632 + 567), plus "
    "153 Jacobians. Reaching 3× would take one reverse evaluation per backward step and no "
    "recomputation, i.e. an adjoint outside CasADi's CVODES interface (or a discrete adjoint of "
    "a fixed scheme).":
        "The floor, from the driver's counts on the first training scenario's 90 s phase: the "
        "cost is about 290 steps (about 340 right-hand sides, 5 Jacobians), the adjoint "
        "about 330 steps (about 410 reverse evaluations, 6 Jacobians). Before, CasADi's "
        "CVODES adjoint integrated each phase forward again with checkpoints and once more "
        "between them on the way back, each "
        "backward step with two evaluations of the reverse derivative (its backward right-hand "
        "side and its parameter quadratures): 4.8–7.3× one cost.",
    # issue 16: re-measured after the tuner took the C kernels and its own adjoint driver
    "adjoint and forward sensitivities agree with the differences to 4.2e-7 (K), 5.3e-7 "
    "(K_TP), 6.4e-7 (K_TI), 5.5e-7 (V_min_offset); the test asserts < 1e-4 per parameter.":
        "adjoint and forward sensitivities agree with the differences to better than 2e-6 "
        "for each parameter (the test asserts it).",
    # issue 16: the simulator's CVODE driver joined the sim package's modules, then its
    # compiled start
    "equilibria (where the loop rests), behaviour (the README's behaviour table)":
        "equilibria (where the loop rests), behaviour (the documentation's behaviour table), "
        "cvode (SUNDIALS' CVODE on the compiled closed loop, with cvode_driver.c), start (a "
        "run's trim and bumpless start on compiled residuals)",
    "See [the gains section](#gain-scheduling-hera-gains) below.":
        "The method, the target, the outputs and how to read a set are below.",
    "the README's tuning blocks": "the documentation's tuning blocks",
    "the README's Table 3 block": "the documentation's Table 3 block",
    "the README's behaviour table": "the documentation's behaviour table",
    "the README's generated blocks": "the documentation's generated blocks",
    # the default folder is not the package's own folder name (a run from the clone's root)
    "# the shipped study: ./hera_study/hybridization/":
        "# the shipped study: ./hera_studies/hybridization/",
    # re-measured once each design ran on one BLAS thread
    """Design studies (`benchmarks/bench_study.py`, 2026-12-18, one run each, four designs with the
committed 10 × 9 gain grid and 40 campaign runs, the closed loops compiled by a first run): 4.03
designs per minute in one process, 6.93 on the local pool of two workers (1.72×) and 6.54 on a
two-worker Dask `LocalCluster` (1.62×). A design takes 16.7 s (median, on the pool): its
envelope and gain tables 12.9 s (the gain grid's pitch design and checks; each design's pitch
optimizer starts from the dataset's own gains, which halves its evaluations: 11.2 s instead of
13.0 s for one design's tables in one process), the optimal mission 2.7 s, the campaign 0.5 s,
the TECS-flown mission 0.08 s, the envelope 0.02 s, and the closed loop's build 0.14 s once
compiled (2–3.5 s the first time, then cached by content). The same designs with another
hydrogen share find their tables by their key (6 ms) and run at 28.5 designs per minute (4.1×).""":
    """Design studies (`benchmarks/bench_study.py`, 2026-12-18, one run each, four designs with the
committed 10 × 9 gain grid and 40 campaign runs, the closed loops compiled by a first run):
8.07 designs per minute on the local pool of two workers and 6.74 on a two-worker Dask
`LocalCluster` with the grouped tables and the C kernels, against 6.88 and 6.89 for the code
before them, run next; 4.21 in one process in an earlier, busier run of the same code (whose
pool made 5.76). A design takes 13.7 s (median, on the pool; 16.3 s before): its envelope and
gain tables 11.3 s (12.8 s; the gain grid's pitch design and checks; each design's pitch
optimizer starts from the dataset's own gains, which halves its evaluations: 11.2 s instead of
13.0 s for one design's tables in one process), the optimal mission 2.0 s (2.9 s), the campaign
0.31 s (0.51 s), the TECS-flown mission 0.05 s (0.08 s), the envelope 0.02 s, and the closed
loop's build 0.12 s once compiled (2–3.5 s the first time, then cached by content); each design
runs on one BLAS thread (two designs side by side on two cores; in the session before, the
shipped twelve-design study took 110 s before that, 91 s after, with the same figures to the
last bit). The same designs with another hydrogen share find their tables by their key (5 ms)
and run at 31.8 designs per minute (3.9×).""",
    # re-measured once the compiled closed loop evaluated its tables with its own C kernels;
    # then quoted as the bounds a test asserts (the figures move with the machine's last bits)
    "stay within 0.005 m of altitude and 0.0003 m/s of speed":
        "stay within 0.01 m of altitude and 0.001 m/s of speed",
    "over the whole mission (test: 0.1 m and 0.01 m/s).":
        "over the whole mission (a test asserts both bounds).",
    # what checks the interpolated gains between the grid points: the tests (a review)
    "the tabulated gains are checked again, and so are the B-spline-interpolated gains at "
    "every cell centre.":
        "the tabulated gains are checked again. The B-spline-interpolated gains between the "
        "grid points are checked by the tests, not by the command: at the centres of a small "
        "grid's cells whose four corners were designed (`hera_gains.check_between`, which "
        "takes any off-grid points).",
    # a study's campaign leaves out the samples a design cannot carry, counted apart
    "campaign (the same samples for every design).":
        "campaign (the same samples for every design; a sample whose mass the design cannot "
        "carry, below its zero-fuel mass or over its tanks, is left out and counted in "
        "`campaign_uncarried_runs`).",
    # the optimum's summary names its objective and gives its value apart (the value had
    # written over the name)
    "`--json` (and `summary.json`) hold the keys `mission, objective, status, iterations, "
    "solve_time_s,":
        "`--json` (and `summary.json`) hold the keys `mission, objective` (what was minimised, "
        "e.g. `fuel`), `objective_value` (in the objective's unit), `status, iterations, "
        "solve_time_s,",
    # issue 16: bench_fmu re-measured on this machine for the phase-a-call simulator
    "Measured on this machine on 2026-12-18 (`benchmarks/bench_fmu.py`, tests in "
    "`tests/test_fmu.py`): the export takes about 1.9 s for the closed loop (0.1 s code "
    "generation, 1.7 s C compiler, 1.85 MB) and 1.2 s for the plant; FMPy's CVode on the "
    "FMU matches `hera-sym sim` within 0.001 m and 3e-6 m/s (`decoupling-altitude`) and "
    "0.004 m and 1e-4 m/s (`climb-stall-protection`, 1000 s), and runs 3.8–4.4 times "
    "slower than `hera-sym sim` (FMPy drives CVode through Python callbacks);":
        "Measured on this machine on 2026-12-25 (`benchmarks/bench_fmu.py`, tests in "
        "`tests/test_fmu.py`; the FMU's C sources take the simulator's libm shortcuts): the "
        "export takes 1.7–2.6 s for the closed loop (0.2–0.5 s code generation, 1.2–2.0 s C "
        "compiler, 1.86 MB) and 1.0–1.3 s for the plant (two runs; 3.0 s and 1.9 s on "
        "2026-12-24, 1.9 s and 1.2 s on the machine of 2026-12-18); FMPy's CVode on the FMU "
        "matches `hera-sym sim` within 0.0006 m and 7e-6 m/s (`decoupling-altitude`) and "
        "0.003 m and 3e-5 m/s (`climb-stall-protection`, 1000 s), and runs 10.6–13.6 times "
        "slower than `hera-sym sim` (FMPy drives CVode through Python callbacks);",
    # the final altitude offset to the millimetre the integration resolves (its tenth of a
    # millimetre moved with the integrator's restarts)
    "and by 0.0076 m at the end (0.0139 m);": "and by 0.008 m at the end (0.014 m);",
    """**Speed** (`benchmarks/bench_mc.py`, this 2-core machine, 2026-12-18): one run costs 8.7 ms
in
process (a 450–1650 s climb: trim, CVODES, observables); 200 runs of the shipped campaign
(medians of 3, records equal across executors) at 110 runs/s in process, 147 runs/s on the
2-worker pool (worker start-up included), 115 runs/s on a 2-worker Dask `LocalCluster`
(scheduler and nannies share the two cores); the full 2900-run campaign ran in 15.8 s on the
2-worker pool (14.3 s in an earlier run; target 20 s). Two threads in one process, each with its
own simulator, ran 221
runs/s against 121 on one (600 runs), as fast as the pool, but some of their runs failed in
the trim, whose solver the threads share: the pool stays.""":
    """**Speed** (`benchmarks/bench_mc.py`, this 2-core machine, 2026-12-18, after the grouped
tables and the simulator's C kernels of issue 16): one run costs 6.6 ms in process (a
450–1650 s climb: trim, CVODES, observables) and 8.5 ms inside a pool worker; 200 runs of the
shipped campaign (medians of 3, records equal across executors) at 142 runs/s in process, 168
runs/s on the 2-worker pool (worker start-up included), 133 runs/s on a 2-worker Dask
`LocalCluster` (scheduler and nannies share the two cores); the full 2900-run campaign ran in
10.6 s on the 2-worker pool (target 20 s; 11.7–15.6 s later that session on a busier machine,
when the code before ran 15.1–17.4 s in turn: Benchmarks). Two threads in one process, each
with its own simulator, ran 221 runs/s against 121 on one (600 runs, an earlier session), as
fast as the pool, but some of their runs failed in the trim, whose solver the threads share:
the pool stays.""",
    # issue 16: re-measured after the grouped tables and the compiled closed loop's C kernels
    """extra). `bench_sim` and `bench_mc` on this 2-core machine, 2026-12-18 (medians of 5; the
machine is shared). The peers compute a trajectory and no outputs, so they are compared with a
simulator that evaluates only the run's own checks (`simulator(ac, outputs=())`); the run with
every output (what `hera-sym sim` writes) is the second column:

| | hera, trajectory | hera, every output | JSBSim DHC6 | scipy BDF | scipy LSODA |
|---|---|---|---|---|---|
| mission, 3600 s (target ≤ 40 ms) | 42.4 ms | 58.7 ms | 58.5× slower | 15.2× | 8.7× |
| climb-stall-protection, 1000 s | 14.1 ms | 21.2 ms | 49.5× | 10.6× | 6.1× |
| descent, 1000 s | 16.4 ms | 24.7 ms | 51.3× | 15.6× | 9.8× |
| decoupling-speed, 120 s at 0.1 s outputs | 6.7 ms | 11.2 ms | 12.4× | 5.4× | 3.2× |

Targets (issue 16): the mission's trajectory within 40 ms (42.4 ms here, 41.5 ms in another
run: not met), 100× JSBSim on the mission (58.5×: not met), 20× scipy on every scenario
(3.2–15.6×: not met); the first build on a machine within 3 s (2.14 s: met) and a cached
build within 0.2 s (0.13 s: met). Measured after the closed loop gained the supervisory power
split and the simulator the setpoints' rates (issue 17); the figures before were within this
run-to-run spread.
**The floor**: the benchmark counts, per scenario, CVODES' own right-hand sides and Jacobians
and the output points, times the measured cost of one of each (timed over a map of 100 in one
call, as CVODES calls them from C: 4.9–6.0 µs a right-hand side, 13.2–14.8 µs a Jacobian,
4.6–5.2 µs an output point with every output); every run takes 1.43–1.53× that sum (target
≤ 1.5×: met by five of the six scenarios). The rest is CVODES' own work per step (its Newton
iterations and linear solves: the `qr` default, `csparse` and `lapacklu` measured alike),
the start trim and the Python loop (under 7 ms of a mission run: cProfile, which inflates
it). The
mission: 2268 steps, 3010 right-hand sides, 395 Jacobians, 4420 output points (3600 kept: the
chunks that run past a phase reached on its targets are evaluated and dropped; their steps cost
little, the state being steady). **What 40 ms would take**: the right-hand side is 5.65 µs, of
which 1.3 µs is its own arithmetic and the rest its 21 B-spline calls (CasADi's generic de Boor
evaluation: 220 ns a 1-D or 2-D table, 605 ns the 3-D thrust table): cubic B-splines evaluated
for the tables' own uniform knots, value and gradient in one pass, would take most of that
(our own C for the tables, which the FMU and the no-compiler fallback would then carry too).
Looser tolerances were measured and not taken: reltol 1e-6 and abstol 1e-5 fly the mission in
36.8 ms but 2 cm and 0.9 mm/s from the tight solve (against 5 mm and 0.3 mm/s now), which would
undo the millimetre agreement of the independent re-integration. On the short scenarios (120 s
at 0.1 s outputs) the trim, the 1200 output points and the Python loop weigh as much as the
integration, which keeps the ratios to scipy at 3–5×. The C flags were measured: -O2, -O3 and
-march=native are no faster than -O1.
The Jacobian is CasADi's Jacobian signature built by the chain rule through the tables' calls
(`hera_sym.core.call_jacobian`: one call of each table's own Jacobian instead of one per
direction and sweep; d/dx only, as CVODES' Newton iteration needs): 12.8–13.9 µs, 2.6
right-hand sides (timed one Python call at a time, as the benchmark did before: 25–34 µs,
against 57–62 µs for CasADi's own Jacobian with its parameter block). The build takes
0.13 s with the compiled closed loop cached and 2.1–2.2 s the first time on a machine
(fitting the controller's envelope and gain B-splines, merging common subexpressions and
compiling the ODE with its Jacobian and the outputs as two libraries).""":
    """extra). `bench_sim` on this 2-core machine (an AMD EPYC, shared), 2026-12-25, after the
compiled code's libm shortcuts and the two-lane compiles ((8)–(10) below, the second run also
(11); `make bench`, hera's medians of 5, every peer's of 3; the machine is shared). The peers
compute a trajectory and no outputs, so they
are compared with a simulator that evaluates only the run's own checks
(`simulator(ac, outputs=())`); the run with every output (what `hera-sym sim` writes) is the
second column:

| | hera, trajectory | hera, every output | JSBSim DHC6 | scipy BDF | scipy LSODA |
|---|---|---|---|---|---|
| mission, 3600 s (target ≤ 40 ms) | 10.9 ms | 15.9 ms | 204.3× slower | 39.6× | 25.8× |
| climb-max-roc, 900 s | 2.6 ms | 5.3 ms | 206.5× | 28.1× | 18.0× |
| climb-stall-protection, 1000 s | 3.4 ms | 6.4 ms | 183.3× | 30.2× | 18.9× |
| descent, 1000 s | 3.8 ms | 6.5 ms | 171.6× | 33.2× | 24.7× |
| decoupling-altitude, 120 s at 0.1 s outputs | 1.5 ms | 3.2 ms | 52.8× | 14.4× | 10.4× |
| decoupling-speed, 120 s at 0.1 s outputs | 1.5 ms | 3.3 ms | 52.6× | 15.3× | 9.7× |

A second run of `bench_sim` alone, five minutes later and under more load (its unit costs
15–20 % higher, one scenario's twice as high): the mission's trajectory 14.3 ms and 20.0 ms
with every output (188.9× JSBSim, 36.8× BDF, 26.5× LSODA), the 900–1000 s scenarios
5.0–8.0 ms (17.4–27.8× BDF, 11.7–23.1× LSODA), the 120 s ones 1.9–2.0 ms (13.4–13.6× BDF,
8.9–10.7× LSODA). CasADi's CVODES integrator on the same compiled functions
(`driver="casadi"`, 400-point chunks) took 22.3 and 26.9 ms for the mission's trajectory in
the two runs. Before (8)–(11), the night before on this machine (the peers' short scenarios
timed once then): the mission's trajectory 17.0–17.7 ms and 24.6–25.6 ms with every output
(142.7–164.2× JSBSim, 32.2–33.3× BDF, 21.3–35.0× LSODA), the 900–1000 s scenarios
3.9–6.2 ms (13.0–18.2× LSODA), the 120 s ones 2.2–2.5 ms (7.2–8.2× LSODA). Before (6) and
(7), the day before: the mission's trajectory 20.9–23.5 ms (16.8–17.3× LSODA). The session of
2026-12-18 (another machine): the mission's trajectory 20.1 ms, 122.1× JSBSim, 30.5× BDF,
18.9× LSODA.
Targets (issue 16): the mission's trajectory within 40 ms (10.9–14.3 ms: met), 100× JSBSim on
the mission (188.9–204.3×: met), the first build on a machine within 3 s (2.12 s and 2.40 s:
met) and a cached build within 0.2 s (0.088 s and 0.084 s: met), both timed inside a fresh
process, as a user's build runs (medians of three, the two runs); 20× scipy on every scenario
(not met: BDF 28.1–39.6× on the mission, the climbs and the descent in the quieter run but
13.4–15.3× on the 120 s ones in both; LSODA 25.8–26.5× on the mission and 23.1–24.7× on the
descent, met, but 11.7–18.9× on the climbs and 8.9–10.7× on the 120 s scenarios); the floor
within 1.5× (below: met, as the floor was timed then, through a CasADi map; timed in C as the
driver calls its functions, (12) below, it is not).
**What changed.** (1) Tables on the same breakpoints share one multi-output B-spline
(`hera_sym.model.tables`: the three aerodynamic coefficients, the two power ratings, four
envelope speeds, the five gains), so the closed loop's right-hand side makes 11 table calls
instead of 21 and locates each point among the knots once per group; every table's values
are unchanged to the last bit (the trajectories were bit-identical). The mission: 43.9 → 35.9 ms.
(2) The compiled closed loop evaluates the tables with C kernels of the same cubic B-splines
(`hera_sym.core.bspline_kernels`: the knot span by bisection, the Cox–de Boor basis and its
derivatives, one pass over the span's 4^D coefficients), where CasADi's generated code calls
its generic de Boor routine and differentiates by one more B-spline per axis; they agree with
CasADi's interpolants to 1e-13 of each table's values (tested to 1e-12), and the compiled and
the virtual-machine simulators fly the same trajectory to about 1e-11 m. The mission:
35.9 → 30.6 ms. The VM, the trim, the optimizer and the FMU keep CasADi's interpolants (a
run's own trim and bumpless start take the kernels since (15)).
(3) The simulator integrates with SUNDIALS' CVODE 7.9 (the libraries the `scikit-sundae`
wheel ships) through a small C driver (`hera_sym.sim.cvode`, `cvode_driver.c`, compiled once
per machine in the same lanes as the closed loop) that calls the compiled ODE and its Jacobian
through pointers, where CasADi's integrator wraps every call in argument copies, a signal
check and two `std::clock()` CPU-time system calls (strace counted about 6900 a mission, 0.4 µs
each). BDF, Newton on a dense LU of I − γJ with the exact Jacobian, the same tolerances and
output grid; CVODE reuses its Jacobians longer, so the mission takes 2715 steps, 3549
right-hand sides and 58 Jacobians (CasADi's CVODES: 2268, 3027 and 407). The two integrators
fly the mission, decoupling-altitude and descent within the test's 2 cm and 2 mm/s of each
other, and the tight solve stays within 4 mm and 0.2 mm/s. CasADi's integrator still runs
where the driver cannot: `Simulator(..., driver="casadi")`, options other than `abstol`,
`reltol` and `max_num_steps`, no SUNDIALS libraries, no compiler, or a driver that did not
build (a warning). The mission: 29.2–32.9 → 23.5–23.6 ms (three pairs in turn, before (4)).
(4) A run evaluates at every output point only what its scan reads (h, V, the fuels and
V_c_eff, with the table queries; the start note's protection values once, at t = 0), packs
the integrator's parameters by concatenation, the bumpless start's guess reads seven outputs
instead of all of them: the mission's trajectory 23.0 → 20.9 ms, climb-stall-protection
7.8 → 6.8 ms (in turn, three pairs), every scenario's states, outputs and notes bit-identical;
and `built_once` looks its arguments up as passed before binding them to the builder's
signature (a trim alone 0.48 → 0.36 ms).
(5) The direct driver integrates a phase in one call (up to 4000 output points;
`hera_cvode_scan` in `cvode_driver.c`): at every output point it evaluates the compiled
outputs in C and tests the run's checks there (a state not finite, a tank dry, a table query
outside the data, the phase's targets held for their hold, its time limit), and stops right
after the point where one holds; the Python scan then reads only the call's last point (and
since, only when a check failed there: the call returns why it stopped, a failed check or the
phase's end; a test holds the two ways to the same runs, bit for bit). Before,
400-point chunks each started CVODE again at order 1 with a small step, and the chunk in which a
phase reached its targets ran on to its end (the mission integrated and scanned 4420 output
points to keep 3600; now 3600 in its five phases' five calls, 2511 steps instead of 2635). In
turn against the code before (three pairs): 0.68–0.87× the mission's time, 0.64–0.91× the
900–1000 s scenarios', 0.64–0.87× the 120 s ones'. Fewer restarts fly closer to the tight
solve: the mission's kerosene 0.06 g from a solve at 1e-12, against 1.6 g for CasADi's chunked
CVODES. A CVODE failure inside a call keeps the points before it and names its output step.
The compiled libraries are found by a hash of their key functions' serialized form, three times
faster to make than their C source: a process's first build 0.085–0.143 s (that day).
(6) The run's start calls its CasADi functions through numpy buffers (`Function.buffer`,
`hera_sym.core.buffered.Buffered`): the trim's Newton solve and its outputs, the bumpless
start's guess and its Newton solve, where each call built DMs of its arguments and results;
the start's vectors are concatenations (`NamedVector` makes its names and defaults once). A
trim alone 0.6 → 0.22 ms and the bumpless start 0.34 → 0.06 ms, warm; inside a run, after the
integration has filled the caches, the whole start takes 0.7–1.2 ms (timed inside the
runs; 0.3–0.5 ms alone). Every
shipped scenario, trim and start bit-identical.
(7) The closed loop's right-hand side and outputs, evaluated at every step and output point,
compile at -O3 (`hera_sym.core.jit.HOT_FLAGS`; the Jacobian, 49 a mission, and the CVODE
driver stay at -O1): a right-hand side 3.9 → 3.3 µs and an output point of the trajectory's
checks 1.8 → 1.5 µs (over a map of 100), the same results to the bit (no `-march`, hence no
fused multiply-adds; every scenario bit-identical). Compiling them takes 0.63 and 0.64 s
instead of 0.41 and 0.40 s, in the lane beside the Jacobian's 1.31 s: the lanes' longer one
goes from 1.31 to 1.44 s. In turn against the code before (6), three pairs, the fastest of 40
runs each: the mission 0.84–1.01× its time, the 900–1000 s scenarios 0.55–0.95×, the 120 s
ones 0.70–1.09×.
(8) The run's range check reads the powers of the split the plant flies (under a supervisory
split the thrust and fuel tables' queries had been the deck's): the check's graph holds the
supervised split's clip too, and an output point of the trajectory's checks cost 1.03–1.10 µs
against 1.00–1.03 µs (over a map of 100, three runs each; the results bit-identical with the
deck's split, blend 0).
(9) The compiled code takes shortcuts in four libm functions where their correctly rounded
result is known without the call (`hera_sym.core.jit.fast_helpers`): hypot(x, y) = |x| when |x|
> 2^27 |y|, log1p(x) = x when |x| < 2^-54, tanh(x) = ±1 when |x| ≥ 22 and exp(x) = 0 when x <
−746. The smooth limiters of every table query call hypot, exp and log1p twice each (65 times a
right-hand side, 22 an output point), almost always far from their edges: two thirds of the
right-hand side's hypot calls, 86 % of its log1p calls, half its tanh calls and 13 % of its exp
calls (27 % of an output point's, which the libm had reached through its underflow handler) take
the shortcut. The results are the same to the bit: every shipped scenario and output, 320 trims
and starts, the tuner's cost and gradients and all 2900 runs of the Monte Carlo campaign
compared array by array, and a test compares the rewritten helpers with the libm over 2e5 random
arguments around each threshold (it fails for a wrong one). A right-hand side 2.87–3.04 →
2.59–2.84 µs and an output point 0.89–0.92 → 0.77–0.80 µs for the exp shortcut alone (the
fastest of 8 unit-cost rounds, three pairs in turn); with hypot, log1p and tanh the runs had
become 12–28 % faster (three pairs, the fastest of 40 runs each: the mission 16.7–17.6 →
13.5–14.7 ms). The FMU's C sources take the same helpers.
(10) The first build compiles in two lanes that each take the next unit as soon as it is made (a
pool of two compiles; the ODE's unit is made and compiling while its Jacobian is made, 0.44 s of
symbolic work): the lane beside the Jacobian's 1.2 s had run the ODE, the outputs and the CVODE
driver one after another, 1.6 s. A first build in a fresh process on an empty cache, in turn
(three pairs, three builds each): medians 2.26–2.50 s against 2.59–2.66 s.
(11) The C scan writes each call's states, outputs and queries into arrays of their own and
returns them as views, where it had copied them out of buffers kept across calls (the same
results, runs within noise). `bench_sim` times every peer three times (its median the figure):
one run of the same replay of a 120 s scenario had read 18.6 ms and 47.2 ms in two runs of the
benchmark, and the ratios and the floor's verdict flipped with it.
**The floor**: the benchmark counts, per scenario, CVODE's own steps, right-hand sides and
Jacobians and the output points, through the calls a run makes, times the cost of one of each,
timed over a map of 100 in one call at 100 of the run's own output points: 2.0–2.5 µs a
right-hand side, 6.1–7.7 µs a Jacobian, 1.88–2.30 µs an output point with every output and
0.56–0.75 µs with the run's checks only (both runs; one scenario's twice as high in the second).
Timed in five rounds of a run and then its unit costs (each ratio under one load; the medians),
the runs with every output take 1.15–1.38× that sum on the 900–3600 s scenarios and 1.30–1.41×
on the 120 s ones over the two runs (target ≤ 1.5×: met, with unit costs timed that way; (12)
below times them as the driver calls them, and the same runs take 1.4–1.7× their floor); what
the floor leaves uncounted there is mostly the start. Where a trajectory run goes (the
table's run): the mission 9.7 ms in the
driver (right-hand sides and Jacobians 6.7 ms, the checks at 3600 points 2.0 ms; the rest
CVODE's own Newton iterations, dense LU and interpolation) and 0.8 ms in the start and the
Python loop; decoupling-altitude 1.1 ms in the driver (0.3 ms and 0.7 ms) and 0.5 ms in the
start and Python.
**What the remaining targets would take**: `bench_sim` prints each trajectory's own floor (its
right-hand sides, Jacobians and checked output points times their unit costs, and nothing else)
and the ratio to each peer that floor allows. In the quieter run it allows at most 13.6–14.6×
against LSODA on the 120 s scenarios, 21.0–22.4× on the two climbs, 29.0× on the descent and
32.5× on the mission, and 20.2–21.4× against BDF on the 120 s scenarios and 32.8–49.9×
elsewhere. On the 120 s scenarios against LSODA the floor itself stops the target (in both
runs): it would take cheaper evaluations, not less overhead. They check 1200 points against
151–158 right-hand sides; a checked output point is 0.56–0.75 µs, most of its 427 instructions
the table queries (the shaft, thermal and electric powers the thrust and fuel tables read come
through P_TE,max, P_EM,max, the Φ table and five smooth clips) and V_c_eff. After (9) the libm
still takes the calls the shortcuts cannot answer: about 23 hypot, 12 tanh and 57 exp calls a
right-hand side (counted over a mission), near the limiters' edges and in their tails. Checks at
a fraction of their cost would take the table queries' range tests at CVODE's 121–135 steps
instead of 1200 output points (the points of a step that fails tested again), which changes what
a run tests between its steps, or the power queries left out where the data's bounds imply them
(a plain interval bound over the graph is too loose: by hand, the electric power's comes out
near −3 MW against its axis's −0.3 MW). Against BDF on the 120 s scenarios (14.4–15.3×, the
floor allowing 20.2–21.4×) and against LSODA on the climbs (18.0–18.9× in the quieter run, the
floor allowing 21.0–22.4×) what stands between is the start and the Python loop: 0.45–0.65 ms of
a 1.5–3.4 ms run, a third of a 120 s run. In the start, the trim's initial guess is numpy calls
and the ISA density's CasADi calls on arrays: numpy's SIMD `pow` and `exp` differ from libm in
the last bit on this AVX-512 machine (100 of 3000 densities), so they cannot move to floats
without moving the trims' bits; the rest is the two Newton solves on CasADi's VM. The trim
generated as C moved the last bits on 50 of about 250 random trims, and with them the committed
gain tables' check; the bumpless start's newton rootfinder cannot be generated.
Looser tolerances were measured and not taken: reltol 1e-6 and abstol 1e-5 flew the mission
in 36.8 ms (against 42.4 ms then) but 2 cm and 0.9 mm/s from the tight solve (against 5 mm and
0.3 mm/s then, 3 mm and 0.2 mm/s now, a phase a call), which would undo the millimetre
agreement of the
independent re-integration. CVODE's Jacobian reuse was measured too: a Jacobian at every
linear-solver set-up (CasADi's count, 394) or every fifth step flies the mission in the same
22–24 ms (one outlier at 26.5 ms). The C flags were measured again with the kernels: -O2 and
-O3 -march=native fly the mission 3–4 % faster than -O1 (27.5–28.0 ms against
28.6–29.4 ms, two rounds in turn) but compile the libraries in 2.7–2.8 s against
1.9–2.4 s, which would leave the first build past its 3 s: -O1 stayed then. Measured again
unit by unit (three compiles each, and the units over a map of 100, 2026-12-25): -O3 alone
makes the right-hand side and the outputs 14–15 % faster, bit for bit, for 0.2 s more each,
and the Jacobian's unit, the largest, takes 1.31 s at -O1, 1.85 s at -O2 and 2.66 s at -O3
(-O0: 0.52 s, but its Jacobian is 17.4 µs against 7.2 µs): hence (7), -O3 where a run
spends its time and -O1 for the rest; `-march=native` changes the results' last bits (fused
multiply-adds) and is not used.
The Jacobian is CasADi's Jacobian signature built by the chain rule through the tables' calls
(`hera_sym.core.call_jacobian`: one call of each table's own Jacobian — now its kernel's —
instead of one per direction and sweep; d/dx only, as CVODE's Newton iteration needs). The
build takes 0.084–0.088 s with the compiled closed loop cached and 2.12–2.40 s the first time
on a machine (each in a fresh process, medians of three, the two runs; fitting the
controller's envelope and gain B-splines, merging common subexpressions and compiling the ODE
with its Jacobian, the outputs and the CVODE driver as three libraries, in two lanes that take
each unit as it is made, (10); the night before, 2.23–2.30 s; the day before, a single build
each in the benchmark's own process: 2.71–2.87 s).""",
    """Monte Carlo (`bench_mc`): the shipped 2900 runs take 15.8 s on two workers (14.3 s in an
earlier run; target 20 s); a run takes 8.7 ms in process and 10.3 ms inside a pool worker. A
campaign's simulator evaluates
only the outputs its observables read (`simulator(ac, outputs=...)`); runs do not integrate
past their end. Tuning (`bench_tune`): see the speed paragraph of `hera-sym tune` (hera tune
13.6–15.9 s over six runs, target 15 s; cost and adjoint gradient 6.7–6.8× one cost, target
3×).""":
    """Monte Carlo (`bench_mc`, 2026-12-18, after the C kernels): the shipped 2900 runs took 10.6 s
on two workers (target 20 s: met), a run 6.6 ms in process and 8.5 ms inside a pool worker;
200 runs at 142 runs/s in process, 168 on the pool, 133 on a two-worker Dask `LocalCluster`.
The machine grew busier later that session: the new and the old code (before the grouped
tables and the kernels) run in turn took 11.7, 15.3 and 15.6 s against 15.1, 17.4 and 16.0 s
for the full campaign, and 3.7–4.0 s against 4.3–4.7 s for 600 runs (three pairs). The runs
are short climbs whose trim and start weigh as much as their integration, so they gain less
than the mission. The statistics moved by at most 2.5e-5 kg (the largest fuel burn) and 1e-8
in the speed ratios (CVODES' steps follow the kernels' last bits); Table 3's printed digits
did not move. Pool workers run BLAS on one thread (OpenBLAS's idle threads spun on the other
worker's core: 600 runs 4.97 s before, 4.56 s after). Earlier figures: 15.8 s and 14.3 s in an
earlier session, 21.1 s on a busier day, after the executors were shared with the design
studies (19.0–22.7 s for the code before that change in the same run). A campaign's simulator
evaluates only the outputs its observables read (`simulator(ac, outputs=...)`); runs do not
integrate past their end. Tuning (`bench_tune`): see the speed paragraph of `hera-sym tune`
(hera tune 1.5–1.6 s on the CVODE phase driver with its own adjoint, target 15 s; cost and
adjoint gradient 2.3–2.8× one cost, target 3×: both met).""",
    """Mission optimization (`benchmarks/bench_optimize.py`, 2026-12-18): the collocation NLP builds
in 0.58 s; the free-split optimum solves in 1.09 s (27 IPOPT iterations, exact Hessian) against
3.34 s for the same NLP with IPOPT's limited-memory Hessian from the same warm start (134
iterations; 3.1×), so build and solve take 1.7 s (target ≤ 5 s: met); the deck-split optimum,
from the free split's, takes 69 iterations and 3.3 s; a re-solve after a +100 kg zero-fuel mass
from the previous optimum 0.51 s (target ≤ 1 s: met). The whole `hera-sym optimize` (start-up,
the baseline flight, both NLPs and solves, both closed-loop flights, the files) takes 8.3 s.""":
    """Mission optimization (`benchmarks/bench_optimize.py`, 2026-12-18, with the grouped tables):
the collocation NLP builds in 0.67 s; the free-split optimum solves in 1.10 s (27 IPOPT
iterations, exact Hessian) against 4.14 s for the same NLP with IPOPT's limited-memory Hessian
from the same warm start (169 iterations, solved to IPOPT's acceptable level; 3.8×), so build
and solve take 1.8 s (target ≤ 5 s: met); the deck-split optimum, from the free split's, takes
77 iterations and 3.7 s; a re-solve after a +100 kg zero-fuel mass from the previous optimum
0.54 s (target ≤ 1 s: met). The whole `hera-sym optimize` (start-up, the baseline flight, both
NLPs and solves, both closed-loop flights, the files) takes 8.5–8.8 s (the code before the
grouped tables 8.5–8.7 s, in turn). The grouped tables cost the NLP's build 0.1 s: run in
turn, 0.67–0.70 s against 0.56–0.61 s (three pairs), all of it in merging the common
subexpressions of the per-point Hessian, which now differentiates the aerodynamic and power
groups' multi-output B-splines; the solves are unchanged (1.1–1.4 s both). The deck-split
solve's iterations (69 before) follow the Hessian's last bits.""",
    """it). One cost over the training set (2540 s simulated) takes 0.126 s, against 0.289 s on
CasADi's virtual machine on one thread (how it ran before) in the same run; cost and gradient
by the adjoint 0.866 s (VM, one thread: 2.118 s), by forward sensitivities 4.0 s (on the VM:
they need forward derivatives the compiled library does not hold), against finite differences
of 0.56 s (forward, n + 1 = 4 simulations) and 0.81 s (central, 2n = 6). With three parameters
the differences are cheaper, but only accurate to 1.5e-4–2.5e-3 at the default tolerances
(the adjoint agrees with the forward sensitivities to 1.2e-5). The adjoint's cost does not grow
with n: with all 10 tunable parameters it takes 0.87 s against 1.45 s for forward differences
(1.7×) and about 2.6 s for central ones (3.0×). The whole tuning run: 13.6–15.9 s over six runs
(14.3 s and 15.9 s
in the two after the closed loop gained the supervisory power split's inputs; 10 iterations,
12 evaluations at 1.14–1.33 s each: trial points with higher gains take more CVODES steps;
target 15 s: met by five of the six, with no margin), set-up 0.2 s (one dae for every scenario's
integrator). Cost and adjoint gradient take 6.8× one cost (target 3×, not met).""":
    """it). The phases run on a CVODE phase driver with their own adjoint (issue 16:
`hera_sym.optimize.phase_adjoint`, beside the simulator's driver in
`hera_sym/sim/cvode_driver.c`): the nominal run keeps every step (the cost's quadratures as
states, in the error test as with CVODES' `quad_err_con`), and the gradient integrates the
adjoint back along those steps (the states between two of them by cubic Hermite
interpolation, as CVODES' adjoint does), one evaluation of the reverse derivative per
right-hand side, nothing integrated again.""",
}


def test_the_readme_is_short_and_opens_with_the_two_commands():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 150
    first = re.search(r"```sh\n(.*?)```", text, flags=re.S).group(1).splitlines()
    assert [line.split()[:2] for line in first] == [["make", "demo"], ["make", "test"]]
    assert text.index("```sh") < 200  # the first thing after the title


def test_the_readme_example_prints_what_the_readme_says(tmp_path):
    text = README.read_text(encoding="utf-8")
    code = re.search(r"```python\n(.*?)```", text, flags=re.S).group(1)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path, timeout=300, check=True).stdout.strip()
    assert f"prints `{out}`" in text


def test_the_readme_figure_is_reproducible(tmp_path):
    """The committed figure is what docs/readme_figure.py draws now: the same bytes on the
    machine that drew it; on a CPU whose arithmetic differs in the last bits (the mission
    moves by millimetres) a few pixels' antialiasing moves by a level or two, and no more (a
    stale figure differs in thousands)."""
    import matplotlib.image as mpimg

    sys.path.insert(0, str(DOCS))
    try:
        import readme_figure
    finally:
        sys.path.remove(str(DOCS))
    made = readme_figure.draw(tmp_path / "figure.png")
    if made.read_bytes() != readme_figure.OUT.read_bytes():
        a, b = (np.asarray(mpimg.imread(p)) for p in (made, readme_figure.OUT))
        assert a.shape == b.shape, "docs/_static/mission_envelope.png is stale"
        moved = np.any(a != b, axis=-1)
        assert np.max(np.abs(a - b)) <= 2.5 / 255 and moved.mean() <= 1e-3, (
            f"docs/_static/mission_envelope.png is stale ({moved.sum()} pixels differ): run "
            "docs/readme_figure.py")
    assert "docs/_static/mission_envelope.png" in README.read_text(encoding="utf-8")


# a block `make blocks` writes (its own tests compare it with a fresh computation)
GENERATED_BLOCK = re.compile(r"<!-- [^\n]*: generated by .*?<!-- end of [^\n]*-->", re.S)


def _sentences(text):
    """The claims of a Markdown text: its prose and code lines (headings and generated
    blocks aside), flattened, the rewrites of REWRITTEN applied, and cut at sentence ends."""
    text = GENERATED_BLOCK.sub("", text)
    body = flat("\n".join(line for line in text.splitlines() if not line.startswith("#")))
    for before, after in REWRITTEN.items():
        body = body.replace(flat(before), flat(after))
    body = body.replace("make readme", "make blocks")
    return [s.strip() for s in re.split(r"(?<=[.;:])\s+", body) if len(s.strip()) > 3]


def test_nothing_of_the_long_readme_is_lost():
    """Every sentence of the README before the move is on a page of the site (or the new
    README), verbatim, but for the rewrites listed in REWRITTEN (a figure re-measured since,
    a link to a heading that moved) and the renamed ``make blocks`` (which was ``make
    readme``): a claim changed on a page must be listed there, old and new."""
    try:
        old = subprocess.run(["git", "show", f"{LONG_README}:README.md"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as err:
        pytest.fail(f"the long README's commit {LONG_README} is not in this clone ({err})")
    now = " ".join(flat(p.read_text(encoding="utf-8")) for p in doc_pages())
    for after in REWRITTEN.values():
        assert flat(after) in now, after
    lost = [s for s in _sentences(old) if s not in now]
    assert lost == [], lost[:5]


def test_the_paper_page_quotes_the_guarded_pages_numbers():
    """The hera column of the paper comparison copies its numbers from the pages whose tests
    guard them: every number there is also on another page."""
    paper = DOCS / "paper.md"
    others = " ".join(flat(p.read_text(encoding="utf-8")) for p in doc_pages() if p != paper)
    numbers = set(re.findall(r"\d+(?:[.,]\d+)*", others))
    rows = [line for line in paper.read_text(encoding="utf-8").splitlines()
            if line.startswith("| ") and not line.startswith("| Paper") and "---" not in line]
    assert len(rows) >= 20
    missing = []
    for row in rows:
        hera = row.split("|")[3]
        for num in re.findall(r"\d+(?:[.,]\d+)*", hera):
            if len(num.replace(".", "").replace(",", "").lstrip("0")) < 3:
                continue  # 1, 2, 70: on some page whatever they mean
            if num not in numbers:
                missing.append((row.split("|")[1].strip(), num))
    assert missing == []


def test_the_readme_s_benchmark_figures_are_the_record_s():
    """The README's Benchmarks section quotes one `make bench` run: every figure it gives is
    one docs/benchmarks.md records for that run (its item 16), so the two cannot drift apart
    (timings are measured by `make bench`, never by a test)."""
    text = README.read_text(encoding="utf-8")
    section = text[text.index("## Benchmarks"):text.index("## The documentation")]
    record = DOCS.joinpath("benchmarks.md").read_text(encoding="utf-8")
    item = flat(record[record.index("**(16)"):])
    figures = set(re.findall(r"\d+\.\d+", section))
    assert len(figures) >= 20  # the table and the sentences below it
    missing = sorted(f for f in figures if f not in item)
    assert missing == [], f"README benchmark figures not in docs/benchmarks.md (16): {missing}"
