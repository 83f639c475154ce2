"""API tests against a real ``fovcam controller --sim`` over Zenoh on loopback (see conftest.live)."""

from __future__ import annotations

import json
import math
import re

import httpx
import numpy as np
import pytest

from tests.server.harness import ADMIN, OP1, OP2, VIEWER, auth, wait_for

MUTATING = {"POST", "PUT", "PATCH", "DELETE"}
# login exchanges a token for the cookie and logout clears it: they are how auth starts and ends
AUTH_EXEMPT = {"/api/v1/login", "/api/v1/logout"}
PUBLIC_GET = {"/api/v1/health"}
OPERATOR_GET = {"/api/v1/calibrate/board", "/api/v1/calibrate/detect", "/api/v1/calibrate/frame.jpg",
                "/api/v1/calibrate/camera_info.yaml"}  # the Calibrate page is the operator's


def _fill(path: str) -> str:
    return re.sub(r"\{[^}]+\}", "x", path)


def _routes(app):
    """(METHOD, path) of every route in the OpenAPI schema (so a new route cannot slip through)."""
    for path, ops in app.openapi()["paths"].items():
        for m in ops:
            yield m.upper(), path


def test_every_mutating_route_needs_operator(live):
    console, _ = live
    routes = [(m, p) for m, p in _routes(console.app) if m in MUTATING and p not in AUTH_EXEMPT]
    assert len(routes) >= 12, (
        routes
    )  # trajectories, start, pause/resume/stop, mode, estimate, teleop, estop x2, lease x2
    with httpx.Client(base_url=console.url, timeout=10) as c:
        for m, p in routes:
            r = c.request(m, _fill(p), json={})
            assert r.status_code == 401, (m, p, r.status_code, r.text)
            r = c.request(m, _fill(p), json={}, headers=auth(VIEWER))
            assert r.status_code == 403, (m, p, r.status_code, r.text)
            assert "operator" in r.json()["detail"]


def test_reads_need_a_token_and_openapi_lists_them(live):
    console, _ = live
    with httpx.Client(base_url=console.url, timeout=10) as c:
        spec = c.get("/api/v1/openapi.json").json()
        assert "/api/v1/trajectories" in spec["paths"] and "/api/v1/estop" in spec["paths"]
        for m, p in _routes(console.app):
            if (
                m == "GET"
                and p.startswith("/api/v1/")
                and p not in PUBLIC_GET
                and "openapi" not in p
                and "docs" not in p
                and "{" not in p
            ):
                if p.endswith(".mjpeg"):
                    continue  # streaming: checked below with a short read
                assert c.get(p).status_code == 401, p
                want = (403,) if p in OPERATOR_GET else (200, 404)
                assert c.get(p, headers=auth(VIEWER)).status_code in want, p
        assert c.get("/api/v1/camera.mjpeg").status_code == 401
        assert c.get("/viser/").status_code == 401
        assert c.get("/viser/", headers=auth(VIEWER)).status_code == 200


def test_websockets_refuse_without_token(live):
    import websockets.sync.client as wsc

    console, _ = live
    for path in ("/api/v1/ws", "/viser"):
        with pytest.raises(Exception) as e:
            wsc.connect(console.url.replace("http", "ws") + path, open_timeout=5).close()
        assert "403" in str(e.value), (path, e.value)


def test_health_reports_controller(live):
    console, _ = live
    h = wait_for(
        lambda: (
            (h := httpx.get(console.url + "/api/v1/health").json())["state_rate_hz"] > 50
            and h["camera_rate_hz"] > 10
            and h
        )
    )  # rates over a 2 s window: wait for it to fill
    assert h["controller_online"] is True and h["last_state_age_s"] < 1.0
    assert isinstance(h["loop_overruns"], int)
    h = wait_for(lambda: (h := httpx.get(console.url + "/api/v1/health").json())["driver"] and h)  # setup: 1 Hz
    assert (h["driver"], h["camera"], h["tracker"]) == ("sim", "synthetic", "oracle")
    st = httpx.get(console.url + "/api/v1/state", headers=auth(VIEWER)).json()
    assert st["setup"]["tracker"] == "oracle" and st["setup"]["rate_hz"] == 250.0


