"""A design study's results from its records: feasibility, the best design, Pareto fronts,
the per-design table and the JSON of ``hera-sym study`` (numeric; the figures are drawn by
:mod:`hera_study.plots`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from hera_study.figures import FIGURES, PARETO, PARETO_TOLERANCE, label, variable_unit
from hera_study.plots import FIGURE_FILES, draw_all
from hera_sym.core.outputs import write_text_whole
from hera_sym.model.data import json_safe

TABLE_FILE = "designs.csv"  # every design (sorted by index), written whole at the end
SUMMARY_FILE = "study_results.json"  # the command's JSON, written whole at the end
SUMMARY_KEYS = ("study", "designs", "failed", "feasible", "best", "pareto", "gradients",
                "optimum", "constraints", "minimize", "wall_time_s")


def violations(record, constraints):
    """The constraints a finished design misses, as text (empty: feasible). A figure the
    chain did not reach counts as missed."""
    figs = record.get("figures") or {}
    out = []
    for name, (lo, hi) in constraints.items():
        v = figs.get(name)
        if v is None or not math.isfinite(v):
            out.append(f"{name}: not computed")
        elif lo is not None and v < lo:
            out.append(f"{name} {v:.6g} < min {lo:g}")
        elif hi is not None and v > hi:
            out.append(f"{name} {v:.6g} > max {hi:g}")
    return out


def pareto_front(points, rtol=PARETO_TOLERANCE):
    """Indices (into ``points``, an (n, 2) array, both minimized) of the non-dominated points,
    sorted by the first coordinate. Coordinates within ``rtol`` (relative to the coordinate's
    largest magnitude) count as equal: the optimal missions' times all at the window's end
    differ only by the solver's round-off, and such a "front" would be noise."""
    pts = np.asarray(points, float)
    if pts.size == 0:
        return []
    tol = rtol * np.maximum(np.max(np.abs(pts), axis=0), 1e-300)
    keep = []
    for i, a in enumerate(pts):
        better_eq = np.all(pts <= a + tol, axis=1)
        better = np.any(pts < a - tol, axis=1)
        same = np.all(np.abs(pts - a) <= tol, axis=1)
        first_of_same = not np.any(same[:i])  # of equal points only the first is kept
        if not np.any(better_eq & better) and first_of_same:
            keep.append(i)
    return sorted(keep, key=lambda i: (pts[i, 0], pts[i, 1]))


def study_results(study, records, optimum=None):
    """The results of ``study`` from its ``records`` (sorted by index): JSON-ready, with the
    keys of :data:`SUMMARY_KEYS`."""
    designs, failed, feasible = [], [], []
    for r in records:
        viol = [] if r.get("error") else violations(r, study.constraints)
        ok = not r.get("error") and not viol
        designs.append({"index": r["index"], "design": r["design"],
                        "figures": r.get("figures") or {}, "feasible": ok,
                        "violations": viol, "error": r.get("error"),
                        "failed_stage": r.get("failed_stage"),
                        "wall_time_s": r.get("wall_time_s"), "stage_s": r.get("stage_s")})
        if r.get("error"):
            failed.append({"index": r["index"], "design": r["design"],
                           "stage": r.get("failed_stage"), "error": r["error"]})
        if ok:
            feasible.append(r["index"])
    by_index = {d["index"]: d for d in designs}
    best = None
    ranked = [i for i in feasible if by_index[i]["figures"].get(study.minimize) is not None]
    if ranked:
        b = by_index[min(ranked, key=lambda i: (by_index[i]["figures"][study.minimize], i))]
        best = {"index": b["index"], "design": b["design"], "figures": b["figures"]}
    fronts = {}
    for x, y in PARETO:
        idx = [i for i in feasible if by_index[i]["figures"].get(x) is not None
               and by_index[i]["figures"].get(y) is not None]
        pts = [(by_index[i]["figures"][x], by_index[i]["figures"][y]) for i in idx]
        fronts[f"{x}__{y}"] = [idx[k] for k in pareto_front(pts)] if pts else []
    grads = {str(r["index"]): r.get("gradients") or {} for r in records if not r.get("error")}
    return json_safe({
        "study": study.name, "designs": designs, "failed": failed, "feasible": feasible,
        "best": best, "pareto": fronts, "gradients": grads, "optimum": optimum,
        "constraints": {k: {"min": lo, "max": hi} for k, (lo, hi) in study.constraints.items()},
        "minimize": study.minimize, "wall_time_s": None})


def designs_csv(study, results):
    """Every design as one CSV row (header ``name [unit]``), sorted by index."""
    var_cols = [v.name for v in study.variables]
    fig_cols = list(FIGURES)
    head = (["index [-]"] + [f"{n} [{variable_unit(n)}]" for n in var_cols]
            + [label(n, study.chain["objective"]) for n in fig_cols]
            + ["feasible [-]", "error [-]"])
    lines = [",".join(head)]
    for d in results["designs"]:
        row = [str(d["index"])]
        for n in var_cols:
            v = d["design"].get(n)
            row.append('"' + str(v) + '"' if isinstance(v, str) else repr(float(v)))
        for n in fig_cols:
            v = d["figures"].get(n)
            row.append("" if v is None else repr(float(v)))
        row.append("1" if d["feasible"] else "0")
        row.append('"' + str(d["error"] or "").replace('"', "'") + '"')
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"


def write_results(results, records, out, study, plot=False):
    """Write ``designs.csv``, ``study_results.json`` and, with ``plot``, the figures into
    ``out`` (each file whole; an earlier run's figures are removed, as a campaign's); returns
    the paths written."""
    out = Path(out)
    paths = [out / TABLE_FILE, out / SUMMARY_FILE]

    def write():
        write_text_whole(paths[0], designs_csv(study, results))
        write_text_whole(paths[1], json.dumps(json_safe({**results, "files": [
            str(p) for p in paths]}), indent=1) + "\n")

    for name in FIGURE_FILES:  # an earlier run's figures go with its results
        (out / name).unlink(missing_ok=True)
    write()  # the table and the JSON first: a figure that fails loses neither
    if plot:
        paths += draw_all(study, results, out)
        write()
    return [str(p) for p in paths]
