"""scenario_metrics on arrays built by hand: the figures of merit mean what metrics.json says."""

from __future__ import annotations

import numpy as np

from plant_sim.scenario.metrics import BINDING_REL, describe_settling, passivity_binding, scenario_metrics


def _arrays(n: int = 6) -> dict[str, np.ndarray]:
    t = 0.5 * np.arange(n)  # 0 .. 2.5 s: the last samples are past STEADY_FROM_S
    ee = np.zeros((n, 3))
    return {
        "t": t,
        "ee_position": ee,
        "ee_reference": ee.copy(),
        "v": np.zeros((n, 20)),
        "tau": np.zeros((n, 20)),
        "contact_force": np.zeros((n, 3)),
    }


def test_peak_joint_rate_is_the_largest_arm_joint_rate_and_ignores_the_base() -> None:
    a = _arrays()
    a["v"][1, 3] = 99.0  # a base angular rate: not a joint
    a["v"][2, 6] = 2.5  # the first joint
    a["v"][4, 19] = -3.25  # the last joint, negative
    m = scenario_metrics(a, controller="x")
    assert m["peak_joint_rate_rad_s"] == 3.25


def test_peak_contact_force_is_the_largest_norm_not_the_largest_component() -> None:
    a = _arrays()
    a["contact_force"][3] = [3.0, 4.0, 0.0]  # |f| = 5
    a["contact_force"][1] = [0.0, 0.0, 4.5]
    assert scenario_metrics(a, controller="x")["peak_contact_force_n"] == 5.0


def _passivity(a: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    #            active  active(+)  slack   not imposed  z = 0   violated
    a["passivity_margin"] = np.array([0.0, 0.5e-6, 2e-6, 0.0, 0.0, -1e-3])
    a["passivity_scale"] = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 1.0])
    a["constraint_imposed"] = np.array([True, True, True, False, True, True])
    return a


def test_the_constraint_binds_where_it_is_imposed_and_its_margin_is_zero_relative_to_its_terms() -> None:
    a = _passivity(_arrays())
    np.testing.assert_array_equal(passivity_binding(a), [True, True, False, False, False, False])
    m = scenario_metrics(a, controller="pnmpc")
    assert m["passivity_binding_samples"] == 2
    assert m["passivity_imposed_samples"] == 5
    assert m["passivity_violations"] == 1  # the violated sample does not bind: it is not met
    # Relative: on terms a million times larger, every margin above is within 1e-6 of them and
    # binds, the violated one too (at the boundary, to within the tolerance).
    a["passivity_scale"] = a["passivity_scale"] * 1e6
    assert scenario_metrics(a, controller="pnmpc")["passivity_binding_samples"] == 4
    # The tolerance is the documented one.
    a["passivity_scale"] = np.ones(6)
    a["passivity_margin"] = np.full(6, BINDING_REL)
    assert passivity_binding(a).sum() == 5  # every imposed sample with a non-zero scale


def test_a_run_without_the_passivity_arrays_has_no_binding_metric() -> None:
    m = scenario_metrics(_arrays(), controller="passivity")
    assert "passivity_binding_samples" not in m
    assert "passivity_imposed_samples" not in m
    assert m["passivity_violations"] == 0
    # A recording whose diagnostics lacked the margin on an imposed sample (NaN): no count either.
    a = _passivity(_arrays())
    a["passivity_margin"][1] = np.nan
    assert "passivity_binding_samples" not in scenario_metrics(a, controller="pnmpc")
    # ... but a NaN where the constraint is not imposed does not matter.
    a = _passivity(_arrays())
    a["passivity_margin"][3] = np.nan
    assert scenario_metrics(a, controller="pnmpc")["passivity_binding_samples"] == 2


def test_a_run_without_joint_rates_has_no_peak_joint_rate() -> None:
    a = _arrays()
    del a["v"]
    assert "peak_joint_rate_rad_s" not in scenario_metrics(a, controller="x")


def test_a_settling_time_is_reported_to_the_millisecond_and_a_run_that_never_settles_says_so() -> None:
    assert describe_settling(0.44000000000000034) == "settling 0.440 s"
    assert describe_settling(None) == "not settled"
