"""Zenoh wire contract of the controller: key expressions, message schemas, session helpers.

Light by design: importing ``controller.bus`` never imports torch or proxsuite, so the console
server can depend on it. ``controller.bus.session`` imports ``zenoh``; ``keys``, ``fields`` and
``messages`` import only the standard library, numpy and orjson.
"""

from controller.bus.fields import ValidationError
from controller.bus.keys import Keys
from controller.bus.messages import SCHEMA_VERSION, Event, Frames, Params, Reply, State, Tip

__all__ = ["SCHEMA_VERSION", "Event", "Frames", "Keys", "Params", "Reply", "State", "Tip", "ValidationError"]
