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

from plant_sim.plant import Measurement, Plant, PlantSettings
from plant_sim.runner import random_initial_velocity, run, zero_controller
from pnmpc_core.controller import ControllerSettings, Diagnostics, PnmpcController
from pnmpc_core.model import RobotModel, task_kinematics
from pnmpc_core.process_model import ControlComputer
from pnmpc_core.reference import make_reference

CONTROLLERS = ("pnmpc", "pnmpc1", "nmpc", "passivity", "zero")

#: Metrics are taken over t >= this (the paper's transient is the first ~0.5 s).
STEADY_FROM_S = 2.0
SETTLED_BELOW_M = 1e-3


@dataclass
class ScenarioResult:
    arrays: dict[str, np.ndarray]
    metrics: dict[str, Any]
    wall_time_s: float


def initial_task_pose(model: RobotModel) -> np.ndarray:
    q0, v0 = model.initial_state()
    ws = model.create_workspace()
    task_kinematics(model, ws, q0, v0)
    return ws.mu.copy()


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
    for k, (q, v) in enumerate(zip(arrays["q"], arrays["v"])):
        task_kinematics(model, ws, q, v)
        ee_vel[k] = ws.mudot[pos]
    arrays["ee_velocity"] = ee_vel
    if diags:
        for name in ("V", "supply_rate", "passivity_margin", "passivity_scale", "solve_time_s", "step_time_s"):
            arrays[name] = np.array([getattr(d, name) for d in diags])
        arrays["fallback"] = np.array([d.fallback for d in diags])
        arrays["saturated"] = np.array([d.saturated for d in diags])
        arrays["iterations"] = np.array([d.iterations for d in diags])
        arrays["constraint_imposed"] = np.array([d.constraint_imposed for d in diags])
        for k, vals in extra.items():
            arrays[k] = np.asarray(vals)
    metrics = scenario_metrics(arrays, controller=controller)
    metrics["wall_time_s"] = wall
    metrics["realtime_factor"] = float(arrays["t"][-1] / wall) if wall > 0 else None
    metrics["tracked_arm"] = arm
    return ScenarioResult(arrays=arrays, metrics=metrics, wall_time_s=wall)


def settling_time(t: np.ndarray, err: np.ndarray, threshold: float = SETTLED_BELOW_M) -> float | None:
    """The first time after which err stays below threshold (None if it never settles)."""
    above = np.nonzero(err >= threshold)[0]
    if len(above) == 0:
        return float(t[0])
    if above[-1] + 1 >= len(t):
        return None
    return float(t[above[-1] + 1])


def passivity_violations(arrays: dict[str, np.ndarray], rel: float = 1e-9) -> int:
    """Samples where the imposed constraint is violated beyond ``rel`` of its terms' size."""
    if "passivity_margin" not in arrays:
        return 0
    imposed = arrays["constraint_imposed"]
    bad = arrays["passivity_margin"] < -rel * arrays["passivity_scale"]
    return int(np.sum(bad & imposed))


def _stats_ms(x: np.ndarray) -> dict[str, float]:
    x = np.asarray(x) * 1e3
    return {"median": float(np.median(x)), "p99": float(np.percentile(x, 99)), "max": float(x.max())}


def scenario_metrics(arrays: dict[str, np.ndarray], *, controller: str) -> dict[str, Any]:
    t = arrays["t"]
    err = np.linalg.norm(arrays["ee_position"] - arrays["ee_reference"], axis=1)
    steady = t >= STEADY_FROM_S - 1e-9
    m: dict[str, Any] = {
        "controller": controller,
        "duration_s": float(t[-1]),
        "samples": int(len(t)),
        "rms_position_error_m": float(np.sqrt(np.mean(err[steady] ** 2))) if steady.any() else None,
        "max_position_error_m": float(err[steady].max()) if steady.any() else None,
        "initial_position_error_m": float(err[0]),
        "settling_time_s": settling_time(t, err),
        "passivity_violations": passivity_violations(arrays),
        "fallback_samples": int(np.sum(arrays["fallback"])) if "fallback" in arrays else 0,
        "saturated_samples": int(np.sum(arrays["saturated"])) if "saturated" in arrays else 0,
        "peak_joint_torque_nm": float(np.abs(arrays["tau"][:, 6:]).max()),
        "peak_base_force_n": float(np.abs(arrays["tau"][:, 0:3]).max()),
        "peak_base_torque_nm": float(np.abs(arrays["tau"][:, 3:6]).max()),
        "peak_contact_force_n": float(np.linalg.norm(arrays["contact_force"], axis=1).max()),
    }
    if "solve_time_s" in arrays:
        m["solve_time_ms"] = _stats_ms(arrays["solve_time_s"])
        m["step_time_ms"] = _stats_ms(arrays["step_time_s"])
    return m
