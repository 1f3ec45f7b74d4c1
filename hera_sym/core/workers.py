"""Worker processes that end with the command that started them.

A pool worker blocks on its task pipe, and it holds the pipe's write end itself (the
``multiprocessing`` queues are inherited or passed to every worker whole), so it never sees an
end of file when the parent dies: after ``kill -9`` of a command, its workers, and the
forkserver and resource tracker that wait for them, would idle for good. Every worker process
therefore calls :func:`start_worker` first: a daemon thread waits on the parent's process
descriptor (``pidfd_open``; a poll of the process id where there is none) and ends the worker
as soon as the parent is gone, whatever signal ended it. Once the workers are gone, the
forkserver and the resource tracker see their last pipe close and exit on their own.

A worker that writes a result to a parent already dead dies of SIGPIPE, quietly, instead of
printing a ``BrokenPipeError`` traceback (Python ignores SIGPIPE by default).
"""

from __future__ import annotations

import os
import select
import signal
import threading
import time

EXIT_PARENT_GONE = 75  # a worker's exit status when its parent died (EX_TEMPFAIL)
POLL_S = 0.25  # the poll interval where the system has no process descriptors [s]


def process_exists(pid):
    """True while a process ``pid`` exists (also one of another user: the id may have been
    taken again, so a caller that must not act on a live process treats it as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def exit_with(pid):
    """End this process (``os._exit``) as soon as process ``pid`` has exited; returns the
    watching thread (a daemon). A ``pid`` already gone ends the process at once."""
    fd = None
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        os._exit(EXIT_PARENT_GONE)
    except (AttributeError, OSError):  # no pidfd on this system: poll
        if not process_exists(pid):
            os._exit(EXIT_PARENT_GONE)

    def watch():
        if fd is not None:  # poll, not select: a descriptor may be numbered above 1023
            poller = select.poll()
            poller.register(fd, select.POLLIN)
            while not poller.poll():
                pass
        else:
            while process_exists(pid):
                time.sleep(POLL_S)
        os._exit(EXIT_PARENT_GONE)

    t = threading.Thread(target=watch, name="hera-parent-watch", daemon=True)
    t.start()
    return t


def start_worker(parent_pid):
    """What every pool worker does first: Ctrl-C is the parent's business (SIGINT ignored),
    SIGPIPE ends the worker quietly, and the worker ends with ``parent_pid`` (the command's
    process, which need not be the worker's parent: a forkserver forks the workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    exit_with(parent_pid)
