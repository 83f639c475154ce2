"""``fovcam bus``: the Zenoh configuration a process of each role needs (rights: :mod:`controller.bus.rights`).

- ``fovcam bus config --role R``: join the one-machine authenticated bus (endpoint + credentials;
  the controller's adds its dictionary and ACL). Reads ``--secrets FILE`` or ``$FOVCAM_BUS_SECRETS``
  or the system's default secrets file (:mod:`controller.bus.auth`). The output holds a password:
  write it to a 0600 file.
- ``fovcam bus config --role R --certs DIR --connect tls/HOST:7448``: a client of the router
  deployment presenting ``DIR/R.pem`` (mutual TLS, :mod:`controller.bus.tls`).
- ``fovcam bus router-config --certs DIR``: the router's config (mTLS listener, ACL by common name).

All print JSON5 (plain JSON) on stdout, for ``--zenoh-config`` of any fovcam process, ``zenohd -c``
or any Zenoh tool.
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
    c.add_argument("--certs", default=None, metavar="DIR",
                   help="router deployment: certificates directory (deploy/make-certs.sh); needs --connect")
    c.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="router deployment: the router's tls/ endpoint, repeatable")
    c.add_argument("--cert", default=None, help="certificate file stem in --certs (default: the role)")
    c.set_defaults(func=config)
    r = sub.add_parser("router-config", help="print the router's JSON5 configuration (mTLS, ACL by common name)")
    r.add_argument("--certs", default="/etc/fovcam/certs", metavar="DIR",
                   help="certificates directory as the router sees it (default /etc/fovcam/certs)")
    r.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help="tls/ listen endpoint, repeatable (default tls/0.0.0.0:7448)")
    r.add_argument("--cn", action="append", default=[], metavar="ROLE=CN",
                   help="a certificate common name with a role's rights, repeatable (replaces that role's "
                        "defaults: controller.fovcam.lan, console-1/viewer-1/twin-1.fovcam.lan)")
    r.add_argument("--system", default="*", help="system the rights cover (default *: every system)")
    r.set_defaults(func=router)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _fail(msg: str) -> int:
    print(f"fovcam bus: {msg}", file=sys.stderr)
    return 2


def config(args) -> int:
    from controller.bus import auth, tls

    if args.certs or args.connect:
        try:
            print(json.dumps(tls.client_config(args.role, args.connect, args.certs or ".", args.cert), indent=2))
        except ValueError as e:
            return _fail(str(e))
        return 0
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


def router(args) -> int:
    from controller.bus import tls
    from controller.bus.rights import DEFAULT_COMMON_NAMES, ROLES

    names = {k: list(v) for k, v in DEFAULT_COMMON_NAMES.items()}
    given: dict[str, list[str]] = {}
    for item in args.cn:
        role, _, cn = item.partition("=")
        if role not in ROLES or not cn:
            return _fail(f"--cn: {item!r} is not ROLE=CN with ROLE one of {ROLES}")
        given.setdefault(role, []).append(cn)
    names.update(given)
    try:
        cfg = tls.router_config(args.listen or ["tls/0.0.0.0:7448"], args.certs, names, args.system)
    except ValueError as e:
        return _fail(str(e))
    print(json.dumps(cfg, indent=2))
    return 0
