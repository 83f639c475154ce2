"""The robot watchdog: what the loop does when the driver has no fresh joint state.

A driver's ``read()`` raises :class:`~controller.hardware.interface.DriverError` when its joint
state is missing or stale (:class:`~controller.hardware.ros2.Ros2Driver`: older than ``stale_s``,
0.05 s by default; the simulator never does). The rule, per *episode* (from the first failed read
to the next good one):

- every tick of the episode commands zero velocity (the loop does, at once, on the failed tick);
- once the watchdog is *armed* (after the first good read, so that it does not fire while a robot
  comes up), the episode's first tick emits one ``fault`` event ``driver``, stops the motion
  (``stopped``: a running trajectory does not resume by itself) and latches the e-stop, so that
  start, resume and teleop are refused until the operator's ``estop_reset``; that reset is itself
  refused while the episode lasts (states still stale);
- before it is armed, the episode emits one ``warning`` ``driver`` (no joint state yet) and nothing
  is latched;
- the first good read after an episode emits one ``info`` ``driver_recovered`` with its length.

Times are seconds on ``time.monotonic()``.
"""

from __future__ import annotations

from dataclasses import dataclass

from controller.runtime.safety import SupervisorEvent

__all__ = ["RobotWatchdog"]


@dataclass
class RobotWatchdog:
    """Counts ``episodes`` (armed ones) and knows whether one is going on (:attr:`down`)."""

    armed: bool = False
    episodes: int = 0
    lost_since: float | None = None
    _latched: bool = False

    @property
    def down(self) -> bool:
        """An episode is going on: the last read failed."""
        return self.lost_since is not None

    def lost(self, now: float, error: Exception) -> tuple[SupervisorEvent | None, bool]:
        """A failed read at ``now``: ``(event, latch)``; ``latch`` True on the first tick of an armed
        episode (the loop then stops the motion and latches the e-stop)."""
        if self.lost_since is not None:
            return None, False
        self.lost_since = now
        if not self.armed:
            return SupervisorEvent("warning", "driver", f"no joint state yet: {error}: zero velocity"), False
        self.episodes += 1
        self._latched = True
        return SupervisorEvent("fault", "driver", f"joint states lost ({error}): zero velocity, motion stopped, "
                                                  "e-stop latched until estop_reset"), True

    def good(self, now: float) -> SupervisorEvent | None:
        """A good read at ``now``: arms the watchdog; an ``info`` event if it ends an episode."""
        self.armed = True
        if self.lost_since is None:
            return None
        since, latched, self.lost_since, self._latched = self.lost_since, self._latched, None, False
        what = "; the e-stop stays latched: estop_reset to move again" if latched else ""
        return SupervisorEvent("info", "driver_recovered", f"joint states back after {now - since:.3f} s{what}")
