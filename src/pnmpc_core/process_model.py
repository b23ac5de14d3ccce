"""The process model of the paper's Fig. 2B: the nominal model driven by the same input.

The paper runs the model beside the plant and takes the bias d = y - y_m (eq 12). A
free-floating robot is not asymptotically stable, so a model integrated open loop drifts
without bound from any initial mismatch; ours is re-anchored to the measured state each
sample (deviation D13). Then y_m(k) is the one-sample prediction of y(k) from y(k-1) and the
input applied over the sample, and d(k) is the model's error per sample: its velocity part
over Ts is the acceleration bias that the controller adds to every prediction (eq 22c).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .errors import PnmpcError
from .model import RobotModel, Workspace, task_error, task_kinematics


class ProcessModel:
    """Nominal joint-space dynamics, RK4 over one control sample."""

    def __init__(self, model: RobotModel, sample_time_s: float, substeps: int = 4) -> None:
        if substeps < 1:
            raise PnmpcError(f"substeps must be >= 1, got {substeps}")
        self.model = model
        self.ws = model.create_workspace()
        self.Ts = sample_time_s
        self.substeps = substeps

    def predict(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) one sample ahead under tau held constant (clipped as the actuators clip it)."""
        m, d = self.model.pin_model, self.ws.data
        lim = self.model.torque_limits
        tau = np.clip(tau, -lim, lim)
        h = self.Ts / self.substeps

        def f(qq: np.ndarray, vv: np.ndarray) -> np.ndarray:
            return pin.aba(m, d, qq, vv, tau).copy()

        for _ in range(self.substeps):
            k1v, k1a = v, f(q, v)
            q2, v2 = pin.integrate(m, q, 0.5 * h * k1v), v + 0.5 * h * k1a
            k2v, k2a = v2, f(q2, v2)
            q3, v3 = pin.integrate(m, q, 0.5 * h * k2v), v + 0.5 * h * k2a
            k3v, k3a = v3, f(q3, v3)
            q4, v4 = pin.integrate(m, q, h * k3v), v + h * k3a
            k4v, k4a = v4, f(q4, v4)
            q = pin.integrate(m, q, h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v))
            v = v + h / 6.0 * (k1a + 2 * k2a + 2 * k3a + k4a)
        return q, v

    def output(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """y = [mu; mudot] (eq 9a)."""
        return output(self.model, self.ws, q, v)


def output(model: RobotModel, ws: Workspace, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """y = [mu; mudot] (eq 9a) at (q, v), in ``ws``: what y_m predicts, and what d compares it with."""
    task_kinematics(model, ws, q, v, jdot=False)
    return np.concatenate([ws.mu, ws.mudot])


def bias(model: RobotModel, y: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """d = y - y_m (eq 12), with the pose part on SO(3) where mu holds orientations."""
    n = model.layout.n_task
    return np.concatenate([task_error(model.layout, y[:n], y_m[:n]), y[n:] - y_m[n:]])
