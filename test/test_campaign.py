"""`pnmpc campaign`, run as a user runs it (the installed entry point, a real LocalCluster):
the table and report, resuming after a kill, spec errors, and a run that raises."""

from __future__ import annotations

import contextlib
import os
import re
import shlex
import shutil
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import CONFIG, Procs, write_yaml
from plant_sim.campaign.run import outcome
from plant_sim.campaign.spec import SuccessCriteria, load_spec
from plant_sim.campaign.table import TABLE_DIR, read_table
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel

PNMPC = shutil.which("pnmpc") or str(Path(sys.executable).with_name("pnmpc"))
#: Columns that say where and when a run ran, not what it gave.
WHERE_AND_WHEN = ("wall_time_s", "worker", "session")

#: Short runs, every kind of imperfection sampled.
SPEC = {
    "runs": 2,
    "controllers": ["pnmpc", "passivity"],
    "duration_s": 0.5,
    "seed": 3,
    "success": {"steady_from_s": 0.45},
    "model_error": {
        "mass": {"kind": "normal", "mean": 1.0, "sigma": 0.05},
        "com_offset_m": {"kind": "normal", "sigma": 0.002},
    },
    "sensors": {
        "star_tracker_rad": {"kind": "uniform", "low": 0.0, "high": 5.0e-5},
        "gyro_bias_rad_s": {"kind": "normal", "sigma": 1.0e-5},
        "encoder_resolution_rad": {"kind": "fixed", "value": 1.0e-5},
    },
    "faults": {"probability": 1.0, "kinds": ["joint_scaled"], "from_s": {"kind": "uniform", "low": 0.1, "high": 0.3}},
    "command_delay_samples": [0, 1],
    "initial": {"random_velocity": True, "offset_m": {"kind": "normal", "sigma": 0.003}},
}


def _campaign(procs: Procs, spec: Path, out: Path, *args: str, timeout: float = 300) -> str:
    proc = procs.run([PNMPC, "campaign", str(spec), "--out", str(out), *args], timeout=timeout)
    assert proc.returncode == 0, proc.stderr
    return proc.stderr


def _rows(out: Path) -> list[dict]:
    table = read_table(out)
    assert table is not None
    return table.to_pylist()


def _what(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in WHERE_AND_WHEN} for r in rows]


