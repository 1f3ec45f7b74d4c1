"""Processes seen through /proc (Linux), for the tests that stop commands and check what they
leave behind: a process's children, the live members of a process group, and compilers that never
end (whether a compiler's child, gcc's cc1, outlives the build that started it)."""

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


def endless_compiler(folder):
    """``(command, pid file)``: a C compiler that never ends, a driver (sh) whose child (a
    cc1: sleep) writes its process id into the pid file once it runs."""
    cc, pidfile = folder / "endless-cc", folder / "cc1.pid"
    cc.write_text(f"#!/bin/sh\nsleep 300 &\necho $! > {pidfile}.tmp && mv {pidfile}.tmp "
                  f"{pidfile}\nwait\n")
    cc.chmod(0o755)
    return cc, pidfile


def runs(pid):
    """Whether the process ``pid`` runs (a zombie, ended but not yet reaped, does not)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def ends_soon(pid, within=5.0):
    """Whether the process ``pid`` has ended within ``within`` seconds."""
    deadline = time.monotonic() + within
    while runs(pid) and time.monotonic() < deadline:
        time.sleep(0.02)
    return not runs(pid)


def kill_when_compiling(proc, pidfile, timeout_s=120.0):
    """SIGKILL the process ``proc`` once the endless compiler's child it started has written
    its pid into ``pidfile`` (the compile is under way: no race), and reap it; fails when
    ``proc`` ended first or the time ran out."""
    deadline = time.monotonic() + timeout_s
    while not pidfile.exists():
        assert proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() < deadline, "the compiler never started"
        time.sleep(0.02)
    proc.kill()
    proc.wait()
