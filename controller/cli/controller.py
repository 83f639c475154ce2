"""``fovcam controller``: run the control loop as a process on the Zenoh bus.

``--sim`` runs the controller core on the simulated rig (:mod:`controller.cli.stack`). Without
``--sim`` it refuses to start: the hardware mode (rig file, ROS 2 drivers) is not built yet.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading

log = logging.getLogger(__name__)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("controller", help="run the controller process (loop + Zenoh bus)")
    p.add_argument("--sim", action="store_true", help="simulated robot and camera")
    p.add_argument("--camera", choices=("synthetic", "render", "unet"), default=None,
                   help="sim camera: synthetic test pattern + oracle tracker (default), rendered microscope "
                        "view + oracle, or rendered view tracked by the U-Net; rendering and the U-Net run in a child "
                        "process at SCHED_IDLE ($FOVCAM_SIM_CAMERA)")
    p.add_argument("--system", default="sim", help="system name in the keys fovcam/<system>/... (default sim)")
    p.add_argument("--zenoh-config", default=None, help="Zenoh JSON5 config file (client mode unless set)")
    p.add_argument("--endpoint", default=None, help="listen endpoint (default $FOVCAM_ZENOH_ENDPOINT or "
                                                     "tcp/127.0.0.1:7447)")
    p.add_argument("--rate", type=float, default=250.0, help="loop rate [Hz] (default 250)")
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds (default: run until signal)")
    p.add_argument("--record", choices=("runs", "session", "off"), default="runs",
                   help="MCAP recording: per trajectory run (default), whole session, or off")
    p.add_argument("--load-circle", action="store_true", help="load the paper's circle trajectory at start-up")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(func=main)


def build(args):
    """Construct (core, driver, tracker, camera) for the given arguments."""
    if not args.sim:
        raise SystemExit("fovcam controller: hardware mode is not available yet: run with --sim")
    from controller.cli.stack import sim_stack
    from controller.sim.world import world

    camera = args.camera or os.environ.get("FOVCAM_SIM_CAMERA", "synthetic")
    return sim_stack(world(), 1.0 / args.rate, camera)


def main(args) -> int:
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    sys.setswitchinterval(0.0005)  # the loop thread must get the GIL back quickly after a sleep
    from controller.bus.session import open_session
    from controller.runtime.loop import ControlLoop

    core, driver, tracker, camera = build(args)
    session = open_session(listen=True, endpoint=args.endpoint, config_file=args.zenoh_config, role="controller",
                           system=args.system)
    loop = ControlLoop(core, driver, tracker=tracker, camera=camera, rate_hz=args.rate, system=args.system,
                       record=None if args.record == "off" else args.record)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        loop.attach_bus(session)
        if args.load_circle:
            from controller.control.trajectory import circle

            loop.handle_command("load_trajectory", circle().to_payload())
        log.info("controller up: system %s, %g Hz, keys %s/*", args.system, args.rate, loop.keys.base)
        stats = loop.run(args.duration, stop)
        log.info("controller stopped: %s", stats)
    finally:
        loop.close()
        if camera is not None and hasattr(camera, "close"):
            camera.close()
        session.close()
    return 0
