"""Pydantic models of the HTTP API (server <-> browser). The ones that mirror a bus message
(state, tip, params, event) are generated from its definition in :mod:`controller.bus.messages`."""

from __future__ import annotations

from dataclasses import fields
from typing import Annotated, Any, Literal, get_type_hints

from pydantic import BaseModel, BeforeValidator, Field, create_model

from controller.bus.messages import Event, Params, Setup, State, Tip

MAX_TELEOP_LINEAR = 1.0  # m/s per component accepted (the controller then caps the magnitude at 0.01)
MAX_TELEOP_ANGULAR = 10.0  # rad/s per component accepted (the controller caps at 0.2)


def _number(x):
    """JSON integers beyond float range (a 400-digit number) and booleans are refused by name."""
    if isinstance(x, bool):
        raise ValueError("must be a number, not a boolean")
    if isinstance(x, int):
        try:
            return float(x)
        except OverflowError:
            digits = len(str(abs(x)))
            raise ValueError(f"must be a finite number; an integer of {digits} digits is too large") from None
    return x


Finite = Annotated[float, BeforeValidator(_number), Field(allow_inf_nan=False)]
Linear = Annotated[Finite, Field(ge=-MAX_TELEOP_LINEAR, le=MAX_TELEOP_LINEAR)]
Angular = Annotated[Finite, Field(ge=-MAX_TELEOP_ANGULAR, le=MAX_TELEOP_ANGULAR)]


class CommandResult(BaseModel):
    """The controller's reply to a command (``accepted`` true: it was queued)."""

    command: str
    accepted: bool
    reason: str = ""
    data: dict = Field(default_factory=dict)


class ModeBody(BaseModel):
    mode: Literal["kinematic", "adaptive"]


class TeleopBody(BaseModel):
    """Tip velocity [m/s] (3,), each component in [-1, 1], and optional drill rates [rad/s] (3,)
    ``(tilt_x, tilt_y, spin)``, each in [-10, 10]: lean the drill toward the axes' +x / +y, turn it
    about its axis (controller.control.drill_teleop); finite numbers only. The controller caps both
    magnitudes (0.01 m/s, 0.2 rad/s) and the drill's tilt (30° from its start axis).
    """

    linear: list[Linear] = Field(min_length=3, max_length=3)
    angular: list[Angular] | None = Field(default=None, min_length=3, max_length=3)
    axes: Literal["world", "camera"] = Field(
        default="world", description="world axes, or the camera's: +x image right, +y image down, +z toward the camera")


class LeaseInfo(BaseModel):
    holder: str | None
    expires_in_s: float | None = None
    you: str | None = None


class LoginBody(BaseModel):
    token: str = Field(min_length=1, max_length=512)


class LogoutOut(BaseModel):
    ok: bool


class Me(BaseModel):
    name: str
    role: Literal["viewer", "operator", "admin"]
    lease: LeaseInfo


class TrajectoryOut(BaseModel):
    """A validated trajectory: ``id`` and ``preview``.

    The preview has ≤ 200 points, bbox [m], duration [s], max speed [m/s].
    """

    id: str
    name: str
    owner: str
    preview: dict


class ErrorOut(BaseModel):
    """A refused request: ``detail`` says which field or rule, and the limit."""

    detail: str


class FieldError(BaseModel):
    field: str
    reason: str
    message: str


class FieldErrorOut(BaseModel):
    """422 of a trajectory upload: the field (e.g. ``position[3][0]``) and the limit it broke."""

    detail: FieldError


ERROR_TEXT = {
    400: "Malformed body (not JSON where JSON is expected, a broken multipart body)",
    401: "Missing or invalid token",
    403: "Role is read-only (needs operator)",
    404: "Not found",
    409: "Refused: the lease is held by someone else or not taken, or the controller rejected the command",
    413: "Body larger than the upload limit",
    415: "Content type not accepted",
    503: "No reply from the controller (offline or the bus is down)",
}


