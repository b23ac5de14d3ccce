"""The MuJoCo truth plant: conservation, limits, contact, noise, perturbation, determinism."""

from __future__ import annotations

import re

import numpy as np
import pytest

from conftest import CONFIG, write_yaml, zero_input_drift
from plant_sim.errors import PlantError
from plant_sim.plant import (
    ContactSettings,
    NoiseSettings,
    PerturbationSettings,
    Plant,
    PlantSettings,
    load_plant_settings,
)
from plant_sim.runner import random_initial_velocity, run, zero_controller
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel


def _plant(model: RobotModel, **kw) -> Plant:
    return Plant(model.description, PlantSettings(**kw), joint_order=model.layout.joint_names)


def test_zero_input_conserves_momentum_and_energy_for_ten_seconds(model: RobotModel) -> None:
    plant = _plant(model, contact=ContactSettings(enabled=False))
    traj, worst = zero_input_drift(model, plant)
    q0, _ = model.initial_state()
    assert traj.t[-1] == pytest.approx(10.0)
    assert max(worst) <= 1e-6, worst
    # and the robot really moved (the test is not vacuous)
    assert np.linalg.norm(traj.q[-1][7:] - q0[7:]) > 0.5


def test_actuator_limits_are_enforced(model: RobotModel) -> None:
    plant = _plant(model, contact=ContactSettings(enabled=False))
    q, v = model.initial_state()
    plant.reset(q, v)
    cmd = np.r_[[500.0, -500.0, 20.0], [-80.0, 10.0, 60.0], np.full(model.layout.n_v - 6, 120.0)]
    applied = plant.set_command(cmd)
    np.testing.assert_array_equal(applied[:3], [100.0, -100.0, 20.0])
    np.testing.assert_array_equal(applied[3:6], [-50.0, 10.0, 50.0])
    assert np.all(applied[6:] == 50.0)
    plant.step()
    # MuJoCo's actuators apply exactly the clamped command.
    np.testing.assert_allclose(plant.data.actuator_force, applied)


def test_bad_commands_are_rejected_and_leave_the_command_unchanged(model: RobotModel) -> None:
    plant = _plant(model)
    plant.reset(*model.initial_state())
    good = np.ones(model.layout.n_v)
    plant.set_command(good)
    with pytest.raises(PlantError, match="shape"):
        plant.set_command(np.zeros(3))
    bad = good.copy()
    bad[7] = np.nan
    with pytest.raises(PlantError, match="not finite"):
        plant.set_command(bad)
    np.testing.assert_array_equal(plant.applied_tau, good)


def test_end_effector_pressed_on_the_payload_reads_a_normal_contact_force(model: RobotModel) -> None:
    plant = _plant(model)
    q, v = model.initial_state()
    plant.reset(q, v)
    left = model.layout.arm_v[0]
    # Tilt the left arm up about joint 2 (a y axis): its end effector presses on the lower face.
    for _ in range(50):
        tau = np.zeros(model.layout.n_v)
        tau[left.start + 1] = -5.0
        plant.set_command(tau)
        plant.step(4)
    meas = plant.measure()
    assert meas.in_contact
    f = meas.contact_force
    assert f[2] < -0.5  # the payload pushes the end effector down
    # Frictionless: the force lies along the normal of the payload's lower face (its -z axis),
    # which the pressed right arm has tilted a little away from the world's z.
    face_normal = -plant.data.xmat[plant.model.body("payload").id].reshape(3, 3)[:, 2]
    np.testing.assert_allclose(f / np.linalg.norm(f), face_normal, atol=1e-9)


def test_contact_can_be_switched_off(model: RobotModel) -> None:
    plant = _plant(model, contact=ContactSettings(enabled=False))
    q, v = model.initial_state()
    v[model.layout.arm_v[0].start + 5] = -1.0
    plant.reset(q, v)
    plant.step(100)
    meas = plant.measure()
    assert not meas.in_contact
    assert np.all(meas.contact_force == 0.0)


