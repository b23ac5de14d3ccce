"""The node suite over real DDS: separate processes, a ROS_DOMAIN_ID of its own, localhost only."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIG, ros_env, wait_line

from plant_sim.plant import load_plant_settings
from plant_sim.scenario.closed_loop import run_scenario
from pnmpc_core.controller import load_controller_settings
from pnmpc_core.model import RobotModel
from pnmpc_ros.wiring import topology as topo

PNMPC = shutil.which("pnmpc") or str(Path(sys.executable).with_name("pnmpc"))
PROBE = Path(__file__).parent / "helpers" / "ros_probe.py"
DOMAIN = 100 + os.getpid() % 100


_env = ros_env


def _start(domain: int, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([PNMPC, "start", "--domain-id", str(domain), "--localhost-only", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)  # fmt: skip


def _probe(domain: int, out: Path, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, str(PROBE), str(out), *args], env=_env(domain),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip


def _node_processes(domain: int) -> list[str]:
    """Suite node processes still running on ``domain`` (other runs on the machine are not ours)."""
    r = subprocess.run(["pgrep", "-af", "pnmpc_ros.node"], capture_output=True, text=True)
    left = []
    for line in r.stdout.splitlines():
        pid = line.split()[0]
        try:
            env = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"ROS_DOMAIN_ID={domain}".encode() in env:
            left.append(line)
    return left


_wait_line = wait_line


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    """One lockstep run of 0.6 s of the paper scenario, watched by a separate rclpy process."""
    tmp = tmp_path_factory.mktemp("suite")
    domain = DOMAIN
    out = tmp / "probe.json"
    probe = _probe(domain, out, "--seconds", "120", "--until-sim-time", "0.6")
    # The plant waits for the probe too (it subscribes to every plant topic), so that the probe
    # sees the run from its first sample.
    params = yaml.safe_load((CONFIG / "suite.yaml").read_text())
    params["plant_simulator"]["ros__parameters"]["wait_for_node"] = "test_probe"
    params_file = tmp / "suite.yaml"
    params_file.write_text(yaml.safe_dump(params))
    suite = _start(domain, "--duration", "0.6", "--quiet", "--params-file", str(params_file))
    code = suite.wait(timeout=150)
    probe.wait(timeout=150)
    return {"code": code, "stderr": suite.stderr.read(), "probe": json.loads(out.read_text()),
            "left_over": _node_processes(domain)}  # fmt: skip


def test_suite_shows_its_five_nodes_and_typed_topics_in_the_ros_graph(lockstep_run) -> None:
    assert lockstep_run["code"] == 0, lockstep_run["stderr"]
    p = lockstep_run["probe"]
    for name in topo.NODES:
        assert name in p["graph"]["nodes"]
    topics = p["graph"]["topics"]
    for t in topo.all_topics():
        assert t.name in topics, t.name
        assert t.type in topics[t.name]
    for name in (topo.JOINT_STATES.name, "/left/ee_pose", topo.COMMAND.name, topo.DIAGNOSTICS.name, topo.BIAS.name,
                 topo.TASK_STATE.name, topo.ROBOT_DESCRIPTION.name):  # fmt: skip
        assert p["counts"].get(name, 0) >= 1, name
    # From the moment this probe was matched (discovery takes a moment) to the end of the run, the
    # samples arrived: 0.6 s at 2 ms is 301. (A Python reader of 23 topics may drop a few when the
    # writers' keep-last-100 history moves on; the suite's own nodes cannot, the loop waits for them.)
    stamps = sorted(int(k) for k in p["ee"])
    assert stamps[-1] >= 590_000_000 and stamps[0] <= 100_000_000
    expected = (stamps[-1] - stamps[0]) // 2_000_000 + 1
    seen = len(stamps)
    assert seen >= 0.8 * expected, (seen, expected)  # the same "busy reader" allowance as below
    # and every documented topic carries its type at roughly its rate
    raw = p["raw_counts"]
    for t in topo.all_topics():
        n = raw.get(t.name, 0)
        if t.rate == topo.SAMPLE and t.qos is topo.RELIABLE:
            # "Roughly its rate": at least 80 % of the samples reach this one busy reader, and no
            # more than one per sample, plus the few repeats of a sample nobody answered yet.
            assert 0.8 * seen <= n <= 301 + 20, (t.name, n, seen)
        elif t is topo.REFERENCE_TOPIC:
            # a window every 10th sample, sent a block or two ahead: 0.6 s is 30 blocks
            assert 0.8 * seen / 10 <= n <= 30 + 3 + 5, (n, seen)
        elif t is topo.CLOCK_TOPIC:
            assert 0.5 * seen / 10 <= n <= 30 + 1 + 10, n  # best effort: most, not necessarily all
        elif t is topo.MARKERS:
            # every 20th sample; sample 0's markers also go out again with each re-send of sample 0
            repeats = raw[topo.JOINT_STATES.name] - 301
            assert 0.8 * seen / 20 <= n <= 16 + max(repeats, 0) + 1, (n, repeats)
        else:
            assert n >= 1, (t.name, n)


def test_lockstep_run_reproduces_the_offline_simulation(lockstep_run, model: RobotModel) -> None:
    ee = {int(k): np.array(v) for k, v in lockstep_run["probe"]["ee"].items()}
    settings = load_controller_settings(CONFIG / "controller.yaml")
    import dataclasses

    offline = run_scenario(model, load_plant_settings(CONFIG / "plant.yaml"),
                           dataclasses.replace(settings, deadline_s=0.0), controller="pnmpc", duration_s=0.6)  # fmt: skip
    t, pos = offline.arrays["t"], offline.arrays["ee_position"]
    by_stamp = {int(round(tk * 1e9)): pk for tk, pk in zip(t, pos)}
    common = sorted(set(ee) & set(by_stamp))
    assert len(common) >= 250
    err = max(np.abs(ee[k] - by_stamp[k]).max() for k in common)
    assert err <= 1e-6, err
    # and the run did move: the end effector closed most of the 0.2 m gap
    assert np.linalg.norm(ee[common[-1]] - ee[common[0]]) > 0.1


def test_clean_shutdown_leaves_no_process_behind(lockstep_run) -> None:
    assert lockstep_run["left_over"] == []


def test_sigterm_stops_the_suite_cleanly_like_ctrl_c() -> None:
    """`kill`, `timeout` or a service manager send SIGTERM: the nodes go too, and the exit is 0."""
    domain = DOMAIN + 10
    suite = _start(domain, "--duration", "0", "--quiet")
    _wait_line(suite, "nodes up", 60)
    assert len(_node_processes(domain)) == len(topo.NODES)
    suite.send_signal(signal.SIGTERM)
    assert suite.wait(timeout=30) == 0, suite.stderr.read() if suite.stderr else ""
    assert _node_processes(domain) == []


def test_plant_rejects_malformed_commands_and_never_integrates_them(tmp_path) -> None:
    domain = DOMAIN + 1
    out = tmp_path / "probe.json"
    suite = _start(domain, "--nodes", topo.PLANT, "--duration", "0", "--quiet")
    _wait_line(suite, "nodes up", 60)
    probe = _probe(domain, out, "--seconds", "8", "--publish-bad-commands")
    probe.wait(timeout=60)
    suite.send_signal(signal.SIGINT)  # Ctrl-C
    assert suite.wait(timeout=30) == 0
    p = json.loads(out.read_text())
    assert p["sent_bad"]
    d = p["plant_diag"]
    # every malformed command was counted (one batch of four, or more if re-sent), none accepted
    assert int(d["rejected"]) >= 4 and int(d["rejected"]) % 4 == 0 and d["received"] == d["rejected"], d
    assert d["steps"] == "0"  # no valid command for sample 0: the plant did not move
    assert "not finite" in d["last_rejection"] or "unknown" in d["last_rejection"] or "actuators" in d["last_rejection"]
    assert p["joint_finite"] and p["sim_time"] == 0.0
    assert _node_processes(domain) == []


def test_a_killed_node_is_reported_and_the_rest_stopped(tmp_path) -> None:
    domain = DOMAIN + 2
    suite = _start(domain, "--duration", "0", "--quiet")
    _wait_line(suite, "nodes up", 90)
    r = subprocess.run(["pgrep", "-f", f"pnmpc_ros.node {topo.CONTROLLER}"], capture_output=True, text=True)
    pid = int(r.stdout.split()[0])
    t0 = time.monotonic()
    os.kill(pid, signal.SIGKILL)
    code = suite.wait(timeout=30)
    elapsed = time.monotonic() - t0
    err = suite.stderr.read()
    assert code == 1
    assert f"node died: {topo.CONTROLLER}" in err
    assert elapsed < 1.0, elapsed  # reported, the rest stopped, and exited within a second
    assert _node_processes(domain) == []


def test_parameters_can_be_read_and_weights_and_gains_changed_while_running(tmp_path) -> None:
    domain = DOMAIN + 3
    suite = _start(domain, "--nodes", topo.CONTROLLER, "--duration", "0", "--quiet")
    _wait_line(suite, "nodes up", 60)
    out = tmp_path / "params.json"
    r = subprocess.run([sys.executable, str(PROBE.with_name("param_probe.py")), str(out), f"/{topo.CONTROLLER}"],
                       env=_env(domain), capture_output=True, text=True, timeout=90)  # fmt: skip
    suite.send_signal(signal.SIGINT)
    assert suite.wait(timeout=30) == 0
    assert r.returncode == 0, r.stderr
    p = json.loads(out.read_text())
    assert p["values"]["variant"] == "pnmpc" and p["values"]["horizon"] == 10 and p["values"]["mode"] == "lockstep"
    assert p["values"]["use_sim_time"] is True
    assert p["set"]["weights.velocity=5.0"]["ok"]
    assert not p["set"]["weights.velocity=-1.0"]["ok"] and "velocity" in p["set"]["weights.velocity=-1.0"]["reason"]
    assert not p["set"]["horizon=20"]["ok"]  # structural: read-only after start
    assert p["values"]["weights.velocity_after"] == 5.0
    assert p["set"]["gains.omega=25.0"]["ok"] and p["values"]["gains.omega_after"] == 25.0
    assert not p["set"]["gains.zeta=0.0"]["ok"] and "gains.zeta" in p["set"]["gains.zeta=0.0"]["reason"]
    assert p["values"]["gains.zeta_after"] == 1.0  # a refused value leaves the old one


@pytest.mark.parametrize("node, param, message", [
    (topo.CONTROLLER, "horizon:=0", "parameter horizon: must be >= 1"),
    (topo.CONTROLLER, "variant:=lqr", "parameter variant: must be one of"),
    (topo.CONTROLLER, "gains.zeta:=-1.0", "parameter gains.zeta: must be positive"),
    (topo.CONTROLLER, "realtime_priority:=120", "parameter realtime_priority: must be an integer 0-99"),
    (topo.PLANT, "clock_every:=0", "parameter clock_every: must be an integer >= 1"),
    (topo.REFERENCE, "lookahead:=12", "parameter lookahead: must be an integer >= window_every + horizon + 1 = 21"),
])  # fmt: skip
def test_a_node_refuses_to_start_on_a_bad_parameter_and_names_it(node: str, param: str, message: str) -> None:
    r = subprocess.run([sys.executable, "-m", "pnmpc_ros.node", node, "--ros-args", "-p", param],
                       env=_env(DOMAIN + 4), capture_output=True, text=True, timeout=60)  # fmt: skip
    assert r.returncode == 2
    assert message in r.stderr and "Traceback" not in r.stderr


def test_start_out_records_the_run_and_writes_the_simulate_outputs(tmp_path) -> None:
    out = tmp_path / "suite"
    suite = _start(DOMAIN + 5, "--duration", "0.4", "--quiet", "--out", str(out))
    assert suite.wait(timeout=150) == 0, suite.stderr.read() if suite.stderr else ""
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["source"].startswith("pnmpc start")
    assert metrics["samples"] >= 195  # 0.4 s at 2 ms: 201 samples, the last one or two may be incomplete
    assert metrics["passivity_violations"] == 0
    with np.load(out / "trajectory.npz") as z:
        np.testing.assert_allclose(z["ee_position"][0], [0.6, 0.3, 0.5], atol=1e-9)
        assert np.all(np.diff(z["t"]) > 0)
    for png in ("tracking.png", "passivity.png"):
        assert (out / png).stat().st_size > 10_000


def _netns_pair() -> tuple[str, str] | str:
    """Two network namespaces joined by a veth pair: two hosts on one machine (or why not)."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        return "needs root and iproute2 to make network namespaces"
    tag = f"pn{os.getpid() % 100000}"
    a, b = f"{tag}a", f"{tag}b"
    cmds = [
        ["ip", "netns", "add", a], ["ip", "netns", "add", b],
        ["ip", "link", "add", f"{tag}va", "type", "veth", "peer", "name", f"{tag}vb"],
        ["ip", "link", "set", f"{tag}va", "netns", a], ["ip", "link", "set", f"{tag}vb", "netns", b],
        ["ip", "-n", a, "addr", "add", "10.231.7.1/24", "dev", f"{tag}va"],
        ["ip", "-n", b, "addr", "add", "10.231.7.2/24", "dev", f"{tag}vb"],
        ["ip", "-n", a, "link", "set", f"{tag}va", "up"], ["ip", "-n", b, "link", "set", f"{tag}vb", "up"],
        ["ip", "-n", a, "link", "set", "lo", "up"], ["ip", "-n", b, "link", "set", "lo", "up"],
        ["ip", "-n", a, "route", "add", "224.0.0.0/4", "dev", f"{tag}va"],  # DDS discovery is multicast
        ["ip", "-n", b, "route", "add", "224.0.0.0/4", "dev", f"{tag}vb"],
    ]  # fmt: skip
    for c in cmds:
        r = subprocess.run(c, capture_output=True, text=True)
        if r.returncode != 0:
            _netns_cleanup((a, b))
            return f"cannot make network namespaces here: {' '.join(c)}: {r.stderr.strip()}"
    return a, b


