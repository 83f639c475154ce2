import numpy as np
import torch

from controller.tracker import heatmaps, models
from controller.tracker.infer import fold_bn
from controller.tracker.train import spatial_ce


def test_architectures():
    r18 = models.build("resnet18")
    assert models.n_params(r18) == 14_328_209  # == smp.Unet('resnet18', classes=1)
    lite = models.build("lite")
    assert 0.4e6 < models.n_params(lite) < 0.6e6
    with torch.inference_mode():
        assert lite.eval()(torch.zeros(1, 3, 576, 576)).shape == (1, 1, 144, 144)
        assert r18.eval()(torch.zeros(1, 3, 64, 64)).shape == (1, 1, 64, 64)


def test_fold_bn_is_exact():
    torch.manual_seed(0)
    m = models.build("lite")
    for mod in m.modules():
        if isinstance(mod, torch.nn.BatchNorm2d):
            mod.running_mean.uniform_(-0.5, 0.5)
            mod.running_var.uniform_(0.5, 2.0)
    m.eval()
    x = torch.randn(2, 3, 96, 96)
    with torch.inference_mode():
        ref = m(x)
        out = fold_bn(m)(x)
    assert not any(isinstance(mod, torch.nn.BatchNorm2d) for mod in m.modules())
    assert torch.allclose(ref, out, atol=1e-4)


def test_tiny_model_loss_falls():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    m = models.LiteUNet(channels=(8, 16), stem_convs=2)
    x = torch.randn(8, 3, 64, 64) * 0.2
    tg = []
    for b in range(8):  # a bright blob marks the "tip"
        cx, cy = rng.uniform(8, 56, 2)
        yy, xx = np.mgrid[0:64, 0:64]
        x[b, :, :, :] += torch.from_numpy(np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / 8.0)).float() * 3
        g = heatmaps.input_to_grid(cx, 4), heatmaps.input_to_grid(cy, 4)
        tg.append(heatmaps.gaussian_target(16, 16, g if b < 6 else None))
    tg = torch.from_numpy(np.stack(tg))
    x[6:] = torch.randn(2, 3, 64, 64) * 0.2
    opt = torch.optim.AdamW(m.parameters(), 1e-2)
    losses = []
    for _ in range(40):
        loss = spatial_ce(m(x), tg)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.6 * losses[0]


def test_ignored_samples_do_not_contribute_to_the_loss():
    torch.manual_seed(1)
    logits = torch.randn(3, 1, 8, 8)
    tg = torch.from_numpy(np.stack([heatmaps.gaussian_target(8, 8, (3.0, 4.0)), heatmaps.gaussian_target(8, 8, None),
                                    heatmaps.gaussian_target(8, 8, (1.0, 1.0))]))
    per = spatial_ce(logits, tg, reduce=False)
    w = torch.tensor([1.0, 0.0, 1.0])
    assert torch.allclose(spatial_ce(logits, tg, w), (per[0] + per[2]) / 2)
    assert torch.allclose(spatial_ce(logits, tg), per.mean())


def test_crop_status_and_partial_crops():
    from controller.tracker.crops import augment_crop, crop_status

    M = np.array([[1.0, 0, -100], [0, 1.0, -100]])  # crop = image [100, 324)²
    ax = lambda apex, back: np.array([*apex, *back, *back], np.float32)  # noqa: E731
    assert crop_status(ax((200, 200), (210, 200)), M, 224) == 0  # visible
    assert crop_status(ax((102, 200), (95, 200)), M, 224) == 1  # the tip's last 0.2 mm is cut by the crop
    assert crop_status(ax((90, 200), (80, 200)), M, 224) == 2  # apex clearly outside the crop
    assert crop_status(ax((200, 200), (200, 590)), M, 224) == 1  # back point beyond the image edge
    assert crop_status(np.full(6, np.nan, np.float32), M, 224) == 2
    rng = np.random.default_rng(0)
    img = np.full((576, 576, 3), 100, np.uint8)
    for _ in range(50):
        c, p, st = augment_crop(img, np.array([300.0, 300.0]), rng, axis=ax((300, 300), (310, 300)), status=0)
        assert c.shape == (224, 224, 3)
        assert (p is not None) == (st == 0)


def test_threshold_calibration():
    from controller.tracker.train import calibrate_threshold

    neg = np.linspace(0.0, 0.8, 400)  # 400 negatives: 2 may be above the threshold
    t = calibrate_threshold(neg, 0.005)
    assert (neg >= t).sum() <= 2 and (neg >= t - 1e-3).sum() >= 2
    assert calibrate_threshold(np.full(100, 0.01), 0.005) == 0.1  # floor
