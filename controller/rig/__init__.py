"""Rig descriptions read from files: a lab's platform in a TOML rig file (:mod:`.rig_file`), its robots in
DQ Robotics' JSON format (:mod:`.robot_json`), its camera in a ROS camera_info YAML (:mod:`.camera_info`),
and the platform, intrinsics and bounds built from it (:mod:`.build`)."""

from controller.rig.build import (
    branch_from_spec,
    intrinsics_from_rig,
    make_platform_from_rig,
    mismatch_from_rig,
    parameter_bounds_from_rig,
    prior_half_widths,
)
from controller.rig.camera_info import CameraInfo, CameraInfoError, load_camera_info
from controller.rig.rig_file import Rig, RigFileError, load_rig
from controller.rig.robot_json import RobotFileError, RobotModel, load_robot

__all__ = ["CameraInfo", "CameraInfoError", "Rig", "RigFileError", "RobotFileError", "RobotModel",
           "branch_from_spec", "intrinsics_from_rig", "load_camera_info", "load_rig", "load_robot",
           "make_platform_from_rig", "mismatch_from_rig", "parameter_bounds_from_rig", "prior_half_widths"]
