r"""Real photographs as specimen backgrounds: packaged photo sets, a split by source, a bank.

Sources (Debian packages; each is optional, a missing one is left out and reported):

* ``opencv``: ``opencv-doc``'s ``examples/data`` (photos of people, fruit, buildings, boards, cards,
  a baboon, graffiti, …; JPEG/PNG ≥ 200 px);
* ``openarena``: ``openarena-081-textures`` (the game's photographic textures: rock, metal, wood,
  organics, …; JPEG/TGA ≥ 128 px inside ``pak4-textures.pk3``);
* ``gnome``: ``gnome-backgrounds`` (desktop wallpapers, WebP).

Never scikit-image's ``skimage.data``: those images are kept for an independent check.

Split: by **group of source images**, not by crop: ``held_out`` when the first byte of
``sha1(family/group)`` is below 52 (≈ 20 %). A group is a texture folder (openarena), a file stem
without its trailing digits and L/R/-l/-d suffix (opencv ``left01``…``left14`` → ``left``, gnome
``wood-l``/``wood-d`` → ``wood``), so near-duplicates never straddle the split.

A :class:`PhotoBank` has the interface of :class:`~controller.tracker.textures.TextureBank`
(``textures``, ``noise``, ``size``) plus ``periodic`` (False: the renderer mirrors at the border
instead of wrapping) and ``family`` per texture.
"""

from __future__ import annotations

import glob
import hashlib
import io
import os
import re
import zipfile
from dataclasses import dataclass

import cv2
import numpy as np

from controller.kinematics.camera import DEFAULT_INTRINSICS, Intrinsics

OPENCV_DIR = "/usr/share/doc/opencv-doc/examples/data"
OPENARENA_PK3 = "/usr/share/games/openarena/baseoa/pak4-textures.pk3"
GNOME_DIR = "/usr/share/backgrounds/gnome"
FAMILIES = ("opencv", "openarena", "gnome")
SPLITS = ("train", "held_out")
_HELD_OUT_BELOW = 52  # sha1 first byte < 52 of 256: ≈ 20 % of the groups
FAMILY_WEIGHT = {"opencv": 0.45, "openarena": 0.4, "gnome": 0.15}  # share of a bank's textures
_MIN_SIDE = {"opencv": 200, "openarena": 128, "gnome": 200}


@dataclass(frozen=True)
class PhotoRef:
    """One source image: its family, group (the split unit), a name and how to read its bytes."""

    family: str
    group: str
    name: str
    path: str  # a file, or "<pk3>::<member>"

    @property
    def split(self) -> str:
        h = hashlib.sha1(f"{self.family}/{self.group}".encode()).digest()[0]
        return "held_out" if h < _HELD_OUT_BELOW else "train"

    def read(self) -> np.ndarray | None:
        """BGR uint8 image, or None if it does not decode."""
        if "::" in self.path:
            pk3, member = self.path.split("::", 1)
            with zipfile.ZipFile(pk3) as z:
                data = z.read(member)
        else:
            with open(self.path, "rb") as f:
                data = f.read()
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:  # TGA: OpenCV has no reader, Pillow has
            try:
                from PIL import Image

                img = cv2.cvtColor(np.asarray(Image.open(io.BytesIO(data)).convert("RGB")), cv2.COLOR_RGB2BGR)
            except Exception:  # noqa: BLE001 - an unreadable file is left out
                return None
        return img if min(img.shape[:2]) >= _MIN_SIDE[self.family] else None


def _stem_group(name: str) -> str:
    stem = os.path.splitext(os.path.basename(name))[0].lower()
    stem = re.sub(r"(-[ld]|[_-]?\d+)$", "", stem)
    return re.sub(r"(?<=[a-z])[lr]$", "", stem) or stem  # aloeL / aloeR -> aloe


def list_photos(family: str | None = None) -> list[PhotoRef]:
    """Every source image installed, sorted (family, group, name); ``family`` filters."""
    refs: list[PhotoRef] = []
    if family in (None, "opencv"):
        for p in sorted(glob.glob(os.path.join(OPENCV_DIR, "*"))):
            if p.lower().endswith((".jpg", ".jpeg", ".png")):
                refs.append(PhotoRef("opencv", _stem_group(p), os.path.basename(p), p))
    if family in (None, "openarena") and os.path.exists(OPENARENA_PK3):
        with zipfile.ZipFile(OPENARENA_PK3) as z:
            for info in sorted(z.infolist(), key=lambda i: i.filename):
                parts = info.filename.split("/")
                if (info.filename.lower().endswith((".jpg", ".tga")) and len(parts) >= 3
                        and info.file_size >= 20_000 and parts[1] not in ("sfx", "skies", "nebulae", "flares")):
                    refs.append(PhotoRef("openarena", parts[1], info.filename, f"{OPENARENA_PK3}::{info.filename}"))
    if family in (None, "gnome"):
        for p in sorted(glob.glob(os.path.join(GNOME_DIR, "*"))):
            if p.lower().endswith((".jpg", ".jpeg", ".png", ".webp")):
                refs.append(PhotoRef("gnome", _stem_group(p), os.path.basename(p), p))
    return refs


