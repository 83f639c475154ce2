r"""Honest confidence: Platt scaling of the network's peak mass, expected calibration error, reliability bins.

The event a confidence predicts: *the tip is visible and the returned pixel is within*
:data:`CORRECT_PX` *of it* (full-resolution pixels). Tip-absent frames and visible frames with a
wrong pixel are both "not correct". The raw confidence ``c`` (softmax mass around the heatmap peak,
:func:`~controller.tracker.heatmaps.decode`) is mapped to ``σ(a · logit(c) + b)``; (a, b) are
fitted by maximum likelihood (Newton) on a validation split, stored with the weights and applied
by :class:`~controller.tracker.infer.TipTracker`. The map is increasing (a > 0), so a threshold on
the calibrated confidence is a threshold on the raw one.
"""

from __future__ import annotations

import numpy as np

CORRECT_PX = 20.0  # a detection is correct within this distance of the true tip [full-res px]
_EPS = 1e-6


def _logit(c: np.ndarray) -> np.ndarray:
    c = np.clip(np.asarray(c, float), _EPS, 1 - _EPS)
    return np.log(c / (1 - c))


def is_correct(err_px, visible) -> np.ndarray:
    """The event a confidence predicts, per frame: a visible tip and the pixel within :data:`CORRECT_PX`
    (``err_px`` [full-res px], NaN where there is no tip; ``visible`` bool)."""
    return np.asarray(visible, bool) & (np.nan_to_num(np.asarray(err_px, float), nan=np.inf) <= CORRECT_PX)


def apply_platt(raw, platt) -> np.ndarray:
    """Calibrated confidence ``σ(a · logit(raw) + b)``; ``platt = (a, b)`` or None (identity)."""
    if platt is None:
        return np.asarray(raw, float)
    a, b = platt
    return 1.0 / (1.0 + np.exp(-(a * _logit(raw) + b)))


def fit_platt(raw, correct, iters: int = 50, l2: float = 1e-3) -> tuple[float, float]:
    """Maximum-likelihood (a, b) of P(correct) = σ(a · logit(raw) + b) (Newton, a small L2 on a − 1, b).

    Returns (1, 0) (identity) when ``correct`` is all one class. ``a`` is kept ≥ 0.05.
    """
    x, y = _logit(raw), np.asarray(correct, float)
    if len(y) == 0 or y.min() == y.max():
        return 1.0, 0.0
    w = np.array([1.0, 0.0])
    X = np.stack([x, np.ones_like(x)], 1)
    prior = np.array([1.0, 0.0])
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-(X @ w)))
        g = X.T @ (p - y) + l2 * len(y) * (w - prior)
        H = (X * (p * (1 - p))[:, None]).T @ X + l2 * len(y) * np.eye(2)
        step = np.linalg.solve(H, g)
        w = w - step
        if np.abs(step).max() < 1e-9:
            break
    return float(max(w[0], 0.05)), float(w[1])


def reliability_bins(conf, correct, n_bins: int = 10) -> list[dict]:
    """Per equal-width confidence bin: count, mean confidence, share correct (None where empty)."""
    c, y = np.asarray(conf, float), np.asarray(correct, float)
    edges = np.linspace(0, 1, n_bins + 1)
    idx = np.clip(np.digitize(c, edges[1:-1]), 0, n_bins - 1)
    out = []
    for k in range(n_bins):
        m = idx == k
        out.append({"lo": float(edges[k]), "hi": float(edges[k + 1]), "n": int(m.sum()),
                    "confidence": float(c[m].mean()) if m.any() else None,
                    "accuracy": float(y[m].mean()) if m.any() else None})
    return out


def expected_calibration_error(conf, correct, n_bins: int = 10) -> float:
    """ECE: Σ_bins (n_bin / n) · |accuracy − mean confidence| over equal-width bins."""
    bins = reliability_bins(conf, correct, n_bins)
    n = sum(b["n"] for b in bins)
    return float(sum(b["n"] / n * abs(b["accuracy"] - b["confidence"]) for b in bins if b["n"])) if n else float("nan")


def plot_reliability(bins: list[dict], path: str, title: str = "") -> None:
    """Reliability diagram (accuracy against mean confidence per bin, bar width ∝ count) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.2, 4.2), dpi=110)
    n = max(sum(b["n"] for b in bins), 1)
    for b in bins:
        if b["n"]:
            ax.bar((b["lo"] + b["hi"]) / 2, b["accuracy"], width=(b["hi"] - b["lo"]) * 0.9, color="#4a7ab5",
                   alpha=0.35 + 0.65 * min(1.0, 10 * b["n"] / n))
            ax.plot(b["confidence"], b["accuracy"], "o", color="#c0392b", ms=4)
            ax.annotate(str(b["n"]), ((b["lo"] + b["hi"]) / 2, min(b["accuracy"] + 0.03, 0.97)), ha="center", fontsize=7)
    ax.plot([0, 1], [0, 1], "k--", lw=0.8)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("confidence (bin; dot: mean)")
    ax.set_ylabel(f"share with the pixel within {CORRECT_PX:.0f} px of the tip")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
