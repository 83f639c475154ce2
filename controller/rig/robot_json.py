r"""Serial robots from DQ Robotics' robot JSON files (``DQ_SerialManipulatorDH``) as a :class:`RobotModel`.

The format is the one ``DQ_JsonReader::get_from_json<DQ_SerialManipulatorDH>`` reads (repository
``dqrobotics/cpp-interface-json11``, ``src/dqrobotics/interfaces/json11/DQ_JsonReader.cpp``). One JSON
object with the keys

=====================  ======================================================================
key                    meaning
=====================  ======================================================================
``robot_type``         ``"DQ_SerialManipulatorDH"`` (others, e.g. ``DQ_SerialManipulatorDenso``, refused)
``angle_mode``         ``"degree"`` or ``"rad"`` (exactly these two strings, as in the reader)
``theta, d, a, alpha`` standard DH table, one entry per joint: θ, α [deg or rad], d, a [m]
``types``              joint types, integers: 0 = revolute, 1 = prismatic (DQ_JointType order)
``lower_q_limit``      joint position limits [deg or rad for revolute, m for prismatic]
``upper_q_limit``
``lower_q_dot_limit``  joint velocity limits [deg/s or rad/s for revolute, m/s for prismatic]
``upper_q_dot_limit``
``reference_frame``    base pose, a unit dual quaternion ``[w, x, y, z, w', x', y', z']`` (m)
``effector``           flange-to-effector pose, same form
=====================  ======================================================================

Other keys are ignored, as the reader ignores them. Conversions, as in the reader: in ``"degree"``
mode θ and α are all converted (``v·π/180``, bit for bit the reader's ``deg2rad``), and of the four
limit vectors only the entries of revolute joints (type 0) are converted; prismatic entries stay in
metres and m/s. A frame may also be given, as DQ Robotics' ``DQ(VectorXd)`` reads it, with 4 numbers
(a quaternion), 3 (a pure quaternion), 6 (a pure dual quaternion) or 1 (a real); it must be unit to
``UNIT_TOLERANCE`` per coefficient (the reader's own check is 2e-12, so a file meant for it
too should carry full double precision), and is then normalised, as the reader does.

Stricter than the reader, which reads a missing key as an empty list and a non-number as 0: every
key above must be present, every number finite, the vectors one entry per joint, the limits ordered
(lower ≤ upper), each velocity range must contain 0 and no key may appear twice. Any violation raises :class:`RobotFileError`
with one line naming the file, the key and what is wrong.

The result's ``parameters`` is the ``6 + 4n + 6`` vector of :class:`~controller.kinematics.chain.DHChain`
(base and effector as ``(x, y, z, α, β, γ)``, see :func:`controller.kinematics.chain.xyz_rpy_from_pose`), so
``chain.fkm(q, parameters)`` equals ± DQ Robotics' ``fkm(q)`` of the same file.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller.kinematics import dq
from controller.kinematics.chain import DHChain, xyz_rpy_from_pose

__all__ = ["RobotFileError", "RobotModel", "load_robot", "UNIT_TOLERANCE"]

#: largest |normalize(x) − x| coefficient accepted for ``reference_frame`` / ``effector``
UNIT_TOLERANCE = 1e-6
ROBOT_TYPE = "DQ_SerialManipulatorDH"
ANGLE_MODES = ("degree", "rad")
DH_KEYS = ("theta", "d", "a", "alpha")
LIMIT_KEYS = ("lower_q_limit", "upper_q_limit", "lower_q_dot_limit", "upper_q_dot_limit")
FRAME_KEYS = ("reference_frame", "effector")
#: old names (DQ_JsonReader before its 2022 rename) -> current names, only for a hint in the message
_OLD_NAMES = {"robot_type": "type", "types": "joint_types"}


class RobotFileError(ValueError):
    """A robot file that cannot be read: the message names the file, the key and the problem."""


@dataclass(frozen=True)
class RobotModel:
    """One serial robot read from a DQ Robotics JSON file, in SI units.

    Attributes:
        name: the file's stem (``cobotta`` for ``rigs/robots/cobotta.json``).
        path: the file as given to :func:`load_robot`.
        chain: the DH chain (θ, α [rad], d, a [m], joint types 0 = revolute, 1 = prismatic).
        parameters: ``chain.parameters(base6, effector6)``, (6 + 4n + 6,) [m, rad].
        q_min, q_max: joint position limits (n,) [rad for revolute, m for prismatic].
        qd_min, qd_max: joint velocity limits (n,) [rad/s, m/s].
        reference_frame, effector: the file's unit dual quaternions (8,), normalised.
    """

    name: str
    path: Path
    chain: DHChain
    parameters: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    qd_min: np.ndarray
    qd_max: np.ndarray
    reference_frame: np.ndarray
    effector: np.ndarray

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.chain.n


# -- reading ----------------------------------------------------------------------------------------------
def _where(key: str, i: int | None = None) -> str:
    return f"key {key!r}" + ("" if i is None else f"[{i}]")


def _fail(src: str, where: str | None, what: str) -> RobotFileError:
    """``src: key 'k': what`` or, for an entry's value, ``src: key 'k'[i] = v what``."""
    if where is None:
        return RobotFileError(f"{src}: {what}")
    return RobotFileError(f"{src}: {where}{' ' if what.startswith('= ') else ': '}{what}")


