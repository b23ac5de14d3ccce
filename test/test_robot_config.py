"""The robot description: loads, and every bad config is an error naming file and key."""

from __future__ import annotations

import copy
import re

import numpy as np
import pytest

from conftest import variant, write_yaml
from pnmpc_core.description import load_robot_description
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel, ee_positions


def test_default_robot_has_papers_masses_and_two_seven_dof_arms(model: RobotModel) -> None:
    d = model.description
    assert [a.name for a in d.arms] == ["left", "right"]
    assert [a.dof for a in d.arms] == [7, 7]
    assert [j.link.mass_kg for j in d.arms[0].joints] == [1, 1, 3, 5, 3, 1, 3]  # Table 1
    assert d.spacecraft.body.mass_kg == 40
    assert d.payload is not None
    assert d.payload.body.mass_kg == 10
    assert model.total_mass == pytest.approx(40 + 10 + 2 * 17)
    assert model.layout.n_task == 18
    assert model.layout.n_v == 20
    assert model.layout.n_q == 21


def test_initial_left_end_effector_is_at_the_papers_start_point(model: RobotModel) -> None:
    q, _ = model.initial_state()
    p = ee_positions(model, model.create_workspace(), q)
    np.testing.assert_allclose(p[0], [0.6, 0.3, 0.5], atol=1e-9)
    np.testing.assert_allclose(p[1], [0.6, -0.3, 0.5], atol=1e-9)


def test_urdf_names_each_end_effector_frame_after_its_arm(model: RobotModel) -> None:
    for name in ("left_ee", "right_ee"):
        assert f'<link name="{name}"' in model.urdf
        assert model.pin_model.existFrame(name)


@pytest.mark.parametrize(("n_arms", "n_task", "n_v"), [(1, 12, 13), (3, 24, 25)])
def test_one_and_three_arm_variants_size_the_task_from_the_config(
    tmp_path, robot_yaml, n_arms: int, n_task: int, n_v: int
) -> None:
    path = write_yaml(tmp_path / "robot.yaml", variant(robot_yaml, n_arms))
    m = RobotModel.from_yaml(path)
    q, _v = m.initial_state()
    ws = m.create_workspace()
    from pnmpc_core.task_space import task_dynamics

    td = task_dynamics(m, ws, q, np.ones(m.layout.n_v) * 0.1)
    assert td.J.shape == (n_task, n_v)
    assert td.Lambda.shape == (n_task, n_task)
    assert len(m.layout.arm_names) == n_arms
    for a in m.description.arms:
        assert m.pin_model.existFrame(f"{a.name}_ee")


def _expect_error(tmp_path, data, pattern: str) -> None:
    path = write_yaml(tmp_path / "robot.yaml", data)
    with pytest.raises(PnmpcError, match=re.escape(str(path)) + ".*" + pattern):
        load_robot_description(path)


def test_unknown_key_is_rejected_with_its_path(tmp_path, robot_yaml) -> None:
    data = copy.deepcopy(robot_yaml)
    data["arms"][0]["joints"][2]["lenght_m"] = 0.43
    _expect_error(tmp_path, data, re.escape("arms[0].joints[2].lenght_m: unknown key"))


def test_wrong_type_is_rejected_with_its_path(tmp_path, robot_yaml) -> None:
    data = copy.deepcopy(robot_yaml)
    data["spacecraft"]["body"]["mass_kg"] = "forty"
    _expect_error(tmp_path, data, re.escape("spacecraft.body.mass_kg: expected a number"))


def test_wrong_vector_length_is_rejected(tmp_path, robot_yaml) -> None:
    data = copy.deepcopy(robot_yaml)
    data["arms"][1]["mount"]["xyz_m"] = [0.0, -0.2]
    _expect_error(tmp_path, data, re.escape("arms[1].mount.xyz_m: expected 3 values, got 2"))


def test_missing_value_is_rejected_with_its_path(tmp_path, robot_yaml) -> None:
    data = copy.deepcopy(robot_yaml)
    del data["arms"][0]["joints"][3]["link"]["mass_kg"]
    _expect_error(tmp_path, data, re.escape("arms[0].joints[3].link.mass_kg: missing value"))