def test_config_is_the_python_constants(live):
    """GET /api/v1/config: any token; every value is the controller's own constant (one home each)."""
    from controller.control.trajectory import MAX_TIP_ACCEL, MAX_TIP_SPEED, Workspace
    from controller.kinematics import camera
    from controller.runtime.commands import MAX_TELEOP_SPEED

    console, _ = live
    with httpx.Client(base_url=console.url, timeout=10) as c:
        assert c.get("/api/v1/config").status_code == 401
        r = c.get("/api/v1/config", headers=auth(VIEWER))
    assert r.status_code == 200, r.text
    cfg, K, ws = r.json(), camera.DEFAULT_INTRINSICS, Workspace()
    assert cfg["theta_safe_deg"] == camera.THETA_SAFE_DEG and math.radians(cfg["theta_safe_deg"]) == pytest.approx(
        camera.THETA_SAFE_RAD)
    assert cfg["image"] == {"width": K.width, "height": K.height}
    assert cfg["real_fov"] == {"width": K.fov_width, "height": K.fov_height}
    assert cfg["focal_length_px"] == {"fx": K.fx, "fy": K.fy}
    assert (cfg["focus_distance_m"], cfg["focus_band_m"]) == (camera.FOCUS_DISTANCE_M, camera.FOCUS_BAND_M)
    assert (cfg["max_speed_m_s"], cfg["max_accel_m_s2"]) == (MAX_TIP_SPEED, MAX_TIP_ACCEL)
    assert cfg["max_teleop_speed_m_s"] == MAX_TELEOP_SPEED
    assert cfg["workspace"] == {"center_xy": list(ws.center_xy), "radius_m": ws.radius_m, "z_min_m": ws.z_min_m,
                                "z_max_m": ws.z_max_m, "frame": "world"}
    assert cfg["rate_hz"] is None or 50 <= cfg["rate_hz"] <= 1000  # measured from the state period
    schema = console.app.openapi()["components"]["schemas"]["ConfigOut"]
    assert set(schema["required"]) >= {"theta_safe_deg", "image", "real_fov", "workspace", "max_teleop_speed_m_s"}


def test_workspace_route_has_the_caps_and_the_current_tip(live):
    """GET /api/v1/workspace: the cylinder, the caps (max_speed_m_s among them) and where the tip is now."""
    from controller.control.trajectory import MAX_TIP_ANGULAR_SPEED, MAX_TIP_SPEED, Workspace

    console, _ = live
    with httpx.Client(base_url=console.url, timeout=10) as c:
        assert c.get("/api/v1/workspace").status_code == 401
        w = wait_for(lambda: (r := c.get("/api/v1/workspace", headers=auth(VIEWER)).json())["tip_position"] and r,
                     timeout_s=20)
    ws = Workspace()
    assert (w["radius_m"], w["z_min_m"], w["z_max_m"], w["frame"]) == (ws.radius_m, ws.z_min_m, ws.z_max_m, "world")
    assert w["max_speed_m_s"] == MAX_TIP_SPEED and w["max_angular_speed_rad_s"] == MAX_TIP_ANGULAR_SPEED
    assert w["frames"] == ["world", "tip"] and len(w["tip_position"]) == 3 and w["tip_inside"] is True


def test_telemetry_state_fields_are_the_bus_state(live):
    """The page's state is the bus State (less joint vectors and camera poses): no hand-kept field list."""
    from dataclasses import fields

    from controller.bus.messages import State
    from server.schemas import STATE_OMITTED

    console, _ = live
    with httpx.Client(base_url=console.url, timeout=10) as c:
        st = c.get("/api/v1/state", headers=auth(VIEWER)).json()["state"]
    assert list(st) == [f.name for f in fields(State) if f.name not in STATE_OMITTED]
    props = console.app.openapi()["components"]["schemas"]["StateOut"]["properties"]
    assert set(props) == set(st) and props["angle_to_axis_deg"]["description"] == "[deg]"


