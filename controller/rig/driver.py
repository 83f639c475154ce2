r"""The rig file's ``[driver]`` section: which robot driver runs and, for ROS 2, its joints and keys.

``kind = "sim"``: the simulator (``fovcam controller --sim``); no other key.

``kind = "ros2"``: :class:`~controller.hardware.ros2.Ros2Driver` over Zenoh, the robots behind
zenoh-bridge-ros2dds, which maps a ROS topic ``/r1/joint_states`` to the Zenoh key
``r1/joint_states`` (the leading ``/`` dropped; under the bridge's own namespace if it has one).

=============================  ==================================================================
key                            meaning
=============================  ==================================================================
``prefix`` (optional)          Zenoh key prefix put before every key below (the bridge's namespace,
                               ``"lab1"`` → ``lab1/r1/joint_states``); default none
``stale_s`` (optional)         joint states older than this [s] are stale: the robot watchdog stops
                               (default 0.05 = 12.5 ticks at 250 Hz), in (0, 1]
``[driver.drill]`` (R1),       one table per branch:
``[driver.camera]`` (R2)
``….joints``                   the ROS joint names in the order of the branch's q (as many as the
                               branch has joints; distinct)
``….namespace`` (optional)     the branch's ROS namespace; default ``r1`` (drill), ``r2`` (camera)
``….state_key`` (optional)     ``sensor_msgs/msg/JointState`` in; default ``<namespace>/joint_states``
``….command_key`` (optional)   commands out; default ``<namespace>/forward_velocity_controller/commands``
``….command_type`` (optional)  the command message; only ``std_msgs/msg/Float64MultiArray`` (joint
                               velocities [rad/s, m/s], ros2_control's forward command controller)
=============================  ==================================================================

Keys are Zenoh key expressions without wildcards, not under ``fovcam/`` (the bus's own keys) and
not starting or ending with ``/``. Every problem is one line ``<file>: driver.<key>: <what>``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from controller.bus.keys import ROBOT_NAMESPACES, joint_state_key, velocity_command_key
from controller.rig.branch import BranchSpec
from controller.rig.tables import Table

__all__ = ["COMMAND_TYPES", "DRIVER_KINDS", "DEFAULT_STALE_S", "DriverSpec", "Ros2BranchSpec", "check_key", "read_driver"]

DRIVER_KINDS = ("sim", "ros2")
DEFAULT_STALE_S = 0.05
COMMAND_TYPES = ("std_msgs/msg/Float64MultiArray", "std_msgs/Float64MultiArray")  # the same type, two spellings
DEFAULT_NAMESPACES = dict(zip(("drill", "camera"), ROBOT_NAMESPACES, strict=True))
_CHUNK = re.compile(r"^[A-Za-z0-9_.~+-]+$")  # one key chunk: no wildcard (*, $), no ?, #, [ or @


@dataclass(frozen=True)
class Ros2BranchSpec:
    """One branch's ROS 2 wiring: ``joints`` (names in the order of q), the full Zenoh keys of its
    JointState (in) and Float64MultiArray velocity commands (out)."""

    key: str  # "drill" | "camera"
    name: str  # the driver's branch name: the namespace ("r1")
    joints: tuple[str, ...]
    state_key: str
    command_key: str


@dataclass(frozen=True)
class DriverSpec:
    """``[driver]``: ``kind``; for ``ros2`` the two branches (R1, R2) and ``stale_s`` [s]."""

    kind: str
    branches: tuple[Ros2BranchSpec, ...] = ()
    stale_s: float = DEFAULT_STALE_S

    @property
    def state_keys(self) -> tuple[str, ...]:
        return tuple(b.state_key for b in self.branches)

    @property
    def command_keys(self) -> tuple[str, ...]:
        return tuple(b.command_key for b in self.branches)


def check_key(t: Table, key: str, value: str) -> str:
    """Check a Zenoh key expression written in the rig (or made from its parts): a plain key outside ``fovcam/``."""
    chunks = value.split("/")
    if not value or value.startswith("/") or value.endswith("/") or not all(_CHUNK.match(c) for c in chunks):
        raise t.error(key, f"{value!r} is not a plain Zenoh key (chunks of letters, digits, _ . ~ + -, joined "
                           "by '/'; no wildcards, no leading or trailing '/')")
    if chunks[0] == "fovcam":
        raise t.error(key, f"{value!r} is under fovcam/, the bus's own keys; robot keys must lie outside it")
    return value


def _joints(t: Table, n: int) -> tuple[str, ...]:
    v = t.value("joints")
    if not isinstance(v, list) or not all(isinstance(e, str) and e for e in v):
        raise t.error("joints", "expected an array of joint names (non-empty strings)")
    if len(v) != n:
        raise t.error("joints", f"has {len(v)} names, the branch has {n} joints")
    dup = sorted({e for e in v if v.count(e) > 1})
    if dup:
        raise t.error("joints", f"names {dup} more than once")
    return tuple(v)


def _branch(t: Table, spec: BranchSpec, prefix: str) -> Ros2BranchSpec:
    joints = _joints(t, spec.n)
    ns = t.string("namespace", optional=True, default=DEFAULT_NAMESPACES[spec.key])
    check_key(t, "namespace", ns)
    ctype = t.string("command_type", optional=True, default=COMMAND_TYPES[0])
    if ctype not in COMMAND_TYPES:
        raise t.error("command_type", f"{ctype!r} is not supported (yet); only {COMMAND_TYPES[0]!r}: joint "
                                      "velocities for a forward velocity controller")
    keys = {}
    for k, default in (("state_key", joint_state_key(ns)), ("command_key", velocity_command_key(ns))):
        v = t.string(k, optional=True, default=default)
        keys[k] = check_key(t, k, f"{prefix}/{v}" if prefix else v)
    if keys["state_key"] == keys["command_key"]:
        raise t.error("command_key", f"= state_key {keys['state_key']!r}: commands and states need their own keys")
    t.done()
    return Ros2BranchSpec(spec.key, ns, joints, keys["state_key"], keys["command_key"])


def read_driver(t: Table, branches: tuple[BranchSpec, BranchSpec]) -> DriverSpec:
    """Read ``[driver]`` (table ``t``) for the rig's two branches (R1, R2); RigFileError on a problem."""
    kind = t.choice("kind", DRIVER_KINDS, "driver kind")
    if kind == "sim":
        t.done()
        return DriverSpec("sim")
    prefix = t.string("prefix", optional=True, default="")
    if prefix:
        check_key(t, "prefix", prefix)
    stale = t.number("stale_s", optional=True, default=DEFAULT_STALE_S, positive=True)
    if stale > 1.0:
        raise t.error("stale_s", f"= {stale!r} s: at most 1 s (the watchdog must stop the robot promptly)")
    out = tuple(_branch(t.table(spec.key), spec, prefix) for spec in branches)
    keys = [k for b in out for k in (b.state_key, b.command_key)]
    if len(set(keys)) != len(keys):
        raise t.error(None, f"the branches share a key ({', '.join(sorted({k for k in keys if keys.count(k) > 1}))})")
    t.done()
    return DriverSpec(kind, out, stale)
