"""``fovcam experiment --tracker unet``: close the loop through rendered frames and the network.

At each frame time (32 Hz of sim time) the true scene is rendered at 1920×1080 (drill at the true
tip pose, camera at the true camera pose) and the shipped U-Net finds the tip. The network sees the
pixels only; frames without a confident tip give no measurement.
"""

from __future__ import annotations

import numpy as np

__all__ = ["unet_tracker"]


def unet_tracker(seed: int, weights: str | None = None, threads: int = 1, backgrounds: str = "procedural"):
    """A tracker callable ``true_model -> (u, v, confidence) | None`` for MeasurementPipeline.

    ``backgrounds``: "procedural" (a specimen texture of the seed) or "photos" (a photo of the held-out
    split, :mod:`controller.tracker.photos`, never seen in training)."""
    from controller.tracker import load_tracker, render_frame
    from controller.tracker.photos import PhotoBank
    from controller.tracker.render import Style

    net = load_tracker(weights, threads=threads)
    rng = np.random.default_rng(seed + 7)
    style = Style.random(rng, 4)  # one specimen and lighting per run, noise and blur per frame
    bank = PhotoBank.get("held_out", seed + 7919, 4) if backgrounds == "photos" else None

    def track(true_model):
        frame, _ = render_frame(true_model.pose(1), true_model.pose(0), rng=rng, seed=seed, style=style, bank=bank)
        res = net.predict(frame)
        return (res.u, res.v, res.confidence) if res.visible else None

    return track
