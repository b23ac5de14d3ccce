"""Shared fixtures: the default robot and small variants, built from YAML in tmp_path."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from pnmpc_core.description import default_config_dir
from pnmpc_core.model import RobotModel

CONFIG = default_config_dir()


def ros_env(domain: int) -> dict[str, str]:
    """The environment for a DDS test process: its own domain, discovery on this machine only."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def wait_line(proc: subprocess.Popen[str], text: str, timeout: float) -> None:
    """Read ``proc``'s stdout until a line holds ``text``; fail with its stderr if it never does."""
    t0 = time.monotonic()
    assert proc.stdout is not None
    while time.monotonic() - t0 < timeout:
        line = proc.stdout.readline()
        if text in line:
            return
        if proc.poll() is not None:
            break
    raise AssertionError(f"never printed {text!r}; stderr: {proc.stderr.read() if proc.stderr else ''}")


@pytest.fixture(scope="session")
def robot_yaml() -> dict:
    return yaml.safe_load((CONFIG / "robot.yaml").read_text())


@pytest.fixture(scope="session")
def model() -> RobotModel:
    return RobotModel.from_yaml(CONFIG / "robot.yaml")


def write_yaml(path: Path, data: object) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def random_state(model: RobotModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random (q, v) away from the Euler singularity, arms anywhere."""
    q = pin.neutral(model.pin_model)
    q[0:3] = rng.normal(0.0, 0.5, 3)
    while True:
        quat = pin.Quaternion(*rng.normal(size=4)).normalized()
        if abs(quat.toRotationMatrix()[0, 1]) < 0.95:  # |sin a2| < 0.95
            break
    q[3:7] = quat.coeffs()
    q[7:] = rng.uniform(-np.pi, np.pi, model.layout.n_q - 7)
    v = rng.normal(0.0, 1.0, model.layout.n_v)
    return q, v


def variant(robot_yaml: dict, n_arms: int) -> dict:
    """The default robot with one or three arms (the third a shorter 5-DoF arm)."""
    data = yaml.safe_load(yaml.safe_dump(robot_yaml))
    left, right = data["arms"]
    if n_arms == 1:
        data["arms"] = [left]
        data["payload"]["attached_to"] = "base_link"
        data["payload"]["placement"] = {"xyz_m": [0.45, 0.0, 0.7]}
    elif n_arms == 3:
        third = yaml.safe_load(yaml.safe_dump(left))
        third["name"] = "aft"
        third["mount"] = {"xyz_m": [-0.2, 0.0, 0.15], "rpy_rad": [0.0, 0.0, 3.14159]}
        third["joints"] = third["joints"][:5]
        third["initial_q_rad"] = [0.1, 0.2, 0.3, -0.4, 0.5]
        data["arms"] = [left, right, third]
    else:
        raise ValueError(n_arms)
    return data
