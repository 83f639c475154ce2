r"""Fixed-size dense QP on proxsuite, warm started each call.

Problem form (proxsuite): ``min ½ zᵀ H z + gᵀ z`` s.t. ``A z = b``, ``l ≤ C z ≤ u``,
``l_box ≤ z ≤ u_box``. Dimensions are fixed at construction; every call re-sends the matrices
and warm starts from the previous solution.

Warm-start trap (measured on proxsuite's dense solver): after many jumpy problems its inner penalty
``mu_in`` decays to 1e-6 and solves silently take ~20 iterations instead of 3. We watch the
iteration count and restore the penalties (``mu_in``) when it climbs; after a failure we start fresh.

Two subclasses try an exact answer first and keep proxsuite for the rest: :class:`EqualityFirstQP`
(the adaptation QP: low-rank Hessian, equalities, closed form) and :class:`ActiveSetQP` (the task QP:
a working set from the unconstrained optimum).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controller.control._proxsuite import proxsuite
from controller.control._qp_kernels import active_set_qp, eq_low_rank
from controller.kinematics._task_kernels import all_finite

__all__ = ["DenseQP", "EqualityFirstQP", "ActiveSetQP", "QPResult", "NoSolution", "equality_qp_low_rank", "low_rank_hessian"]

_INF = 1e20
_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED


class NoSolution(RuntimeError):
    """The QP was infeasible, hit its iteration limit, or produced non-finite numbers."""


class QPResult(NamedTuple):
    z: np.ndarray
    status: str  # "solved" | "failed"
    iterations: int


class DenseQP:
    """A dense QP of fixed dimensions.

    Args:
        n: variables; n_eq: equality rows; n_in: inequality rows (one-sided rows use l = −1e20).
        eps_abs: absolute tolerance.
        max_iter: iteration cap per solve.
        reinit_iterations: restore the penalties when a warm solve needs more iterations.
        eps_primal_inf: proxsuite's primal-infeasibility threshold (lower it for problems known
            to be feasible, e.g. the adaptation QP where ȧ = 0 always is).
    """

    def __init__(self, n: int, n_eq: int, n_in: int, *, eps_abs: float = 1e-6, max_iter: int = 200,
                 reinit_iterations: int = 15, eps_primal_inf: float = 1e-4):
        self.n, self.n_eq, self.n_in = n, n_eq, n_in
        self.eps_abs = eps_abs
        self.max_iter = max_iter
        self.reinit_iterations = reinit_iterations
        self.eps_primal_inf = eps_primal_inf
        self._qp, self._fresh = self._new(), True  # allocated here, not in the first (timed) solve
        self._reset_mu = False
        self._status = None
        self._sent = (None, None, None)
        self._empty_eq = (np.zeros((0, n)), np.zeros(0))
        self._empty_in = (np.zeros((0, n)), np.zeros(0))
        self._l_free = np.full(n_in, -_INF)
        self._box_free = (np.full(n, -_INF), np.full(n, _INF))
        self.solves = 0
        self.reinits = 0

    def _new(self):
        qp = proxsuite.proxqp.dense.QP(self.n, self.n_eq, self.n_in, True)
        qp.settings.eps_abs = self.eps_abs
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = self.max_iter
        qp.settings.verbose = False
        qp.settings.eps_primal_inf = self.eps_primal_inf
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        return qp

    def reset(self) -> None:
        """Drop the warm start (after a discontinuity): the next solve starts from a new solver."""
        self._qp, self._fresh = self._new(), True

    def _check_shapes(self, A, C) -> None:
        n = self.n
        if A.shape != (self.n_eq, n) or C.shape != (self.n_in, n):
            raise ValueError(f"QP expects A ({self.n_eq}, {n}) and C ({self.n_in}, {n}); got {A.shape}, {C.shape}")

    def solve(self, H, g, A=None, b=None, C=None, u=None, l=None, lb=None, ub=None) -> QPResult:
        """Solve; on failure returns status "failed" and z = 0 (never NaN).

        Arrays that are the same objects as in the previous call (constant bounds) are not re-sent.
        """
        n = self.n
        if A is None:
            A, b = self._empty_eq
        if C is None:
            C, u = self._empty_in
        if l is None:
            l = self._l_free
        lb = self._box_free[0] if lb is None else lb
        ub = self._box_free[1] if ub is None else ub
        self._check_shapes(A, C)
        # one finiteness check for the data that change every call (a NaN or inf anywhere makes its sum
        # non-finite); bounds are checked by proxsuite's result check below
        if not (all_finite(H, g, C, u) and all_finite(A, b, A, b)):
            return QPResult(np.zeros(n), "failed", 0)
        if self._fresh:
            self._qp.init(H, g, A, b, C, l, u, lb, ub)
            self._fresh = False
        else:
            same = self._sent
            kw = {} if not self._reset_mu else {"mu_in": 1e-3, "mu_eq": 1e-5}
            if self.n_eq:
                kw.update(A=A, b=b)
            if l is not same[0]:
                kw["l"] = l
            if lb is not same[1] or ub is not same[2]:
                kw.update(l_box=lb, u_box=ub)
            self._qp.update(H=H, g=g, C=C, u=u, **kw)
        self._sent = (l, lb, ub)
        self._qp.solve()
        res = self._qp.results
        it = int(res.info.iter)
        status = res.info.status
        x = res.x
        ok = status == _SOLVED and np.isfinite(x.sum())
        self.solves += 1
        self._reset_mu = False
        if ok:
            self._status = _SOLVED
            z = np.array(x)
            if it > self.reinit_iterations:
                self._reset_mu = True  # restore the ALM penalties on the next update (warm-start trap)
                self.reinits += 1
            return QPResult(z, "solved", it)
        self._status = status
        self.reset()  # a fresh solver after a failure
        self.reinits += 1
        return QPResult(np.zeros(n), "failed", it)

    @property
    def last_status(self) -> str:
        """proxsuite's status of the last solve, e.g. "PROXQP_SOLVED" ("not run" before the first)."""
        return "not run" if self._status is None else str(self._status).rsplit(".", 1)[-1]


