"""A Rich progress bar on stderr for the commands that run many tasks (``hera-sym mc``,
``hera-sym study``)."""

from __future__ import annotations

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


def progress_bar(label, unit, total):
    """Start a progress bar ``label [bar] done/total unit``; returns ``(update(done, total),
    stop())``."""
    bar = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TextColumn(unit),
                   TimeElapsedColumn(), TimeRemainingColumn(), console=Console(stderr=True),
                   transient=False)
    task = bar.add_task(unit, total=total)
    bar.start()

    def update(done, total):
        bar.update(task, completed=done, total=total)

    return update, bar.stop