def _netns_cleanup(pair: tuple[str, str]) -> None:
    for ns in pair:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def test_plant_side_and_controller_side_on_two_hosts_close_the_loop(tmp_path) -> None:
    pair = _netns_pair()
    if isinstance(pair, str):
        pytest.skip(pair)
    a, b = pair
    domain = DOMAIN + 6
    env = dict(os.environ, FASTDDS_BUILTIN_TRANSPORTS="UDPv4")  # over the veth, not shared memory
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    base = ["--domain-id", str(domain), "--quiet"]
    try:
        ctl_side = subprocess.Popen(["ip", "netns", "exec", b, PNMPC, "start", "--nodes", topo.CONTROLLER, topo.REFERENCE,
                                     "--duration", "0", *base], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True)  # fmt: skip
        out = tmp_path / "host_a"
        plant_side = subprocess.run(["ip", "netns", "exec", a, PNMPC, "start", "--nodes", topo.PLANT, topo.PROCESS,
                                     topo.KINEMATICS, "--duration", "0.4", "--out", str(out), *base], env=env,
                                    capture_output=True, text=True, timeout=150)  # fmt: skip
        ctl_side.send_signal(signal.SIGINT)
        assert ctl_side.wait(timeout=30) == 0
        assert plant_side.returncode == 0, plant_side.stderr
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["samples"] >= 195
        assert metrics["initial_position_error_m"] > 0.19  # the paper's offset, being closed
        with np.load(out / "trajectory.npz") as z:
            err = np.linalg.norm(z["ee_position"] - z["ee_reference"], axis=1)
        assert err[-1] < 0.5 * err[0]  # the controller on the other host is steering the plant
    finally:
        _netns_cleanup(pair)


