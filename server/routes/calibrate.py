"""Camera calibration from the console (the Calibrate page, operator role): the board, live
detection in the newest camera frame, capture, coverage, calibrate, and the camera_info YAML saved to
the console's ``calibration_out`` file or downloaded. The session is :mod:`server.calibration`.

The page shows the frame each detection looked at (``/calibrate/frame.jpg``) with that detection's
corners, so the drawn corners always belong to the image under them (at the detection's rate, like
ROS' ``cameracalibrator``), and its Capture names that frame (``?seq=``): the view the operator saw."""

from __future__ import annotations

import threading
from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import Response
from pydantic import BaseModel, Field

from controller.calibration import CalibrationError
from controller.rig.camera_info import CameraInfoError, dump_camera_info, write_camera_info
from server.auth import Operator
from server.calibration import BoardSpec, CalibrationSession, decode_gray
from server.schemas import Finite, body_200, errors

router = APIRouter(prefix="/calibrate", tags=["calibrate"])


class BoardBody(BaseModel):
    """The target: a chessboard of ``cols × rows`` inner corners, or a ChArUco board of ``cols × rows``
    squares with ``marker_m`` markers from ``dictionary``; ``square_m`` the square's side [m]."""

    kind: Literal["chessboard", "charuco"] = "chessboard"
    cols: int = Field(ge=3, le=64)
    rows: int = Field(ge=3, le=64)
    square_m: Finite = Field(gt=0, le=1)
    marker_m: Finite | None = Field(default=None, gt=0, le=1)
    dictionary: str = Field(default="DICT_5X5_100", max_length=64)


class SolveBody(BaseModel):
    """The lens model: ``radial`` coefficients (2 holds k3 = 0, ROS' default), tangential held at 0,
    principal point at the centre, and the file's ``camera_name``."""

    radial: Literal[1, 2, 3] = 2
    zero_tangent: bool = False
    fix_principal_point: bool = False
    camera_name: str = Field(default="camera", min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.\-]+$")


class Detection(BaseModel):
    """The board in the newest frame: its corners [px] (column, row), or ``found`` false."""

    seq: int
    width: int
    height: int
    found: bool
    corners: list[list[float]]


class CoverageOut(BaseModel):
    """Captured views and their corners' coverage: counts per cell of a 4×3 grid (top row first),
    cells with corners, spans [fraction of width / height]."""

    views: int
    counts: list[list[int]]
    cells: int
    x_span: list[float] | None
    y_span: list[float] | None
    board: BoardBody


class Result(BaseModel):
    """The calibration: RMS reprojection error [px], K's fx, fy, cx, cy [px], plumb-bob ``distortion``
    (k1, k2, p1, p2, k3), each view's RMS [px]."""

    rms_px: float
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: list[float]
    view_errors_px: list[float]
    width: int
    height: int


class Saved(BaseModel):
    path: str


_NEW_SESSION = threading.Lock()


def session(request: Request) -> CalibrationSession:
    """The console's calibration session (made on first use)."""
    st = request.app.state
    with _NEW_SESSION:
        if getattr(st, "calibration", None) is None:
            st.calibration = CalibrationSession()
        return st.calibration


def _newest(request: Request) -> tuple[int, bytes, object]:
    fr = request.app.state.frames
    seq, jpeg = fr.seq, fr.jpeg
    gray = decode_gray(jpeg)
    if gray is None:
        raise HTTPException(409, "camera: no frame received yet")
    return seq, jpeg, gray


def _coverage(s: CalibrationSession) -> dict:
    return {"views": len(s.views), **s.coverage(), "board": s.spec.__dict__}


@router.get("/board", response_model=CoverageOut, responses=errors(401, 403), summary="The board and the captures")
def get_board(request: Request, _: Operator) -> dict:
    return _coverage(session(request))


@router.put("/board", response_model=CoverageOut, responses=errors(400, 401, 403, 409),
            summary="Set the board (a different board drops the captured views)")
