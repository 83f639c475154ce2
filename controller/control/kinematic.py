"""The paper's "existing" controller: the task QP on a fixed estimated model â."""

from __future__ import annotations

import numpy as np

from controller.control.constraints import default_constraints
from controller.control.scenario import Scenario
from controller.control.task import TaskController
from controller.kinematics.model import evaluate_model

__all__ = ["KinematicController"]


class KinematicController:
    """The paper's "existing" controller: the task QP on a fixed estimated model â."""

    mode = "kinematic"

    def __init__(self, platform, a_hat, scenario: Scenario, constraints=None):
        self.platform = platform
        self.a_hat = np.asarray(a_hat, dtype=np.float64).copy()
        self.scenario = scenario
        self.task = TaskController(platform, constraints or default_constraints(platform))

    def step(self, t: float, q: np.ndarray, measurement=None):
        model = evaluate_model(self.platform, q, self.a_hat)
        res = self.task.step(model, self.scenario.target(t, model))
        return res, model