def test_lease_is_exclusive(live):
    console, _ = live
    with httpx.Client(base_url=console.url, timeout=10) as c:
        c.delete("/api/v1/lease", headers=auth(ADMIN))
        r = c.post("/api/v1/lease", headers=auth(OP1))
        assert r.status_code == 200 and r.json()["holder"] == "alice"
        r = c.post("/api/v1/lease", headers=auth(OP2))
        assert r.status_code == 409 and "alice" in r.json()["detail"]
        r = c.post("/api/v1/motion/stop", headers=auth(OP2))  # bob cannot command without the lease
        assert r.status_code == 409 and "alice" in r.json()["detail"]
        assert (
            c.get("/api/v1/me", headers=auth(VIEWER)).json()["lease"]["holder"] == "alice"
        )  # others see who
        assert c.delete("/api/v1/lease", headers=auth(OP2)).status_code == 409
        assert c.post("/api/v1/lease?force=true", headers=auth(OP2)).status_code == 409  # only admins force
        assert c.post("/api/v1/lease?force=true", headers=auth(ADMIN)).json()["holder"] == "root"
        assert c.delete("/api/v1/lease", headers=auth(ADMIN)).status_code == 200
        assert c.post("/api/v1/lease", headers=auth(OP2)).json()["holder"] == "bob"
        assert c.delete("/api/v1/lease", headers=auth(OP2)).status_code == 200


def _csv(rows):
    return "t,x,y,z\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n"


BAD = [  # (id, content-type, body, status, field, limit text)
    (
        "nan",
        "application/json",
        '{"t":[0,1],"position":[[0.01,0,0.12],[NaN,0,0.12]]}',
        422,
        "position[1]",
        "finite",
    ),
    (
        "inf",
        "application/json",
        '{"t":[0,1],"position":[[0.01,0,0.12],[0,Infinity,0.12]]}',
        422,
        "position[1]",
        "finite",
    ),
    ("inf-csv", "text/csv", _csv([[0, 0.01, 0, 0.12], [1, "inf", 0, 0.12]]), 422, "position[1]", "finite"),
    ("empty", "application/json", '{"t":[],"position":[]}', 422, "t", ">= 1"),
    ("empty-csv", "text/csv", "t,x,y,z\n", 422, "csv", "no data rows"),
    (
        "1e6-points",
        "text/csv",
        _csv([[i * 0.01, 0.01, 0, 0.12] for i in range(1_000_000)]),
        422,
        "t",
        "100000",
    ),
    (
        "1e6-points-json",
        "application/json",
        json.dumps({"t": list(range(1_000_000)), "position": []}),
        422,
        "t",
        "100000",
    ),
    (
        "non-monotonic",
        "text/csv",
        _csv([[0, 0.01, 0, 0.12], [1, 0.011, 0, 0.12], [0.5, 0.012, 0, 0.12]]),
        422,
        "t[2]",
        "strictly increasing",
    ),
    (
        "out-of-workspace",
        "text/csv",
        _csv([[0, 0.2, 0, 0.12], [1, 0.2, 0.001, 0.12]]),
        422,
        "position[0]",
        "workspace radius 0.08",
    ),
    ("below-workspace", "text/csv", _csv([[0, 0.01, 0, 0.05]]), 422, "position[0].z", "[0.1, 0.2]"),
    ("too-fast", "text/csv", _csv([[0, 0.0, 0, 0.12], [0.1, 0.01, 0, 0.12]]), 422, "position[1]", "0.02 m/s"),
    (
        "too-much-accel",
        "text/csv",
        _csv([[0, 0, 0, 0.12], [0.1, 0.0, 0, 0.12], [0.2, 0.0019, 0, 0.12]]),
        422,
        "position[1]",
        "0.05 m/s²",
    ),
    ("csv-5-columns", "text/csv", "0,0.01,0,0.12,1\n1,0.01,0,0.12,1\n", 422, "csv", "4 (t,x,y,z) or 8"),
    ("csv-ragged", "text/csv", "0,0.01,0,0.12\n1,0.01,0\n", 422, "csv[1]", "expected 4"),
    ("csv-text", "text/csv", "0,0.01,zero,0.12\n", 422, "csv[0]", "not numeric"),
    ("json-missing-position", "application/json", '{"t":[0,1]}', 422, "position", "2 rows"),
    (
        "json-short-row",
        "application/json",
        '{"t":[0],"position":[[0.01,0]]}',
        422,
        "position[0]",
        "3 numbers",
    ),
    (
        "json-unknown-field",
        "application/json",
        '{"t":[0],"position":[[0.01,0,0.12]],"speed":1}',
        422,
        "speed",
        "expected t, position",
    ),
    ("bad-quaternion", "text/csv", "0,0.01,0,0.12,0.5,0,0,0\n", 422, "orientation[0]", "tolerance"),
    ("wrong-content-type", "application/xml", "<t/>", 415, "content-type", "text/csv"),
    ("no-content-type", "", "0,0.01,0,0.12", 415, "content-type", "application/json"),
]