def body_200(media_type: str, fmt: str | None = "binary") -> dict:
    """The ``responses=`` entry of a route whose 200 is not JSON (an image, a file, a stream, text)."""
    schema = {"type": "string", **({"format": fmt} if fmt else {})}
    return {200: {"content": {media_type: {"schema": schema}}}}


def errors(*codes: int) -> dict:
    """The ``responses=`` entry of a route for the error ``codes`` it can return (detail text)."""
    return {c: {"model": ErrorOut, "description": ERROR_TEXT[c]} for c in codes}


class Health(BaseModel):
    """Public health summary. Ages [s], rates [Hz] over the last 2 s; counters are totals."""

    controller_online: bool
    last_state_age_s: float | None
    stale: bool
    loop_overruns: int | None = Field(description="controller's missed loop deadlines since it started")
    loop_period_s: float | None
    loop_lateness_p99_s: float | None
    qp_failures: int | None
    commands_rejected: int | None = Field(description="commands the controller rejected since it started")
    driver: str | None = Field(description="the controller's robot driver kind (sim, ros2); None until it says")
    camera: str | None = Field(description="its camera source (synthetic, render, ros2, ...)")
    tracker: str | None = Field(description="what finds the tip (oracle: the simulator's truth; unet)")
    state_rate_hz: float
    tracker_rate_hz: float
    camera_rate_hz: float
    telemetry_clients: int
    mjpeg_clients: int
    events_received: int
    events_lost: int = Field(description="events missing by sequence number since this server started")
    decode_errors: int


def from_message(name: str, message: type, doc: str, omit: tuple[str, ...] = (), **extra: Any) -> type[BaseModel]:
    """A response model with the fields of the bus ``message`` (types from the dataclass, units as
    descriptions), less ``omit``, plus ``extra`` (name=(type, Field))."""
    hints = get_type_hints(message)
    own = {f.name: (hints[f.name], Field(description=f"[{f.metadata['unit']}]" if f.metadata["unit"] else None))
           for f in fields(message) if f.name not in omit}
    return create_model(name, __doc__=doc, **own, **extra)


AGE = (float | None, Field(description="s since the server received it"))
ParamsOut = from_message("ParamsOut", Params, "Estimated parameters a_hat (88,) at controller time ``t`` [s]; "
                                              "``error`` norms (sim only), unit by name (``_mm``, ``_deg``).",
                         age_s=AGE)
EventOut = from_message("EventOut", Event, "One controller event; ``seq`` increases by one per event "
                                           "(a gap is a lost event).")


class RunSummary(BaseModel):
    id: str
    size_bytes: int
    modified_unix_s: float


class RunDetail(BaseModel):
    """A run's MCAP metadata: ``run`` (who, when, mode), ``metrics`` (duration ratio, max deviation
    [deg], ...), ``complete`` False for a run still being written or cut off by a crash."""

    id: str
    size_bytes: int
    run: dict[str, str]
    metrics: dict
    complete: bool
    read_error: str | None = None


#: State fields the page does not get: the joint vectors and the camera poses (the 3D view has them)
STATE_OMITTED = ("q", "q_dot", "camera_pose", "camera_pose_true")
StateOut = from_message("StateOut", State, "The controller state fields the console shows (SI units; ``_deg`` "
                                           "degrees; pixels [px]): the bus ``State`` less the joint vectors and "
                                           "camera poses.", omit=STATE_OMITTED)


class Size(BaseModel):
    width: int
    height: int


class Focal(BaseModel):
    fx: float = Field(description="focal length over pixel width [px]")
    fy: float = Field(description="focal length over pixel height [px]")


class WorkspaceOut(BaseModel):
    """The reachable tip workspace: a vertical cylinder, world frame [m]."""

    center_xy: list[float] = Field(min_length=2, max_length=2, description="cylinder axis (x, y) [m]")
    radius_m: float
    z_min_m: float
    z_max_m: float
    frame: Literal["world"]


