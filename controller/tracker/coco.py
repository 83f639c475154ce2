r"""Tip labels of a folder of camera images as a COCO keypoints file (``DIR/labels.coco.json``).

One category ``drill`` (id 1) with one keypoint ``tip``. The file lists the *labelled* images only:

* tip visible: the image and one ``drill`` annotation with ``keypoints [x, y, 2]``,
  ``num_keypoints 1`` (and a 1×1 ``bbox`` at the tip, as COCO tools expect one);
* tip absent (no tip in the image): the image with **no** annotation, COCO's convention for a
  negative (background) image;
* not labelled (skipped): the image is not listed.

Coordinates: COCO's continuous image coordinates, ``x`` right and ``y`` down [px] with the image's
top-left *corner* at (0, 0), so the centre of pixel (col, row) is at (col + ½, row + ½) — what a
click on the displayed image gives, scaled to the image's own pixels. The tracker's convention
(pixel centres at integers, ``controller/tracker/README.md``) is ``col = x − ½``, ``row = y − ½``
(:func:`to_pixel`), and its centre-adjusted pixel is ``u = col − c_x``, ``v = row − c_y``.

When loading, an annotation with ``keypoints [0, 0, 0]`` / ``num_keypoints 0`` (another tool's way
of saying "no tip") also means absent; ``v = 1`` (labelled, occluded) counts as a visible tip.
Errors are :class:`LabelFileError` with one line naming the file and the field.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

LABELS_FILE = "labels.coco.json"
IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png")
CATEGORY = {"id": 1, "name": "drill", "supercategory": "instrument", "keypoints": ["tip"], "skeleton": []}


class LabelFileError(ValueError):
    """A bad labels file: one line ``<file>: <field>: <what is wrong>``."""


@dataclass(frozen=True)
class Label:
    """One labelled image: ``width`` × ``height`` [px]; ``tip`` (x, y) in COCO coordinates [px]
    (top-left corner at 0, 0) or None when the tip is absent."""

    width: int
    height: int
    tip: tuple[float, float] | None


def to_pixel(x: float, y: float) -> tuple[float, float]:
    """COCO (x, y) [px, corner origin] -> (col, row) with pixel centres at integers."""
    return x - 0.5, y - 0.5


def from_pixel(col: float, row: float) -> tuple[float, float]:
    """(col, row) with pixel centres at integers -> COCO (x, y) [px, corner origin]."""
    return col + 0.5, row + 0.5


def list_images(folder: str | Path) -> list[str]:
    """Image files (``.jpg``, ``.jpeg``, ``.png``, any case) directly in ``folder``, sorted by name."""
    return sorted(p.name for p in Path(folder).iterdir()
                  if p.suffix.lower() in IMAGE_EXTENSIONS and p.is_file() and not p.name.startswith("."))


def to_coco(labels: dict[str, Label]) -> dict:
    """The COCO keypoints document of ``labels`` (file name -> :class:`Label`), images sorted by name."""
    images, annotations = [], []
    for i, name in enumerate(sorted(labels), start=1):
        lab = labels[name]
        images.append({"id": i, "file_name": name, "width": int(lab.width), "height": int(lab.height)})
        if lab.tip is not None:
            x, y = float(lab.tip[0]), float(lab.tip[1])
            annotations.append({"id": len(annotations) + 1, "image_id": i, "category_id": CATEGORY["id"],
                                "keypoints": [x, y, 2], "num_keypoints": 1, "bbox": [x - 0.5, y - 0.5, 1.0, 1.0],
                                "area": 1.0, "iscrowd": 0})
    return {"info": {"description": "fovcam drill-tip labels (controller/tracker/coco.py)", "version": "1"},
            "images": images, "annotations": annotations, "categories": [dict(CATEGORY)]}


def _number(v, where: str, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
        raise LabelFileError(f"{where}: must be a number in [{lo:g}, {hi:g}], got {v!r}")
    return float(v)


def _field(d, key: str, where: str):
    if not isinstance(d, dict) or key not in d:
        raise LabelFileError(f"{where}.{key}: missing")
    return d[key]


def from_coco(doc, source: str = LABELS_FILE) -> dict[str, Label]:
    """Parse a COCO keypoints document into file name -> :class:`Label`; :class:`LabelFileError` on
    anything malformed (``source`` names the file in the message)."""
    if not isinstance(doc, dict):
        raise LabelFileError(f"{source}: must be a JSON object")
    for key in ("images", "categories"):
        if not isinstance(_field(doc, key, source), list):
            raise LabelFileError(f"{source}.{key}: must be a list")
    anns = doc.get("annotations", [])
    if not isinstance(anns, list):
        raise LabelFileError(f"{source}.annotations: must be a list")
    cats = {c.get("name"): c for c in doc["categories"] if isinstance(c, dict)}
    if "drill" not in cats:
        raise LabelFileError(f"{source}.categories: no category named 'drill'")
    cat = cats["drill"]
    if cat.get("keypoints", [None])[:1] != ["tip"]:
        raise LabelFileError(f"{source}.categories[drill].keypoints: first keypoint must be 'tip', "
                             f"got {cat.get('keypoints')!r}")
    by_id: dict[int, tuple[str, int, int]] = {}
    for i, im in enumerate(doc["images"]):
        where = f"{source}.images[{i}]"
        name = _field(im, "file_name", where)
        if not isinstance(name, str) or not name or "/" in name or "\\" in name or name.startswith("."):
            raise LabelFileError(f"{where}.file_name: must be a plain file name, got {name!r}")
        w = int(_number(_field(im, "width", where), f"{where}.width", 1, 1e5))
        h = int(_number(_field(im, "height", where), f"{where}.height", 1, 1e5))
        iid = _field(im, "id", where)
        if not isinstance(iid, int) or iid in by_id:
            raise LabelFileError(f"{where}.id: must be a unique integer, got {iid!r}")
        if any(n == name for n, _, _ in by_id.values()):
            raise LabelFileError(f"{where}.file_name: {name!r} is listed twice")
        by_id[iid] = (name, w, h)
    tips: dict[int, tuple[float, float]] = {}
    for k, a in enumerate(anns):
        where = f"{source}.annotations[{k}]"
        iid = _field(a, "image_id", where)
        if iid not in by_id:
            raise LabelFileError(f"{where}.image_id: {iid!r} is not an image id")
        if _field(a, "category_id", where) != cat.get("id"):
            continue  # another category: not ours
        kp = _field(a, "keypoints", where)
        if not isinstance(kp, list) or len(kp) < 3:
            raise LabelFileError(f"{where}.keypoints: must be [x, y, v, ...], got {kp!r}")
        name, w, h = by_id[iid]
        v = _number(kp[2], f"{where}.keypoints[2]", 0, 2)
        if v == 0:
            continue  # "not labelled" keypoint: no tip in this image
        if iid in tips:
            raise LabelFileError(f"{where}.image_id: image {name!r} has a second visible tip")
        tips[iid] = (_number(kp[0], f"{where}.keypoints[0]", 0, w), _number(kp[1], f"{where}.keypoints[1]", 0, h))
    return {name: Label(w, h, tips.get(iid)) for iid, (name, w, h) in by_id.items()}


def labels_path(folder: str | Path) -> Path:
    """``folder/labels.coco.json``."""
    return Path(folder) / LABELS_FILE


def load_labels(folder: str | Path, missing_ok: bool = False) -> dict[str, Label]:
    """The labels of ``folder`` (file name -> :class:`Label`); {} for a folder without a labels file
    when ``missing_ok``. Every labelled file must exist in the folder."""
    path = labels_path(folder)
    if not path.exists():
        if missing_ok:
            return {}
        raise LabelFileError(f"{path}: no labels file (label the folder first: the console's Label page)")
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise LabelFileError(f"{path}: not readable JSON ({e})") from None
    labels = from_coco(doc, str(path))
    present = set(list_images(folder))
    for name in labels:
        if name not in present:
            raise LabelFileError(f"{path}: images: {name!r} is not an image in {folder}")
    return labels


def save_labels(folder: str | Path, labels: dict[str, Label]) -> Path:
    """Write ``folder/labels.coco.json`` atomically (a temporary file in the folder, then rename)."""
    path = labels_path(folder)
    fd, tmp = tempfile.mkstemp(prefix=".labels.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(to_coco(labels), f, indent=1)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