def _num(v) -> str:
    return repr(float(v))


def _kind(v) -> str:
    kinds = {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null"}
    return kinds.get(type(v), "a number")


def _no_duplicates(pairs: list) -> dict:
    out: dict = {}
    for k, v in pairs:
        if k in out:
            raise ValueError(f"key {k!r} appears twice")
        out[k] = v
    return out


def _read(path: Path, src: str) -> dict:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise _fail(src, None, "no such file") from None
    except UnicodeDecodeError as e:
        raise _fail(src, None, f"not UTF-8 text (byte {e.start})") from None
    except OSError as e:
        raise _fail(src, None, f"cannot read ({e.strerror or type(e).__name__})") from None
    try:
        doc = json.loads(text, object_pairs_hook=_no_duplicates)
    except json.JSONDecodeError as e:
        raise _fail(src, None, f"not JSON: line {e.lineno}, column {e.colno}: {e.msg}") from None
    except ValueError as e:  # a duplicate key
        raise _fail(src, None, f"not a valid robot file: {e}") from None
    if not isinstance(doc, dict):
        raise _fail(src, None, f"the top level is {_kind(doc)}, expected a JSON object")
    return doc


def _get(doc: dict, src: str, key: str):
    if key not in doc:
        old = _OLD_NAMES.get(key)
        hint = f" (found {old!r}, its name before DQ_JsonReader's 2022 rename)" if old in doc else ""
        raise _fail(src, _where(key), "missing" + hint)
    return doc[key]


def _numbers(doc: dict, src: str, key: str) -> np.ndarray:
    """A non-empty list of finite numbers (booleans and strings refused) as float64."""
    v = _get(doc, src, key)
    if not isinstance(v, list):
        raise _fail(src, _where(key), f"expected a list of numbers, got {_kind(v)}")
    if not v:
        raise _fail(src, _where(key), "is empty")
    for i, e in enumerate(v):
        if isinstance(e, bool) or not isinstance(e, int | float):
            raise _fail(src, _where(key, i), f"= {json.dumps(e)} is not a number")
        if not math.isfinite(e):
            raise _fail(src, _where(key, i), f"= {e} is not finite")
    return np.array(v, dtype=np.float64)


def _choice(doc: dict, src: str, key: str, allowed: tuple, what: str) -> str:
    v = _get(doc, src, key)
    if not isinstance(v, str) or v not in allowed:
        raise _fail(src, _where(key), f"{json.dumps(v)} is not supported; {what}")
    return v


def _frame(doc: dict, src: str, key: str) -> np.ndarray:
    """A unit dual quaternion (8,), from 8 numbers or the shorter forms of ``DQ(VectorXd)``."""
    v = _numbers(doc, src, key)
    slots = {8: range(8), 6: (1, 2, 3, 5, 6, 7), 4: range(4), 3: (1, 2, 3), 1: (0,)}
    if v.size not in slots:
        raise _fail(src, _where(key), f"has {v.size} entries, expected 8 (w x y z w' x' y' z')")
    x = np.zeros(8)
    x[list(slots[v.size])] = v
    n_p = float(np.linalg.norm(x[:4]))
    if n_p == 0.0:
        raise _fail(src, _where(key), "not a unit dual quaternion (norm 0)")
    x_u = dq.normalize(x)
    if np.abs(x_u - x).max() > UNIT_TOLERANCE:
        dual = float(np.dot(x[:4], x[4:])) / n_p
        norm = f"{n_p:.6g}" + (f" + ε{dual:.3g}" if abs(dual) > UNIT_TOLERANCE else "")
        raise _fail(src, _where(key), f"not a unit dual quaternion (norm {norm}, tolerance {UNIT_TOLERANCE:g})")
    return x_u


def _joint_types(doc: dict, src: str, n: int) -> np.ndarray:
    v = _get(doc, src, "types")
    for i, e in enumerate(v if isinstance(v, list) else ()):
        if isinstance(e, bool) or not isinstance(e, int | float) or e not in (0, 1):
            raise _fail(src, _where("types", i),
                        f"= {json.dumps(e)} is not a joint type (0 = revolute, 1 = prismatic)")
    t = _numbers(doc, src, "types")
    _same_length(src, "types", t, n)
    return t.astype(int)


def _same_length(src: str, key: str, v: np.ndarray, n: int) -> None:
    if v.size != n:
        raise _fail(src, _where(key), f"has {v.size} entries, 'theta' has {n}")


def _deg2rad(v: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """DQ Robotics' ``deg2rad`` (``v·π/180``) on every entry, or only where ``mask`` is True."""
    out = v * math.pi / 180.0
    return out if mask is None else np.where(mask, out, v)


def _check_limits(src: str, raw: dict) -> None:
    """lower ≤ upper for positions and velocities, and 0 inside each velocity range (file units)."""
    for lo, hi in (("lower_q_limit", "upper_q_limit"), ("lower_q_dot_limit", "upper_q_dot_limit")):
        for i, (a, b) in enumerate(zip(raw[lo], raw[hi], strict=True)):
            if b < a:
                raise _fail(src, _where(hi, i), f"= {_num(b)} is below {lo}[{i}] = {_num(a)}")
    for key, sign in (("lower_q_dot_limit", 1.0), ("upper_q_dot_limit", -1.0)):
        for i, v in enumerate(raw[key]):
            if sign * v > 0:
                raise _fail(src, _where(key, i), f"= {_num(v)}: the velocity range must contain 0")


def load_robot(path) -> RobotModel:
    """Read a ``DQ_SerialManipulatorDH`` robot JSON file (see the module docstring) into a :class:`RobotModel`.

    Args:
        path: the file (str or Path); its stem becomes the model's ``name``.

    Raises:
        RobotFileError: missing or unreadable file, not JSON, or any key missing or malformed.
    """
    path = Path(path)
    src = str(path)
    doc = _read(path, src)
    _choice(doc, src, "robot_type", (ROBOT_TYPE,), f"only {ROBOT_TYPE!r} (standard DH) is")
    mode = _choice(doc, src, "angle_mode", ANGLE_MODES, "DQ_JsonReader accepts 'degree' or 'rad'")
    raw = {"theta": _numbers(doc, src, "theta")}
    n = raw["theta"].size
    for key in (*DH_KEYS[1:], *LIMIT_KEYS):
        raw[key] = _numbers(doc, src, key)
        _same_length(src, key, raw[key], n)
    types = _joint_types(doc, src, n)
    _check_limits(src, raw)
    frames = {key: _frame(doc, src, key) for key in FRAME_KEYS}

    conv = dict(raw)
    if mode == "degree":
        revolute = types == 0
        conv["theta"], conv["alpha"] = _deg2rad(raw["theta"]), _deg2rad(raw["alpha"])
        for key in LIMIT_KEYS:
            conv[key] = _deg2rad(raw[key], revolute)
    chain = DHChain(conv["theta"], conv["d"], conv["a"], conv["alpha"], types)
    base6, effector6 = (xyz_rpy_from_pose(frames[k]) for k in FRAME_KEYS)
    parameters = chain.parameters(base6, effector6)
    for arr in (parameters, *(conv[k] for k in LIMIT_KEYS), *frames.values()):
        arr.setflags(write=False)
    q_min, q_max, qd_min, qd_max = (conv[k] for k in LIMIT_KEYS)
    return RobotModel(path.stem, path, chain, parameters, q_min, q_max, qd_min, qd_max,
                      frames["reference_frame"], frames["effector"])
