import json
import math
import subprocess
import sys

import pytest

from controller.bus.fields import ValidationError
from controller.bus.keys import Keys
from controller.bus.messages import (
    N_FRAMES,
    Event,
    Frames,
    Params,
    Reply,
    State,
    Tip,
    camera_attachment,
    parse_camera_attachment,
)


def test_bus_imports_without_torch_or_proxsuite():
    code = ("import sys, controller.bus, controller.bus.session, controller.runtime.commands, controller.runtime.safety, "
            "controller.runtime.loop, controller.runtime.recording, controller.hardware.ros2, controller.runtime.core_protocol;"
            "bad=[m for m in ('torch','proxsuite') if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr


def test_keys():
    k = Keys("rig1")
    assert k.state == "fovcam/rig1/state" and k.camera_jpeg == "fovcam/rig1/camera/jpeg"
    assert k.frames == "fovcam/rig1/frames"
    assert k.cmd_all == "fovcam/rig1/cmd/**" and k.command_name(k.cmd("estop")) == "estop"
    for bad in ("a/b", "*", "", "x$"):
        with pytest.raises(ValueError):
            Keys(bad)
    with pytest.raises(ValueError):
        k.command_name("fovcam/rig1/cmd/a/b")


def _state(**kw):
    d = dict(t=1.0, q=[0.0] * 16, q_dot=[0.1] * 16)
    d.update(kw)
    return State(**d)


def test_roundtrips():
    s = _state(tip_position_est=[0, 0, 0.15], in_fov=True, camera_pose=[1, 0, 0, 0, 0, 0, 0, 0])
    assert State.from_json(s.to_json()) == s
    for m in (Tip(1.0, -2.0, 0.9, True, 3.0), Params(0.5, [0.0] * 88, {"angle_rad": 0.1}),
              Frames(0.5, [[1.0, 0, 0, 0, 0, 0, 0, 0]] * N_FRAMES),
              Event(3, 1.0, "fault", "qp_failed", "x"), Reply(True, "")):
        assert type(m).from_json(m.to_json()) == m
    att = parse_camera_attachment(camera_attachment(4, 1.0, 2.0, 640, 360))
    assert att["seq"] == 4 and att["width"] == 640


@pytest.mark.parametrize("mutate,field", [
    (lambda d: d.update(schema="fovcam.tip"), "schema"),
    (lambda d: d.update(version=2), "version"),
    (lambda d: d.update(version="1"), "version"),
    (lambda d: d.update(q=[0.0] * 15), "q"),
    (lambda d: d.pop("t"), "t"),
    (lambda d: d.update(t=True), "t"),
    (lambda d: d.update(mode="fast"), "mode"),
    (lambda d: d.update(progress=1.5), "progress"),
    (lambda d: d["q_dot"].__setitem__(3, "x"), "q_dot[3]"),
])
def test_strict_validation_names_field(mutate, field):
    d = _state().to_dict()
    mutate(d)
    with pytest.raises(ValidationError) as e:
        State.from_json(json.dumps(d))
    assert e.value.field == field


def test_nan_never_on_the_wire_and_rejected():
    with pytest.raises(ValueError):
        _state(t=math.nan).to_json()
    d = _state().to_dict()
    raw = json.dumps(d).replace('"t": 1.0', '"t": NaN')
    with pytest.raises(ValidationError) as e:
        State.from_json(raw)
    assert e.value.field == "t"
    with pytest.raises(ValidationError) as e:
        State.from_json(b"{not json")
    assert e.value.field == "payload"


def test_state_wire_format_is_the_dataclass_field_order_without_frames():
    """The JSON keys are the envelope then the dataclass fields, in order; frame poses are not in it."""
    from dataclasses import fields

    d = json.loads(_state().to_json())
    assert list(d) == ["schema", "version", *(f.name for f in fields(State))]
    assert not any(k.startswith("frames") for k in d)
    assert State.units()["angle_to_axis_deg"] == "deg" and State.units()["tip_position_est"] == "m"


def test_from_metrics_makes_core_metrics_wire_safe():
    import numpy as np

    from controller.runtime.core_protocol import METRIC_KEYS

    m = {"tip_position_est": np.array([0.0, 0.0, 0.15]), "angle_to_axis_deg": math.nan, "in_fov": np.bool_(True),
         "tip_pixel_est": (1.0, 2.0), "camera_pose": [1.0, 0.0], "a_hat": np.zeros(88)}
    got = State.from_metrics(m)
    assert set(got) == set(State.metric_fields()) and set(got) <= set(METRIC_KEYS)
    assert got["tip_position_est"] == [0.0, 0.0, 0.15] and got["angle_to_axis_deg"] is None
    assert got["in_fov"] is True and got["tip_pixel_est"] == [1.0, 2.0]
    assert got["camera_pose"] is None  # wrong size -> None, never a malformed message
    assert State.from_json(_state(**got).to_json()).tip_position_est == [0.0, 0.0, 0.15]


def test_frames_validate_shape():
    d = Frames(0.0, [[1.0, 0, 0, 0, 0, 0, 0, 0]] * N_FRAMES).to_dict()
    d["frames_est"] = d["frames_est"][:19]
    with pytest.raises(ValidationError) as e:
        Frames.from_json(d)
    assert e.value.field == "frames_est"


def test_docs_wire_names_every_field_with_its_unit():
    """docs/wire.md is the readable copy of the message definitions: a row per field, with its unit."""
    from dataclasses import fields
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "wire.md").read_text()
    for cls in (State, Frames, Tip, Params, Event, Reply):
        section = text.split(f"#### `{cls.SCHEMA}`", 1)[1].split("####", 1)[0]
        for f in fields(cls):
            row = next((ln for ln in section.splitlines() if ln.startswith(f"| `{f.name}` |")), None)
            assert row is not None, (cls.SCHEMA, f.name)
            assert f.metadata["unit"].replace("|", "\\|") in row, (cls.SCHEMA, f.name, row)