class WorkspaceInfo(WorkspaceOut):
    """Where a trajectory may go and how fast: the cylinder above, the caps every upload and every
    motion of the controller keep, and the current tip. ``frames``: the frames an upload may use
    (``tip``: positions relative to the current tip)."""

    frames: list[str]
    max_speed_m_s: float = Field(description="tip speed cap [m/s]")
    max_accel_m_s2: float = Field(description="tip acceleration cap [m/s²]")
    max_angular_speed_rad_s: float = Field(description="drill angular speed cap [rad/s]")
    max_teleop_speed_m_s: float = Field(description="teleop tip speed cap [m/s]")
    tip_position: list[float] | None = Field(description="current estimated tip [m] (world), null if unseen")
    tip_inside: bool | None = Field(description="whether the current tip is inside the workspace")


class LensOverlay(BaseModel):
    """The real-FoV rectangle and the θ_safe cone through the camera's lens, as closed polylines of
    full-resolution image pixels [px] (column, row)."""

    fov: list[list[float]]
    cone: list[list[float]]


class ConfigOut(BaseModel):
    """The controller's wire facts the page uses (built from the Python constants, never copied).

    Pixels are full-resolution image pixels; the real-FoV rectangle and the θ_safe cone are centred
    on the principal point (the image centre)."""

    theta_safe_deg: float = Field(description="half-angle of the FoV cone [deg]")
    image: Size = Field(description="image size [px]")
    focal_length_px: Focal
    real_fov: Size = Field(description="the centred real-FoV rectangle [px]")
    focus_distance_m: float = Field(description="camera -> tip distance in focus [m]")
    focus_band_m: float = Field(description="allowed |distance − focus_distance_m| [m]")
    max_speed_m_s: float = Field(description="tip speed cap of trajectories and the task [m/s]")
    max_accel_m_s2: float = Field(description="tip acceleration cap of trajectories [m/s²]")
    max_teleop_speed_m_s: float = Field(description="teleop tip speed cap [m/s]")
    max_teleop_angular_rad_s: float = Field(description="rotation teleop cap on the drill rates [rad/s]")
    max_drill_tilt_deg: float = Field(description="rotation teleop: most drill tilt from its start axis [deg]")
    workspace: WorkspaceOut
    frames_hz: float = Field(description="most frame-pose messages per second (3D view)")
    rate_hz: float | None = Field(description="controller loop rate [Hz] measured from its state, null if unseen")
    lens_overlay: LensOverlay | None = Field(
        default=None, description="with a lens (fovcam server --rig): the overlays in the distorted image")


class RunRatioOut(BaseModel):
    in_fov_ratio: float | None
    samples: int
    running: bool


TipOut = from_message("TipOut", Tip, "Latest tracker output: centre-adjusted pixel (u, v) [px], confidence "
                                     "[0, 1], ages [s].", age_s=AGE)


class CameraOut(BaseModel):
    seq: int
    width: int | None
    height: int | None
    age_s: float | None


SetupOut = from_message("SetupOut", Setup, "What the controller runs: driver, camera and tracker kinds, loop rate.")


class Telemetry(BaseModel):
    """One telemetry message (also pushed on ``/api/v1/ws``). Times [s], rates [Hz]."""

    type: Literal["telemetry"]
    t_wall: float
    online: bool
    stale: bool
    state_age_s: float | None
    state: StateOut | None
    run: RunRatioOut
    tip: TipOut | None
    tip_path: list[list[float]]
    planned_px: list[list[float] | None] | None = Field(
        default=None, description="the planned tip path in the image by the estimated model [px, centre-adjusted]")
    param_error: dict[str, float] | None
    rates: dict[str, float]
    camera: CameraOut
    lease: LeaseInfo
    setup: SetupOut | None
    events_total: int
    events: list[EventOut]
