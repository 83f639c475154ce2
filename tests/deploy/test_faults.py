"""Fault injection on the router topology: `fovcam router` + `fovcam controller --sim` (client) + observers.

One topology per module; the tests run in file order and leave the controller in a known state:
idle checks (malformed payloads, fuzzing, teleop deadman) first, then a trajectory started by a
"server" process that is killed, camera faults, a router restart and a controller SIGKILL.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controller.bus.messages import MODES, Reply
from controller.bus.session import request
from controller.runtime.commands import COMMAND_NAMES, payload
from tests.deploy.procs import (
    Observer,
    client_config,
    fovcam,
    free_port,
    start_router,
    stop,
    tail,
    write_config,
)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def topo(tmp_path_factory):
    d = tmp_path_factory.mktemp("faults")
    ep = f"tcp/127.0.0.1:{free_port()}"
    t = {"dir": d, "ep": ep, "fault": d / "tracker_fault", "runs": d / "runs", "n_router": 0, "n_ctrl": 0}
    t["fault"].write_text("")
    t["cfg"] = write_config(client_config(ep), d / "robot-pc.json5")
    t["env"] = {"FOVCAM_RUNS_DIR": str(t["runs"]), "FOVCAM_SIM_TRACKER_FAULT_FILE": str(t["fault"])}

    def router():
        t["n_router"] += 1
        t["router"] = start_router(ep, d / f"router{t['n_router']}.log")

    def controller():
        t["n_ctrl"] += 1
        t["log"] = d / f"controller{t['n_ctrl']}.log"
        t["ctrl"] = fovcam("controller", "--sim", "--zenoh-config", str(t["cfg"]), env=t["env"], log=t["log"])

    t["start_router"], t["start_controller"] = router, controller
    router()
    controller()
    obs = Observer(ep)
    t["obs"] = obs
    assert obs.wait_flowing(90), tail(t["log"])
    yield t
    obs.close()
    stop(t["ctrl"])
    stop(t["router"])


def cmd(t, name, body=None, timeout=5.0) -> Reply:
    """A command from the observer, as the holder of the controller's lease (taken or renewed first)."""
    s = t["obs"].session
    t.setdefault("me", {"server": "tests", "operator": "faults", "lease": "faults-observer-lease-token"})
    r = request(s, t["obs"].keys.cmd("lease"), payload("lease", action="acquire", force=True, sender=t["me"]), timeout)
    assert r.accepted, r
    return request(s, t["obs"].keys.cmd(name), {**(body if body is not None else payload(name)), "sender": t["me"]},
                   timeout)


def test_malformed_and_oversized_payloads_ignored(topo):
    obs, s = topo["obs"], topo["obs"].session
    st0 = obs.last()
    junk = [b"", b"\x00\xff" * 100, b"{oops", b"[" * 100_000, b'{"schema":"fovcam.state","version":1}',
            json.dumps({"schema": "fovcam.cmd.teleop", "version": 1, "linear": [1e308, -1e308, 0]}).encode(),
            b"\xff" * (20 * 1024 * 1024)]
    for key in ("state", "tip", "params", "events", "camera/jpeg", "cmd/start", "cmd/teleop", "alive"):
        for j in junk:  # nobody but the console subscribes to these; the controller must not care
            s.put(f"{obs.keys.base}/{key}", j)
    replies = []
    for name in (*COMMAND_NAMES, "bogus", "a-b_c"):
        for j in junk:
            replies.append((name, request(s, obs.keys.cmd(name), j, timeout_s=10)))
    big = payload("load_trajectory", t=list(np.arange(200_001) * 0.01), position=[[0.04, 0.0, 0.15]] * 200_001)
    replies.append(("load_trajectory", cmd(topo, "load_trajectory", big, timeout=30)))  # from the lease holder
    replies.append(("x/y", request(s, f"{obs.keys.base}/cmd/start/extra", payload("start"), timeout_s=10)))
    time.sleep(0.2)
    accepted = [(n, r) for n, r in replies if r.accepted]
    # "linear": [1e308, -1e308, 0] is a valid teleop (clamped to 1 cm/s); everything else must be rejected
    assert all(n == "teleop" for n, _ in accepted), accepted
    assert all(r.reason and "no reply" not in r.reason for _, r in replies), [r for _, r in replies][:5]
    assert any("exceed the limit of 16777216 bytes" in r.reason for _, r in replies)
    assert any("points exceed the limit" in r.reason for _, r in replies)
    st1 = obs.last()
    assert st1["commands_rejected"] - st0["commands_rejected"] == len(replies) - len(accepted)
    assert st1["motion"] in ("idle", "teleop") and st1["tick"] > st0["tick"] and topo["ctrl"].poll() is None
    assert obs.wait(lambda o: o.last()["motion"] == "idle", 1.0)  # the clamped teleop expired (deadman)
    print(f"\nmalformed: {len(replies)} queries, {len(replies) - len(accepted)} rejected and counted, "
          f"{len(accepted)} clamped teleop accepted")


