"""MCAP runs: channel counts, a SIGKILLed writer leaves a readable file, ``fovcam runs`` reads both."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from controller.cli import main as fovcam
from controller.runtime.recording import TOPICS, Recorder, read_run
from controller.runtime.run_writer import joint_states

WRITER = textwrap.dedent("""
    import sys, time
    from controller.runtime.recording import Recorder
    from controller.runtime.run_writer import joint_states
    rec = Recorder(sys.argv[1], run_id="killed", flush_interval_s=0.1, chunk_size=1 << 20)
    i = 0
    while True:
        t = i * 0.004
        rec.write("/joint_states", t, joint_states(t, [0.0] * 16, [0.0] * 16))
        rec.write("/fov_metrics", t, {"t": t, "angle_to_axis_deg": 0.3, "angle_to_axis_true_deg": 0.4,
                                      "in_fov": i % 2 == 0, "qp_failures": 0})
        i += 1
        if i == 250:
            print("ready", flush=True)
        time.sleep(0.0005)
""")


def test_counts_and_channels(tmp_path):
    rec = Recorder(tmp_path, run_id="r1")
    n = 2000
    for i in range(n):
        t = i * 0.004
        rec.write("/joint_states", t, joint_states(t, np.full(16, 0.25), np.zeros(16)))
        rec.write("/fov_metrics", t, {"t": t, "angle_to_axis_deg": 0.1, "in_fov": True})
        if i % 8 == 0:
            rec.image(t, b"\xff\xd8fakejpeg\xff\xd9")
    metrics = rec.finish({"collisions": 0})
    assert metrics["ticks"] == n and metrics["duration_ratio"] == 1.0
    from mcap.reader import make_reader

    with open(rec.path, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic for c in summary.channels.values()}
    assert topics == {"/joint_states", "/fov_metrics", "/camera/compressed"} and topics <= set(TOPICS)
    by_topic = {summary.channels[cid].topic: k for cid, k in summary.statistics.channel_message_counts.items()}
    assert by_topic["/joint_states"] == n and by_topic["/camera/compressed"] == n // 8
    schemas = {s.name for s in summary.schemas.values()}
    assert schemas == {"foxglove.JointStates", "fovcam.FovMetrics", "foxglove.CompressedImage"}
    run = read_run(rec.path)
    assert run.complete and run.counts["/fov_metrics"] == n
    img = next(m for t, _, m in run.messages if t == "/camera/compressed")
    assert img["data"] == b"\xff\xd8fakejpeg\xff\xd9" and img["format"] == "jpeg"
    js = next(m for t, _, m in run.messages if t == "/joint_states")
    assert [j["name"] for j in js["joints"]][:2] == ["r1/joint1", "r1/joint2"] and js["joints"][15]["position"] == 0.25


def test_a_dict_on_a_foxglove_channel_is_refused(tmp_path):
    rec = Recorder(tmp_path, run_id="typed")
    with pytest.raises(TypeError, match="/joint_states .foxglove.JointStates. takes a foxglove message"):
        rec.write("/joint_states", 0.0, {"t": 0.0, "position": [0.0] * 16})
    with pytest.raises(TypeError, match="/fov_metrics .fovcam.FovMetrics. takes a dict"):
        rec.write("/fov_metrics", 0.0, lambda: None)
    rec.finish()


def test_sigkill_leaves_readable_file(tmp_path, capsys):
    p = subprocess.Popen([sys.executable, "-c", WRITER, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        time.sleep(0.6)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=10)
    path = tmp_path / "killed.mcap"
    run = read_run(path)
    assert not run.complete
    n = run.counts.get("/joint_states", 0)
    assert n >= 250, run.counts  # everything up to the last flushed chunk
    assert run.metrics["recomputed"] and run.metrics["ticks"] == run.counts["/fov_metrics"]
    assert run.metrics["max_deviation_deg"] == np.float64(0.4 - 0.55).round(12) or \
        abs(run.metrics["max_deviation_deg"] + 0.15) < 1e-9
    os.environ["FOVCAM_RUNS_DIR"] = str(tmp_path)
    try:
        assert fovcam(["runs", "list"]) == 0
        assert fovcam(["runs", "show", "killed"]) == 0
        out = capsys.readouterr().out
        assert "INCOMPLETE" in out and "duration_ratio" in out
        assert fovcam(["runs", "show", "killed", "--json"]) == 0
        d = json.loads(capsys.readouterr().out)
        assert d["metrics"]["duration_ratio"] == 0.5 or abs(d["metrics"]["duration_ratio"] - 0.5) < 0.01
        csv_path = tmp_path / "out.csv"
        assert fovcam(["runs", "export", "killed", "--csv", "--channel", "/joint_states", "--out", str(csv_path)]) == 0
        lines = csv_path.read_text().splitlines()
        assert lines[0].startswith("timestamp.sec,timestamp.nsec,joints[0].name,joints[0].position") \
            and len(lines) == n + 1
    finally:
        del os.environ["FOVCAM_RUNS_DIR"]


def test_runs_show_finished_run(tmp_path, capsys):
    rec = Recorder(tmp_path, run_id="done", metadata={"kind": "test"})
    for i in range(10):
        rec.write("/fov_metrics", i * 0.01, {"t": i * 0.01, "angle_to_axis_deg": 0.6, "angle_to_axis_true_deg": 0.7,
                                             "in_fov": True})
    rec.finish({"qp_failures": 3})
    assert fovcam(["runs", "--dir", str(tmp_path), "show", "done"]) == 0
    out = capsys.readouterr().out
    for key in ("duration_ratio", "max_deviation_deg", "estimated_fov_kept", "qp_failures", "collisions"):
        assert key in out
    assert "complete" in out and "INCOMPLETE" not in out
