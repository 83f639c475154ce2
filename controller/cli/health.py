"""``fovcam health``: exit 0 if a controller's liveliness token ``fovcam/<system>/alive`` is visible.

Used by the Docker HEALTHCHECK and by systemd/monitoring: opens a short-lived Zenoh *client*
session (``--zenoh-config`` or ``--endpoint``), queries liveliness with a timeout, exits
0 (alive), 1 (no token) or 2 (cannot connect within the timeout: the config's own retry-forever
``connect`` is bounded by ``--timeout`` here). Prints one line either way.
"""

from __future__ import annotations

import sys


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("health", help="check that a controller is alive on the bus (exit 0/1)")
    p.add_argument("--system", default="sim", help="system name (default sim)")
    p.add_argument("--zenoh-config", default=None, help="Zenoh JSON5 config file (client mode unless set)")
    p.add_argument("--endpoint", default=None, help="endpoint to connect to (default $FOVCAM_ZENOH_ENDPOINT "
                                                     "or tcp/127.0.0.1:7447)")
    p.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for the token (default 2)")
    p.set_defaults(func=main)


def main(args) -> int:
    import zenoh

    from controller.bus.keys import Keys
    from controller.bus.session import auth_config

    key = Keys(args.system).alive
    try:
        cfg = auth_config("viewer", system=args.system, listen=False, endpoint=args.endpoint,
                          config_file=args.zenoh_config, mode="client")
        cfg.insert_json5("connect/timeout_ms", str(max(1, int(1000 * args.timeout))))
        cfg.insert_json5("connect/exit_on_failure", "true")
        session = zenoh.open(cfg)
    except Exception as e:  # noqa: BLE001
        print(f"unhealthy: cannot open a Zenoh session: {e}", file=sys.stderr)
        return 2
    try:
        alive = any(r.ok is not None for r in session.liveliness().get(key, timeout=args.timeout))
    finally:
        session.close()
    print(f"{'healthy' if alive else 'unhealthy'}: {key} {'present' if alive else 'not seen within'}"
          + ("" if alive else f" {args.timeout:g} s"))
    return 0 if alive else 1
