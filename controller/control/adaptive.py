r"""Camera-adaptive kinematic control (paper, "Adaptive controller" and "Proposed camera-adaptive
methodology").

On each new camera measurement (pixel (u, v) of the drill tip, 32 Hz):

- measured line (eq. measured_line): ``y = l_oc(u, v)``, camera frame;
- estimated line (eq. estimated_line): ``ŷ = Ad(r̂2*) l̂_2,1`` with ``l̂_2,1 = (t̂1 − t̂2)/‖t̂1 − t̂2‖``;
- error ``ỹ = ŷ − y`` and ``J_ŷ,â = B1 + B2 + B3`` (eq. adaptation_jacobian), over all 88 parameters;
- the adaptation QP (eq. adaption_law)::

      min ‖J_ŷ,â ȧ + η_a ỹ‖² + ‖Λ_a ȧ‖²
      s.t. a_min ≤ â + T ȧ ≤ a_max                      (W_a: bounds around nominal)
           −J_h,a ȧ ≤ f η max(h, 0)                     (B_a: collision families in parameter space)
           N_â ȧ = 0                                     (eq. complementary_jacobian)
           x̃ᵀ J_x,â ȧ ≤ 0                               (Lyapunov: adaptation never increases the task error)

  and ``â ← â + T ȧ`` with T the measurement period. B_a uses ``max(h, 0)``: adaptation must not
  push an estimated constraint further into violation, but safety rows never drive the estimate
  away from what the camera sees. :meth:`AdaptiveController.adapt_intrinsics` adds ĉ, the focal
  scale and principal point (``intrinsics_adaptation.py``; docs/calibration.md).

A measurement that also carries the shaft keypoint's pixel (``Measurement.shaft``) adds its line: ỹ and
J_ŷ,â get 8 rows, and N_â becomes ``shaft_keypoint.two_point_complementary_jacobian`` (the tip held, no
drill spin; the camera's roll about the tip line is then measured and free); see ``shaft_keypoint.py``.

Quaternion Jacobians here have 4 rows (vec4); translation Jacobians come from DQ Robotics'
``translation_jacobian`` applied to the parameter pose Jacobian.
"""

from __future__ import annotations

import numpy as np

from controller.control.adaptation_gains import AdaptationGains, parameter_error_by_kind
from controller.control.adaptation_subset import ParameterSubset
from controller.control.adaptation_update import PreparedUpdate, UpdateRows, enforce_exactly
from controller.control.constraints import default_constraints
from controller.control.intrinsics_adaptation import IntrinsicsBounds, IntrinsicsEstimate
from controller.control.kinematic import KinematicController
from controller.control.measurement import Measurement
from controller.control.measurement_model import (
    complementary_jacobian,
    estimated_line,
    lyapunov_row,
    measurement_jacobian,
)
from controller.control.qp import EqualityFirstQP, equality_qp_low_rank
from controller.control.shaft_keypoint import (
    SHAFT_DISTANCE_M,
    lines_separated,
    shaft_jacobian,
    shaft_line,
    two_point_complementary_jacobian,
)
from controller.kinematics import camera
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import MISMATCH_PROFILES, parameter_bounds, parameter_kinds

__all__ = ["AdaptiveController"]


