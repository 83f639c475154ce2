"""A 20 s recorded headless run is Foxglove-complete: it opens with the ``mcap`` reader, every channel
has Foxglove's well-known schema where one exists, every message decodes with its schema
(protobuf, or JSON Schema for the run's own rows), and the transform tree joins the world frame
to both drill tips and cameras (estimated and true model), agreeing with the recorded poses."""

import json

import foxglove.messages as fm
import jsonschema_rs
import numpy as np
import pytest
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from controller.bus.messages import FRAMES_HZ
from controller.experiment.run import ExperimentConfig, run_experiment
from controller.foxglove.convert import to_dict
from controller.foxglove.frames import WORLD, optical_frame, tip_frame
from controller.foxglove.scene import GHOST_ALPHA
from controller.foxglove.view import VIEW_EVERY
from controller.kinematics import dq
from controller.kinematics.camera import DEFAULT_INTRINSICS, THETA_SAFE_RAD
from controller.runtime.recording import SCHEMAS, TOPICS, Recorder

DURATION = 20.0  # s
WELL_KNOWN = {f"foxglove.{n}" for n in dir(fm) if n[0].isupper()}


class JsonSchemaDecoders(McapDecoderFactory):
    """``json`` messages checked against their channel's JSON Schema, then parsed."""

    def decoder_for(self, message_encoding, schema):
        if message_encoding != "json" or schema is None or schema.encoding != "jsonschema":
            return None
        validator = jsonschema_rs.validator_for(json.loads(schema.data))

        def decode(data: bytes):
            msg = json.loads(data)
            validator.validate(msg)
            return msg

        return decode


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("fox")
    r = run_experiment(ExperimentConfig(controller="adaptive", duration=DURATION, seed=1, keep_series=False),
                       recorder=Recorder(d, run_id="fox"))
    with open(d / "fox.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonSchemaDecoders()])
        summary = reader.get_summary()
        msgs = [(ch.topic, m.log_time, d if isinstance(d, dict) else to_dict(d))
                for _, ch, m, d in reader.iter_decoded_messages()]
    return r, summary, msgs


def test_every_channel_has_a_foxglove_schema_where_one_exists(run):
    _, summary, _ = run
    got = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values()}
    assert set(got) == set(TOPICS) - {"/camera/compressed", "/loop", "/events", "/log"}  # headless: no camera, loop
    for topic, schema in got.items():
        assert schema.name == TOPICS[topic], topic
        if schema.name.startswith("foxglove."):
            assert schema.name in WELL_KNOWN and schema.encoding == "protobuf", topic
        else:  # the run's own rows: no Foxglove type carries them
            assert schema.name in SCHEMAS and schema.encoding == "jsonschema", topic
    own = {s.split(".", 1)[1] for s in SCHEMAS}
    assert not own & {n.split(".", 1)[1] for n in WELL_KNOWN}


def test_every_message_decodes_with_its_schema(run):
    r, summary, msgs = run
    counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    decoded = {}
    for topic, _, _ in msgs:
        decoded[topic] = decoded.get(topic, 0) + 1
    assert decoded == counts and sum(counts.values()) == summary.statistics.message_count
    ticks = int(DURATION * 250)
    frames = int(DURATION * FRAMES_HZ) // VIEW_EVERY  # every 3rd of the live core's frame refreshes
    assert counts["/joint_states"] == ticks and counts["/tf"] == frames and counts["/scene"] == frames
    assert counts["/camera/calibration"] == DURATION  # once a second


def _tree(msg: dict) -> dict:
    return {tf["child_frame_id"]: tf for tf in msg["transforms"]}


def _compose(tree: dict, frame: str) -> tuple[np.ndarray, list[str]]:
    """``frame`` in the world frame (vec8) by walking its parents; and the path walked."""
    x, path = np.array([1.0, 0, 0, 0, 0, 0, 0, 0]), [frame]
    while frame != WORLD:
        tf = tree[frame]
        r, p = tf["rotation"], tf["translation"]
        x = dq.mul(dq.from_rt([r["w"], r["x"], r["y"], r["z"]], [p["x"], p["y"], p["z"]]), x)
        frame = tf["parent_frame_id"]
        path.append(frame)
        assert len(path) < 40, path
    return x, path


