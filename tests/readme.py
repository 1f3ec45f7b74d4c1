"""The README and the documentation pages as the tests read them: the figures they quote are
checked against the measured ones at the digits they quote them with (whitespace and line
breaks ignored), and the generated blocks are found in the page that holds them."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"


def doc_pages():
    """The README and every Markdown page of the documentation (the build folder aside)."""
    pages = sorted(p for p in DOCS.rglob("*.md") if "_build" not in p.parts
                   and "_generated" not in p.parts)
    return [README, *pages]


def flat(text):
    return re.sub(r"\s+", " ", text).strip()


def doc_text():
    """The README and the documentation pages, flattened into one text."""
    return " ".join(flat(p.read_text(encoding="utf-8")) for p in doc_pages())


def assert_quoted(fragment):
    """Fail unless the README or a documentation page says ``fragment`` (a sentence piece
    holding measured figures)."""
    assert flat(fragment) in doc_text(), (
        f"the documentation no longer says: {fragment!r} (re-measure and update it)")


def page_with(marker):
    """The one page (README or documentation) holding ``marker``."""
    found = [p for p in doc_pages() if marker in p.read_text(encoding="utf-8")]
    assert len(found) == 1, f"{marker!r} is in {len(found)} pages, expected one"
    return found[0]
