"""Regression: the paper's scenario (eq 23 from the 0.2 m offset), short, with the true plant.

Targets of the controller issue, checked on 3 s runs with the default actuator limits. The
stated tolerances: PNMPC's RMS error is the 10 s figure of docs/results.md (0.00406 mm) to
within a factor of 2; everything else is the issue's own bound.
"""

from __future__ import annotations

import dataclasses

import pytest

from conftest import CONFIG
from plant_sim.plant import PerturbationSettings, PlantSettings, load_plant_settings
from plant_sim.scenario.closed_loop import run_scenario
from pnmpc_core.controller import load_controller_settings
from pnmpc_core.model import RobotModel

DURATION = 3.0


@pytest.fixture(scope="module")
def settings():
    # No deadline: a busy CI machine must not turn the regression into a timing test.
    return dataclasses.replace(load_controller_settings(CONFIG / "controller.yaml"), deadline_s=0.0)


@pytest.fixture(scope="module")
def nominal(model: RobotModel, settings) -> dict[str, dict]:
    plant = load_plant_settings(CONFIG / "plant.yaml")
    return {
        name: run_scenario(model, plant, settings, controller=name, duration_s=DURATION).metrics
        for name in ("pnmpc", "pnmpc1", "passivity")
    }


def test_pnmpc_tracks_eq23_to_a_tenth_of_a_millimetre(nominal) -> None:
    m = nominal["pnmpc"]
    assert m["rms_position_error_m"] <= 1e-4
    assert 0.5 * 4.06e-6 <= m["rms_position_error_m"] <= 2.0 * 4.06e-6
    assert m["passivity_violations"] == 0
    assert m["fallback_samples"] == 0
    # the actuator limits were enforced, and they bound in the transient
    assert m["peak_joint_torque_nm"] <= 50.0 + 1e-9
    assert m["peak_base_force_n"] <= 100.0 + 1e-9
    assert m["peak_joint_torque_nm"] == pytest.approx(50.0)


def test_pnmpc_settles_within_a_second_and_no_slower_than_the_passivity_law(nominal) -> None:
    m, fs = nominal["pnmpc"], nominal["passivity"]
    assert m["settling_time_s"] is not None
    assert m["settling_time_s"] <= 1.0
    assert m["settling_time_s"] <= fs["settling_time_s"]


def test_pnmpc_is_no_worse_than_pnmpc1(nominal) -> None:
    p, p1 = nominal["pnmpc"], nominal["pnmpc1"]
    assert p["rms_position_error_m"] <= p1["rms_position_error_m"]
    never = float("inf")  # None: not settled within the run
    assert (p["settling_time_s"] or never) <= (p1["settling_time_s"] or never)


@pytest.mark.parametrize("scale", [1.2, 0.8])
def test_bias_corrected_pnmpc_is_robust_to_a_payload_off_by_20_percent(model, settings, scale: float) -> None:
    plant = PlantSettings(perturbation=PerturbationSettings(payload_mass=scale, payload_inertia=scale))
    m = run_scenario(model, plant, settings, controller="pnmpc", duration_s=DURATION).metrics
    assert m["rms_position_error_m"] <= 3e-4
    assert m["fallback_samples"] == 0


def test_bias_correction_recovers_heavier_wrist_links(model, settings) -> None:
    """Links 5-7 of the tracked arm 20 % heavier in the plant only (the prototype's case)."""
    plant = PlantSettings(
        perturbation=PerturbationSettings(link_mass={"left_link_5": 1.2, "left_link_6": 1.2, "left_link_7": 1.2})
    )
    off = dataclasses.replace(settings, bias=dataclasses.replace(settings.bias, enabled=False))
    with_bias = run_scenario(model, plant, settings, controller="passivity", duration_s=DURATION).metrics
    without = run_scenario(model, plant, off, controller="passivity", duration_s=DURATION).metrics
    # F_s alone: ~1.2 mm uncorrected, ~0.2 mm with the acceleration-bias estimate.
    assert without["rms_position_error_m"] > 0.8e-3
    assert with_bias["rms_position_error_m"] < 0.3e-3