def test_inertia_that_is_not_positive_definite_is_rejected(tmp_path, robot_yaml) -> None:
    data = copy.deepcopy(robot_yaml)
    data["arms"][0]["joints"][4]["link"]["inertia_g_m2"] = [5.0, -1.0, 5.0]
    _expect_error(tmp_path, data, re.escape("arms[0].joints[4].link.inertia_g_m2: not positive definite"))


def test_inertia_failing_the_triangle_inequality_is_rejected(tmp_path, robot_yaml) -> None:
    data = copy.deepcopy(robot_yaml)
    data["payload"]["body"]["inertia_g_m2"] = [100.0, 100.0, 830.0]
    _expect_error(tmp_path, data, re.escape("payload.body.inertia_g_m2: fails the triangle inequality"))


def test_non_physical_mass_and_limits_are_rejected(tmp_path, robot_yaml) -> None:
    data = copy.deepcopy(robot_yaml)
    data["arms"][0]["joints"][0]["torque_limit_nm"] = 0.0
    _expect_error(tmp_path, data, re.escape("arms[0].joints[0].torque_limit_nm: must be positive"))


def test_initial_angles_must_match_the_joint_count(tmp_path, robot_yaml) -> None:
    data = copy.deepcopy(robot_yaml)
    data["arms"][0]["initial_q_rad"] = [0.0] * 6
    _expect_error(tmp_path, data, re.escape("arms[0].initial_q_rad: has 6 values for 7 joints"))


def test_payload_must_hang_on_an_existing_frame(tmp_path, robot_yaml) -> None:
    data = copy.deepcopy(robot_yaml)
    data["payload"]["attached_to"] = "middle_ee"
    _expect_error(tmp_path, data, re.escape("payload.attached_to: must be one of"))


def test_duplicate_arm_names_are_rejected(tmp_path, robot_yaml) -> None:
    data = copy.deepcopy(robot_yaml)
    data["arms"][1]["name"] = "left"
    _expect_error(tmp_path, data, re.escape("arms[1].name: duplicate arm name 'left'"))


def test_missing_file_and_bad_yaml_name_the_file(tmp_path) -> None:
    with pytest.raises(PnmpcError, match="no such file"):
        load_robot_description(tmp_path / "absent.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("spacecraft: [unclosed\n")
    with pytest.raises(PnmpcError, match=re.escape(str(bad)) + ": not valid YAML"):
        load_robot_description(bad)


def _box_inertia_g_m2(mass: float, box: tuple[float, float, float]) -> np.ndarray:
    x, y, z = box
    return mass / 12.0 * np.array([y * y + z * z, x * x + z * z, x * x + y * y]) * 1e3


def test_table2_inertias_are_uniform_boxes_except_link7_and_the_payload(model: RobotModel) -> None:
    """docs/paper-deviations.md D1, D2: where Tables 1 and 2 disagree."""
    d = model.description
    bodies = [d.spacecraft.body] + [j.link for j in d.arms[0].joints[:6]]
    for body in bodies:  # Table 2 is Table 1's uniform prisms, to its printed rounding
        np.testing.assert_allclose(body.inertia_g_m2, _box_inertia_g_m2(body.mass_kg, body.box_m), rtol=0.02)
    # Link 7: Table 1's 1 x 0.1 x 0.1 m, 3 kg prism would have 252 g m^2; Table 2 prints 1.7.
    table1_link7 = _box_inertia_g_m2(3.0, (1.0, 0.1, 0.1))
    assert table1_link7[1] == pytest.approx(252.5)
    assert abs(table1_link7[1] - 1.7) > 100
    link7 = d.arms[0].joints[6].link  # what we use: a 0.1 m cube of 3 kg
    np.testing.assert_allclose(link7.inertia_g_m2, _box_inertia_g_m2(3.0, (0.1, 0.1, 0.1)))
    # Payload: Table 2 prints 830 on every axis; Table 1's prism gives (967, 267, 967).
    payload = d.payload.body
    np.testing.assert_allclose(_box_inertia_g_m2(10.0, (0.4, 1.0, 0.4)), [966.7, 266.7, 966.7], atol=0.1)
    assert payload.inertia_g_m2 == (830.0, 830.0, 830.0)
