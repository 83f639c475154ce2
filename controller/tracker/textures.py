"""Specimen textures for the renderer: periodic noise surfaces of six kinds and a per-seed bank.

:func:`make_texture` draws one square, tileable BGR texture (skull, eggshell, bone, cortical bone,
tissue, dura: colours and grain drawn per texture); :class:`TextureBank` caches a bank of them per
seed. Sampled on the specimen plane every :data:`TEXEL_M` metres by :mod:`.render`.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

from controller.kinematics.camera import DEFAULT_INTRINSICS, Intrinsics

TEXEL_M = 20e-6  # texture sampling step on the specimen [m]


@functools.lru_cache(maxsize=4)
def _frequency_radius(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(r, max(r, 1))`` (n, n/2 + 1) of an n×n real FFT's bins [cycles/texture] (read-only)."""
    fy = np.fft.fftfreq(n)[:, None] * n
    fx = np.fft.rfftfreq(n)[None, :] * n
    r = np.sqrt(fx * fx + fy * fy)
    out = (r, np.maximum(r, 1.0))
    for a in out:
        a.flags.writeable = False
    return out


def _periodic_noise(rng: np.random.Generator, n: int, beta: float, lo: float, hi: float) -> np.ndarray:
    """Periodic (tileable) n×n noise with a 1/f^beta spectrum in the band [lo, hi] cycles/texture; ~N(0,1)."""
    w = rng.standard_normal((n, n)).astype(np.float32)
    f = np.fft.rfft2(w)
    r, r1 = _frequency_radius(n)
    amp = np.where((r >= lo) & (r <= hi), 1.0 / r1 ** beta, 0.0)
    out = np.fft.irfft2(f * amp, s=(n, n)).astype(np.float32)
    return (out - out.mean()) / (out.std() + 1e-8)


TEXTURE_KINDS = ("skull", "eggshell", "bone", "cortical", "tissue", "dura")


#: per kind: (light BGR base, jitter low, high), (dark BGR base, jitter low, high); skull and bone share one
_COLOURS = {
    "eggshell": (((190, 215, 235), -25, 15), ((120, 150, 185), -25, 25)),
    "cortical": (((205, 222, 238), -25, 12), ((140, 165, 195), -30, 25)),
    "tissue": (((120, 135, 215), -30, 30), ((55, 50, 140), -25, 30)),
    "dura": (((150, 165, 185), -35, 30), ((85, 100, 125), -30, 30)),
    "bone": (((175, 200, 225), -30, 20), ((95, 120, 170), -30, 30)),
}


def _blend(img: np.ndarray, keep: np.ndarray, colour=None, w=None, add=None) -> None:
    """In place, per channel of the planar ``img`` (3, n, n) float64: ``img·keep + colour·w`` (``colour``
    (3,) float64, ``w`` (n, n)) or ``img·keep + add`` (``add`` (n, n), the same for every channel)."""
    for i in range(3):
        img[i] = img[i] * keep + (colour[i] * w if add is None else add)


def make_texture(rng: np.random.Generator, n: int = 1024, kind: str | None = None) -> np.ndarray:
    """One periodic n×n BGR uint8 specimen texture.

    ``kind`` (default: drawn at random) is one of :data:`TEXTURE_KINDS`: skull-like bone with blood
    vessels and pores, eggshell (pale, speckled), bone, cortical bone (bright, fine scratches),
    tissue (pink-red, wet highlights) or dura (grey-brown membrane). Colours, contrast, grain and
    pore density are drawn per texture, so a bank of ~32 gives a diverse background. Composed one
    colour plane at a time (the same element-wise operations as on the interleaved image, so the same
    values, without numpy's slow length-3 inner loops).
    """
    kind = str(rng.choice(TEXTURE_KINDS)) if kind is None else kind
    base = _periodic_noise(rng, n, rng.uniform(0.9, 1.5), 2, n // 3)
    fine = _periodic_noise(rng, n, rng.uniform(0.4, 0.9), n // 16, n // 2)
    (b0, lo0, hi0), (b1, lo1, hi1) = _COLOURS.get(kind, _COLOURS["bone"])
    c0 = np.array(b0) + rng.uniform(lo0, hi0, 3)
    c1 = np.array(b1) + rng.uniform(lo1, hi1, 3)
    t = np.clip(0.5 + rng.uniform(0.12, 0.3) * base + rng.uniform(0.04, 0.14) * fine, 0, 1)
    img = np.stack([c0[i] * (1 - t) + c1[i] * t for i in range(3)])  # (3, n, n) float64
    spots = _periodic_noise(rng, n, 0.3, n // 10, n // 2)
    thr = rng.uniform(1.8, 3.0)
    pores = np.clip((spots - thr) * 2.0, 0, 1)
    _blend(img, 1 - 0.6 * pores, np.array([40, 50, 90]) * 0.6, pores)
    if kind in ("skull", "bone", "tissue", "dura"):  # blood vessels: thin ridges of a smooth noise field
        ridge = np.abs(_periodic_noise(rng, n, 1.6, 2, n // 8))
        vessel = np.clip(1 - ridge / rng.uniform(0.03, 0.08), 0, 1) * rng.uniform(0.3, 0.8)
        _blend(img, 1 - vessel, np.array([50, 45, 150]), vessel)
    else:
        speck = np.clip((-spots - thr) * 2.0, 0, 1)
        _blend(img, 1 - 0.5 * speck, np.array([60, 90, 130]) * 0.5, speck)
    if kind in ("cortical", "bone") and rng.random() < 0.7:  # fine straight scratches (burr marks)
        lines = np.zeros((n, n), np.float32)
        for _ in range(int(rng.integers(20, 80))):
            p = rng.uniform(0, n, 2)
            d = rng.uniform(-1, 1, 2) * rng.uniform(40, 300)
            cv2.line(lines, tuple(int(v) for v in p), tuple(int(v) for v in p + d), float(rng.uniform(0.3, 1)), 1,
                     cv2.LINE_AA)
        _blend(img, 1 - 0.25 * lines, add=255.0 * 0.25 * lines * (rng.random() < 0.5))
    if kind == "tissue":  # wet specular glints
        glint = np.clip((_periodic_noise(rng, n, 0.5, n // 20, n // 3) - 2.4) * 3, 0, 1)
        _blend(img, 1 - glint, add=250.0 * glint)
    return np.ascontiguousarray(np.moveaxis(np.clip(img, 0, 255).astype(np.uint8), 0, -1))


class TextureBank:
    """Pre-generated periodic specimen textures and a sensor-noise bank (built once per seed)."""

    _cache: dict[tuple[int, int, int], TextureBank] = {}

    def __init__(self, seed: int, n_textures: int = 32, size: int = 1024,
                 K: Intrinsics = DEFAULT_INTRINSICS) -> None:
        rng = np.random.default_rng(seed)
        k0 = int(rng.integers(len(TEXTURE_KINDS)))  # every kind is in a bank of ≥ 6
        self.textures = [make_texture(rng, size, TEXTURE_KINDS[(k0 + i) % len(TEXTURE_KINDS)])
                         for i in range(n_textures)]
        self.size = size
        noise = rng.normal(128.0, 12.0, (K.height + 64, K.width + 64, 3))
        self.noise = np.clip(noise, 0, 255).astype(np.uint8)

    @classmethod
    def get(cls, seed: int, n_textures: int = 32, size: int = 1024) -> TextureBank:
        key = (seed, n_textures, size)
        if key not in cls._cache:
            cls._cache[key] = cls(seed, n_textures, size)
        return cls._cache[key]
