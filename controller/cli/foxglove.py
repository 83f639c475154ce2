"""``fovcam foxglove``: serve one system's bus traffic live to Foxglove (WebSocket protocol, read-only)."""

from __future__ import annotations

import ipaddress
import logging
import sys


def add_parser(subparsers) -> None:
    from controller.foxglove.bridge import DEFAULT_PORT

    p = subparsers.add_parser(
        "foxglove", help="serve a system live to Foxglove over its WebSocket protocol (read-only)",
        description="Subscribe to fovcam/<system>/... as a viewer (no bus rights beyond reading) and serve it "
                    "over the Foxglove WebSocket protocol on the channels of a recorded run (docs/foxglove.md). "
                    "The server advertises no capability, so clients can only subscribe. It binds "
                    "127.0.0.1: reach it from another machine through an SSH tunnel "
                    f"(ssh -L {DEFAULT_PORT}:127.0.0.1:{DEFAULT_PORT} HOST), not by binding elsewhere.")
    p.add_argument("--system", default="sim", help="system name in the keys fovcam/<system>/... (default sim)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1; another one exposes "
                                                        "the unauthenticated stream to that network)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"WebSocket port (default {DEFAULT_PORT}; 0: any free)")
    p.add_argument("--endpoint", default=None, help="Zenoh endpoint to connect to (default $FOVCAM_ZENOH_ENDPOINT "
                                                     "or tcp/127.0.0.1:7447)")
    p.add_argument("--zenoh-config", default=None, metavar="FILE", help="Zenoh JSON5 config file (client of a router)")
    p.add_argument("--rig", default=None, metavar="FILE",
                   help="the controller's rig file: the camera calibration, FoV cone, focus band, θ_safe circle and stage "
                        "are drawn with its [camera] and [stage] (default the paper's)")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(func=main)


def _fail(message: str) -> int:
    print(f"fovcam foxglove: {message}", file=sys.stderr)
    return 2


def main(args) -> int:
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    from controller.bus.keys import validate_system

    try:
        validate_system(args.system)
    except ValueError as e:
        return _fail(f"--system: {e}")
    if not 0 <= args.port <= 65535:
        return _fail(f"--port must be in [0, 65535], got {args.port}")
    try:
        loopback = ipaddress.ip_address(args.host).is_loopback
    except ValueError:
        return _fail(f"--host must be an IP address, got {args.host!r}")
    view = None
    if args.rig:
        from controller.cli.rig import run_view
        from controller.rig.tables import RigFileError

        try:
            view = run_view(args.rig)
        except RigFileError as e:
            return _fail(f"--rig: {e}")
    import signal
    import threading

    from controller.bus.auth import BusAuthError
    from controller.bus.session import open_session
    from controller.foxglove.bridge import FoxgloveBridge

    try:
        session = open_session(listen=False, endpoint=args.endpoint, config_file=args.zenoh_config, role="viewer",
                               system=args.system)
    except BusAuthError as e:
        return _fail(f"bus: {e}")
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        try:
            bridge = FoxgloveBridge(session, args.system, args.host, args.port, view=view)
        except RuntimeError as e:  # the port is taken, the address is not this machine's
            return _fail(f"cannot serve on {args.host}:{args.port}: {e}")
        if not loopback:
            logging.getLogger(__name__).warning("serving on %s: anyone who reaches it sees the stream", args.host)
        print(f"fovcam foxglove: serving system {args.system} on ws://{args.host}:{bridge.port} (read-only)",
              file=sys.stderr, flush=True)
        stop.wait()
        bridge.close()
    finally:
        session.close()
    return 0
