"""The figures of the performance issue, each beside a reference timed in the same run, with the
ratio and the target: ``python -m bench speed`` → ``bench/results/speed.json`` (committed), from which
``python -m bench.readme`` writes the README's speed table.

- ``adaptation_update``: one adaptation update (both halves: measurement terms, Lyapunov row,
  parameter-space VFIs, the 88-variable QP), ours with the closed-form QP path and ours with every
  QP sent to proxsuite (the previous path), beside the tro2022 reference's full step (6 DoF,
  36 parameters, 36 VFIs), one reference step timed right after each of our updates (interleaved: a
  slow moment of the host falls on both); target ≤ 1.2× the reference, median and p99.
- ``tick_with_update``: a control tick that carries an update (task QP too), beside the same reference.
- ``experiment``: the 60 s headless experiment (oracle tracker), real-time factor per controller, beside
  the simulator's own stepping alone (the floor any controller sits on), each the fastest of ``REPEATS``
  interleaved runs; targets 100× / 60×. Per controller,
  ``tick``: a tick's compiled arithmetic beside its wall time (:mod:`bench.tick_floor`).
- ``sweep``: a 4-seed adaptive sweep of the 60 s experiment with ``--jobs 1`` and ``--jobs 2`` (scaling; the
  pool's start, ~1.5 s a worker, is in it).
- ``tracker``: the deployed U-Net's frames/s (window around the last tip), frame in, pixel out, on a
  moving tip while the 250 Hz loop runs in the same process, beside the full-frame tracker on the same
  frames, with both one's errors; target 64 (twice the paper's 32 Hz).
- ``rendered``: ``fovcam experiment --tracker unet`` (``--render window``: the deployed window tracker,
  rendering only what it reads) beside ``--render full`` (whole frames, full-frame tracker: the previous
  path) and the oracle run of the same seed and length, with each run's real-FoV ratio, each the fastest of
  ``REPEATS`` interleaved runs (the same numbers each time: only the time differs); target ≥ 2× real time.
"""

from __future__ import annotations

import time

import numpy as np

from bench.control_bench import _stats, _ticks, bench_setup

ADAPT_RATIO_TARGET = 1.2
REALTIME_TARGETS = {"kinematic": 100.0, "adaptive": 60.0}
TRACKER_FPS_TARGET = 64.0
RENDERED_RT_TARGET = 2.0
SWEEP_S = 60.0  # each seed's run in the sweep figure [s]: the experiment's own length
REPEATS = 3  # the experiment figures: each run this many times, interleaved, its fastest kept


def _updates(closed_form: bool, n_updates: int = 300, seed: int = 2, reference=None):
    """(times [ms] of ``n_updates`` adaptation updates along the experiment's circle, oracle pixels; the
    controller; the reference's times [ms], one call right after each update, or None without ``reference``):
    the two interleaved, so that the host's slow moments fall on both."""
    from controller.control.measurement import Measurement
    from controller.kinematics.camera import project

    ctrl, sim = bench_setup(True, seed)
    if not closed_form:
        ctrl.qp.tol = -np.inf  # no closed-form solution is ever accepted: every QP goes to proxsuite
    out, ref = [], []
    for k in range(8 * (n_updates + 10)):
        t, q = k * 0.004, sim.q.copy()
        if k % 8 == 0:
            mt = sim.true_model()
            uv = project(mt.pose(1), mt.translation(0))
            t0 = time.perf_counter()
            ctrl.adapt(t, q, Measurement(uv[0], uv[1], 1.0, t, q))
            out.append((time.perf_counter() - t0) * 1e3)
            if reference is not None:
                t0 = time.perf_counter()
                reference()
                ref.append((time.perf_counter() - t0) * 1e3)
        res, _ = ctrl.step(t, q)
        sim.step(res.q_dot, 0.004)
    return np.array(out[10:]), ctrl, (np.array(ref[10:]) if reference is not None else None)


def _reference_call():
    """(the tro2022 reference's step, its parameter and VFI counts), or a string saying why it is unavailable."""
    try:
        from bench.reference_adaptive import build

        return build()
    except Exception as e:  # noqa: BLE001  (the reference is a bench-only dependency)
        return f"unavailable: {type(e).__name__}: {e}"


def _ratio(ours: dict, ref) -> dict | None:
    if not isinstance(ref, dict):
        return None
    return {k: round(ours[f"{k}_ms"] / ref[f"{k}_ms"], 2) for k in ("median", "p99")}


