"""Key expressions of the wire contract, all under ``fovcam/<system>/`` (docs/wire.md).

============== ======================================================= =================
key            payload                                                  rate
============== ======================================================= =================
state          JSON :class:`~controller.bus.messages.State`; attachment tick rate (≥100 Hz)
               = publish time, 8-byte little-endian int64 Unix ns
frames         JSON :class:`~controller.bus.messages.Frames` (3D view)  when new (≤ 30 Hz)
camera/jpeg    JPEG bytes; JSON attachment (seq, t_sim, t_wall, w, h)   when new (≈32 Hz)
tip            JSON :class:`~controller.bus.messages.Tip`               when new
params         JSON :class:`~controller.bus.messages.Params`            10 Hz
events         JSON :class:`~controller.bus.messages.Event` (with seq)  on occurrence
setup          JSON :class:`~controller.bus.messages.Setup`             1 Hz
twin/truth     JSON of ``fovcam twin`` (:mod:`controller.twin.truth`)   ≥ 30 Hz
alive          liveliness token, held while the controller runs         —
cmd/<name>     queryable; request JSON, reply JSON ``Reply``             on request
============== ======================================================= =================
"""

from __future__ import annotations

import re
from dataclasses import dataclass

PREFIX = "fovcam"
DEFAULT_SYSTEM = "sim"
_SYSTEM_RE = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")


def validate_system(system: str) -> str:
    """Return ``system`` if it is a legal single key chunk (letters, digits, ``_``, ``-``)."""
    if not isinstance(system, str) or not _SYSTEM_RE.match(system):
        raise ValueError(f"system name {system!r} must match {_SYSTEM_RE.pattern} (one key chunk, no '/', '*', '$')")
    return system


@dataclass(frozen=True)
class Keys:
    """All key expressions of one system (``fovcam/<system>/...``)."""

    system: str = DEFAULT_SYSTEM

    def __post_init__(self) -> None:
        validate_system(self.system)

    @property
    def base(self) -> str:
        return f"{PREFIX}/{self.system}"

    @property
    def state(self) -> str:
        return f"{self.base}/state"

    @property
    def frames(self) -> str:
        return f"{self.base}/frames"

    @property
    def camera_jpeg(self) -> str:
        return f"{self.base}/camera/jpeg"

    @property
    def tip(self) -> str:
        return f"{self.base}/tip"

    @property
    def params(self) -> str:
        return f"{self.base}/params"

    @property
    def events(self) -> str:
        return f"{self.base}/events"

    @property
    def setup(self) -> str:
        """``fovcam/<system>/setup``: :class:`~controller.bus.messages.Setup`, once a second."""
        return f"{self.base}/setup"

    @property
    def twin_truth(self) -> str:
        """``fovcam/<system>/twin/truth``: the hardware twin's truth (:mod:`controller.twin.truth`), JSON."""
        return f"{self.base}/twin/truth"

    @property
    def alive(self) -> str:
        return f"{self.base}/alive"

    @property
    def cmd_all(self) -> str:
        """The queryable's key expression, ``fovcam/<system>/cmd/**``."""
        return f"{self.base}/cmd/**"

    def cmd(self, name: str) -> str:
        """Key of one command, e.g. ``fovcam/sim/cmd/estop``."""
        validate_system(name)
        return f"{self.base}/cmd/{name}"

    def command_name(self, key: str) -> str:
        """Inverse of :meth:`cmd`: the command name of a query key (raises ``ValueError``)."""
        prefix = f"{self.base}/cmd/"
        key = str(key)
        if not key.startswith(prefix) or "/" in key[len(prefix):] or len(key) == len(prefix):
            raise ValueError(f"key {key!r} is not a command key under {prefix}")
        return key[len(prefix):]


ALL_SYSTEMS_ALIVE = f"{PREFIX}/*/alive"

# The robots' own keys, outside fovcam/: ROS 2 topics as zenoh-bridge-ros2dds maps them (``/r1/joint_states``
# -> ``r1/joint_states``), one namespace per branch (R1 drill, R2 camera) by default.
ROBOT_NAMESPACES = ("r1", "r2")


def joint_state_key(namespace: str) -> str:
    """``<namespace>/joint_states``: the robot's ``sensor_msgs/msg/JointState`` (CDR)."""
    return f"{namespace}/joint_states"


def velocity_command_key(namespace: str) -> str:
    """``<namespace>/forward_velocity_controller/commands``: joint velocities,
    ``std_msgs/msg/Float64MultiArray`` (CDR), for ros2_control's forward command controller."""
    return f"{namespace}/forward_velocity_controller/commands"


# The microscope camera's topic (``/camera/image_raw/compressed``, image_transport's compressed
# ``sensor_msgs/msg/CompressedImage``; the raw ``sensor_msgs/msg/Image`` is ``camera/image_raw``).
CAMERA_IMAGE_KEY = "camera/image_raw/compressed"
CAMERA_RAW_IMAGE_KEY = "camera/image_raw"
