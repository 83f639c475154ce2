"""The camera's effects in two halves at once, the JPEG round trip included, give the pixels of the one-thread pass."""

from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import pytest

from controller.tracker.camera_effects import _in_halves, _jpeg


@pytest.fixture(scope="module")
def pool():
    with ThreadPoolExecutor(1) as p:
        yield p


def _image(rng, h, w, k):
    """Blurred noise with a sharp-edged stripe: detail at every scale, colour edges across the split."""
    img = cv2.GaussianBlur(rng.integers(0, 256, (h, w, 3), dtype=np.uint8), (0, 0), 0.5 + k)
    img[:, w // 3: w // 2] = rng.integers(0, 256, 3, dtype=np.uint8)
    img[h // 2 - 3: h // 2 + 5] = 255 - img[h // 2 - 3: h // 2 + 5]  # rows across the split
    return img


def _halves_jpeg(img, quality, pool):
    return _in_halves(lambda r0, r1: _jpeg(img[r0:r1], quality), img.shape[0], pool)


@pytest.mark.parametrize("shape", [(1080, 1920), (360, 640), (368, 640), (353, 647), (64, 48), (97, 33)])
def test_halves_give_the_whole_image_pixels(pool, shape):
    rng = np.random.default_rng(shape[0] * 7 + shape[1])
    for k, quality in enumerate((35, 60, 75, 85, 95)):
        img = _image(rng, *shape, k)
        assert np.array_equal(_halves_jpeg(img, quality, pool), _jpeg(img, quality)), (shape, quality)


class _Counting(ThreadPoolExecutor):
    """A one-worker pool that counts the halves sent to it."""

    def __init__(self):
        super().__init__(1)
        self.jobs = 0

    def submit(self, fn, *args):
        self.jobs += 1
        return super().submit(fn, *args)


def test_splits_from_four_mcu_rows_only_and_only_with_a_pool():
    rng = np.random.default_rng(1)
    with _Counting() as counting:
        for h, jobs in ((63, 0), (64, 1), (200, 2)):  # under 4 MCU rows the frame is not split
            img = _image(rng, h, 80, 1)
            assert np.array_equal(_halves_jpeg(img, 80, counting), _jpeg(img, 80)), h
            assert counting.jobs == jobs, h
    seen = []
    assert _in_halves(lambda r0, r1: seen.append((r0, r1)) or np.zeros((r1 - r0, 1)), 200, None).shape == (200, 1)
    assert seen == [(0, 200)]  # no pool: one pass over the whole frame


@pytest.mark.parametrize("window", [None, (600, 300, 1240, 660), (0, 0, 640, 360), (1280, 720, 1920, 1080),
                                    (13, 7, 77, 70)])
def test_camera_effects_in_halves_give_the_whole_frame_pixels(pool, window):
    """Gain, noise and JPEG on two halves in two threads: the pixels of the one-thread pass, for whole frames
    and windows, over random styles (each gain, tint, noise level and JPEG quality) and frame contents."""
    from controller.kinematics.camera import DEFAULT_INTRINSICS as K_full
    from controller.tracker.camera_effects import camera_effects, window_intrinsics
    from controller.tracker.render import Style
    from controller.tracker.textures import TextureBank

    bank = TextureBank.get(3, 2)
    K = K_full if window is None else window_intrinsics(K_full, window)
    whole = None if window is None else (K_full, window)
    rng = np.random.default_rng(7)
    for k in range(4 if window is None else 8):
        style = Style.random(rng, 2)
        if k == 1:
            style.jpeg_quality = None  # no JPEG: gain and noise only
        frame = _image(rng, K.height, K.width, k % 3)
        one = camera_effects(frame, style, bank, K, np.random.default_rng(k), whole)
        two = camera_effects(frame, style, bank, K, np.random.default_rng(k), whole, pool=pool)
        assert np.array_equal(one, two), (window, k)
