r"""Adapting a subset of the 88 parameters: the adaptation QP reduced to the adapted columns.

The paper adapts "the parameters of R2 arms, including camera extrinsics" (Section "Experiments and
results"); this controller adapts all 88 ``[a1 (44, R1); a2 (44, R2)]`` by default. With a subset the
parameters not adapted keep their current (nominal) values, ``ȧ_i = 0``, which is imposed by solving
the adaptation QP over the adapted columns only:

- the cost ``‖J_ŷ,â ȧ + η_a ỹ‖² + ‖Λ_a ȧ‖²`` keeps the adapted rows and columns of H and g;
- ``N_â ȧ = 0``: the columns of the adapted parameters; a row that is zero on all of them is dropped
  (N_â,1 = [J_t1,a 0] lives on R1's columns, N_â,2 on R2's), so the reduced equality rows keep full
  row rank;
- the Lyapunov row ``x̃ᵀ J_x,â ȧ ≤ 0`` and the parameter-space VFIs keep their adapted columns: with the
  other entries of ȧ zero the reduced rows give the same products as the full ones;
- box bounds: the adapted entries.

Extra columns after the 88 (the intrinsics' ĉ, ``intrinsics_adaptation.py``) are always adapted.

Named subsets (``fovcam experiment --adapt``): ``all`` (88), ``r2`` (R2's 44: base, DH, camera
extrinsics; the paper's choice), ``r1`` (R1's 44: base, DH, drill-tip offset), ``camera`` (R2's effector
= the camera extrinsics, 6).
"""

from __future__ import annotations

import numpy as np

from controller.kinematics.platform import parameter_kinds

__all__ = ["ADAPT_SUBSETS", "ParameterSubset", "adapted_mask"]

ADAPT_SUBSETS = ("all", "r2", "r1", "camera")
N_BRANCH = 44  # parameters per branch: base (6) + 8 joints × 4 + effector (6)


def adapted_mask(name: str) -> np.ndarray:
    """Boolean mask (88,) of the parameters the named subset adapts (``ADAPT_SUBSETS``)."""
    r2 = np.arange(2 * N_BRANCH) >= N_BRANCH
    kinds = np.concatenate([parameter_kinds(), parameter_kinds()])
    masks = {"all": np.ones(2 * N_BRANCH, dtype=bool), "r2": r2, "r1": ~r2, "camera": r2 & (kinds >= 4)}
    if name not in masks:
        raise ValueError(f"adapt must be one of {ADAPT_SUBSETS}, got {name!r}")
    return masks[name]


class ParameterSubset:
    """The reduction of the adaptation QP to the parameters ``mask`` (88,) marks as adapted.

    Attributes:
        mask: (88,) bool, the adapted parameters.
        cols: indices of the adapted parameters (n,).
        eq_rows: rows of N_â (4, 88) kept: 0–2 (N_â,1, R1's tip) when an R1 parameter is adapted, 3
            (N_â,2, rotation about the line) when an R2 one is.
    """

    def __init__(self, mask):
        mask = np.asarray(mask)
        if mask.shape != (2 * N_BRANCH,) or mask.dtype != bool:
            raise ValueError(f"adapted: a boolean mask of shape (88,), got {mask.dtype} {mask.shape}")
        if not mask.any():
            raise ValueError("adapted: at least one parameter must be adapted")
        self.mask = mask.copy()
        self.mask.setflags(write=False)
        self.cols = np.flatnonzero(mask)
        self.eq_rows = np.array([0, 1, 2] * bool(mask[:N_BRANCH].any()) + [3] * bool(mask[N_BRANCH:].any()))

    @property
    def n(self) -> int:
        return int(self.cols.size)

    @property
    def n_eq(self) -> int:
        return int(self.eq_rows.size)

    def columns(self, n_extra: int = 0) -> np.ndarray:
        """Indices of the QP's variables that are solved for: the adapted parameters, then the ``n_extra`` after 88."""
        return np.concatenate([self.cols, 2 * N_BRANCH + np.arange(n_extra)])

    def reduce(self, H, g, N_a, C, lyap, lb, ub):
        """The adaptation QP's data (full: ``88 + n_extra`` variables) restricted to the adapted ones."""
        c = self.columns(H.shape[0] - 2 * N_BRANCH)
        return (H[np.ix_(c, c)], g[c], N_a[np.ix_(self.eq_rows, c)], C[:, c], lyap[c], lb[c], ub[c])

    def reduce_low_rank(self, d, W, g, N_a, C, lyap, lb, ub):
        """As :meth:`reduce` for a Hessian given as ``diag(d) + WᵀW`` (``d`` (n,), ``W`` (k, n))."""
        c = self.columns(d.shape[0] - 2 * N_BRANCH)
        return (*self.reduce_objective(d, W, g, N_a), C[:, c], lyap[c], lb[c], ub[c])

    def reduce_objective(self, d, W, g, N_a):
        """The cost's and the equalities' part of :meth:`reduce_low_rank`: ``(d, W, g, N_a)`` reduced."""
        c = self.columns(d.shape[0] - 2 * N_BRANCH)
        return d[c], W[:, c], g[c], N_a[np.ix_(self.eq_rows, c)]

    def expand(self, z, n: int) -> np.ndarray:
        """The full ȧ (n,) of a reduced solution ``z``: zero for the parameters not adapted."""
        out = np.zeros(n)
        out[self.columns(n - 2 * N_BRANCH)] = z
        return out
