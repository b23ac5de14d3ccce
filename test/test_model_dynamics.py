"""pnmpc_core's model against Pinocchio's own algorithms, MuJoCo and finite differences.

Every check is at random states: one algorithm against another, never against numbers
written down by hand.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from conftest import random_state, variant, write_yaml
from plant_sim.plant import ContactSettings, Plant, PlantSettings
from pnmpc_core import euler
from pnmpc_core.model import RobotModel, coriolis_matrix, mass_matrix, task_kinematics
from pnmpc_core.task_space import joint_torque, task_acceleration, task_dynamics

EPS = 1e-6


def _along(model: RobotModel, q: np.ndarray, v: np.ndarray, h: float) -> np.ndarray:
    return pin.integrate(model.pin_model, q, h * v)


def _skew_defect(S: np.ndarray) -> float:
    return float(np.linalg.norm(S + S.T) / np.linalg.norm(S))


@pytest.mark.parametrize("n_arms", [2, 1, 3])
def test_pinocchio_and_mujoco_agree_on_forward_dynamics(tmp_path, robot_yaml, n_arms: int) -> None:
    if n_arms == 2:
        path = write_yaml(tmp_path / "robot.yaml", robot_yaml)
    else:
        path = write_yaml(tmp_path / "robot.yaml", variant(robot_yaml, n_arms))
    model = RobotModel.from_yaml(path)
    ws = model.create_workspace()
    plant = Plant(
        model.description, PlantSettings(contact=ContactSettings(enabled=False)), joint_order=model.layout.joint_names
    )
    rng = np.random.default_rng(42 + n_arms)
    for _ in range(20):
        q, v = random_state(model, rng)
        tau = rng.uniform(-1.0, 1.0, model.layout.n_v) * model.torque_limits
        a_pin = pin.aba(model.pin_model, ws.data, q, v, tau)
        a_mj = plant.forward_acceleration(q, v, tau)
        assert np.linalg.norm(a_pin - a_mj) / np.linalg.norm(a_pin) <= 1e-8


def test_mdot_minus_2c_is_skew_symmetric(model: RobotModel) -> None:
    ws = model.create_workspace()
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, v = random_state(model, rng)
        Mp = mass_matrix(model, ws, _along(model, q, v, EPS)).copy()
        Mm = mass_matrix(model, ws, _along(model, q, v, -EPS)).copy()
        Mdot = (Mp - Mm) / (2 * EPS)
        C = coriolis_matrix(model, ws, q, v).copy()
        assert _skew_defect(Mdot - 2 * C) < 1e-6
        # C v is Pinocchio's nonlinear-effects vector (no gravity in free flight).
        np.testing.assert_allclose(C @ v, pin.nonLinearEffects(model.pin_model, ws.data, q, v), atol=1e-9)


def test_lambdadot_minus_2gamma_is_skew_symmetric(model: RobotModel) -> None:
    ws = model.create_workspace()
    rng = np.random.default_rng(2)
    for _ in range(5):
        q, v = random_state(model, rng)
        Lp = task_dynamics(model, ws, _along(model, q, v, EPS), v).Lambda
        Lm = task_dynamics(model, ws, _along(model, q, v, -EPS), v).Lambda
        Ldot = (Lp - Lm) / (2 * EPS)
        Gamma = task_dynamics(model, ws, q, v).Gamma
        scale = np.linalg.norm(Ldot - 2 * Gamma)
        assert np.linalg.norm((Ldot - 2 * Gamma) + (Ldot - 2 * Gamma).T) / scale < 1e-5
        # The printed eq 8 would not be: Gamma alone is far from Lambdadot / 2.
        assert np.linalg.norm(Gamma - 0.5 * Ldot) / np.linalg.norm(Gamma) > 1e-3


def _task_pose(model: RobotModel, ws, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    task_kinematics(model, ws, q, np.zeros(model.layout.n_v))
    return ws.mu.copy(), ws.ee_rotations.copy()


def test_task_jacobian_matches_finite_differences_of_forward_kinematics(model: RobotModel) -> None:
    ws = model.create_workspace()
    rng = np.random.default_rng(3)
    lay = model.layout
    for _ in range(3):
        q, _ = random_state(model, rng)
        J = task_kinematics(model, ws, q, np.zeros(lay.n_v)) or ws.J.copy()
        Jfd = np.zeros_like(J)
        for i in range(lay.n_v):
            dv = np.zeros(lay.n_v)
            dv[i] = 1.0
            (mp, Rp), (mm, Rm) = (
                _task_pose(model, ws, _along(model, q, dv, EPS)),
                _task_pose(model, ws, _along(model, q, dv, -EPS)),
            )
            col = (mp - mm) / (2 * EPS)
            for a, rows in enumerate(lay.arm_task):
                col[rows.start + 3 : rows.stop] = pin.log3(Rp[a] @ Rm[a].T) / (2 * EPS)
            Jfd[:, i] = col
        np.testing.assert_allclose(J, Jfd, atol=1e-7)


def test_jdot_v_matches_finite_differences_of_j_v(model: RobotModel) -> None:
    ws = model.create_workspace()
    rng = np.random.default_rng(4)
    for _ in range(5):
        q, v = random_state(model, rng)
        task_kinematics(model, ws, q, v)
        Jdot_v = ws.Jdot @ v
        task_kinematics(model, ws, _along(model, q, v, EPS), v)
        Jv_p = ws.J @ v
        task_kinematics(model, ws, _along(model, q, v, -EPS), v)
        Jv_m = ws.J @ v
        np.testing.assert_allclose(Jdot_v, (Jv_p - Jv_m) / (2 * EPS), atol=1e-6 * max(1.0, np.abs(Jdot_v).max()))


def test_task_space_dynamics_reproduce_the_joint_space_dynamics(model: RobotModel) -> None:
    """Lambda mudd + Gamma mudot + eta_N = F for tau = J^T F + N^T tau_0, whatever tau_0."""
    ws = model.create_workspace()
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, v = random_state(model, rng)
        td = task_dynamics(model, ws, q, v)
        F = rng.normal(0.0, 10.0, model.layout.n_task)
        tau = joint_torque(td, F, null_space_damping=20.0)
        a = pin.aba(model.pin_model, ws.data, q, v, tau)
        mudd = td.J @ a + td.jdot_v
        np.testing.assert_allclose(mudd, task_acceleration(td, F), rtol=1e-7, atol=1e-7)
        # eta_N matters: dropping it breaks the identity at a random state.
        assert np.linalg.norm(td.eta_N) > 1e-3 * np.linalg.norm(td.Gamma @ td.mudot)


def test_null_space_projector_properties(model: RobotModel) -> None:
    ws = model.create_workspace()
    q, v = random_state(model, np.random.default_rng(6))
    td = task_dynamics(model, ws, q, v)
    n = model.layout.n_v
    np.testing.assert_allclose(td.J @ td.N, 0.0, atol=1e-9)
    np.testing.assert_allclose(td.Jbar.T @ td.N.T, 0.0, atol=1e-9)  # N^T tau_0 does not reach the task
    np.testing.assert_allclose(td.N.T @ td.M @ td.Jbar, 0.0, atol=1e-8)  # k M v damps only self-motion
    np.testing.assert_allclose(td.J @ td.Jbar, np.eye(model.layout.n_task), atol=1e-9)
    # N is a projector onto the (n_v - n_task)-dimensional self-motion space.
    np.testing.assert_allclose(td.N @ td.N, td.N, atol=1e-8)
    assert np.trace(td.N) == pytest.approx(n - model.layout.n_task, abs=1e-8)


def test_papers_left_inverse_is_singular_for_the_wide_jacobian(model: RobotModel) -> None:
    """Eq 4, J* = (J^T J)^-1 J^T, does not exist: J is 18 x 20, so J^T J has rank 18."""
    ws = model.create_workspace()
    q, _ = model.initial_state()
    J = task_kinematics(model, ws, q, np.zeros(model.layout.n_v)) or ws.J
    JtJ = J.T @ J
    assert J.shape == (18, 20)
    assert np.linalg.matrix_rank(JtJ) == 18
    assert np.linalg.cond(JtJ) > 1e14
    # The dynamically consistent inverse exists and is well conditioned enough to use.
    assert np.linalg.svd(J, compute_uv=False).min() > 0.1


def test_euler_132_round_trips_and_matches_scipy() -> None:
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(7)
    for _ in range(200):
        a = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi])
        R = euler.rotation_from_euler132(a)
        np.testing.assert_allclose(R, Rotation.from_euler("XZY", a).as_matrix(), atol=1e-12)
        np.testing.assert_allclose(euler.euler132_from_rotation(R), a, atol=1e-10)
        np.testing.assert_allclose(euler.rate_matrix(a) @ euler.inverse_rate_matrix(a), np.eye(3), atol=1e-10)


def test_euler_132_rates_match_scipy_body_rates() -> None:
    """omega = B(a) adot, with omega the body rate of scipy's rotations differentiated numerically."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(8)
    h = 1e-6
    for _ in range(50):
        a = rng.uniform([-np.pi, -1.4, -np.pi], [np.pi, 1.4, np.pi])
        adot = rng.normal(size=3)
        Rp = Rotation.from_euler("XZY", a + h * adot)
        Rm = Rotation.from_euler("XZY", a - h * adot)
        omega_body = (Rm.inv() * Rp).as_rotvec() / (2 * h)
        np.testing.assert_allclose(euler.rate_matrix(a) @ adot, omega_body, atol=1e-8)
        # and d/dt B^-1 (the attitude rows of Jdot)
        Bi_dot = (euler.inverse_rate_matrix(a + h * adot) - euler.inverse_rate_matrix(a - h * adot)) / (2 * h)
        np.testing.assert_allclose(euler.inverse_rate_matrix_dot(a, adot), Bi_dot, atol=1e-6)


