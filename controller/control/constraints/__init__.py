"""Constraint families: each returns VFI rows in joint space and, on request, parameter space."""

from controller.control.constraints.base import Constraint, VFIRows, merge_collision_specs, stack_rows
from controller.control.constraints.environment import StageCollision
from controller.control.constraints.focus import FocusBand
from controller.control.constraints.fov import FieldOfViewCone
from controller.control.constraints.joint_limits import JointPositionLimits, JointVelocityLimits
from controller.control.constraints.robots import RobotCollision

__all__ = [
    "Constraint", "FieldOfViewCone", "FocusBand", "JointPositionLimits", "JointVelocityLimits",
    "RobotCollision", "StageCollision", "VFIRows", "default_constraints", "merge_collision_specs", "stack_rows",
]


def default_constraints(platform, **gains):
    """The paper's constraint set with documented default gains [1/s]."""
    return [
        JointPositionLimits(platform, eta=gains.get("joint", 1.0)),
        StageCollision(platform, eta=gains.get("stage", 2.0)),
        RobotCollision(eta=gains.get("robots", 2.0)),
        FieldOfViewCone(eta=gains.get("fov", 5.0)),
        FocusBand(eta=gains.get("focus", 2.0)),
    ]
