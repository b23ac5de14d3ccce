"""PNMPC on robots from URDFs (issue 14): the worked example's two Pandas track a waypoint spline
and settle; a lone 6-DoF UR5 (no null space) and a lone Panda (no second end effector) run too.

Short runs with the deadline off (a loaded machine would otherwise fall back by chance).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from conftest import CONFIG, write_yaml
from plant_sim.plant import load_plant_settings
from plant_sim.scenario.closed_loop import run_scenario
from pnmpc_core.controller import load_controller_settings
from pnmpc_core.model import RobotModel, initial_task_pose
from pnmpc_core.reference import ReferenceSettings, SplineParameters, Waypoint

EXAMPLES = CONFIG / "examples"
#: A faster version of the example's spline: three waypoints in 1 s, then 0.5 s to settle.
WAYPOINTS = (
    Waypoint(0.3, (0.02, 0.015, 0.0), (0.0, 0.0, 0.05)),
    Waypoint(0.6, (0.04, -0.01, 0.015), (0.0, 0.0, 0.1)),
    Waypoint(1.0, (0.0, 0.0, 0.0)),
)


def _run(model: RobotModel, arm: str, duration_s: float):
    ctl = load_controller_settings(EXAMPLES / "panda2_controller.yaml")
    ref = ReferenceSettings(kind="spline", arm=arm, spline=SplineParameters(WAYPOINTS, orientation="slerp"))
    ctl = dataclasses.replace(ctl, deadline_s=0.0, reference=ref)
    plant = load_plant_settings(EXAMPLES / "panda2_plant.yaml")
    return run_scenario(model, plant, ctl, controller="pnmpc", duration_s=duration_s)


def _orientation_error(model: RobotModel, result, arm: int) -> np.ndarray:
    """|log(R R_r^T)| of the tracked end effector at every sample, rad."""
    from pnmpc_core.reference import make_reference

    ctl = ReferenceSettings(kind="spline", arm=model.layout.arm_names[arm], spline=SplineParameters(WAYPOINTS, "slerp"))
    ref = make_reference(ctl, model.layout, initial_task_pose(model))
    a = result.arrays
    mu_r, _, _ = ref.sample(a["t"])
    rot = slice(model.layout.arm_task[arm].start + 3, model.layout.arm_task[arm].stop)
    ws = model.create_workspace()
    out = []
    for q, r in zip(a["q"], mu_r[:, rot], strict=True):
        pin.framesForwardKinematics(model.pin_model, ws.data, q)
        R = ws.data.oMf[model.ee_frames[arm]].rotation
        out.append(np.linalg.norm(pin.log3(R @ pin.exp3(r).T)))
    return np.array(out)


def test_pnmpc_on_two_pandas_tracks_a_waypoint_spline_and_settles() -> None:
    """Measured: max position error 1.8e-6 m while moving, 4.5e-10 m from 1.3 s on (settled);
    orientation 1.2e-5 rad; the right arm moves 1e-9 m; no fallback, no saturation. Asserted with
    a margin of 20-50x on each: 1e-4 m, 1e-8 m, 5e-4 rad, 1e-6 m (losing the track costs orders
    of magnitude more)."""
    model = RobotModel.from_yaml(EXAMPLES / "panda2_robot.yaml")
    result = _run(model, "left", 1.5)
    a = result.arrays
    err = np.linalg.norm(a["ee_position"] - a["ee_reference"], axis=1)
    moved = np.linalg.norm(a["ee_reference"] - a["ee_reference"][0], axis=1).max()
    assert moved > 0.04  # the reference really goes somewhere
    assert err.max() <= 1e-4, err.max()
    assert err[a["t"] >= 1.3].max() <= 1e-8, err[a["t"] >= 1.3].max()
    assert _orientation_error(model, result, 0).max() <= 5e-4
    assert not a["fallback"].any()
    assert not a["saturated"].any()
    # The right arm, holding the box, keeps its pose while the left one moves.
    right = np.linalg.norm(a["ee_position_all"][:, 1] - a["ee_position_all"][0, 1], axis=1)
    assert right.max() <= 1e-6


@pytest.mark.parametrize(
    ("label", "urdf", "ee_link", "root", "q0"),
    [
        (
            "ur5 (6 DoF, no null space)",
            "ur_description/urdf/ur5_robot.urdf",
            "tool0",
            "base_link",
            [0.0, -1.0, 1.5, -0.5, 1.2, 0.3],
        ),
        (
            "one panda",
            "panda_description/urdf/panda.urdf",
            "panda_hand_tcp",
            "",
            [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785],
        ),
    ],
)
def test_pnmpc_runs_on_a_single_urdf_arm(tmp_path, label: str, urdf: str, ee_link: str, root: str, q0: list) -> None:
    data = yaml.safe_load((EXAMPLES / "panda2_robot.yaml").read_text())
    del data["payload"]
    data["arms"] = [
        {
            "name": "arm",
            "mount": {"xyz_m": [0.0, 0.0, 0.15]},
            "urdf": {"file": f"package://example-robot-data/robots/{urdf}", "ee_link": ee_link, "root_link": root},
            "initial_q_rad": q0,
        }
    ]
    model = RobotModel.from_yaml(write_yaml(tmp_path / "robot.yaml", data))
    assert len(model.ee_frames) == 1
    result = _run(model, "arm", 0.4)
    a = result.arrays
    err = np.linalg.norm(a["ee_position"] - a["ee_reference"], axis=1)
    assert err.max() <= 1e-3, (label, err.max())
    assert not a["fallback"].any(), label
    assert model.has_null_space == (model.layout.n_v > 12), label


@pytest.mark.dds
def test_start_record_and_plot_run_a_two_panda_robot_over_dds(tmp_path, procs) -> None:
    """The five nodes on the worked example's configs, its arms renamed port and starboard (a
    params file naming them): run, recorded with both arms' topics, plotted from the bag."""
    import json
    import shutil
    import sys

    from conftest import domain

    pnmpc = shutil.which("pnmpc") or str(Path(sys.executable).with_name("pnmpc"))
    robot = yaml.safe_load((EXAMPLES / "panda2_robot.yaml").read_text())
    robot["arms"][0]["name"], robot["arms"][1]["name"] = "port", "starboard"
    robot["payload"]["attached_to"] = "starboard_ee"
    ctl = yaml.safe_load((EXAMPLES / "panda2_controller.yaml").read_text())
    ctl["reference"]["arm"] = "port"
    params = yaml.safe_load((CONFIG / "suite.yaml").read_text())
    common = params["/**"]["ros__parameters"]
    common["robot_config"] = str(write_yaml(tmp_path / "robot.yaml", robot))
    common["plant_config"] = str(EXAMPLES / "panda2_plant.yaml")
    common["controller_config"] = str(write_yaml(tmp_path / "controller.yaml", ctl))
    params_file = write_yaml(tmp_path / "suite.yaml", params)
    out, bag, plot = tmp_path / "run", tmp_path / "bag", tmp_path / "plot"
    cmd = [pnmpc, "start", "--duration", "0.2", "--quiet", "--domain-id", str(domain(18)), "--localhost-only"]
    run = procs.run([*cmd, "--params-file", str(params_file), "--out", str(out), "--record", str(bag)], timeout=200)
    assert run.returncode == 0, run.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["samples"] >= 100
    assert metrics["tracked_arm"] == "port"
    with np.load(out / "trajectory.npz") as z:
        assert z["q"].shape[1] == 7 + 14  # two 7-DoF Pandas
        assert np.linalg.norm(z["ee_position"] - z["ee_reference"], axis=1).max() < 1e-4
    recorded = (bag / "metadata.yaml").read_text()
    assert "/port/ee_pose" in recorded
    assert "/starboard/ee_pose" in recorded
    assert "/left/ee_pose" not in recorded
    res = procs.run(
        [pnmpc, "plot", str(bag), "--out", str(plot), "--config", str(tmp_path / "robot.yaml")], timeout=120
    )
    assert res.returncode == 0, res.stderr
    assert (plot / "tracking.png").is_file()
    assert json.loads((plot / "metrics.json").read_text())["tracked_arm"] == "port"  # the robot's first arm


