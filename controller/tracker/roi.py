r"""Region-of-interest tracking: :class:`RoiTracker` runs the network on a window around the last tip.

Same interface as :class:`~controller.tracker.infer.TipTracker` (``predict(frame_bgr) -> TipSample``)
and wraps one. Units: "576-px" are pixels of the ``size``×``size`` (576×576) network-input image,
"frame px" pixels of the frame handed to :meth:`RoiTracker.predict`, and the returned (u, v) are
centre-adjusted pixels of the tracker's intrinsics ``K`` (1920×1080), exactly as ``TipTracker``.

Rules, per frame:

* **full frame** (``TipTracker.predict``, unchanged) on the first frame, when the previous result
  was not visible, and every ``refresh``-th frame (re-acquisition safeguard: a window can only see
  its own ``window``² pixels, so a wrong lock would never let go otherwise);
* otherwise a **window** of ``window``×``window`` 576-px centred on the last tip, clamped inside
  the image; its origin snapped so that the source rectangle starts on whole frame pixels;
* the window's result is kept when it is visible and its tip lies ≥ ``edge_margin`` 576-px from
  every window edge that is not the image border; otherwise the full frame runs on the **same**
  frame (no frame is lost to a miss);
* when the weights carry a refiner (:mod:`.refine`), the kept pixel, window or full frame, is the
  refiner's (``TipTracker.refined``; it reads its own full-resolution crop).

Window pre-processing resizes only the frame sub-rectangle ``[c0, c1) × [r0, r1)`` that maps onto
the window (``c = (x + ½)·W_f/576 − ½``, README "Coordinates"), INTER_AREA like ``TipTracker``; when
``x0·W_f/576`` and ``window·W_f/576`` are whole (1920×1080 and 960×540 with ``window`` = 192 and the
snapping here), the window's pixels are identical to the same pixels of the full 576×576 resize.
The mapping back uses the rectangle's actual scale, ``col = c0 + (x_w + ½)(c1 − c0)/window − ½``,
so it is exact whatever the frame size. LiteUNet downsamples by 32 (stride-4 stem, three
max-pools), so ``window`` must be a multiple of 32.
"""

from __future__ import annotations

from math import gcd

import cv2
import numpy as np

from controller.control.measurement import TipSample
from controller.tracker import heatmaps
from controller.tracker.refine import frame_reader

NET_STRIDE_TOTAL = 32  # LiteUNet: stride-4 stem × 2³ max-pools


