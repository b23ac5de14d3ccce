"""`pnmpc simulate`, run as a user runs it: a subprocess of the installed entry point."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

PNMPC = shutil.which("pnmpc") or str(Path(sys.executable).with_name("pnmpc"))


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([PNMPC, *args], capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)


def test_simulate_zero_writes_urdf_trajectory_metrics_and_figure(tmp_path) -> None:
    out = tmp_path / "zero"
    r = _run("simulate", "--controller", "zero", "--duration", "1", "--initial-velocity-seed", "7", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "\r" not in r.stderr  # no progress bar when stderr is not a terminal
    assert (out / "robot.urdf").read_text().startswith("<?xml")
    with np.load(out / "trajectory.npz") as z:
        t, q, v, tau = z["t"], z["q"], z["v"], z["tau"]
    assert t.shape == (501,)
    assert q.shape == (501, 21)
    assert v.shape == (501, 20)
    assert tau.shape == (501, 20)
    np.testing.assert_allclose(np.linalg.norm(q[:, 3:7], axis=1), 1.0, atol=1e-12)  # x y z w quaternion
    assert np.all(tau == 0.0)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["controller"] == "zero"
    assert metrics["samples"] == 501
    assert metrics["linear_momentum_max_relative_drift"] < 1e-6
    png = out / "overview.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 20_000


def test_simulate_with_the_same_seed_is_reproducible(tmp_path) -> None:
    # --deadline 0: a wall-clock solver deadline makes a loaded machine fall back to F_s where an
    # idle one does not (by design); without it the run depends on the seed alone.
    for name in ("a", "b"):
        r = _run(
            "simulate",
            "--duration",
            "0.2",
            "--initial-velocity-seed",
            "3",
            "--deadline",
            "0",
            "--out",
            str(tmp_path / name),
        )
        assert r.returncode == 0, r.stderr
    with np.load(tmp_path / "a" / "trajectory.npz") as a, np.load(tmp_path / "b" / "trajectory.npz") as b:
        np.testing.assert_array_equal(a["q"], b["q"])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--duration", "-1"], "--duration: must be a positive finite number"),
        (["--duration", "nan"], "--duration: must be a positive finite number"),
        (["--initial-velocity-seed", "x"], "--initial-velocity-seed: not an integer"),
        (["--controller", "lqr"], "invalid choice: 'lqr'"),
        (["--horizon", "0"], "--horizon: must be >= 1"),
        (["--payload-scale", "-0.2"], "--payload-scale: must be a positive finite number"),
    ],
)
def test_simulate_rejects_bad_arguments_with_a_clear_message(tmp_path, args: list[str], message: str) -> None:
    r = _run("simulate", "--out", str(tmp_path / "o"), *args)
    assert r.returncode == 2
    assert message in r.stderr
    assert "Traceback" not in r.stderr


def test_simulate_refuses_to_overwrite_a_non_empty_folder(tmp_path) -> None:
    out = tmp_path / "o"
    out.mkdir()
    keep = out / "precious.txt"
    keep.write_text("keep me")
    r = _run("simulate", "--duration", "0.1", "--out", str(out))
    assert r.returncode == 2
    assert "folder is not empty" in r.stderr
    assert keep.read_text() == "keep me"
    assert sorted(p.name for p in out.iterdir()) == ["precious.txt"]


def test_simulate_reports_a_bad_config_by_file_and_key(tmp_path) -> None:
    cfg = tmp_path / "robot.yaml"
    cfg.write_text("spacecraft: {body: {mass_kg: 40}}\narms: []\n")
    r = _run("simulate", "--duration", "0.1", "--out", str(tmp_path / "o"), "--config", str(cfg))
    assert r.returncode == 2
    assert f"{cfg}: spacecraft.body.box_m: missing value" in r.stderr
    assert "Traceback" not in r.stderr


METRIC_KEYS = {
    "controller",
    "rms_position_error_m",
    "max_position_error_m",
    "settling_time_s",
    "passivity_violations",
    "fallback_samples",
    "solve_time_ms",
    "peak_joint_torque_nm",
    "peak_base_force_n",
    "peak_base_torque_nm",
    "peak_joint_rate_rad_s",
    "peak_contact_force_n",
    "passivity_imposed_samples",
    "passivity_binding_samples",
}


def test_simulate_pnmpc_writes_tracking_arrays_metrics_and_figures(tmp_path) -> None:
    out = tmp_path / "pnmpc"
    r = _run("simulate", "--controller", "pnmpc", "--duration", "0.4", "--out", str(out))
    assert r.returncode == 0, r.stderr
    with np.load(out / "trajectory.npz") as z:
        assert z["ee_position"].shape == z["ee_reference"].shape == (201, 3)
        np.testing.assert_allclose(z["ee_position"][0], [0.6, 0.3, 0.5], atol=1e-9)
        for key in ("V", "supply_rate", "passivity_margin", "fallback", "solve_time_s", "F", "F_s", "bias"):
            assert key in z.files
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) >= METRIC_KEYS
    assert set(metrics["solve_time_ms"]) == {"median", "p99", "max"}
    assert metrics["rms_position_error_m"] is None  # a 0.4 s run has no t >= 2 s
    for png in ("tracking.png", "passivity.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"


def test_compare_writes_a_table_json_and_figures_for_every_variant(tmp_path) -> None:
    out = tmp_path / "cmp"
    r = _run("compare", "--duration", "0.2", "--out", str(out), "--variants", "pnmpc", "passivity")
    assert r.returncode == 0, r.stderr
    table = (out / "comparison.md").read_text()
    assert "| pnmpc (V + constraint) |" in table
    assert "| passivity (F_s alone, clipped) |" in table
    data = json.loads((out / "comparison.json").read_text())
    assert set(data["metrics"]) == {"pnmpc", "passivity"}
    # The table is the JSON rendered: nothing in it comes from anywhere else.
    from pnmpc_ros.cli import comparison_markdown

    assert table == "# pnmpc compare\n\n" + comparison_markdown(data["setup"], data["metrics"])
    assert (out / "comparison.png").stat().st_size > 10_000
    assert (out / "pnmpc" / "trajectory.npz").is_file()
