"""Rig descriptions read from files: robots in DQ Robotics' JSON format (:mod:`.robot_json`)."""

from controller.rig.robot_json import RobotFileError, RobotModel, load_robot, xyz_rpy_from_pose

__all__ = ["RobotFileError", "RobotModel", "load_robot", "xyz_rpy_from_pose"]