def low_rank_hessian(d, W) -> np.ndarray:
    """``diag(d) + WᵀW`` (n, n), formed: ``d`` (n,), ``W`` (k, n)."""
    H = W.T @ W
    H[np.diag_indices_from(H)] += d
    return H


def equality_qp_low_rank(d, W, g, A, b) -> np.ndarray | None:
    r"""``argmin ½ zᵀ (diag(d) + WᵀW) z + gᵀz  s.t.  A z = b`` in closed form, or None (singular, non-finite).

    ``d`` (n,) > 0, ``W`` (k, n) with k ≪ n (the adaptation QP: ``d`` its damping, ``W = √2 J_ŷ,â``),
    ``A`` (m, n), ``b`` (m,). Scaled by ``S = diag(d)^(-1/2)`` the Hessian is ``I + VᵀV`` (``V = W S``),
    whose inverse is ``I − Vᵀ (I + V Vᵀ)⁻¹ V`` (Woodbury: a k×k solve); then the KKT solution
    ``z = z0 − Y λ`` with ``z0 = −H⁻¹g``, ``Y = H⁻¹Aᵀ``, ``(A Y) λ = A z0 − b``. O(n k²), no n×n matrix
    (compiled: ``_qp_kernels.eq_low_rank``).
    """
    try:
        z = eq_low_rank(d, W, g, A, np.zeros(A.shape[0]) if b is None else b)
    except np.linalg.LinAlgError:
        return None
    return z if np.isfinite(z).all() else None


