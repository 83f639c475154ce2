"""Versioned JSON schemas of the bus (controller <-> console).

Every payload is a JSON object carrying ``schema`` (e.g. ``"fovcam.state"``) and ``version``
(an int, :data:`SCHEMA_VERSION`). ``from_json`` is strict: unknown schema or version, missing or
mistyped fields, wrong array lengths and non-finite numbers raise :class:`ValidationError`
naming the field. Units: SI (m, s, rad) unless a field name says ``_deg``; times ``t`` are
controller (simulation) seconds, ``t_wall`` Unix seconds. Arrays travel as JSON lists.
"""

from __future__ import annotations

import json
import math
from dataclasses import MISSING, asdict, dataclass, field, fields
from functools import partial
from typing import Any, ClassVar

import orjson

from controller.bus.fields import (
    ValidationError,
    boolean,
    finite_matrix,
    finite_number,
    finite_vector,
    integer,
    json_object,
    matrix,
    number,
    number_map,
    string,
    vector,
)

SCHEMA_VERSION = 1
N_JOINTS = 16
N_PARAMS = 88
MOTION_STATES = ("idle", "loaded", "running", "paused", "teleop", "done", "stopped")
MODES = ("kinematic", "adaptive")
EVENT_LEVELS = ("debug", "info", "warning", "error", "fault")


# ---------------------------------------------------------------- field validators
def parse_object(payload: bytes | str | dict, schema: str, version: int = SCHEMA_VERSION) -> dict:
    """Decode a JSON object and check its ``schema`` and ``version`` envelope."""
    if isinstance(payload, dict):
        d = payload
    else:
        try:
            d = json.loads(payload)
        except (ValueError, UnicodeDecodeError) as e:
            raise ValidationError("payload", f"not valid JSON ({e})") from None
        except RecursionError:
            raise ValidationError("payload", "JSON nested too deeply") from None
    if not isinstance(d, dict):
        raise ValidationError("payload", f"must be a JSON object, got {type(d).__name__}")
    if d.get("schema") != schema:
        raise ValidationError("schema", f"expected {schema!r}, got {d.get('schema')!r}")
    v = d.get("version")
    if type(v) is not int or v != version:
        raise ValidationError("version", f"expected {version}, got {v!r}")
    return d


N_FRAMES = 20  # per model: R1 base, R1 frames after joints 1..8, R1 effector (drill tip), same for R2
FRAMES_HZ = 30.0  # most frame-pose messages per second of controller time (the 3D view refreshes at 30 Hz)


# ---------------------------------------------------------------- field specs
def wire(check, *, default: Any = MISSING, unit: str = "", metric: bool = False, **limits):
    """A message field declared once: ``check(d, name, **limits)`` validates it when decoding (one of
    the validators above), ``unit`` documents it (docs, the server's OpenAPI), ``metric`` marks a
    :class:`State` field the loop copies from the core's metric of the same name (see
    :meth:`State.from_metrics`)."""
    return field(default=default, metadata={"check": partial(check, **limits), "unit": unit, "metric": metric})


def _coercer(f):
    """The metric -> wire conversion of one field, from its validator: non-finite values become None."""
    check, kw = f.metadata["check"].func, f.metadata["check"].keywords
    if check is vector:
        return partial(finite_vector, n=kw["n"])
    if check is matrix:
        return partial(finite_matrix, rows=kw["rows"], cols=kw["cols"])
    if check is number:
        return finite_number
    if check is boolean:
        return lambda x: None if x is None else bool(x)
    raise TypeError(f"{f.name}: no metric conversion for {check.__name__}")


def _all_finite(x: Any) -> bool:
    """True when every float in a JSON-ready value (dicts, lists, numbers, strings, None) is finite."""
    if isinstance(x, float):
        return math.isfinite(x)
    if isinstance(x, dict):
        return all(_all_finite(v) for v in x.values())
    if isinstance(x, (list, tuple)):
        if x and isinstance(x[0], (list, tuple, dict)):
            return all(_all_finite(v) for v in x)
        try:
            return math.isfinite(sum(x))  # one pass for numeric lists; NaN/inf make the sum non-finite
        except (TypeError, OverflowError):
            return all(_all_finite(v) for v in x)
    return True


