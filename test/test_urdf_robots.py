"""Robots from URDFs (issue 14): real Panda and UR5 arms from example-robot-data on the paper's
spacecraft. Pinocchio and MuJoCo read the one merged URDF and must agree; every config error
names the file and the element.
"""

from __future__ import annotations

import copy
import logging
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from conftest import CONFIG, random_state, write_yaml, zero_input_drift
from plant_sim.plant import ContactSettings, Plant, PlantSettings
from pnmpc_core.description import load_robot_description
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel, ee_positions
from pnmpc_core.task_space import task_dynamics
from pnmpc_core.urdf import build_urdf
from pnmpc_core.urdf_import import plant_urdf, resolve_uri

PANDA = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"
UR5 = "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
EXAMPLE = CONFIG / "examples" / "panda2_robot.yaml"
#: Four mounts on the spacecraft's top face, each turned to face outwards.
MOUNTS = [
    {"xyz_m": [0.1, 0.15, 0.15], "rpy_rad": [0.0, 0.0, 0.5]},
    {"xyz_m": [0.1, -0.15, 0.15], "rpy_rad": [0.0, 0.0, -0.5]},
    {"xyz_m": [-0.1, 0.15, 0.15], "rpy_rad": [0.0, 0.0, 2.6]},
    {"xyz_m": [-0.1, -0.15, 0.15], "rpy_rad": [0.0, 0.0, -2.6]},
]
PANDA_Q = [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785]
UR5_Q = [0.0, -1.0, 1.5, -0.5, 1.2, 0.3]


def _robot(n_arms: int, *, ur5: bool = False) -> dict:
    """The paper's spacecraft with n Panda arms (or one UR5), no payload."""
    data = yaml.safe_load(EXAMPLE.read_text())
    del data["payload"]
    arm = {"urdf": {"file": PANDA, "ee_link": "panda_hand_tcp"}, "initial_q_rad": PANDA_Q}
    if ur5:
        arm = {"urdf": {"file": UR5, "ee_link": "tool0", "root_link": "base_link"}, "initial_q_rad": UR5_Q}
    names = ["left", "right", "fore", "aft"]
    data["arms"] = [{"name": names[i], "mount": MOUNTS[i], **copy.deepcopy(arm)} for i in range(n_arms)]
    return data


def _model(tmp_path: Path, data: dict) -> RobotModel:
    return RobotModel.from_yaml(write_yaml(tmp_path / "robot.yaml", data))


def _plant(model: RobotModel) -> Plant:
    settings = PlantSettings(contact=ContactSettings(enabled=False))
    return Plant(model.description, settings, joint_order=model.layout.joint_names)


@pytest.mark.parametrize(
    ("label", "n_arms", "ur5", "n_v"),
    [("two pandas", 2, False, 20), ("one panda", 1, False, 13), ("four pandas", 4, False, 34), ("ur5", 1, True, 12)],
)
def test_pinocchio_and_mujoco_agree_on_forward_dynamics_of_urdf_robots(
    tmp_path, label: str, n_arms: int, ur5: bool, n_v: int
) -> None:
    model = _model(tmp_path, _robot(n_arms, ur5=ur5))
    assert model.layout.n_v == n_v, label
    assert model.layout.n_task == 6 + 6 * n_arms
    ws = model.create_workspace()
    plant = _plant(model)
    rng = np.random.default_rng(3 + n_arms)
    for _ in range(10):
        q, v = random_state(model, rng)
        tau = rng.uniform(-1.0, 1.0, model.layout.n_v) * model.torque_limits
        a_pin = pin.aba(model.pin_model, ws.data, q, v, tau)
        a_mj = plant.forward_acceleration(q, v, tau)
        assert np.linalg.norm(a_pin - a_mj) / np.linalg.norm(a_pin) <= 1e-8, label


BASE_URDF = """<?xml version="1.0"?>
<robot name="bus">
  <link name="bus">
    <inertial>
      <origin xyz="0.01 0 0"/><mass value="35"/><inertia ixx="1.2" iyy="1.1" izz="1.6" ixy="0.01" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <link name="panel">
    <inertial>
      <origin xyz="0 0.5 0"/><mass value="5"/><inertia ixx="0.4" iyy="0.01" izz="0.4" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="panel_hinge" type="revolute">
    <parent link="bus"/><child link="panel"/><origin xyz="0 0.3 0"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
</robot>
"""


