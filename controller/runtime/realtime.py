"""Real-time priority for a loop thread: SCHED_FIFO while it runs (:func:`enter_realtime`,
:func:`leave_realtime`). Used by the control loop, the twin and the loop bench."""

from __future__ import annotations

import logging
import os

log = logging.getLogger(__name__)

__all__ = ["enter_realtime", "leave_realtime"]


def enter_realtime(prio: int = 50) -> bool:
    """SCHED_FIFO for the calling thread at ``prio`` (1 to 99; 0 disables); True if granted.

    Needs root or CAP_SYS_NICE / ``LimitRTPRIO`` (the systemd unit sets it); without it the thread
    stays at normal priority and the log says so.
    """
    if prio <= 0 or not hasattr(os, "sched_setscheduler"):
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))  # this thread only (Linux)
    except (OSError, ValueError) as e:
        log.info("loop thread at normal priority (SCHED_FIFO %d refused: %s)", prio, e)
        return False
    log.info("loop thread at SCHED_FIFO priority %d", prio)
    return True


def leave_realtime() -> None:
    """Back to SCHED_OTHER for the calling thread."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pass
