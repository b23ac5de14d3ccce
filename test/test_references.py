"""References beyond eq 23 (issue 14): circle, line, hold, waypoint spline with slerp.

Every rate is checked against central differences of the reference's own positions (and, for
orientation, of its rotations), and every path starts at the end effector's initial pose.
"""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest

from conftest import CONFIG, write_yaml
from pnmpc_core.controller import load_controller_settings
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel, initial_task_pose
from pnmpc_core.reference import (
    CircleParameters,
    LineParameters,
    ReferenceSettings,
    SplineParameters,
    Waypoint,
    make_reference,
)

H = 1e-5


def _fd_check(ref, layout, arm: int, times: np.ndarray) -> None:
    """mudot and mudd of the arm's pose against central differences of mu (positions) and R."""
    rows = layout.arm_task[arm]
    pos, rot = slice(rows.start, rows.start + 3), slice(rows.start + 3, rows.stop)
    _, mud, mudd = ref.sample(times)
    mu_p, mud_p, _ = ref.sample(times + H)
    mu_m, mud_m, _ = ref.sample(times - H)
    scale_v = max(1e-3, np.abs(mud[:, pos]).max())
    scale_a = max(1e-3, np.abs(mudd[:, pos]).max())
    np.testing.assert_allclose((mu_p[:, pos] - mu_m[:, pos]) / (2 * H), mud[:, pos], atol=1e-6 * scale_v)
    np.testing.assert_allclose((mud_p[:, pos] - mud_m[:, pos]) / (2 * H), mudd[:, pos], atol=1e-5 * scale_a)
    for i in range(len(times)):  # world angular velocity: log(R(t+h) R(t-h)^T) / 2h
        w_fd = pin.log3(pin.exp3(mu_p[i, rot]) @ pin.exp3(mu_m[i, rot]).T) / (2 * H)
        np.testing.assert_allclose(w_fd, mud[i, rot], atol=1e-6)
        np.testing.assert_allclose((mud_p[i, rot] - mud_m[i, rot]) / (2 * H), mudd[i, rot], atol=1e-4)


def _start(ref, mu0: np.ndarray) -> None:
    mu, _, _ = ref.sample(np.array([0.0]))
    np.testing.assert_allclose(mu[0], mu0, atol=1e-12)


@pytest.fixture(scope="module")
def setup(model: RobotModel) -> tuple:
    return model.layout, initial_task_pose(model)


def test_circle_in_a_tilted_plane_starts_at_the_initial_pose_and_keeps_its_radius(setup) -> None:
    layout, mu0 = setup
    n = np.array([0.0, 1.0, 1.0])
    p = CircleParameters(centre_offset_m=(0.03, 0.02, -0.02), normal=tuple(n), period_s=1.5, ramp_s=0.4)
    ref = make_reference(ReferenceSettings(kind="circle", circle=p), layout, mu0)
    _start(ref, mu0)
    t = np.linspace(0.01, 3.0, 37)
    _fd_check(ref, layout, 0, t)
    mu, _, _ = ref.sample(t)
    centre = mu0[6:9] + np.array(p.centre_offset_m)
    np.testing.assert_allclose(np.linalg.norm(mu[:, 6:9] - centre, axis=1), np.linalg.norm(p.centre_offset_m))
    np.testing.assert_allclose((mu[:, 6:9] - centre) @ n, 0.0, atol=1e-12)  # in the plane
    np.testing.assert_allclose(mu[:, 12:], np.tile(mu0[12:], (len(t), 1)))  # the other arm holds


