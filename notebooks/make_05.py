"""Write ``notebooks/05_monte_carlo.ipynb`` (stored without outputs).

    python notebooks/make_05.py

The notebook imports the installed ``hera_sym`` package, runs the shipped stall-protection
campaign (paper Sect. 5) as a pilot and then the campaign the pilot asks for, and shows Table 3
beside the paper's with Figs. 17-19. With ``HERA_SMALL=1`` in the environment (the tests) the
pilot has 24 runs and the campaign 48, so the notebook runs in a few seconds.
"""

from pathlib import Path

from nbbuild import write

OUT = Path(__file__).resolve().parent / "05_monte_carlo.ipynb"

CELLS = [
    ("md", r"""
# 05 — Monte Carlo campaign of the stall protection (paper Sect. 5, Table 3, Figs. 17–19)

Each run of the campaign trims the aircraft level at $(V/V_S)_0 = 1.3$ at $h_0$ and commands
simultaneous steps to $h_{final}$ and $V_{final} = (V/V_S)_{final}\,V_S(h_{final}, m_0)$, with
$0 \le h_0 \le h_{final} \le 8000$ m and $1.0 \le (V/V_S)_{final} \le 1.2$. $V_S$ is the
closed loop's own stall-speed table (the envelope calculator's NLP, tabulated over altitude and
mass), evaluated along the run at the current altitude and mass. Observed per run:
$(V/V_S)_{min}$, $(V/V_S)_{final}$, $h_{max}/h_{final}$, the settling time, the fuel used and
the time the protection was engaged ($\sigma_{V_{min}} > 0.5$).

The campaign is the data file `tables/campaigns/stall-protection.toml`; `hera-sym mc` runs the same
thing from the command line. The sample of run $i$ depends on the seed and $i$ only, so the
pilot campaign is the first runs of the full one and the campaign is extended, not restarted.

Set `HERA_SMALL=1` (what the tests do) for a tiny pilot and campaign.
"""),
    ("code", r"""
%matplotlib inline
import os
import tempfile
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display

from hera_sym.campaigns import montecarlo as mc
from hera_sym.plots import campaign as mc_plots
from hera_sym.campaigns.definition import load_campaign

SMALL = os.environ.get("HERA_SMALL", "").strip() not in ("", "0")
plt.rcParams["figure.dpi"] = 60 if SMALL else 90
campaign = load_campaign()  # the shipped default: the paper's campaign
PILOT = 24 if SMALL else 500
out = Path(tempfile.mkdtemp(prefix="hera-mc-notebook-"))
print(f"{campaign.name}: {campaign.description}")
print(f"shipped sample size {campaign.runs}, seed {campaign.seed}; output folder {out}")


def show(fig):
    display(fig)
    plt.close(fig)


def say(text):
    display(Markdown(text))
"""),
    ("md", r"""
## Pilot campaign and the sample size

The paper chose its 2900 runs from a pilot of 500: the standard sample-size formulas for an
absolute error of ±0.2 % (of $V_S$) on the mean at 95 % confidence,
$n = (z\,s/E)^2$, and for the first percentile within ±0.5 % of probability,
$n = z^2 p(1-p)/E_p^2$. With the paper's $s = 0.0549$ the first gives
$(1.96 \cdot 0.0549 / 0.002)^2 = 2895$, i.e. its 2900.
"""),
    ("code", r"""
t0 = time.perf_counter()
pilot = mc.run_campaign(campaign.with_overrides(runs=PILOT), out)
ss = pilot.statistics["sample_size"]
print(f"pilot: {PILOT} runs in {time.perf_counter() - t0:.1f} s, "
      f"{pilot.statistics['failed']} failed")
for key in ("speed_ratio_min", "speed_ratio_final"):
    s = ss[key]
    print(f"  {key:18} std {s['std']:.4f}: {s['runs_for_mean']} runs for the mean, "
          f"{s['runs_for_percentile']} for P1")
paper = mc.sample_size(1.118 + 0.0549 * np.linspace(-1.7, 1.7, 500) / np.std(
    np.linspace(-1.7, 1.7, 500), ddof=1))
print(f"with the paper's std 0.0549: {paper['runs_for_mean']} runs for the mean")
N = 48 if SMALL else max(ss["required_runs"], campaign.runs)
print(f"required by our pilot: {ss['required_runs']} runs; we run {N}")
"""),
    ("md", r"""
## The campaign

The records of the pilot are kept: `resume=True` runs only the missing indices
(`hera-sym mc --runs N --resume` does the same). Every finished run is one line of
`runs.jsonl`, appended and flushed as it finishes.
"""),
    ("code", r"""
t0 = time.perf_counter()
res = mc.run_campaign(campaign.with_overrides(runs=N), out, resume=True)
st = res.statistics
print(f"{st['runs']} runs ({st['executed']} executed now) in {time.perf_counter() - t0:.1f} s "
      f"on {st['workers']} workers; failed {st['failed']}, not settled {st['unsettled']}, "
      f"below V_S {st['below_stall']}")
ref = st["reference"]
rows = ["| | mean | std | P1 | min | max |", "|---|---|---|---|---|---|"]
for key, label in (("speed_ratio_min", "(V/V_S)_min"), ("speed_ratio_final", "(V/V_S)_final"),
                   ("altitude_ratio_max", "h_max/h_final")):
    s = st[key]
    rows.append(f"| {label} (hera) | {s['mean']:.4f} | {s['std']:.4f} | {s['p1']:.4f} | "
                f"{s['min']:.4f} | {s['max']:.4f} |")
    if key in ref:
        r = ref[key]
        rows.append(f"| {label} (paper) | {r['mean']} | {r['std']} | {r['p1']} | {r['min']} | - |")
say("**Table 3** beside the paper's\n\n" + "\n".join(rows))
for key, unit in (("settling_time_s", "s"), ("fuel_kg", "kg"), ("protection_time_s", "s")):
    s = st[key]
    print(f"{key:18} mean {s['mean']:.1f} {unit}, min {s['min']:.1f}, max {s['max']:.1f}")
"""),
    ("code", r"""
a = res.arrays()
d_min = st["speed_ratio_min"]["mean"] - ref["speed_ratio_min"]["mean"]
d_fin = st["speed_ratio_final"]["mean"] - ref["speed_ratio_final"]["mean"]
gap = float(np.mean(a["speed_ratio_final"] - a["speed_ratio_min"]))
cmd = np.array([r["sample"]["speed_ratio_final"] for r in res.records if not r["error"]])
held = a["speed_ratio_final"] - cmd > 0.01
say(f"What we see: every run stays above $V_S$ (lowest $(V/V_S)_{{min}}$ "
    f"{st['speed_ratio_min']['min']:.3f}, the paper's 1.01). Our mean $(V/V_S)_{{min}}$ is "
    f"{d_min:+.3f} from the paper's and the final ratio {d_fin:+.3f}. The transient minimum "
    f"lies only {gap:.4f} below the final ratio on average and the largest altitude overshoot "
    f"is {100 * (st['altitude_ratio_max']['max'] - 1):.2f} %: our TECS climbs without the "
    "overshoot that, in the paper (Fig. 8a, Fig. 19), makes the controller derate thrust and "
    "trade speed for height, which is what spreads the paper's $(V/V_S)_{min}$ down to "
    f"1.01-1.03. In {100 * held.mean():.0f} % of the runs the final ratio ends more than 0.01 "
    f"above its command: the protection holds the speed above low commands (lowest final "
    f"ratio {a['speed_ratio_final'].min():.3f} for commands down to {cmd.min():.3f}), so the "
    "final ratios pile up at the low end instead of spreading over [1.0, 1.2].")
"""),
    ("md", r"""
## Fig. 17 — probability densities of $(V/V_S)_{min}$ and $(V/V_S)_{final}$
"""),
    ("code", r"""
show(mc_plots.pdf_figure(a, ref))
"""),
    ("md", r"""
## Fig. 18 — progressive mean of $(V/V_S)_{min}$ with its error band

The band is ±0.2 % of $V_S$ around the final mean (the paper's desired band); the shaded
interval is the 95 % confidence interval of the running mean. Below: the running first
percentile, which the paper sees settle after a few hundred runs.
"""),
    ("code", r"""
show(mc_plots.running_mean_figure(a, ref))
rs = mc.running_statistics(a["speed_ratio_min"])
inside = np.abs(rs["mean"] - rs["mean"][-1]) <= mc.MEAN_ERROR
first = int(np.argmax(np.cumprod(inside[::-1])[::-1])) + 1 if inside[-1] else len(inside)
print(f"the running mean stays within ±{mc.MEAN_ERROR} of its final value from run {first} on")
"""),
    ("md", r"""
## Fig. 19 — occurrences over $(V/V_S)_{min}$ and $h_{max}/h_{final}$

Bins below the first percentile of $(V/V_S)_{min}$ are drawn in red.
"""),
    ("code", r"""
show(mc_plots.histogram_figure(a))
r = np.corrcoef(a["speed_ratio_min"], a["altitude_ratio_max"])[0, 1] if np.ptp(
    a["altitude_ratio_max"]) > 0 else float("nan")
print(f"correlation of (V/V_S)_min with h_max/h_final: {r:.3f} (the paper: lower minima with "
      "larger overshoots, i.e. negative)")
"""),
]

if __name__ == "__main__":
    write(CELLS, OUT)
