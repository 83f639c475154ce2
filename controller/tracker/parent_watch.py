"""A child process that ends when the process that started it is gone, even by SIGKILL.

The renderer and tracker children (``multiprocessing`` spawn: the twin's camera, the simulator's
vision child, the camera decoder) block on their request queue; a parent killed without a chance
to send them ``None`` left them running forever. :func:`exit_with_parent`, called first in each
child, starts a daemon thread that compares ``os.getppid()`` with the parent's pid every
:data:`POLL_S` and ends the child (``os._exit(1)``) once they differ (the orphan is re-parented).
Polling, not ``prctl(PR_SET_PDEATHSIG)``: the latter fires when the *thread* that started the child
ends, which need not be the parent's death.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time

POLL_S = 0.5  # how often the child looks for its parent [s]


def exit_with_parent(poll_s: float = POLL_S) -> threading.Thread:
    """In a ``multiprocessing`` child: end this process within ``poll_s`` [s] of its parent's death.

    Call it before :func:`~controller.tracker.process.lower_priority`, so the watching thread keeps the
    normal scheduling class. Returns the (daemon) thread."""
    parent = mp.parent_process()
    pid = parent.pid if parent is not None else os.getppid()

    def watch() -> None:
        while os.getppid() == pid:
            time.sleep(poll_s)
        os._exit(1)

    t = threading.Thread(target=watch, daemon=True, name="exit-with-parent")
    t.start()
    return t
