"""API fuzzing with schemathesis against the console's own OpenAPI, operator token, real controller --sim.

Every operation of ``/api/v1/openapi.json`` (and ``/metrics``) gets schemathesis-generated requests,
schema-conforming ("positive") and schema-violating ("negative"), over real HTTP to the uvicorn
server of conftest.live; each response must pass ``not_a_server_error`` (no 5xx) and the response
conformance checks (status code declared, content type declared, body matches the declared schema,
declared headers present). Failures are collected, not shrunk, so one run reports them all.

The controller is this module's own (conftest.live is module-scoped): fuzzing may e-stop it, start
and stop trajectories and teleop it; nothing else sees that. ``GET /api/v1/camera.mjpeg`` is left
out (an endless stream: test_api/test_metrics read it). Budget: ≈ 1 min on a 2-core machine.
"""

from __future__ import annotations

import time
from collections import Counter

import httpx
import pytest
import requests
import schemathesis
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis.checks import not_a_server_error
from schemathesis.core.failures import FailureGroup
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from server.trajectories import circle_csv
from tests.server.harness import ADMIN, OP1, auth

CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
    response_headers_conformance,
]
SKIP = {("GET", "/api/v1/camera.mjpeg")}
EXAMPLES = 16  # per operation and generation mode (operations without inputs give one request): 1 406 requests in all
# (2 582 at 30 per operation took 75 s of the 20-minute `make test`; the issue asks for ≥ 1 000)
MIN_REQUESTS = 1000


class Tally:
    """Requests sent, status codes seen and the first failure message of each (operation, check)."""

    def __init__(self):
        self.requests = 0
        self.codes: Counter[int] = Counter()
        self.failures: dict[tuple[str, str], str] = {}
        self.no_negative: list[str] = []

    def record(self, label: str, case, response) -> None:
        self.requests += 1
        self.codes[response.status_code] += 1
        try:
            case.validate_response(response, checks=CHECKS)
        except FailureGroup as group:
            for f in group.exceptions:
                self.failures.setdefault((label, type(f).__name__), f"{f.title}: {f.message[:300]}")


def _fuzz(op, base_url: str, session: requests.Session, tally: Tally, mode, n: int, **fixed) -> None:
    label = f"{op.method.upper()} {op.path}"

    @settings(max_examples=n, deadline=None, database=None, derandomize=True, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))
    @given(case=op.as_strategy(generation_mode=mode, **fixed))
    def one(case):
        r = case.call(base_url=base_url, session=session, headers=auth(OP1), timeout=15)
        tally.record(label, case, r)
        if op.method.upper() == "DELETE" and op.path.endswith("/lease"):
            session.post(base_url + "/api/v1/lease", headers=auth(OP1), timeout=10)  # keep commanding

    try:
        one()
    except Unsatisfiable:  # an operation without inputs has no schema-violating request
        if mode.is_positive:
            raise
        tally.no_negative.append(label)


def _real_ids(base: str, session: requests.Session) -> dict[str, str]:
    """A validated trajectory id and, after a short run, a recorded run id (for the {...} routes)."""
    h = auth(OP1)
    tid = session.post(base + "/api/v1/trajectories", data=circle_csv(), timeout=10,
                       headers={**h, "Content-Type": "text/csv"}).json()["id"]
    session.post(base + "/api/v1/lease", headers=h, timeout=10)
    session.post(base + "/api/v1/estop/reset", headers=h, timeout=10)
    session.post(base + "/api/v1/motion/stop", headers=h, timeout=10)
    assert session.post(f"{base}/api/v1/trajectories/{tid}/start", headers=h, timeout=10).status_code == 200
    time.sleep(0.5)
    session.post(base + "/api/v1/motion/stop", headers=h, timeout=10)
    deadline = time.monotonic() + 10
    while not (runs := session.get(base + "/api/v1/runs", headers=h, timeout=10).json()):
        assert time.monotonic() < deadline, "no run recorded"
        time.sleep(0.2)
    return {"tid": tid, "run_id": runs[0]["id"]}


@pytest.mark.timeout(300)
def test_schemathesis_no_server_errors_no_schema_violations(live):
    console, _ = live
    base, session, h = console.url, requests.Session(), auth(OP1)
    spec = httpx.get(base + "/api/v1/openapi.json", timeout=10).json()
    assert "/metrics" in spec["paths"]
    ops = [r.ok() for r in schemathesis.openapi.from_dict(spec).get_all_operations()]
    fuzzed = [op for op in ops if (op.method.upper(), op.path) not in SKIP]
    session.delete(base + "/api/v1/lease", headers=auth(ADMIN), timeout=10)
    tally, t0 = Tally(), time.monotonic()
    for op in fuzzed:
        session.post(base + "/api/v1/lease", headers=h, timeout=10)
        for mode in schemathesis.GenerationMode:
            _fuzz(op, base, session, tally, mode, EXAMPLES)
    # the routes with a path id once more with real ids, so they get past the 404
    ids = _real_ids(base, session)
    for op in fuzzed:
        fixed = {k: v for k, v in ids.items() if f"{{{k}}}" in op.path}
        if fixed:
            session.post(base + "/api/v1/lease", headers=h, timeout=10)
            _fuzz(op, base, session, tally, schemathesis.GenerationMode.POSITIVE, 10, path_parameters=fixed)
    wall = time.monotonic() - t0
    # leave the controller as found: no e-stop latched, no motion, lease free
    for path in ("/api/v1/lease", "/api/v1/estop/reset", "/api/v1/motion/stop"):
        session.post(base + path, headers=h, timeout=10)
    session.delete(base + "/api/v1/lease", headers=h, timeout=10)
    server_errors = sum(n for code, n in tally.codes.items() if code >= 500)
    print(f"\nschemathesis: {tally.requests} requests over {len(fuzzed)} operations in {wall:.1f} s, "
          f"{server_errors} 5xx, {len(tally.failures)} failing (operation, check); "
          f"{len(tally.no_negative)} operations without inputs (no negative cases); "
          f"status codes {dict(sorted(tally.codes.items()))}")
    for k, v in tally.failures.items():
        print(f"  {k}: {v}")
    assert tally.requests >= MIN_REQUESTS, tally.requests
    assert server_errors == 0, tally.codes
    assert not tally.failures, "\n".join(f"{k}: {v}" for k, v in tally.failures.items())
    assert len(fuzzed) == len(ops) - len(SKIP) and tally.codes[200] > 100
