"""The plant's imperfections (config/plant.yaml: perturbation.bodies, noise, faults,
command_delay_samples), each shown on the plant alone, without a controller."""

from __future__ import annotations

import re

import numpy as np
import pytest

from conftest import CONFIG, write_yaml
from plant_sim.errors import PlantError
from plant_sim.faults import ActuatorFault, BodyError
from plant_sim.plant import (
    LOCK_TIMECONST_S,
    ContactSettings,
    NoiseSettings,
    PerturbationSettings,
    Plant,
    PlantSettings,
    load_plant_settings,
)
from plant_sim.runner import random_initial_velocity, run
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel

FREE = {"contact": ContactSettings(enabled=False)}


def _plant(model: RobotModel, **kw) -> Plant:
    plant = Plant(model.description, PlantSettings(**kw), joint_order=model.layout.joint_names)
    plant.reset(*model.initial_state())
    return plant


def _joint(model: RobotModel, name: str) -> int:
    """The index in tau (and v) of a joint."""
    return 6 + model.layout.joint_names.index(name)


def test_body_errors_scale_mass_and_inertia_and_shift_the_centre_of_mass(model: RobotModel) -> None:
    nominal = _plant(model)
    errors = {
        "base_link": BodyError(mass=1.1, com_offset_m=(0.01, -0.02, 0.0)),
        "left_link_4": BodyError(inertia=0.7),
    }
    plant = _plant(model, perturbation=PerturbationSettings(bodies=errors))
    base, link = plant.model.body("base_link").id, plant.model.body("left_link_4").id
    assert plant.model.body_mass[base] == pytest.approx(1.1 * nominal.model.body_mass[base])
    np.testing.assert_allclose(plant.model.body_inertia[base], nominal.model.body_inertia[base])
    np.testing.assert_allclose(plant.model.body_ipos[base], nominal.model.body_ipos[base] + [0.01, -0.02, 0.0])
    assert plant.model.body_mass[link] == nominal.model.body_mass[link]
    np.testing.assert_allclose(plant.model.body_inertia[link], 0.7 * nominal.model.body_inertia[link])
    # and the dynamics follow: the same base force accelerates the heavier, shifted base less
    tau = np.zeros(model.layout.n_v)
    tau[0] = 50.0
    q, v = model.initial_state()
    a_nom = nominal.forward_acceleration(q, v, tau)
    a = plant.forward_acceleration(q, v, tau)
    assert a[0] < a_nom[0]
    assert abs(a[5]) > abs(a_nom[5]) + 1e-3  # the force no longer acts through the centre of mass
    with pytest.raises(PlantError, match=r"perturbation.bodies: no body with mass named 'left_ee'"):
        _plant(model, perturbation=PerturbationSettings(bodies={"left_ee": BodyError(mass=2.0)}))


def test_star_tracker_and_joint_rate_noise_have_their_standard_deviations(model: RobotModel) -> None:
    plant = _plant(model, noise=NoiseSettings(seed=5, base_attitude_rad=2e-3, joint_velocity_rad_s=1e-2))
    q, v = plant.state()
    angles, rates = [], []
    for _ in range(2000):
        m = plant.measure()
        # the angle between the true and the measured attitude (both x y z w)
        angles.append(2.0 * np.arccos(min(1.0, abs(float(np.dot(m.base_quaternion, q[3:7]))))))
        rates.append(m.joint_velocity - v[6:])
    # the angle of a 3-D Gaussian rotation vector of sigma s has RMS sqrt(3) s
    assert np.sqrt(np.mean(np.square(angles))) == pytest.approx(np.sqrt(3) * 2e-3, rel=0.05)
    assert np.std(rates) == pytest.approx(1e-2, rel=0.05)


def test_gyros_read_their_initial_bias_and_the_bias_walks_at_its_density(model: RobotModel) -> None:
    bias = (1e-3, -2e-3, 5e-4)
    still = _plant(model, **FREE, noise=NoiseSettings(gyro_bias_rad_s=bias))
    np.testing.assert_allclose(still.measure().base_angular_velocity, bias, atol=1e-15)
    still.step(400)
    np.testing.assert_allclose(still.measure().base_angular_velocity, bias, atol=1e-12)  # no drift asked

    density = 1e-3
    plant = _plant(model, **FREE, noise=NoiseSettings(seed=2, gyro_bias_drift_rad_s_sqrt_s=density))
    dt = 4 * plant.timestep
    steps = []
    previous = plant.measure().base_angular_velocity
    for _ in range(1500):
        plant.step(4)
        now = plant.measure().base_angular_velocity
        steps.append(now - previous)
        previous = now
    np.testing.assert_allclose(previous, plant.gyro_bias, atol=1e-12)  # the robot is at rest
    assert np.std(steps) == pytest.approx(density * np.sqrt(dt), rel=0.05)
    # and the other sensors are untouched
    np.testing.assert_array_equal(plant.measure().joint_velocity, np.zeros(model.layout.n_v - 6))


