"""Mission optimization speed (``hera-sym optimize`` on the shipped Table 2 mission).

Figures (medians over repeats, this process):

* NLP build: the collocation NLP and its IPOPT solver, from the aircraft (first build);
* cold solve: the free-split optimum warm-started from the TECS-flown profile, after the build
  (the issue's "cold start": no previous optimum), and the deck-split optimum from the
  free split's (as ``hera-sym optimize`` solves them);
* warm re-solve: the free-split optimum again after a design change (zero-fuel mass +100 kg),
  from the previous optimum;
* the TECS-flown baseline of the same mission (the closed-loop simulation that warm-starts
  the solve), as a yardstick.

Peer, in the same run: the same NLP solved with IPOPT's limited-memory Hessian (what a tool
without exact second derivatives does), from the same warm start. ``openap-top`` (the issue's
reference point) is not in this machine's package registries, so it is not timed.
Targets (issue 17): cold solve (build + free-split solve) <= 5 s, warm re-solve <= 1 s.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from timing import median_time, report, verdict  # noqa: E402

from hera_sym.control.closed_loop import closed_loop  # noqa: E402
from hera_sym.model.plant import PARAMS, Aircraft  # noqa: E402
from hera_sym.optimize import mission as om  # noqa: E402
from hera_sym.optimize.mission_ocp import MissionNLP, mission_nlp  # noqa: E402
from hera_sym.optimize.missions import load_mission  # noqa: E402


def main():
    ac = Aircraft.load()
    ms = load_mission()
    cl = closed_loop(ac)
    run = om.fly_baseline(ac)
    t_base = median_time(lambda: om.fly_baseline(ac), repeat=5)
    report("TECS-flown Table 2 baseline (3600 s)", t_base, unit="s")
    mission_nlp.cache_clear()
    t0 = time.perf_counter()
    mission_nlp(ac, cl.envelope, ms.intervals, True)
    t_build = time.perf_counter() - t0
    report("NLP build (free split, 40 intervals)", t_build, unit="s")
    free = om.solve(ac, ms, True, run=run)
    deck_nlp = mission_nlp(ac, cl.envelope, ms.intervals, False)
    deck = om.solve(ac, ms, False, x0=om.warm_start_from(deck_nlp, free),
                    j_ref=om.objective_value(ms, run.summary()["fuel_kerosene_kg"],
                                             run.summary()["fuel_h2_kg"], run.t[-1]))
    lm = MissionNLP(ac, cl.envelope, ms.intervals, True,
                    ipopt={"ipopt.hessian_approximation": "limited-memory"})
    lbx, ubx, lbg, ubg = om.bounds(lm, ac, ms)
    s = run.summary()
    j_ref = om.objective_value(ms, s["fuel_kerosene_kg"], s["fuel_h2_kg"], s["duration_s"])
    par = om.nlp_parameters(ms, ac.p_default, j_ref)
    x0 = om.warm_start(lm, run)
    t0 = time.perf_counter()
    lm.solver(x0=x0, p=par, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    t_lm = time.perf_counter() - t0
    st = lm.solver.stats()
    report(f"free-split solve, exact Hessian ({free.iterations} it.)", free.solve_time_s,
           f"limited-memory ({st['iter_count']} it., {st['return_status']})", t_lm, unit="s")
    report(f"deck-split solve from the free optimum ({deck.iterations} it.)",
           deck.solve_time_s, unit="s")
    p = ac.p_default.copy()
    p[PARAMS.index("zero_fuel_mass")] += 100.0
    warm = median_time(lambda: om.solve(ac, ms, True, p=p, x0=free.x, j_ref=j_ref), repeat=5)
    report("warm re-solve after zero-fuel mass +100 kg", warm, unit="s")
    verdict("cold (build + free-split solve) <= 5 s", t_build + free.solve_time_s, 5.0,
            unit="s")
    verdict("warm re-solve <= 1 s", warm, 1.0, unit="s")


if __name__ == "__main__":
    main()
