"""Multi-process topology: `fovcam router` + `fovcam controller --sim` + two `fovcam server`, all Zenoh
clients of the router, separate processes. Both servers show the same live state; a command sent
through one server reaches the controller and the other server sees its effect (both ways)."""

from __future__ import annotations

import time

import pytest

from server.trajectories import circle_csv
from tests.deploy.topology import Topology
from tests.server.harness import wait_for as wait

pytestmark = pytest.mark.slow
SLACK_TICKS = 50  # 0.2 s at 250 Hz: the two servers' copies of the stream may differ by delivery jitter


@pytest.fixture(scope="module")
def topo(tmp_path_factory):
    with Topology(tmp_path_factory.mktemp("topology"), servers=2, record="runs") as t:
        yield t


def test_both_servers_show_the_same_live_state(topo):
    first = topo.state(0)["state"]["tick"]
    for _ in range(5):  # sandwich: B's latest tick lies between two readings of A
        a1 = topo.state(0)
        b = topo.state(1)
        a2 = topo.state(0)
        for s in (a1, b, a2):
            assert s["online"] and not s["stale"], s["state_age_s"]
        ta1, tb, ta2 = a1["state"]["tick"], b["state"]["tick"], a2["state"]["tick"]
        assert ta1 - SLACK_TICKS <= tb <= ta2 + SLACK_TICKS, (ta1, tb, ta2)
        assert ta2 >= ta1
        for k in ("mode", "motion", "estop"):
            assert a2["state"][k] == b["state"][k], k
        time.sleep(0.1)
    assert ta2 > first + 50  # live: the stream moved over the ~0.5 s
    # the same controller: same events by sequence number
    ea = {e["seq"]: e for e in topo.get(0, "/api/v1/events")}
    eb = {e["seq"]: e for e in topo.get(1, "/api/v1/events")}
    common = set(ea) & set(eb)
    assert all(ea[s] == eb[s] for s in common)


def test_mode_command_from_one_server_seen_by_the_other(topo):
    assert topo.post(0, "/api/v1/lease")[0] == 200
    try:
        mode = topo.state(1)["state"]["mode"]
        new = "adaptive" if mode == "kinematic" else "kinematic"
        status, reply = topo.post(0, "/api/v1/mode", {"mode": new})
        assert status == 200 and reply["accepted"], reply
        wait(lambda: topo.state(1)["state"]["mode"] == new)
        ev = wait(lambda: [e for e in topo.get(1, "/api/v1/events")
                           if e["kind"] == "mode" and e["message"].endswith(new)])
        assert ev[-1]["seq"] in {e["seq"] for e in topo.get(0, "/api/v1/events")}  # the same event on both
        assert topo.get(1, "/api/v1/health")["events_lost"] == 0
    finally:
        topo.request(0, "DELETE", "/api/v1/lease")


def test_trajectory_started_on_one_server_stopped_from_the_other(topo):
    status, up = topo.post(0, "/api/v1/trajectories", circle_csv(), content_type="text/csv")
    assert status == 201, up
    assert topo.post(0, "/api/v1/lease")[0] == 200
    status, res = topo.post(1, "/api/v1/lease")  # one lease per robot, held by the controller
    assert status == 409 and "operator@console-" in res["detail"], res
    try:
        status, res = topo.post(0, f"/api/v1/trajectories/{up['id']}/start")
        assert status == 200 and res["data"]["points"] == 601, res
        wait(lambda: topo.state(1)["state"]["motion"] == "running")
        p0 = topo.state(1)["state"]["progress"]
        wait(lambda: topo.state(1)["state"]["progress"] > p0)  # server B sees the run advance
        status, res = topo.post(1, "/api/v1/motion/stop")  # B cannot stop A's run while A holds the lease
        assert status == 409 and "operator@console-" in res["detail"], res
        assert topo.request(0, "DELETE", "/api/v1/lease")[0] == 200
        assert topo.post(1, "/api/v1/lease")[0] == 200
        status, res = topo.post(1, "/api/v1/motion/stop")  # now B's command reaches the controller
        assert status == 200, res
        wait(lambda: topo.state(0)["state"]["motion"] in ("stopped", "idle"))
        runs = wait(lambda: topo.get(0, "/api/v1/runs"), 10.0)  # the controller recorded the run
        assert runs[0]["size_bytes"] > 0
    finally:
        topo.request(0, "DELETE", "/api/v1/lease")
        topo.request(1, "DELETE", "/api/v1/lease")


def test_metrics_show_who_sent_what(topo):
    a, b = topo.get(0, "/metrics"), topo.get(1, "/metrics")

    def count(text: str, command: str) -> float:
        prefix = f'fovcam_console_commands_total{{command="{command}",outcome="accepted"}} '
        return sum(float(line[len(prefix):]) for line in text.splitlines() if line.startswith(prefix))

    assert count(a, "mode") >= 1 and count(b, "mode") == 0
    assert count(b, "stop") == 1 and count(a, "start") == 1
    assert "fovcam_controller_online 1.0" in a and "fovcam_controller_online 1.0" in b