def test_start_options_reach_the_nodes_over_the_params_file(tmp_path) -> None:
    """--controller and --duration override the params file's own node sections."""
    out = tmp_path / "run"
    suite = _start(DOMAIN + 7, "--duration", "0.2", "--controller", "passivity", "--quiet", "--out", str(out))
    assert suite.wait(timeout=150) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["duration_s"] == pytest.approx(0.2, abs=0.005)  # the plant stopped at --duration
    with np.load(out / "trajectory.npz") as z:
        assert np.all(z["solve_time_s"] == 0.0)  # the passivity law solves no QP


def test_realtime_mode_runs_on_the_wall_clock_and_stops_cleanly(tmp_path) -> None:
    """Realtime: the plant ticks whatever arrives (docs/performance.md: at 500 Hz most commands are late)."""
    out = tmp_path / "rt"
    suite = _start(DOMAIN + 8, "--mode", "realtime", "--duration", "0.5", "--quiet", "--out", str(out))
    assert suite.wait(timeout=150) == 0, suite.stderr.read() if suite.stderr else ""
    m = json.loads((out / "metrics.json").read_text())
    # The script ends when the plant's clock reaches --duration (exit 0 above), and the loop
    # closed: some samples were answered (not all: on two cores 500 Hz does not keep up).
    assert m["samples"] >= 1
    assert _node_processes(DOMAIN + 8) == []


def test_every_node_answers_parameter_requests(tmp_path) -> None:
    """What `ros2 param get /NODE mode` does, for each of the five nodes."""
    domain = DOMAIN + 9
    suite = _start(domain, "--duration", "0", "--quiet")
    _wait_line(suite, "nodes up", 90)
    try:
        for name in topo.NODES:
            out = tmp_path / f"{name}.json"
            r = subprocess.run([sys.executable, str(PROBE.with_name("param_probe.py")), str(out), f"/{name}",
                                "--get-only"], env=_env(domain), capture_output=True, text=True, timeout=90)  # fmt: skip
            assert r.returncode == 0, (name, r.stderr)
            values = json.loads(out.read_text())["values"]
            assert values["mode"] == "lockstep" and values["use_sim_time"] is True, (name, values)
            assert values["robot_config"].endswith("robot.yaml")
    finally:
        suite.send_signal(signal.SIGINT)
        assert suite.wait(timeout=30) == 0
