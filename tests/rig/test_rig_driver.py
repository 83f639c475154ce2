"""The rig's ``[driver]`` section with ``kind = "ros2"`` (controller/rig/driver.py): defaults, keys, errors."""

from __future__ import annotations

import pytest

from controller.rig import RigFileError, load_rig
from tests.rig.test_rig_file import _edit, rig_dir  # noqa: F401 (fixture)

SIM = '[driver]\nkind = "sim"'


def ros2_driver(extra: str = "", drill: str = "", camera: str = "") -> str:
    """A ``[driver]`` section of kind ros2 for the paper's rig (8 joints per branch)."""
    out = f'[driver]\nkind = "ros2"\n{extra}\n'
    for key, ns, more in (("drill", "r1", drill), ("camera", "r2", camera)):
        names = ", ".join(f'"{ns}_joint{i}"' for i in range(1, 9))
        out += f"\n[driver.{key}]\njoints = [{names}]\n{more}\n"
    return out


def test_ros2_defaults(rig_dir):
    path = rig_dir / "paper.toml"
    _edit(path, (SIM, ros2_driver()))
    rig = load_rig(path)
    d = rig.driver
    assert rig.driver_kind == d.kind == "ros2" and d.stale_s == 0.05
    assert [b.name for b in d.branches] == ["r1", "r2"]
    assert d.state_keys == ("r1/joint_states", "r2/joint_states")
    assert d.command_keys == ("r1/forward_velocity_controller/commands", "r2/forward_velocity_controller/commands")
    assert d.branches[0].joints == tuple(f"r1_joint{i}" for i in range(1, 9))


def test_ros2_prefix_namespace_and_keys(rig_dir):
    path = rig_dir / "paper.toml"
    _edit(path, (SIM, ros2_driver('prefix = "lab1"\nstale_s = 0.02', 'namespace = "drill"',
                                  'state_key = "cam/js"\ncommand_key = "cam/vel"\n'
                                  'command_type = "std_msgs/Float64MultiArray"')))
    d = load_rig(path).driver
    assert d.stale_s == 0.02
    assert d.state_keys == ("lab1/drill/joint_states", "lab1/cam/js")
    assert d.command_keys == ("lab1/drill/forward_velocity_controller/commands", "lab1/cam/vel")


def test_sim_driver_has_no_ros2_keys(rig_dir):
    path = rig_dir / "paper.toml"
    _edit(path, (SIM, SIM + '\nstale_s = 0.05'))
    with pytest.raises(RigFileError, match=r"driver.stale_s: unknown key"):
        load_rig(path)


BAD = {  # case: (extra, drill, camera, key path, what)
    "count": ("", 'joints = ["a", "b"]', "", "driver.drill.joints", "has 2 names, the branch has 8 joints"),
    "repeated": ("", "joints = [" + ", ".join(['"a"'] * 8) + "]", "", "driver.drill.joints", "names ['a'] more"),
    "type": ("", 'command_type = "trajectory_msgs/msg/JointTrajectory"', "", "driver.drill.command_type",
             "'trajectory_msgs/msg/JointTrajectory' is not supported (yet); only 'std_msgs/msg/Float64MultiArray'"),
    "wildcard": ("", 'state_key = "r1/*"', "", "driver.drill.state_key", "not a plain Zenoh key"),
    "bus_key": ('prefix = "fovcam/sim"', "", "", "driver.prefix", "under fovcam/"),
    "shared": ("", "", 'namespace = "r1"', "driver", "the branches share a key"),
    "stale": ("stale_s = 2.0", "", "", "driver.stale_s", "at most 1 s"),
    "stale_negative": ("stale_s = 0", "", "", "driver.stale_s", "must be > 0"),
    "missing_branch": None,
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_ros2_driver(rig_dir, case):
    path = rig_dir / "paper.toml"
    if case == "missing_branch":
        text, key, what = ros2_driver().split("\n[driver.camera]")[0], "driver.camera", "missing"
    else:
        extra, drill, camera, key, what = BAD[case]
        text = ros2_driver(extra, drill, camera)
        if "joints =" in drill:  # replace the default joints line of the drill
            default = "joints = [" + ", ".join(f'"r1_joint{i}"' for i in range(1, 9)) + "]\n"
            text = text.replace(default, "", 1)
    _edit(path, (SIM, text))
    with pytest.raises(RigFileError) as e:
        load_rig(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{path}: {key}: "), msg
    assert what in msg, msg


CAMERA_SIM = '[camera.source]\nkind = "sim"'
CAMERA_BAD = {  # section text: (key path, what)
    "type": ('kind = "ros2"\nmessage_type = "sensor_msgs/msg/PointCloud2"', "camera.source.message_type",
             "'sensor_msgs/msg/PointCloud2' is not supported"),
    "key": ('kind = "ros2"\nkey = "fovcam/sim/camera"', "camera.source.key", "under fovcam/"),
    "device": ('kind = "opencv"\ndevice = -1', "camera.source.device", "a device index is ≥ 0"),
    "no_device": ('kind = "opencv"', "camera.source.device", "missing"),
    "api": ('kind = "opencv"\ndevice = 0\napi = "dshow"', "camera.source.api", "'dshow' is not one of"),
    "sim_key": ('kind = "sim"\nkey = "camera/x"', "camera.source.key", "unknown key"),
}


def test_camera_sources(rig_dir):
    path = rig_dir / "paper.toml"
    _edit(path, (CAMERA_SIM, '[camera.source]\nkind = "ros2"\nmessage_type = "sensor_msgs/msg/Image"'))
    s = load_rig(path).camera.source
    assert (s.kind, s.key, s.compressed) == ("ros2", "camera/image_raw", False)
    _edit(path, ('kind = "ros2"\nmessage_type = "sensor_msgs/msg/Image"', 'kind = "opencv"\ndevice = "clip.avi"'))
    s = load_rig(path).camera.source
    assert (s.kind, s.device, s.api) == ("opencv", "clip.avi", "any")


@pytest.mark.parametrize("case", sorted(CAMERA_BAD))
def test_bad_camera_source_names_the_key(rig_dir, case):
    text, key, what = CAMERA_BAD[case]
    path = rig_dir / "paper.toml"
    _edit(path, (CAMERA_SIM, "[camera.source]\n" + text))
    with pytest.raises(RigFileError) as e:
        load_rig(path)
    assert str(e.value).startswith(f"{path}: {key}: ") and what in str(e.value), str(e.value)