class RoiTracker:
    """Window-around-the-last-tip tracking over a :class:`~controller.tracker.infer.TipTracker`.

    Args:
        tracker: the full-frame tracker (its weights, threshold, bf16, K and 576 size are used).
        window: window side [576-px], a multiple of 32 (192: 1/9 of the full frame's pixels).
        refresh: a full frame at least every ``refresh`` frames [frames] (0: never forced).
        edge_margin: tip closer than this [576-px] to an interior window edge -> full frame.
        threshold: visibility threshold on window confidences (default: the tracker's).

    After each :meth:`predict`, ``mode`` is ``"full"``, ``"roi"`` or ``"roi+full"`` (window
    rejected, full frame run on the same frame); ``counts`` totals them.
    """

    def __init__(self, tracker, window: int = 192, refresh: int = 16, edge_margin: float = 24.0,
                 threshold: float | None = None) -> None:
        if window % NET_STRIDE_TOTAL or not 0 < window <= tracker.size:
            raise ValueError(f"window must be a multiple of {NET_STRIDE_TOTAL} in (0, {tracker.size}], got {window}")
        self.tracker, self.window, self.refresh, self.edge_margin = tracker, int(window), int(refresh), float(edge_margin)
        self.threshold = tracker.threshold if threshold is None else float(threshold)
        self.scripted = tracker._script(self.window) if tracker.scripted is not None else None
        self.mode, self.counts = "", {"full": 0, "roi": 0, "roi+full": 0}
        self.reset()

    # the TipTracker attributes callers read (evaluate.py, the bench)
    @property
    def bf16(self) -> bool:
        return self.tracker.bf16

    @property
    def K(self):
        return self.tracker.K

    @property
    def size(self) -> int:
        return self.tracker.size

    def reset(self) -> None:
        """Forget the last tip: the next frame runs full."""
        self._last: tuple[float, float] | None = None  # last visible tip [576-px]
        self._since_full = 0

    # --- geometry -------------------------------------------------------------------------------
    def window_rect(self, centre: tuple[float, float], shape: tuple[int, ...]) -> tuple[int, int, int, int, int, int]:
        """Window for a tip at ``centre`` (x, y) [576-px] in a frame of ``shape`` (H_f, W_f, ...):
        ``(x0, y0, c0, r0, c1, r1)``: window origin [576-px] and the frame sub-rectangle
        ``[c0, c1) × [r0, r1)`` [frame px] that maps onto it."""
        h_f, w_f = int(shape[0]), int(shape[1])
        n, w = self.size, self.window
        out = []
        for c, full in ((centre[0], w_f), (centre[1], h_f)):
            q = n // gcd(n, full)  # origin step [576-px] whose source edge is a whole frame pixel
            o = int(round((c + 0.5 - w / 2) / q)) * q
            out.append(min(max(o, 0), n - w))
        x0, y0 = out
        c0, c1 = round(x0 * w_f / n), round((x0 + w) * w_f / n)
        r0, r1 = round(y0 * h_f / n), round((y0 + w) * h_f / n)
        return x0, y0, c0, r0, c1, r1

    def _to_576(self, u: float, v: float) -> tuple[float, float]:
        K, n = self.tracker.K, self.size
        return (u + K.cx + 0.5) * n / K.width - 0.5, (v + K.cy + 0.5) * n / K.height - 0.5

    # --- the window path ------------------------------------------------------------------------
    def predict_window(self, frame_bgr: np.ndarray, centre: tuple[float, float]) -> tuple[TipSample, bool]:
        """The network on the window around ``centre`` [576-px] only.

        Returns ``(TipSample in K's centre-adjusted px, edge)``; ``edge`` is True when the tip lies
        within ``edge_margin`` of a window edge that is not the image border.
        """
        return self._window(frame_bgr.shape, frame_reader(frame_bgr), centre)

    def _window(self, shape, read, centre) -> tuple[TipSample, bool]:
        trk, w = self.tracker, self.window
        x0, y0, c0, r0, c1, r1 = self.window_rect(centre, shape)
        img = cv2.resize(read((c0, r0, c1, r1)), (w, w), interpolation=cv2.INTER_AREA)
        z = trk.heatmap(trk.to_input(img), trk.model if self.scripted is None else self.scripted)[0]
        gx, gy, raw = heatmaps.decode(z)
        conf = trk.calibrated(raw)
        xw, yw = heatmaps.grid_to_input(gx, trk.stride), heatmaps.grid_to_input(gy, trk.stride)
        h_f, w_f = int(shape[0]), int(shape[1])
        col_f = c0 + (xw + 0.5) * (c1 - c0) / w - 0.5  # frame px
        row_f = r0 + (yw + 0.5) * (r1 - r0) / w - 0.5
        K = trk.K
        col, row = (col_f + 0.5) * K.width / w_f - 0.5, (row_f + 0.5) * K.height / h_f - 0.5
        m, n = self.edge_margin, self.size
        edge = ((xw < m and x0 > 0) or (xw > w - 1 - m and x0 + w < n)
                or (yw < m and y0 > 0) or (yw > w - 1 - m and y0 + w < n))
        return TipSample(float(col - K.cx), float(row - K.cy), float(conf), bool(conf >= self.threshold)), bool(edge)

    def predict(self, frame_bgr: np.ndarray) -> TipSample:
        """One BGR frame -> :class:`~controller.control.measurement.TipSample` (see the module doc for the rules)."""
        return self.predict_from(frame_bgr.shape, frame_reader(frame_bgr))

    def predict_from(self, shape: tuple[int, ...], read) -> TipSample:
        """:meth:`predict` for a frame of ``shape`` (H_f, W_f, 3) whose pixels are produced on demand:
        ``read((c0, r0, c1, r1))`` gives the sub-rectangle ``[c0, c1) × [r0, r1)`` [frame px] and
        ``read(None)`` the whole frame, so a renderer can draw only what the window reads
        (``fovcam experiment --tracker unet``). Same rules; a window miss reads the whole frame."""
        force = self._last is None or (self.refresh > 0 and self._since_full >= self.refresh - 1)
        res = None
        if not force:
            r, edge = self._window(shape, read, self._last)
            if r.visible and not edge:
                res, self.mode = self.tracker.refined(r, shape, read), "roi"
                self._since_full += 1
        if res is None:
            res = self.tracker.predict(read(None))
            self.mode = "full" if force else "roi+full"
            self._since_full = 0
        self.counts[self.mode] += 1
        self._last = self._to_576(res.u, res.v) if res.visible else None
        return res

