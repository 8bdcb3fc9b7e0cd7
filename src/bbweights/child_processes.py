"""Forked child processes that end with the process that forked them, however it ends.

The column workers of the solvers (:mod:`bbweights.solvers.parallel`, the
coupled solver's groups) and TetGen's child (:mod:`bbweights.domain.tetgen_call`)
call :func:`die_with_parent` first thing, so that killing ``bbw`` (``kill``,
``kill -9``, a closed terminal) never leaves them running.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time

# How often (seconds) a worker's watcher thread looks whether its parent still lives (where the kernel
# cannot be asked to end the worker with its parent).
PARENT_POLL_SECONDS = 0.5

PR_SET_PDEATHSIG = 1  # linux/prctl.h

_USE_PDEATHSIG = sys.platform.startswith("linux")  # tests turn it off to exercise the watcher alone


def die_with_parent(parent: int) -> None:
    """Make this forked process end as soon as process ``parent`` (the one that forked it) ends.

    Call it first thing in a worker, with the parent's ``os.getpid()`` taken
    before the fork. On Linux the kernel is asked to SIGKILL this process
    when the parent's forking thread exits (``prctl(PR_SET_PDEATHSIG)``),
    which covers ``kill -9`` of the parent; everywhere a daemon thread also
    checks every ``PARENT_POLL_SECONDS`` that ``os.getppid()`` is still
    ``parent`` (an orphan is adopted by another process) and ends the process
    with ``os._exit`` otherwise, even while its main thread is blocked
    writing to a pipe nobody reads. A parent already gone ends it at once.
    """
    if _USE_PDEATHSIG:
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: the watcher alone
            pass
    if os.getppid() != parent:  # the parent ended before the request took effect
        os._exit(1)

    def watch():
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_SECONDS)
        os._exit(1)

    threading.Thread(target=watch, name="bbweights-parent-watch", daemon=True).start()
