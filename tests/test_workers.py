"""Worker processes end with the command that started them (issue: a ``kill -9`` of the
parent left the pool workers, the forkserver and the resource tracker idle for good)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from processes import HAS_PROC, group, wait_for_children, wait_until_gone

from hera_sym.core.workers import EXIT_PARENT_GONE

pytestmark = pytest.mark.skipif(not HAS_PROC, reason="needs /proc")

# a worker of the process given on its command line; "poll" hides pidfd_open (other systems)
WORKER = textwrap.dedent("""
    import os, sys, time
    if sys.argv[2] == "poll":
        del os.pidfd_open
    from hera_sym.core.workers import start_worker
    start_worker(int(sys.argv[1]))
    print("ready", flush=True)
    time.sleep(600)
""")
# a parent that starts one worker and then waits for its own end
PARENT = textwrap.dedent("""
    import os, subprocess, sys, time
    subprocess.Popen([sys.executable, "-c", sys.argv[1], str(os.getpid()), sys.argv[2]])
    time.sleep(600)
""")


@pytest.mark.parametrize("mode", ["pidfd", "poll"])
def test_a_worker_ends_when_its_parent_is_killed(mode):
    proc = subprocess.Popen([sys.executable, "-c", PARENT, WORKER, mode],
                            stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert proc.stdout.readline().strip() == "ready"  # the worker watches its parent now
        assert len(group(proc.pid)) == 2
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        assert wait_until_gone(proc.pid, 10.0) == []
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()


def test_a_worker_of_a_parent_already_gone_ends_at_once():
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    r = subprocess.run([sys.executable, "-c", WORKER, str(gone.pid), "pidfd"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == EXIT_PARENT_GONE and "ready" not in r.stdout


def _kill_parent_while_workers_run(argv, tmp_path):
    """Start ``hera-sym argv`` in its own process group, wait for its two pool workers,
    kill -9 the parent alone; returns (processes of the group left after 10 s, stderr)."""
    proc = subprocess.Popen([sys.executable, "-m", "hera_sym", *argv], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        # mc starts a forkserver and a resource tracker beside its workers: wait for the
        # workers themselves (the group holds parent + tracker + forkserver + 2 workers)
        wait_for_children(proc.pid, 2, proc)
        while len(group(proc.pid)) < (5 if argv[0] == "mc" else 3):
            assert proc.poll() is None, proc.communicate()[1]
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        left = wait_until_gone(proc.pid, 10.0)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # what is left holds stderr open
        except ProcessLookupError:
            pass
        proc.wait()
    return left, proc.stderr.read()


def test_kill_9_of_mc_leaves_no_worker_forkserver_or_tracker(tmp_path):
    left, err = _kill_parent_while_workers_run(
        ["mc", "--runs", "5000", "--workers", "2", "--out", "out"], tmp_path)
    assert left == [], "processes left behind"
    assert "Traceback" not in err, err


def test_kill_9_of_gains_leaves_no_worker_and_no_traceback(tmp_path):
    left, err = _kill_parent_while_workers_run(
        ["gains", "--jobs", "2", "--out", "g", "--speeds", "70:160:2",
         "--altitudes", "0:8000:500"], tmp_path)
    assert left == [], "processes left behind"
    assert "Traceback" not in err and "BrokenPipe" not in err, err