class EqualityFirstQP(DenseQP):
    """A :class:`DenseQP` whose Hessian is ``diag(d) + WᵀW`` (low rank plus positive diagonal). It first
    solves the problem with its equalities only, in closed form (:func:`equality_qp_low_rank`), and
    keeps that solution when it satisfies every inequality and box row: then it is the QP's exact
    optimum (the problem is convex and no other row is active). Otherwise proxsuite solves it.

    ``tol``: the slack allowed on the inequality and box rows (default: proxsuite's own ``eps_abs``).
    ``fast`` counts the solves taken in closed form.
    """

    def __init__(self, n: int, n_eq: int, n_in: int, *, tol: float | None = None, **kw):
        super().__init__(n, n_eq, n_in, **kw)
        self.tol = self.eps_abs if tol is None else tol
        self.fast = 0

    def solve_low_rank(self, d, W, g, A, b, C=None, u=None, lb=None, ub=None) -> QPResult:
        """Solve with ``H = diag(d) + WᵀW``; arguments as in :meth:`DenseQP.solve` (rows ``C z ≤ u``)."""
        return self.solve_low_rank_from(equality_qp_low_rank(d, W, g, A, b), d, W, g, A, b, C, u, lb, ub)

    def solve_low_rank_from(self, z_eq, d, W, g, A, b, C=None, u=None, lb=None, ub=None) -> QPResult:
        """:meth:`solve_low_rank` given its closed form ``z_eq = equality_qp_low_rank(d, W, g, A, b)``
        (None: singular), computed earlier: the adaptation does it in the tick before the rows."""
        z = z_eq
        if z is not None:
            tol = self.tol
            if ((C is None or bool(np.all(C @ z <= u + tol)))
                    and (lb is None or bool(np.all(z >= lb - tol))) and (ub is None or bool(np.all(z <= ub + tol)))):
                self.solves += 1
                self.fast += 1
                return QPResult(z, "solved", 0)
        return self.solve(low_rank_hessian(d, W), g, A=A, b=b, C=C, u=u, lb=lb, ub=ub)


class ActiveSetQP(DenseQP):
    """A :class:`DenseQP` without equality rows (positive definite ``H``, rows ``C z ≤ u``, bounds) solved
    exactly by a compiled working-set method (``_qp_kernels.active_set_qp``): it starts from the
    unconstrained minimiser ``z = −H⁻¹g``, which is the answer when no row or bound is active, and adds
    violated rows or bounds and drops members with a negative multiplier until the KKT conditions hold
    within ``tol`` (default ``eps_abs``). proxsuite solves the problems it gives up on (``max_changes``
    working-set changes, a singular system) and the ones with a lower row bound ``l``.

    Besides the time, this is the more accurate answer for an ill-conditioned cost. The task QP's
    Hessian has eigenvalues from (1 − β)·2λ² = 2·10⁻⁷ (R2's damping) to ≈ 2; proxsuite stops when its
    residuals are below ``eps_abs`` = 10⁻⁶, which in those flat directions leaves z up to 10⁻⁶ / 2·10⁻⁷
    from the optimum, and after a warm start it often returns the previous z after 0 iterations
    (measured on a 20 s adaptive run: R2 joint rates up to 0.22 rad/s from −H⁻¹g, median 10⁻⁵; on the
    first ticks of a run, with one joint at its velocity cap, 0.036 rad/s from the optimum).
    ``fast`` counts the solves taken by the working set, ``constrained`` those of them with a row or
    bound active.
    """

    def __init__(self, n: int, n_in: int, *, tol: float | None = None, max_changes: int = 12, **kw):
        super().__init__(n, 0, n_in, **kw)
        self.tol = self.eps_abs if tol is None else tol
        self.max_changes = int(max_changes)
        self.fast = 0
        self.constrained = 0

    def solve(self, H, g, A=None, b=None, C=None, u=None, l=None, lb=None, ub=None) -> QPResult:
        """As :meth:`DenseQP.solve` (rows ``C z ≤ u``; a lower row bound ``l`` goes to proxsuite)."""
        if l is None and A is None:
            Cc, uc = self._empty_in if C is None else (C, u)
            self._check_shapes(self._empty_eq[0], Cc)
            lo, hi = self._box_free if lb is None else (lb, ub)
            res = self.record(*active_set_qp(H, g, Cc, uc, lo, hi, self.tol, self.max_changes))
            if res is not None:
                return res
        return self.solve_general(H, g, A=A, b=b, C=C, u=u, l=l, lb=lb, ub=ub)

    def record(self, z, ok: bool, changes: int) -> QPResult | None:
        """Count a working-set result ``(z, ok, changes)`` of ``active_set_qp`` (run here or inside a
        compiled tick, ``_tick_kernels``): its QPResult when ``ok``, else None (then :meth:`solve_general`)."""
        if not ok:
            return None
        self.solves += 1
        self.fast += 1
        self.constrained += changes > 0
        return QPResult(z, "solved", changes)

    def solve_general(self, H, g, A=None, b=None, C=None, u=None, l=None, lb=None, ub=None) -> QPResult:
        """proxsuite on the problem (:meth:`DenseQP.solve`), for the problems the working set gave up on."""
        return super().solve(H, g, A=A, b=b, C=C, u=u, l=l, lb=lb, ub=ub)