def split_photos(split: str, family: str | None = None) -> list[PhotoRef]:
    """The source images of one split (``train`` or ``held_out``)."""
    if split not in SPLITS:
        raise ValueError(f"split: {split!r} is not one of {', '.join(SPLITS)}")
    return [r for r in list_photos(family) if r.split == split]


def photo_texture(img: np.ndarray, rng: np.random.Generator, size: int = 1024) -> np.ndarray:
    """A random square crop (½–1 of the shorter side) of ``img``, resized to size×size, random flip."""
    h, w = img.shape[:2]
    side = int(min(h, w) * rng.uniform(0.5, 1.0))
    y0, x0 = int(rng.integers(0, h - side + 1)), int(rng.integers(0, w - side + 1))
    crop = img[y0:y0 + side, x0:x0 + side]
    if rng.random() < 0.5:
        crop = crop[:, ::-1]
    return np.ascontiguousarray(cv2.resize(crop, (size, size), interpolation=cv2.INTER_AREA if side > size
                                           else cv2.INTER_CUBIC))


class PhotoBank:
    """``n`` photo textures drawn from one split, and a sensor-noise bank.

    Each texture: a family by :data:`FAMILY_WEIGHT` (among those installed), a group of that
    family, an image of the group, then a random crop (:func:`photo_texture`).

    Same attributes as :class:`~controller.tracker.textures.TextureBank`; ``periodic`` is all False
    (mirror at the border) and ``family[i]`` names each texture's source family. Deterministic in
    ``seed``. Raises ValueError when no source image of the split is installed.
    """

    _cache: dict[tuple, PhotoBank] = {}

    def __init__(self, split: str, seed: int, n: int = 96, size: int = 1024,
                 K: Intrinsics = DEFAULT_INTRINSICS) -> None:
        refs = split_photos(split)
        by_family: dict[str, dict[str, list[PhotoRef]]] = {}
        for r in refs:  # family -> group -> images: a group is drawn first, so one big folder does not dominate
            by_family.setdefault(r.family, {}).setdefault(r.group, []).append(r)
        if not by_family:
            raise ValueError(f"no {split} photos installed (apt-get install opencv-doc gnome-backgrounds "
                             "openarena-081-textures)")
        rng = np.random.default_rng(seed)
        self.textures, self.family, self.sources = [], [], []
        fams = sorted(by_family)
        while len(self.textures) < n:
            w = np.array([FAMILY_WEIGHT[f] for f in fams])
            fam = fams[int(rng.choice(len(fams), p=w / w.sum()))]
            groups = by_family[fam]
            group = sorted(groups)[int(rng.integers(len(groups)))]
            ref = groups[group][int(rng.integers(len(groups[group])))]
            img = ref.read()
            if img is None:
                groups[group].remove(ref)
                if not groups[group]:
                    del groups[group]
                if not groups:
                    fams.remove(fam)
                    if not fams:
                        raise ValueError(f"no {split} photo decodes")
                continue
            self.textures.append(photo_texture(img, rng, size))
            self.family.append(fam)
            self.sources.append(f"{ref.family}/{ref.name}")
        self.periodic = [False] * len(self.textures)
        self.size = size
        noise = rng.normal(128.0, 12.0, (K.height + 64, K.width + 64, 3))
        self.noise = np.clip(noise, 0, 255).astype(np.uint8)

    @classmethod
    def get(cls, split: str, seed: int, n: int = 96, size: int = 1024) -> PhotoBank:
        key = (split, seed, n, size)
        if key not in cls._cache:
            cls._cache[key] = cls(split, seed, n, size)
        return cls._cache[key]


class MixedBank:
    """Procedural textures followed by photos, one bank (``family`` "procedural" for the former)."""

    def __init__(self, procedural, photos: PhotoBank) -> None:
        self.textures = list(procedural.textures) + list(photos.textures)
        self.periodic = [True] * len(procedural.textures) + list(photos.periodic)
        self.family = ["procedural"] * len(procedural.textures) + list(photos.family)
        self.size, self.noise = procedural.size, procedural.noise
        self.n_procedural = len(procedural.textures)