def _listify(x: Any) -> Any:
    if hasattr(x, "tolist"):
        return x.tolist()
    return x


class _Message:
    """Base of the bus messages: dataclasses whose fields are declared with :func:`wire`; encoding,
    decoding and validation all follow from those declarations."""

    SCHEMA: ClassVar[str]

    def to_dict(self) -> dict:
        d = {"schema": self.SCHEMA, "version": SCHEMA_VERSION}
        d.update({f.name: _listify(getattr(self, f.name)) for f in fields(self)})  # type: ignore[arg-type]
        return d

    def to_json(self, check: bool = True) -> str:
        """Compact JSON; raises ``ValueError`` on NaN/inf (never put non-finite numbers on the wire).

        ``check=False`` skips the finiteness walk, for a producer that built the message from
        values it already made finite (the loop's telemetry); orjson writes any NaN left as null.
        """
        d = self.to_dict()
        if check and not _all_finite(d):
            raise ValueError(f"{self.SCHEMA}: non-finite number (NaN or inf) in a field")
        return orjson.dumps(d, option=orjson.OPT_SERIALIZE_NUMPY).decode()

    @classmethod
    def from_json(cls, payload: bytes | str | dict):
        return cls._from(parse_object(payload, cls.SCHEMA))

    @classmethod
    def _from(cls, d: dict):
        """Every field through its validator; a missing optional field takes its default when that is not None."""
        checks = cls.__dict__.get("_checks")
        if checks is None:
            checks = [(f.name, f.metadata["check"], None if f.default is MISSING else f.default)
                      for f in fields(cls)]  # type: ignore[arg-type]
            cls._checks = checks
        out = {}
        for name, check, default in checks:
            v = check(d, name)
            out[name] = default if v is None and default is not None else v
        return cls(**out)

    @classmethod
    def units(cls) -> dict[str, str]:
        """Field name -> unit (``""`` when unitless)."""
        return {f.name: f.metadata["unit"] for f in fields(cls)}  # type: ignore[arg-type]


