"""``fovcam tracker train|eval|finetune|refine`` sub-commands (torch is imported only inside the handlers).

``eval --data DIR`` scores a labelled folder of the lab's own images instead of rendered frames;
``finetune --data DIR --out W.pt`` fine-tunes weights on such folders (:mod:`controller.tracker.finetune`);
``refine --weights W.pt --out W2.pt`` adds the full-resolution second look (:mod:`controller.tracker.refine_train`).
"""

from __future__ import annotations

import argparse
import json


def _train(args: argparse.Namespace) -> int:
    from controller.tracker.train import train

    card = train(args.out, model_name=args.model, images=args.images, epochs=args.epochs, seed=args.seed,
                 batch=args.batch, threads=args.threads, workers=args.workers, neg_fraction=args.neg_fraction,
                 val_negatives=args.val_negatives, threshold=args.threshold, backgrounds=args.backgrounds,
                 init=args.init, lr=args.lr, cache=args.cache,
                 bf16={"auto": None, "on": True, "off": False}[args.bf16])
    print(json.dumps(card["validation"], indent=2))
    print(f"wrote {args.out} ({card['wall_s']:.0f} s)")
    return 0


def _fail(action: str, message: str) -> int:
    import sys

    print(f"fovcam tracker {action}: {message}", file=sys.stderr)
    return 2


def _check_files(args: argparse.Namespace) -> str | None:
    """One line naming the bad --data / --weights, or None."""
    import os

    for d in args.data or []:
        if not os.path.isdir(d):
            return f"--data {d}: not a folder"
    if args.weights is not None and not os.path.isfile(args.weights):
        return f"--weights {args.weights}: no such file"
    return None


