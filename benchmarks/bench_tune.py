"""hera-sym tune: one cost-and-gradient evaluation over the training set against finite
differences measured in the same run, and the whole tuning run's wall time.

Run with ``.venv/bin/python benchmarks/bench_tune.py`` or ``.venv/bin/python benchmarks/run.py
tune``.

What is timed
-------------
* the set-up: :class:`hera_sym.optimize.tecs_tuner.TuningProblem` for the shipped ``tecs-core``
  training set (trims, bumpless starts, the phase integrator and the cost graph);
* one cost evaluation (every scenario simulated once, the cost as quadratures) and one cost
  and exact gradient from the adjoint, as ``hera-sym tune`` runs them (the phase compiled, on
  the CVODE phase driver with its own adjoint, the scenarios on the machine's cores), against
  the same on CasADi's CVODES integrator and its adjoint (the compiled phase; how they ran
  before) and on CasADi's virtual machine on one thread, measured in the same run;
  the forward sensitivities (n = 3 tuned parameters: K, K_TP, K_TI; on the VM);
* peers, the same cost by finite differences: forward (n + 1 simulations of the set) and
  central (2n); the gradients are compared (relative error per parameter); then the same
  with every tunable parameter (n = 10: the TECS core and the protection's shape);
* the whole tuning run (:func:`hera_sym.optimize.tecs_tuner.tune`, L-BFGS-B to convergence, at most
  30 iterations), once: its wall time, iterations and evaluations.

Targets: cost and adjoint gradient within 3x one cost; the whole tuning run within 15 s.

``HERA_BENCH_REPEAT`` (default 3) sets the repeats of each evaluation; ``HERA_BENCH_TUNE=0``
skips the whole tuning run.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import median_time, report, verdict  # noqa: E402

from hera_sym.model.plant import Aircraft  # noqa: E402
from hera_sym.optimize.tecs_cost import TrainingCost  # noqa: E402
from hera_sym.optimize.tecs_tuner import (  # noqa: E402
    TUNABLE,
    TuningProblem,
    gradient_check,
    load_training_set,
    tune,
)


def main():
    repeat = int(os.environ.get("HERA_BENCH_REPEAT", "3"))
    ac = Aircraft.load()
    ts = load_training_set()
    t0 = time.perf_counter()
    pb = TuningProblem(ac, ts)
    report("set-up (trims, starts, integrator, cost graph)", time.perf_counter() - t0, unit="s")
    th = pb.theta0
    n = th.size
    sim_s = sum(sc.duration_s for sc in ts.scenarios)
    print(f"training set '{ts.name}': {len(ts.scenarios)} scenarios, {sim_s:.0f} s simulated "
          f"per cost, n = {n} parameters ({', '.join(pb.names)})", flush=True)
    pb.gradient(th, "adjoint")  # the derivative integrators are built at the first call
    pb.gradient(th, "forward")
    print(f"phase integration: {pb.cost.driver} driver", flush=True)
    cas = TrainingCost(pb.cl, pb.cost_data, pb.names, driver="casadi")
    cas.adjoint(th, pb.c)
    vm = TrainingCost(pb.cl, pb.cost_data, pb.names, compiled=False, threads=1)
    vm.adjoint(th, pb.c)
    t_cost = median_time(lambda: pb.value(th), repeat)
    t_cost_cas = median_time(lambda: cas.evaluate(th, pb.c), repeat)
    t_cost_vm = median_time(lambda: vm.evaluate(th, pb.c), repeat)
    threads = len(pb.cost.groups)
    report(f"cost (one simulation of the set), {threads} threads", t_cost,
           "CasADi's CVODES", t_cost_cas, unit="s")
    report(f"cost (one simulation of the set), {threads} threads", t_cost,
           "VM, one thread", t_cost_vm, unit="s")
    t_adj = median_time(lambda: pb.gradient(th, "adjoint"), repeat)
    t_adj_cas = median_time(lambda: cas.adjoint(th, pb.c), repeat)
    t_adj_vm = median_time(lambda: vm.adjoint(th, pb.c), repeat)
    report(f"cost + adjoint gradient, {threads} threads", t_adj, "CasADi's CVODES adjoint",
           t_adj_cas, unit="s")
    report(f"cost + adjoint gradient, {threads} threads", t_adj, "VM, one thread", t_adj_vm,
           unit="s")
    print(f"  cost + adjoint gradient / cost: CasADi's CVODES {t_adj_cas / t_cost_cas:.1f}x, "
          f"VM, one thread {t_adj_vm / t_cost_vm:.1f}x", flush=True)
    counts = pb.cost.scenarios[0].phases[0].drv.counts() if pb.cost.driver == "direct" \
        else None
    if counts is not None:
        f, b = counts["forward"], counts["backward"]
        print(f"  floor, the first scenario's first phase: forward {f['steps']} steps, "
              f"{f['rhs']} right-hand sides, {f['jac']} Jacobians; adjoint {b['steps']} "
              f"steps, {b['rhs']} reverse evaluations, {b['jac']} Jacobians", flush=True)
    ratio_ok = t_adj / t_cost <= 3.0
    print(f"  target cost + adjoint gradient <= 3x one cost: {t_adj / t_cost:.1f}x   "
          f"{'PASS' if ratio_ok else 'FAIL'}", flush=True)
    t_fwd = median_time(lambda: pb.gradient(th, "forward"), repeat)
    t_fd1 = median_time(lambda: pb.fd_gradient(th, central=False), repeat)
    t_fd2 = median_time(lambda: pb.fd_gradient(th, central=True), repeat)
    report("cost + gradient, adjoint sensitivities", t_adj, f"FD forward (n+1 = {n + 1})",
           t_fd1, unit="s")
    report("cost + gradient, adjoint sensitivities", t_adj, f"FD central (2n = {2 * n})",
           t_fd2, unit="s")
    report("cost + gradient, forward sensitivities", t_fwd, f"FD central (2n = {2 * n})",
           t_fd2, unit="s")
    _, g = pb.gradient(th, "adjoint")
    _, gf = pb.gradient(th, "forward")
    fd = pb.fd_gradient(th, central=True)
    for name, a, b, c in zip(pb.names, g, gf, fd, strict=True):
        print(f"  dJ/d{name:<6} adjoint {a: .6e}  forward {b: .6e}  central FD {c: .6e}  "
              f"rel. diff {abs(a - c) / abs(c):.1e} (default tolerances 1e-8; the test "
              "checks < 1e-4 at 1e-12)", flush=True)
    for row in gradient_check(pb, th):
        print(f"  hera-sym tune --check-gradient (differences at 1e-12): dJ/d{row['name']:<6} "
              f"rel. diff {row['relative_error']:.1e}", flush=True)
    # every tunable parameter (n = 10): the adjoint costs about the same, FD grows with n
    pb10 = TuningProblem(ac, ts, TUNABLE)
    th10 = pb10.theta0
    pb10.gradient(th10, "adjoint")
    t_adj10 = median_time(lambda: pb10.gradient(th10, "adjoint"), repeat)
    t_fd10 = median_time(lambda: pb10.fd_gradient(th10, central=False), max(repeat - 1, 1))
    report(f"n = {th10.size}: cost + gradient, adjoint", t_adj10,
           f"FD forward (n+1 = {th10.size + 1})", t_fd10, unit="s")
    report(f"n = {th10.size}: cost + gradient, adjoint", t_adj10,
           f"FD central (2n = {2 * th10.size}, estimated)",
           2 * th10.size / (th10.size + 1) * t_fd10, unit="s")
    if os.environ.get("HERA_BENCH_TUNE", "1") == "0":
        return
    res = tune(pb, max_iter=30)
    tune_ok = verdict("whole tuning run", res.wall_time_s, 15.0, unit="s")
    print(f"whole tuning run: {res.wall_time_s:.1f} s, {res.iterations} iterations, "
          f"{res.evaluations} cost+gradient evaluations ({res.status}); cost "
          f"{res.before.total:.4f} -> {res.after.total:.4f}; "
          + ", ".join(f"{k} {a:.4g} -> {b:.4g}" for k, a, b in
                      zip(res.names, res.theta0, res.theta, strict=True)), flush=True)
    per = res.wall_time_s / max(res.evaluations, 1)
    print(f"  per evaluation {per:.2f} s; the same iterations with central FD gradients "
          f"would take about {res.evaluations * t_fd2:.0f} s", flush=True)
    print(f"targets: {int(ratio_ok) + int(tune_ok)} pass, {2 - int(ratio_ok) - int(tune_ok)} "
          "fail", flush=True)


if __name__ == "__main__":
    main()
