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

import orjson
from dataclasses import asdict, dataclass, field, fields
from typing import Any, ClassVar

SCHEMA_VERSION = 1
N_JOINTS = 16
N_PARAMS = 88
MOTION_STATES = ("idle", "loaded", "running", "paused", "teleop", "done", "stopped")
MODES = ("kinematic", "adaptive")
EVENT_LEVELS = ("debug", "info", "warning", "error", "fault")


class ValidationError(ValueError):
    """A payload field failed validation: ``field`` names it, ``reason`` says which limit."""

    def __init__(self, field: str, reason: str):
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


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


def number(d: dict, name: str, *, optional: bool = False, lo: float | None = None,
           hi: float | None = None) -> float | None:
    """A finite JSON number (bools rejected), optionally within ``[lo, hi]``."""
    if name not in d or d[name] is None:
        if optional:
            return None
        raise ValidationError(name, "required number is missing")
    x = d[name]
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ValidationError(name, f"must be a number, got {type(x).__name__}")
    if not math.isfinite(x):
        raise ValidationError(name, f"must be finite, got {x}")
    if lo is not None and x < lo:
        raise ValidationError(name, f"must be >= {lo}, got {x}")
    if hi is not None and x > hi:
        raise ValidationError(name, f"must be <= {hi}, got {x}")
    return float(x)


def integer(d: dict, name: str, *, lo: int | None = None, optional: bool = False) -> int | None:
    if name not in d or d[name] is None:
        if optional:
            return None
        raise ValidationError(name, "required integer is missing")
    x = d[name]
    if type(x) is not int:
        raise ValidationError(name, f"must be an integer, got {type(x).__name__}")
    if lo is not None and x < lo:
        raise ValidationError(name, f"must be >= {lo}, got {x}")
    return x


def boolean(d: dict, name: str, *, optional: bool = False) -> bool | None:
    if name not in d or d[name] is None:
        if optional:
            return None
        raise ValidationError(name, "required boolean is missing")
    if not isinstance(d[name], bool):
        raise ValidationError(name, f"must be true/false, got {type(d[name]).__name__}")
    return d[name]


def string(d: dict, name: str, *, choices: tuple[str, ...] | None = None, optional: bool = False,
           max_len: int = 4096) -> str | None:
    if name not in d or d[name] is None:
        if optional:
            return None
        raise ValidationError(name, "required string is missing")
    s = d[name]
    if not isinstance(s, str):
        raise ValidationError(name, f"must be a string, got {type(s).__name__}")
    if len(s) > max_len:
        raise ValidationError(name, f"longer than {max_len} characters")
    if choices is not None and s not in choices:
        raise ValidationError(name, f"must be one of {list(choices)}, got {s!r}")
    return s


def vector(d: dict, name: str, n: int | None, *, optional: bool = False) -> list[float] | None:
    """A list of ``n`` finite numbers (any length when ``n`` is None)."""
    if name not in d or d[name] is None:
        if optional:
            return None
        raise ValidationError(name, "required array is missing")
    xs = d[name]
    if not isinstance(xs, list):
        raise ValidationError(name, f"must be an array, got {type(xs).__name__}")
    if n is not None and len(xs) != n:
        raise ValidationError(name, f"must have {n} elements, got {len(xs)}")
    for i, x in enumerate(xs):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise ValidationError(f"{name}[{i}]", f"must be a finite number, got {x!r}")
    return [float(x) for x in xs]


def matrix(d: dict, name: str, rows: int, cols: int, *, optional: bool = False) -> list[list[float]] | None:
    """A ``rows`` × ``cols`` array of finite numbers (list of lists)."""
    if name not in d or d[name] is None:
        if optional:
            return None
        raise ValidationError(name, "required array is missing")
    xs = d[name]
    if not isinstance(xs, list) or len(xs) != rows:
        raise ValidationError(name, f"must be an array of {rows} rows, got "
                                    f"{len(xs) if isinstance(xs, list) else type(xs).__name__}")
    return [vector({f"{name}[{i}]": r}, f"{name}[{i}]", cols) for i, r in enumerate(xs)]