class AdaptiveController(KinematicController):
    """Task QP every tick on the current â; adaptation QP on each new, valid measurement."""

    mode = "adaptive"

    def __init__(self, platform, a_hat, scenario, constraints=None, gains: AdaptationGains | None = None,
                 intrinsics: camera.Intrinsics = camera.DEFAULT_INTRINSICS, profile: str = "typical",
                 prior: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None, adapted: np.ndarray | None = None):
        """``gains``: default ``AdaptationGains()``; ``profile``: the ``MISMATCH_PROFILES`` entry whose
        half-widths σ set the bounds (nominal ± ``gains.bounds_scale`` σ) and Λ_a; ``prior``: instead,
        ``(a_min, a_max, σ)`` (88,) each [m, rad], e.g. a rig file's ``parameter_bounds_from_rig`` and
        ``prior_half_widths``; ``adapted``: a boolean mask (88,) of the parameters to adapt (None: all; see
        :meth:`set_adapted`)."""
        constraints = constraints or default_constraints(platform)
        super().__init__(platform, a_hat, scenario, constraints)
        self.gains = gains = AdaptationGains() if gains is None else gains
        self.K = intrinsics
        self.a_nominal = platform.a_nominal.copy()
        if prior is None:
            self.a_min, self.a_max = parameter_bounds(platform, gains.bounds_scale, profile)
            sigma = np.concatenate([np.asarray(MISMATCH_PROFILES[profile][b.name])[parameter_kinds()]
                                    for b in platform.branches])
        else:
            self.a_min, self.a_max, sigma = (np.array(v, dtype=np.float64) for v in prior)
            if not (self.a_min.shape == self.a_max.shape == sigma.shape == self.a_nominal.shape and np.all(sigma > 0)
                    and np.all(self.a_min <= self.a_nominal) and np.all(self.a_nominal <= self.a_max)):
                raise ValueError("prior: a_min ≤ nominal ≤ a_max and σ > 0, each of the parameters' shape")
        self.Lambda2 = (gains.damping / sigma) ** 2  # diagonal of Λ_aᵀΛ_a
        self._d_damping = 2 * self.Lambda2  # the Hessian's diagonal damping, 2 Λ_aᵀΛ_a
        # B_a: families whose rows depend on â and must not jump into violation through adaptation.
        # The FoV and focus rows are excluded on purpose: they are functions of exactly what the
        # camera measures, and forbidding the estimate to move them would forbid it to learn that
        # the real tip is off-centre (at h = 0 it would block the correction entirely).
        self.param_constraints = [c for c in constraints if c.family in gains.param_space_families]
        n_in = 1 + sum(c.n_rows for c in self.param_constraints)
        self.subset: ParameterSubset | None = None  # None: all 88 adapted
        self.qp = EqualityFirstQP(88, 4, n_in, eps_primal_inf=1e-9)  # ȧ = 0 is always feasible
        self.updates = 0
        self.rejected = {"stale": 0, "outlier": 0, "low_confidence": 0, "qp_failed": 0}
        self.last_frame_t = -np.inf
        self.last_error_rad: float | None = None
        self.lyapunov_max = -np.inf  # max of x̃ᵀ J_x,a ȧ over updates (must stay ≤ 0)
        self.equality_max = 0.0  # max |N_a ȧ|
        self.series = {"adapt_t": [], "measurement_error_deg": [], "param_err": []}
        self._a_true_for_series = None
        self.intrinsics_estimate: IntrinsicsEstimate | None = None  # set by adapt_intrinsics
        self.shaft_distance = SHAFT_DISTANCE_M  # d [m] of a measurement's shaft keypoint (shaft_keypoint.py)
        self.shaft_frames = {"with_shaft": 0, "end_on": 0, "used": 0}  # measurements carrying a shaft pixel
        self.last_shaft_error_rad: float | None = None
        self._shaft_errors_deg: list[float] = []
        if adapted is not None:
            self.set_adapted(adapted)

    def set_adapted(self, adapted: np.ndarray) -> None:
        """Adapt only the parameters the boolean mask ``adapted`` (88,) marks; the others keep their
        values (ȧ_i = 0: the QP is reduced to the adapted columns, ``adaptation_subset.py``). All True:
        the full 88-parameter QP. An update prepared before is dropped."""
        sub = ParameterSubset(adapted)
        self.subset = None if sub.n == 88 else sub
        self.a_hat = self.a_hat.copy()
        self._new_qp()

    def adapt_intrinsics(self, bounds: IntrinsicsBounds | None = None) -> None:
        """From now on also estimate the focal scale and principal point of ``self.K`` (starting at it),
        within ``bounds`` (default ``IntrinsicsBounds()``: ±10 %, ±50 px). An update prepared before is dropped."""
        est = self.intrinsics_estimate = IntrinsicsEstimate(self.K, bounds or IntrinsicsBounds())
        self.a_hat = self.a_hat.copy()  # a PreparedUpdate of the 88-variable QP no longer matches
        self._d_damping = 2 * np.concatenate([self.Lambda2, (self.gains.damping / est.sigma_w) ** 2])
        self._new_qp()

    def _new_qp(self) -> None:
        """The adaptation QP for the adapted parameters (all 88, or ``subset``'s) and the intrinsics' columns."""
        n_c = 0 if self.intrinsics_estimate is None else self.intrinsics_estimate.n
        n, n_eq = (88, 4) if self.subset is None else (self.subset.n, self.subset.n_eq)
        self.qp = EqualityFirstQP(n + n_c, n_eq, self.qp.n_in, eps_primal_inf=1e-9)

    def reset_estimate(self) -> None:
        self.a_hat = self.a_nominal.copy()
        if self.intrinsics_estimate is not None:
            self.intrinsics_estimate.reset()
        self.qp.reset()

    def step(self, t: float, q: np.ndarray, measurement: Measurement | None = None):
        if measurement is not None:
            self.offer(t, q, measurement)
        return super().step(t, q)

    def take_frame(self, frame_t: float) -> bool:
        """True, and remembered, when ``frame_t`` [s] is newer than the last frame used (each frame adapts once)."""
        if frame_t <= self.last_frame_t:
            return False
        self.last_frame_t = frame_t
        return True

    def offer(self, t: float, q: np.ndarray, m: Measurement) -> bool:
        """Adapt on ``m`` if its frame is newer than the last one used; returns whether â changed."""
        return self.take_frame(m.frame_t) and self.adapt(t, q, m)

    def adapt(self, t: float, q: np.ndarray, m: Measurement, target=None) -> bool:
        """One adaptation update from measurement ``m`` (``target`` as in :meth:`complete`); whether â changed."""
        p = self.prepare(t, m)
        return p is not None and self.complete(t, q, p, target)

    def prepare(self, t: float, m: Measurement) -> PreparedUpdate | None:
        """First stage of an update: gate ``m`` and build its measurement terms at the frame's q.

        Returns None when ``m`` is rejected (counted). :meth:`complete` finishes it, in the same tick
        (:meth:`adapt`); the real-time loop runs its two stages (:meth:`update_rows`, :meth:`solve_update`)
        in the next two ticks, so that no tick carries more than a third of the update.
        """
        G = self.gains
        if t - m.frame_t > G.max_age_s:
            self.rejected["stale"] += 1
            return None
        if m.confidence < G.min_confidence:
            self.rejected["low_confidence"] += 1
            return None
        model_f = evaluate_model(self.platform, m.q, self.a_hat, parameters=True)
        est = self.intrinsics_estimate
        if est is None:
            y, J_c = camera.pixel_to_line(m.u, m.v, self.K), np.zeros((4, 0))
        else:
            y, J_c = est.line(m.u, m.v)
        y_hat, _ = estimated_line(model_f)
        y_err = y_hat - y
        err = float(np.linalg.norm(y_err))
        self.last_error_rad = 2 * np.arcsin(min(err / 2, 1.0))
        shaft = None if m.shaft is None else self._shaft_terms(model_f, m.shaft, y_hat)
        if err > G.max_error_rad or (shaft is not None and shaft[3] > G.max_error_rad):
            self.rejected["outlier"] += 1
            return None
        J_y = measurement_jacobian(model_f)
        if est is not None:  # ỹ̇ = J_ŷ,â ȧ − (∂y/∂ĉ) ċ (ċ as w), fit in the tangent plane at ŷ (IntrinsicsEstimate.tangent)
            J_y, y_err = est.tangent(y_hat, np.hstack([J_y, -J_c]), y_err)
        if shaft is not None:  # the second keypoint: 8 measurement rows and its own N_â (shaft_keypoint)
            J_y, y_err = np.vstack([J_y, shaft[0]]), np.concatenate([y_err, shaft[1]])
        g = 2 * G.eta_a * J_y.T @ y_err
        N_a = complementary_jacobian(model_f) if shaft is None else shaft[2]
        if est is not None:  # (np.pad costs 20 µs a call: only where there are columns to add)
            N_a = np.pad(N_a, ((0, 0), (0, J_c.shape[1])))
        d, W = self._d_damping, np.sqrt(2.0) * J_y
        # the closed form needs only this frame's terms, so it is solved here, a tick before the rows
        objective = (d, W, g, N_a) if self.subset is None else self.subset.reduce_objective(d, W, g, N_a)
        z_eq = equality_qp_low_rank(*objective, np.zeros(objective[3].shape[0]))
        return PreparedUpdate(m.q, self.a_hat, N_a, d, W, g, model_f, self.last_error_rad, J_y.shape[0], z_eq)

    def _shaft_terms(self, model_f, uv, y_hat):
        """The shaft keypoint's ``(J (4, n), ỹ_s (4,), N_â (4, 88), ‖ỹ_s‖)`` at pixel ``uv`` [px], or None
        (counted in ``shaft_frames``) when its line and the tip's nearly coincide (drill seen end-on)."""
        d = self.shaft_distance
        est = self.intrinsics_estimate
        if est is None:
            y_s, J_cs = camera.pixel_to_line(uv[0], uv[1], self.K), np.zeros((4, 0))
        else:
            y_s, J_cs = est.line(uv[0], uv[1])
        ys_hat, _ = shaft_line(model_f, d)
        sf = self.shaft_frames
        sf["with_shaft"] += 1
        if not lines_separated(y_hat, ys_hat):
            sf["end_on"] += 1
            return None
        e_s = ys_hat - y_s
        err = float(np.linalg.norm(e_s))
        self.last_shaft_error_rad = 2 * np.arcsin(min(err / 2, 1.0))
        J_s = np.hstack([shaft_jacobian(model_f, d), -J_cs])
        if est is not None:
            J_s, e_s = est.tangent(ys_hat, J_s, e_s)
        return J_s, e_s, two_point_complementary_jacobian(model_f, d), err

    def complete(self, t: float, q: np.ndarray, p: PreparedUpdate, target=None) -> bool:
        """The rest of an update: :meth:`update_rows` at the current ``q``, then :meth:`solve_update`; whether â changed.

        ``target``: a function ``model -> TaskTarget`` giving the task's current targets (default:
        the scenario's at time ``t``). A prepared update whose â has changed since (another update,
        a reset) is dropped.
        """
        rows = self.update_rows(t, q, p, target)
        return rows is not None and self.solve_update(t, p, rows)

    def update_rows(self, t: float, q: np.ndarray, p: PreparedUpdate, target=None) -> UpdateRows | None:
        """The Lyapunov row and the parameter-space VFIs of ``p`` at ``q`` (``target`` as in :meth:`complete`);
        None when â has changed since ``p`` was prepared. The live loop evaluates them one tick before
        :meth:`solve_update` (``ControllerCore``), so that no tick carries more than a third of an update."""
        G = self.gains
        if p.a_hat is not self.a_hat:
            return None
        model_now = p.model_f if np.array_equal(p.q, q) else evaluate_model(self.platform, q, self.a_hat, True)
        task_target = self.scenario.target(t, model_now) if target is None else target(model_now)
        lyap = lyapunov_row(model_now, task_target, self.task.gains)
        rows = [c.rows(model_now, parameters=True) for c in self.param_constraints]
        A_b = -np.vstack([r.J_a for r in rows])
        b_b = G.vfi_fraction * np.concatenate([r.eta * np.maximum(r.h, 0.0) for r in rows])
        C = np.vstack([lyap[None], A_b])
        n_c = p.d.size - 88  # intrinsics columns: neither the task error nor the VFIs depend on ĉ
        if n_c:
            C, lyap = np.pad(C, ((0, 0), (0, n_c))), np.pad(lyap, (0, n_c))
        return UpdateRows(C, lyap, np.concatenate([[0.0], b_b]))

    def solve_update(self, t: float, p: PreparedUpdate, rows: UpdateRows) -> bool:
        """The adaptation QP of ``p`` with ``rows`` (:meth:`update_rows`), ``â ← â + T ȧ``; whether â changed
        (not when â has changed since ``p`` was prepared, nor when the QP fails)."""
        G = self.gains
        if p.a_hat is not self.a_hat:
            return False
        C, lyap, u = rows.C, rows.lyap, rows.u
        N_a = p.N_a
        T = G.period_s
        lb = np.minimum((self.a_min - self.a_hat) / T, 0)
        ub = np.maximum((self.a_max - self.a_hat) / T, 0)
        est = self.intrinsics_estimate
        if est is not None:
            lb, ub = (np.concatenate(b) for b in zip((lb, ub), est.box(T), strict=True))
        qp_data = (p.d, p.W, p.g, N_a, C, lyap, lb, ub)
        if self.subset is not None:  # only the adapted columns (and N_a's rows on them)
            qp_data = self.subset.reduce_low_rank(*qp_data)
        d, W, g, N_q, C, lyap_q, lb, ub = qp_data
        res = self.qp.solve_low_rank_from(p.z_eq, d, W, g, N_q, np.zeros(N_q.shape[0]), C=C, u=u, lb=lb, ub=ub)
        if res.status != "solved":
            self.rejected["qp_failed"] += 1
            return False
        a_dot = enforce_exactly(res.z, N_q, lyap_q)
        if self.subset is not None:
            a_dot = self.subset.expand(a_dot, p.d.size)
        self.lyapunov_max = max(self.lyapunov_max, float(lyap @ a_dot))
        self.equality_max = max(self.equality_max, float(np.abs(N_a @ a_dot).max()))
        self.a_hat = np.clip(self.a_hat + T * a_dot[:88], self.a_min, self.a_max)
        if est is not None:
            est.step(a_dot[88:], T)
        self.updates += 1
        if p.rows == 8:
            self.shaft_frames["used"] += 1
            self._shaft_errors_deg.append(np.rad2deg(self.last_shaft_error_rad))
        s = self.series
        s["adapt_t"].append(t)
        s["measurement_error_deg"].append(np.rad2deg(p.error_rad))
        if self._a_true_for_series is not None:
            s["param_err"].append(parameter_error_by_kind(self.a_hat, self._a_true_for_series))
        return True

    def report(self, a_true, true_camera: camera.Intrinsics | None = None) -> dict:
        """The run's adaptation figures; with intrinsics adaptation also ``intrinsics`` (start, end and,
        given ``true_camera``, the truth)."""
        errs = self.series["measurement_error_deg"]
        n = max(1, len(errs) // 10)  # end: median over the last 10 % of updates
        extra = {} if self.intrinsics_estimate is None else {"intrinsics": self.intrinsics_estimate.report(true_camera)}
        if self.shaft_frames["with_shaft"]:
            se = self._shaft_errors_deg
            m = max(1, len(se) // 10)
            extra["shaft_keypoint"] = {
                "shaft_distance_mm": 1e3 * self.shaft_distance, "measurement_rows": 8 if se else 4,
                **self.shaft_frames,
                "shaft_error_deg": {"start": float(se[0]) if se else None, "end": float(np.median(se[-m:])) if se else None},
            }
        return {
            "parameter_error": {
                "start": parameter_error_by_kind(self.a_nominal, a_true),
                "end": parameter_error_by_kind(self.a_hat, a_true),
            },
            "measurement_error_deg": {
                "start": float(errs[0]) if errs else None,  # before the first update
                "end": float(np.median(errs[-n:])) if errs else None,
            },
            "adaptation_updates": self.updates,
            "rejected_measurements": dict(self.rejected),
            "lyapunov_max": self.lyapunov_max if self.updates else None,
            "equality_max": self.equality_max,
            "a_hat_within_bounds": bool(np.all(self.a_hat >= self.a_min - 1e-12) and np.all(self.a_hat <= self.a_max + 1e-12)),
            **extra,
        }
