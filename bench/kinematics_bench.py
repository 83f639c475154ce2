"""Kinematics of one 8-DoF branch: ours vs DQ Robotics (C++), side by side in one run."""

from __future__ import annotations

import numpy as np

from bench.timing import time_us
from controller.kinematics.chain import pose_from_xyz_rpy
from controller.kinematics.platform import make_platform

TARGET_US = 60.0


def run() -> dict:
    b = make_platform().r1
    rng = np.random.default_rng(0)
    q = rng.uniform(b.q_min, b.q_max)
    a = b.a_nominal.copy()
    ch = b.chain
    res = {
        "fkm_pose_jacobian": time_us(lambda: ch.evaluate(q, a, parameters=False)),
        "parameter_jacobian_44": time_us(lambda: ch.parameter_jacobian(q, a)),
        "fkm_pose_parameter_jacobian": time_us(lambda: ch.evaluate(q, a, parameters=True)),
    }
    try:
        from dqrobotics import DQ
        from dqrobotics.robot_modeling import DQ_SerialManipulatorDH

        dh = a[6:38].reshape(8, 4).T
        robot = DQ_SerialManipulatorDH(np.vstack([dh, ch.joint_types.astype(float)]))
        robot.set_reference_frame(DQ(pose_from_xyz_rpy(a[:6])))
        robot.set_effector(DQ(pose_from_xyz_rpy(a[-6:])))
        res["dqrobotics_fkm_pose_jacobian"] = time_us(lambda: (robot.fkm(q), robot.pose_jacobian(q)))
        res["ratio_ours_fkm_J_to_dqrobotics"] = round(
            res["fkm_pose_jacobian"]["median_us"] / res["dqrobotics_fkm_pose_jacobian"]["median_us"], 2
        )
    except ImportError:
        res["dqrobotics_fkm_pose_jacobian"] = "dqrobotics not installed (dev extra)"
    med = res["fkm_pose_parameter_jacobian"]["median_us"]
    res["target_fkm_pose_parameter_jacobian_us"] = TARGET_US
    res["meets_target"] = bool(med <= TARGET_US)
    return res