@dataclass
class State(_Message):
    """Controller state at one tick. Positions [m], angles [rad] unless ``_deg``, rates [1/s].

    ``tip_position_true``/``in_fov`` exist only in simulation (None on hardware). ``camera_pose``
    is a unit dual quaternion in vec8 order. ``period_s`` is the measured tick period, ``lateness_p99_s``
    the 99th percentile tick start lateness over the last second; counters are totals since start
    (``commands_rejected``: ``cmd/**`` queries answered ``accepted: false``, malformed ones included).

    Optional console fields (additive, all None when the core does not provide them):
    ``camera_pose_true`` (8,) sim only; ``angle_to_axis_true_deg`` sim only;
    ``measurement_error_deg`` angle between measured and predicted camera→tip lines;
    ``tip_pixel_est`` / ``tip_pixel_true`` (2,) centre-adjusted pixel (u, v) [px] of the tip
    projected with the estimated / true (sim only) model, full-resolution image pixels;
    ``drill_tilt_deg`` the estimated drill axis's angle from its start axis (the rotation teleop's
    tilt limit, :data:`~controller.control.drill_teleop.MAX_DRILL_TILT_DEG`, is on it). The frame
    poses of the 3D view travel apart, in :class:`Frames`.

    Fields marked ``metric`` are the core's metrics of the same name (:meth:`from_metrics`).
    """

    SCHEMA: ClassVar[str] = "fovcam.state"
    t: float = wire(number, unit="s")
    q: list[float] = wire(vector, n=N_JOINTS, unit="rad | m (prismatic)")
    q_dot: list[float] = wire(vector, n=N_JOINTS, unit="rad/s | m/s")
    mode: str = wire(string, default="kinematic", choices=MODES)
    motion: str = wire(string, default="idle", choices=MOTION_STATES)
    estop: bool = wire(boolean, default=False)
    progress: float = wire(number, default=0.0, lo=0.0, hi=1.0, unit="fraction of the trajectory")
    tip_position_est: list[float] | None = wire(vector, default=None, n=3, optional=True, unit="m", metric=True)
    tip_position_true: list[float] | None = wire(vector, default=None, n=3, optional=True, unit="m", metric=True)
    tip_target: list[float] | None = wire(vector, default=None, n=3, optional=True, unit="m")
    camera_pose: list[float] | None = wire(vector, default=None, n=8, optional=True, unit="vec8", metric=True)
    angle_to_axis_deg: float | None = wire(number, default=None, optional=True, unit="deg", metric=True)
    focus_distance_m: float | None = wire(number, default=None, optional=True, unit="m", metric=True)
    in_fov: bool | None = wire(boolean, default=None, optional=True, metric=True)
    fov_ratio_so_far: float | None = wire(number, default=None, optional=True, lo=0.0, hi=1.0, unit="fraction")
    period_s: float = wire(number, default=0.0, lo=0.0, unit="s")
    lateness_p99_s: float = wire(number, default=0.0, unit="s")
    overruns: int = wire(integer, default=0, lo=0, unit="count")
    qp_failures: int = wire(integer, default=0, lo=0, unit="count")
    adaptation_paused: int = wire(integer, default=0, lo=0, unit="count")
    tick: int = wire(integer, default=0, lo=0, unit="count")
    commands_rejected: int = wire(integer, default=0, lo=0, optional=True, unit="count")
    camera_pose_true: list[float] | None = wire(vector, default=None, n=8, optional=True, unit="vec8", metric=True)
    angle_to_axis_true_deg: float | None = wire(number, default=None, optional=True, unit="deg", metric=True)
    measurement_error_deg: float | None = wire(number, default=None, optional=True, unit="deg", metric=True)
    tip_pixel_est: list[float] | None = wire(vector, default=None, n=2, optional=True, unit="px", metric=True)
    tip_pixel_true: list[float] | None = wire(vector, default=None, n=2, optional=True, unit="px", metric=True)
    drill_tilt_deg: float | None = wire(number, default=None, optional=True, unit="deg", metric=True)

    @classmethod
    def metric_fields(cls) -> dict:
        """Name -> conversion to a wire value (None when absent or not finite) of the ``metric`` fields."""
        conv = cls.__dict__.get("_metric_conv")
        if conv is None:
            conv = {f.name: _coercer(f) for f in fields(cls) if f.metadata["metric"]}
            cls._metric_conv = conv
        return conv

    @classmethod
    def from_metrics(cls, metrics: dict) -> dict:
        """The ``metric`` fields' values from a core's metrics dict, finite or None."""
        return {name: conv(metrics.get(name)) for name, conv in cls.metric_fields().items()}


@dataclass
class Frames(_Message):
    """Frame poses for the 3D view, on their own key at ≤ :data:`FRAMES_HZ` (when the core refreshed them).

    ``frames_est`` / ``frames_true`` (20, 8): unit dual quaternions (vec8) in the world frame of R1's
    base, R1's frames after joints 1..8, R1's effector (drill tip), then the same 10 for R2
    (effector = camera frame, optical axis −k), for the estimated and the true (sim only) model;
    ``t`` [s] the controller time of the tick they were computed in.
    """

    SCHEMA: ClassVar[str] = "fovcam.frames"
    t: float = wire(number, unit="s")
    frames_est: list[list[float]] = wire(matrix, rows=N_FRAMES, cols=8, unit="vec8")
    frames_true: list[list[float]] | None = wire(matrix, default=None, rows=N_FRAMES, cols=8, optional=True,
                                                 unit="vec8")