def put_board(body: BoardBody, request: Request, _: Operator) -> dict:
    s = session(request)
    try:
        s.set_board(BoardSpec(**body.model_dump()))
    except CalibrationError as e:
        raise HTTPException(409, str(e)) from None
    return _coverage(s)


@router.get("/detect", response_model=Detection, responses=errors(401, 403, 409),
            summary="The board's corners in the newest camera frame, which becomes the shown frame")
def detect(request: Request, _: Operator) -> dict:
    seq, jpeg, gray = _newest(request)
    return {"seq": seq, **session(request).detect(seq, jpeg, gray)}


@router.get("/frame.jpg", response_class=Response, responses={**body_200("image/jpeg"), **errors(401, 403, 409)},
            summary="The shown frame: the one detection ``seq`` (default the last) looked at")
def shown_frame(request: Request, _: Operator, seq: Annotated[int | None, Query(ge=0)] = None) -> Response:
    shown = session(request).shown(seq)
    if shown is None:
        raise HTTPException(409, "no such frame shown lately (GET /calibrate/detect first)")
    return Response(shown[1], media_type="image/jpeg", headers={"Cache-Control": "no-store",
                                                                "X-Frame-Seq": str(shown[0])})


@router.post("/capture", response_model=CoverageOut, responses=errors(401, 403, 409),
             summary="Add the board view of the shown frame ``seq`` (the page's), or of the newest frame "
                     "(refused: no board, blurred, duplicate)")
def capture(request: Request, _: Operator, seq: Annotated[int | None, Query(ge=0)] = None) -> dict:
    s = session(request)
    if seq is None:
        seq, _, gray = _newest(request)
    elif (shown := s.shown(seq)) is not None:
        gray = decode_gray(shown[1])
    else:
        raise HTTPException(409, f"frame {seq} is not among the frames shown lately; capture again")
    try:
        s.capture(f"frame{seq}", gray)
    except CalibrationError as e:
        raise HTTPException(409, str(e)) from None
    return _coverage(s)


@router.delete("/captures", response_model=CoverageOut, responses=errors(401, 403), summary="Drop the captured views")
def clear(request: Request, _: Operator) -> dict:
    s = session(request)
    s.clear()
    return _coverage(s)


@router.post("/solve", response_model=Result, responses=errors(400, 401, 403, 409),
             summary="Calibrate from the captured views (cv2.calibrateCameraExtended)")
def solve(body: SolveBody, request: Request, _: Operator) -> dict:
    try:
        r = session(request).calibrate(body.radial, body.zero_tangent, body.fix_principal_point, body.camera_name)
    except CalibrationError as e:
        raise HTTPException(409, str(e)) from None
    return {"rms_px": r.rms_px, "fx": r.K[0, 0], "fy": r.K[1, 1], "cx": r.K[0, 2], "cy": r.K[1, 2],
            "distortion": r.D.tolist(), "view_errors_px": r.view_errors_px.tolist(), "width": r.image_size[0],
            "height": r.image_size[1]}


def _info(request: Request):
    try:
        return session(request).camera_info()
    except CalibrationError as e:
        raise HTTPException(409, str(e)) from None


@router.get("/camera_info.yaml", response_class=Response, responses={**body_200("application/x-yaml", None),
                                                                      **errors(401, 403, 409)},
            summary="The latest calibration as ROS camera_info YAML (a download)")
def download(request: Request, _: Operator) -> Response:
    return Response(dump_camera_info(_info(request)), media_type="application/x-yaml",
                    headers={"Content-Disposition": 'attachment; filename="camera_info.yaml"'})


@router.post("/save", response_model=Saved, responses=errors(401, 403, 409),
             summary="Write the latest calibration to the console's calibration_out file (atomically)")
def save(request: Request, _: Operator) -> dict:
    path = request.app.state.settings.calibration_out
    if path is None:
        raise HTTPException(409, "no calibration_out file configured (fovcam server --calibration-out FILE): "
                                 "download the YAML instead")
    info = _info(request)
    try:
        write_camera_info(info, path)
    except CameraInfoError as e:
        raise HTTPException(409, str(e)) from None
    return {"path": str(path)}