def test_base_from_a_urdf_becomes_the_free_flyer_with_its_links_rigid(tmp_path) -> None:
    (tmp_path / "bus.urdf").write_text(BASE_URDF)
    data = _robot(2)
    data["spacecraft"] = {"urdf": {"file": "bus.urdf"}}  # relative to the robot YAML's folder
    model = _model(tmp_path, data)
    assert model.total_mass == pytest.approx(40.0 + 2 * _panda_mass(), rel=1e-12)
    assert model.layout.n_v == 20  # the panel's hinge is locked
    assert model.pin_model.existFrame("base_link")
    assert model.pin_model.existFrame("base_panel")
    ws, plant = model.create_workspace(), _plant(model)
    q, v = random_state(model, np.random.default_rng(9))
    tau = np.random.default_rng(9).uniform(-1, 1, model.layout.n_v) * model.torque_limits
    a_pin = pin.aba(model.pin_model, ws.data, q, v, tau)
    assert np.linalg.norm(a_pin - plant.forward_acceleration(q, v, tau)) / np.linalg.norm(a_pin) <= 1e-8


def _panda_mass() -> float:
    return float(
        pin.computeTotalMass(pin.buildModelFromUrdf(str(resolve_uri(PANDA, Path.cwd())), pin.JointModelFreeFlyer()))
    )


def test_panda_arm_keeps_the_urdfs_masses_names_and_effort_limits(tmp_path) -> None:
    model = _model(tmp_path, _robot(2))
    # The whole Panda from panda_link0 down, fingers included (locked), on each side.
    assert model.total_mass == pytest.approx(40.0 + 2 * _panda_mass(), rel=1e-12)
    assert model.layout.joint_names[:7] == tuple(f"left_panda_joint{k}" for k in range(1, 8))
    np.testing.assert_array_equal(model.torque_limits[6:13], [87, 87, 87, 87, 12, 12, 12])
    assert model.pin_model.existFrame("right_panda_hand_tcp")
    assert model.pin_model.existFrame("left_ee")


def test_torque_limits_from_the_urdf_can_be_overridden_by_joint_name(tmp_path) -> None:
    data = _robot(1)
    data["arms"][0]["urdf"]["torque_limits_nm"] = {"panda_joint5": 5.0}
    model = _model(tmp_path, data)
    np.testing.assert_array_equal(model.torque_limits[6:], [87, 87, 87, 87, 5, 12, 12])


def test_initial_configuration_solved_by_ik_puts_the_end_effector_at_the_pose() -> None:
    model = RobotModel.from_yaml(EXAMPLE)
    q, _ = model.initial_state()
    ws = model.create_workspace()
    poses = [a.initial_ee_pose for a in model.description.arms]
    np.testing.assert_allclose(ee_positions(model, ws, q), [p.xyz_m for p in poses], atol=1e-9)
    for fid, p in zip(model.ee_frames, poses, strict=True):
        np.testing.assert_allclose(ws.data.oMf[fid].rotation, pin.rpy.rpyToMatrix(np.array(p.rpy_rad)), atol=1e-9)
    for arm, sl in zip(model.description.arms, model.layout.arm_q, strict=True):
        for x, (lo, hi) in zip(q[sl], arm.position_limits(), strict=True):
            assert lo <= x <= hi


def test_unreachable_ik_pose_is_an_error_naming_the_arm(tmp_path) -> None:
    data = yaml.safe_load(EXAMPLE.read_text())
    data["arms"][1]["initial_ee_pose"]["xyz_m"] = [3.0, 0.0, 0.5]
    path = write_yaml(tmp_path / "robot.yaml", data)
    with pytest.raises(PnmpcError, match=re.escape(f"{path}: arms[1].initial_ee_pose (arm 'right'): no joint config")):
        RobotModel.from_yaml(path)


def test_six_dof_arm_alone_has_no_null_space(tmp_path) -> None:
    model = _model(tmp_path, _robot(1, ur5=True))
    assert not model.has_null_space
    q, v = random_state(model, np.random.default_rng(0))
    td = task_dynamics(model, model.create_workspace(), q, v)
    assert td.J.shape == (12, 12)
    assert not np.any(td.N)
    seven = _model(tmp_path, _robot(1))
    assert seven.has_null_space
    assert (
        np.linalg.norm(task_dynamics(seven, seven.create_workspace(), *random_state(seven, np.random.default_rng(0))).N)
        > 0.1
    )


def test_zero_input_conserves_momentum_and_energy_of_two_pandas_for_ten_seconds() -> None:
    model = RobotModel.from_yaml(EXAMPLE)
    plant = _plant(model)
    traj, worst = zero_input_drift(model, plant)
    q0, _ = model.initial_state()
    assert traj.t[-1] == pytest.approx(10.0)
    assert max(worst) <= 1e-6, worst
    assert np.linalg.norm(traj.q[-1][7:] - q0[7:]) > 0.5  # the arms really moved


def test_plant_leaves_out_dae_meshes_with_a_warning_naming_them(caplog) -> None:
    model = RobotModel.from_yaml(EXAMPLE)
    text, skipped = plant_urdf(model.urdf)
    assert skipped
    assert all(s.endswith(".dae") for s in skipped)
    assert ".dae" not in text
    assert ".stl" in text  # the collision meshes MuJoCo can load stay
    with caplog.at_level(logging.WARNING, logger="plant_sim"):
        _plant(model)
    assert "MuJoCo cannot load" in caplog.text
    assert "link0.dae" in caplog.text


