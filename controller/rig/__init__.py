"""Rig descriptions read from files: a lab's platform in a TOML rig file (:mod:`.rig_file`), its robots in
DQ Robotics' JSON format (:mod:`.robot_json`), its camera in a ROS camera_info YAML (:mod:`.camera_info`),
and the platform, intrinsics and bounds built from it (:mod:`.build`).

The names below are loaded on first use (PEP 562), so importing one light module, e.g.
:mod:`.camera_info` in the console, does not load the kinematics (numba) that :mod:`.build` needs.
"""

import importlib

_WHERE = {
    "branch_from_spec": "build", "intrinsics_from_rig": "build", "make_platform_from_rig": "build",
    "mismatch_from_rig": "build", "parameter_bounds_from_rig": "build", "prior_half_widths": "build",
    "CameraInfo": "camera_info", "CameraInfoError": "camera_info", "load_camera_info": "camera_info",
    "Rig": "rig_file", "RigFileError": "rig_file", "load_rig": "rig_file",
    "RobotFileError": "robot_json", "RobotModel": "robot_json", "load_robot": "robot_json",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    globals()[name] = value
    return value
