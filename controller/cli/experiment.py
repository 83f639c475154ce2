"""``fovcam experiment``: the paper's experiment, headless, with a table, JSON and a figure.

``--rig FILE`` runs it on a rig file's platform (``docs/rig.md``): its robots, its prior for the true
parameters and the adaptation's bounds, its workspace circle and start pose; a bad file exits 2 with
one line.
"""

from __future__ import annotations

import argparse
import json
import sys

__all__ = ["add_parser"]


def _positive(name, most=None):
    def parse(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--{name} must be a number, got {s!r}") from None
        if not v > 0:
            raise argparse.ArgumentTypeError(f"--{name} must be > 0, got {s}")
        if most is not None and not v <= most:
            raise argparse.ArgumentTypeError(f"--{name} must be at most {most}, got {s}")
        return v
    return parse


def _fraction(s):
    v = float(s)
    if not 0 <= v < 1:
        raise argparse.ArgumentTypeError(f"--dropout must be in [0, 1), got {s}")
    return v


def _nonneg(name):
    def parse(s):
        v = float(s)
        if not v >= 0:
            raise argparse.ArgumentTypeError(f"--{name} must be ≥ 0, got {s}")
        return v
    return parse


def _in_range(name, lo, hi, closed=False):
    def parse(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--{name} must be a number, got {s!r}") from None
        if not ((lo <= v <= hi) if closed else (lo < v < hi)):
            raise argparse.ArgumentTypeError(f"--{name} must be in {'[' if closed else '('}{lo:g}, {hi:g}"
                                             f"{']' if closed else ')'}, got {s}")
        return v
    return parse


def add_parser(sub) -> None:
    from controller.control.adaptation_subset import ADAPT_SUBSETS
    from controller.control.scenario import NEUTRAL_VIEWS
    from controller.experiment.run import CONTROLLERS
    from controller.kinematics.platform import MISMATCH_PROFILES
    from controller.sim.unet_tracker import RENDER_MODES

    p = sub.add_parser(
        "experiment",
        help="run the paper's experiment headless (kinematic vs adaptive), faster than real time",
        description="R1's drill tip follows a 4 cm circle (period 30 s) while R2's camera keeps it in view; "
        "the simulator moves the true robots, the controller sees only joint positions and camera pixels.",
    )
    p.add_argument("--rig", metavar="FILE", default=None,
                   help="rig file (rigs/*.toml, docs/rig.md): platform, prior of the true parameters and of the "
                   "adaptation's bounds, workspace circle, start pose (default: the paper's platform, "
                   "= rigs/paper.toml)")
    p.add_argument("--controller", choices=CONTROLLERS, default="kinematic", help="task QP only, or with adaptation")
    p.add_argument("--duration", type=_positive("duration"), default=60.0, help="sim time [s] (default 60)")
    p.add_argument("--seed", type=int, default=0, help="mismatch seed (default 0)")
    p.add_argument("--mismatch", choices=sorted(MISMATCH_PROFILES), default="typical",
                   help="error profile of the true parameters; none = model is exact; with --rig: the rig's "
                   "prior × 1 (typical), × 0.5 (small) or × 0 (none)")
    p.add_argument("--mismatch-scale", type=_positive("mismatch-scale", 10.0), default=1.0, metavar="S",
                   help="× the profile's errors (same draws) and the adaptation's prior bounds with them, "
                   "e.g. 2 or 4 (default 1, at most 10)")
    p.add_argument("--rate", type=_positive("rate"), default=250.0, help="control rate [Hz] (default 250)")
    p.add_argument("--tracker", choices=("oracle", "unet"), default="oracle",
                   help="oracle = projected true tip; unet = rendered frames through the network")
    p.add_argument("--backgrounds", choices=("procedural", "photos"), default="procedural",
                   help="with --tracker unet: the rendered specimen, a procedural texture or a held-out photo")
    p.add_argument("--render", choices=RENDER_MODES, default="window",
                   help="with --tracker unet: window = the deployed tracker (a 192² window around the last tip, the "
                   "whole frame on a miss and every 16th frame), rendering only what it reads (default); "
                   "full = whole 1920×1080 frames through the full-frame tracker")
    p.add_argument("--neutral", choices=NEUTRAL_VIEWS, default="centre",
                   help="R2's weak preference: centre = keep the tip centred at the focus distance (default); "
                   "fixed = the paper's fixed start position; auto = centred and in focus, the viewing direction "
                   "chosen online for the largest margin to R2's joint limits and the stage and robot-robot "
                   "collision constraints (docs/results/neutral_view.md)")
    p.add_argument("--pixel-noise", type=_nonneg("pixel-noise"), default=0.0, metavar="PX", help="tracker noise σ [px]")
    p.add_argument("--latency-ms", type=_nonneg("latency-ms"), default=0.0, metavar="MS", help="frame latency [ms]")
    p.add_argument("--dropout", type=_fraction, default=0.0, metavar="P", help="probability a frame is lost")
    p.add_argument("--outliers", type=_in_range("outliers", 0, 1, closed=True), default=0.0, metavar="P",
                   help="probability a kept frame is a false detection: a confident pixel uniform over the image")
    p.add_argument("--tracker-rate", type=_positive("tracker-rate"), default=32.0, metavar="HZ",
                   help="tracker frame rate [Hz] (default 32, at most --rate)")
    p.add_argument("--vibration-mm", type=_in_range("vibration-mm", 0, 5, closed=True), default=0.0, metavar="A",
                   help="camera-mount vibration amplitude [mm] along the camera's x axis, true camera only "
                   "(oracle tracker; default 0)")
    p.add_argument("--vibration-hz", type=_positive("vibration-hz", 100.0), default=10.0, metavar="F",
                   help="camera-mount vibration frequency [Hz] (default 10)")
    p.add_argument("--true-focal-error", type=_in_range("true-focal-error", -0.5, 0.5), default=0.0, metavar="F",
                   help="the true camera's fx, fy = nominal x (1 + F), e.g. 0.03 (oracle tracker; default 0)")
    p.add_argument("--true-k1", type=_in_range("true-k1", -1, 1, closed=True), default=0.0, metavar="K1",
                   help="the true camera's plumb-bob k1, e.g. -0.2 (oracle tracker; default 0)")
    p.add_argument("--controller-intrinsics", metavar="FILE", default=None,
                   help="ROS camera_info YAML the controller's camera model uses (e.g. from `fovcam calibrate "
                   "intrinsics`; its distortion is removed from each measured pixel); default: the nominal pinhole")
    p.add_argument("--adapt-intrinsics", action="store_true",
                   help="the adaptive controller also estimates the focal length (one scale of fx, fy, within "
                   "±10 %%) and the principal point (within ±50 px) online, from the camera model it starts at")
    p.add_argument("--second-keypoint", action="store_true",
                   help="the tracker also reports a point on the drill shaft (--shaft-distance-mm behind the tip "
                   "along the drill axis) and the adaptation measures both lines (8 rows; needs --tracker oracle)")
    p.add_argument("--shaft-distance-mm", type=_positive("shaft-distance-mm", 50.0), default=None, metavar="MM",
                   help="with --second-keypoint: the shaft point's distance behind the tip [mm] (default 5, at most 50)")
    p.add_argument("--adapt", choices=ADAPT_SUBSETS, default="all",
                   help="the parameters the adaptive controller adapts (the others keep their nominal values): "
                   "all = the 88 of both branches (default); r2 = R2's 44 (base, DH, camera extrinsics; the "
                   "paper's choice); r1 = R1's 44 (base, DH, drill-tip offset; none of them reaches the measurement: a "
                   "diagnostic); camera = R2's effector, the 6 "
                   "camera extrinsics")
    p.add_argument("--observability", metavar="FILE", default=None,
                   help="with the adaptive controller: write, per run, the rank, singular values and unobservable "
                   "parameter kinds of the measurement Jacobian (after the N_a projection) stacked over every "
                   "--observability-every-th update, as JSON (docs/results/adaptation_subset.md)")
    p.add_argument("--observability-every", type=int, default=10, metavar="N",
                   help="with --observability: use every N-th adaptation update's measurement (default 10)")
    p.add_argument("--compare", action="store_true", help="run both controllers on the same seed(s)")
    p.add_argument("--sweep", type=int, default=0, metavar="N", help="seeds 0..N-1 (implies a summary table)")
    p.add_argument("--jobs", type=int, default=2, help="parallel processes for --sweep (default 2)")
    p.add_argument("--json", metavar="FILE", help="write results as JSON")
    p.add_argument("--record", action="store_true",
                   help="also write each run as MCAP to $FOVCAM_RUNS_DIR (default ./runs); see `fovcam runs`")
    p.add_argument("--plot", metavar="PNG", help="write a figure: tip path in the image, angle over time")
    p.set_defaults(func=run)


def _config(args, controller, seed, keep_series):
    from controller.experiment.run import ExperimentConfig
    from controller.sim.measurement import PipelineOptions

    return ExperimentConfig(
        controller=controller, duration=args.duration, seed=seed, mismatch=args.mismatch,
        mismatch_scale=args.mismatch_scale, rate=args.rate,
        pipeline=PipelineOptions(rate_hz=args.tracker_rate, latency_s=args.latency_ms / 1e3,
                                 pixel_noise=args.pixel_noise, dropout=args.dropout, outliers=args.outliers),
        vibration_m=args.vibration_mm / 1e3, vibration_hz=args.vibration_hz,
        tracker=args.tracker, backgrounds=args.backgrounds, render=args.render, neutral=args.neutral, keep_series=keep_series, rig=args.rig,
        true_focal_error=args.true_focal_error, true_k1=args.true_k1, controller_intrinsics=args.controller_intrinsics,
        adapt_intrinsics=args.adapt_intrinsics, second_keypoint=args.second_keypoint,
        **({} if args.shaft_distance_mm is None else {"shaft_distance": args.shaft_distance_mm / 1e3}),
        adapt=args.adapt, observability_every=args.observability_every if args.observability else 0,
    )


def _row(r) -> str:
    return (f"{r['controller']:<10} {r['seed']:>4} {100 * r['duration_ratio']:>9.1f} % {r['max_deviation_deg']:>+9.3f}"
            f" {100 * r['estimated_fov_kept']:>8.1f} % {r['collisions']:>5} {r['qp_failures']:>5}"
            f" {r['cycle_ms']['median']:>7.3f} {r['realtime_factor']:>6.1f}x")


HEADER = (f"{'controller':<10} {'seed':>4} {'in FoV':>11} {'max dev°':>9} {'est. kept':>10} {'coll':>5} {'qpf':>5}"
          f" {'tick ms':>7} {'RT':>7}")


def _run_one(cfg, record=False):
    from controller.experiment.run import run_experiment

    if not record:
        return run_experiment(cfg)
    from controller.cli.rig import run_view
    from controller.runtime.recording import Recorder, new_run_id

    rec = Recorder(run_id=new_run_id(f"experiment-{cfg.controller}-s{cfg.seed}"),
                   metadata={"source": "fovcam experiment", "controller": cfg.controller, "seed": cfg.seed,
                             "mismatch": cfg.mismatch, "rate_hz": cfg.rate, "duration_s": cfg.duration,
                             **({"rig": cfg.rig} if cfg.rig else {})},
                   run_view=run_view(cfg.rig) if cfg.rig else None)  # the rig's camera, view limits and stage
    return run_experiment(cfg, recorder=rec)


def _print_intrinsics(results) -> None:
    """One line per run that adapted the intrinsics: fx and the principal point, start → end (truth)."""
    for r in results:
        c = r.get("intrinsics")
        if c is None:
            continue
        s, e, t = c["start"], c["end"], c.get("true", {})
        print(f"intrinsics seed {r['seed']:>3}: fx {s['fx']:.1f} -> {e['fx']:.1f} px (true {t.get('fx', float('nan')):.1f}),"
              f" cx {s['cx']:.2f} -> {e['cx']:.2f}, cy {s['cy']:.2f} -> {e['cy']:.2f} px")


def _print_second_keypoint(results) -> None:
    """One line per run that measured the shaft keypoint: frames used, shaft line error start → end."""
    for r in results:
        k = r.get("shaft_keypoint")
        if k is None:
            continue
        e = k["shaft_error_deg"]
        start, end = (float("nan") if x is None else x for x in (e["start"], e["end"]))
        print(f"second keypoint seed {r['seed']:>3}: {k['used']} of {k['with_shaft']} frames with the shaft used "
              f"({k['end_on']} end-on), shaft error {start:.4f} -> {end:.4f} deg")


def run(args) -> int:
    if args.sweep < 0:
        print(f"fovcam experiment: --sweep must be ≥ 0, got {args.sweep}", file=sys.stderr)
        return 2
    if args.rig is not None:  # one line and exit 2 on a bad file, before any run starts
        from controller.rig import RigFileError
        from controller.sim.setup import check_rig

        try:
            check_rig(args.rig)
        except (RigFileError, ValueError) as e:
            print(f"fovcam experiment: --rig: {e}", file=sys.stderr)
            return 2
    if args.tracker != "oracle" and (args.true_focal_error or args.true_k1):
        print("fovcam experiment: --true-focal-error and --true-k1 need --tracker oracle", file=sys.stderr)
        return 2
    if args.second_keypoint and args.tracker != "oracle":
        print("fovcam experiment: --second-keypoint needs --tracker oracle (the U-Net gives the tip only)",
              file=sys.stderr)
        return 2
    if args.shaft_distance_mm is not None and not args.second_keypoint:
        print("fovcam experiment: --shaft-distance-mm needs --second-keypoint", file=sys.stderr)
        return 2
    if args.adapt_intrinsics and not (args.compare or args.controller == "adaptive"):
        print("fovcam experiment: --adapt-intrinsics needs --controller adaptive (or --compare)", file=sys.stderr)
        return 2
    if args.controller_intrinsics is not None:
        from controller.kinematics.camera import DEFAULT_INTRINSICS as K0
        from controller.rig.camera_info import CameraInfoError, intrinsics_from_camera_info, load_camera_info

        try:
            intrinsics_from_camera_info(load_camera_info(args.controller_intrinsics), K0.fov_width, K0.fov_height)
        except CameraInfoError as e:
            print(f"fovcam experiment: --controller-intrinsics: {e}", file=sys.stderr)
            return 2
    if (args.adapt != "all" or args.observability) and not (args.compare or args.controller == "adaptive"):
        print("fovcam experiment: --adapt and --observability need --controller adaptive (or --compare)", file=sys.stderr)
        return 2
    if args.observability_every < 1:
        print(f"fovcam experiment: --observability-every must be ≥ 1, got {args.observability_every}", file=sys.stderr)
        return 2
    controllers = ["kinematic", "adaptive"] if args.compare else [args.controller]
    seeds = list(range(args.sweep)) if args.sweep else [args.seed]
    keep = bool(args.plot) and not args.sweep
    try:
        cfgs = [_config(args, c, s, keep) for s in seeds for c in controllers]  # a bad combination: one line
        if len(cfgs) > 1 and args.jobs > 1:
            import multiprocessing as mp

            from controller.tracker.parent_watch import exit_with_parent

            with mp.get_context("spawn").Pool(min(args.jobs, len(cfgs)), initializer=exit_with_parent) as pool:
                results = pool.starmap(_run_one, [(c, args.record) for c in cfgs])
        else:
            results = [_run_one(c, args.record) for c in cfgs]
    except ValueError as e:
        print(f"fovcam experiment: {e}", file=sys.stderr)
        return 2
    print(HEADER)
    for r in results:
        print(_row(r))
    _print_intrinsics(results)
    _print_second_keypoint(results)
    out: dict | list = results[0] if len(results) == 1 else {"runs": results}
    if len(results) > 1:
        summary = {}
        for c in controllers:
            rs = [r for r in results if r["controller"] == c]
            dr = [r["duration_ratio"] for r in rs]
            md = [r["max_deviation_deg"] for r in rs]
            summary[c] = {"duration_ratio": {"mean": sum(dr) / len(dr), "min": min(dr), "max": max(dr)},
                          "max_deviation_deg": {"mean": sum(md) / len(md), "min": min(md), "max": max(md)},
                          "seeds": [r["seed"] for r in rs]}
            print(f"{c:<10} duration ratio mean {100 * summary[c]['duration_ratio']['mean']:.1f} % "
                  f"(min {100 * min(dr):.1f}, max {100 * max(dr):.1f}); max deviation mean "
                  f"{summary[c]['max_deviation_deg']['mean']:+.3f}° (min {min(md):+.3f}, max {max(md):+.3f})")
        out["summary"] = summary
    if args.plot:
        from controller.experiment.plotting import plot_runs

        plot_runs([r for r in results if "series" in r], args.plot)
    if args.observability:
        _write_observability(results, args.observability)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1, default=float)
    return 0


def _write_observability(results, path) -> None:
    """The adaptive runs' observability reports to ``path`` (JSON) and one line each to stdout."""
    runs = []
    for r in results:
        o = r.pop("observability", None)  # not repeated in --json
        if o is None:
            continue
        runs.append({"seed": r["seed"], "adapt": r["adapt"], "mismatch_scale": r["mismatch_scale"], **o})
        hidden = [g for g, v in o["groups"].items() if v["unobservable"] > 0.99]
        px, cond = o["visible"]["1px"]["rank"], o["condition_observable"]
        print(f"observability seed {r['seed']:>3} adapt {r['adapt']}: rank {o['rank']}/{o['columns']} "
              f"(rtol {o['rtol']:g}; {px} above 1 px per σ), condition {'–' if cond is None else f'{cond:.3g}'}; "
              f"unobservable: {', '.join(hidden) or 'none'}")
    with open(path, "w") as f:
        json.dump({"runs": runs}, f, indent=1)
