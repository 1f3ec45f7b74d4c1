"""Processes seen through /proc (Linux): a process's children and the live members of a
process group, for the tests that stop commands and check what they leave behind."""

from __future__ import annotations

import time
from pathlib import Path

HAS_PROC = Path("/proc/self/stat").exists()


def _stats():
    """Yield ``(pid, state, ppid, pgrp)`` of every process."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # ended meanwhile
            continue
        yield int(stat.parent.name), fields[0], int(fields[1]), int(fields[2])


def children(pid):
    """The live child processes of ``pid``."""
    return [p for p, state, ppid, _ in _stats() if ppid == pid and state != "Z"]


def group(pgid):
    """The live (not zombie) processes of process group ``pgid``."""
    return [p for p, state, _, pgrp in _stats() if pgrp == pgid and state != "Z"]


def wait_until_gone(pgid, timeout_s):
    """Wait until process group ``pgid`` has no live process; returns those left after
    ``timeout_s`` [s] ([] when all ended)."""
    deadline = time.monotonic() + timeout_s
    while (left := group(pgid)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left


def wait_for_children(pid, n, proc, timeout_s=120.0):
    """Wait until ``pid`` has at least ``n`` live children (its pool is up); fails when the
    process ``proc`` ended first or the time ran out."""
    deadline = time.monotonic() + timeout_s
    while len(children(pid)) < n:
        assert proc.poll() is None, f"ended early: {proc.communicate()[1]}"
        assert time.monotonic() < deadline, "the worker pool never started"
        time.sleep(0.05)
