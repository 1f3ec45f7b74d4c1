"""The README as the tests read it: the figures it quotes are checked against the measured
ones at the digits it quotes them with (whitespace and line breaks ignored)."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def _flat(text):
    return re.sub(r"\s+", " ", text).strip()


def assert_quoted(fragment):
    """Fail unless the README says ``fragment`` (a sentence piece holding measured figures)."""
    assert _flat(fragment) in _flat(README.read_text(encoding="utf-8")), (
        f"the README no longer says: {fragment!r} (re-measure and update the README)")
