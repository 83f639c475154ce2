"""``fovcam study``: sensitivity of the kinematic and the adaptive controller along one disturbance axis.

``--axis all`` runs every axis on its default grid; ``--json`` and ``--plot`` then get the axis name
before their extension (``out.json`` -> ``out-noise.json``, ...), each written as its axis finishes.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["add_parser"]


def _values(s: str) -> list[float]:
    try:
        vals = [float(x) for x in s.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--values must be numbers separated by commas, got {s!r}") from None
    if not vals:
        raise argparse.ArgumentTypeError("--values must name at least one value")
    return vals


def _count(name, least=1):
    def parse(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--{name} must be an integer, got {s!r}") from None
        if v < least:
            raise argparse.ArgumentTypeError(f"--{name} must be ≥ {least}, got {s}")
        return v
    return parse


def add_parser(sub) -> None:
    from controller.cli.experiment import _positive  # the experiment's own check of --duration
    from controller.experiment.study import AXES

    grids = "; ".join(f"{a.name}: {','.join(f'{v:g}' for v in a.default)} ({a.label})" for a in AXES.values())
    p = sub.add_parser(
        "study", help="sensitivity study: both controllers along one disturbance axis, seeds × values",
        description="For each value of the axis, the kinematic and the adaptive controller over seeds 0..N-1 "
        "(the paper's circle, oracle tracker): mean, min and 95 % Student-t interval of the real-FoV ratio "
        f"and of the max deviation beyond θ_safe. Default grids: {grids}.")
    p.add_argument("--axis", required=True, choices=[*AXES, "all"],
                   help="the disturbance to vary; all = every axis on its default grid")
    p.add_argument("--values", type=_values, default=None, metavar="V1,V2,...",
                   help="the axis values in its unit (default: the axis's grid; not with --axis all)")
    p.add_argument("--seeds", type=_count("seeds"), default=5, metavar="N", help="seeds 0..N-1 (default 5)")
    p.add_argument("--duration", type=_positive("duration"), default=30.0, metavar="S", help="sim time per run [s] (default 30)")
    p.add_argument("--jobs", type=_count("jobs"), default=1, metavar="J", help="parallel processes (default 1)")
    p.add_argument("--json", metavar="FILE", help="write runs, summary and breaking points as JSON")
    p.add_argument("--plot", metavar="PNG", help="write the figure: one panel per metric, mean and 95 %% band")
    p.set_defaults(func=run)


def _path(path: str | None, axis: str, many: bool) -> str | None:
    if path is None or not many:
        return path
    p = Path(path)
    return str(p.with_name(f"{p.stem}-{axis}{p.suffix}"))


def _print_summary(res: dict) -> None:
    print(f"{res['axis']:<12} {'value':>7} {'controller':<10} {'FoV mean':>9} {'min':>6} {'95 % CI':>15}"
          f" {'dev° mean':>9} {'95 % CI':>17}")
    for s in res["summary"]:
        d, m = s["duration_ratio"], s["max_deviation_deg"]
        print(f"{'':<12} {s['value']:>7g} {s['controller']:<10} {100 * d['mean']:>8.1f}% {100 * d['min']:>5.1f}"
              f" [{100 * d['ci95'][0]:>5.1f}, {100 * d['ci95'][1]:>5.1f}] {m['mean']:>+9.3f}"
              f" [{m['ci95'][0]:>+6.3f}, {m['ci95'][1]:>+6.3f}]")
    b = res["breaks"]
    print(f"{res['axis']}: adaptive mean below {100 * b['threshold']:.0f} % at {b['adaptive_below_threshold']}, "
          f"below kinematic at {b['adaptive_below_kinematic']}")


def run(args) -> int:
    from controller.experiment.study import AXES, run_study, study_configs

    if args.axis == "all" and args.values is not None:
        print("fovcam study: --values needs a single --axis, not all", file=sys.stderr)
        return 2
    axes = list(AXES) if args.axis == "all" else [args.axis]
    try:  # every grid is validated before the first run
        for a in axes:
            study_configs(a, AXES[a].default if args.values is None else args.values, args.seeds, args.duration)
    except ValueError as e:
        print(f"fovcam study: --values: {e}", file=sys.stderr)
        return 2

    def progress(r):
        print(f"  {r['value']:>7g} {r['controller']:<10} seed {r['seed']:>2}: {100 * r['duration_ratio']:5.1f} % in FoV,"
              f" max dev {r['max_deviation_deg']:+.3f}°", flush=True)

    for a in axes:
        res = run_study(a, args.values, args.seeds, args.duration, args.jobs, progress=progress)
        _print_summary(res)
        many = len(axes) > 1
        if args.json:
            with open(_path(args.json, a, many), "w") as f:
                json.dump(res, f, indent=1, default=float)
        if args.plot:
            from controller.experiment.study_plot import plot_study

            plot_study(res, _path(args.plot, a, many))
    return 0
