"""Run the benchmarks: JSON to stdout and to bench/results/<name>.json.

Usage: ``python -m bench [NAME ...]`` (default: all). Each module exposes ``run() -> dict``.
Timings are medians of repeats; references are timed side by side in the same run.
"""

from __future__ import annotations

import importlib
import json
import pathlib
import platform
import sys
import time

BENCHES = {
    "kinematics": "bench.kinematics_bench",
    "control": "bench.control_bench",
    "loop": "bench.loop_bench",
    "console": "bench.console_bench",
    "deploy": "bench.deploy_bench",
    "load": "bench.load_bench",
    "tracker": "bench.tracker_bench",
    "command": "bench.command_bench",
    "pipeline": "bench.pipeline_bench",
    "hil": "bench.hil_bench",
    "hil_fov": "bench.hil_fov",
    "speed": "bench.speed",
    "tick_floor": "bench.tick_floor",
}


def main(argv: list[str]) -> int:
    names = argv or list(BENCHES)
    unknown = [n for n in names if n not in BENCHES]
    if unknown:
        print(f"unknown benchmark(s) {unknown}; choose from {sorted(BENCHES)}", file=sys.stderr)
        return 2
    out_dir = pathlib.Path(__file__).parent / "results"
    out_dir.mkdir(exist_ok=True)
    results = {}
    for name in names:
        module = importlib.import_module(BENCHES[name])
        t0 = time.perf_counter()
        res = module.run()
        res["_meta"] = {
            "bench": name,
            "wall_s": round(time.perf_counter() - t0, 2),
            "python": platform.python_version(),
            "machine": platform.machine(),
            "date": time.strftime("%Y-%m-%dT%H:%M:%S"),
        }
        (out_dir / f"{name}.json").write_text(json.dumps(res, indent=2))
        results[name] = res
        print(json.dumps({name: res}, indent=2), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
