r"""Full-resolution evaluation of a :class:`~controller.tracker.infer.TipTracker` on held-out frames.

Frames come from data set ``seed`` with its own backgrounds (:func:`~controller.tracker.dataset.make_bank`):
``procedural`` (its own bank of 32 textures, so a seed not used in training gives unseen
textures), ``photos`` (the photo sources' **held-out** split, never used in training) or ``mixed``.
``frames`` frames with a visible tip (apex and the point 0.2 mm back in the image; partial tips
cut by the border are skipped and counted), then ``negatives`` tip-absent frames cycling through
the hard negatives ``edge`` (apex just outside, shaft entering), ``shaft`` (shaft or chuck
crossing the image, apex far outside), ``outside`` and ``far`` (no drill, or shaft far away).
``rich=True`` draws the training set's domain randomisation (distractors, occluders, motion blur,
colour fringes, wider exposure) instead of the simulator's appearance. Each frame is rendered at
1920×1080, JPEG round trip included, and goes through the deployed path ``TipTracker.predict``
(resize → network → decode → calibrated confidence → full-res centre-adjusted pixels → the
refiner's pixel when the weights carry one, :mod:`.refine`). Errors are
Euclidean in full-resolution pixels over *all* visible-tip frames (whether or not flagged visible).

Metrics: ``within_20px_rate`` = visible frames flagged visible with the pixel within 20 px;
``detection_rate`` = visible frames flagged visible; ``false_detection_rate`` = absent frames
flagged visible; per background family and per negative kind; the confidence's reliability
(:mod:`.confidence`: ECE and bins, event "the pixel is within 20 px of a visible tip").
"""

from __future__ import annotations

import time

import numpy as np

from controller.tracker.confidence import CORRECT_PX, expected_calibration_error, is_correct, reliability_bins
from controller.tracker.dataset import make_bank, sample_frame
from controller.tracker.refine import frame_reader
from controller.tracker.render import ABSENT, PARTIAL

NEG_KINDS_EVAL = ("edge", "shaft", "outside", "far")


def summarise(err, flagged, absent_flagged) -> dict:
    """Statistics of one group: ``err`` [px] and ``flagged`` (bool) per visible frame, ``absent_flagged`` per absent one."""
    err, flagged, neg = np.asarray(err, float), np.asarray(flagged, bool), np.asarray(absent_flagged, bool)
    out = {"n_visible": int(len(err)), "n_absent": int(len(neg))}
    if len(err):
        out.update(median_px=float(np.median(err)), p95_px=float(np.percentile(err, 95)),
                   detection_rate=float(flagged.mean()), within_20px_rate=float((flagged & (err <= CORRECT_PX)).mean()))
    if len(neg):
        out["false_detection_rate"] = float(neg.mean())
    return out


def evaluate(frames: int = 500, seed: int = 1000, weights: str | None = None, negatives: int = 200,
             threads: int | None = 1, bf16: bool | None = None, tracker=None, backgrounds: str = "procedural",
             rich: bool = False) -> tuple[dict, dict]:
    """Return (headline metrics, extra diagnostics: counts, per family, per negative kind, reliability).

    Positive frame i uses ``default_rng([seed, i])``, negative j ``default_rng([seed, 2_000_000 + j])``
    with kind ``NEG_KINDS_EVAL[j % 4]``. Photos come from the held-out split only.
    """
    from controller.tracker.infer import TipTracker

    trk = tracker or TipTracker(weights, threads=threads, bf16=bf16)
    bank = make_bank(seed, backgrounds, "held_out")
    rows, net_ms, e2e_ms, render_ms, n_partial = [], [], [], [], 0
    i = j = n_vis = n_neg = 0
    while n_vis < frames or n_neg < negatives:
        if n_vis < frames:
            kind, rng = "visible", np.random.default_rng([seed, i])
            i += 1
        else:
            kind, rng = NEG_KINDS_EVAL[j % len(NEG_KINDS_EVAL)], np.random.default_rng([seed, 2_000_000 + j])
            j += 1
        info: dict = {}
        t0 = time.perf_counter()
        frame, uv, status = sample_frame(rng, bank, kind, with_status=True, rich=rich, info=info)
        t1 = time.perf_counter()
        if status == PARTIAL:
            n_partial += 1
            continue
        x = trk.preprocess(frame)
        t2 = time.perf_counter()
        z = trk.heatmap(x)[0]
        t3 = time.perf_counter()
        res = trk.refined(trk.decode(z), frame.shape, frame_reader(frame))  # the second look, if the weights carry one
        t4 = time.perf_counter()
        render_ms.append(1e3 * (t1 - t0))
        net_ms.append(1e3 * (t3 - t2))
        e2e_ms.append(1e3 * (t4 - t1))
        absent = status == ABSENT
        n_neg += absent
        n_vis += not absent
        err = float("nan") if absent else float(np.hypot(res.u - uv[0], res.v - uv[1]))
        rows.append((info["family"], kind, absent, err, res.confidence, res.visible))
    fam = np.array([r[0] for r in rows])
    kinds = np.array([r[1] for r in rows])
    absent = np.array([r[2] for r in rows], bool)
    err = np.array([r[3] for r in rows], float)
    conf = np.array([r[4] for r in rows], float)
    flag = np.array([r[5] for r in rows], bool)

    def group(m):
        return summarise(err[m & ~absent], flag[m & ~absent], flag[m & absent])

    everything = group(np.ones(len(rows), bool))
    ms = float(np.median(net_ms))
    metrics = {k: everything.get(k, float("nan")) for k in
               ("median_px", "p95_px", "detection_rate", "within_20px_rate", "false_detection_rate")}
    metrics.update(ms_per_frame=ms, fps=1000.0 / ms)
    correct = is_correct(err, ~absent)
    vis_err = err[~absent]
    extra = {"n_visible": int((~absent).sum()), "n_without_tip": int(absent.sum()), "n_partial_skipped": n_partial,
             "backgrounds": backgrounds, "rich": rich, "seed": seed, "threshold": trk.threshold, "bf16": trk.bf16,
             "max_px": float(vis_err.max()) if len(vis_err) else None,
             "frac_gt_20px": float((vis_err > CORRECT_PX).mean()) if len(vis_err) else None,
             "max_negative_confidence": float(conf[absent].max()) if absent.any() else None,
             "end_to_end_ms": float(np.median(e2e_ms)), "render_ms": float(np.median(render_ms)),
             "by_family": {f: group(fam == f) for f in sorted(set(fam))},
             "by_negative_kind": {k: float(flag[absent & (kinds == k)].mean())  # false-detection rate
                                  for k in NEG_KINDS_EVAL if (absent & (kinds == k)).any()},
             "calibration": {"event": f"the pixel within {CORRECT_PX:.0f} px of a visible tip",
                             "ece": expected_calibration_error(conf, correct),
                             "bins": reliability_bins(conf, correct)},
             "by_threshold": {str(t): {"detection_rate": float((conf[~absent] >= t).mean()) if (~absent).any() else None,
                                       "false_detection_rate": float((conf[absent] >= t).mean()) if absent.any() else None}
                              for t in (0.1, 0.2, 0.3, 0.5, 0.7, 0.9)}}
    return metrics, extra