def test_line_reaches_its_offset_with_zero_end_rates(setup) -> None:
    layout, mu0 = setup
    p = LineParameters(offset_m=(0.05, -0.02, 0.01), start_time_s=0.2, duration_s=0.8)
    ref = make_reference(ReferenceSettings(kind="line", line=p), layout, mu0)
    _start(ref, mu0)
    _fd_check(ref, layout, 0, np.linspace(0.0, 1.2, 25) + 0.007)  # off the jerk's jumps at the ends
    mu, mud, mudd = ref.sample(np.array([0.2, 1.0, 2.0]))
    np.testing.assert_allclose(mu[2, 6:9], mu0[6:9] + p.offset_m)
    assert not np.any(mud[[0, 2]])
    assert not np.any(mudd[[0, 2]])


def test_spline_passes_through_its_waypoints_and_slerps_their_orientations(setup) -> None:
    layout, mu0 = setup
    wps = (
        Waypoint(0.5, (0.03, 0.02, 0.0), (0.0, 0.0, 0.3)),
        Waypoint(1.2, (0.06, -0.02, 0.01), (0.2, 0.0, 0.0)),
        Waypoint(2.0, (0.0, 0.0, 0.0)),
    )
    ref = make_reference(
        ReferenceSettings(kind="spline", spline=SplineParameters(wps, orientation="slerp")), layout, mu0
    )
    _start(ref, mu0)
    t = np.array([w.time_s for w in wps])
    mu, mud, mudd = ref.sample(t)
    R0 = pin.exp3(mu0[9:12])
    for i, w in enumerate(wps):
        np.testing.assert_allclose(mu[i, 6:9], mu0[6:9] + w.offset_m, atol=1e-12)
        R = pin.exp3(mu[i, 9:12])
        np.testing.assert_allclose(R, pin.rpy.rpyToMatrix(np.array(w.rotation_rpy_rad)) @ R0, atol=1e-12)
    assert not np.any(mud[-1])  # it stops at the last waypoint
    assert not np.any(mudd[-1])
    _fd_check(ref, layout, 0, np.linspace(0.013, 2.5, 53))


def test_hold_spline_keeps_orientation_and_eq23_is_still_the_default(setup) -> None:
    layout, mu0 = setup
    ref = make_reference(ReferenceSettings(kind="spline"), layout, mu0)
    mu, mud, _ = ref.sample(np.linspace(0, 2, 9))
    np.testing.assert_allclose(mu[:, 9:12], np.tile(mu0[9:12], (9, 1)))
    assert not np.any(mud[:, 9:12])
    assert ReferenceSettings().kind == "eq23"


@pytest.mark.parametrize(
    ("section", "pattern"),
    [
        ({"kind": "spline", "spline": {"waypoints": []}}, "reference.spline.waypoints: give 1 to 1000 waypoints"),
        (
            {
                "kind": "spline",
                "spline": {
                    "waypoints": [{"time_s": 1.0, "offset_m": [0, 0, 0]}, {"time_s": 1.0, "offset_m": [0, 0, 0]}]
                },
            },
            "reference.spline.waypoints[1].time_s: must be later than waypoints[0].time_s",
        ),
        (
            {
                "kind": "spline",
                "spline": {"waypoints": [{"time_s": 1.0, "offset_m": [0, 0, 0], "rotation_rpy_rad": [0, 0, 1]}]},
            },
            "rotation_rpy_rad: is not zero, but orientation is hold",
        ),
        ({"kind": "circle", "circle": {"centre_offset_m": [0, 0, 0.1]}}, "must lie in the plane normal to"),
        ({"kind": "line", "line": {"duration_s": 0.0}}, "reference.line.duration_s: must be positive"),
        ({"kind": "spiral"}, "reference.kind: must be one of"),
    ],
)
def test_bad_reference_config_names_the_file_and_key(tmp_path, section: dict, pattern: str) -> None:
    import yaml

    data = yaml.safe_load((CONFIG / "controller.yaml").read_text())
    data["reference"] = {**data["reference"], **section}
    path = write_yaml(tmp_path / "controller.yaml", data)
    with pytest.raises(PnmpcError, match=re.escape(str(path)) + ".*" + re.escape(pattern)):
        load_controller_settings(path)