N_FRAMES = 20  # per model: R1 base, R1 frames after joints 1..8, R1 effector (drill tip), same for R2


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
    def _from(cls, d: dict):  # pragma: no cover - overridden
        raise NotImplementedError


@dataclass
class State(_Message):
    """Controller state at one tick. Positions [m], angles [rad] unless ``_deg``, rates [1/s].

    ``tip_position_true``/``in_fov`` exist only in simulation (None on hardware). ``camera_pose``
    is a unit dual quaternion in vec8 order. ``period_s`` is the measured tick period, ``lateness_p99_s``
    the 99th percentile tick start lateness over the last second; counters are totals since start
    (``commands_rejected``: ``cmd/**`` queries answered ``accepted: false``, malformed ones included).

    Optional console fields (additive, all None when the core does not provide them):
    ``frames_true`` / ``frames_est`` (20, 8): unit dual quaternions (vec8) in the world frame of
    R1's base, R1's frames after joints 1..8, R1's effector (drill tip), then the same 10 for R2
    (effector = camera frame, optical axis −k), for the true (sim only) and estimated models;
    ``camera_pose_true`` (8,) sim only; ``angle_to_axis_true_deg`` sim only;
    ``measurement_error_deg`` angle between measured and predicted camera→tip lines;
    ``tip_pixel_est`` / ``tip_pixel_true`` (2,) centre-adjusted pixel (u, v) [px] of the tip
    projected with the estimated / true (sim only) model, full-resolution (1920×1080) pixels.
    """

    SCHEMA: ClassVar[str] = "fovcam.state"
    t: float
    q: list[float]
    q_dot: list[float]
    mode: str = "kinematic"
    motion: str = "idle"
    estop: bool = False
    progress: float = 0.0
    tip_position_est: list[float] | None = None
    tip_position_true: list[float] | None = None
    tip_target: list[float] | None = None
    camera_pose: list[float] | None = None
    angle_to_axis_deg: float | None = None
    focus_distance_m: float | None = None
    in_fov: bool | None = None
    fov_ratio_so_far: float | None = None
    period_s: float = 0.0
    lateness_p99_s: float = 0.0
    overruns: int = 0
    qp_failures: int = 0
    adaptation_paused: int = 0
    tick: int = 0
    commands_rejected: int = 0
    frames_true: list[list[float]] | None = None
    frames_est: list[list[float]] | None = None
    camera_pose_true: list[float] | None = None
    angle_to_axis_true_deg: float | None = None
    measurement_error_deg: float | None = None
    tip_pixel_est: list[float] | None = None
    tip_pixel_true: list[float] | None = None

    @classmethod
    def _from(cls, d: dict) -> State:
        return cls(
            t=number(d, "t"), q=vector(d, "q", N_JOINTS), q_dot=vector(d, "q_dot", N_JOINTS),
            mode=string(d, "mode", choices=MODES), motion=string(d, "motion", choices=MOTION_STATES),
            estop=boolean(d, "estop"), progress=number(d, "progress", lo=0.0, hi=1.0),
            tip_position_est=vector(d, "tip_position_est", 3, optional=True),
            tip_position_true=vector(d, "tip_position_true", 3, optional=True),
            tip_target=vector(d, "tip_target", 3, optional=True),
            camera_pose=vector(d, "camera_pose", 8, optional=True),
            angle_to_axis_deg=number(d, "angle_to_axis_deg", optional=True),
            focus_distance_m=number(d, "focus_distance_m", optional=True),
            in_fov=boolean(d, "in_fov", optional=True),
            fov_ratio_so_far=number(d, "fov_ratio_so_far", optional=True, lo=0.0, hi=1.0),
            period_s=number(d, "period_s", lo=0.0), lateness_p99_s=number(d, "lateness_p99_s"),
            overruns=integer(d, "overruns", lo=0), qp_failures=integer(d, "qp_failures", lo=0),
            adaptation_paused=integer(d, "adaptation_paused", lo=0), tick=integer(d, "tick", lo=0),
            commands_rejected=integer(d, "commands_rejected", lo=0, optional=True) or 0,
            frames_true=matrix(d, "frames_true", N_FRAMES, 8, optional=True),
            frames_est=matrix(d, "frames_est", N_FRAMES, 8, optional=True),
            camera_pose_true=vector(d, "camera_pose_true", 8, optional=True),
            angle_to_axis_true_deg=number(d, "angle_to_axis_true_deg", optional=True),
            measurement_error_deg=number(d, "measurement_error_deg", optional=True),
            tip_pixel_est=vector(d, "tip_pixel_est", 2, optional=True),
            tip_pixel_true=vector(d, "tip_pixel_true", 2, optional=True),
        )


