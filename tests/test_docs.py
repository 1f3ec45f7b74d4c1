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


def _sentences(text):
    """The claims of a Markdown text: its prose and code lines (headings aside), flattened
    and cut at sentence ends."""
    body = "\n".join(line for line in text.splitlines() if not line.startswith("#"))
    return [s.strip() for s in re.split(r"(?<=[.;:])\s+", flat(body)) if len(s.strip()) > 3]


def test_nothing_of_the_long_readme_is_lost():
    """Every sentence of the README before the move is on a page of the site (or the new
    README), verbatim, but for the rewrites listed in REWRITTEN and the renamed ``make
    blocks`` (which was ``make readme``)."""
    try:
        old = subprocess.run(["git", "show", f"{LONG_README}:README.md"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as err:
        pytest.fail(f"the long README's commit {LONG_README} is not in this clone ({err})")
    for before, after in REWRITTEN.items():
        old = old.replace(before, after)
    old = old.replace("make readme", "make blocks")
    now = " ".join(flat(p.read_text(encoding="utf-8")) for p in doc_pages())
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
            if num not in numbers:
                missing.append((row.split("|")[1].strip(), num))
    assert missing == []
