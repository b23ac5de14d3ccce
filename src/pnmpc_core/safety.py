"""The safe command: mass-weighted rate damping within the actuator limits, for when no valid
command exists.

tau = -s k M(q) v, with s in (0, 1] the largest scale that keeps every component within its
limit. The power v^T tau = -s k v^T M v <= 0 (M is positive definite), and for the free-floating
robot (no gravity, no potential) the kinetic energy changes at exactly v^T tau: the law can only
take energy out. Scaling the whole vector, not clipping each component, keeps that sign.
Weighting by M makes the decay rate k the same on every axis, heavy base or light wrist, so that
over a sample held at its start the velocity shrinks by about (1 - s k Ts): monotone for
k Ts < 1 (a diagonal gain on a light link flips its velocity every sample and pumps energy in).
"""

from __future__ import annotations

import numpy as np

#: The decay rate k (1/s): a 20 ms time constant, k Ts = 0.1 at the 2 ms sample.
SAFE_DAMPING_RATE = 50.0


def safe_damping_torque(
    M: np.ndarray, v: np.ndarray, limits: np.ndarray, rate: float = SAFE_DAMPING_RATE
) -> np.ndarray:
    """The safe command at joint-space inertia M and velocity v (Pinocchio's order); zero where
    either is not finite."""
    if not (np.all(np.isfinite(M)) and np.all(np.isfinite(v))):
        return np.zeros_like(limits)
    tau = -rate * (M @ v)
    peak = float(np.max(np.abs(tau) / limits))
    return np.asarray(tau / peak if peak > 1.0 else tau)
