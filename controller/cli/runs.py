"""``fovcam runs list | show ID | export ID --csv``: inspect recorded MCAP runs (``$FOVCAM_RUNS_DIR``)."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("runs", help="list, show and export recorded runs (MCAP)")
    p.add_argument("--dir", default=None, help="runs directory (default $FOVCAM_RUNS_DIR or ./runs)")
    sub = p.add_subparsers(dest="runs_command", metavar="ACTION", required=True)
    sub.add_parser("list", help="list runs").set_defaults(func=cmd_list)
    s = sub.add_parser("show", help="print a run's metadata, channels and summary metrics")
    s.add_argument("run_id")
    s.add_argument("--json", action="store_true", help="machine-readable output")
    s.set_defaults(func=cmd_show)
    e = sub.add_parser("export", help="export one channel as CSV")
    e.add_argument("run_id")
    e.add_argument("--csv", action="store_true", required=True, help="CSV output (the only format)")
    e.add_argument("--channel", default="/fov_metrics", help="topic to export (default /fov_metrics)")
    e.add_argument("--out", default=None, help="output file (default stdout)")
    e.set_defaults(func=cmd_export)


def _dir(args) -> Path:
    from controller.runtime.recording import runs_dir

    return Path(args.dir) if args.dir else runs_dir()


def _path(args) -> Path:
    p = _dir(args) / f"{args.run_id}.mcap"
    if not p.exists():
        p = Path(args.run_id)
    if not p.exists():
        raise SystemExit(f"run {args.run_id!r} not found in {_dir(args)}")
    return p


def cmd_list(args) -> int:
    from controller.runtime.recording import read_run

    files = sorted(_dir(args).glob("*.mcap"))
    print(f"{'run':40s} {'size':>10s} {'messages':>9s} {'complete':>8s}")
    for f in files:
        run = read_run(f, keep=False)
        print(f"{f.stem:40s} {f.stat().st_size:10d} {sum(run.counts.values()):9d} {run.complete!s:>8s}")
    return 0


def cmd_show(args) -> int:
    from controller.runtime.recording import read_run

    run = read_run(_path(args), topics=set())
    out = {"run": run.path.stem, "complete": run.complete, "metadata": run.metadata.get("run", {}),
           "channels": run.counts, "metrics": run.metrics}
    if run.error and not run.complete:
        out["read_note"] = f"truncated file, read up to the last complete chunk ({run.error})"
    if args.json:
        print(json.dumps(out, indent=2, default=str))
        return 0
    print(f"run       {out['run']}  ({'complete' if run.complete else 'INCOMPLETE: metrics recomputed'})")
    for k, v in out["metadata"].items():
        print(f"  {k:22s} {v}")
    print("channels")
    for k, v in sorted(run.counts.items()):
        print(f"  {k:22s} {v}")
    print("metrics")
    for k, v in out["metrics"].items():
        print(f"  {k:22s} {v:.6g}" if isinstance(v, float) else f"  {k:22s} {v}")
    return 0


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        elif isinstance(v, bytes):
            out[key] = f"<{len(v)} bytes>"
        elif isinstance(v, list):
            out.update(_flatten({f"[{i}]": x for i, x in enumerate(v)}, key))
        else:
            out[key] = v
    return out


def cmd_export(args) -> int:
    from controller.runtime.recording import read_run

    run = read_run(_path(args), topics={args.channel})
    rows = [_flatten(msg) for topic, _, msg in run.messages if topic == args.channel]
    if not rows:
        raise SystemExit(f"channel {args.channel!r} has no messages; channels: {sorted(run.counts)}")
    fields = list(dict.fromkeys(k for r in rows for k in r))
    f = open(args.out, "w", newline="") if args.out else sys.stdout
    try:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    except BrokenPipeError:  # e.g. piped into `head`
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    finally:
        if args.out:
            f.close()
    return 0