def test_paper_robot_urdf_is_byte_for_byte_the_one_before_urdf_arms() -> None:
    """The old way is untouched: the paper robot's URDF is the file main generated before issue 14
    (and the plant gets it unchanged), so its trajectories are bitwise those of before."""
    desc = load_robot_description(CONFIG / "robot.yaml")
    text = build_urdf(desc)
    assert text == (Path(__file__).parent / "data" / "paper_robot_before_issue14.urdf").read_text()
    assert plant_urdf(text) == (text, [])


# ---- every config error names the file and the element ---------------------------------------


def _expect(tmp_path: Path, data: dict, *patterns: str) -> None:
    path = write_yaml(tmp_path / "robot.yaml", data)
    with pytest.raises(PnmpcError) as info:
        load_robot_description(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    for p in patterns:
        assert p in msg, msg


def _bad_urdf(tmp_path: Path, edit) -> str:
    src = resolve_uri(PANDA, Path.cwd()).read_text()
    out = tmp_path / "panda_bad.urdf"
    out.write_text(edit(src))
    return str(out)


def test_missing_end_effector_link_names_the_urdf_file(tmp_path) -> None:
    data = _robot(1)
    data["arms"][0]["urdf"]["ee_link"] = "panda_link9"
    _expect(tmp_path, data, "arms[0].urdf.ee_link", "panda.urdf: no link 'panda_link9'")


def test_missing_root_link_names_the_urdf_file(tmp_path) -> None:
    data = _robot(1)
    data["arms"][0]["urdf"]["root_link"] = "panda_base"
    _expect(tmp_path, data, "arms[0].urdf.root_link", "panda.urdf: no link 'panda_base'")


def test_arm_without_a_path_from_mount_to_end_effector_is_refused(tmp_path) -> None:
    data = _robot(1)
    data["arms"][0]["urdf"]["ee_link"] = "panda_leftfinger"
    data["arms"][0]["urdf"]["root_link"] = "panda_rightfinger"
    _expect(
        tmp_path,
        data,
        "arms[0].urdf.ee_link",
        "no path from root_link 'panda_rightfinger' to ee_link 'panda_leftfinger'",
    )


def test_inertia_that_is_not_positive_definite_names_the_link(tmp_path) -> None:
    data = _robot(1)
    data["arms"][0]["urdf"]["file"] = _bad_urdf(tmp_path, lambda s: s.replace('ixx="0.70337"', 'ixx="-0.70337"', 1))
    _expect(tmp_path, data, "panda_bad.urdf: link 'panda_link1': <inertial>: <inertia> is not positive definite")


def test_unsupported_joint_type_on_the_path_is_refused(tmp_path) -> None:
    data = _robot(1)
    bad = _bad_urdf(
        tmp_path,
        lambda s: s.replace('<joint name="panda_joint3" type="revolute">', '<joint name="panda_joint3" type="planar">'),
    )
    data["arms"][0]["urdf"]["file"] = bad
    _expect(tmp_path, data, "panda_bad.urdf: joint 'panda_joint3'", "unsupported joint type 'planar'")


def test_missing_urdf_file_and_package_are_named(tmp_path) -> None:
    data = _robot(1)
    data["arms"][0]["urdf"]["file"] = "no_such_arm.urdf"
    _expect(tmp_path, data, "arms[0].urdf.file", "no_such_arm.urdf: no such file")
    data["arms"][0]["urdf"]["file"] = "package://no_such_package/arm.urdf"
    _expect(tmp_path, data, "arms[0].urdf.file", "package 'no_such_package' not found")


def test_torque_override_of_an_unknown_joint_is_refused(tmp_path) -> None:
    data = _robot(1)
    data["arms"][0]["urdf"]["torque_limits_nm"] = {"panda_joint9": 5.0}
    _expect(tmp_path, data, "arms[0].urdf.torque_limits_nm.panda_joint9", "no joint 'panda_joint9'")


def test_arm_with_both_prisms_and_a_urdf_is_refused(tmp_path) -> None:
    data = _robot(1)
    data["arms"][0]["joints"] = yaml.safe_load((CONFIG / "robot.yaml").read_text())["arms"][0]["joints"]
    _expect(tmp_path, data, "arms[0].joints: give joints (the paper's prisms) or urdf, not both")


def test_mesh_that_cannot_be_found_is_left_out_with_a_warning(tmp_path, caplog) -> None:
    data = _robot(1)
    data["arms"][0]["urdf"]["file"] = _bad_urdf(
        tmp_path, lambda s: s.replace("meshes/collision/link3.stl", "meshes/collision/no_such_link3.stl")
    )
    with caplog.at_level(logging.WARNING, logger="pnmpc_core"):
        model = _model(tmp_path, data)
    assert "no_such_link3.stl" in caplog.text
    assert "no_such_link3" not in model.urdf
    assert model.layout.n_v == 13  # the link and its dynamics are still there
