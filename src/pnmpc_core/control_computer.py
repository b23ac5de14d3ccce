"""The paper's ADACS/RCS computer, offline: the process model beside the plant, the bias d = y - y_m
(eq 12) formed from its one-sample prediction, and the controller fed with it. The node suite
splits the same pieces over the process-model and controller nodes."""

from __future__ import annotations

import numpy as np

from .controller import PnmpcController
from .model import RobotModel
from .process_model import ProcessModel


class ControlComputer:
    """The ADACS/RCS computer of the paper, offline: process model, bias and controller."""

    def __init__(self, model: RobotModel, controller: PnmpcController) -> None:
        self.model = model
        self.controller = controller
        self.process = ProcessModel(model, controller.Ts)
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.last_bias = np.zeros(2 * model.layout.n_task)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        y_m = None
        if self._prev is not None:
            q_m, v_m = self.process.predict(*self._prev)
            y_m = self.process.output(q_m, v_m)
        # The controller forms d = y - y_m from the task state it evaluates anyway (one
        # kinematics evaluation per sample fewer than forming y here).
        out = self.controller.step(t, q, v, y_m=y_m)
        if y_m is not None and self.controller.last_bias_sample is not None:
            self.last_bias = self.controller.last_bias_sample
        self._prev = (q.copy(), v.copy(), out.tau.copy())
        return out.tau
