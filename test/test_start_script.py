"""The start script: its arguments, and a run whose params file names other configs."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import CONFIG, domain
from pnmpc_ros.errors import SuiteError
from pnmpc_ros.sched import parse_cpu_list
from pnmpc_ros.start.script import (
    RECORDER_REALTIME_PRIORITY,
    _node_command,
    build_parser,
    main,
    node_overrides,
    params_file_values,
    pinning,
    recorder_command,
)
from pnmpc_ros.wiring import topology as topo

PNMPC = shutil.which("pnmpc") or str(Path(sys.executable).with_name("pnmpc"))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--duration", "nan"], "--duration: must be a finite number >= 0"),
        (["--duration", "-1"], "--duration: must be a finite number >= 0"),
        (["--domain-id", "300"], "--domain-id: must be 0..232"),
        (["--controller", "lqr"], "--controller: invalid choice: 'lqr'"),
        (["--nodes", "planner"], "--nodes: invalid choice: 'planner'"),
        (["--plant-cpu", "4096"], "--plant-cpu: CPU 4096 does not exist: this machine has CPUs 0-"),
        (["--plant-cpu", "last"], "--plant-cpu: must be auto, none or a CPU number, got 'last'"),
    ],
)
def test_start_refuses_bad_arguments_naming_the_option(args: list[str], message: str, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_start_refuses_a_missing_params_file(tmp_path, capsys) -> None:
    assert main(["--params-file", str(tmp_path / "none.yaml")]) == 2
    assert "--params-file" in capsys.readouterr().err


def test_params_file_values_resolve_a_node_section_over_the_wildcard(tmp_path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "/**": {"ros__parameters": {"mode": "lockstep", "controller_config": "/a.yaml"}},
                topo.CONTROLLER: {"ros__parameters": {"controller_config": "/b.yaml", "weights": {"velocity": 3.0}}},
            }
        )
    )
    ctl = params_file_values(path, topo.CONTROLLER)
    assert ctl["controller_config"] == "/b.yaml"
    assert ctl["weights.velocity"] == 3.0
    assert ctl["mode"] == "lockstep"
    assert params_file_values(path, topo.PLANT)["controller_config"] == "/a.yaml"


@pytest.mark.dds
def test_start_out_uses_the_configs_the_params_file_names_and_the_variant_the_nodes_ran(tmp_path, procs) -> None:
    ctl = yaml.safe_load((CONFIG / "controller.yaml").read_text())
    ctl["variant"] = "passivity"
    ctl_file = tmp_path / "controller.yaml"
    ctl_file.write_text(yaml.safe_dump(ctl))
    params = yaml.safe_load((CONFIG / "suite.yaml").read_text())
    params["/**"]["ros__parameters"]["controller_config"] = str(ctl_file)
    del params[topo.CONTROLLER]["ros__parameters"]["variant"]  # the controller config's variant, then
    params_file = tmp_path / "suite.yaml"
    params_file.write_text(yaml.safe_dump(params))
    out = tmp_path / "run"
    cmd = [PNMPC, "start", "--duration", "0.1", "--quiet", "--domain-id", str(domain(19)), "--localhost-only"]
    run = procs.run([*cmd, "--params-file", str(params_file), "--out", str(out)], timeout=150)
    assert run.returncode == 0, run.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["controller"] == "passivity"
    with np.load(out / "trajectory.npz") as z:
        assert np.all(z["solve_time_s"] == 0.0)  # F_s alone: no QP was solved


def test_the_plant_waits_for_its_readers_by_name_and_is_given_no_empty_list() -> None:
    """Any subscriber counts toward wait_for_subscribers (a tool, an intruder): the readers are
    named too. A plant started alone reads none, and gets no empty -p value, which rcl refuses."""
    full = node_overrides(topo.PLANT, build_parser().parse_args(["--out", "x"]))
    assert full["wait_for_readers"].split(",") == [*topo.JOINT_STATES.subscribers, topo.START_MONITOR]
    assert full["wait_for_subscribers"] == len(topo.JOINT_STATES.subscribers) + 1
    alone = build_parser().parse_args(["--nodes", topo.PLANT])
    assert "wait_for_readers" not in node_overrides(topo.PLANT, alone)
    assert not any(arg.endswith(":=") for arg in _node_command(topo.PLANT, alone))


def test_plant_cpu_auto_gives_the_servo_the_last_cpu_in_split_mode_and_full_rate_none() -> None:
    assert pinning("auto", {0, 1, 2, 3}, split=True) == ({3}, {0, 1, 2})
    assert pinning("auto", {0, 2}, split=True) == ({2}, {0})  # the CPUs this process may use, not all there are
    assert pinning("auto", {0, 1}, split=False) is None  # full rate: its loop goes through the other nodes
    assert pinning(0, {0, 1}, split=False) == ({0}, {1})  # unless asked for
    assert pinning("auto", {0}, split=True) is None  # one CPU: nothing to set apart
    assert pinning("none", {0, 1}, split=True) is None
    with pytest.raises(SuiteError, match="--plant-cpu 1: this process may use CPUs 0,2-3"):
        pinning(1, {0, 2, 3}, split=True)
    with pytest.raises(SuiteError, match="--plant-cpu 0: this process may use CPUs 0; the plant's"):
        pinning(0, {0}, split=True)


def test_in_realtime_the_start_script_gives_each_node_its_cpus_in_quotes_rcl_reads_as_a_string() -> None:
    args = build_parser().parse_args(["--mode", "realtime", "--servo"])
    args.pinning = pinning("auto", {0, 1, 2}, split=True)
    assert node_overrides(topo.PLANT, args)["cpus"] == "2"
    assert f"{topo.PLANT}:cpus:='2'" in _node_command(topo.PLANT, args)  # -p cpus:=2 is an integer to rcl
    for name in set(topo.NODES) - {topo.PLANT}:
        assert node_overrides(name, args)["cpus"] == "0-1"
        assert parse_cpu_list(node_overrides(name, args)["cpus"]) == {0, 1}
    plain = build_parser().parse_args(["--mode", "realtime", "--plant-cpu", "none"])
    assert not any("cpus" in a for a in _node_command(topo.PLANT, plain))


def test_the_recorder_runs_under_sched_fifo_below_the_full_rate_loop_and_beside_the_planner_in_split_mode(
    tmp_path: Path,
) -> None:
    """In split mode the planner's nodes run on the normal scheduler: a recorder under SCHED_FIFO
    was above them and left the controller one plan in a 10 s run."""

    def command(*argv: str) -> list[str]:
        args = build_parser().parse_args([*argv, "--record", str(tmp_path / "bag")])
        args.nodes, args.arm_names = list(topo.NODES), ("left", "right")
        return recorder_command(args)

    full_rate = command("--mode", "realtime")
    at = full_rate.index("--realtime-priority")
    assert full_rate[at + 1] == str(RECORDER_REALTIME_PRIORITY)
    split = command("--mode", "realtime", "--servo")
    assert "--realtime-priority" not in split
    assert topo.PLAN.name in split
    assert topo.COMMAND.name not in split
    assert "--realtime-priority" not in command("--mode", "lockstep")


STUCK_TEARDOWN = """
import threading
import pnmpc_ros.start.script as script
script.TEARDOWN_S = 1.0
never = threading.Event()
spinner = threading.Thread(target=never.wait, name="stuck-spinner", daemon=True)
spinner.start()
script._teardown(threading.Event(), spinner, None, None)  # joins a spinner that never ends
print("returned")
"""


@pytest.mark.dds  # a Python subprocess that imports rclpy (no participant)
def test_a_teardown_that_never_returns_ends_the_script_with_exit_1_and_every_threads_stack(procs) -> None:
    """Twice in CI the start script hung for 300 s after its nodes had stopped. A spinner that
    never ends stands for a call into rclpy that never returns: within TEARDOWN_S the process
    exits 1 on its own, its stderr showing the stuck thread and where the main thread waits."""
    p = procs.run([sys.executable, "-c", STUCK_TEARDOWN], timeout=60)
    assert p.returncode == 1, p.stderr
    assert "returned" not in p.stdout
    assert "Timeout (0:00:01)!" in p.stderr, p.stderr
    assert "in _teardown" in p.stderr, p.stderr  # the main thread, in spinner.join()
    assert p.stderr.count("Thread 0x") >= 2, p.stderr  # every thread's stack, the spinner's too
