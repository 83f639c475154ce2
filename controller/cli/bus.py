"""``fovcam bus config --role R``: the Zenoh configuration a process of role ``R`` needs to join the
authenticated bus (endpoint + credentials; the controller's adds its dictionary and ACL).

Reads ``--secrets FILE`` or ``$FOVCAM_BUS_SECRETS`` or the system's default secrets file
(:mod:`controller.bus.auth`); prints JSON5 (plain JSON) on stdout, for ``--zenoh-config`` of any
fovcam process or for any Zenoh tool. The output holds a password: write it to a 0600 file.
"""

from __future__ import annotations

import json
import sys


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("bus", help="the authenticated Zenoh bus: print a role's configuration")
    sub = p.add_subparsers(dest="bus_command", metavar="ACTION")
    c = sub.add_parser("config", help="print the Zenoh JSON5 configuration of a role")
    c.add_argument("--role", required=True, choices=("controller", "console", "viewer", "twin"))
    c.add_argument("--system", default="sim", help="system name (default sim): picks the default secrets file")
    c.add_argument("--secrets", default=None, help="secrets file (default $FOVCAM_BUS_SECRETS, then "
                                                  "$XDG_RUNTIME_DIR/fovcam/<system>/bus.json)")
    c.add_argument("--endpoint", default=None, help="endpoint instead of the secrets' one (e.g. tcp/127.0.0.1:7447)")
    c.add_argument("--mode", choices=("peer", "client"), default="peer", help="Zenoh mode (default peer)")
    c.set_defaults(func=config)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def config(args) -> int:
    from controller.bus import auth

    try:
        sec = auth.find_secrets(args.role, args.system, args.secrets)
    except auth.BusAuthError as e:
        print(f"fovcam bus config: {e}", file=sys.stderr)
        return 1
    if sec is None:
        print(f"fovcam bus config: no secrets ({auth.SECRETS_ENV} unset, {auth.default_secrets_path(args.system)} "
              "missing): start `fovcam up` or `fovcam controller` first", file=sys.stderr)
        return 1
    print(json.dumps(auth.role_config(sec, args.role, args.endpoint, args.mode, args.system), indent=2))
    return 0