def _detail(r):
    d = r.json()["detail"]
    return d["message"] if isinstance(d, dict) else d


def test_bad_trajectories_are_rejected_and_change_nothing(live):
    console, _ = live
    st = console.app.state.store
    before = st.get("state")
    events_before = st.event_count
    with httpx.Client(base_url=console.url, timeout=60) as c:
        for name, ctype, body, status, fld, limit in BAD:
            headers = {**auth(OP1), "Content-Type": ctype} if ctype else auth(OP1)
            r = c.post("/api/v1/trajectories", content=body.encode(), headers=headers)
            assert r.status_code == status, (name, r.status_code, r.text[:300])
            msg = _detail(r)
            assert fld in msg and limit in msg, (name, msg)
        # multipart upload without a file part
        r = c.post("/api/v1/trajectories", files={"other": ("x.csv", b"0,0,0,0.12")}, headers=auth(OP1))
        assert r.status_code == 422 and "file" in _detail(r)
    after = wait_for(lambda: (s := st.get("state")) is not None and s.tick > before.tick and s)
    assert (after.motion, after.tip_target, after.estop, after.mode) == (
        before.motion,
        before.tip_target,
        before.estop,
        before.mode,
    )
    assert st.event_count == events_before  # the controller saw nothing


def test_upload_start_pause_stop_estop(live):
    from server.trajectories import circle_csv

    console, _ = live
    st = console.app.state.store
    with httpx.Client(base_url=console.url, timeout=20) as c:
        c.delete("/api/v1/lease", headers=auth(ADMIN))
        r = c.post(
            "/api/v1/trajectories",
            files={"file": ("circle.csv", circle_csv().encode(), "text/csv")},
            headers=auth(OP1),
        )
        assert r.status_code == 201, r.text
        tid, prev = r.json()["id"], r.json()["preview"]
        assert prev["points"] == 601 and abs(prev["duration_s"] - 30.0) < 1e-9
        assert abs(prev["max_speed_m_s"] - 2 * 3.14159265 * 0.04 / 30) < 1e-4
        assert c.get(f"/api/v1/trajectories/{tid}", headers=auth(VIEWER)).json()["id"] == tid
        assert (
            c.post(f"/api/v1/trajectories/{tid}/start", headers=auth(OP1)).status_code == 409
        )  # no lease yet
        assert c.post("/api/v1/lease", headers=auth(OP1)).status_code == 200
        r = c.post(f"/api/v1/trajectories/{tid}/start", headers=auth(OP1))
        assert r.status_code == 200 and r.json()["data"]["points"] == 601, r.text
        wait_for(lambda: st.get("state").motion == "running")
        assert (
            c.post(f"/api/v1/trajectories/{tid}/start", headers=auth(OP1)).status_code == 409
        )  # already running
        assert c.post("/api/v1/motion/pause", headers=auth(OP1)).status_code == 200
        wait_for(lambda: st.get("state").motion == "paused")
        assert c.post("/api/v1/motion/resume", headers=auth(OP1)).status_code == 200
        assert c.post("/api/v1/mode", json={"mode": "bogus"}, headers=auth(OP1)).status_code == 422
        assert c.post("/api/v1/mode", json={"mode": "adaptive"}, headers=auth(OP1)).status_code == 200
        wait_for(lambda: st.get("state").mode == "adaptive")
        # e-stop by an operator who does not hold the lease
        r = c.post("/api/v1/estop", headers=auth(OP2))
        assert r.status_code == 200, r.text
        wait_for(lambda: st.get("state").estop and st.get("state").motion == "stopped")
        assert c.post("/api/v1/motion/resume", headers=auth(OP1)).status_code == 409
        assert c.post("/api/v1/estop/reset", headers=auth(OP2)).status_code == 409  # reset needs the lease
        assert c.post("/api/v1/estop/reset", headers=auth(OP1)).status_code == 200
        wait_for(lambda: not st.get("state").estop)
        assert c.post("/api/v1/mode", json={"mode": "kinematic"}, headers=auth(OP1)).status_code == 200
        assert c.delete("/api/v1/lease", headers=auth(OP1)).status_code == 200
        kinds = [e["kind"] for e in c.get("/api/v1/events", headers=auth(VIEWER)).json()]
        assert "estop" in " ".join(kinds) or "motion" in kinds
        runs = wait_for(lambda: c.get("/api/v1/runs", headers=auth(VIEWER)).json(), 10.0)
        rid = runs[0]["id"]
        meta = wait_for(
            lambda: (m := c.get(f"/api/v1/runs/{rid}", headers=auth(VIEWER)).json())["complete"] and m
        )
        assert meta["metrics"]["ticks"] > 0 and "duration_ratio" in meta["metrics"]
        mc = c.get(f"/api/v1/runs/{rid}/mcap", headers=auth(VIEWER))
        assert mc.status_code == 200 and mc.content[:8] == b"\x89MCAP0\r\n"
        assert c.get("/api/v1/runs/..%2Fx", headers=auth(VIEWER)).status_code == 404


