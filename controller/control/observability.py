r"""Which parameters the camera can see: the stacked, projected measurement Jacobian over a run.

The adaptation moves â only in ``null(N_â)`` (eq. complementary_jacobian), so what one measurement can
correct is the row space of ``J_ŷ,â P_N`` with ``P_N = I − N_â⁺ N_â``. Stacking these (4, n) blocks over
the measurements of a run gives the map from a parameter change to the changes of all those
measurements; its numerical rank is the number of parameter directions the run can identify, its right
null space the directions no measurement of the run sees.

Units: parameters are scaled by their prior half-widths σ (``ā = a / σ``), so a column is the change of
the unit line ŷ [rad, ≈ angle for small changes] per σ of that parameter, and the stack is divided by
√(measurements) (singular values: RMS per measurement). One measurement has rank ≤ 2: ŷ is a unit pure
quaternion, so its scalar row is 0 and ŷ·ŷ̇ = 0.

Numerical rank: the singular values above ``rtol × s_max`` (default rtol 1e-6, far above round-off,
~1e-14 × s_max) and above 1e-12 rad per σ (``ROUND_OFF``: R1's columns, zero but for round-off). Over a run the spectrum decays without a clear gap, so :func:`run_observability` also
counts the directions above absolute tolerances in pixels (what the camera resolves; see
docs/results/adaptation_subset.md).
"""

from __future__ import annotations

import numpy as np

from controller.control.measurement_model import complementary_jacobian, measurement_jacobian
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import PARAMETER_KINDS, parameter_kinds

__all__ = ["parameter_groups", "projected_measurement_jacobian", "stacked_jacobian", "analyse", "run_observability"]

_EFFECTOR = {"R1": "drill", "R2": "camera"}
ROUND_OFF = 1e-12  # rad per σ: the stack's entries are unit-line components (O(1e-2)) computed to ~1e-16


def parameter_groups() -> np.ndarray:
    """Label (88,) of each parameter: branch and kind, e.g. ``R2.dh_length``, ``R2.camera_rotation``
    (R2's effector = the camera extrinsics), ``R1.drill_translation`` (R1's effector = the drill tip)."""
    out = []
    for branch in ("R1", "R2"):
        for k in parameter_kinds():
            name = PARAMETER_KINDS[k].replace("effector", _EFFECTOR[branch])
            out.append(f"{branch}.{name}")
    return np.array(out)


def projected_measurement_jacobian(J_y: np.ndarray, N_a: np.ndarray) -> np.ndarray:
    """``J_ŷ,â P_N`` (4, n): J_y (4, n) on the null space of N_a (m, n), ``P_N = I − N_a⁺ N_a``."""
    P = np.eye(J_y.shape[1]) - np.linalg.pinv(N_a) @ N_a
    return J_y @ P


def stacked_jacobian(platform, samples, mask=None, sigma=None) -> np.ndarray:
    """The projected measurement Jacobians of ``samples`` ``[(q (16,), â (88,)), ...]`` stacked, (4 k, n).

    ``mask`` (88,) bool: the adapted parameters (their columns, and N_â restricted to them, as the
    reduced QP sees it; None: all 88); ``sigma`` (88,): column scales (None: 1); divided by √k.
    """
    mask = np.ones(88, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    scale = np.ones(88) if sigma is None else np.asarray(sigma, dtype=np.float64)
    if not samples:
        raise ValueError("samples: at least one (q, a_hat) measurement is needed")
    blocks = []
    for q, a_hat in samples:
        m = evaluate_model(platform, q, a_hat, parameters=True)
        J = measurement_jacobian(m)[:, mask] * scale[mask]
        N = complementary_jacobian(m)[:, mask] * scale[mask]
        blocks.append(projected_measurement_jacobian(J, N))
    return np.vstack(blocks) / np.sqrt(len(samples))


def analyse(J: np.ndarray, labels, rtol: float = 1e-6, atol: float | None = None, floor: float = 0.0) -> dict:
    """Rank, singular values, condition and the unobservable share per group of a stack ``J`` (r, n).

    Rank: the singular values above ``atol``, or, when None, above ``max(rtol × s_max, floor)`` (``floor``:
    the round-off level, so that a stack that is zero but for round-off has rank 0).

    ``labels`` (n,): the group of each column. Per group: ``unobservable`` = mean over its columns e_i of
    ‖P_null e_i‖² (1: every parameter of the group is invisible, 0: each is fully in the observable
    row space); ``observable_dims`` = the rank of the group's own columns (how many of its directions
    the run sees, whatever the other groups do).
    """
    if not rtol > 0:
        raise ValueError(f"rtol must be > 0, got {rtol}")
    if atol is not None and not atol > 0:
        raise ValueError(f"atol must be > 0, got {atol}")
    labels = np.asarray(labels)
    n = J.shape[1]
    if labels.shape != (n,):
        raise ValueError(f"labels: one per column ({n}), got {labels.shape}")
    _, s, Vt = np.linalg.svd(J, full_matrices=True)
    s_max = float(s[0]) if s.size else 0.0
    tol = max(rtol * s_max, floor) if atol is None else atol
    rank = int(np.sum(s > tol))
    null = Vt[rank:].T  # (n, n − rank) orthonormal basis of the unobservable directions
    share = np.sum(null**2, axis=1)  # ‖P_null e_i‖² per column
    groups = {}
    for g in dict.fromkeys(labels):  # in first-seen order
        cols = labels == g
        sg = np.linalg.svd(J[:, cols], compute_uv=False)
        groups[str(g)] = {"n": int(cols.sum()), "unobservable": float(share[cols].mean()),
                          "observable_dims": int(np.sum(sg > tol))}
    return {
        "rows": int(J.shape[0]), "columns": int(n), "rtol": rtol, "tolerance": tol,
        "rank": rank, "nullity": n - rank,
        "singular_values": [float(v) for v in s],
        "condition_observable": float(s_max / s[rank - 1]) if rank else None,
        "rank_at": {f"{r:g}": int(np.sum(s > r * s_max)) for r in (1e-12, 1e-9, 1e-6, 1e-3, 1e-2)},
        "groups": groups,
    }


def run_observability(platform, samples, mask=None, sigma=None, rtol: float = 1e-6,
                      focal_px: float | None = None) -> dict:
    """:func:`analyse` of a run's ``samples`` (see :func:`stacked_jacobian`), with the sample count.

    ``focal_px`` (the camera's fx [px/rad]): also ``visible``, the rank and unobservable shares at the
    absolute tolerances of 1 and 0.1 px: the directions along which one σ of parameter error moves the
    tip's image by more than that (RMS over the samples).
    """
    mask = np.ones(88, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    J = stacked_jacobian(platform, samples, mask, sigma)
    labels = parameter_groups()[mask]
    out = {"samples": len(samples), "scaled_by_sigma": sigma is not None,
           **analyse(J, labels, rtol, floor=ROUND_OFF)}
    if focal_px is not None:
        out["visible"] = {}
        for px in (1.0, 0.1):
            a = analyse(J, labels, atol=px / focal_px)
            out["visible"][f"{px:g}px"] = {"rank": a["rank"],
                                           "unobservable": {g: v["unobservable"] for g, v in a["groups"].items()}}
    return out