def _sim_floor(seconds: float = 60.0, rate: float = 250.0) -> float:
    """Real-time factor of the simulator stepping alone (true model, zero velocity) for ``seconds``."""
    from controller.control.scenario import initial_configuration
    from controller.sim.platform import SimPlatform
    from controller.sim.setup import sim_setup

    s = sim_setup(2)
    sim = SimPlatform(s.platform, s.a_true, initial_configuration(s.platform, s.a_true, s.circle().position[0]))
    n, z = int(seconds * rate), np.zeros(16)
    t0 = time.perf_counter()
    for _ in range(n):
        sim.true_model()
        sim.step(z, 1.0 / rate)
    return seconds / (time.perf_counter() - t0)


def _best_of(repeats: int, runs: dict) -> dict:
    """Each of ``runs`` (name → a call returning a result with ``realtime_factor``) ``repeats`` times, the
    names interleaved (a slow stretch of the host falls on all of them), and each one's fastest result."""
    best: dict = {}
    for _ in range(repeats):
        for name, call in runs.items():
            r = call()
            if name not in best or r["realtime_factor"] > best[name]["realtime_factor"]:
                best[name] = r
    return best


def _sweep_wall(jobs: int, seconds: float = SWEEP_S) -> float:
    """Wall time [s] of a 4-seed adaptive sweep of ``seconds`` as ``fovcam experiment --sweep 4 --jobs J`` runs it."""
    import multiprocessing as mp

    from controller.experiment.run import ExperimentConfig, run_experiment

    cfgs = [ExperimentConfig(controller="adaptive", duration=seconds, seed=s, keep_series=False) for s in range(4)]
    t0 = time.perf_counter()
    if jobs == 1:
        [run_experiment(c) for c in cfgs]
    else:
        with mp.get_context("spawn").Pool(jobs) as pool:
            pool.map(run_experiment, cfgs)
    return time.perf_counter() - t0


def run(quick: bool = False) -> dict:
    from controller.experiment.run import ExperimentConfig, run_experiment

    built = _reference_call()
    call = built[0] if isinstance(built, tuple) else None
    fast, ctrl, ref_ms = _updates(True, 100 if quick else 300, reference=call)
    ref = built if call is None else {**_stats(ref_ms), "dof": 6, "parameters": built[1], "vfis": built[2],
                                      "interleaved": True}
    res: dict = {"reference_tro2022_step": ref}
    slow, _, _ = _updates(False, 100 if quick else 300)
    up = res["adaptation_update"] = {"closed_form": {**_stats(fast), "fast_share": round(ctrl.qp.fast / ctrl.qp.solves, 3)},
                                     "proxsuite_only": _stats(slow)}
    up["ratio_to_reference"] = _ratio(up["closed_form"], ref)
    up["ratio_proxsuite_only_to_reference"] = _ratio(up["proxsuite_only"], ref)
    _, tick = _ticks(adaptive=True, n=800 if quick else 2400)
    res["tick_with_update"] = {**_stats(tick), "ratio_to_reference": _ratio(_stats(tick), ref)}
    res["adaptation_target_ratio"] = ADAPT_RATIO_TARGET
    seconds = 20.0 if quick else 60.0
    rt = _best_of(REPEATS, {"sim": lambda: {"realtime_factor": _sim_floor(seconds)}, **{
        c: lambda c=c: run_experiment(ExperimentConfig(controller=c, duration=seconds, seed=2, keep_series=False))
        for c in ("kinematic", "adaptive")}})
    floor, rt = rt.pop("sim")["realtime_factor"], {c: r["realtime_factor"] for c, r in rt.items()}
    res["experiment"] = {"duration_s": seconds, "repeats": REPEATS, "sim_only_realtime_factor": round(floor, 1),
                         **{c: {"realtime_factor": round(v, 1), "target": REALTIME_TARGETS[c],
                                "share_of_sim_only": round(v / floor, 3)} for c, v in rt.items()}}
    from bench import tick_floor

    for c in ("kinematic", "adaptive"):  # where the tick's time goes: its compiled arithmetic against its wall time
        f = tick_floor.tick(c)
        res["experiment"][c]["tick"] = {k: f[k] for k in ("arithmetic_us_per_tick", "wall_us_per_tick",
                                                          "arithmetic_share", "kernels")}
    if not quick:
        w1, w2 = _sweep_wall(1), _sweep_wall(2)
        res["sweep"] = {"seeds": 4, "duration_s": SWEEP_S, "jobs_1_wall_s": round(w1, 2), "jobs_2_wall_s": round(w2, 2),
                        "speedup": round(w1 / w2, 2)}
    res["tracker"] = _tracker(5.0 if quick else 15.0)
    sec = 3.0 if quick else 10.0
    runs = _best_of(REPEATS, {
        name: lambda kw=kw: run_experiment(ExperimentConfig(controller="adaptive", duration=sec, seed=0, keep_series=False,
                                                            **kw))
        for name, kw in (("window", {"tracker": "unet"}), ("full", {"tracker": "unet", "render": "full"}), ("oracle", {}))})
    res["rendered"] = {"duration_s": sec, "repeats": REPEATS, "unet_realtime_factor": round(runs["window"]["realtime_factor"], 2),
                       "full_frame_realtime_factor": round(runs["full"]["realtime_factor"], 2),
                       "ratio_to_full_frame": round(runs["window"]["realtime_factor"] / runs["full"]["realtime_factor"], 2),
                       "oracle_realtime_factor": round(runs["oracle"]["realtime_factor"], 1),
                       "ratio_to_oracle": round(runs["window"]["realtime_factor"] / runs["oracle"]["realtime_factor"], 3),
                       "tracker_modes": runs["window"]["pipeline"].get("tracker_modes"),
                       "duration_ratio": {k: round(float(r["duration_ratio"]), 4) for k, r in runs.items()},
                       "max_deviation_deg": {k: round(float(r["max_deviation_deg"]), 3) for k, r in runs.items()},
                       "target": RENDERED_RT_TARGET}
    res["meets_targets"] = {
        "adaptation_update": None if res["adaptation_update"]["ratio_to_reference"] is None
        else max(res["adaptation_update"]["ratio_to_reference"].values()) <= ADAPT_RATIO_TARGET,
        **{f"experiment_{c}": res["experiment"][c]["realtime_factor"] >= REALTIME_TARGETS[c] for c in rt},
        "tracker": None if res["tracker"] is None else res["tracker"]["fps"] >= TRACKER_FPS_TARGET,
        "rendered": res["rendered"]["unet_realtime_factor"] >= RENDERED_RT_TARGET,
    }
    return res