def test_tip_relative_upload_is_anchored_at_the_tip(live):
    from server.trajectories import circle_csv

    console, _ = live
    st = console.app.state.store
    rel = circle_csv(center=(-0.01, 0.0, 0.0), radius=0.01)  # starts at the tip
    with httpx.Client(base_url=console.url, timeout=20) as c:
        c.delete("/api/v1/lease", headers=auth(ADMIN))
        assert c.post("/api/v1/lease", headers=auth(OP1)).status_code == 200
        c.post("/api/v1/motion/stop", headers=auth(OP1))
        tip = np.array(wait_for(lambda: st.get("state")).tip_position_est)
        r = c.post("/api/v1/trajectories?frame=tip", content=rel, headers={**auth(OP1), "Content-Type": "text/csv"})
        assert r.status_code == 201, r.text
        prev = r.json()["preview"]
        assert prev["frame"] == "tip" and np.allclose(prev["anchor_m"], tip, atol=2e-3)
        assert np.allclose(prev["position"][0], prev["anchor_m"], atol=1e-6)  # previewed where the tip is
        r = c.post(f"/api/v1/trajectories/{r.json()['id']}/start", headers=auth(OP1))
        assert r.status_code == 200 and r.json()["accepted"], r.text
        assert r.json()["data"]["approach_m"] < 0.005  # it starts where the tip is, not at the world origin
        s = wait_for(lambda: (s := st.get("state")).motion == "running" and s)
        assert np.linalg.norm(np.array(s.tip_target) - tip) < 0.02  # the target is around the tip
        # a world-frame circle at z = 0 is refused, naming the workspace's z range
        r = c.post("/api/v1/trajectories", content=circle_csv(center=(0.0, 0.0, 0.0)),
                   headers={**auth(OP1), "Content-Type": "text/csv"})
        assert r.status_code == 422 and "outside workspace [0.1, 0.2] m" in _detail(r), r.text
        assert c.post("/api/v1/motion/stop", headers=auth(OP1)).status_code == 200
        assert c.delete("/api/v1/lease", headers=auth(OP1)).status_code == 200


def test_paper_circle_in_one_call(live):
    console, _ = live
    with httpx.Client(base_url=console.url, timeout=20) as c:
        r = c.post("/api/v1/trajectories/paper-circle", headers=auth(OP1))
        assert r.status_code == 201, r.text
        p = r.json()["preview"]
        assert p["points"] == 1501 and p["duration_s"] == 30.0 and p["frame"] == "world"
        assert np.allclose(p["bbox_min_m"], [-0.04, -0.04, 0.12], atol=1e-6)
        assert c.post("/api/v1/trajectories/paper-circle", headers=auth(VIEWER)).status_code == 403
        # the camera overlay gets the planned path in pixels (by the estimated model), ≤ 200 points
        px = c.get("/api/v1/state", headers=auth(VIEWER)).json()["planned_px"]
        assert len(px) == 200 and all(p is not None for p in px)
        r = np.hypot(*np.array(px).T)
        # an 8 cm wide circle at 0.405 m spans ≈ 7700 px (10.4 µm/px): the camera sees the part near the tip
        assert r.min() < 500 and 5000 < r.max() < 12000, (r.min(), r.max())