@dataclass
class Tip(_Message):
    """Tracker output: centre-adjusted tip pixel (u, v) [px], confidence in [0, 1], frame time [s]."""

    SCHEMA: ClassVar[str] = "fovcam.tip"
    u: float | None = wire(number, optional=True, unit="px")
    v: float | None = wire(number, optional=True, unit="px")
    confidence: float = wire(number, lo=0.0, hi=1.0)
    visible: bool = wire(boolean)
    frame_t: float = wire(number, unit="s")


@dataclass
class Params(_Message):
    """Estimated parameter vector ``a_hat`` (88 = 2 × 44, docs/wire.md layout) at time ``t`` [s].

    ``error`` (sim only) maps a parameter kind to the norm of its estimation error, in the unit its
    name ends with (``camera_translation_mm``, ``camera_rotation_deg``, ...).
    """

    SCHEMA: ClassVar[str] = "fovcam.params"
    t: float = wire(number, unit="s")
    a_hat: list[float] = wire(vector, n=N_PARAMS, unit="m | rad per parameter")
    error: dict[str, float] | None = wire(number_map, default=None, optional=True, unit="mm | deg (by name)")


@dataclass
class Event(_Message):
    """A fault or mode change. ``seq`` increases by one per event, so a gap means a lost event."""

    SCHEMA: ClassVar[str] = "fovcam.event"
    seq: int = wire(integer, lo=0)
    t: float = wire(number, unit="s")
    level: str = wire(string, choices=EVENT_LEVELS)
    kind: str = wire(string, max_len=64)
    message: str = wire(string, default="")


@dataclass
class Setup(_Message):
    """What this controller runs, published on ``setup`` once a second: the robot ``driver`` kind
    (``sim``, ``ros2``), the ``camera`` source (``synthetic``, ``render``, ``ros2``, ...), the
    ``tracker`` that finds the tip (``oracle``: the simulator's truth; ``unet``), the loop rate
    [Hz] and the rig's name."""

    SCHEMA: ClassVar[str] = "fovcam.setup"
    driver: str = wire(string, max_len=32)
    camera: str = wire(string, max_len=32)
    tracker: str = wire(string, max_len=32)
    rate_hz: float = wire(number, lo=0.0, unit="Hz")
    rig: str = wire(string, default="", max_len=128)


@dataclass
class Reply(_Message):
    """Reply to a ``cmd/<name>`` query: ``accepted`` and a ``reason`` naming field and limit."""

    SCHEMA: ClassVar[str] = "fovcam.reply"
    accepted: bool = wire(boolean)
    reason: str = wire(string, default="")
    data: dict = field(default_factory=dict, metadata={"check": json_object, "unit": "", "metric": False})

    @classmethod
    def reject(cls, err: Exception) -> Reply:
        return cls(False, str(err))


def camera_attachment(seq: int, t_sim: float, t_wall: float, width: int, height: int) -> bytes:
    """The JSON attachment of a ``camera/jpeg`` sample (``schema`` ``fovcam.camera_frame``)."""
    return json.dumps({"schema": "fovcam.camera_frame", "version": SCHEMA_VERSION, "seq": seq,
                       "t_sim": t_sim, "t_wall": t_wall, "width": width, "height": height},
                      separators=(",", ":")).encode()


def parse_camera_attachment(data: bytes | str) -> dict:
    d = parse_object(data, "fovcam.camera_frame")
    integer(d, "seq", lo=0), number(d, "t_sim"), number(d, "t_wall")
    integer(d, "width", lo=1), integer(d, "height", lo=1)
    return d


__all__ = [
    "FRAMES_HZ",
    "N_FRAMES",
    "SCHEMA_VERSION",
    "Event",
    "Frames",
    "Setup",
    "Params",
    "Reply",
    "State",
    "Tip",
    "ValidationError",
    "asdict",
    "camera_attachment",
    "finite_matrix",
    "finite_number",
    "finite_vector",
    "matrix",
    "parse_camera_attachment",
    "parse_object",
    "wire",
]