def test_noise_is_seeded_and_deterministic(model: RobotModel) -> None:
    noise = NoiseSettings(seed=3, joint_position_rad=1e-3, base_attitude_rad=1e-3, contact_force_n=0.1)

    def measurements(settings: NoiseSettings) -> list[np.ndarray]:
        plant = _plant(model, noise=settings)
        plant.reset(*model.initial_state())
        out = []
        for _ in range(5):
            m = plant.measure()
            out.append(np.r_[m.joint_position, m.base_quaternion])
            plant.step(4)
        return out

    a, b = measurements(noise), measurements(noise)
    c = measurements(NoiseSettings(seed=4, joint_position_rad=1e-3, base_attitude_rad=1e-3))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.allclose(a[0], c[0])
    q, _ = model.initial_state()
    assert 0 < np.abs(a[0][:14] - q[7:]).max() < 1e-2
    assert np.linalg.norm(a[0][14:]) == pytest.approx(1.0)


def test_runs_are_bitwise_deterministic(model: RobotModel) -> None:
    def once() -> np.ndarray:
        plant = _plant(model)
        q0, _ = model.initial_state()
        plant.reset(q0, random_initial_velocity(model.layout.n_v, seed=11))
        traj = run(plant, zero_controller(model.layout.n_v), duration_s=0.5, control_period_s=0.002)
        return np.asarray(traj.q)

    np.testing.assert_array_equal(once(), once())


def test_perturbation_scales_the_plants_payload_and_links(model: RobotModel) -> None:
    nominal = _plant(model)
    heavy = _plant(
        model, perturbation=PerturbationSettings(payload_mass=1.2, payload_inertia=0.8, link_mass={"left_link_5": 1.2})
    )
    assert heavy.model.body_mass.sum() == pytest.approx(nominal.model.body_mass.sum() + 2.0 + 0.6)
    b = heavy.model.body("payload").id
    np.testing.assert_allclose(heavy.model.body_inertia[b], nominal.model.body_inertia[b] * 0.8)
    with pytest.raises(PlantError, match="no link named 'left_link_99'"):
        _plant(model, perturbation=PerturbationSettings(link_mass={"left_link_99": 1.1}))


def test_plant_settings_errors_name_file_and_key(tmp_path) -> None:
    base = {"timestep_s": 0.0005, "contact": {"enabled": True}}
    cases = [
        ({**base, "timestep": 0.001}, "timestep: unknown key"),
        ({**base, "timestep_s": -1.0}, "timestep_s: must be in"),
        ({**base, "integrator": "RK45"}, "integrator: must be one of"),
        ({**base, "contact": {"friction": -0.1}}, "contact.friction: must be >= 0"),
        ({**base, "noise": {"joint_position_rad": "small"}}, "noise.joint_position_rad: expected a number"),
        ({**base, "perturbation": {"payload_mass": 0.0}}, "perturbation.payload_mass: a scale factor must be positive"),
    ]
    for data, msg in cases:
        path = write_yaml(tmp_path / "plant.yaml", data)
        with pytest.raises(PnmpcError, match=re.escape(f"{path}: {msg}")):
            load_plant_settings(path)


def test_shipped_plant_config_loads() -> None:
    s = load_plant_settings(CONFIG / "plant.yaml")
    assert s.integrator == "RK4"
    assert s.contact.enabled
    assert s.perturbation.is_nominal


def test_contact_on_an_unknown_arm_is_an_error(model: RobotModel) -> None:
    with pytest.raises(PlantError, match=re.escape("contact.arm: no arm named 'middle'")):
        _plant(model, contact=ContactSettings(arm="middle"))


def test_a_diverging_simulation_is_an_error_not_a_silent_reset(model: RobotModel) -> None:
    plant = _plant(model, contact=ContactSettings(enabled=False))
    q, v = model.initial_state()
    v[:] = 1e160  # so fast that the accelerations overflow
    plant.reset(q, v)
    with pytest.raises(PlantError, match="diverged"):
        plant.step(4)