def test_a_four_run_campaign_writes_the_table_and_the_report_and_its_rows_replay(procs, tmp_path, model) -> None:
    spec = write_yaml(tmp_path / "spec.yaml", SPEC)
    out = tmp_path / "c"
    log = _campaign(procs, spec, out, "--workers", "2")
    assert "4 runs (2 plants x 2 controllers): 0 in the table, 4 to run" in log
    assert "LocalCluster: 2 workers" in log
    rows = _rows(out)
    assert [r["run_id"] for r in rows] == ["p000000-passivity", "p000000-pnmpc", "p000001-passivity", "p000001-pnmpc"]
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    assert len({r["worker"] for r in rows}) >= 1
    assert all(r["worker"].startswith("tcp://") for r in rows)
    # the controllers ran on the same sampled plants, and the plants differ
    for p in (0, 1):
        a, b = (r for r in rows if r["plant"] == p)
        assert {k: v for k, v in a.items() if "." in k} == {k: v for k, v in b.items() if "." in k}
    assert rows[0]["mass.base_link"] != rows[2]["mass.base_link"]
    assert all(r["fault_kind"] == "joint_scaled" and 0.1 <= r["fault_from_s"] <= 0.3 for r in rows)
    report = (out / "report.md").read_text()
    for heading in ("## Per controller", "worst runs", "## Which parameters matter", "## Side by side"):
        assert heading in report
    for png in ("rms.png", "settling.png", "spearman.png", "side_by_side.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
        assert f"({png})" in report
    # a row's replay command, printed by the report and by --replay, gives the row's run again
    line = next(x.strip() for x in report.splitlines() if "--controller passivity" in x and "p000001" in x)
    replay = procs.run([PNMPC, "campaign", str(spec), "--out", str(out), "--replay", "p000001-passivity"], timeout=300)
    assert replay.stdout.strip() == line
    args = shlex.split(line)
    assert args[:2] == ["pnmpc", "simulate"]
    sim = procs.run([PNMPC, *args[1:]], timeout=300)
    assert sim.returncode == 0, sim.stderr
    with np.load(Path(args[args.index("--out") + 1]) / "trajectory.npz") as z:
        arrays = {k: z[k] for k in z.files if k in ("t", "q", "v", "tau", "ee_position", "ee_reference")}
    metrics = {"fallback_samples": 0, "passivity_violations": 0, "saturated_samples": 0, "peak_contact_force_n": 0.0}
    again = outcome(arrays, metrics, model, SuccessCriteria(steady_from_s=0.45))
    row = next(r for r in rows if r["run_id"] == "p000001-passivity")
    assert again["rms_m"] == row["rms_m"]
    assert again["settling_time_s"] == row["settling_time_s"]
    assert again["peak_joint_rate_rad_s"] == row["peak_joint_rate_rad_s"]


def _kill_all(procs: Procs, proc) -> None:
    """kill -9 of the campaign and every process it started (its Dask workers)."""
    proc.popen.send_signal(signal.SIGKILL)
    for pid, _ in procs.tagged():
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    proc.wait(30)


def test_a_killed_campaign_resumes_runs_only_the_missing_rows_and_equals_an_uninterrupted_one(procs, tmp_path) -> None:
    # 2 s runs: the table writes a part every 2 s, and on a fast machine eight 0.5 s runs were
    # all done (one part of 8 rows) before the first part appeared for the kill to follow.
    spec = write_yaml(
        tmp_path / "spec.yaml", {**SPEC, "runs": 8, "controllers": ["passivity"], "seed": 11, "duration_s": 2.0}
    )
    out = tmp_path / "killed"
    first = procs.start([PNMPC, "campaign", str(spec), "--out", str(out), "--workers", "1"])
    deadline = time.monotonic() + 300
    while not list((out / TABLE_DIR).glob("part-*.parquet")):
        assert first.poll() is None, first.stderr
        assert time.monotonic() < deadline, "no row was written in 300 s"
        time.sleep(0.05)
    _kill_all(procs, first)
    before = _rows(out)
    assert 1 <= len(before) < 8, "the kill came too late to test anything"
    log = _campaign(procs, spec, out, "--workers", "1")
    assert f"8 runs (8 plants x 1 controllers): {len(before)} in the table, {8 - len(before)} to run" in log
    after = _rows(out)
    assert len(after) == 8
    assert len(list((out / TABLE_DIR).glob("part-*.parquet"))) == 1  # compacted once complete
    kept = {r["run_id"]: r for r in after}
    for r in before:  # the rows of the killed campaign are kept as they were, not run again
        assert kept[r["run_id"]] == r
    assert len({r["session"] for r in after}) == 2
    # the same spec, uninterrupted
    whole = tmp_path / "whole"
    _campaign(procs, spec, whole, "--workers", "1")
    assert _what(_rows(whole)) == _what(after)
    # a finished campaign run again has nothing to do; with more runs, it runs only the new plants
    assert "8 in the table, 0 to run" in _campaign(procs, spec, out, "--workers", "1")
    assert "9 runs (9 plants x 1 controllers): 8 in the table, 1 to run" in _campaign(
        procs, spec, out, "--workers", "1", "--runs", "9"
    )
    extended = _rows(out)
    assert extended[:8] == after
    assert extended[8]["run_id"] == "p000008-passivity"


def test_a_spec_error_names_the_file_and_the_key(procs, tmp_path) -> None:
    cases = [
        ({"controllers": ["pnmpc"]}, "runs: missing value"),
        ({**SPEC, "runz": 3}, "runz: unknown key"),
        ({**SPEC, "controllers": ["pnmpc", "mpc"]}, "controllers[1]: must be one of"),
        ({**SPEC, "duration_s": -1}, "duration_s: must be positive"),
        ({**SPEC, "faults": {"probability": 1.5}}, "faults.probability: must be"),
        ({**SPEC, "faults": {"kinds": ["joint_gone"]}}, "faults.kinds[0]: must be one of"),
        ({**SPEC, "faults": {"joints": ["left_joint_99"]}}, "faults.joints[0]: no joint named 'left_joint_99'"),
        ({**SPEC, "model_error": {"mass": {"kind": "uniform", "low": 1.0, "high": 0.5}}}, "model_error.mass.high"),
        (
            {**SPEC, "model_error": {"mass": {"kind": "normal", "mean": 0.0, "sigma": 0.2}}},
            "model_error.mass.mean: must be in",
        ),
        ({**SPEC, "sensors": {"gyro_noise_rad_s": {"kind": "normal", "sigma": -1}}}, "sensors.gyro_noise_rad_s.sigma"),
        ({**SPEC, "sensors": {"star_tracker": {"kind": "fixed"}}}, "sensors.star_tracker: unknown key"),
        ({**SPEC, "command_delay_samples": [0, -1]}, "command_delay_samples[1]: must be"),
        ({**SPEC, "success": {"steady_from_s": 0.5}}, "success.steady_from_s: must be below duration_s"),
        ({**SPEC, "configs": {"plant": "nowhere.yaml"}}, "configs.plant: no such file"),
    ]
    for i, (data, message) in enumerate(cases):
        path = write_yaml(tmp_path / f"s{i}.yaml", data)
        with pytest.raises(PnmpcError, match=re.escape(message)) as exc:
            load_spec(path)
        assert str(path) in str(exc.value)
    # the command says it in one line, before any work, and writes nothing
    r = procs.run([PNMPC, "campaign", str(tmp_path / "s2.yaml"), "--out", str(tmp_path / "o")], timeout=300)
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith(f"pnmpc campaign: error: {tmp_path / 's2.yaml'}: controllers[1]: must be one of")
    assert not (tmp_path / "o").exists()
    shipped = load_spec(CONFIG / "campaign.yaml")
    assert shipped.runs >= 1000


def test_a_run_that_raises_is_recorded_in_its_row_and_the_campaign_goes_on(procs, tmp_path) -> None:
    # wrist links of a tenth of a gram: any torque on them makes the plant diverge at once
    plant = yaml.safe_load((CONFIG / "plant.yaml").read_text())
    plant["perturbation"]["bodies"] = {f"left_link_{k}": {"mass": 1e-4, "inertia": 1e-4} for k in (6, 7)}
    write_yaml(tmp_path / "fragile.yaml", plant)
    spec = write_yaml(
        tmp_path / "spec.yaml",
        {
            "runs": 2,
            "controllers": ["passivity", "zero"],
            "duration_s": 0.3,
            "success": {"steady_from_s": 0.2},
            "configs": {"plant": "fragile.yaml"},
        },
    )
    out = tmp_path / "c"
    log = _campaign(procs, spec, out, "--workers", "2")
    assert "(2 failed)" in log
    rows = {r["run_id"]: r for r in _rows(out)}
    assert len(rows) == 4
    for p in ("p000000", "p000001"):
        bad, good = rows[f"{p}-passivity"], rows[f"{p}-zero"]
        assert bad["status"] == "error"
        assert bad["error"].startswith("PlantError: the simulation diverged at t = ")
        assert bad["diverged"]
        assert not bad["success"]
        assert bad["rms_m"] is None
        assert good["status"] == "ok"
        assert good["error"] == ""
        assert good["rms_m"] is not None
    report = (out / "report.md").read_text()
    assert "## Runs that did not run to the end" in report
    assert "| p000000-passivity | error | PlantError: the simulation diverged" in report


def test_the_shipped_spec_samples_every_imperfection(model: RobotModel) -> None:
    from plant_sim.campaign.sampling import campaign_rows, plant_settings

    spec = load_spec(CONFIG / "campaign.yaml")
    assert spec.controllers == ("pnmpc", "pnmpc1", "nmpc", "passivity")
    rows = campaign_rows(spec)[: 4 * 50]
    kinds = {r["fault_kind"] for r in rows}
    assert {"joint_free", "joint_locked", "joint_scaled", "base_axis_lost", "saturation", ""} <= kinds
    assert {r["command_delay_samples"] for r in rows} == set(spec.command_delay_samples)
    settings = plant_settings(rows[0])
    assert settings.noise.base_attitude_rad > 0
    assert settings.noise.encoder_resolution_rad > 0
    assert len(settings.perturbation.bodies) == len(model.description.joint_names()) + 2  # links, base, payload


def _cpu_s(pid: int, window_s: float) -> float:
    """CPU seconds (user and system) process ``pid`` used over the next ``window_s`` seconds."""

    def used() -> float:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    before = used()
    time.sleep(window_s)
    return used() - before


def test_a_worker_that_dies_is_recorded_in_its_row_and_the_campaign_goes_on(procs, tmp_path) -> None:
    spec = write_yaml(
        tmp_path / "spec.yaml",
        {"runs": 4, "controllers": ["passivity"], "duration_s": 1.0, "success": {"steady_from_s": 0.5}},
    )
    out = tmp_path / "c"
    campaign = procs.start([PNMPC, "campaign", str(spec), "--out", str(out), "--workers", "2"])

    def workers() -> list[int]:
        return [pid for pid, cmd in procs.tagged() if "spawn_main" in cmd and pid != campaign.popen.pid]

    deadline = time.monotonic() + 300
    while "LocalCluster: 2 workers" not in campaign.stderr:  # printed once the cluster is up
        assert campaign.poll() is None, campaign.stderr
        assert time.monotonic() < deadline, "no cluster in 300 s"
        time.sleep(0.05)
    assert len(workers()) == 2
    # Killed while it runs a run: Dask records KilledWorker only for a task the worker was
    # processing (a worker killed between runs takes none with it). A worker in a run is on a CPU
    # (each run is ~1-2 s of it), an idle one hardly: kill it once busy for two 0.1 s in a row.
    victim = workers()[0]
    while _cpu_s(victim, 0.1) < 0.05 or _cpu_s(victim, 0.1) < 0.05:
        assert campaign.poll() is None, campaign.stderr
        assert time.monotonic() < deadline, "the worker never ran a run"
    os.kill(victim, signal.SIGKILL)
    assert campaign.wait(300) == 0, campaign.stderr
    rows = _rows(out)
    assert len(rows) == 4
    died = [r for r in rows if r["status"] == "worker_died"]
    # the run it was running, and one Dask may already have handed it
    assert 1 <= len(died) <= 2, [(r["run_id"], r["status"], r["error"]) for r in rows]
    assert all(r["error"].startswith("KilledWorker") and not r["success"] for r in died)
    assert all(r["status"] == "ok" for r in rows if r["status"] != "worker_died")
    assert len(died) < len(rows)
    assert "| worker_died | KilledWorker" in (out / "report.md").read_text()


def test_the_table_docs_robustness_quotes_is_the_committed_reports() -> None:
    root = Path(__file__).resolve().parents[1]
    report = (root / "docs" / "results" / "robustness" / "report.md").read_text()
    doc = (root / "docs" / "robustness.md").read_text()

    def table(text: str) -> list[str]:
        start = text.index("| controller | runs | errors | success |")
        return text[start:].split("\n\n", 1)[0].splitlines()

    assert table(doc) == table(report)
    rows = read_table(root / "docs" / "results" / "robustness")
    assert rows is not None
    assert rows.num_rows == sum(int(line.split("|")[2]) for line in table(report)[2:])  # each controller's runs


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_campaign_runs_on_an_existing_scheduler(procs, tmp_path) -> None:
    dask = str(Path(PNMPC).with_name("dask"))
    address = f"tcp://127.0.0.1:{_free_port()}"
    port = address.rsplit(":", 1)[1]
    scheduler = procs.start([dask, "scheduler", "--host", "127.0.0.1", "--port", port, "--no-dashboard"])
    worker = procs.start([dask, "worker", address, "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"])
    deadline = time.monotonic() + 300
    while "Registered to" not in worker.stderr:
        assert scheduler.poll() is None, scheduler.stderr
        assert worker.poll() is None, worker.stderr
        assert time.monotonic() < deadline, "the worker did not register in 300 s"
        time.sleep(0.1)
    spec = write_yaml(tmp_path / "spec.yaml", {**SPEC, "controllers": ["passivity"]})
    log = _campaign(procs, spec, tmp_path / "c", "--scheduler", address)
    assert f"scheduler {address}: 1 workers" in log
    assert "LocalCluster" not in log
    rows = _rows(tmp_path / "c")
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert all(r["worker"].startswith("tcp://127.0.0.1:") for r in rows)