def test_transform_tree_joins_world_to_both_tips_and_cameras(run):
    _, _, msgs = run
    poses = {(topic, t): m for topic, t, m in msgs if topic in ("/tip/pose_est", "/tip/pose_true", "/camera/pose")}
    tfs = [(t, m) for topic, t, m in msgs if topic == "/tf" and ("/tip/pose_est", t) in poses]  # same tick as a pose
    assert len(tfs) >= DURATION  # the view (10 Hz of 30 Hz frame refreshes) meets the 50 Hz poses ≥ 1 Hz
    for t, msg in (tfs[0], tfs[len(tfs) // 2], tfs[-1]):
        tree = _tree(msg)
        assert len(tree) == len(msg["transforms"]) == 2 * 22  # 2 models x (stage + 2 x 10 frames + optical)
        for model, topic in (("est", "/tip/pose_est"), ("true", "/tip/pose_true")):
            x, path = _compose(tree, tip_frame(model))
            assert path[-2:] == [f"{model}/stage", WORLD] and len(path) == 12  # tip, 8 links, base, stage, world
            p = poses[(topic, t)]["pose"]["position"]
            assert np.allclose(dq.vec3(dq.translation(x)), [p["x"], p["y"], p["z"]], atol=1e-9)
        x, path = _compose(tree, optical_frame("est"))
        assert path[1] == "est/r2/camera" and path[-1] == WORLD
        cam = poses[("/camera/pose", t)]["pose"]
        c = dq.vec3(dq.translation(x))
        assert np.allclose(c, [cam["position"][k] for k in "xyz"], atol=1e-9)
        # optical +z is the paper's optical axis −k of the camera frame
        R_opt = dq.rotation_matrix(dq.rotation(x))
        o = cam["orientation"]
        R_cam = dq.rotation_matrix(np.array([o["w"], o["x"], o["y"], o["z"]]))
        assert np.allclose(R_opt[:, 2], -R_cam[:, 2], atol=1e-9)
        _compose(tree, optical_frame("true"))


def test_scene_camera_model_and_overlays(run):
    _, _, msgs = run
    scene = next(m for topic, _, m in msgs if topic == "/scene" and len(m["entities"]) == 8)
    ents = {e["id"]: e for e in scene["entities"]}
    assert set(ents) == {"stage", "tip_path", *(f"{m}/{x}" for m in ("est", "true")
                                                 for x in ("links", "fov_cone", "focus_band"))}
    assert ents["est/links"]["lines"][0]["color"]["a"] == pytest.approx(GHOST_ALPHA)  # estimated ghost
    assert ents["true/links"]["lines"][0]["color"]["a"] == 1.0 and len(ents["true/links"]["lines"][0]["points"]) == 10
    assert ents["est/fov_cone"]["frame_id"] == optical_frame("est") and ents["est/fov_cone"]["frame_locked"]
    cone = ents["est/fov_cone"]["cylinders"][0]
    assert cone["size"]["x"] / cone["size"]["z"] == pytest.approx(2 * np.tan(THETA_SAFE_RAD))
    cal = next(m for topic, _, m in msgs if topic == "/camera/calibration")
    K = DEFAULT_INTRINSICS
    assert cal["K"] == pytest.approx([K.fx, 0, K.cx, 0, K.fy, K.cy, 0, 0, 1]) and cal["frame_id"] == optical_frame()
    assert (cal["width"], cal["height"]) == (K.width, K.height)
    ann = [m for topic, _, m in msgs if topic == "/camera/annotations"]
    last = ann[-1]
    assert last["circles"][0]["diameter"] == pytest.approx(K.fov_height)  # θ_safe circle touches the FoV rectangle
    rect = [(p["x"], p["y"]) for p in last["points"][0]["points"]]
    assert rect[0] == pytest.approx(((K.width - K.fov_width) / 2, (K.height - K.fov_height) / 2))
    assert len(last["circles"]) == 3 and len(last["points"]) == 2  # + tracked, predicted tip; + path
