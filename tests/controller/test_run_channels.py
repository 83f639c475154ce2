"""A recorded live sim run and a recorded ``fovcam experiment`` run on the same seed write the same
MCAP channels with the same schemas and the same payload fields (one writer:
:func:`controller.runtime.run_writer.write_tick`)."""

import numpy as np
import pytest

from controller.cli.stack import sim_core
from controller.control.trajectory import circle
from controller.experiment.run import ExperimentConfig, run_experiment
from controller.runtime.commands import payload
from controller.runtime.loop import ControlLoop
from controller.runtime.recording import FOV_FIELDS, POSE_EVERY, SCHEMAS, TOPICS, Recorder, read_run
from controller.runtime.run_writer import write_tick
from controller.sim.world import OracleTrackerSource, SimDriver, SimWorld

SEED = 0
TICKS = 500  # 2 s at 250 Hz
# only the live loop has these: its timing (/loop), operator and supervisor events, a camera source
LIVE_ONLY = {"/loop", "/events", "/log", "/camera/compressed"}


def _shape(msg: dict, prefix: str = "") -> frozenset:
    """The message's key paths, recursively through nested objects (``pose.position.x``)."""
    out = set()
    for k, v in msg.items():
        out.add(prefix + k)
        if isinstance(v, dict):
            out |= _shape(v, f"{prefix}{k}.")
    return frozenset(out)


def _shapes(run) -> dict[str, set]:
    shapes: dict[str, set] = {}
    for topic, _, msg in run.messages:
        shapes.setdefault(topic, set()).add(_shape(msg))
    return shapes


def _cmd(loop, name, **fields):
    r = loop.handle_command(name, payload(name, **fields))
    assert r.accepted, (name, r.reason)


def _live_run(tmp_path):
    world = SimWorld(SEED, "typical")
    drv = SimDriver(world, 0.004, realtime=False)
    loop = ControlLoop(sim_core(world, "adaptive"), drv, tracker=OracleTrackerSource(drv), rate_hz=250,
                       runs_dir=tmp_path / "live")
    _cmd(loop, "load_trajectory", **{k: v for k, v in circle(duration=4.0).to_payload().items()
                                     if k not in ("schema", "version")})
    _cmd(loop, "start")  # a run: start -> stop
    for _ in range(TICKS):
        loop.step()
    _cmd(loop, "stop")
    loop.step()
    loop.close()
    (path,) = (tmp_path / "live").glob("*.mcap")
    return read_run(path)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("runs")
    live = _live_run(tmp)
    run_experiment(ExperimentConfig(controller="adaptive", duration=TICKS / 250, seed=SEED, keep_series=False),
                   recorder=Recorder(tmp / "exp", run_id="exp"))
    return live, read_run(tmp / "exp" / "exp.mcap")


def test_same_channels_schemas_and_encodings(runs):
    live, exp = runs
    assert live.complete and exp.complete
    assert set(live.channels) - LIVE_ONLY == set(exp.channels) - LIVE_ONLY
    assert set(TOPICS) - {"/camera/compressed"} == set(live.channels)  # no camera source in this live run
    for topic, ch in live.channels.items():
        if TOPICS[topic].startswith("foxglove."):  # Foxglove's well-known schemas, protobuf (foxglove-sdk)
            assert ch == {"message_encoding": "protobuf", "schema": TOPICS[topic], "schema_encoding": "protobuf"}
        else:
            assert ch == {"message_encoding": "json", "schema": TOPICS[topic], "schema_encoding": "jsonschema"}
            assert ch["schema"] in SCHEMAS
        assert exp.channels.get(topic, ch) == ch


def test_same_channels_carry_messages_with_the_same_fields(runs):
    live, exp = runs
    per_tick = {"/joint_states", "/fov_metrics", "/tip/pose_est", "/tip/pose_true", "/camera/pose", "/tracker",
                "/params", "/tf", "/scene", "/camera/calibration", "/camera/annotations"}
    assert per_tick <= set(exp.counts) and per_tick <= set(live.counts), (live.counts, exp.counts)
    assert set(live.counts) - LIVE_ONLY == set(exp.counts) - LIVE_ONLY
    live_shapes, exp_shapes = _shapes(live), _shapes(exp)
    for topic in set(exp.counts) - LIVE_ONLY:
        assert live_shapes[topic] == exp_shapes[topic], topic
        assert len(exp_shapes[topic]) == 1, (topic, exp_shapes[topic])  # every message has every field
    assert next(iter(exp_shapes["/fov_metrics"])) == set(FOV_FIELDS)
    assert "pose.orientation.w" in next(iter(exp_shapes["/tip/pose_est"]))


def test_poses_are_full_poses_at_the_same_decimation(runs):
    for run in runs:
        n = run.counts["/joint_states"]
        assert run.counts["/fov_metrics"] == n
        for topic in ("/tip/pose_est", "/tip/pose_true", "/camera/pose"):
            assert abs(run.counts[topic] - n / POSE_EVERY) <= 1, (topic, run.counts[topic], n)
        q = np.array([[m["pose"]["orientation"][k] for k in "wxyz"]
                      for topic, _, m in run.messages if topic == "/tip/pose_est"])
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0) and not np.allclose(q, [1, 0, 0, 0])
    live, exp = runs
    assert live.counts["/params"] > 0 and exp.counts["/params"] > 0  # a_hat changed on both paths
    assert live.metrics["ticks"] > 0 and exp.metrics["ticks"] == exp.counts["/fov_metrics"]


def test_write_tick_refuses_a_field_outside_the_list(tmp_path):
    rec = Recorder(tmp_path, run_id="bad")
    with pytest.raises(KeyError, match="qp_status"):
        write_tick(rec, 0, 0.0, np.zeros(16), np.zeros(16), {"qp_status": "solved"})
    write_tick(rec, 0, 0.0, np.zeros(16), np.zeros(16), {"in_fov": np.True_, "angle_to_axis_deg": np.nan})
    rec.finish()
    (row,) = [m for topic, _, m in read_run(rec.path).messages if topic == "/fov_metrics"]
    assert row["in_fov"] is True and row["angle_to_axis_deg"] is None and row["overruns"] is None
