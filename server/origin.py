"""Origin checks against cross-site request forgery and cross-site WebSocket hijacking (pure).

A browser attaches the console's session cookie to any request to this host, even one a foreign
page makes (``SameSite`` ignores ports: a page at ``http://127.0.0.1:9999`` is same-site), so a
request authenticated by the cookie must also prove it comes from the console page itself. The
proof is the ``Origin`` header (or, absent ``Origin``, the scheme and host of ``Referer``), which
no page can forge. Checked for every WebSocket handshake and every POST / PUT / PATCH / DELETE
that does not carry ``Authorization: Bearer`` (a browser page cannot add that header to a
cross-site request without a CORS preflight, which this server never grants).

Rules (:func:`refusal`), in order: a bearer header → no check; a request that is neither a
WebSocket nor mutating → no check; an origin that is present → it must be the server's own
(``scheme://host[:port]`` as the ``Host`` header says, scheme ``https`` too when
``X-Forwarded-Proto: https``) or one of the configured extra origins; no origin at all → refused
when the session cookie is present (a browser always sends ``Origin`` on these requests), else
left to authentication (which then answers 401).
"""

from __future__ import annotations

import functools
from urllib.parse import urlsplit

from starlette.requests import cookie_parser

MUTATING = frozenset({"POST", "PUT", "PATCH", "DELETE"})
DEFAULT_PORT = {"http": 80, "https": 443}


def normalize(url: str) -> str | None:
    """``scheme://host[:port]`` of an http(s) URL, lower-case, default port dropped; None if not one
    (``null``, other schemes, garbage). Short ones are cached (the same few origins on every request)."""
    return _normalize_cached(url) if len(url) <= 256 else _normalize(url)


def _normalize(url: str) -> str | None:
    try:
        u = urlsplit(url.strip())
        port = u.port
    except ValueError:
        return None
    scheme, host = u.scheme.lower(), (u.hostname or "").lower()
    if scheme not in DEFAULT_PORT or not host:
        return None
    host = f"[{host}]" if ":" in host else host
    return f"{scheme}://{host}" + ("" if port in (None, DEFAULT_PORT[scheme]) else f":{port}")


_normalize_cached = functools.lru_cache(maxsize=256)(_normalize)


def parse_allowed(text: str) -> tuple[str, ...]:
    """Comma-separated origins (e.g. ``FOVCAM_ALLOWED_ORIGINS``), normalised; ValueError names a bad one."""
    out = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        n = normalize(part)
        if n is None or urlsplit(part).path not in ("", "/"):
            raise ValueError(f"FOVCAM_ALLOWED_ORIGINS: {part!r} is not an origin like https://host:port")
        out.append(n)
    return tuple(out)


@functools.lru_cache(maxsize=256)  # keys: Host headers of at most max_header_bytes, 256 of them
def own_origins(host: str, scheme: str, forwarded_proto: str = "") -> frozenset[str]:
    """The origins this request's ``Host`` header names: with the connection's scheme (``ws`` counts
    as ``http``, ``wss`` as ``https``) and ``https`` too when a TLS proxy says so."""
    schemes = {"https" if scheme in ("https", "wss") else "http"}
    if forwarded_proto.split(",")[0].strip().lower() == "https":
        schemes.add("https")
    out = set()
    for s in schemes:
        n = normalize(f"{s}://{host}") if host else None
        if n:
            out.add(n)
    return frozenset(out)


def request_origin(headers: dict[str, str]) -> str | None:
    """The raw ``Origin`` header, else scheme://host of ``Referer``, else None."""
    if "origin" in headers:
        return headers["origin"]
    ref = headers.get("referer")
    if ref:
        u = urlsplit(ref)
        return f"{u.scheme}://{u.netloc}" if u.scheme and u.netloc else ref
    return None


def refusal(
    scope_type: str,
    method: str,
    headers: dict[str, str],
    scheme: str,
    allowed: tuple[str, ...],
    cookie_name: str,
) -> str | None:
    """Why the request must be refused (one line naming the origin), or None to let it through.

    ``headers``: lower-case names → values; ``scheme``: the ASGI scope's (http/https/ws/wss).
    """
    if headers.get("authorization", "").lower().startswith("bearer "):
        return None
    if scope_type != "websocket" and method.upper() not in MUTATING:
        return None
    raw = request_origin(headers)
    if raw is None:
        if cookie_name in cookie_parser(headers.get("cookie", "")):
            return (
                "origin: missing; a request authenticated by the session cookie must carry the "
                "Origin of the console page"
            )
        return None
    own = own_origins(headers.get("host", ""), scheme, headers.get("x-forwarded-proto", ""))
    n = normalize(raw)
    if n is not None and (n in own or n in allowed):
        return None
    return (
        f"origin: {raw[:200]!r} is not this console's origin ({', '.join(sorted(own)) or 'no Host'}) "
        "nor listed in FOVCAM_ALLOWED_ORIGINS"
    )
