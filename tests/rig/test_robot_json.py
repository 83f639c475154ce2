"""DQ Robotics robot JSON files: cross-check with dqrobotics, pose 6-vectors, the COBOTTA file, bad files."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from dqrobotics import DQ, is_unit, normalize
from dqrobotics.robot_modeling import DQ_SerialManipulatorDH
from dqrobotics.utils.DQ_Math import deg2rad

from controller.kinematics import dq, platform
from controller.kinematics.chain import DHChain, pose_from_xyz_rpy, xyz_rpy_from_pose
from controller.rig import RobotFileError, load_robot

ROOT = Path(__file__).resolve().parents[2]
LIMITS = ("lower_q_limit", "upper_q_limit", "lower_q_dot_limit", "upper_q_dot_limit")


def _random_pose(rng) -> np.ndarray:
    r = rng.normal(size=4)
    return dq.from_rt(r / np.linalg.norm(r), rng.uniform(-0.5, 0.5, 3))


def _random_doc(rng, mode: str) -> dict:
    """A valid robot file (as a dict) in file units: degrees or radians, metres."""
    n = int(rng.integers(3, 9))
    types = rng.integers(0, 2, n)
    types[:2] = (0, 1)  # both kinds in every robot
    rng.shuffle(types)
    ang = (lambda v: np.rad2deg(v)) if mode == "degree" else (lambda v: v)
    rev = types == 0
    q_hi = np.where(rev, ang(rng.uniform(0.5, 3.0, n)), rng.uniform(0.05, 0.3, n))
    qd_hi = np.where(rev, ang(rng.uniform(0.2, 2.0, n)), rng.uniform(0.01, 0.1, n))
    return {
        "robot_type": "DQ_SerialManipulatorDH", "angle_mode": mode,
        "theta": ang(rng.uniform(-np.pi, np.pi, n)).tolist(), "d": rng.uniform(-0.2, 0.2, n).tolist(),
        "a": rng.uniform(-0.2, 0.2, n).tolist(), "alpha": ang(rng.uniform(-np.pi, np.pi, n)).tolist(),
        "types": types.tolist(),
        "lower_q_limit": (-q_hi * rng.uniform(0.3, 1.0, n)).tolist(), "upper_q_limit": q_hi.tolist(),
        "lower_q_dot_limit": (-qd_hi).tolist(), "upper_q_dot_limit": qd_hi.tolist(),
        "reference_frame": _random_pose(rng).tolist(), "effector": _random_pose(rng).tolist(),
    }


def _write(tmp_path: Path, doc, name: str = "robot.json") -> Path:
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc, indent=1))
    return path


def _like_dq_json_reader(doc: dict) -> DQ_SerialManipulatorDH:
    """The robot DQ_JsonReader (dqrobotics/cpp-interface-json11) builds from ``doc``, step by step."""
    degree = doc["angle_mode"] == "degree"
    types = np.array(doc["types"], dtype=int)

    def angles(key):
        v = np.array(doc[key], dtype=float)
        return deg2rad(v) if degree else v

    def masked(key):  # deg2rad_with_mask: only where the type is 0
        v = np.array(doc[key], dtype=float)
        return np.where(types == 0, deg2rad(v), v) if degree else v

    def unit(key):
        x = DQ(np.array(doc[key], dtype=float))
        return x if is_unit(x) else normalize(x)

    robot = DQ_SerialManipulatorDH(np.vstack([angles("theta"), doc["d"], doc["a"], angles("alpha"), types]))
    robot.set_lower_q_limit(masked("lower_q_limit"))
    robot.set_upper_q_limit(masked("upper_q_limit"))
    robot.set_lower_q_dot_limit(masked("lower_q_dot_limit"))
    robot.set_upper_q_dot_limit(masked("upper_q_dot_limit"))
    robot.set_effector(unit("effector"))
    robot.set_reference_frame(unit("reference_frame"))
    return robot


def _sign(x, ref) -> float:
    """+1 or −1: the double cover resolved toward ``ref``."""
    return 1.0 if np.abs(x - ref).max() <= np.abs(x + ref).max() else -1.0


@pytest.mark.parametrize("mode", ["degree", "rad"])
@pytest.mark.parametrize("seed", range(6))
def test_load_robot_matches_dqrobotics_built_like_dq_json_reader(tmp_path, seed, mode):
    rng = np.random.default_rng(1000 + seed)
    doc = _random_doc(rng, mode)
    model = load_robot(_write(tmp_path, doc))
    robot = _like_dq_json_reader(doc)
    assert model.n == len(doc["theta"]) and model.parameters.shape == (6 + 4 * model.n + 6,)
    assert np.array_equal(model.chain.joint_types, doc["types"])
    for ours, theirs in ((model.q_min, robot.get_lower_q_limit()), (model.q_max, robot.get_upper_q_limit()),
                         (model.qd_min, robot.get_lower_q_dot_limit()),
                         (model.qd_max, robot.get_upper_q_dot_limit())):
        assert np.array_equal(ours, theirs)
    for ours, theirs in ((model.chain.theta, robot.get_thetas()), (model.chain.d, robot.get_ds()),
                         (model.chain.a, robot.get_as()), (model.chain.alpha, robot.get_alphas())):
        assert np.array_equal(ours, theirs)
    for _ in range(5):
        q = rng.uniform(model.q_min, model.q_max)
        x, x_ref = model.chain.fkm(q, model.parameters), robot.fkm(q).vec8()
        s = _sign(x, x_ref)
        assert np.abs(s * x - x_ref).max() < 1e-9
        assert np.abs(s * model.chain.pose_jacobian(q, model.parameters) - robot.pose_jacobian(q)).max() < 1e-9


def test_xyz_rpy_from_pose_round_trip(rng):
    poses = [_random_pose(rng) for _ in range(200)]
    for be in (np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-9, -np.pi / 2 + 1e-7):  # gimbal lock and next to it
        poses.append(pose_from_xyz_rpy([0.1, -0.2, 0.3, rng.uniform(-3, 3), be, rng.uniform(-3, 3)]))
    poses += [dq.ONE, dq.I, dq.J, dq.K, -dq.ONE, dq.from_rt(np.array([0.0, 0.0, 0.0, 1.0]), [1.0, 2.0, 3.0])]
    for x in poses:
        v = xyz_rpy_from_pose(x)
        assert v.shape == (6,) and abs(v[4]) <= np.pi / 2
        back = pose_from_xyz_rpy(v)
        assert np.abs(_sign(back, x) * back - x).max() < 1e-12
        assert np.array_equal(xyz_rpy_from_pose(-np.asarray(x)), v)  # x and −x: the same pose
    for _ in range(200):  # and 6-vector -> pose -> the same 6-vector inside the ranges
        v = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-3.1, 3.1, 1), rng.uniform(-1.5, 1.5, 1),
                            rng.uniform(-3.1, 3.1, 1)])
        assert np.abs(xyz_rpy_from_pose(pose_from_xyz_rpy(v)) - v).max() < 1e-12
    with pytest.raises(ValueError, match="unit"):
        xyz_rpy_from_pose([2.0, 0, 0, 0, 0, 0, 0, 0])


def test_degree_mode_leaves_prismatic_entries_in_metres(tmp_path):
    doc = {
        "robot_type": "DQ_SerialManipulatorDH", "angle_mode": "degree",
        "theta": [90, 30], "d": [0.1, 0.05], "a": [0.2, 0.0], "alpha": [-90, 45], "types": [0, 1],
        "lower_q_limit": [-120, 0.0], "upper_q_limit": [120, 0.25],
        "lower_q_dot_limit": [-45, -0.02], "upper_q_dot_limit": [45, 0.02],
        "reference_frame": [1, 0, 0, 0, 0, 0, 0, 0], "effector": [1, 0, 0, 0, 0, 0, 0, 0],
    }
    m = load_robot(_write(tmp_path, doc, "linear_stage.json"))
    assert m.name == "linear_stage"
    np.testing.assert_allclose(m.q_min, [-2 * np.pi / 3, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(m.q_max, [2 * np.pi / 3, 0.25], rtol=0, atol=1e-15)
    np.testing.assert_allclose(m.qd_min, [-np.pi / 4, -0.02], rtol=0, atol=1e-15)
    np.testing.assert_allclose(m.qd_max, [np.pi / 4, 0.02], rtol=0, atol=1e-15)
    # θ and α are angles for both kinds of joint, so both are converted; d and a never are
    np.testing.assert_allclose(m.chain.theta, [np.pi / 2, np.pi / 6], rtol=0, atol=1e-15)
    np.testing.assert_allclose(m.chain.alpha, [-np.pi / 2, np.pi / 4], rtol=0, atol=1e-15)
    assert m.chain.d.tolist() == [0.1, 0.05] and m.chain.a.tolist() == [0.2, 0.0]


def test_cobotta_file_reproduces_the_platform_constants():
    m = load_robot(ROOT / "rigs" / "robots" / "cobotta.json")
    assert m.name == "cobotta" and m.n == 6 and m.chain.joint_types.tolist() == [0] * 6
    for ours, ref in ((m.chain.theta, platform.COBOTTA_THETA), (m.chain.d, platform.COBOTTA_D),
                      (m.chain.a, platform.COBOTTA_A), (m.chain.alpha, platform.COBOTTA_ALPHA),
                      (m.q_min, platform.COBOTTA_Q_MIN), (m.q_max, platform.COBOTTA_Q_MAX),
                      (m.qd_max, platform.COBOTTA_Q_DOT_MAX), (m.qd_min, -platform.COBOTTA_Q_DOT_MAX)):
        assert np.abs(ours - np.asarray(ref)).max() < 1e-12
    assert np.array_equal(m.reference_frame, dq.ONE) and np.array_equal(m.effector, dq.ONE)
    ref_chain = DHChain(platform.COBOTTA_THETA, platform.COBOTTA_D, platform.COBOTTA_A, platform.COBOTTA_ALPHA,
                        [0] * 6)
    a_ref = ref_chain.parameters()
    assert np.abs(m.parameters - a_ref).max() < 1e-12
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = rng.uniform(m.q_min, m.q_max)
        assert np.abs(m.chain.fkm(q, m.parameters) - ref_chain.fkm(q, a_ref)).max() < 1e-12


def test_accepts_what_dq_json_reader_accepts(tmp_path):
    """A 4-number frame (a quaternion, as in the reader's own example), unknown keys, a frame off unit
    by less than the tolerance (normalised), joint types written as 1.0."""
    doc = _random_doc(np.random.default_rng(5), "rad")
    doc["effector"] = [0.0, 1.0, 0.0, 0.0]
    doc["reference_frame"] = (np.asarray(doc["reference_frame"]) * (1 + 3e-7)).tolist()
    doc["convention"] = "standard"
    doc["types"] = [float(t) for t in doc["types"]]
    m = load_robot(_write(tmp_path, doc))
    assert np.array_equal(m.effector, dq.I)
    assert dq.is_unit(m.reference_frame, tol=1e-15)
    robot = _like_dq_json_reader(doc)
    q = np.zeros(m.n)
    x = m.chain.fkm(q, m.parameters)
    assert np.abs(_sign(x, robot.fkm(q).vec8()) * x - robot.fkm(q).vec8()).max() < 1e-9


# -- bad files ------------------------------------------------------------------------------------------------
def _base() -> dict:
    return {
        "robot_type": "DQ_SerialManipulatorDH", "angle_mode": "rad",
        "theta": [0.0, 0.1, 0.2], "d": [0.1, 0.0, 0.05], "a": [0.0, 0.2, 0.0], "alpha": [1.5, 0.0, -1.5],
        "types": [0, 1, 0], "lower_q_limit": [-1.0, 0.0, 0.5], "upper_q_limit": [1.0, 0.2, 1.0],
        "lower_q_dot_limit": [-1.0, -0.1, -1.0], "upper_q_dot_limit": [1.0, 0.1, 1.0],
        "reference_frame": [1, 0, 0, 0, 0, 0, 0, 0], "effector": [1, 0, 0, 0, 0, 0, 0, 0],
    }


def _set(key, value):
    def f(doc):
        doc[key] = value
    return f


def _set_item(key, i, value):
    def f(doc):
        doc[key][i] = value
    return f


def _drop(key, new=None):
    def f(doc):
        value = doc.pop(key)
        if new:
            doc[new] = value
    return f


BAD = {  # case: (change to the valid file, key named in the message, what the message says)
    **{f"missing_{k}": (_drop(k), k, "missing") for k in _base()},
    "old_name_type": (_drop("robot_type", "type"), "robot_type", "2022 rename"),
    "old_name_joint_types": (_drop("types", "joint_types"), "types", "'joint_types'"),
    "not_a_list": (_set("theta", "0, 0.1, 0.2"), "theta", "expected a list of numbers, got a string"),
    "not_a_list_object": (_set("lower_q_limit", {"0": -1}), "lower_q_limit", "got an object"),
    "empty": (_set("theta", []), "theta", "is empty"),
    "string_number": (_set_item("d", 1, "0.1"), "d", '[1] = "0.1" is not a number'),
    "null_number": (_set_item("a", 0, None), "a", "[0] = null is not a number"),
    "bool_number": (_set_item("alpha", 2, True), "alpha", "[2] = true is not a number"),
    "nested_list": (_set_item("upper_q_dot_limit", 0, [1.0]), "upper_q_dot_limit", "is not a number"),
    "robot_type_not_string": (_set("robot_type", 5), "robot_type", "5 is not supported"),
    "alpha_short": (_set("alpha", [1.5, 0.0]), "alpha", "has 2 entries, 'theta' has 3"),
    "types_long": (_set("types", [0, 1, 0, 0]), "types", "has 4 entries, 'theta' has 3"),
    "limit_short": (_set("upper_q_dot_limit", [1.0]), "upper_q_dot_limit", "has 1 entries, 'theta' has 3"),
    "joint_type_2": (_set_item("types", 1, 2), "types", "[1] = 2 is not a joint type"),
    "joint_type_name": (_set_item("types", 0, "revolute"), "types", '[0] = "revolute" is not a joint type'),
    "joint_type_half": (_set_item("types", 2, 0.5), "types", "[2] = 0.5 is not a joint type"),
    "joint_type_bool": (_set_item("types", 1, True), "types", "[1] = true is not a joint type"),
    "angle_mode_radian": (_set("angle_mode", "radian"), "angle_mode", '"radian" is not supported'),
    "angle_mode_degrees": (_set("angle_mode", "degrees"), "angle_mode", "'degree' or 'rad'"),
    "angle_mode_case": (_set("angle_mode", "Degree"), "angle_mode", "not supported"),
    "robot_type_denso": (_set("robot_type", "DQ_SerialManipulatorDenso"), "robot_type", "only 'DQ_Serial"),
    "robot_type_mdh": (_set("robot_type", "DQ_SerialManipulatorMDH"), "robot_type", "not supported"),
    "frame_scaled": (_set("reference_frame", [1.3, 0, 0, 0, 0, 0, 0, 0]), "reference_frame",
                     "not a unit dual quaternion (norm 1.3,"),
    "frame_dual_not_orthogonal": (_set("effector", [1, 0, 0, 0, 0.01, 0, 0, 0]), "effector", "norm 1 + ε0.01"),
    "frame_zero": (_set("effector", [0, 0, 0, 0, 0, 0, 0, 0]), "effector", "(norm 0)"),
    "frame_length": (_set("effector", [1, 0, 0, 0, 0, 0, 0]), "effector", "has 7 entries, expected 8"),
    "inverted_q_limit": (_set_item("upper_q_limit", 2, -1.0), "upper_q_limit",
                         "[2] = -1.0 is below lower_q_limit[2] = 0.5"),
    "inverted_q_dot_limit": (_set_item("upper_q_dot_limit", 1, -0.2), "upper_q_dot_limit",
                             "[1] = -0.2 is below lower_q_dot_limit[1] = -0.1"),
    "q_dot_range_without_zero": (_set_item("lower_q_dot_limit", 0, 0.5), "lower_q_dot_limit",
                                 "[0] = 0.5: the velocity range must contain 0"),
    "nan": (_set_item("d", 2, math.nan), "d", "[2] = nan is not finite"),
    "infinity": (_set_item("upper_q_limit", 0, math.inf), "upper_q_limit", "[0] = inf is not finite"),
    "overflow": (_set_item("theta", 1, "1e999"), "theta", "[1] = inf is not finite"),
    "frame_nan": (_set_item("reference_frame", 3, -math.inf), "reference_frame", "[3] = -inf is not finite"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_file_names_the_file_and_the_key(tmp_path, case):
    change, key, what = BAD[case]
    doc = _base()
    change(doc)
    text = json.dumps(doc).replace('"1e999"', "1e999")  # a number too large for a double
    path = _write(tmp_path, text, "bad_robot.json")
    with pytest.raises(RobotFileError) as err:
        load_robot(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: key '{key}'") and "\n" not in msg
    assert what in msg, msg


def test_bad_file_messages_in_full(tmp_path):
    for change, expected in ((_set("alpha", [1.5, 0.0]), "key 'alpha': has 2 entries, 'theta' has 3"),
                             (_set_item("upper_q_limit", 2, -1.0),
                              "key 'upper_q_limit'[2] = -1.0 is below lower_q_limit[2] = 0.5")):
        doc = _base()
        change(doc)
        path = _write(tmp_path, doc, "bad_robot.json")
        with pytest.raises(ValueError) as err:  # RobotFileError is a ValueError
            load_robot(path)
        assert type(err.value) is RobotFileError and str(err.value) == f"{path}: {expected}"


@pytest.mark.parametrize("text, what", [
    ('{\n"robot_type": "DQ_SerialManipulatorDH",\n"angle_mode": "rad"\n"theta": [0]\n}', "not JSON: line 4, column 1"),
    ("", "not JSON: line 1, column 1"),
    ("[1, 2, 3]", "the top level is a list, expected a JSON object"),
    ('{"theta": [0], "theta": [1]}', "key 'theta' appears twice"),
])
def test_not_a_robot_json_file(tmp_path, text, what):
    path = _write(tmp_path, text, "garbled.json")
    with pytest.raises(RobotFileError, match=r"garbled\.json: ") as err:
        load_robot(path)
    assert what in str(err.value)


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(RobotFileError, match=r"^robots/nowhere\.json: no such file$"):
        load_robot("robots/nowhere.json")
    with pytest.raises(RobotFileError, match="cannot read"):
        load_robot(tmp_path)
    (tmp_path / "latin1.json").write_bytes(b'{"robot_type": "caf\xe9"}')
    with pytest.raises(RobotFileError, match=r"latin1\.json: not UTF-8 text"):
        load_robot(tmp_path / "latin1.json")


def test_model_is_frozen_and_read_only(tmp_path):
    m = load_robot(_write(tmp_path, _base()))
    with pytest.raises(AttributeError):
        m.name = "other"
    for arr in (m.parameters, m.q_min, m.q_max, m.qd_min, m.qd_max, m.reference_frame, m.effector):
        assert not arr.flags.writeable