def test_encoders_read_in_steps_of_their_resolution(model: RobotModel) -> None:
    res = 1e-3
    plant = _plant(model, **FREE, noise=NoiseSettings(encoder_resolution_rad=res))
    q0, _ = model.initial_state()
    plant.reset(q0, random_initial_velocity(model.layout.n_v, seed=4))
    for _ in range(20):
        plant.step(10)
        q, _ = plant.state()
        read = plant.measure().joint_position
        np.testing.assert_allclose(read / res, np.round(read / res), atol=1e-9)
        assert np.abs(read - q[7:]).max() <= res / 2 + 1e-12
        assert np.abs(read - q[7:]).max() > 0
    # with encoder noise as well, the reading is the quantised noisy angle
    noisy = _plant(model, **FREE, noise=NoiseSettings(seed=1, encoder_resolution_rad=res, joint_position_rad=5e-3))
    reads = np.array([noisy.measure().joint_position for _ in range(200)])
    np.testing.assert_allclose(reads / res, np.round(reads / res), atol=1e-9)
    assert np.std(reads - q0[7:]) == pytest.approx(5e-3, rel=0.15)


def _hold(plant: Plant, tau: np.ndarray, samples: int, n_sub: int = 4) -> list[np.ndarray]:
    """Send tau every sample for ``samples`` samples; what the actuators applied each time."""
    applied = []
    for _ in range(samples):
        applied.append(plant.set_command(tau).copy())
        plant.step(n_sub)
    return applied


def test_a_freed_joint_loses_its_torque_from_its_time_on(model: RobotModel) -> None:
    j = _joint(model, "left_joint_3")
    plant = _plant(model, **FREE, faults=(ActuatorFault("joint_free", "left_joint_3", from_s=0.01),))
    tau = np.zeros(model.layout.n_v)
    tau[j], tau[j + 1] = 5.0, 3.0
    applied = _hold(plant, tau, 10)  # samples at t = 0, 2, ..., 18 ms
    for k, a in enumerate(applied):
        assert a[j] == (5.0 if k < 5 else 0.0), k
        assert a[j + 1] == 3.0
    assert plant.data.actuator_force[j] == 0.0  # MuJoCo's actuators are in tau's order


def test_a_locked_joint_holds_its_angle_against_its_command(model: RobotModel) -> None:
    name = "left_joint_4"
    j = _joint(model, name)
    tau = np.zeros(model.layout.n_v)
    tau[j] = 20.0
    free = _plant(model, **FREE)
    _hold(free, tau, 100)
    locked = _plant(model, **FREE, faults=(ActuatorFault("joint_locked", name, from_s=0.05),))
    _hold(locked, tau, 25)  # up to t = 0.05 s the joint moves
    q_lock, _ = locked.state()
    applied = _hold(locked, tau, 75)
    q, v = locked.state()
    q_free, _ = free.state()
    assert abs(q_free[7 + j - 6] - q_lock[7 + j - 6]) > 0.05  # it would have kept turning
    assert abs(q[7 + j - 6] - q_lock[7 + j - 6]) < 5e-3  # within the brake's stiffness
    assert abs(v[j]) < 1e-3
    assert all(a[j] == 0.0 for a in applied)
    assert LOCK_TIMECONST_S < 0.15 / 3  # the 0.15 s held are several of the brake's time constants


def test_a_scaled_joint_gives_its_share_of_the_clamped_command(model: RobotModel) -> None:
    j = _joint(model, "right_joint_2")
    plant = _plant(
        model,
        **FREE,
        faults=(
            ActuatorFault("joint_scaled", "right_joint_2", scale=0.5),
            ActuatorFault("joint_scaled", "right_joint_3", scale=1.5),
        ),
    )
    tau = np.zeros(model.layout.n_v)
    tau[j], tau[j + 1] = 80.0, 40.0  # the limits are 50 N m
    a = plant.set_command(tau)
    assert a[j] == 25.0
    assert a[j + 1] == 60.0  # more than the limit: the motor gives 1.5 times its (clamped) command
    plant.step()
    np.testing.assert_allclose(plant.data.actuator_force[j], 25.0)  # MuJoCo's actuators are in tau's order


def test_a_lost_base_axis_gives_nothing_and_the_others_are_untouched(model: RobotModel) -> None:
    plant = _plant(model, **FREE, faults=(ActuatorFault("base_axis_lost", "ty", from_s=0.0),))
    tau = np.zeros(model.layout.n_v)
    tau[0:6] = [10.0, 20.0, 30.0, 4.0, 5.0, 6.0]
    np.testing.assert_array_equal(plant.set_command(tau)[0:6], [10.0, 20.0, 30.0, 4.0, 0.0, 6.0])


