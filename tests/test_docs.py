"""The README is the short front door and the documentation site holds the rest: the README's
length and first commands, its example running as it says, its figure byte-reproducible,
nothing of the long README lost on the way to the site, and the paper page's numbers being
the guarded pages' numbers. (``make docs`` builds the site with warnings as errors, which runs
every page's examples; CI runs it.)"""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from readme import DOCS, README, ROOT, doc_pages, flat

LONG_README = "022849537da0be1dcf476388a086f14734bbcac3"  # the last commit of the long README
# sentences of the long README that the move rewrote (old -> new), the rest moved verbatim
REWRITTEN = {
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
committed 10 × 9 gain grid and 40 campaign runs, the closed loops compiled by a first run): 4.13
designs per minute in one process, 7.50 on the local pool of two workers (1.82×) and 6.86 on a
two-worker Dask `LocalCluster` (1.66×). A design takes 14.7 s (median, on the pool): its
envelope and gain tables 11.7 s (the gain grid's pitch design and checks; each design's pitch
optimizer starts from the dataset's own gains, which halves its evaluations: 11.2 s instead of
13.0 s for one design's tables in one process), the optimal mission 2.4 s, the campaign 0.4 s,
the TECS-flown mission 0.07 s, the envelope 0.02 s, and the closed loop's build 0.15 s once
compiled (2–3.5 s the first time, then cached by content); each design runs on one BLAS
thread (two designs side by side on two cores; the shipped twelve-design study took 110 s
before, 91 s after, with the same figures to the last bit). The same designs with another
hydrogen share find their tables by their key (5 ms) and run at 33.9 designs per minute (4.5×).""",
    # re-measured once the compiled closed loop evaluated its tables with its own C kernels
    "stay within 0.005 m of altitude and 0.0003 m/s of speed":
        "stay within 0.002 m of altitude and 0.0002 m/s of speed",
    # re-measured after the executors were shared with the design studies
    """Monte Carlo (`bench_mc`): the shipped 2900 runs take 15.8 s on two workers (14.3 s in an
earlier run; target 20 s); a run takes 8.7 ms in process and 10.3 ms inside a pool worker.""":
    """Monte Carlo (`bench_mc`): the shipped 2900 runs took 15.8 s on two workers in an earlier
session (14.3 s in another; target 20 s); on 2026-12-18, after the executors were factored out
for the design studies (`hera_sym/campaigns/execution.py`), 21.1 and 21.1 s, against 22.7 and
19.0 s for the code before that change in the same run, interleaved (600 runs: median 6.04 s
against 5.86 s over six runs each): no change beyond this machine's spread, which that day put
the target out of reach (20.1 s in `bench_mc`'s own run, where a run took 12.5 ms in process
and 15.2 ms inside a pool worker; 8.7 and 10.3 ms in the earlier session).""",
    """2-worker pool (14.3 s in an earlier run; target 20 s).""":
    """2-worker pool (14.3 s in an earlier run; target 20 s; 21.1 s on a busier day, the code
before the executors were shared with the design studies 19.0–22.7 s in the same run:
Benchmarks).""",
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


def test_the_readme_figure_is_byte_reproducible(tmp_path):
    sys.path.insert(0, str(DOCS))
    try:
        import readme_figure
    finally:
        sys.path.remove(str(DOCS))
    made = readme_figure.draw(tmp_path / "figure.png")
    assert made.read_bytes() == readme_figure.OUT.read_bytes(), \
        "docs/_static/mission_envelope.png is stale: run docs/readme_figure.py"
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