@dataclass
class Tip(_Message):
    """Tracker output: centre-adjusted tip pixel (u, v) [px], confidence in [0, 1], frame time [s]."""

    SCHEMA: ClassVar[str] = "fovcam.tip"
    u: float | None
    v: float | None
    confidence: float
    visible: bool
    frame_t: float

    @classmethod
    def _from(cls, d: dict) -> Tip:
        return cls(u=number(d, "u", optional=True), v=number(d, "v", optional=True),
                   confidence=number(d, "confidence", lo=0.0, hi=1.0), visible=boolean(d, "visible"),
                   frame_t=number(d, "frame_t"))


@dataclass
class Params(_Message):
    """Estimated parameter vector ``a_hat`` (88 = 2 × 44, layout in docs/architecture.md) at time ``t`` [s].

    ``error`` (sim only) maps a parameter kind (e.g. ``"translation_m"``, ``"angle_rad"``) to the
    norm of the estimation error of that kind.
    """

    SCHEMA: ClassVar[str] = "fovcam.params"
    t: float
    a_hat: list[float]
    error: dict[str, float] | None = None

    @classmethod
    def _from(cls, d: dict) -> Params:
        err = d.get("error")
        if err is not None:
            if not isinstance(err, dict):
                raise ValidationError("error", "must be an object of kind -> number")
            err = {str(k): number(err, k) for k in err}
        return cls(t=number(d, "t"), a_hat=vector(d, "a_hat", N_PARAMS), error=err)


@dataclass
class Event(_Message):
    """A fault or mode change. ``seq`` increases by one per event, so a gap means a lost event."""

    SCHEMA: ClassVar[str] = "fovcam.event"
    seq: int
    t: float
    level: str
    kind: str
    message: str = ""

    @classmethod
    def _from(cls, d: dict) -> Event:
        return cls(seq=integer(d, "seq", lo=0), t=number(d, "t"),
                   level=string(d, "level", choices=EVENT_LEVELS), kind=string(d, "kind", max_len=64),
                   message=string(d, "message"))


@dataclass
class Reply(_Message):
    """Reply to a ``cmd/<name>`` query: ``accepted`` and a ``reason`` naming field and limit."""

    SCHEMA: ClassVar[str] = "fovcam.reply"
    accepted: bool
    reason: str = ""
    data: dict = field(default_factory=dict)

    @classmethod
    def _from(cls, d: dict) -> Reply:
        data = d.get("data") or {}
        if not isinstance(data, dict):
            raise ValidationError("data", "must be an object")
        return cls(accepted=boolean(d, "accepted"), reason=string(d, "reason"), data=data)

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
    "SCHEMA_VERSION",
    "Event",
    "Params",
    "Reply",
    "State",
    "Tip",
    "ValidationError",
    "asdict",
    "camera_attachment",
    "matrix",
    "parse_camera_attachment",
    "parse_object",
]
