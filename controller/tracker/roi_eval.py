r"""Full frame vs :class:`~controller.tracker.roi.RoiTracker` windows on the same rendered frames.

Frames as in :mod:`.evaluate` (data set ``seed``, its own texture bank, ``sample_frame``, partial
tips skipped and counted): ``frames`` visible-tip frames (frame i: ``default_rng([seed, i])``) and
``negatives`` tip-absent frames (j: ``default_rng([seed, 2_000_000 + j])``), cycling the kinds
``edge`` / ``shaft`` / ``outside`` / ``far`` (mostly the hard negatives of :mod:`.dataset`: apex just
outside, shaft entering the image).

Window placement [576-px] (offsets: ``default_rng([seed, 3_000_000 + k])``, uniform in
±``offset`` on each axis, what a previous-frame position gives at the drill's speed):

* visible frames: the true tip + offset;
* tip-absent frames: where the tip was last seen, i.e. the apex's projection clamped into the
  image (for ``far`` frames without a drill: a uniform point) + offset.

Each frame gets three results: ``full`` (``TipTracker.predict``), ``window`` (the window alone,
:meth:`RoiTracker.predict_window`) and ``policy`` (the window when visible and not at an interior
window edge, else the full frame, as :meth:`RoiTracker.predict` does on a tracked frame).
Errors [full-res px] are Euclidean over *all* visible-tip frames, whether flagged visible or not.
"""

from __future__ import annotations

import numpy as np

from controller.tracker.dataset import N_TEXTURES, NET_SIZE, sample_frame, uv_to_net
from controller.tracker.render import ABSENT, PARTIAL, TextureBank

NEG_CYCLE = ("edge", "shaft", "outside", "far")


def _stats(errs: list[float], vis: list[bool], neg_vis: list[bool], neg_conf: list[float]) -> dict:
    e = np.asarray(errs)
    return {"detection_rate": float(np.mean(vis)) if vis else None,
            "median_px": float(np.median(e)) if len(e) else None,
            "p95_px": float(np.percentile(e, 95)) if len(e) else None,
            "false_detection_rate": float(np.mean(neg_vis)) if neg_vis else None,
            "max_negative_confidence": float(max(neg_conf)) if neg_conf else None,
            "false_at": {str(t): float(np.mean(np.asarray(neg_conf) >= t)) for t in (0.5, 0.7, 0.9)} if neg_conf else {}}


def compare(frames: int = 200, negatives: int = 200, seed: int = 3000, windows=(192,), offset: float = 40.0,
            tracker=None) -> dict:
    """Return ``{"n_visible", "n_absent", "n_partial_skipped", "full": stats, "<window>": {"window": stats,
    "policy": stats, "edge_rate_visible"}}``; stats: detection_rate, median_px, p95_px, false_detection_rate,
    max_negative_confidence, false_at (false-detection rate at other thresholds)."""
    from controller.tracker.infer import TipTracker
    from controller.tracker.roi import RoiTracker

    trk = tracker or TipTracker(threads=1)
    rois = {w: RoiTracker(trk, window=w) for w in windows}
    bank = TextureBank.get(seed + 7919, N_TEXTURES)
    keys = ["full"] + [f"{w}/{k}" for w in windows for k in ("window", "policy")]
    acc = {k: {"errs": [], "vis": [], "neg_vis": [], "neg_conf": []} for k in keys}
    edges = {w: 0 for w in windows}
    n_vis = n_neg = n_partial = i = j = k = 0
    while n_vis < frames or n_neg < negatives:
        if n_vis < frames:
            kind, rng = "visible", np.random.default_rng([seed, i])
            i += 1
        else:
            kind, rng = NEG_CYCLE[j % len(NEG_CYCLE)], np.random.default_rng([seed, 2_000_000 + j])
            j += 1
        frame, uv, status, axis = sample_frame(rng, bank, kind, with_status=True, with_axis=True)
        if status == PARTIAL:
            n_partial += 1
            continue
        orng = np.random.default_rng([seed, 3_000_000 + k])
        k += 1
        if status == ABSENT:
            apex = uv_to_net(axis[0]) if not np.isnan(axis[0, 0]) else orng.uniform(0, NET_SIZE, 2)
            seen = np.clip(apex, 0, NET_SIZE - 1)
        else:
            seen = np.asarray(uv_to_net(uv))
        centre = tuple(seen + orng.uniform(-offset, offset, 2))
        full = trk.predict(frame)
        results = {"full": full}
        for w, roi in rois.items():
            r, edge = roi.predict_window(frame, centre)
            edges[w] += edge and status != ABSENT
            results[f"{w}/window"] = r
            results[f"{w}/policy"] = r if (r.visible and not edge) else full
        for key, r in results.items():
            a = acc[key]
            if status == ABSENT:
                a["neg_vis"].append(r.visible)
                a["neg_conf"].append(r.confidence)
            else:
                a["vis"].append(r.visible)
                a["errs"].append(float(np.hypot(r.u - uv[0], r.v - uv[1])))
        if status == ABSENT:
            n_neg += 1
        else:
            n_vis += 1
    out: dict = {"n_visible": n_vis, "n_absent": n_neg, "n_partial_skipped": n_partial, "seed": seed,
                 "offset_576px": offset, "threshold": trk.threshold,
                 "full": _stats(**{q: acc["full"][q] for q in acc["full"]})}
    for w in windows:
        out[str(w)] = {m: _stats(**acc[f"{w}/{m}"]) for m in ("window", "policy")}
        out[str(w)]["edge_rate_visible"] = edges[w] / max(n_vis, 1)
    return out
