"""The paper's scenario offline: the MuJoCo plant in closed loop with a controller, no DDS.

This composes plant_sim (the truth) and pnmpc_core (the control computer: process model,
bias, PNMPC); the ROS nodes compose the same pieces over topics.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pnmpc_core.control_computer import ControlComputer
from pnmpc_core.controller import ControllerSettings, Diagnostics, PnmpcController, is_variant
from pnmpc_core.model import RobotModel, initial_task_pose, task_kinematics
from pnmpc_core.reference import Reference, make_reference

from ..errors import PlantError
from ..plant import Measurement, Plant, PlantSettings
from ..runner import random_initial_velocity, run, zero_controller
from .metrics import scenario_metrics

CONTROLLERS = ("pnmpc", "pnmpc1", "nmpc", "passivity", "zero")


@dataclass
class ScenarioResult:
    arrays: dict[str, np.ndarray]
    metrics: dict[str, Any]
    wall_time_s: float


def run_scenario(
    model: RobotModel,
    plant_settings: PlantSettings,
    controller_settings: ControllerSettings,
    *,
    controller: str,
    duration_s: float,
    initial_velocity_seed: int | None = None,
    on_progress: Callable[[float], None] | None = None,
) -> ScenarioResult:
    """Run one closed-loop scenario; arrays and metrics as ``pnmpc simulate`` writes them."""
    plant = Plant(model.description, plant_settings, joint_order=model.layout.joint_names)
    q0, v0 = model.initial_state()
    if initial_velocity_seed is not None:
        v0 = random_initial_velocity(model.layout.n_v, initial_velocity_seed)
    plant.reset(q0, v0)
    mu_hold = initial_task_pose(model)
    reference = make_reference(controller_settings.reference, model.layout, mu_hold)
    diags: list[Diagnostics] = []
    extra: dict[str, list[np.ndarray]] = {"F": [], "F_s": [], "bias": []}
    Ts = controller_settings.sample_time_s
    if controller == "zero":
        control = zero_controller(model.layout.n_v)
    else:
        if not is_variant(controller):
            raise PlantError(f"controller {controller!r}: must be one of {list(CONTROLLERS)}")
        settings = dataclasses.replace(controller_settings, variant=controller)
        ctl = PnmpcController(model, settings, reference)
        computer = ControlComputer(model, ctl)

        def control(t: float, meas: Measurement) -> np.ndarray:
            tau = computer(t, meas.q(), meas.v())
            out = ctl.last
            assert out is not None
            diags.append(out.diagnostics)
            extra["F"].append(out.F)
            extra["F_s"].append(out.F_s)
            extra["bias"].append(computer.last_bias.copy())
            return tau

    wall0 = time.perf_counter()
    traj = run(plant, control, duration_s=duration_s, control_period_s=Ts, on_progress=on_progress)
    wall = time.perf_counter() - wall0
    arrays = traj.arrays()
    add_tracking_arrays(model, controller_settings, reference, arrays)
    if diags:
        for name in ("V", "supply_rate", "passivity_margin", "passivity_scale", "solve_time_s", "step_time_s"):
            arrays[name] = np.array([getattr(d, name) for d in diags])
        arrays["fallback"] = np.array([d.fallback for d in diags])
        arrays["saturated"] = np.array([d.saturated for d in diags])
        arrays["iterations"] = np.array([d.iterations for d in diags])
        arrays["constraint_imposed"] = np.array([d.constraint_imposed for d in diags])
        for key, vals in extra.items():
            arrays[key] = np.asarray(vals)
    metrics = scenario_metrics(arrays, controller=controller)
    metrics["wall_time_s"] = wall
    metrics["realtime_factor"] = float(arrays["t"][-1] / wall) if wall > 0 else None
    metrics["tracked_arm"] = controller_settings.reference.arm
    return ScenarioResult(arrays=arrays, metrics=metrics, wall_time_s=wall)


def add_tracking_arrays(
    model: RobotModel, controller_settings: ControllerSettings, reference: Reference, arrays: dict[str, np.ndarray]
) -> None:
    """The tracked end effector's position and velocity, and their references, into ``arrays``."""
    arm = controller_settings.reference.arm
    a_idx = model.layout.arm_index(arm)
    mu_r, mud_r, _ = reference.sample(arrays["t"])
    pos = model.layout.ee_position_slice(a_idx)
    arrays["ee_position_all"] = arrays.pop("ee_position")
    arrays["ee_position"] = arrays["ee_position_all"][:, a_idx, :]
    arrays["ee_reference"] = mu_r[:, pos]
    arrays["ee_velocity_reference"] = mud_r[:, pos]
    ws = model.create_workspace()
    ee_vel = np.empty_like(arrays["ee_position"])
    for k, (q, v) in enumerate(zip(arrays["q"], arrays["v"], strict=True)):
        task_kinematics(model, ws, q, v)
        ee_vel[k] = ws.mudot[pos]
    arrays["ee_velocity"] = ee_vel
