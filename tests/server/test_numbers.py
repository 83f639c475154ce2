"""Every bad number is a 4xx naming the field (never a 500, never the input echoed back)."""

from __future__ import annotations

import json

import httpx
import pytest
import websockets.sync.client as wsc

from tests.server.harness import OP1, auth, light_console

BIG = "9" * 400
JSON = {**auth(OP1), "Content-Type": "application/json"}


@pytest.fixture(scope="module")
def console():
    with light_console() as c:
        assert httpx.post(c.url + "/api/v1/lease", headers=auth(OP1)).status_code == 200
        yield c


@pytest.mark.parametrize(
    "body,status,text",
    [
        (
            f'{{"linear":[{BIG},0,0]}}',
            422,
            "body.linear[0]: Value error, must be a finite number; an integer of 400 digits",
        ),
        ('{"linear":[1e400,0,0]}', 422, "body.linear[0]: Input should be a finite number"),
        ('{"linear":[0,NaN,0]}', 422, "body.linear[1]: Input should be a finite number"),
        ('{"linear":[0,0,2.5]}', 422, "body.linear[2]: Input should be less than or equal to 1"),
        ('{"linear":[true,0,0]}', 422, "body.linear[0]: Value error, must be a number, not a boolean"),
        (f'{{"linear":[0,0,0],"angular":[0,-{BIG},0]}}', 422, "body.angular[1]: Value error"),
        ('{"linear":[0,0,0],"angular":[0,0,11]}', 422, "body.angular[2]: Input should be less than or equal"),
        ('{"linear":[' + "9" * 5000 + ",0,0]}", 400, "body: not valid JSON (Exceeds the limit (4300 digits)"),
        ('{"linear":[0,0', 422, "body[14]: JSON decode error"),
    ],
)
def test_bad_teleop_numbers_are_4xx_naming_the_field(console, body, status, text):
    r = httpx.post(console.url + "/api/v1/teleop", content=body, headers=JSON)
    assert r.status_code == status and text in r.text, r.text
    assert len(r.content) < 800 and BIG not in r.text  # one line, input not echoed
    assert [n for n, _ in console.app.state.bridge.sent if n != "lease"] == []


def test_good_teleop_passes_and_other_number_fields_are_4xx():
    with light_console() as c:
        base = c.url + "/api/v1"
        assert httpx.post(base + "/lease", headers=auth(OP1)).status_code == 200
        r = httpx.post(base + "/teleop", json={"linear": [0.001, 0, 0]}, headers=auth(OP1))
        sent = [(n, b) for n, b in c.app.state.bridge.sent if n != "lease"]
        assert r.status_code == 200 and sent[0][1]["linear"] == [0.001, 0.0, 0.0]
        r = httpx.get(base + "/events?n=-" + "9" * 5000, headers=auth(OP1))
        assert r.status_code == 422 and "query.n:" in r.text and len(r.content) < 800
        assert httpx.get(base + f"/events?n={BIG}", headers=auth(OP1)).status_code == 200  # clamped to 500
        body = f'{{"t":[{BIG}],"position":[[0,0,0.12]]}}'
        r = httpx.post(base + "/trajectories", content=body, headers=JSON)
        assert r.status_code == 422 and r.json()["detail"]["field"] == "t[0]" and BIG not in r.text
        csv = {**JSON, "Content-Type": "text/csv"}
        r = httpx.post(base + "/trajectories", content=f"t,x,y,z\n0,{BIG},0,0.12\n", headers=csv)
        assert r.status_code == 422 and "position[0]" in r.text and "finite" in r.text
        ws_url = c.url.replace("http", "ws") + "/api/v1/ws"
        with wsc.connect(ws_url, additional_headers=auth(OP1), open_timeout=5) as ws:
            ws.send(f'{{"type":"teleop","linear":[{BIG},0,0]}}')
            err = next(m for m in (json.loads(ws.recv(timeout=2)) for _ in range(60)) if m["type"] == "error")
        assert err["command"] == "teleop"
        assert err["reason"].startswith("linear[0]: Value error, must be a finite"), err
        assert [n for n, _ in c.app.state.bridge.sent if n != "lease"] == ["teleop"]  # only the good one reached the bus
