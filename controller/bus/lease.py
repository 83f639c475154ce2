"""Wire contract of the operator lease (held by the controller, :mod:`controller.runtime.lease`).

``fovcam/<system>/lease``: JSON ``{"schema": "fovcam.lease", "version": 1, "holder": {"server",
"operator"} | null, "expires_in_s": float | null, "ttl_s": float}``, on every change and once a
second. ``cmd/lease``: ``{"schema": "fovcam.cmd.lease", "version": 1, "action": "acquire" | "renew"
| "release", "force": bool, "sender": {"server", "operator", "lease": token}}``; the reply's ``data``
is the publication above.
"""

from __future__ import annotations

import json

LEASE_SCHEMA = "fovcam.lease"


def lease_key(base: str) -> str:
    """``fovcam/<system>/lease`` from the system's key base (``Keys.base``)."""
    return f"{base}/lease"


def parse_lease(raw: bytes) -> dict | None:
    """A ``lease`` publication, or None if malformed."""
    try:
        d = json.loads(raw)
    except ValueError:
        return None
    return d if isinstance(d, dict) and d.get("schema") == LEASE_SCHEMA else None
