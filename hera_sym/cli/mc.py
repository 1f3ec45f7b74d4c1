"""``hera-sym mc``: run a Monte Carlo campaign of the closed loop (paper Sect. 5).

:data:`COMMAND` is registered in :data:`hera_sym.cli.main.COMMANDS`; the work is
:func:`hera_sym.campaigns.montecarlo.run_campaign`.

Output folder (``--out``, default ``./hera_mc/<campaign>``): ``runs.jsonl`` (one record per
finished run, appended and flushed as each finishes), ``campaign.json`` (the definition and
its fingerprint, checked by ``--resume``), ``statistics.json`` and ``runs.csv`` (written whole
at the end), and with ``--plot`` the figures ``fig17_pdf.png``, ``fig18_running_mean.png``,
``fig19_histogram.png``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from hera_sym.campaigns.definition import MAX_RUNS, load_campaign
from hera_sym.campaigns.montecarlo import RECORDS_FILE, read_records, run_campaign
from hera_sym.cli.common import (
    add_executor_flags,
    check_scheduler,
    check_writable,
    count_flag,
)
from hera_sym.cli.progress import progress_bar
from hera_sym.plots.campaign import campaign_figures

HELP = "Monte Carlo campaign of the stall protection (or any campaign file)"
MC_DIR = "hera_mc"  # default output folder under the current directory: ./hera_mc/<campaign>
ROWS = (("speed_ratio_min", "(V/V_S)_min"), ("speed_ratio_final", "(V/V_S)_final"),
        ("altitude_ratio_max", "h_max/h_final"))


def mc_args(sp):
    """Flags of ``hera-sym mc``."""
    sp.add_argument("campaign", nargs="?", default=None,
                    help="a shipped campaign name (default stall-protection, the paper's "
                         "2900 runs) or a campaign .toml file")
    sp.add_argument("--runs", type=count_flag("--runs", 1, MAX_RUNS), default=None, metavar="N",
                    help="sample size (default: the campaign file's)")
    sp.add_argument("--seed", type=count_flag("--seed", 0), default=None, metavar="S",
                    help="random seed (default: the campaign file's)")
    add_executor_flags(sp, "the dataset")
    sp.add_argument("--controller", default=None, metavar="FILE",
                    help="TOML file overriding controller parameters (e.g. from hera-sym tune); "
                         "replaces the campaign file's controller")
    sp.add_argument("--out", default=None, metavar="DIR",
                    help=f"output folder (default ./{MC_DIR}/<campaign>)")
    sp.add_argument("--resume", action="store_true",
                    help="continue the campaign recorded in --out: run only the missing runs")
    sp.add_argument("--plot", action="store_true",
                    help="also draw Figs. 17-19 (PNG) into the output folder")
    sp.add_argument("--no-progress", action="store_true",
                    help="no progress bar (it is shown only when stderr is a terminal)")


def mc_run(args):
    """Run ``hera-sym mc``; returns the statistics (``--json``) or the Table 3 text."""
    campaign = load_campaign(args.campaign).with_overrides(runs=args.runs, seed=args.seed,
                                                           controller=args.controller)
    out = Path(args.out) if args.out else Path(MC_DIR) / campaign.name
    check_writable(out, f"--out {out}")
    check_scheduler(args.scheduler)
    progress, stop = None, None
    if not args.no_progress and sys.stderr.isatty():
        progress, stop = progress_bar("hera-sym mc", "runs", campaign.runs)
    try:
        res = run_campaign(campaign, out, workers=args.workers, scheduler=args.scheduler,
                           resume=args.resume, dataset=args.dataset, progress=progress)
    except BaseException as err:  # Ctrl-C, SIGTERM: say what is kept (a lost pool says it)
        if stop:
            stop()
        if not isinstance(err, Exception):  # said on the interrupt's own line
            n = len(read_records(out / RECORDS_FILE))
            if n:
                err.add_note(f"{n} runs are recorded in {out / RECORDS_FILE}; continue with "
                             "--resume")
        raise
    if stop:
        stop()
    stats = res.statistics
    if args.plot:
        if stats["finished"]:
            stats["files"] += [str(p) for p in campaign_figures(res.arrays(), out,
                                                                campaign.reference)]
    if args.json:
        return stats
    return table3_text(stats)


def table3_text(stats):
    """Table 3 of the campaign beside the reference's (the paper's) values, as text."""
    ref = stats.get("reference") or {}
    src = ref.get("source") or "reference"
    lines = [f"{stats['campaign']}: {stats['runs']} runs ({stats['finished']} finished, "
             f"{stats['failed']} failed, {stats['unsettled']} not settled), seed "
             f"{stats['seed']}, {stats['executed']} executed in {stats['wall_time_s']:.1f} s "
             f"({stats['executor']})",
             f"{'':16} {'mean':>8} {'std':>8} {'P1':>8} {'min':>8} {'max':>8}"]
    for key, label in ROWS:
        s = stats[key]
        lines.append(f"{label:16} {s['mean']:8.4f} {s['std']:8.4f} {s['p1']:8.4f} "
                     f"{s['min']:8.4f} {s['max']:8.4f}")
        if key in ref:
            r = ref[key]
            cells = " ".join(f"{r[k]:8.4g}" if k in r else f"{'-':>8}"
                             for k in ("mean", "std", "p1", "min", "max"))
            lines.append(f"{'  ' + src[:14]:16} {cells}")
    for key, label, unit in (("settling_time_s", "settling time", "s"),
                             ("fuel_kg", "fuel used", "kg"),
                             ("protection_time_s", "protection on", "s")):
        s = stats[key]
        lines.append(f"{label:16} mean {s['mean']:.1f} {unit}, min {s['min']:.1f}, max "
                     f"{s['max']:.1f} (n = {s['n']})")
    ss = stats["sample_size"]
    lines.append(f"sample size with this campaign as the pilot (+-0.2 % of V_S on the mean, "
                 f"+-0.5 % on P1, 95 %): {ss['required_runs']} runs")
    lines.append(f"runs below V_S: {stats['below_stall']}")
    for f in stats["failures"][:5]:
        lines.append(f"failed run {f['index']}: {f['error']}")
    if stats.get("extended"):
        lines.append(f"runs continued past their planned end to settle: {stats['extended']}")
    for u in stats.get("unsettled_runs", [])[:5]:
        short = u["h_final_m"] - u["final_altitude_m"]
        lines.append(f"not settled run {u['index']}: h = {u['final_altitude_m']:.0f} m after "
                     f"{u['duration_s']:.0f} s, {abs(short):.0f} m "
                     f"{'below' if short > 0 else 'above'} h_final {u['h_final_m']:.0f} m (its "
                     "final ratios are where it stopped)")
    if stats.get("dropped_records"):
        lines.append(f"ignored {stats['dropped_records']} malformed line(s) of "
                     f"{RECORDS_FILE} (a run without a well-formed record is run again)")
    lines += [f"wrote {f}" for f in stats["files"]]
    return "\n".join(lines)


COMMAND = (HELP, mc_args, mc_run)
