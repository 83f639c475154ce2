r"""Full-resolution evaluation of a :class:`~controller.tracker.infer.TipTracker` on held-out frames.

Frames come from data set ``seed`` (its own bank of 32 textures, so a seed not used in training gives
unseen textures): ``frames`` frames with a visible tip (apex and the point 0.2 mm back in the image;
partial tips cut by the border are skipped and counted), then ``negatives`` tip-absent frames
(alternately tip 20–1500 px outside the image — the shaft may cross it — and no drill).
Each is rendered at 1920×1080 (:func:`render.render_scene`), JPEG round trip included, and goes
through the deployed path ``TipTracker.predict`` (resize to 576×576 → network → decode →
full-res centre-adjusted pixels). Errors are Euclidean in full-resolution pixels over *all*
visible-tip frames (whether or not the tracker flagged them visible).
"""

from __future__ import annotations

import time

import numpy as np

from controller.tracker.dataset import N_TEXTURES, sample_frame
from controller.tracker.render import ABSENT, PARTIAL, TextureBank


def evaluate(frames: int = 500, seed: int = 1000, weights: str | None = None, negatives: int = 200,
             threads: int | None = 1, bf16: bool | None = None, tracker=None) -> tuple[dict, dict]:
    """Return (metrics with exactly the six report keys, extra diagnostics incl. counts).

    ``frames`` frames with a *visible* tip (ground truth :func:`~controller.tracker.render.tip_status`:
    apex and the point 0.2 mm back in the image) and ``negatives`` tip-absent frames. Frames drawn
    as "visible" whose tip comes out partial (cut by the image border) are skipped and counted
    (``n_partial``); the next index is drawn instead. Positive frame i uses ``default_rng([seed, i])``,
    negative j ``default_rng([seed, 2_000_000 + j])`` (alternately tip 20–1500 px outside, shaft
    possibly crossing the image, and no drill in view).
    """
    from controller.tracker.infer import TipTracker

    trk = tracker or TipTracker(weights, threads=threads, bf16=bf16)
    bank = TextureBank.get(seed + 7919, N_TEXTURES)
    errs, det, fdet, net_ms, e2e_ms, render_ms = [], 0, 0, [], [], []
    n_neg, n_partial, pos_conf, neg_conf = 0, 0, [], []
    i = j = 0
    while len(errs) < frames or n_neg < negatives:
        if len(errs) < frames:
            kind, rng = "visible", np.random.default_rng([seed, i])
            i += 1
        else:
            kind, rng = ("outside" if j % 2 else "far"), np.random.default_rng([seed, 2_000_000 + j])
            j += 1
        t0 = time.perf_counter()
        frame, uv, status = sample_frame(rng, bank, kind, with_status=True)
        t1 = time.perf_counter()
        if status == PARTIAL:
            n_partial += 1
            continue
        x = trk.preprocess(frame)
        t2 = time.perf_counter()
        z = trk.heatmap(x)[0]
        t3 = time.perf_counter()
        res = trk.decode(z)
        t4 = time.perf_counter()
        render_ms.append(1e3 * (t1 - t0))
        net_ms.append(1e3 * (t3 - t2))
        e2e_ms.append(1e3 * (t4 - t1))
        if status == ABSENT:
            n_neg += 1
            fdet += res.visible
            neg_conf.append(res.confidence)
        else:
            det += res.visible
            pos_conf.append(res.confidence)
            errs.append(float(np.hypot(res.u - uv[0], res.v - uv[1])))
    errs = np.asarray(errs)
    ms = float(np.median(net_ms))
    metrics = {
        "median_px": float(np.median(errs)) if len(errs) else float("nan"),
        "p95_px": float(np.percentile(errs, 95)) if len(errs) else float("nan"),
        "detection_rate": det / max(len(errs), 1),
        "false_detection_rate": fdet / max(n_neg, 1),
        "ms_per_frame": ms,
        "fps": 1000.0 / ms,
    }
    extra = {"n_visible": int(len(errs)), "n_without_tip": n_neg, "n_partial_skipped": n_partial,
             "max_px": float(errs.max()) if len(errs) else None,
             "frac_gt_20px": float((errs > 20).mean()) if len(errs) else None,
             "end_to_end_ms": float(np.median(e2e_ms)), "render_ms": float(np.median(render_ms)),
             "bf16": trk.bf16, "threshold": trk.threshold, "seed": seed,
             "max_negative_confidence": float(max(neg_conf)) if neg_conf else None,
             "by_threshold": {str(t): {"detection_rate": float(np.mean(np.asarray(pos_conf) >= t)) if pos_conf else None,
                                       "false_detection_rate": float(np.mean(np.asarray(neg_conf) >= t)) if neg_conf else None}
                              for t in (0.1, 0.2, 0.3, 0.5, 0.7, 0.9)}}
    return metrics, extra
