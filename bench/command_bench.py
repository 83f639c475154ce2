"""Benchmark: a command's round trip before and after the authenticated bus (issue 16).

The same in-process controller loop (stub core, 250 Hz stepping thread) answers ``cmd/mode`` over
Zenoh on loopback, measured from the sender's ``get`` to its reply, in three set-ups side by side
(interleaved in blocks, so the machine's drift hits all alike):

- ``open``: what commands went through before: plain peer sessions, no credentials, no ACL, the
  loop's handler straight on the queryable (no lease, no sender);
- ``secured_tcp``: usrpwd credentials on both sides, the controller's ACL
  (:mod:`controller.bus.rights`), the lease gate with the holder's ``sender`` in every command, on TCP;
- ``secured_unix``: the same on the Unix socket ``fovcam up`` uses by default.

The console's side of the issue is timed too: ``http_guard`` is a ``POST`` with a JSON body, an
``Origin`` and a session cookie through the ASGI app in-process (no sockets), with and without
:class:`server.guard.Guard` (origin check, streaming body limit, body timeout), interleaved.

Target: ``secured_*`` median minus ``open`` median ≤ 0.1 ms, and the guard's added median ≤ 0.1 ms.
"""

from __future__ import annotations

import contextlib
import json
import statistics
import tempfile
import time

N_BLOCKS, BLOCK = 20, 100


@contextlib.contextmanager
def _controller(session, secured: bool):
    from controller.bus.session import declare_json_queryable
    from controller.runtime.loop import ControlLoop
    from tests.doubles import IntegratorDriver, StubCore, stepping

    loop = ControlLoop(StubCore(), IntegratorDriver(16, dt=0.004), rate_hz=250, record=None,
                       runs_dir=tempfile.mkdtemp(prefix="fovcam-bench-runs-"))
    if secured:
        loop.attach_bus(session)
        extra = []
    else:
        extra = [declare_json_queryable(session, loop.keys.cmd_all, loop.handle_command)]
    try:
        with stepping(loop, 0.004):
            yield loop
    finally:
        for q in extra:
            q.undeclare()
        if secured:
            loop.close()


def _open_pair(endpoint: str):
    import zenoh

    from controller.bus.session import make_config

    a = zenoh.open(make_config("peer", listen=[endpoint], connect=[]))
    b = zenoh.open(make_config("peer", listen=[], connect=[endpoint]))
    return a, b


def _secured_pair(sec, endpoint: str):
    import zenoh

    from controller.bus import auth

    auth.remove_stale_socket(endpoint)
    a = zenoh.open(zenoh.Config.from_json5(json.dumps(auth.role_config(sec, "controller", endpoint))))
    b = zenoh.open(zenoh.Config.from_json5(json.dumps(auth.role_config(sec, "console", endpoint))))
    return a, b


def _one(session, key: str, body: bytes) -> float:
    t0 = time.perf_counter()
    replies = [r for r in session.get(key, payload=body, timeout=2.0)]
    dt = time.perf_counter() - t0
    ok = replies and replies[0].ok is not None and json.loads(replies[0].ok.payload.to_bytes())["accepted"]
    if not ok:
        raise RuntimeError(f"command not accepted: {[r.ok.payload.to_bytes() if r.ok else r.err for r in replies]}")
    return dt


def _stats(xs: list[float]) -> dict:
    ms = sorted(1e3 * x for x in xs)
    return {"median_ms": round(statistics.median(ms), 4), "p90_ms": round(ms[int(0.9 * len(ms))], 4),
            "p99_ms": round(ms[int(0.99 * len(ms))], 4), "n": len(ms)}


def _guard_cost() -> dict:
    """POST round trips through a one-route Starlette app, bare and wrapped in the Guard."""
    import asyncio

    import httpx
    from starlette.applications import Starlette
    from starlette.responses import JSONResponse
    from starlette.routing import Route

    from server.guard import Guard
    from server.settings import Settings

    async def estop(request):
        return JSONResponse({"accepted": True, "n": len(await request.body())})

    settings = Settings()
    bare = Starlette(routes=[Route("/api/v1/estop", estop, methods=["POST"])])
    guarded = Guard(bare, settings=settings, cookie_name="fovcam_session")
    base = f"http://127.0.0.1:{settings.port}"
    headers = {"Origin": base, "Cookie": "fovcam_session=x", "Content-Type": "application/json"}

    async def main():
        times = {"bare": [], "guarded": []}
        clients = {k: httpx.AsyncClient(transport=httpx.ASGITransport(app=a), base_url=base)
                   for k, a in (("bare", bare), ("guarded", guarded))}
        for _ in range(N_BLOCKS + 2):  # the first two blocks warm up
            for k, c in clients.items():
                for _ in range(BLOCK):
                    t0 = time.perf_counter()
                    r = await c.post("/api/v1/estop", content=b'{"schema": "fovcam.cmd.estop"}', headers=headers)
                    times[k].append(time.perf_counter() - t0)
                    assert r.status_code == 200, r.text
        for c in clients.values():
            await c.aclose()
        return {k: _stats(v[2 * BLOCK:]) for k, v in times.items()}

    out = asyncio.run(main())
    out["guarded"]["added_median_ms"] = round(out["guarded"]["median_ms"] - out["bare"]["median_ms"], 4)
    return out


def run() -> dict:
    from controller.bus.auth import create_secrets
    from controller.bus.keys import Keys
    from controller.runtime.commands import payload
    from tests.controller.zenoh_util import free_port, take_lease

    key = Keys("sim").cmd("mode")
    d = tempfile.mkdtemp(prefix="fovcam-bench-bus-")
    sec = create_secrets("sim", f"{d}/bus")
    setups = {"open": (_open_pair(f"tcp/127.0.0.1:{free_port()}"), False),
              "secured_tcp": (_secured_pair(sec, f"tcp/127.0.0.1:{free_port()}"), True),
              "secured_unix": (_secured_pair(sec, sec.endpoint), True)}
    times: dict[str, list[float]] = {k: [] for k in setups}
    with contextlib.ExitStack() as stack:
        bodies = {}
        for name, ((a, b), secured) in setups.items():
            stack.callback(a.close)
            stack.callback(b.close)
            stack.enter_context(_controller(a, secured))
            time.sleep(0.3)
            sender = take_lease(b) if secured else None
            extra = {"sender": sender} if sender else {}
            bodies[name] = [json.dumps(payload("mode", mode=m, **extra)).encode() for m in ("kinematic", "adaptive")]
            for i in range(50):  # warm-up
                _one(b, key, bodies[name][i % 2])
        for _ in range(N_BLOCKS):
            for name, ((_, b), _) in setups.items():
                for i in range(BLOCK):
                    times[name].append(_one(b, key, bodies[name][i % 2]))
    out = {name: _stats(xs) for name, xs in times.items()}
    base = out["open"]["median_ms"]
    for name in ("secured_tcp", "secured_unix"):
        out[name]["added_median_ms"] = round(out[name]["median_ms"] - base, 4)
    out["http_guard"] = _guard_cost()
    out["target_added_ms"] = 0.1
    out["what"] = ("cmd/mode round trip through the real command path (ControlLoop.handle_command) on loopback; "
                   "open = no credentials, no ACL, no lease (before issue 16)")
    return out


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
