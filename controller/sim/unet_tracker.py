"""``fovcam experiment --tracker unet``: close the loop through rendered frames and the network.

At each frame time (32 Hz of sim time) the true scene (drill at the true tip pose, camera at the true
camera pose) is rendered and the shipped U-Net finds the tip. The network sees the pixels only; frames
without a confident tip give no measurement. Two ways to render (``render``):

- ``"window"`` (the default): 1920×1080 frames tracked by the :class:`~controller.tracker.roi.RoiTracker`
  (the tracker of the simulator's vision child, :mod:`controller.sim.vision`), and only the pixels it reads
  are rendered: the window's 640×360 source rectangle on most frames, the whole frame on the first frame,
  after a miss and every 16th frame (:meth:`RoiTracker.predict_from`; the window's pixels are the whole
  frame's up to noise, JPEG blocks and the blur at its border: ``render_scene(window=...)``).
- ``"full"`` (the previous path): whole 1920×1080 frames, the full-frame :class:`~controller.tracker.infer.TipTracker`.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from controller.kinematics.camera import DEFAULT_INTRINSICS, FOCUS_DISTANCE_M

__all__ = ["RENDER_MODES", "unet_tracker"]

RENDER_MODES = ("window", "full")


def unet_tracker(seed: int, weights: str | None = None, threads: int = 1, backgrounds: str = "procedural",
                 render: str = "window", focus_m: float = FOCUS_DISTANCE_M, K=None):
    """A tracker callable ``true_model -> (u, v, confidence) | None`` for MeasurementPipeline.

    ``backgrounds``: "procedural" (a specimen texture of the seed) or "photos" (a photo of the held-out
    split, :mod:`controller.tracker.photos`, never seen in training). ``render``: see the module doc.
    ``focus_m``: the camera's focus distance [m] the frames are sharp at (default the paper's); ``K``: the
    camera's :class:`~controller.kinematics.camera.Intrinsics` (None: the paper's), rendered and decoded.
    The callable's ``tracker`` attribute is the network (a RoiTracker's ``counts`` say how many frames
    ran on the window)."""
    from controller.tracker import load_tracker
    from controller.tracker.photos import PhotoBank
    from controller.tracker.render import Style, TextureBank, render_scene

    if render not in RENDER_MODES:
        raise ValueError(f"render must be one of {RENDER_MODES}, got {render!r}")
    window = render == "window"
    K = K or DEFAULT_INTRINSICS
    net = load_tracker(weights, threads=threads, roi=window, K=K)
    rng = np.random.default_rng(seed + 7)
    style = replace(Style.random(rng, 4), focus_m=float(focus_m))  # one specimen and lighting per run, noise
    # and blur per frame, sharp at the camera's focus distance
    bank = PhotoBank.get("held_out", seed + 7919, 4) if backgrounds == "photos" else TextureBank.get(seed + 7919, 4)

    def track(true_model):
        x_cam, x_tip = true_model.pose(1), true_model.pose(0)
        if window:
            res = net.predict_from((K.height, K.width, 3),
                                   lambda rect: render_scene(x_cam, x_tip, style, bank, K=K, rng=rng, window=rect)[0])
        else:
            res = net.predict(render_scene(x_cam, x_tip, style, bank, K=K, rng=rng)[0])
        return (res.u, res.v, res.confidence) if res.visible else None

    track.tracker = net
    return track
