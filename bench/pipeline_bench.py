"""Benchmark: the console's camera feed for one viewer with the paper's whole pipeline (what
``fovcam up`` runs by default): rendered microscope frames and the U-Net (window tracking) in the
controller's vision process, ``fovcam server``, one MJPEG client and one telemetry WebSocket, for
30 s (:func:`bench.console_bench.run` with ``camera="unet"``). Target: the feed at ≥ 30 fps, the
tracker rate beside it. The viewer is a plain HTTP client, as a browser on another machine would
load this one; a browser on this same 2-core machine rendering the 3D view in software takes the
cores the vision process needs (docs/bench.md).
"""

from __future__ import annotations

import json


def run(seconds: float = 30) -> dict:
    from bench.console_bench import run as console

    return console(seconds=seconds, viewers=1, camera="unet")


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
