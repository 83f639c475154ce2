"""Frame folders for the console's Label page: list them, serve their images, and keep each folder's
tip labels in ``labels.coco.json`` (:mod:`controller.tracker.coco`, written atomically on every change).

Folders are the sub-folders of the labels directory (``Settings.labels_dir``, default
``<runs dir>/frames``, where ``fovcam runs frames ID`` writes). Same rule as :mod:`server.runs`: a
folder or image is a plain name (no path separators, no leading dot) of a real folder / regular file
directly inside its parent, never a symlink (images are opened with ``O_NOFOLLOW``); anything else is
"not found". One lock serialises the read-modify-write of the labels files (one server process).
"""

from __future__ import annotations

import os
import re
import stat
import threading
from pathlib import Path

from controller.tracker.coco import (
    IMAGE_EXTENSIONS,
    Label,
    LabelFileError,
    list_images,
    load_labels,
    save_labels,
)
from server.runs import open_regular

NAME = re.compile(r"^[A-Za-z0-9_.\-]{1,128}$")
_LOCK = threading.Lock()


def _plain(name: str) -> bool:
    return bool(NAME.match(name)) and not name.startswith(".")


def folder_path(root: Path, name: str) -> Path | None:
    """The folder ``name`` directly in ``root`` (a real directory, not a symlink), or None."""
    if not _plain(name):
        return None
    p = Path(root) / name
    try:
        return p if stat.S_ISDIR(p.lstat().st_mode) else None
    except OSError:
        return None


def images(folder: Path) -> list[str]:
    """The folder's image files (regular files, not symlinks), sorted by name."""
    out = []
    for n in list_images(folder):
        try:
            if _plain(n) and stat.S_ISREG((folder / n).lstat().st_mode):
                out.append(n)
        except OSError:
            pass
    return out


def _labels(folder: Path) -> dict[str, Label]:
    try:
        return load_labels(folder, missing_ok=True)
    except LabelFileError:
        return {}  # a damaged file: shown as unlabelled; the next save writes a fresh one (the old is kept, .bad)


def summary(folder: Path, labels: dict[str, Label] | None = None) -> dict:
    """``{"name", "images", "labelled", "absent"}`` counts of a folder."""
    labels = _labels(folder) if labels is None else labels
    return {"name": folder.name, "images": len(images(folder)), "labelled": len(labels),
            "absent": sum(lab.tip is None for lab in labels.values())}


def list_folders(root: Path) -> list[dict]:
    """Folders in ``root`` holding images, by name, with their counts."""
    root = Path(root)
    if not root.is_dir():
        return []
    out = []
    for p in sorted(root.iterdir()):
        f = folder_path(root, p.name)
        if f is not None and images(f):
            out.append(summary(f))
    return out


def detail(folder: Path) -> dict:
    """The folder's counts and every image with its label: None, ``"absent"`` or ``[x, y]`` (COCO px)."""
    labels = _labels(folder)
    rows = []
    for n in images(folder):
        lab = labels.get(n)
        rows.append({"file": n, "label": None if lab is None else ("absent" if lab.tip is None else list(lab.tip))})
    return {**summary(folder, labels), "image_list": rows}


def open_image(folder: Path, name: str):
    """(open binary file, media type) of image ``name`` of the folder, or None."""
    if not _plain(name) or Path(name).suffix.lower() not in IMAGE_EXTENSIONS:
        return None
    f = open_regular(folder / name)
    return None if f is None else (f, "image/png" if name.lower().endswith(".png") else "image/jpeg")


def image_size(folder: Path, name: str) -> tuple[int, int] | None:
    """(width, height) [px] of an image of the folder, or None when it is not a readable image."""
    import cv2
    import numpy as np

    opened = open_image(folder, name)
    if opened is None:
        return None
    with opened[0] as f:
        img = cv2.imdecode(np.frombuffer(f.read(), np.uint8), cv2.IMREAD_UNCHANGED)
    return None if img is None else (int(img.shape[1]), int(img.shape[0]))


def set_label(folder: Path, name: str, tip: tuple[float, float] | None, size: tuple[int, int]) -> dict:
    """Label image ``name``: tip (x, y) in COCO px, or None for "absent"; returns the folder's counts."""
    with _LOCK:
        labels = _keep_bad(folder)
        labels[name] = Label(size[0], size[1], None if tip is None else (float(tip[0]), float(tip[1])))
        save_labels(folder, labels)
        return summary(folder, labels)


def clear_label(folder: Path, name: str) -> dict:
    """Un-label image ``name`` (back to "not labelled"); returns the folder's counts."""
    with _LOCK:
        labels = _keep_bad(folder)
        if labels.pop(name, None) is not None:
            save_labels(folder, labels)
        return summary(folder, labels)


def _keep_bad(folder: Path) -> dict[str, Label]:
    """The folder's labels; a damaged labels file is renamed ``labels.coco.json.bad`` (kept) first."""
    try:
        return load_labels(folder, missing_ok=True)
    except LabelFileError:
        p = folder / "labels.coco.json"
        os.replace(p, p.with_name(p.name + ".bad"))
        return {}
