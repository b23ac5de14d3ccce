"""Offline closed-loop runs: the plant at its fixed step, a controller at its sample time.

The controller is any callable ``(t, measurement) -> tau`` (Pinocchio's tau order),
sampled every ``control_period_s`` and held in between (zero-order hold), as a flight
computer would. No DDS here: the ROS nodes drive the same plant over topics.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .errors import PlantError
from .plant import Measurement, Plant

Controller = Callable[[float, Measurement], np.ndarray]


def zero_controller(n_tau: int) -> Controller:
    """The zero input: the robot coasts."""
    zero = np.zeros(n_tau)

    def control(_t: float, _meas: Measurement) -> np.ndarray:
        return zero

    return control


@dataclass
class Trajectory:
    """Everything recorded at each control sample, in Pinocchio's conventions."""

    t: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    v: list[np.ndarray] = field(default_factory=list)
    tau: list[np.ndarray] = field(default_factory=list)  # applied (after the actuator limits)
    tau_commanded: list[np.ndarray] = field(default_factory=list)
    contact_force: list[np.ndarray] = field(default_factory=list)
    ee_position: list[np.ndarray] = field(default_factory=list)  # n_arms x 3, world

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(getattr(self, k)) for k in self.__dataclass_fields__}


def random_initial_velocity(n_v: int, seed: int) -> np.ndarray:
    """A seeded random nu: 0.02 m/s and 0.02 rad/s on the base axes, 0.2 rad/s per joint."""
    rng = np.random.default_rng(seed)
    scale = np.r_[np.full(3, 0.02), np.full(3, 0.02), np.full(n_v - 6, 0.2)]
    return rng.normal(0.0, 1.0, n_v) * scale


def run(
    plant: Plant,
    controller: Controller,
    *,
    duration_s: float,
    control_period_s: float,
    on_progress: Callable[[float], None] | None = None,
) -> Trajectory:
    """Run from the plant's current state for ``duration_s``; one record per control sample."""
    if not duration_s > 0:
        raise PlantError(f"duration must be positive, got {duration_s}")
    ratio = control_period_s / plant.timestep
    n_sub = round(ratio)
    if n_sub < 1 or abs(ratio - n_sub) > 1e-9 * max(ratio, 1.0):
        raise PlantError(
            f"control period {control_period_s} s is not a whole multiple of the plant step {plant.timestep} s"
        )
    n_samples = round(duration_s / control_period_s)
    traj = Trajectory()
    t0 = plant.t
    report_every = max(1, n_samples // 200)
    for k in range(n_samples + 1):
        meas = plant.measure()
        tau_cmd = np.asarray(controller(meas.t, meas), dtype=float)
        if not np.all(np.isfinite(tau_cmd)):
            raise PlantError(f"controller returned a non-finite command at t = {meas.t:.6f} s")
        applied = plant.set_command(tau_cmd).copy()
        q, v = plant.state()
        traj.t.append(meas.t - t0)
        traj.q.append(q)
        traj.v.append(v)
        traj.tau.append(applied)
        traj.tau_commanded.append(tau_cmd.copy())
        traj.contact_force.append(meas.contact_force)
        traj.ee_position.append(meas.ee_position)
        if k < n_samples:
            plant.step(n_sub)
        if on_progress is not None and (k % report_every == 0 or k == n_samples):
            on_progress(k / n_samples)
    return traj