def test_gimbal_lock_is_an_error_not_a_nan() -> None:
    from pnmpc_core.errors import PnmpcError

    with pytest.raises(PnmpcError, match="gimbal lock"):
        euler.inverse_rate_matrix(np.array([0.0, np.pi / 2, 0.0]))


def test_base_rows_equal_the_separate_euler_functions() -> None:
    """The task kinematics' plain-Python base rows against the numpy formulas they replace."""
    rng = np.random.default_rng(9)
    for _ in range(200):
        a = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi])
        omega = rng.normal(size=3)
        R = euler.rotation_from_euler132(a)
        a_, Binv, Bdot = euler.base_rows(R.tolist(), omega.tolist())
        np.testing.assert_allclose(a_, euler.euler132_from_rotation(R), rtol=0, atol=1e-15)
        np.testing.assert_allclose(Binv, euler.inverse_rate_matrix(a_), rtol=1e-15, atol=1e-15)
        adot = euler.inverse_rate_matrix(a_) @ omega
        np.testing.assert_allclose(Bdot, euler.inverse_rate_matrix_dot(a_, adot), rtol=1e-13, atol=1e-13)
    from pnmpc_core.errors import PnmpcError

    with pytest.raises(PnmpcError, match="gimbal lock"):
        euler.base_rows(euler.rotation_from_euler132(np.array([0.3, np.pi / 2, 0.1])).tolist(), [0.0, 0.0, 1.0])


def test_task_kinematics_without_jdot_gives_the_same_pose_rate_and_jacobian(model: RobotModel) -> None:
    ws_full, ws_light = model.create_workspace(), model.create_workspace()
    rng = np.random.default_rng(10)
    for _ in range(20):
        q, v = random_state(model, rng)
        task_kinematics(model, ws_full, q, v)
        task_kinematics(model, ws_light, q, v, jdot=False)
        np.testing.assert_array_equal(ws_light.mu, ws_full.mu)
        np.testing.assert_array_equal(ws_light.mudot, ws_full.mudot)
        np.testing.assert_array_equal(ws_light.J, ws_full.J)
        np.testing.assert_array_equal(ws_light.ee_rotations, ws_full.ee_rotations)
