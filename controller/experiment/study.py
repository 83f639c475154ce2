"""Sensitivity study: the kinematic and the adaptive controller along one disturbance axis.

For each value of an axis (tracker noise, latency, dropout, false detections, mismatch scale,
camera-mount vibration, tracker rate) both controllers run over seeds ``0..N-1``; the summary per
(value, controller) gives the mean, min and max and a 95 % Student-t confidence interval of the mean
of the real-FoV ratio (``duration_ratio``) and of the max deviation beyond θ_safe
(``max_deviation_deg``). ``runner`` (default :func:`~controller.experiment.run.run_experiment`) is
injectable, so the statistics are testable without simulating.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace

import numpy as np

from controller.experiment.run import CONTROLLERS, ExperimentConfig
from controller.sim.measurement import PipelineOptions

__all__ = ["AXES", "Axis", "study_configs", "run_study", "summarise", "breaking_points", "t_quantile_975"]

METRICS = ("duration_ratio", "max_deviation_deg")
BREAK_RATIO = 0.9  # "the method breaks": the adaptive mean real-FoV ratio drops below this


@dataclass(frozen=True)
class Axis:
    """One disturbance: ``label`` the x-axis with its unit; ``default`` its grid; ``apply(cfg, value)``
    the experiment at that value (a value the experiment refuses raises its one-line ValueError)."""

    name: str
    label: str
    default: tuple[float, ...]
    apply: Callable[[ExperimentConfig, float], ExperimentConfig]


def _pipe(cfg: ExperimentConfig, **kw) -> ExperimentConfig:
    return replace(cfg, pipeline=replace(cfg.pipeline, **kw))


AXES: dict[str, Axis] = {a.name: a for a in (
    Axis("noise", "tracker noise σ [px]", (0, 1, 2, 4, 8), lambda c, v: _pipe(c, pixel_noise=v)),
    Axis("latency", "tracker latency [ms]", (0, 30, 60, 100, 150), lambda c, v: _pipe(c, latency_s=v / 1e3)),
    Axis("dropout", "dropped frames [fraction]", (0, 0.15, 0.3, 0.45, 0.6), lambda c, v: _pipe(c, dropout=v)),
    Axis("outliers", "false detections [fraction of frames]", (0, 0.02, 0.05, 0.1),
         lambda c, v: _pipe(c, outliers=v)),
    Axis("mismatch", "mismatch scale [× typical]", (0.5, 1, 2, 3, 4), lambda c, v: replace(c, mismatch_scale=v)),
    Axis("vibration", "camera vibration amplitude at 10 Hz [mm]", (0, 0.05, 0.1, 0.2, 0.5),
         lambda c, v: replace(c, vibration_m=v / 1e3, vibration_hz=10.0)),
    Axis("vibration-hz", "camera vibration frequency at 0.2 mm [Hz]", (5, 10, 15),
         lambda c, v: replace(c, vibration_m=0.2e-3, vibration_hz=v)),
    Axis("rate", "tracker rate [Hz]", (8, 16, 32, 64), lambda c, v: _pipe(c, rate_hz=v)),
)}


def study_configs(axis: str, values: Iterable[float], seeds: int, duration: float,
                  base: ExperimentConfig | None = None) -> list[tuple[float, ExperimentConfig]]:
    """(value, config) for every value × controller × seed 0..seeds-1, all built (and so validated) up front.

    Raises:
        ValueError: an unknown axis, ``seeds`` < 1, or a value the experiment refuses (one line naming it).
    """
    if axis not in AXES:
        raise ValueError(f"axis must be one of {sorted(AXES)}, got {axis!r}")
    if not (isinstance(seeds, int) and seeds >= 1):
        raise ValueError(f"seeds must be ≥ 1, got {seeds}")
    base = base or ExperimentConfig(pipeline=PipelineOptions(), keep_series=False)
    base = replace(base, duration=duration)
    out = []
    for v in values:
        for c in CONTROLLERS:
            for s in range(seeds):
                try:
                    cfg = AXES[axis].apply(replace(base, controller=c, seed=s), float(v))
                except ValueError as e:
                    raise ValueError(f"{axis} = {v:g}: {e}") from None
                out.append((float(v), cfg))
    return out


def t_quantile_975(df: int) -> float:
    """Student-t 97.5 % quantile with ``df`` ≥ 1 degrees of freedom (table to 30, then Cornish-Fisher)."""
    table = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
             2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
             2.045, 2.042)
    if df < 1:
        raise ValueError(f"df must be ≥ 1, got {df}")
    if df <= len(table):
        return table[df - 1]
    z = 1.959964
    return z + (z ** 3 + z) / (4 * df) + (5 * z ** 5 + 16 * z ** 3 + 3 * z) / (96 * df ** 2)


def _stats(x) -> dict:
    """mean, min, max, n and the 95 % t-interval of the mean (``ci95`` = [mean, mean] for one sample)."""
    x = np.asarray(x, dtype=np.float64)
    n, mean = len(x), float(x.mean())
    half = t_quantile_975(n - 1) * float(x.std(ddof=1)) / math.sqrt(n) if n > 1 else 0.0
    return {"mean": mean, "min": float(x.min()), "max": float(x.max()), "n": n, "ci95": [mean - half, mean + half]}


def summarise(runs: list[dict]) -> list[dict]:
    """Per (value, controller), in the order of first appearance: each metric's :func:`_stats`.

    ``runs``: dicts with ``value``, ``controller`` and the ``METRICS``.
    """
    groups: dict[tuple[float, str], list[dict]] = {}
    for r in runs:
        groups.setdefault((r["value"], r["controller"]), []).append(r)
    return [{"value": v, "controller": c, "seeds": [r["seed"] for r in rs],
             **{m: _stats([r[m] for r in rs]) for m in METRICS}} for (v, c), rs in groups.items()]


def breaking_points(summary: list[dict], threshold: float = BREAK_RATIO) -> dict:
    """The first values (in grid order) where the adaptive mean real-FoV ratio drops below ``threshold``
    and where it drops below the kinematic mean; None where it never does."""
    mean = {(s["value"], s["controller"]): s["duration_ratio"]["mean"] for s in summary}
    values = list(dict.fromkeys(s["value"] for s in summary))
    below = [v for v in values if mean.get((v, "adaptive"), math.inf) < threshold]
    worse = [v for v in values if (v, "kinematic") in mean and mean.get((v, "adaptive"), math.inf) < mean[(v, "kinematic")]]
    return {"threshold": threshold, "adaptive_below_threshold": below[0] if below else None,
            "adaptive_below_kinematic": worse[0] if worse else None}


def _slim(value: float, r: dict) -> dict:
    keep = ("controller", "seed", "duration_ratio", "max_deviation_deg", "estimated_fov_kept", "collisions",
            "qp_failures", "adaptation_updates", "rejected_measurements", "wall_s")
    pipe = {k: r["pipeline"][k] for k in ("frames", "dropped", "not_visible", "false_detections")
            if k in r.get("pipeline", {})}
    return {"value": value, **{k: r[k] for k in keep if k in r}, **({"pipeline": pipe} if pipe else {})}


def reuse_key(cfg: ExperimentConfig) -> ExperimentConfig:
    """Runs with equal keys are one run: a kinematic run does not read the camera, so kinematic runs that
    differ only in the tracker pipeline (noise, latency, dropout, outliers, rate) give the same result."""
    return replace(cfg, pipeline=PipelineOptions()) if cfg.controller == "kinematic" else cfg


def run_study(axis: str, values: Iterable[float] | None = None, seeds: int = 5, duration: float = 30.0,
              jobs: int = 1, runner: Callable[[ExperimentConfig], dict] | None = None,
              progress: Callable[[dict], None] | None = None) -> dict:
    """Run the grid and return ``{"axis", "label", "values", "seeds", "duration_s", "ci", "runs", "summary",
    "breaks"}``; ``runner(cfg) -> result dict`` (default ``run_experiment``; with ``jobs`` > 1 it runs in
    that many spawned processes and must pickle); ``progress(run)`` is called with each slim run. Runs
    with one :func:`reuse_key` run once; the others are marked ``"reused": true``."""
    if axis not in AXES:
        raise ValueError(f"axis must be one of {sorted(AXES)}, got {axis!r}")
    values = list(AXES[axis].default if values is None else values)
    if not values:
        raise ValueError("values must not be empty")
    if not (isinstance(jobs, int) and jobs >= 1):
        raise ValueError(f"jobs must be ≥ 1, got {jobs}")
    grid = study_configs(axis, values, seeds, duration)
    if runner is None:
        from controller.experiment.run import run_experiment as runner
    unique = list(dict.fromkeys(reuse_key(c) for _, c in grid))
    done: dict[ExperimentConfig, dict] = {}
    if jobs > 1 and len(unique) > 1:
        import multiprocessing as mp

        from controller.tracker.parent_watch import exit_with_parent

        with mp.get_context("spawn").Pool(min(jobs, len(unique)), initializer=exit_with_parent) as pool:
            done = dict(zip(unique, pool.map(runner, unique), strict=True))
    runs, seen = [], set()
    for v, c in grid:
        key = reuse_key(c)
        if key not in done:
            done[key] = runner(c)
        runs.append({**_slim(v, done[key]), **({"reused": True} if key in seen else {})})
        seen.add(key)
        if progress is not None:
            progress(runs[-1])
    summary = summarise(runs)
    return {"axis": axis, "label": AXES[axis].label, "values": [float(v) for v in values], "seeds": seeds,
            "duration_s": duration, "ci": "95 % Student-t interval of the mean over seeds", "runs": runs,
            "summary": summary, "breaks": breaking_points(summary)}
