r"""Vector-field-inequality rows shared by every constraint family.

Each family returns :class:`VFIRows`: values ``h`` that must stay ≥ 0 (distance minus safe
distance for a forbidden zone, safe distance minus distance for a safe zone, in the family's own
units), their Jacobians in joint space (m, 16) and, on request, in parameter space (m, 88), and a
gain η [1/s]. The joint-space rows are ``−J_q q̇ ≤ η h`` (Marinho et al. 2019, residual 0 because
both robots are in the QP); the parameter-space rows (the paper's B_a) are ``−J_a ȧ ≤ η_a h``
with ``η_a = parameter_fraction · η`` (Marinho & Adorno 2022 split the VFI budget between joint
and parameter motion).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from controller.kinematics.model import ModelState

__all__ = ["VFIRows", "Constraint", "stack_rows", "check_gain", "merge_collision_specs"]


class VFIRows(NamedTuple):
    """Rows of one constraint family.

    Attributes:
        family: name used in metrics ("joint_limits", "stage", "robots", "fov", "focus").
        h: (m,) values that must stay ≥ 0 (units of the family).
        J_q: (m, 16) Jacobian of h in joint space.
        J_a: (m, 88) Jacobian of h in parameter space, or None.
        eta: (m,) VFI gains [1/s].
    """

    family: str
    h: np.ndarray
    J_q: np.ndarray
    J_a: np.ndarray | None
    eta: np.ndarray


class Constraint(Protocol):
    family: str
    n_rows: int

    def rows(self, model: ModelState, parameters: bool = False) -> VFIRows: ...


def check_gain(eta: float, name: str = "eta") -> float:
    if not (np.isfinite(eta) and eta > 0):
        raise ValueError(f"{name} must be a finite gain > 0 [1/s], got {eta}")
    return float(eta)


def stack_rows(rows: list[VFIRows], parameters: bool = False) -> tuple:
    """Stack families into ``(A_q, b_q)`` for ``A_q q̇ ≤ b_q`` and, if asked, ``(A_a, h, eta)``."""
    if not rows:
        empty = np.zeros(0)
        return (np.zeros((0, 16)), empty) if not parameters else (np.zeros((0, 16)), empty, np.zeros((0, 88)), empty, empty)
    h = np.concatenate([r.h for r in rows])
    eta = np.concatenate([r.eta for r in rows])
    A_q = -np.concatenate([r.J_q for r in rows])
    b_q = eta * h
    if not parameters:
        return A_q, b_q
    A_a = -np.concatenate([r.J_a for r in rows])
    return A_q, b_q, A_a, h, eta


def merge_collision_specs(families) -> tuple:
    """One collision-kernel spec for several families (StageCollision, RobotCollision), so that
    ``model.collision_rows(spec)`` evaluates all their rows in one compiled pass (rows in order)."""
    return tuple(np.concatenate(parts) for parts in zip(*(f.spec for f in families), strict=False))