def test_saturation_lower_than_the_controller_believes(model: RobotModel) -> None:
    plant = _plant(
        model,
        **FREE,
        faults=(
            ActuatorFault("saturation", "joints", scale=0.6),
            ActuatorFault("saturation", "fx", scale=0.25, from_s=0.004),
        ),
    )
    nominal_limits = model.description.torque_limits(model.layout.joint_names)
    np.testing.assert_array_equal(plant.tau_limits, nominal_limits)  # what the others are told
    tau = np.full(model.layout.n_v, 1e3)
    first, _, third = _hold(plant, tau, 3)
    np.testing.assert_allclose(first[6:], 0.6 * nominal_limits[6:])
    assert first[0] == nominal_limits[0]
    assert third[0] == 0.25 * nominal_limits[0]
    np.testing.assert_array_equal(third[1:6], nominal_limits[1:6])


def test_commands_are_delayed_by_whole_samples(model: RobotModel) -> None:
    plant = _plant(model, **FREE, command_delay_samples=3)
    n = model.layout.n_v
    commands = [np.full(n, float(k + 1)) for k in range(8)]
    applied = []
    for c in commands:
        applied.append(plant.set_command(c).copy())
        plant.step(4)
    for k in range(3):
        np.testing.assert_array_equal(applied[k], np.zeros(n))
    for k in range(3, 8):
        np.testing.assert_array_equal(applied[k], commands[k - 3])
    plant.reset(*model.initial_state())  # a reset empties the line
    np.testing.assert_array_equal(plant.set_command(commands[0]), np.zeros(n))


def test_faults_after_the_run_leave_the_run_bitwise_as_the_nominal(model: RobotModel) -> None:
    late = (
        ActuatorFault("joint_free", "left_joint_1", from_s=5.0),
        ActuatorFault("saturation", "all", scale=0.1, from_s=5.0),
        ActuatorFault("base_axis_lost", "fx", from_s=5.0),
    )

    def once(**kw) -> np.ndarray:
        plant = _plant(model, **kw)
        q0, _ = model.initial_state()
        plant.reset(q0, random_initial_velocity(model.layout.n_v, seed=3))
        traj = run(plant, lambda t, m: np.sin(np.arange(len(m.v())) + t), duration_s=0.2, control_period_s=0.002)
        return np.c_[np.asarray(traj.q), np.asarray(traj.tau)]

    np.testing.assert_array_equal(once(), once(faults=late))


def test_fault_settings_errors_name_file_and_key(tmp_path) -> None:
    cases = [
        ({"faults": [{"kind": "joint_gone", "target": "left_joint_1"}]}, "faults[0].kind: must be one of"),
        ({"faults": [{"kind": "joint_free", "target": "x", "scale": 0.5}]}, "faults[0].scale: applies to"),
        ({"faults": [{"kind": "saturation", "target": "all", "scale": 0.0}]}, "faults[0].scale: a saturation"),
        ({"faults": [{"kind": "joint_free", "target": "a", "from_s": -1}]}, "faults[0].from_s: must be"),
        ({"command_delay_samples": 1.5}, "command_delay_samples: expected an integer"),
        ({"command_delay_samples": 1001}, "command_delay_samples: must be"),
        ({"noise": {"gyro_bias_rad_s": [0.0, 2.0, 0.0]}}, "noise.gyro_bias_rad_s[1]: must be within"),
        ({"noise": {"encoder_resolution_rad": -1e-3}}, "noise.encoder_resolution_rad: must be"),
        ({"perturbation": {"bodies": {"base_link": {"mass": 0}}}}, "perturbation.bodies.base_link.mass: a scale"),
        ({"perturbation": {"bodies": {"base_link": {"com": [0, 0, 0]}}}}, "bodies.base_link.com: unknown key"),
    ]
    for i, (data, message) in enumerate(cases):
        path = write_yaml(tmp_path / f"p{i}.yaml", data)
        with pytest.raises(PnmpcError, match=re.escape(message)) as exc:
            load_plant_settings(path)
        assert str(path) in str(exc.value)


def test_a_fault_on_an_unknown_actuator_is_an_error_naming_it(model: RobotModel) -> None:
    for fault, message in [
        (ActuatorFault("joint_free", "fx"), r"faults\[0\].target: joint_free needs a joint, got 'fx'"),
        (ActuatorFault("base_axis_lost", "left_joint_1"), r"faults\[0\].target: base_axis_lost needs a base axis"),
        (ActuatorFault("joint_locked", "left_joint_9"), r"faults\[0\].target: joint_locked needs a joint"),
        (ActuatorFault("saturation", "arms", scale=0.5), r"faults\[0\].target: saturation needs a joint, a base"),
    ]:
        with pytest.raises(PlantError, match=message):
            _plant(model, faults=(fault,))


def test_the_shipped_plant_config_has_every_imperfection_off() -> None:
    s = load_plant_settings(CONFIG / "plant.yaml")
    assert s.faults == ()
    assert s.command_delay_samples == 0
    assert s.perturbation.is_nominal
    assert s.noise == NoiseSettings()
