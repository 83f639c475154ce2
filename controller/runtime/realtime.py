"""Real-time priority for a loop thread: SCHED_FIFO while it runs, and the start-up objects out of the
garbage collector's view (:func:`enter_realtime`, :func:`leave_realtime`). Used by the control loop, the
twin and the loop bench."""

from __future__ import annotations

import gc
import logging
import os

log = logging.getLogger(__name__)

__all__ = ["enter_realtime", "leave_realtime"]


def enter_realtime(prio: int = 50, freeze_gc: bool = False) -> bool:
    """SCHED_FIFO for the calling thread at ``prio`` (1 to 99; 0 disables); True if granted.

    Needs root or CAP_SYS_NICE / ``LimitRTPRIO`` (the systemd unit sets it); without it the thread
    stays at normal priority and the log says so. ``freeze_gc``: first ``gc.freeze()``, which moves
    everything allocated at start-up (torch, numba, the model) to the permanent generation, so a full
    collection cannot stall a tick for tens of ms (O(1): no collection first, which would delay the
    first tick by up to ~0.1 s).
    """
    if freeze_gc:
        gc.freeze()
    if prio <= 0 or not hasattr(os, "sched_setscheduler"):
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))  # this thread only (Linux)
    except (OSError, ValueError) as e:
        log.info("loop thread at normal priority (SCHED_FIFO %d refused: %s)", prio, e)
        return False
    log.info("loop thread at SCHED_FIFO priority %d", prio)
    return True


def leave_realtime(granted: bool = True, unfreeze_gc: bool = False) -> None:
    """Back to SCHED_OTHER for the calling thread when ``granted`` (what :func:`enter_realtime` returned);
    ``unfreeze_gc``: undo its ``freeze_gc``."""
    if unfreeze_gc:
        gc.unfreeze()
    if not granted:
        return
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pass
