"""Camera measurements in simulation: frames at 32 Hz of sim time, with noise, latency, dropouts and
false detections (outliers).

A tracker may also report a second keypoint, the shaft point's pixel (``oracle_tracker(...,
shaft_distance=d)``); noise, latency and dropout then apply to both pixels of the frame.

At each frame time the pipeline asks a tracker for the tip pixel of the *true* scene (the
``oracle`` projects the true tip through the true camera; the U-Net tracker renders the frame and
runs the network). The result is released ``latency`` seconds later, carrying the joint positions
recorded at capture time, so the adaptation evaluates its model where the image was taken.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controller.control.measurement import Measurement
from controller.control.shaft_keypoint import shaft_point
from controller.kinematics import camera

__all__ = ["MeasurementPipeline", "PipelineOptions", "oracle_tracker"]


@dataclass(frozen=True)
class PipelineOptions:
    rate_hz: float = 32.0
    latency_s: float = 0.0
    pixel_noise: float = 0.0  # σ [px], Gaussian on u and v
    dropout: float = 0.0  # probability a frame yields no measurement
    outliers: float = 0.0  # probability a kept frame reports a confident pixel uniform over the whole image

    def __post_init__(self):
        if not self.rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz}")
        if not self.latency_s >= 0:
            raise ValueError(f"latency must be ≥ 0 s, got {self.latency_s}")
        if not self.pixel_noise >= 0:
            raise ValueError(f"pixel noise must be ≥ 0 px, got {self.pixel_noise}")
        if not 0 <= self.dropout < 1:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        if not 0 <= self.outliers <= 1:
            raise ValueError(f"outliers must be in [0, 1], got {self.outliers}")


def _image_pixel(true_model, point, intrinsics):
    """The pixel (u, v) [px] where the world ``point`` (3,) [m] appears (lens included), None outside the image."""
    p_c = camera.camera_point(true_model.rotation_matrix(1), true_model.translation(1), point)
    uv = camera.distort_uv(camera.project_camera(p_c, intrinsics), intrinsics)
    return uv if camera.in_image(uv, intrinsics) else None


def oracle_tracker(true_model, intrinsics: camera.Intrinsics = camera.DEFAULT_INTRINSICS,
                   shaft_distance: float | None = None):
    """Projection of the true tip through the true camera, its lens included (the pixel where the tip
    appears in the image): (u, v, confidence 1) or None if not in the image.

    ``shaft_distance`` [m]: also the true shaft point that far behind the tip along the true drill axis
    (``shaft_keypoint.shaft_point``): (u, v, 1, (u_s, v_s)), the last None when that point is outside the image.
    """
    uv = _image_pixel(true_model, true_model.translation(0), intrinsics)
    if uv is None:
        return None
    if shaft_distance is None:
        return uv[0], uv[1], 1.0
    return uv[0], uv[1], 1.0, _image_pixel(true_model, shaft_point(true_model, shaft_distance), intrinsics)


def false_detection(rng: np.random.Generator, intrinsics: camera.Intrinsics = camera.DEFAULT_INTRINSICS):
    """A false detection: a centre-adjusted pixel (u, v) [px] uniform over the whole image, confidence 1."""
    col, row = rng.uniform(0, intrinsics.width), rng.uniform(0, intrinsics.height)
    u, v = camera.from_image(col, row, intrinsics)
    return u, v, 1.0


class MeasurementPipeline:
    """Produces measurements at ``rate_hz`` of sim time through ``tracker(true_model)``.

    With ``options.outliers`` > 0 a kept frame is, with that probability, a false detection
    (:func:`false_detection`, in ``intrinsics``' image) instead of the tracker's answer; no draw is
    made at 0, so runs without outliers are unchanged.
    """

    def __init__(self, options: PipelineOptions = PipelineOptions(), tracker: Callable = oracle_tracker,
                 seed: int = 0, intrinsics: camera.Intrinsics = camera.DEFAULT_INTRINSICS):
        self.options = options
        self.tracker = tracker
        self.rng = np.random.default_rng(seed)
        self._next_frame = 0.0
        self._queue: deque[Measurement] = deque()
        self.frames = 0
        self.dropped = 0
        self.not_visible = 0
        self.false_detections = 0
        self.K = intrinsics

    def poll(self, t: float, q: np.ndarray, true_model_fn: Callable) -> Measurement | None:
        """Capture a frame if one is due at sim time ``t``; return the newest released measurement."""
        o = self.options
        if t + 1e-12 >= self._next_frame:
            self._next_frame += 1.0 / o.rate_hz
            self.frames += 1
            if self.rng.random() < o.dropout:
                self.dropped += 1
            elif o.outliers > 0 and self.rng.random() < o.outliers:
                self.false_detections += 1
                u, v, conf = false_detection(self.rng, self.K)
                self._queue.append(Measurement(float(u), float(v), float(conf), t, q.copy()))
            else:
                res = self.tracker(true_model_fn())
                if res is None:
                    self.not_visible += 1
                else:
                    u, v, conf = res[:3]
                    shaft = res[3] if len(res) > 3 else None
                    if o.pixel_noise > 0:
                        u += self.rng.normal(0, o.pixel_noise)
                        v += self.rng.normal(0, o.pixel_noise)
                        if shaft is not None:  # after the tip's, so the tip-only path draws as before
                            shaft = (shaft[0] + self.rng.normal(0, o.pixel_noise),
                                     shaft[1] + self.rng.normal(0, o.pixel_noise))
                    shaft = None if shaft is None else (float(shaft[0]), float(shaft[1]))
                    self._queue.append(Measurement(float(u), float(v), float(conf), t, q.copy(), shaft))
        out = None
        while self._queue and self._queue[0].frame_t + o.latency_s <= t + 1e-12:
            out = self._queue.popleft()  # latest released wins
        return out