def moving_tip_frames(n: int = 48, radius_m: float = 3e-3, seed: int = 0) -> tuple[list, list]:
    """``n`` rendered 1920×1080 frames of one scene with the tip on a circle of ``radius_m`` [m] about the
    optical axis (≈ 290 px: 38 px per frame), and each frame's true tip (u, v) [px]."""
    from controller.kinematics import dq
    from controller.tracker.dataset import sample_poses
    from controller.tracker.render import Style, TextureBank, render_scene

    rng = np.random.default_rng(seed)
    x_cam, x_tip = sample_poses(rng)
    style, bank = Style.random(rng, 2), TextureBank.get(11, 2, 512)
    R, c = dq.rotation_matrix(dq.rotation(x_cam)), dq.translation(x_cam)[1:]
    tip = dq.translation(x_tip)[1:]
    centre = c + R @ np.array([0.0, 0.0, (R.T @ (tip - c))[2]])  # on the optical axis at the tip's depth
    frames, truth = [], []
    for phi in np.linspace(0.0, 2 * np.pi, n, endpoint=False):
        p = centre + radius_m * (np.cos(phi) * R[:, 0] + np.sin(phi) * R[:, 1])
        img, uv = render_scene(x_cam, dq.from_rt(dq.rotation(x_tip), p), style, bank, rng=rng)
        frames.append(img)
        truth.append(uv)
    return frames, truth


def _tracker(seconds: float) -> dict | None:
    """The deployed tracker (the vision child's :class:`~controller.tracker.roi.RoiTracker`: the 192² window
    around the last tip, the full frame on a miss, at a window edge and every 16th frame) beside the
    full-frame :class:`~controller.tracker.infer.TipTracker` (the previous path), frames/s, 1920×1080 frame
    in, pixel out, on the same moving-tip frames while the 250 Hz loop runs in the same process."""
    from bench.tracker_bench import _with_control_loop

    try:
        from controller.tracker import load_tracker
    except ImportError:
        return None
    from controller.tracker.infer import PHOTO_WEIGHTS

    frames, truth = moving_tip_frames()
    full = _with_control_loop(load_tracker(threads=1), frames, seconds, truth)
    roi = _with_control_loop(load_tracker(threads=1, roi=True), frames, seconds, truth)
    photo = _with_control_loop(load_tracker(PHOTO_WEIGHTS, threads=1, roi=True), frames, seconds, truth)
    return {**roi, "full_frame": full, "ratio_to_full_frame": round(roi["fps"] / full["fps"], 2),
            "photo_refined": photo,  # lite_photo.pt: the photo-trained network and its refiner (refine.py)
            "target_fps": TRACKER_FPS_TARGET, "paper_fps": 32.0}