def _eval_data(args: argparse.Namespace) -> int:
    from controller.tracker.coco import LabelFileError
    from controller.tracker.labelled import evaluate_folders

    if (msg := _check_files(args)) is not None:
        return _fail("eval", msg)
    try:
        res = evaluate_folders(args.data, args.weights, threads=args.threads,
                               bf16={"auto": None, "on": True, "off": False}[args.bf16], per_image=args.per_image)
    except LabelFileError as e:
        return _fail("eval", str(e))
    print(json.dumps(res, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0


def _finetune(args: argparse.Namespace) -> int:
    import math

    from controller.tracker.coco import LabelFileError
    from controller.tracker.finetune import finetune

    if (msg := _check_files(args)) is not None:
        return _fail("finetune", msg)
    if args.epochs < 1:
        return _fail("finetune", f"--epochs must be >= 1, got {args.epochs}")
    if args.minutes is not None and not (math.isfinite(args.minutes) and args.minutes > 0):
        return _fail("finetune", f"--minutes must be > 0, got {args.minutes:g}")
    if args.batch < 2:
        return _fail("finetune", f"--batch must be >= 2, got {args.batch}")
    if not args.out.endswith(".pt"):
        return _fail("finetune", f"--out must be a .pt file (the card goes beside it as .json), got {args.out!r}")
    try:
        card = finetune(args.data, args.out, weights=args.weights, epochs=args.epochs, minutes=args.minutes,
                        batch=args.batch, seed=args.seed, threads=args.threads,
                        bf16={"auto": None, "on": True, "off": False}[args.bf16],
                        log=lambda m: print(m, flush=True))
    except LabelFileError as e:
        return _fail("finetune", str(e))
    print(json.dumps({"validation_start": card["validation_start"], "validation": card["validation"],
                      "threshold_rule": card["threshold_rule"]}, indent=2))
    print(f"wrote {args.out} ({card['wall_s']:.0f} s)")
    return 0


def _refine(args: argparse.Namespace) -> int:
    from controller.tracker.coco import LabelFileError

    if (msg := _check_files(args)) is not None:
        return _fail("refine", msg)
    if not args.out.endswith(".pt"):
        return _fail("refine", f"--out must be a .pt file (the card goes beside it as .json), got {args.out!r}")
    for name, v, lo in (("--images", args.images, 20), ("--epochs", args.epochs, 1), ("--batch", args.batch, 2)):
        if v < lo:
            return _fail("refine", f"{name} must be >= {lo}, got {v}")
    from controller.tracker.refine_train import train_refiner

    try:
        card = train_refiner(args.weights, args.out, images=args.images, seed=args.seed, epochs=args.epochs,
                             lr=args.lr, batch=args.batch, threads=args.threads, workers=args.workers,
                             backgrounds=args.backgrounds, log=lambda m: print(m, flush=True), data_dirs=args.data)
    except LabelFileError as e:
        return _fail("refine", str(e))
    print(json.dumps(card["refiner"]["validation"], indent=2))
    print(f"wrote {args.out} ({card['refiner']['wall_s']:.0f} s)")
    return 0


def _eval(args: argparse.Namespace) -> int:
    import os
    import sys

    if args.data:
        return _eval_data(args)

    from controller.tracker.evaluate import evaluate
    from controller.tracker.infer import DEFAULT_WEIGHTS

    card_path = os.path.splitext(args.weights or DEFAULT_WEIGHTS)[0] + ".json"
    if os.path.exists(card_path):
        with open(card_path) as f:
            train_seed = json.load(f).get("seed")
        if train_seed == args.seed:
            print(f"warning: --seed {args.seed} is the training data seed; these frames are not held out",
                  file=sys.stderr)

    res, extra = evaluate(frames=args.frames, seed=args.seed, weights=args.weights, negatives=args.negatives,
                          threads=args.threads, bf16={"auto": None, "on": True, "off": False}[args.bf16],
                          backgrounds=args.backgrounds, rich=args.rich)
    print(json.dumps({**res, **extra}, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({**res, **extra}, f, indent=2)
    if args.plot:
        from controller.tracker.confidence import plot_reliability

        plot_reliability(extra["calibration"]["bins"], args.plot,
                         f"{args.backgrounds}{' rich' if args.rich else ''}, seed {args.seed}: "
                         f"ECE {extra['calibration']['ece']:.3f}")
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("tracker", help="synthetic camera + U-Net drill-tip tracker")
    sub = p.add_subparsers(dest="tracker_command", metavar="ACTION")
    t = sub.add_parser("train", help="render synthetic data and train a tip-heatmap U-Net")
    t.add_argument("--out", default="controller/tracker/weights/lite.pt", help="weights file (.pt); card .json beside")
    t.add_argument("--model", choices=["lite", "resnet18"], default="lite")
    t.add_argument("--images", type=int, default=4000, help="full-res frames to render (9:1 train/val)")
    t.add_argument("--epochs", type=int, default=55)
    t.add_argument("--neg-fraction", type=float, default=0.35, help="tip-absent share (mostly hard negatives)")
    t.add_argument("--val-negatives", type=int, default=400, help="extra tip-absent validation frames")
    t.add_argument("--threshold", type=float, default=None,
                   help="confidence threshold (default: calibrated, <= 0.5%% false detections on validation)")
    t.add_argument("--backgrounds", choices=["procedural", "photos", "mixed"], default="mixed",
                   help="specimen backgrounds: procedural textures, real photos (training split), or both")
    t.add_argument("--init", default=None, help="weights to start from (fine-tune) instead of a fresh network")
    t.add_argument("--lr", type=float, default=3e-3, help="peak learning rate (OneCycle)")
    t.add_argument("--cache", default=None, help="folder for the rendered frames; a rerun with the same data skips rendering")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--batch", type=int, default=16)
    t.add_argument("--threads", type=int, default=2, help="torch threads")
    t.add_argument("--workers", type=int, default=2, help="rendering processes")
    t.add_argument("--bf16", choices=["auto", "on", "off"], default="auto", help="bf16 autocast (auto: AMX only)")
    t.set_defaults(func=_train)
    e = sub.add_parser("eval", help="full-resolution evaluation on held-out synthetic frames, or on labelled "
                                    "folders (--data)")
    e.add_argument("--frames", type=int, default=500, help="frames with a visible tip")
    e.add_argument("--negatives", type=int, default=200, help="extra frames without a visible tip")
    e.add_argument("--seed", type=int, default=1000, help="data seed (must differ from the training seed)")
    e.add_argument("--weights", default=None, help="weights .pt (default: shipped lite.pt)")
    e.add_argument("--threads", type=int, default=1, help="torch threads for inference")
    e.add_argument("--bf16", choices=["auto", "on", "off"], default="auto")
    e.add_argument("--backgrounds", choices=["procedural", "photos", "mixed"], default="procedural",
                   help="procedural textures of the seed, the held-out photo split, or both (mixed)")
    e.add_argument("--rich", action="store_true", help="the training set's domain randomisation, not the sim's look")
    e.add_argument("--json", default=None, help="write the metrics JSON here")
    e.add_argument("--plot", default=None, help="write the reliability diagram (PNG) here")
    e.add_argument("--data", action="append", default=None, metavar="DIR",
                   help="a labelled folder (images + labels.coco.json; repeatable): score its labelled images "
                        "instead of rendered frames (--frames/--negatives/--seed unused)")
    e.add_argument("--per-image", action="store_true", help="with --data: each image's prediction in the JSON")
    e.set_defaults(func=_eval)
    f = sub.add_parser("finetune", help="fine-tune weights on labelled folders of your own camera's images",
                       description="Start from --weights (default the shipped lite.pt), train on the labelled "
                                   "images of every --data folder (every 5th held out for validation), "
                                   "recalibrate the threshold on the held-out tip-absent images when there are "
                                   ">= 20 of them, and write --out (.pt) and its model card (.json beside).")
    f.add_argument("--data", action="append", required=True, metavar="DIR",
                   help="a labelled folder (images + labels.coco.json); repeatable")
    f.add_argument("--out", required=True, help="weights file to write (.pt); card .json beside")
    f.add_argument("--weights", default=None, help="start weights .pt (default: shipped lite.pt)")
    f.add_argument("--epochs", type=int, default=30, help="passes over the training images (default 30)")
    f.add_argument("--minutes", type=float, default=10.0,
                   help="wall-clock budget of the training steps: the run ends at --epochs or here, whichever "
                        "comes first, its learning-rate schedule complete (default 10)")
    f.add_argument("--batch", type=int, default=16)
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--threads", type=int, default=2, help="torch threads")
    f.add_argument("--bf16", choices=["auto", "on", "off"], default="auto", help="bf16 autocast (auto: AMX only)")
    f.set_defaults(func=_finetune)
    r = sub.add_parser("refine", help="train the second look (a full-resolution crop network) for weights",
                       description="Render --images frames of data seed --seed (or read the labelled images "
                                   "of every --data folder), run the first network of --weights on each, train "
                                   "a crop network on full-resolution crops at its peak "
                                   "(controller/tracker/refine.py) and write --weights with it added as --out "
                                   "(.pt) and the card (.json beside) with a 'refiner' section. With --data, "
                                   "every 5th labelled image is held out and training starts from the refiner "
                                   "--weights carry, if any.")
    r.add_argument("--weights", required=True, help="weights .pt whose first network's peaks are refined")
    r.add_argument("--out", required=True, help="weights file to write (.pt; may be --weights itself)")
    r.add_argument("--data", action="append", default=None, metavar="DIR",
                   help="a labelled folder of your camera's images (images + labels.coco.json; repeatable) "
                        "instead of rendered frames")
    r.add_argument("--images", type=int, default=6000, help="frames to render (default 6000; 10%% validation)")
    r.add_argument("--seed", type=int, default=11, help="data seed (default 11)")
    r.add_argument("--epochs", type=int, default=10, help="passes over the training crops (default 10)")
    r.add_argument("--lr", type=float, default=None,
                   help="peak learning rate (default 2e-3; 1e-4 when --data starts from the refiner --weights carry)")
    r.add_argument("--batch", type=int, default=48)
    r.add_argument("--backgrounds", choices=["procedural", "photos", "mixed"], default="mixed")
    r.add_argument("--threads", type=int, default=2, help="torch threads")
    r.add_argument("--workers", type=int, default=2, help="rendering processes")
    r.set_defaults(func=_refine)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry: ``python -m controller.cli.tracker train|eval ...`` (same as ``fovcam tracker``)."""
    parser = argparse.ArgumentParser(prog="fovcam")
    add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["tracker", *(argv if argv is not None else __import__("sys").argv[1:])])
    return int(args.func(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