_names = st.sampled_from(COMMAND_NAMES) | st.from_regex(r"\A[A-Za-z0-9_\-]{1,16}\Z")
_num = st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10**20, 10**20) | st.booleans() | st.none()
_json = st.recursive(_num | st.text(max_size=20), lambda c: st.lists(c, max_size=5)
                     | st.dictionaries(st.text(max_size=8), c, max_size=5), max_leaves=20)
_envelope = st.fixed_dictionaries(
    {"schema": st.sampled_from([f"fovcam.cmd.{n}" for n in COMMAND_NAMES]) | st.text(max_size=20),
     "version": st.sampled_from([1, 1, 1, 0, 2, "1", 1.0, True, None])},
    optional={"linear": st.lists(_num, max_size=4), "angular": st.lists(_num, max_size=4),
              "mode": st.sampled_from(MODES) | st.text(max_size=10) | _num,
              "t": st.lists(_num, max_size=4), "position": st.lists(st.lists(_num, max_size=4), max_size=4),
              "csv": st.text(max_size=200), "extra": _json})
_payload = (st.binary(max_size=3000) | _json.map(lambda x: json.dumps(x).encode())
            | _envelope.map(lambda x: json.dumps(x).encode()))


def test_command_fuzzing(topo):
    obs, s = topo["obs"], topo["obs"].session
    st0 = obs.last()
    p0 = np.array(st0["tip_position_true"])
    log = {"n": 0, "rejected": 0, "accepted": [], "moving": []}

    @settings(max_examples=1000, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(name=_names, body=_payload, extra_chunk=st.booleans() | st.just(False))
    def one(name, body, extra_chunk):
        key = obs.keys.cmd(name) + ("/x" if extra_chunk else "")
        got = list(s.get(key, payload=body, timeout=5.0))
        assert len(got) == 1 and got[0].ok is not None, (key, body[:200])
        d = json.loads(got[0].ok.payload.to_bytes())
        r = Reply.from_json(d)  # well-formed: schema, version, accepted bool, reason str
        assert set(d) >= {"accepted", "reason"} and isinstance(r.accepted, bool) and isinstance(r.reason, str)
        log["n"] += 1
        if not r.accepted:
            log["rejected"] += 1
            assert r.reason
            return
        log["accepted"].append(name)
        if name in ("teleop", "start", "resume"):
            log["moving"].append(name)
        if name == "estop":
            assert cmd(topo, "estop_reset").accepted

    one()
    time.sleep(0.3)
    cmd(topo, "stop"), cmd(topo, "mode", payload("mode", mode="adaptive"))
    assert obs.wait(lambda o: o.last()["motion"] in ("idle", "stopped", "loaded"), 2.0)
    st1 = obs.last()
    assert log["n"] >= 1000
    assert st1["commands_rejected"] - st0["commands_rejected"] >= log["rejected"]
    assert topo["ctrl"].poll() is None and not st1["estop"] and st1["tip_target"] is None
    # the robot moved only through accepted teleops (<= 1 cm/s for <= 0.1 s each + hold drift)
    drift = float(np.linalg.norm(np.array(st1["tip_position_true"]) - p0))
    assert drift <= 5e-4 + 1.2e-3 * log["moving"].count("teleop"), (drift, log["moving"])
    assert "start" not in log["moving"] and "resume" not in log["moving"]
    print(f"\nfuzz: {log['n']} queries, {log['rejected']} rejected, accepted {sorted(set(log['accepted']))} "
          f"({len(log['accepted'])}), tip drift {drift * 1e3:.3f} mm")


TELEOP_CLIENT = textwrap.dedent("""
    import json, sys, time, zenoh
    cfg = json.loads(sys.argv[1]); s = zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))
    me = {"server": "teleop-client", "operator": "faults", "lease": "teleop-client-lease-token"}
    lease = json.dumps({"schema": "fovcam.cmd.lease", "version": 1, "action": "acquire", "force": True, "sender": me})
    list(s.get("fovcam/sim/cmd/lease", payload=lease, timeout=5.0))
    body = json.dumps({"schema": "fovcam.cmd.teleop", "version": 1, "linear": [0.002, 0.0, 0.0], "sender": me})
    print("ready", flush=True)
    while True:
        for r in s.get("fovcam/sim/cmd/teleop", payload=body, timeout=1.0):
            pass
        print(f"sent {time.time():.6f}", flush=True)
        time.sleep(0.02)
""")


def test_teleop_client_gone_deadman(topo):
    obs = topo["obs"]
    p = subprocess.Popen([sys.executable, "-c", TELEOP_CLIENT, json.dumps(client_config(topo["ep"], base=None))],
                         stdout=subprocess.PIPE, text=True)
    try:
        assert obs.wait(lambda o: o.last()["motion"] == "teleop", 20), "teleop never became live"
        time.sleep(0.5)
        p.send_signal(signal.SIGKILL)
        p.wait(5)
        t_kill = time.monotonic()
        out = p.stdout.read()
    finally:
        stop(p)
    t_last = max(float(x.split()[1]) for x in out.splitlines() if x.startswith("sent "))
    assert obs.wait(lambda o: o.last()["motion"] == "idle", 2.0)
    time.sleep(0.7)
    states = obs.since(t_kill - 1.0)
    live = [x for x in states if x[2]["motion"] == "teleop"]
    stopped = [x for x in states if x[1] / 1e9 > t_last and x[2]["motion"] != "teleop"]
    assert live and stopped
    first = stopped[0]
    delay = first[1] / 1e9 - t_last  # controller publish time of the first state without teleop
    # the sim core's hold keeps both arms servoing (idle max|q_dot| is ~0.04 rad/s whatever teleop does),
    # so "stopped" is judged on the drill tip: its speed from the true tip positions in state
    def speed(xs):
        p = np.array([x[2]["tip_position_true"] for x in xs])
        t = np.array([x[2]["t"] for x in xs])
        return float(np.linalg.norm(p[-1] - p[0]) / (t[-1] - t[0]))

    i = states.index(first)
    v_live = speed(live[-30:])
    v_100 = speed(states[i + 25:i + 50])  # 100-200 ms after the deadman
    v_300 = speed(states[i + 75:i + 100])
    print(f"\ndeadman: first zero-teleop state {delay * 1e3:.1f} ms after the last teleop message "
          f"(limit 100 ms + 1 tick); tip speed live {v_live * 1e3:.3f} mm/s, 0.1-0.2 s after "
          f"{v_100 * 1e3:.3f} mm/s, 0.3-0.4 s after {v_300 * 1e3:.3f} mm/s")
    assert delay <= 0.100 + 0.004 + 0.050, delay  # + 50 ms scheduling slack on a shared 2-core machine
    assert v_live > 1e-3 and v_300 < 0.3 * v_live, (v_live, v_100, v_300)
    assert any(e.get("kind") == "deadman" for e in obs.events if isinstance(e, dict))


SERVER_CLIENT = textwrap.dedent("""
    import json, sys, zenoh
    from controller.bus.session import request
    from controller.control.trajectory import circle
    from controller.runtime.commands import payload
    s = zenoh.open(zenoh.Config.from_json5(sys.argv[1]))
    me = {"server": "killed-server", "operator": "faults", "lease": "killed-server-lease-token"}
    assert request(s, "fovcam/sim/cmd/lease", payload("lease", action="acquire", force=True, sender=me), 10).accepted
    r1 = request(s, "fovcam/sim/cmd/load_trajectory", {**circle(duration=60.0).to_payload(), "sender": me}, 10)
    r2 = request(s, "fovcam/sim/cmd/start", payload("start", sender=me), 5)
    print("started", r1.accepted, r2.accepted, flush=True)
    import time; time.sleep(600)
""")


def test_server_killed_trajectory_continues(topo):
    obs = topo["obs"]
    p = subprocess.Popen([sys.executable, "-c", SERVER_CLIENT, json.dumps(client_config(topo["ep"], base=None))],
                         stdout=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
        assert line.split() == ["started", "True", "True"], line
        assert obs.wait(lambda o: o.last()["motion"] == "running" and o.last()["progress"] > 0, 5)
        p.send_signal(signal.SIGKILL)
        p.wait(5)
    finally:
        stop(p)
    pr0 = obs.last()["progress"]
    time.sleep(1.5)
    st1 = obs.last()
    assert st1["motion"] == "running" and st1["progress"] > pr0, (pr0, st1["progress"])
    print(f"\nserver killed: progress {pr0:.4f} -> {st1['progress']:.4f} in 1.5 s, still running")


def test_camera_stall_and_tracker_garbage(topo):
    obs = topo["obs"]
    assert obs.last()["motion"] == "running"

    def window(mode, seconds):
        topo["fault"].write_text(mode)
        t0, a0 = time.monotonic(), obs.last()["adaptation_paused"]
        time.sleep(seconds)
        sts = [x[2] for x in obs.since(t0)]
        return obs.last()["adaptation_paused"] - a0, sts

    normal, _ = window("", 1.0)
    stall, sts_stall = window("stall", 2.0)
    after_stall, _ = window("", 1.0)
    garbage, sts_garbage = window("garbage", 2.0)
    topo["fault"].write_text("")
    time.sleep(0.3)
    resumed, sts_after = window("", 1.0)
    print(f"\ncamera faults: adaptation_paused +{normal} normal 1 s, +{stall} stall 2 s, +{after_stall} next 1 s, "
          f"+{garbage} garbage 2 s, +{resumed} after 1 s")
    assert stall >= 100 and garbage >= 20, (stall, garbage)
    assert normal <= 5 and resumed <= 5, (normal, resumed)
    for sts in (sts_stall, sts_garbage, sts_after):  # FoV kept on the estimated model, estimate stays finite
        assert sts and all(s["tip_position_est"] is not None and s["angle_to_axis_deg"] is not None for s in sts)
        assert max(s["angle_to_axis_deg"] for s in sts) <= 0.55 + 0.02
        assert sts[-1]["motion"] == "running"


def test_router_restart_reconnects(topo):
    obs = topo["obs"]
    stop(topo["router"], signal.SIGKILL)
    time.sleep(0.5)
    t0 = time.monotonic()
    topo["start_router"]()
    got = obs.wait(lambda o: len(o.since(t0)) >= 10, 5.0)
    dt = time.monotonic() - t0
    assert got, f"no state within 5 s of the router restart; {tail(topo['log'])}"
    st = obs.last()
    assert st["motion"] == "running"
    assert cmd(topo, "mode", payload("mode", mode="adaptive")).accepted  # commands flow again too
    print(f"\nrouter restart: state again {dt:.2f} s after the new router started")


def test_controller_sigkill_liveliness_restart_and_mcap(topo):
    obs = topo["obs"]
    assert obs.last()["motion"] == "running"
    n_del = sum(k == "DELETE" for _, k in obs.alive)
    t_kill = time.monotonic()
    topo["ctrl"].send_signal(signal.SIGKILL)
    topo["ctrl"].wait(5)
    assert obs.wait(lambda o: sum(k == "DELETE" for _, k in o.alive) > n_del, 3.0)
    t_del = [t for t, k in obs.alive if k == "DELETE"][-1]
    assert t_del - t_kill < 1.0
    # the run's MCAP up to the kill is readable
    files = sorted(topo["runs"].glob("*.mcap"))
    assert len(files) == 1
    r = subprocess.run([sys.executable, "-m", "controller.cli", "runs", "show", str(files[0]), "--json"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    show = json.loads(r.stdout)
    assert show["complete"] is False and show["channels"]["/joint_states"] > 250
    # restart: picked up by the same observer
    n_put = sum(k == "PUT" for _, k in obs.alive)
    t0 = time.monotonic()
    topo["start_controller"]()
    assert obs.wait(lambda o: sum(k == "PUT" for _, k in o.alive) > n_put, 90), tail(topo["log"])
    assert obs.wait(lambda o: [x for x in o.since(t0) if x[2]["tick"] > 10], 30)
    print(f"\ncontroller SIGKILL: token DELETE after {(t_del - t_kill) * 1e3:.1f} ms; MCAP "
          f"{show['channels']['/joint_states']} joint states readable; restarted controller seen after "
          f"{time.monotonic() - t0:.1f} s")
