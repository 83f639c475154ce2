"""Constraint families: each returns VFI rows in joint space and, on request, parameter space."""

from controller.control.constraints.base import Constraint, VFIRows, merge_collision_specs, stack_rows
from controller.control.constraints.environment import StageCollision
from controller.control.constraints.focus import FocusBand
from controller.control.constraints.fov import FieldOfViewCone
from controller.control.constraints.joint_limits import JointPositionLimits, JointVelocityLimits
from controller.control.constraints.robots import RobotCollision
from controller.kinematics.camera import DEFAULT_VIEW

__all__ = [
    "Constraint", "FieldOfViewCone", "FocusBand", "JointPositionLimits", "JointVelocityLimits",
    "RobotCollision", "StageCollision", "VFIRows", "collision_spec", "default_constraints", "merge_collision_specs", "stack_rows",
]


def default_constraints(platform, view=None, **gains):
    """The paper's constraint set with documented default gains [1/s]; the FoV cone and the focus band of
    ``view`` (a :class:`~controller.kinematics.camera.ViewLimits`; None: the paper's)."""
    view = view or DEFAULT_VIEW
    return [
        JointPositionLimits(platform, eta=gains.get("joint", 1.0)),
        StageCollision(platform, eta=gains.get("stage", 2.0)),
        RobotCollision(eta=gains.get("robots", 2.0)),
        FieldOfViewCone(view.theta_safe, eta=gains.get("fov", 5.0)),
        FocusBand(view.focus_distance, view.focus_band, eta=gains.get("focus", 2.0)),
    ]


def collision_spec(platform) -> tuple:
    """The platform's stage rows (both robots) and robot-robot rows in one collision-kernel spec, in that
    order: what the collision metric checks (``model.collision_rows(collision_spec(P))[0].min() < 0``)."""
    return merge_collision_specs([StageCollision(platform), RobotCollision()])
