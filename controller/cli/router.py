"""``fovcam router``: a Zenoh router in a Python session, for tests and small set-ups.

Production uses ``zenohd`` (deploy/zenoh/router.json5); this is the same routing (zenoh-python in
``router`` mode), with multicast and gossip scouting off and explicit listen endpoints, so that
tests and a laptop set-up need no separate binary. SIGINT/SIGTERM close the session and exit 0.
"""

from __future__ import annotations

import logging
import signal
import sys
import threading

log = logging.getLogger(__name__)

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("router", help="run a Zenoh router (Python session in router mode)")
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help=f"listen endpoint, repeatable (default {DEFAULT_LISTEN})")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="another router to connect to, repeatable")
    p.add_argument("--zenoh-config", default=None,
                   help="Zenoh JSON5 config file (mode forced to router; --listen/--connect are added to it)")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(func=main)


def make_router_config(listen: list[str], connect: list[str], config_file: str | None = None):
    import json

    import zenoh

    from controller.bus.session import make_config

    if config_file is None:
        return make_config("router", listen=listen, connect=connect)
    cfg = zenoh.Config.from_file(str(config_file))
    cfg.insert_json5("mode", '"router"')
    if listen:
        cfg.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps(connect))
    return cfg


def main(args) -> int:
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    import zenoh

    listen = args.listen or ([] if args.zenoh_config else [DEFAULT_LISTEN])
    try:
        session = zenoh.open(make_router_config(listen, args.connect, args.zenoh_config))
    except Exception as e:  # noqa: BLE001 - e.g. port in use, bad config
        print(f"fovcam router: cannot open a router session on {listen}: {e}", file=sys.stderr)
        return 1
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    log.info("router up: zid %s, listening on %s", session.info.zid(), listen or "(config file)")
    print(f"router ready {session.info.zid()}", flush=True)
    try:
        while not stop.wait(0.2):
            pass
    finally:
        session.close()
        log.info("router stopped")
    return 0
