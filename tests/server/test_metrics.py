"""``GET /metrics`` and ``GET /api/v1/health`` against a real controller --sim over Zenoh (conftest.live):
the series carry the controller's real numbers and move when something happens."""

from __future__ import annotations

import contextlib
import json
import time

import httpx
import websockets.sync.client as wsc
from prometheus_client.parser import text_string_to_metric_families

from server.store import StateStore
from tests.server.harness import ADMIN, OP1, VIEWER, auth, wait_for


def scrape(url: str, token: str = VIEWER) -> dict[tuple[str, tuple], float]:
    """``{(sample name, sorted label items): value}`` of one scrape."""
    r = httpx.get(url + "/metrics", headers=auth(token), timeout=10)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("text/plain")
    out = {}
    for fam in text_string_to_metric_families(r.text):
        for s in fam.samples:
            out[(s.name, tuple(sorted(s.labels.items())))] = s.value
    return out


def value(m: dict, name: str, **labels) -> float:
    return m.get((name, tuple(sorted(labels.items()))), 0.0)


def test_metrics_need_a_token(live):
    console, _ = live
    assert httpx.get(console.url + "/metrics").status_code == 401
    assert httpx.get(console.url + "/metrics", headers=auth("wrong-token-xxxxxxxxxx")).status_code == 401


def test_metrics_report_the_controller_loop(live):
    console, _ = live
    def flowing():  # rates are over 2 s windows: wait for them to fill
        m = scrape(console.url)
        return value(m, "fovcam_bus_rate_hertz", key="state") > 50 and m

    m = wait_for(flowing)
    assert value(m, "fovcam_controller_online") == 1.0
    assert value(m, "fovcam_loop_ticks_total") > 100
    assert 0.001 < value(m, "fovcam_loop_period_seconds") < 0.05  # 4 ms nominal, noisy machine
    assert value(m, "fovcam_loop_lateness_p99_seconds") >= 0.0
    assert value(m, "fovcam_controller_state_age_seconds") < 1.0
    assert value(m, "fovcam_tracker_rate_hertz") > 5  # the sim tracker runs at ~32 Hz
    for name in ("fovcam_loop_overruns_total", "fovcam_qp_failures_total", "fovcam_adaptation_paused_total",
                 "fovcam_controller_commands_rejected_total", "process_resident_memory_bytes"):
        assert (name, ()) in m, name
    # the same numbers as the controller's own state
    before = console.app.state.store.get("state").overruns
    m2 = scrape(console.url)
    assert before <= value(m2, "fovcam_loop_overruns_total") <= console.app.state.store.get("state").overruns


@contextlib.contextmanager
def operator_client(console):
    """An httpx client whose operator (OP1) holds the lease for the block."""
    with httpx.Client(base_url=console.url, timeout=10) as c:
        c.delete("/api/v1/lease", headers=auth(ADMIN))
        assert c.post("/api/v1/lease", headers=auth(OP1)).status_code == 200
        try:
            yield c
        finally:
            c.delete("/api/v1/lease", headers=auth(OP1))


def test_rejected_command_counts_on_both_sides(live):
    console, _ = live
    st = console.app.state.store
    with operator_client(console) as c:
        if st.get("state").motion in ("running", "paused"):
            c.post("/api/v1/motion/stop", headers=auth(OP1))
            wait_for(lambda: st.get("state").motion not in ("running", "paused"))
        m0, rej0 = scrape(console.url), st.get("state").commands_rejected
        r = c.post("/api/v1/motion/resume", headers=auth(OP1))  # nothing paused: the controller says no
        assert r.status_code == 409, r.text
        assert c.get("/api/v1/state").status_code == 401
        wait_for(lambda: st.get("state").commands_rejected > rej0)
        m1 = scrape(console.url)

    def delta(name, **labels):
        return value(m1, name, **labels) - value(m0, name, **labels)

    assert delta("fovcam_console_commands_total", command="resume", outcome="rejected") == 1
    assert delta("fovcam_console_commands_total", command="resume", outcome="accepted") == 0
    assert delta("fovcam_controller_commands_rejected_total") >= 1
    assert delta("fovcam_http_responses_total", method="POST", route="/api/v1/motion/resume", code="409") == 1
    assert delta("fovcam_http_responses_total", method="GET", route="/api/v1/state", code="401") == 1
    h = httpx.get(console.url + "/api/v1/health").json()
    assert h["commands_rejected"] >= rej0 + 1


def test_viewer_gauges_go_up_and_down(live):
    console, _ = live
    ws_url = console.url.replace("http", "ws") + "/api/v1/ws"

    def viewers():
        m = scrape(console.url)
        return value(m, "fovcam_viewers", stream="telemetry_ws"), value(m, "fovcam_viewers", stream="mjpeg")

    assert viewers() == (0.0, 0.0)
    with wsc.connect(ws_url, additional_headers=auth(VIEWER), open_timeout=5) as ws:
        json.loads(ws.recv(timeout=2))
        assert viewers() == (1.0, 0.0)
        with httpx.stream("GET", console.url + "/api/v1/camera.mjpeg", headers=auth(VIEWER), timeout=5) as r:
            chunks = r.iter_bytes()  # keep the iterator: dropping it closes the stream
            assert b"--fovcamframe" in next(chunks)
            assert viewers() == (1.0, 1.0)
            h = httpx.get(console.url + "/api/v1/health").json()
            assert h["telemetry_clients"] == 1 and h["mjpeg_clients"] == 1
    wait_for(lambda: viewers() == (0.0, 0.0), 5.0)  # the server notices the closed streams


def test_events_counted_and_no_seq_gaps(live):
    console, _ = live
    st = console.app.state.store
    with operator_client(console) as c:
        m0 = scrape(console.url)
        other = {"adaptive": "kinematic", "kinematic": "adaptive"}
        mode = st.get("state").mode
        for _ in range(4):  # each real change is one "mode" event
            mode = other[mode]
            assert c.post("/api/v1/mode", json={"mode": mode}, headers=auth(OP1)).status_code == 200
            time.sleep(0.05)
        wait_for(lambda: st.event_count >= value(m0, "fovcam_events_received_total") + 4, 5.0)
        m1 = scrape(console.url)
    assert value(m1, "fovcam_events_received_total") - value(m0, "fovcam_events_received_total") >= 4
    assert value(m1, "fovcam_events_lost_total") == 0
    h = httpx.get(console.url + "/api/v1/health").json()
    assert h["events_lost"] == 0 and h["events_received"] >= 4


def test_store_counts_event_seq_gaps_and_restarts():
    st = StateStore()

    def ev(seq):
        return json.dumps({"schema": "fovcam.event", "version": 1, "seq": seq, "t": 0.0, "level": "info",
                           "kind": "mode", "message": ""}).encode()

    for seq in (5, 6, 7, 10, 11):  # 8 and 9 lost
        st.put_event(ev(seq))
    assert st.event_count == 5 and st.event_seq_gaps == 2 and st.event_seq_restarts == 0
    st.put_event(ev(0))  # a restarted controller starts again at 0: not a gap
    st.put_event(ev(1))
    assert st.event_seq_gaps == 2 and st.event_seq_restarts == 1
    st.put_event(b"{not json")
    assert st.decode_errors == 1 and st.event_count == 7
