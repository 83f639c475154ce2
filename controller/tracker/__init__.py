r"""Synthetic microscope camera and U-Net drill-tip tracker.

Importing this package does not import torch; :func:`load_tracker` does (lazily).

Integration API:

* ``render_frame(x_cam, x_tip, *, intrinsics=DEFAULT_INTRINSICS, surface_z=None, rng=None, seed=0,
  style=None) -> (frame_bgr, uv_or_None)``: what the true camera at pose ``x_cam`` sees of the drill
  at true tip pose ``x_tip`` (unit dual quaternions, world frame, metres; tip frame +k from chuck to
  tip). ``frame_bgr``: (1080, 1920, 3) uint8 after DoF blur, vignetting, noise and a JPEG round trip.
  ``uv``: true centre-adjusted tip pixel [px] (= ``camera.project``) or None when the tip is not in
  the image. ``surface_z``: specimen plane height [m], default 15 mm below the tip. ``rng`` drives
  the per-frame appearance (default: a fresh random one); ``style`` fixes it (see ``render.Style``);
  ``bank``: the backgrounds (default: 4 procedural textures of ``seed``; ``photos.PhotoBank`` for photos).
* ``load_tracker(weights=None, threads=1, bf16=None, roi=False) -> TipTracker`` (``roi=True``: a
  :class:`~controller.tracker.roi.RoiTracker` around it, same interface) with
  ``TipTracker.predict(frame_bgr) -> TipSample(u, v, confidence, visible)``: (u, v) centre-adjusted
  full-resolution pixels [px], confidence in [0, 1], visible = confidence ≥ threshold.
* ``TrackerThread`` (``controller.tracker.thread``) and ``SimCamera`` / ``OpenCVCamera``
  (``controller.hardware.camera``) for a non-blocking 32 Hz pipeline.
"""

from __future__ import annotations

from controller.kinematics.camera import DEFAULT_INTRINSICS, Intrinsics

__all__ = ["render_frame", "load_tracker"]


def render_frame(x_cam, x_tip, *, intrinsics: Intrinsics = DEFAULT_INTRINSICS, surface_z: float | None = None,
                 rng=None, seed: int = 0, style=None, bank=None):
    """Render one full-resolution frame; see the module docstring. Returns ``(frame_bgr, uv | None)``."""
    import numpy as np

    from controller.tracker.render import Style, TextureBank, render_scene

    bank = bank if bank is not None else TextureBank.get(seed + 7919, 4)
    rng = rng if rng is not None else np.random.default_rng()
    style = style if style is not None else Style.random(rng, len(bank.textures))
    return render_scene(x_cam, x_tip, style, bank, surface_z=surface_z, K=intrinsics, rng=rng)


def load_tracker(weights: str | None = None, threads: int | None = 1, bf16: bool | None = None, roi: bool = False,
                 K=None):
    """Load a :class:`~controller.tracker.infer.TipTracker` (default: shipped lite weights; ``K``: the camera's
    intrinsics its pixels are in, default the paper's). Imports torch.

    ``roi=True`` wraps it in a :class:`~controller.tracker.roi.RoiTracker` (192×192 576-px window around
    the last tip, full frame on a miss, at a window edge and every 16th frame; same ``predict``)."""
    from controller.tracker.infer import TipTracker

    trk = TipTracker(weights, threads=threads, bf16=bf16, **({} if K is None else {"K": K}))
    if roi:
        from controller.tracker.roi import RoiTracker

        return RoiTracker(trk)
    return trk
