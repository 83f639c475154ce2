r"""Write a calibrated camera mount into a rig file: ``[branches.camera] effector``, the rest untouched.

The rig file (``docs/rig.md``) writes the effector as a one-line inline table,
``effector = { translation_m = [...], euler_xyz_deg = [...] }``; that line is replaced (its comment
kept after a note of where the value came from) and every other byte of the file stays. The new
file is read back with :func:`~controller.rig.rig_file.load_rig` before it replaces the old one
(a temporary file beside it, then ``os.replace``): a file that would not load is never written.

The rig's effector follows the arm file's own ``effector`` (identity in the shipped robot files),
so the calibrated flange → camera pose is written as ``arm effector⁻¹ · X``.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

import numpy as np

from controller.calibration.board import CalibrationError

__all__ = ["effector_line", "write_camera_effector"]

_HEADER = re.compile(r"^\s*\[([^\[\]]+)\]\s*(#.*)?$")
_EFFECTOR = re.compile(r"^(\s*)effector\s*=\s*\{[^}]*\}\s*(#.*)?$")


def effector_line(translation_m, euler_deg, note: str = "") -> str:
    """The rig file's ``effector = {...}`` line of ``translation_m`` (3,) [m], ``euler_deg`` (3,) [deg]."""
    line = (f"effector = {{ translation_m = [{', '.join(repr(float(v)) for v in translation_m)}], "
            f"euler_xyz_deg = [{', '.join(repr(float(v)) for v in euler_deg)}] }}")
    return line + (f"  # {note}" if note else "")


def _camera_effector_index(lines: list[str], path: Path) -> int:
    section = None
    for i, line in enumerate(lines):
        m = _HEADER.match(line)
        if m:
            section = m.group(1).strip()
        elif section == "branches.camera" and re.match(r"^\s*effector\s*=", line):
            if not _EFFECTOR.match(line):
                raise CalibrationError(f"--write-rig: {path}: line {i + 1}: [branches.camera] effector is not a "
                                       "one-line { translation_m, euler_xyz_deg } table; write it by hand")
            return i
    raise CalibrationError(f"--write-rig: {path}: no one-line [branches.camera] effector = {{...}}; write it by hand")


def write_camera_effector(path, X, note: str = "") -> tuple[np.ndarray, np.ndarray]:
    """Set the rig file's camera effector to the flange → camera optical frame pose ``X`` (a unit dual
    quaternion (8,), the rig's frame: optical axis −k); returns the ``(translation [m], euler [deg])``
    written.

    Raises:
        CalibrationError: the file does not read or load as a rig, has no one-line camera effector, or
            cannot be written; nothing is changed then.
    """
    from controller.kinematics import dq
    from controller.kinematics.chain import pose_from_xyz_rpy, xyz_rpy_from_pose
    from controller.rig.rig_file import RigFileError, load_rig

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
        rig = load_rig(path)
    except OSError as e:
        raise CalibrationError(f"--write-rig: {path}: cannot read ({e.strerror or type(e).__name__})") from None
    except RigFileError as e:
        raise CalibrationError(f"--write-rig: {e}") from None
    arm = rig.r2.robot
    X_rig = dq.mul(dq.conj(arm.effector), X) if np.any(arm.parameters[-6:] != 0) else np.asarray(X, float)
    v = xyz_rpy_from_pose(X_rig)
    trans, euler = v[:3], np.rad2deg(v[3:])
    lines = text.splitlines(keepends=True)
    i = _camera_effector_index(lines, path)
    m = _EFFECTOR.match(lines[i].rstrip("\r\n"))
    old_comment = re.sub(r"^fovcam calibrate handeye \([^)]*\) from [^;]*(; )?", "",  # an earlier result's note
                         (m.group(2) or "").lstrip("# ").strip())
    end = lines[i][len(lines[i].rstrip("\r\n")):]
    lines[i] = m.group(1) + effector_line(trans, euler, "; ".join(s for s in (note, old_comment) if s)) + end
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".toml", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write("".join(lines))
        os.chmod(tmp, path.stat().st_mode & 0o7777)
        written = load_rig(tmp).r2.effector
        np.testing.assert_allclose(pose_from_xyz_rpy(written), pose_from_xyz_rpy(v), atol=1e-12)
        os.replace(tmp, path)
    except (OSError, RigFileError, AssertionError) as e:
        Path(tmp).unlink(missing_ok=True)
        raise CalibrationError(f"--write-rig: {path}: not written ({str(e).splitlines()[0]})") from None
    return trans, euler
