"""ROS 2 robot driver over Zenoh, using zenoh-bridge-ros2dds key conventions.

The bridge maps a ROS topic ``/<ns>/<name>`` to the Zenoh key ``<ns>/<name>`` (leading ``/``
dropped, optionally under the bridge's ``--namespace``) with CDR payloads. Per branch (R1 drill,
R2 camera) this driver subscribes ``sensor_msgs/msg/JointState`` on ``<branch>/joint_states`` and
publishes ``std_msgs/msg/Float64MultiArray`` joint velocities [rad/s or m/s] on
``<branch>/forward_velocity_controller/commands`` (ros2_control's forward command controller).

The subscriber's callback only notes the arrival time and keeps the newest sample of each branch
(no decoding: it holds the GIL for microseconds, so under load it does not lag behind the robot);
:meth:`Ros2Driver.read`, on the loop thread, decodes only the newest message. A state's age is
counted from its arrival.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

import numpy as np
import zenoh

from controller.bus.keys import ROBOT_NAMESPACES, joint_state_key, velocity_command_key
from controller.hardware.cdr import CdrError, Float64MultiArrayMsg, JointStateMsg
from controller.hardware.interface import DriverError, JointState

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Branch:
    """One robot: its joint names (in the order of q) and its two keys."""

    name: str
    joints: tuple[str, ...]
    state_key: str
    command_key: str


def default_branches(prefix: str = "") -> list[Branch]:
    """R1 (``r1``, joints ``r1_joint1..8``) and R2 (``r2``, ``r2_joint1..8``) under ``prefix``."""
    return [Branch(b, tuple(f"{b}_joint{i}" for i in range(1, 9)), joint_state_key(f"{prefix}{b}"),
                   velocity_command_key(f"{prefix}{b}")) for b in ROBOT_NAMESPACES]


class Ros2Driver:
    """``read`` raises :class:`DriverError` until every branch has a joint state younger than ``stale_s`` [s]."""

    def __init__(self, session: zenoh.Session, branches: list[Branch] | None = None, stale_s: float = 0.1):
        self.branches = branches or default_branches()
        self.stale_s = stale_s
        self.n = sum(len(b.joints) for b in self.branches)
        self._latest: dict[str, tuple[float, JointStateMsg]] = {}
        self._lock = threading.Lock()
        self.decode_errors = 0
        self._raw: dict[str, tuple[float, zenoh.Sample]] = {}  # branch -> (arrival [s], newest sample)
        self._seen: dict[str, tuple[float, zenoh.Sample]] = {}
        self._subs = [session.declare_subscriber(b.state_key, self._on_state(b)) for b in self.branches]
        self._pubs = [session.declare_publisher(b.command_key, encoding=zenoh.Encoding.APPLICATION_CDR,
                                                congestion_control=zenoh.CongestionControl.BLOCK,
                                                priority=zenoh.Priority.REAL_TIME, express=True)
                      for b in self.branches]

    def _on_state(self, branch: Branch):
        def cb(sample: zenoh.Sample) -> None:
            self._raw[branch.name] = (time.monotonic(), sample)  # one dict store: atomic under the GIL
        return cb

    def _poll(self) -> None:
        """Decode the newest JointState of each branch that arrived since the last poll."""
        for b in self.branches:
            item = self._raw.get(b.name)
            if item is None or item is self._seen.get(b.name):
                continue
            self._seen[b.name] = item
            t_rx, sample = item
            try:
                msg = JointStateMsg.decode(sample.payload.to_bytes())
            except (CdrError, UnicodeDecodeError) as e:
                self.decode_errors += 1
                log.warning("bad JointState on %s: %s", b.state_key, e)
                continue
            with self._lock:
                self._latest[b.name] = (t_rx, msg)

    def latest_messages(self) -> dict[str, JointStateMsg]:
        """The newest JointState of each branch that has sent one (branch name → message), any age."""
        self._poll()
        with self._lock:
            return {b: m for b, (_, m) in self._latest.items()}

    def _order(self, branch: Branch, msg: JointStateMsg, arr: np.ndarray, what: str) -> np.ndarray:
        n = len(branch.joints)
        if msg.name:
            idx = {s: i for i, s in enumerate(msg.name)}
            missing = [j for j in branch.joints if j not in idx]
            if missing:
                raise DriverError(f"{branch.state_key}: joints {missing} missing from JointState.name")
            if arr.size == 0 and what == "velocity":
                return np.zeros(n)
            return arr[[idx[j] for j in branch.joints]]
        if arr.size == 0 and what == "velocity":
            return np.zeros(n)
        if arr.size != n:
            raise DriverError(f"{branch.state_key}: {what} has {arr.size} values, expected {n}")
        return arr

    def read(self) -> JointState:
        self._poll()
        now = time.monotonic()
        qs, vs, stamps = [], [], []
        with self._lock:
            latest = dict(self._latest)
        for b in self.branches:
            if b.name not in latest:
                raise DriverError(f"no JointState received on {b.state_key}")
            t_rx, msg = latest[b.name]
            if now - t_rx > self.stale_s:
                raise DriverError(f"JointState on {b.state_key} is {now - t_rx:.3f} s old (limit {self.stale_s} s)")
            qs.append(self._order(b, msg, msg.position, "position"))
            vs.append(self._order(b, msg, msg.velocity, "velocity"))
            stamps.append(msg.stamp)
        return JointState(max(stamps), np.concatenate(qs), np.concatenate(vs))

    def command(self, q_dot: np.ndarray) -> None:
        q_dot = np.asarray(q_dot, float)
        if q_dot.shape != (self.n,) or not np.all(np.isfinite(q_dot)):
            raise ValueError(f"q_dot must be a finite ({self.n},) array")
        i = 0
        for b, pub in zip(self.branches, self._pubs, strict=True):
            k = len(b.joints)
            pub.put(Float64MultiArrayMsg(q_dot[i:i + k]).encode())
            i += k

    def close(self) -> None:
        try:
            self.command(np.zeros(self.n))
        except Exception:
            log.exception("could not send zero velocity on close")
        for h in [*self._subs, *self._pubs]:
            h.undeclare()
