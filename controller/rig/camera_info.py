r"""Camera intrinsics from a ROS ``camera_info`` YAML file (the calibration file ROS writes and reads).

The format is the one ``camera_calibration`` writes and ``camera_info_manager`` reads
(``sensor_msgs/CameraInfo`` as YAML):

=============================  =====================================================================
key                            meaning
=============================  =====================================================================
``image_width, image_height``  image size [px], positive integers
``camera_name``                a string
``camera_matrix``              ``{rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}`` (K) [px]
``distortion_model``           ``plumb_bob`` (5 coefficients), ``rational_polynomial`` (8) or
                               ``equidistant`` (4)
``distortion_coefficients``    ``{rows: 1, cols: n, data: [...]}`` (D)
``rectification_matrix``       ``{rows: 3, cols: 3, data: [...]}`` (R), a rotation
``projection_matrix``          ``{rows: 3, cols: 4, data: [...]}`` (P) [px]
=============================  =====================================================================

Other keys are ignored, as ``camera_info_manager`` ignores them. Checks: every key above present,
``rows × cols`` = the number of entries and the shapes above, finite numbers, K upper-triangular with
``K[2,2] = 1`` and ``fx, fy > 0``, R orthonormal (to 1e-6). Any violation raises
:class:`CameraInfoError` with one line naming the file and the key.

:func:`dump_camera_info` writes the same format back (the layout ``camera_calibration`` writes:
block mappings, flow-style ``data`` lists, every float to full double precision), and
:func:`write_camera_info` saves it atomically after reading it back through :func:`load_camera_info`.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml

from controller.kinematics.camera import Intrinsics

__all__ = ["CameraInfo", "CameraInfoError", "DISTORTION_MODELS", "camera_info_from_intrinsics", "dump_camera_info",
           "intrinsics_from_camera_info",
           "load_camera_info", "make_camera_info", "write_camera_info"]

#: distortion models and their number of coefficients (image_geometry's PinholeCameraModel)
DISTORTION_MODELS = {"plumb_bob": 5, "rational_polynomial": 8, "equidistant": 4}
_MATRICES = {"camera_matrix": (3, 3), "rectification_matrix": (3, 3), "projection_matrix": (3, 4)}


class CameraInfoError(ValueError):
    """A camera_info file that cannot be read: the message names the file, the key and the problem."""


@dataclass(frozen=True)
class CameraInfo:
    """A ROS camera_info file, in pixels.

    Attributes:
        path: the file as given to :func:`load_camera_info`; None for one built in memory
            (:func:`make_camera_info`).
        camera_name: the file's ``camera_name``.
        width, height: image size [px].
        K: camera matrix (3, 3) [px]; ``fx = K[0,0]``, ``fy = K[1,1]``, ``cx = K[0,2]``, ``cy = K[1,2]``.
        distortion_model: ``plumb_bob``, ``rational_polynomial`` or ``equidistant``.
        D: distortion coefficients (n,).
        R: rectification rotation (3, 3).
        P: projection matrix (3, 4) [px].
    """

    path: Path | None
    camera_name: str
    width: int
    height: int
    K: np.ndarray
    distortion_model: str
    D: np.ndarray
    R: np.ndarray
    P: np.ndarray

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def skew(self) -> float:
        return float(self.K[0, 1])


def _fail(src: str, key: str | None, what: str) -> CameraInfoError:
    return CameraInfoError(f"{src}: {what}" if key is None else f"{src}: key {key!r}: {what}")


def _read(path: Path, src: str) -> dict:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise _fail(src, None, "no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise _fail(src, None, f"cannot read ({getattr(e, 'strerror', None) or type(e).__name__})") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        raise _fail(src, None, f"not YAML: {where}{getattr(e, 'problem', None) or e}") from None
    if not isinstance(doc, dict):
        raise _fail(src, None, "the top level is not a mapping of camera_info keys")
    return doc


def _get(doc: dict, src: str, key: str):
    if key not in doc:
        raise _fail(src, key, "missing")
    return doc[key]


def _int(doc: dict, src: str, key: str) -> int:
    v = _get(doc, src, key)
    if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
        raise _fail(src, key, f"= {v!r} is not a positive integer")
    return v


def _matrix(doc: dict, src: str, key: str, shape: tuple[int, int] | None) -> np.ndarray:
    """``{rows, cols, data}`` as a (rows, cols) array, checked against ``shape`` when given."""
    m = _get(doc, src, key)
    if not isinstance(m, dict):
        raise _fail(src, key, "expected a mapping with rows, cols and data")
    for k in ("rows", "cols", "data"):
        if k not in m:
            raise _fail(src, f"{key}.{k}", "missing")
    rows, cols, data = m["rows"], m["cols"], m["data"]
    for k, v in (("rows", rows), ("cols", cols)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise _fail(src, f"{key}.{k}", f"= {v!r} is not a positive integer")
    if shape is not None and (rows, cols) != shape:
        raise _fail(src, key, f"is {rows}×{cols}, expected {shape[0]}×{shape[1]}")
    if not isinstance(data, list):
        raise _fail(src, f"{key}.data", "expected a list of numbers")
    if len(data) != rows * cols:
        raise _fail(src, f"{key}.data", f"has {len(data)} numbers, rows × cols = {rows * cols}")
    for i, e in enumerate(data):
        if isinstance(e, bool) or not isinstance(e, int | float) or not math.isfinite(e):
            raise _fail(src, f"{key}.data[{i}]", f"= {e!r} is not a finite number")
    out = np.array(data, dtype=np.float64).reshape(rows, cols)
    out.setflags(write=False)
    return out


def load_camera_info(path) -> CameraInfo:
    """Read a ROS camera_info YAML file (see the module docstring) into a :class:`CameraInfo`.

    Raises:
        CameraInfoError: missing or unreadable file, not YAML, or any key missing or malformed.
    """
    path = Path(path)
    src = str(path)
    doc = _read(path, src)
    width, height = _int(doc, src, "image_width"), _int(doc, src, "image_height")
    name = _get(doc, src, "camera_name")
    if not isinstance(name, str):
        raise _fail(src, "camera_name", f"= {name!r} is not a string")
    K, R, P = (_matrix(doc, src, k, shape) for k, shape in _MATRICES.items())
    model = _get(doc, src, "distortion_model")
    if model not in DISTORTION_MODELS:
        raise _fail(src, "distortion_model", f"{model!r} is not one of {', '.join(DISTORTION_MODELS)}")
    D = _matrix(doc, src, "distortion_coefficients", None)
    if D.shape[0] != 1 or D.size != DISTORTION_MODELS[model]:
        raise _fail(src, "distortion_coefficients",
                    f"is {D.shape[0]}×{D.shape[1]}, {model} needs 1×{DISTORTION_MODELS[model]}")
    if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise _fail(src, "camera_matrix", "is not [fx, s, cx, 0, fy, cy, 0, 0, 1]")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise _fail(src, "camera_matrix", f"fx = {K[0, 0]!r}, fy = {K[1, 1]!r} must be > 0")
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise _fail(src, "rectification_matrix", "is not a rotation matrix (tolerance 1e-6)")
    return CameraInfo(path, name, width, height, K, model, D.ravel(), R, P)


def _frozen(a, shape: tuple[int, ...]) -> np.ndarray:
    out = np.array(a, dtype=np.float64).reshape(shape)
    out.setflags(write=False)
    return out


def make_camera_info(camera_name: str, width: int, height: int, K, D, distortion_model: str = "plumb_bob",
                     R=None, P=None) -> CameraInfo:
    """A :class:`CameraInfo` built in memory (``path`` None), e.g. from a calibration.

    Args:
        camera_name: the ``camera_name``.
        width, height: image size [px].
        K: camera matrix (3, 3) [px].
        D: distortion coefficients, ``DISTORTION_MODELS[distortion_model]`` of them.
        distortion_model: a key of :data:`DISTORTION_MODELS`.
        R: rectification rotation (3, 3); identity (a monocular camera) when None.
        P: projection matrix (3, 4) [px]; ``[K | 0]`` when None.
    """
    K = _frozen(K, (3, 3))
    D = np.asarray(D, dtype=np.float64).ravel()
    if distortion_model not in DISTORTION_MODELS or D.size != DISTORTION_MODELS[distortion_model]:
        raise ValueError(f"distortion_model {distortion_model!r} with {D.size} coefficients: expected one of "
                         + ", ".join(f"{m} ({n})" for m, n in DISTORTION_MODELS.items()))
    R = np.eye(3) if R is None else R
    P = np.hstack([K, np.zeros((3, 1))]) if P is None else P
    return CameraInfo(None, camera_name, int(width), int(height), K, distortion_model, _frozen(D, (D.size,)),
                      _frozen(R, (3, 3)), _frozen(P, (3, 4)))


def _yaml_matrix(key: str, m: np.ndarray, rows: int, cols: int) -> str:
    data = ", ".join(repr(float(x)) for x in np.asarray(m).ravel())
    return f"{key}:\n  rows: {rows}\n  cols: {cols}\n  data: [{data}]\n"


def dump_camera_info(info: CameraInfo) -> str:
    """The camera_info YAML text of ``info`` (the layout ROS' ``camera_calibration`` writes)."""
    return (f"image_width: {info.width}\nimage_height: {info.height}\n"
            f"camera_name: {yaml.safe_dump(info.camera_name, width=math.inf).splitlines()[0]}\n"
            + _yaml_matrix("camera_matrix", info.K, 3, 3)
            + f"distortion_model: {info.distortion_model}\n"
            + _yaml_matrix("distortion_coefficients", info.D, 1, info.D.size)
            + _yaml_matrix("rectification_matrix", info.R, 3, 3)
            + _yaml_matrix("projection_matrix", info.P, 3, 4))


def write_camera_info(info: CameraInfo, path) -> CameraInfo:
    """Save ``info`` as camera_info YAML at ``path``: written to a temporary file beside it, read back
    with :func:`load_camera_info` (so a file that would not load is never left), then renamed over
    ``path``. Returns the file as read back.

    Raises:
        CameraInfoError: the text does not read back (e.g. non-finite numbers), or the folder cannot be
            written; ``path`` is then untouched.
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as e:
        raise _fail(str(path), None, f"cannot write ({e.strerror or type(e).__name__})") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(dump_camera_info(info))
        try:
            back = load_camera_info(tmp)
        except CameraInfoError as e:
            raise _fail(str(path), None, f"would not read back: {str(e).split(': ', 1)[1]}") from None
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return replace(back, path=path)


def intrinsics_from_camera_info(info: CameraInfo, fov_width: int, fov_height: int) -> Intrinsics:
    """The controller's camera model of a camera_info: K's fx, fy, cx, cy [px], the image size, the
    plumb-bob coefficients, and the real-FoV rectangle ``fov_width × fov_height`` [px] (undistorted).

    Raises:
        CameraInfoError: a skewed K (``K[0,1] ≠ 0``), a distortion model other than ``plumb_bob``, or a
            real FoV larger than the image (the message names the file and the key).
    """
    src = str(info.path) if info.path is not None else info.camera_name
    if info.skew != 0:
        raise _fail(src, "camera_matrix", f"skew K[0,1] = {info.skew!r}; the controller's camera model has none")
    if info.distortion_model != "plumb_bob":
        raise _fail(src, "distortion_model", f"{info.distortion_model!r}: the controller's camera model is plumb_bob")
    if not (0 < fov_width <= info.width and 0 < fov_height <= info.height):
        raise _fail(src, "image_width", f"the real FoV {fov_width}x{fov_height} px exceeds the image "
                                        f"{info.width}x{info.height} px")
    return Intrinsics(width=info.width, height=info.height, fx=info.fx, fy=info.fy, cx=info.cx, cy=info.cy,
                      fov_width=fov_width, fov_height=fov_height, distortion=tuple(float(x) for x in info.D))


def camera_info_from_intrinsics(K: Intrinsics, camera_name: str) -> CameraInfo:
    """The camera_info (in memory, ``plumb_bob``, ``R = I``, ``P = [K | 0]``) of the controller's camera model."""
    return make_camera_info(camera_name, K.width, K.height, K.matrix, K.distortion)
