"""``fovcam runs list | show ID | export ID --csv | frames ID | replay ID``: inspect recorded MCAP runs
(``$FOVCAM_RUNS_DIR``), write a run's camera images out for labelling, and play one back on the bus
as its controller published it."""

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
    fr = sub.add_parser("frames", help="write a run's camera images as files (to label them: the console's Label page)",
                        description="Write the run's camera frames (/camera/compressed) byte for byte as "
                                    "t<log time s>.jpg (t000012.345678.jpg) into --out (names sort by time). The default folder, "
                                    "<runs dir>/frames/<ID>, is one the console's Label page lists.")
    fr.add_argument("run_id", help="run id in the runs directory, or an .mcap path")
    fr.add_argument("--out", default=None, metavar="DIR", help="output folder (default <runs dir>/frames/<ID>)")
    fr.add_argument("--every", type=int, default=1, metavar="N", help="keep every N-th frame (default 1: all)")
    fr.set_defaults(func=cmd_frames)
    r = sub.add_parser("replay", help="publish a run on the bus as a live controller would (commands are refused)",
                       description="Publish a recorded run on fovcam/<system>/... exactly as the controller that "
                                   "recorded it did (state, frames, camera, tip, params, events, setup, alive), so "
                                   "`fovcam server` and the console show it unchanged. Every cmd/* query is "
                                   "answered accepted: false, naming the replay. Runs until the end of the run "
                                   "(or, with --loop, until SIGINT/SIGTERM).")
    r.add_argument("run_id")
    r.add_argument("--system", default="sim", help="system name in the keys fovcam/<system>/... (default sim)")
    r.add_argument("--speed", type=float, default=1.0, help=f"playback speed, x real time, in (0, {MAX_SPEED:g}] "
                                                            "(default 1)")
    r.add_argument("--from", dest="t_from", type=float, default=0.0, metavar="S",
                   help="start S seconds after the run's start (default 0)")
    r.add_argument("--loop", action="store_true", help="start again at --from when the run ends")
    r.add_argument("--endpoint", default=None, help="Zenoh endpoint to listen on, as the controller does "
                                                    "(default $FOVCAM_ZENOH_ENDPOINT or tcp/127.0.0.1:7447)")
    r.add_argument("--zenoh-config", default=None, metavar="FILE", help="Zenoh JSON5 config file (client of a router)")
    r.set_defaults(func=cmd_replay)


MAX_SPEED = 100.0


def _fail(command: str, message: str) -> int:
    print(f"fovcam runs {command}: {message}", file=sys.stderr)
    return 2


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


def cmd_frames(args) -> int:
    from controller.runtime.run_images import write_frames

    if args.every < 1:
        return _fail("frames", f"--every must be >= 1, got {args.every}")
    try:
        path = _path(args)
    except SystemExit as e:
        return _fail("frames", str(e))
    out = Path(args.out) if args.out else _dir(args) / "frames" / path.stem
    if out.exists() and not out.is_dir():
        return _fail("frames", f"--out {out}: exists and is not a folder")
    written = write_frames(path, out, args.every)
    if not written:
        return _fail("frames", f"run {args.run_id!r} has no JPEG/PNG camera frames (a headless run?)")
    print(f"wrote {len(written)} frames to {out}")
    return 0


def cmd_replay(args) -> int:
    import math

    from controller.bus.keys import validate_system

    try:
        validate_system(args.system)
    except ValueError as e:
        return _fail("replay", f"--system: {e}")
    if not (math.isfinite(args.speed) and 0 < args.speed <= MAX_SPEED):
        return _fail("replay", f"--speed must be in (0, {MAX_SPEED:g}], got {args.speed:g}")
    try:
        path = _path(args)
    except SystemExit as e:
        return _fail("replay", str(e))
    from controller.replay.timeline import TOPICS, build_timeline
    from controller.runtime.recording import read_run

    timeline = build_timeline(read_run(path, topics=TOPICS))
    duration = timeline.t1 - timeline.t0
    if not timeline.samples:
        return _fail("replay", f"run {args.run_id!r} has no messages to replay")
    if not (math.isfinite(args.t_from) and 0 <= args.t_from < duration):
        return _fail("replay", f"--from must be in [0, {duration:.3f}) s (the run's length), got {args.t_from:g}")
    import signal
    import threading

    from controller.bus.auth import BusAuthError
    from controller.bus.session import open_session
    from controller.replay.player import ReplayPlayer

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        session = open_session(listen=True, endpoint=args.endpoint, config_file=args.zenoh_config,
                               role="controller", system=args.system)
    except BusAuthError as e:
        return _fail("replay", f"bus: {e}")
    player = ReplayPlayer(session, timeline, path.stem, args.system)
    # the player runs on its own thread: a signal stops the replay even while a put waits on the bus
    worker = threading.Thread(target=player.play, args=(args.speed, args.t_from, args.loop, stop), name="replay",
                              daemon=True)
    try:
        print(f"replaying {path.stem} as system {args.system}: {duration:.1f} s from {args.t_from:g} s "
              f"at {args.speed:g}x{' (loop)' if args.loop else ''}", file=sys.stderr, flush=True)
        worker.start()
        while worker.is_alive() and not stop.wait(0.2):
            pass
        stop.set()
        worker.join(timeout=2.0)
        print(f"replayed {player.published} samples; {player.refused} commands refused", file=sys.stderr)
    finally:
        player.close()
        session.close()
    return 0
