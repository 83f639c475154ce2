"""Where a headless tick's time goes: its compiled arithmetic against its wall time, same run.

Every call of a compiled kernel (``controller.kinematics._kernels``, ``_task_kernels``,
``controller.control._qp_kernels``, ``_measurement_kernels``, ``_tick_kernels``) during a short headless
experiment is counted and a sample of its arguments kept; then each kernel runs on those arguments in a
compiled loop (no Python between calls) and from Python. ``arithmetic_us_per_tick`` is the sum of
calls per tick × compiled time: what one tick would cost if nothing but its kernels ran; the rest of
``wall_us_per_tick`` is the Python that orchestrates them (calls, small numpy operations, objects).

``python -m bench.tick_floor [kinematic|adaptive]`` prints one controller's JSON, ``python -m bench tick_floor``
both; :mod:`bench.speed` adds them to its figures.
"""

from __future__ import annotations

import collections
import importlib
import json
import sys
import time

import numpy as np

KERNEL_MODULES = ("controller.kinematics._kernels", "controller.kinematics._task_kernels",
                  "controller.control._qp_kernels", "controller.control._measurement_kernels",
                  "controller.control._tick_kernels", "controller.experiment._truth_kernels")


def _copy(a):
    if isinstance(a, np.ndarray):
        return a.copy()
    return tuple(_copy(x) for x in a) if isinstance(a, tuple) else a


def _kernels() -> dict:
    from numba.core.registry import CPUDispatcher

    out = {}
    for name in KERNEL_MODULES:
        mod = importlib.import_module(name)
        out.update({k: f for k, f in vars(mod).items() if isinstance(f, CPUDispatcher) and not k.startswith("_")})
    return out


def _record(kernels: dict, run) -> tuple[collections.Counter, dict]:
    """Run ``run()`` with every module-level reference to a kernel counted; (calls, a sample of arguments)."""
    counts, samples, patched = collections.Counter(), collections.defaultdict(list), []

    def counted(name, f):
        def call(*a):
            counts[name] += 1
            if len(samples[name]) < 64:
                samples[name].append(_copy(a))
            return f(*a)
        return call

    for mod in [m for n, m in list(sys.modules.items()) if n.startswith("controller") and m is not None]:
        for name, f in kernels.items():
            if vars(mod).get(name) is f:
                setattr(mod, name, counted(name, f))
                patched.append((mod, name, f))
    try:
        run()
    finally:
        for mod, name, f in patched:
            setattr(mod, name, f)
    return counts, samples


def _time_kernel(f, args, reps: int) -> tuple[float, float]:
    """(compiled loop, from Python) seconds per call of ``f(*args)``, over at most ``reps`` calls and ~0.2 s."""
    from numba import njit

    names = ", ".join(f"a{i}" for i in range(len(args)))
    ns = {"kern": f}
    exec(f"def loop(n, {names}):\n    for _ in range(n):\n        r = kern({names})\n    return r\n", ns)  # noqa: S102
    loop = njit(ns["loop"])
    loop(1, *args)
    t0 = time.perf_counter()
    loop(1, *args)
    reps = int(max(5, min(reps, 0.2 / max(time.perf_counter() - t0, 1e-9))))  # a run-long kernel: a few calls
    t0 = time.perf_counter()
    loop(reps, *args)
    compiled = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps):
        f(*args)
    return compiled, (time.perf_counter() - t0) / reps


def tick(controller: str = "kinematic", seconds: float = 2.0, reps: int = 2000) -> dict:
    """One controller's tick: its kernels' compiled time per tick beside the tick's wall time, seed 2."""
    from controller.experiment.run import ExperimentConfig, run_experiment

    def experiment():
        return run_experiment(ExperimentConfig(controller=controller, duration=seconds, seed=2, keep_series=False))

    experiment()  # compiled and warm
    wall = experiment()["wall_s"]  # not instrumented
    kernels = _kernels()
    counts, samples = _record(kernels, experiment)
    ticks = int(round(seconds * 250.0))
    rows, total = {}, 0.0
    for name, n in counts.most_common():
        args = samples[name][len(samples[name]) // 2]
        compiled, python = _time_kernel(kernels[name], args, reps)
        rows[name] = {"calls_per_tick": round(n / ticks, 3), "compiled_us": round(compiled * 1e6, 2),
                      "from_python_us": round(python * 1e6, 2)}
        total += compiled * n / ticks
    wall /= ticks
    return {"controller": controller, "seconds": seconds, "arithmetic_us_per_tick": round(total * 1e6, 1),
            "wall_us_per_tick": round(wall * 1e6, 1), "arithmetic_share": round(total / wall, 3),
            "realtime_factor_of_arithmetic": round(0.004 / total, 0), "kernels": rows}


def run() -> dict:
    return {c: tick(c) for c in ("kinematic", "adaptive")}


if __name__ == "__main__":
    print(json.dumps(tick(*(sys.argv[1:2] or ["kinematic"])), indent=1))
