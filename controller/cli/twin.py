"""``fovcam twin --rig FILE``: play a rig's ROS 2 robots and camera on the bus (hardware-in-the-loop).

A separate process (:mod:`controller.twin`): JointStates and rendered CompressedImage frames out, velocity
commands in, all CDR bytes on the rig's keys; the truth on ``fovcam/<system>/twin/truth``. Start it
before ``fovcam controller --rig FILE`` (hardware mode), which checks the first joint states within 2 s.
A bad rig, or one the twin cannot play, exits 2 with one line. SIGINT/SIGTERM stop it (exit 0).
"""

from __future__ import annotations

import logging
import signal
import sys
import threading


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "twin", help="play a rig's ROS 2 robots and camera on the bus (hardware-in-the-loop twin)",
        description="Play the hardware of a rig whose [driver] and [camera.source] are ROS 2: JointState and "
                    "rendered CompressedImage out, Float64MultiArray velocity commands in, as CDR over Zenoh "
                    "(zenoh-bridge-ros2dds keys), with true parameters drawn from the rig's prior; the truth "
                    "(real tip in the real FoV, angle to the optical axis) on fovcam/<system>/twin/truth.")
    p.add_argument("--rig", required=True, metavar="FILE", help="the rig file (rigs/*.toml, docs/rig.md)")
    p.add_argument("--system", default="sim", help="system name of the bus keys (default sim)")
    p.add_argument("--seed", type=int, default=0, help="seed of the true parameters and the specimen (default 0)")
    p.add_argument("--mismatch", choices=("none", "typical"), default="typical",
                   help="true parameters: nominal, or drawn from the rig's prior (default typical)")
    p.add_argument("--endpoint", default=None,
                   help="the controller's Zenoh endpoint (default $FOVCAM_ZENOH_ENDPOINT or tcp/127.0.0.1:7447)")
    p.add_argument("--zenoh-config", default=None, metavar="FILE", help="Zenoh JSON5 config (router deployments)")
    p.add_argument("--rate", type=float, default=250.0, help="joint-state rate [Hz] (default 250)")
    p.add_argument("--camera-rate", type=float, default=32.0, help="camera frame rate [Hz] (default 32)")
    p.add_argument("--render-scale", type=float, default=0.5,
                   help="render at this fraction of the camera's resolution, then scale up (default 0.5)")
    p.add_argument("--truth-listen", default=None, metavar="ENDPOINT",
                   help="publish the truth on a plain peer session listening here (default: on the bus)")
    p.add_argument("--rt-priority", type=int, default=40,
                   help="SCHED_FIFO priority of the joint-state thread where permitted, 0: normal (default 40)")
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(func=main)


def _check(args) -> str | None:
    for name, v, lo in (("--rate", args.rate, 50.0), ("--camera-rate", args.camera_rate, 1.0)):
        if not lo <= v <= 1000.0:
            return f"{name} = {v:g} Hz: must lie in [{lo:g}, 1000]"
    if not 0 <= args.rt_priority <= 99:
        return f"--rt-priority = {args.rt_priority}: must lie in [0, 99]"
    if not 0.0 < args.render_scale <= 1.0:
        return f"--render-scale = {args.render_scale:g}: must lie in (0, 1]"
    return None


def main(args) -> int:
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    from controller.bus.keys import validate_system
    from controller.rig import RigFileError, load_rig
    from controller.twin.run import Twin, TwinOptions, check_twin_rig

    bad = _check(args)
    try:
        validate_system(args.system)
    except ValueError as e:
        bad = f"--system: {e}"
    if bad:
        print(f"fovcam twin: {bad}", file=sys.stderr)
        return 2
    try:
        rig = load_rig(args.rig)
        check_twin_rig(rig)
    except RigFileError as e:
        print(f"fovcam twin: {e}", file=sys.stderr)
        return 2
    opts = TwinOptions(system=args.system, seed=args.seed, mismatch=args.mismatch, endpoint=args.endpoint,
                       zenoh_config=args.zenoh_config, rate_hz=args.rate, camera_hz=args.camera_rate,
                       render_scale=args.render_scale, truth_listen=args.truth_listen,
                       rt_priority=args.rt_priority)
    twin = Twin(rig, opts)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        if not twin.wait_ready():
            print("fovcam twin: the camera renderer did not start", file=sys.stderr)
            return 1
        print(f"twin ready: rig {rig.name}, system {args.system}, seed {args.seed}, mismatch {args.mismatch}",
              flush=True)
        stats = twin.run(args.duration, stop)
        logging.getLogger(__name__).info("twin stopped: %s", stats)
    finally:
        twin.close()
    return 0
