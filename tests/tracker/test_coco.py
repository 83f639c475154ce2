"""controller.tracker.coco: COCO keypoint labels round trip, the pixel convention, one-line errors."""

import json

import cv2
import numpy as np
import pytest

from controller.tracker.coco import (
    LABELS_FILE,
    Label,
    LabelFileError,
    from_coco,
    from_pixel,
    load_labels,
    save_labels,
    to_coco,
    to_pixel,
)
from controller.tracker.labelled import load_set, to_net


def _folder(tmp_path, n=3, size=(64, 48)):
    for i in range(n):
        cv2.imwrite(str(tmp_path / f"im{i}.png"), np.full((size[1], size[0], 3), 40 * i, np.uint8))
    return tmp_path


def test_round_trip_and_document_shape(tmp_path):
    labels = {"im0.png": Label(64, 48, (10.5, 20.25)), "im2.png": Label(64, 48, None)}
    path = save_labels(_folder(tmp_path), labels)
    assert path.name == LABELS_FILE and not list(tmp_path.glob(".labels.*"))  # no temporary left
    assert load_labels(tmp_path) == labels  # im1 was skipped: not labelled, not listed
    doc = json.loads(path.read_text())
    assert [im["file_name"] for im in doc["images"]] == ["im0.png", "im2.png"]
    assert doc["categories"] == [{"id": 1, "name": "drill", "supercategory": "instrument", "keypoints": ["tip"],
                                  "skeleton": []}]
    (ann,) = doc["annotations"]  # the absent image has none (a COCO negative image)
    assert ann["image_id"] == doc["images"][0]["id"] and ann["keypoints"] == [10.5, 20.25, 2]
    assert ann["num_keypoints"] == 1 and ann["category_id"] == 1


def test_pixel_convention():
    # COCO: top-left corner of the image at (0, 0); the tracker: pixel centres at integers
    assert to_pixel(0.5, 0.5) == (0.0, 0.0) and from_pixel(0.0, 0.0) == (0.5, 0.5)
    assert to_pixel(*from_pixel(959.0, 539.0)) == (959.0, 539.0)
    # a 1920×1080 image's pixel centre (959.5, 539.5) maps to the 576 input's centre (287.5, 287.5)
    assert to_net(959.5, 539.5, 1920, 1080) == (287.5, 287.5)
    assert to_net(0.0, 0.0, 1920, 1080) == pytest.approx((0.5 * 576 / 1920 - 0.5, 0.5 * 576 / 1080 - 0.5))


def test_load_set_maps_the_tip_to_network_pixels(tmp_path):
    save_labels(_folder(tmp_path, size=(1920, 1080)), {"im0.png": Label(1920, 1080, (960.0, 540.0)),
                                                       "im1.png": Label(1920, 1080, None)})
    s = load_set([tmp_path])
    assert s.counts() == {"images": 2, "visible": 1, "absent": 1} and s.images.shape == (2, 576, 576, 3)
    assert s.xy[0] == pytest.approx((287.5, 287.5)) and np.isnan(s.xy[1]).all()
    assert s.tips[0] == pytest.approx((959.5, 539.5)) and list(s.status) == [0, 2]


def test_other_tools_absent_annotation_and_occluded_tip():
    doc = to_coco({"a.jpg": Label(10, 10, (1.0, 2.0)), "b.jpg": Label(10, 10, (3.0, 4.0))})
    doc["annotations"][1]["keypoints"] = [0, 0, 0]  # "no tip" the other way
    doc["annotations"][0]["keypoints"][2] = 1  # labelled, occluded: still the tip
    assert from_coco(doc) == {"a.jpg": Label(10, 10, (1.0, 2.0)), "b.jpg": Label(10, 10, None)}


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.pop("images"), r"labels.coco.json.images: missing"),
    (lambda d: d["images"][0].pop("width"), r"images\[0\].width: missing"),
    (lambda d: d["images"][0].update(file_name="../x.jpg"), r"images\[0\].file_name: must be a plain file name"),
    (lambda d: d["images"][1].update(id=1), r"images\[1\].id: must be a unique integer"),
    (lambda d: d["annotations"][0]["keypoints"].__setitem__(0, 11.0), r"annotations\[0\].keypoints\[0\]: must be "
                                                                      r"a number in \[0, 10\], got 11.0"),
    (lambda d: d["annotations"][0].update(keypoints=[1, 2]), r"annotations\[0\].keypoints: must be \[x, y, v"),
    (lambda d: d["annotations"][0].update(image_id=99), r"annotations\[0\].image_id: 99 is not an image id"),
    (lambda d: d["categories"][0].update(name="saw"), r"categories: no category named 'drill'"),
    (lambda d: d["annotations"].append(dict(d["annotations"][0], id=2)), r"has a second visible tip"),
])
def test_bad_documents_name_the_field(edit, message):
    doc = to_coco({"a.jpg": Label(10, 10, (1.0, 2.0)), "b.jpg": Label(10, 10, None)})
    edit(doc)
    with pytest.raises(LabelFileError, match=message) as e:
        from_coco(doc)
    assert "\n" not in str(e.value)


def test_bad_files(tmp_path):
    _folder(tmp_path, n=1)
    with pytest.raises(LabelFileError, match="no labels file"):
        load_labels(tmp_path)
    assert load_labels(tmp_path, missing_ok=True) == {}
    (tmp_path / LABELS_FILE).write_text("{not json")
    with pytest.raises(LabelFileError, match="not readable JSON"):
        load_labels(tmp_path)
    save_labels(tmp_path, {"gone.png": Label(64, 48, None)})
    with pytest.raises(LabelFileError, match="'gone.png' is not an image in"):
        load_labels(tmp_path)
    save_labels(tmp_path, {"im0.png": Label(32, 48, None)})
    with pytest.raises(LabelFileError, match=r"im0.png: is 64×48 px, the labels file says width 32, height 48"):
        load_set([tmp_path])