def test_compare_and_simulate_commands_run_a_lone_ur5(tmp_path) -> None:
    """`pnmpc compare` (and so `simulate`'s code path) on one 6-DoF arm: no null space, one end effector."""
    import json
    import subprocess
    import sys

    data = yaml.safe_load((EXAMPLES / "panda2_robot.yaml").read_text())
    del data["payload"]
    data["arms"] = [
        {
            "name": "ur5",
            "mount": {"xyz_m": [0.0, 0.0, 0.15]},
            "urdf": {
                "file": "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf",
                "ee_link": "tool0",
                "root_link": "base_link",
            },
            "initial_q_rad": [0.0, -1.0, 1.5, -0.5, 1.2, 0.3],
        }
    ]
    ctl = yaml.safe_load((EXAMPLES / "panda2_controller.yaml").read_text())
    ctl["reference"] = {"kind": "line", "arm": "ur5", "line": {"offset_m": [0.01, 0.0, 0.0], "duration_s": 0.1}}
    out = tmp_path / "cmp"
    cmd = [sys.executable, "-m", "pnmpc_ros.cli", "compare", "--variants", "pnmpc", "passivity", "--duration", "0.2"]
    cmd += ["--config", str(write_yaml(tmp_path / "robot.yaml", data)), "--out", str(out), "--deadline", "0"]
    cmd += ["--plant-config", str(EXAMPLES / "panda2_plant.yaml")]
    cmd += ["--controller-config", str(write_yaml(tmp_path / "controller.yaml", ctl))]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    setup = json.loads((out / "comparison.json").read_text())["setup"]
    assert setup.startswith("Scenario: line reference (ur5 arm), 0.2 s")
    with np.load(out / "pnmpc" / "trajectory.npz") as z:
        assert z["q"].shape[1] == 7 + 6
        assert np.linalg.norm(z["ee_position"] - z["ee_reference"], axis=1).max() < 1e-3
    assert (out / "pnmpc" / "tracking.png").stat().st_size > 10_000


