"""The safe command: rate damping within the actuator limits, for when no valid command exists.

tau = clip(-c v, -limits, limits), per axis: base force against the base's linear velocity, base
torque against its angular velocity (both in the base frame, as Pinocchio's free-flyer v), and
each joint's torque against its rate. Each component opposes its own velocity, so the power
v^T tau <= 0; for the free-floating robot (no gravity, no potential) the kinetic energy changes
at exactly v^T tau, so this law can only take energy out. It needs no model, no reference and
no solver: nothing that could have failed in the controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .settings import SettingsValueError


@dataclass(frozen=True)
class SafeDampingSettings:
    """Damping gains of the safe command (SI: N s/m, N m s/rad, N m s/rad)."""

    base_force: float = 200.0
    base_torque: float = 200.0
    joint: float = 20.0

    def __post_init__(self) -> None:
        for name in ("base_force", "base_torque", "joint"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0.0 <= value <= 1e6):
                raise SettingsValueError(name, f"must be a finite damping gain in [0, 1e6], got {value}")


def safe_damping_torque(v: np.ndarray, limits: np.ndarray, gains: SafeDampingSettings) -> np.ndarray:
    """The safe command for velocity v (Pinocchio's order: base linear, base angular, joints);
    zero where v is not finite."""
    v = np.where(np.isfinite(v), v, 0.0)
    c = np.empty_like(v)
    c[0:3], c[3:6], c[6:] = gains.base_force, gains.base_torque, gains.joint
    return np.asarray(np.clip(-c * v, -limits, limits))
