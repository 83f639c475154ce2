"""Control ticks on the platform: the task tick (both branches' kinematics, all constraint rows,
task QP) and a full tick with an adaptation update (both QPs, 88 parameters), side by side with
the reference adaptive controller (Marinho & Adorno 2022) on its own example, in one run; and the
60 s headless experiment's real-time factor at 250 Hz."""

from __future__ import annotations

import time

import numpy as np

from controller.control.kinematic import KinematicController
from controller.control.measurement import Measurement
from controller.control.scenario import Scenario, initial_configuration
from controller.control.trajectory import circle
from controller.experiment.run import ExperimentConfig, run_experiment
from controller.kinematics.camera import project
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import make_platform, mismatch
from controller.sim.platform import SimPlatform

TICK_TARGET_MS = 0.5
ADAPT_TARGET_MS = 1.0
REALTIME_TARGET = 20.0


def bench_setup(adaptive: bool, seed: int = 2):
    """(controller, simulator) of the bench runs: seed ``seed``'s typical mismatch, the experiment's circle."""
    from controller.control.adaptive import AdaptiveController

    P = make_platform()
    a_true = mismatch(seed, "typical", P)
    traj = circle(duration=60)
    q0 = initial_configuration(P, a_true, traj.position[0])
    est = evaluate_model(P, q0, P.a_nominal)
    sc = Scenario(traj, est.pose(0)[:4].copy(), est.translation(1).copy())
    return (AdaptiveController if adaptive else KinematicController)(P, P.a_nominal, sc), SimPlatform(P, a_true, q0)


def _ticks(adaptive: bool, n: int = 1500, seed: int = 2):
    ctrl, sim = bench_setup(adaptive, seed)
    plain, with_update = [], []
    for k in range(n):
        t = k * 0.004
        q = sim.q.copy()
        meas = None
        if adaptive and k % 8 == 0:  # 32 Hz camera at 250 Hz
            mt = sim.true_model()
            uv = project(mt.pose(1), mt.translation(0))
            meas = Measurement(uv[0], uv[1], 1.0, t, q)
        t0 = time.perf_counter()
        res, _ = ctrl.step(t, q, meas) if adaptive else ctrl.step(t, q)
        dt = (time.perf_counter() - t0) * 1e3
        (with_update if meas is not None else plain).append(dt)
        sim.step(res.q_dot, 0.004)
    return np.array(plain[50:]), np.array(with_update[5:]) if with_update else None


def _stats(ms) -> dict:
    return {"median_ms": round(float(np.median(ms)), 4), "p99_ms": round(float(np.percentile(ms, 99)), 4),
            "n": int(ms.size)}


def run() -> dict:
    tick, _ = _ticks(adaptive=False)
    _, adapt = _ticks(adaptive=True)
    res = {
        "task_tick": _stats(tick),
        "task_tick_target_ms": TICK_TARGET_MS,
        "adaptive_tick_with_update": _stats(adapt),
        "adaptive_tick_target_ms": ADAPT_TARGET_MS,
    }
    try:
        from bench.reference_adaptive import build
        from bench.timing import time_us

        call, n_params, n_vfis = build()
        ref = time_us(call, repeat=300, warmup=20)
        res["reference_tro2022_compute_setpoint_control_signal"] = {
            "median_ms": round(ref["median_us"] / 1e3, 4), "p99_ms": round(ref["p99_us"] / 1e3, 4),
            "dof": 6, "parameters": n_params, "vfis": n_vfis}
        res["ratio_ours_adaptive_tick_to_reference"] = round(
            res["adaptive_tick_with_update"]["median_ms"] / (ref["median_us"] / 1e3), 2)
    except Exception as e:  # noqa: BLE001  (reference is optional: bench-only dependency)
        res["reference_tro2022_compute_setpoint_control_signal"] = f"unavailable: {type(e).__name__}: {e}"
    runs = {c: run_experiment(ExperimentConfig(controller=c, duration=60, seed=2, keep_series=False))
            for c in ("kinematic", "adaptive")}
    res["experiment_60s_250hz"] = {c: {"realtime_factor": round(r["realtime_factor"], 2), "wall_s": round(r["wall_s"], 2),
                                       "duration_ratio": r["duration_ratio"]} for c, r in runs.items()}
    res["realtime_target"] = REALTIME_TARGET
    res["meets_targets"] = {
        "task_tick": res["task_tick"]["median_ms"] <= TICK_TARGET_MS,
        "adaptive_tick": res["adaptive_tick_with_update"]["median_ms"] <= ADAPT_TARGET_MS,
        # issue #3's target is the task controller's experiment; the adaptive one is reported beside it
        **{f"realtime_{c}": v["realtime_factor"] >= REALTIME_TARGET for c, v in res["experiment_60s_250hz"].items()},
    }
    return res