def test_telemetry_ws_and_mjpeg(live):
    import time

    import websockets.sync.client as wsc

    console, _ = live
    url = console.url.replace("http", "ws") + "/api/v1/ws"
    with wsc.connect(url, additional_headers=auth(VIEWER), open_timeout=5) as ws:
        t0, msgs = time.monotonic(), []
        while time.monotonic() - t0 < 3.0:  # 3 s: a short stall of this shared machine averages out
            msgs.append(json.loads(ws.recv(timeout=2)))
        assert len(msgs) >= 60 and msgs[-1]["online"] and msgs[-1]["state"]["t"] > msgs[0]["state"]["t"]
        ws.send(json.dumps({"type": "teleop", "linear": [0.001, 0, 0]}))  # viewer: refused
        err = next(m for m in (json.loads(ws.recv(timeout=2)) for _ in range(40)) if m["type"] == "error")
        assert "lease" in err["reason"]
    frames = 0
    with httpx.stream("GET", console.url + "/api/v1/camera.mjpeg", headers=auth(VIEWER), timeout=5) as r:
        assert r.headers["content-type"].startswith("multipart/x-mixed-replace")
        t0 = time.monotonic()
        for chunk in r.iter_bytes():
            frames += chunk.count(b"--fovcamframe")
            if time.monotonic() - t0 > 1.0:
                break
    assert frames >= 15


def test_teleop_over_ws_moves_and_deadman_stops(live):
    import time

    import websockets.sync.client as wsc

    console, _ = live
    st = console.app.state.store
    httpx.delete(console.url + "/api/v1/lease", headers=auth(ADMIN))
    assert httpx.post(console.url + "/api/v1/lease", headers=auth(OP1)).status_code == 200
    try:
        if st.get("state").motion in ("running", "paused"):
            httpx.post(console.url + "/api/v1/motion/stop", headers=auth(OP1))
        p0 = st.get("state").tip_position_est
        with wsc.connect(
            console.url.replace("http", "ws") + "/api/v1/ws", additional_headers=auth(OP1)
        ) as ws:
            for _ in range(10):  # 0.5 s at 20 Hz
                ws.send(json.dumps({"type": "teleop", "linear": [0.005, 0, 0]}))
                time.sleep(0.05)
            moving = st.get("state")
            assert moving.motion == "teleop" and moving.tip_position_est[0] > p0[0] + 5e-4
            time.sleep(0.4)  # no messages: the controller's 100 ms deadman stops motion
            s1 = st.get("state").tip_position_est
            time.sleep(0.3)
            s2 = st.get("state").tip_position_est
            assert abs(s2[0] - s1[0]) < 1e-4
    finally:
        httpx.delete(console.url + "/api/v1/lease", headers=auth(OP1))


def test_viser_proxied_same_origin_with_cookie_auth(live):
    import viser
    import websockets.sync.client as wsc

    console, _ = live
    with httpx.Client(base_url=console.url, timeout=10) as c:
        r = c.post("/api/v1/login", json={"token": VIEWER})
        assert r.status_code == 200 and "httponly" in r.headers["set-cookie"].lower()
        page = c.get("/viser/")  # cookie from the login
        assert page.status_code == 200 and b"<html" in page.content[:2000].lower()
        cookie = f"fovcam_session={c.cookies['fovcam_session']}"  # the session id, not the token
    url = console.url.replace("http", "ws") + "/viser"
    with wsc.connect(
        url,
        origin=console.url,  # a cookie-authenticated WebSocket must come from the console's origin
        additional_headers={"Cookie": cookie},
        subprotocols=[f"viser-v{viser.__version__}"],
        open_timeout=5,
        max_size=None,
    ) as ws:
        assert ws.subprotocol == f"viser-v{viser.__version__}"
        assert len(ws.recv(timeout=5)) > 0  # the scene replay arrives through the proxy
    # viser has no TCP port: the console's is the only one this process listens on for it
    from tests.server.test_units import listening_tcp_ports

    assert console.app.state.scene.get_port() is None
    assert int(console.url.rsplit(":", 1)[1]) in listening_tcp_ports()