def robots_table() -> str:
    """docs/robots.md's table, rendered from the committed `pnmpc compare` outputs beside it."""
    import json

    docs = Path(__file__).resolve().parents[1] / "docs" / "robots"
    lines = []
    for robot, name in (
        ("two Pandas", "panda2_comparison.json"),
        ("the paper's robot", "paper_spline_comparison.json"),
    ):
        metrics = json.loads((docs / name).read_text())["metrics"]
        for key, label in (("pnmpc", "PNMPC"), ("passivity", "F_s alone")):
            m = metrics[key]
            binds = m["passivity_binding_samples"] if key == "pnmpc" else "-"
            lines.append(
                f"| {robot} | {label} | {1e3 * m['rms_position_error_m']:.2e} | {1e3 * m['max_position_error_m']:.2e} "
                f"| {binds} | {m['peak_joint_rate_rad_s']:.2f} | {m['peak_joint_torque_nm']:.2g} "
                f"| {m['peak_base_force_n']:.2g} / {m['peak_base_torque_nm']:.2g} |"
            )
    return "\n".join(lines) + "\n"


def test_robots_md_table_is_the_committed_comparisons_rendered() -> None:
    text = (Path(__file__).resolve().parents[1] / "docs" / "robots.md").read_text()
    assert robots_table() in text, "docs/robots.md: rerun the two pnmpc compare commands and robots_table()"
