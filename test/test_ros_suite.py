"""The node suite over real DDS: separate processes, a ROS_DOMAIN_ID of its own, localhost only."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import CONFIG, REALTIME_TEST_TS_S, Proc, Procs, domain, ros_env, suite_params
from plant_sim.plant import load_plant_settings
from plant_sim.scenario.closed_loop import run_scenario
from pnmpc_core.controller import load_controller_settings
from pnmpc_core.model import RobotModel
from pnmpc_ros.wiring import topology as topo

pytestmark = pytest.mark.dds

PNMPC = shutil.which("pnmpc") or str(Path(sys.executable).with_name("pnmpc"))
PROBE = Path(__file__).parent / "helpers" / "ros_probe.py"
PARAM_PROBE = PROBE.with_name("param_probe.py")


def _start(procs: Procs, domain_id: int, *args: str) -> Proc:
    return procs.start([PNMPC, "start", "--domain-id", str(domain_id), "--localhost-only", *args])


def _probe(procs: Procs, domain_id: int, out: Path, *args: str) -> Proc:
    return procs.start([sys.executable, PROBE, out, *args], env=ros_env(domain_id))


def _node_processes(procs: Procs) -> list[str]:
    """Suite node processes still running that were started, through the start script, by ``procs``."""
    return [f"{pid} {cmd}" for pid, cmd in procs.tagged() if "pnmpc_ros.node" in cmd]


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict]:
    """One lockstep run of 0.6 s of the paper scenario, watched by a separate rclpy process."""
    tmp = tmp_path_factory.mktemp("suite")
    domain_id = domain(0)
    out = tmp / "probe.json"
    with Procs() as procs:
        probe = _probe(procs, domain_id, out, "--seconds", "150", "--graph-at-sim-time", "0.3")
        # The plant waits for the probe too (it subscribes to every plant topic), so that the probe
        # sees the run from its first sample.
        params = yaml.safe_load((CONFIG / "suite.yaml").read_text())
        params["plant_simulator"]["ros__parameters"]["wait_for_node"] = "test_probe"
        params_file = tmp / "suite.yaml"
        params_file.write_text(yaml.safe_dump(params))
        suite = _start(procs, domain_id, "--duration", "0.6", "--quiet", "--params-file", str(params_file))
        code = suite.wait(timeout=150)
        left_over = _node_processes(procs)
        # The suite has gone: what its nodes sent has arrived at the probe, or never will.
        assert probe.interrupt(timeout=60) == 0, probe.stderr
        yield {"code": code, "stderr": suite.stderr, "probe": json.loads(out.read_text()), "left_over": left_over}


def test_suite_shows_its_five_nodes_and_typed_topics_in_the_ros_graph(lockstep_run) -> None:
    assert lockstep_run["code"] == 0, lockstep_run["stderr"]
    p = lockstep_run["probe"]
    for name in topo.NODES:
        assert name in p["graph"]["nodes"]
    topics = p["graph"]["topics"]
    for t in topo.all_topics():
        assert t.name in topics, t.name
        assert t.type in topics[t.name]
    for name in (
        topo.JOINT_STATES.name,
        "/left/ee_pose",
        topo.COMMAND.name,
        topo.DIAGNOSTICS.name,
        topo.BIAS.name,
        topo.TASK_STATE.name,
        topo.ROBOT_DESCRIPTION.name,
    ):
        assert p["counts"].get(name, 0) >= 1, name
    # From the moment this probe was matched (discovery takes a moment) to the end of the run, the
    # samples arrived: 0.6 s at 2 ms is 301. (A Python reader of 23 topics may drop a few when the
    # writers' keep-last-100 history moves on; the suite's own nodes cannot, the loop waits for them.)
    stamps = sorted(int(k) for k in p["ee"])
    assert stamps[-1] >= 590_000_000
    assert stamps[0] <= 100_000_000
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
    offline = run_scenario(
        model,
        load_plant_settings(CONFIG / "plant.yaml"),
        dataclasses.replace(settings, deadline_s=0.0),
        controller="pnmpc",
        duration_s=0.6,
    )
    t, pos = offline.arrays["t"], offline.arrays["ee_position"]
    by_stamp = {round(float(tk) * 1e9): pk for tk, pk in zip(t, pos, strict=True)}
    common = sorted(set(ee) & set(by_stamp))
    assert len(common) >= 250
    err = max(np.abs(ee[k] - by_stamp[k]).max() for k in common)
    assert err <= 1e-6, err
    # and the run did move: the end effector closed most of the 0.2 m gap
    assert np.linalg.norm(ee[common[-1]] - ee[common[0]]) > 0.1


def test_clean_shutdown_leaves_no_process_behind(lockstep_run) -> None:
    assert lockstep_run["left_over"] == []


def test_sigterm_stops_the_suite_cleanly_like_ctrl_c(procs: Procs) -> None:
    """`kill`, `timeout` or a service manager send SIGTERM: the nodes go too, and the exit is 0."""
    suite = _start(procs, domain(10), "--duration", "0", "--quiet")
    suite.wait_line("nodes up", 60)
    assert len(_node_processes(procs)) == len(topo.NODES)
    suite.send_signal(signal.SIGTERM)
    assert suite.wait(timeout=30) == 0, suite.stderr
    assert _node_processes(procs) == []


def test_plant_rejects_malformed_commands_and_never_integrates_them(procs: Procs, tmp_path) -> None:
    domain_id = domain(1)
    out = tmp_path / "probe.json"
    suite = _start(procs, domain_id, "--nodes", topo.PLANT, "--duration", "0", "--quiet")
    suite.wait_line("nodes up", 60)
    # The probe sends its batches of four until the plant counts them, and leaves once the count stays.
    probe = _probe(procs, domain_id, out, "--seconds", "90", "--publish-bad-commands")
    assert probe.wait(timeout=120) == 0, probe.stderr
    assert suite.interrupt(timeout=30) == 0, suite.stderr  # Ctrl-C
    p = json.loads(out.read_text())
    assert p["sent_bad"]
    d = p["plant_diag"]
    # every malformed command was counted (one batch of four, or more if re-sent), none accepted
    assert int(d["rejected"]) >= 4, d
    assert int(d["rejected"]) % 4 == 0, d
    assert d["received"] == d["rejected"], d
    assert d["steps"] == "0"  # no valid command for sample 0: the plant did not move
    assert "not finite" in d["last_rejection"] or "unknown" in d["last_rejection"] or "actuators" in d["last_rejection"]
    assert p["joint_finite"]
    assert p["sim_time"] == 0.0
    assert _node_processes(procs) == []


def test_a_killed_node_is_reported_and_the_rest_stopped(procs: Procs) -> None:
    suite = _start(procs, domain(2), "--duration", "0", "--quiet")
    suite.wait_line("nodes up", 90)
    (pid,) = [p for p, cmd in procs.tagged() if f"pnmpc_ros.node {topo.CONTROLLER}" in cmd]
    os.kill(pid, signal.SIGKILL)
    code = suite.wait(timeout=30)  # it does not wait for a Ctrl-C: the death alone ends the run
    assert code == 1
    assert f"node died: {topo.CONTROLLER}" in suite.stderr
    assert _node_processes(procs) == []  # the rest stopped


def test_parameters_can_be_read_and_weights_and_gains_changed_while_running(procs: Procs, tmp_path) -> None:
    domain_id = domain(3)
    suite = _start(procs, domain_id, "--nodes", topo.CONTROLLER, "--duration", "0", "--quiet")
    suite.wait_line("nodes up", 60)
    out = tmp_path / "params.json"
    r = procs.run([sys.executable, PARAM_PROBE, out, f"/{topo.CONTROLLER}"], env=ros_env(domain_id), timeout=90)
    assert suite.interrupt(timeout=30) == 0
    assert r.returncode == 0, r.stderr
    p = json.loads(out.read_text())
    assert p["values"]["variant"] == "pnmpc"
    assert p["values"]["horizon"] == 10
    assert p["values"]["mode"] == "lockstep"
    assert p["values"]["use_sim_time"] is True
    assert p["set"]["weights.velocity=5.0"]["ok"]
    assert not p["set"]["weights.velocity=-1.0"]["ok"]
    assert "velocity" in p["set"]["weights.velocity=-1.0"]["reason"]
    assert not p["set"]["horizon=20"]["ok"]  # structural: read-only after start
    assert p["values"]["weights.velocity_after"] == 5.0
    assert p["set"]["gains.omega=25.0"]["ok"]
    assert p["values"]["gains.omega_after"] == 25.0
    assert not p["set"]["gains.zeta=0.0"]["ok"]
    assert "gains.zeta" in p["set"]["gains.zeta=0.0"]["reason"]
    assert p["values"]["gains.zeta_after"] == 1.0  # a refused value leaves the old one


@pytest.mark.parametrize(
    ("node", "param", "message"),
    [
        (topo.CONTROLLER, "horizon:=0", "parameter horizon: must be an integer >= 1"),
        (topo.CONTROLLER, "variant:=lqr", "parameter variant: must be one of"),
        (topo.CONTROLLER, "gains.zeta:=-1.0", "parameter gains.zeta: must be positive"),
        (topo.CONTROLLER, "realtime_priority:=120", "parameter realtime_priority: must be an integer 0-99"),
        (topo.PLANT, "clock_every:=0", "parameter clock_every: must be an integer 1-10000"),
        (topo.REFERENCE, "lookahead:=12", "parameter lookahead: must be an integer >= window_every + horizon + 1 = 21"),
    ],
)
def test_a_node_refuses_to_start_on_a_bad_parameter_and_names_it(
    procs: Procs, node: str, param: str, message: str
) -> None:
    r = procs.run(
        [sys.executable, "-m", "pnmpc_ros.node", node, "--ros-args", "-p", param], env=ros_env(domain(4)), timeout=60
    )
    assert r.returncode == 2
    assert message in r.stderr
    assert "Traceback" not in r.stderr


def test_start_out_records_the_run_and_writes_the_simulate_outputs(procs: Procs, tmp_path) -> None:
    out = tmp_path / "suite"
    suite = _start(procs, domain(5), "--duration", "0.4", "--quiet", "--out", str(out))
    assert suite.wait(timeout=150) == 0, suite.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["source"].startswith("pnmpc start")
    assert metrics["samples"] >= 195  # 0.4 s at 2 ms: 201 samples, the last one or two may be incomplete
    assert metrics["passivity_violations"] == 0
    with np.load(out / "trajectory.npz") as z:
        np.testing.assert_allclose(z["ee_position"][0], [0.6, 0.3, 0.5], atol=1e-9)
        assert np.all(np.diff(z["t"]) > 0)
    for png in ("tracking.png", "passivity.png"):
        assert (out / png).stat().st_size > 10_000


def _netns_pair(procs: Procs) -> tuple[str, str] | str:
    """Two network namespaces joined by a veth pair: two hosts on one machine (or why not)."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        return "needs root and iproute2 to make network namespaces"
    tag = f"pn{os.getpid() % 100000}"
    a, b = f"{tag}a", f"{tag}b"
    cmds = [
        ["ip", "netns", "add", a],
        ["ip", "netns", "add", b],
        ["ip", "link", "add", f"{tag}va", "type", "veth", "peer", "name", f"{tag}vb"],
        ["ip", "link", "set", f"{tag}va", "netns", a],
        ["ip", "link", "set", f"{tag}vb", "netns", b],
        ["ip", "-n", a, "addr", "add", "10.231.7.1/24", "dev", f"{tag}va"],
        ["ip", "-n", b, "addr", "add", "10.231.7.2/24", "dev", f"{tag}vb"],
        ["ip", "-n", a, "link", "set", f"{tag}va", "up"],
        ["ip", "-n", b, "link", "set", f"{tag}vb", "up"],
        ["ip", "-n", a, "link", "set", "lo", "up"],
        ["ip", "-n", b, "link", "set", "lo", "up"],
        ["ip", "-n", a, "route", "add", "224.0.0.0/4", "dev", f"{tag}va"],  # DDS discovery is multicast
        ["ip", "-n", b, "route", "add", "224.0.0.0/4", "dev", f"{tag}vb"],
    ]
    for c in cmds:
        r = procs.run(c, timeout=30)
        if r.returncode != 0:
            _netns_cleanup(procs, (a, b))
            return f"cannot make network namespaces here: {' '.join(c)}: {r.stderr.strip()}"
    return a, b


def _netns_cleanup(procs: Procs, pair: tuple[str, str]) -> None:
    for ns in pair:
        procs.run(["ip", "netns", "del", ns], timeout=30)


def test_plant_side_and_controller_side_on_two_hosts_close_the_loop(procs: Procs, tmp_path) -> None:
    pair = _netns_pair(procs)
    if isinstance(pair, str):
        pytest.skip(pair)
    a, b = pair
    domain_id = domain(6)
    env = dict(os.environ, FASTDDS_BUILTIN_TRANSPORTS="UDPv4")  # over the veth, not shared memory
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    base = ["--domain-id", str(domain_id), "--quiet"]

    def on_host(ns: str, nodes: tuple[str, ...], *args: str) -> list[str]:
        """`pnmpc start` of ``nodes`` inside the network namespace ``ns`` (a host of its own)."""
        return ["ip", "netns", "exec", ns, PNMPC, "start", "--nodes", *nodes, *args, *base]

    try:
        ctl_side = procs.start(on_host(b, (topo.CONTROLLER, topo.REFERENCE), "--duration", "0"), env=env)
        out = tmp_path / "host_a"
        plant_side = procs.run(
            on_host(a, (topo.PLANT, topo.PROCESS, topo.KINEMATICS), "--duration", "0.4", "--out", str(out)),
            env=env,
            timeout=150,
        )
        assert ctl_side.interrupt(timeout=30) == 0
        assert plant_side.returncode == 0, plant_side.stderr
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["samples"] >= 195
        assert metrics["initial_position_error_m"] > 0.19  # the paper's offset, being closed
        with np.load(out / "trajectory.npz") as z:
            err = np.linalg.norm(z["ee_position"] - z["ee_reference"], axis=1)
        assert err[-1] < 0.5 * err[0]  # the controller on the other host is steering the plant
    finally:
        procs.stop_all()  # the processes in the namespaces first, then the namespaces
        _netns_cleanup(procs, pair)


def test_start_options_reach_the_nodes_over_the_params_file(procs: Procs, tmp_path) -> None:
    """--controller and --duration override the params file's own node sections."""
    out = tmp_path / "run"
    suite = _start(procs, domain(7), "--duration", "0.2", "--controller", "passivity", "--quiet", "--out", str(out))
    assert suite.wait(timeout=150) == 0, suite.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["duration_s"] == pytest.approx(0.2, abs=0.005)  # the plant stopped at --duration
    with np.load(out / "trajectory.npz") as z:
        assert np.all(z["solve_time_s"] == 0.0)  # the passivity law solves no QP


def test_realtime_mode_runs_on_the_wall_clock_and_stops_cleanly(procs: Procs, tmp_path) -> None:
    """Realtime at a rate the machine keeps (conftest.REALTIME_TEST_TS_S): the plant ticks the wall
    clock whatever arrives, the script ends when the plant's clock reaches --duration, and --out
    has the run. (At the shipped 500 Hz most commands come late here: docs/performance.md.)"""
    out = tmp_path / "rt"
    params = suite_params(tmp_path, REALTIME_TEST_TS_S)
    args = ("--mode", "realtime", "--params-file", str(params), "--duration", "0.5", "--quiet", "--out", str(out))
    suite = _start(procs, domain(8), *args)
    assert suite.wait(timeout=150) == 0, suite.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["duration_s"] == pytest.approx(0.5, abs=REALTIME_TEST_TS_S + 1e-9)
    # The loop closed on time for most samples: complete ones have a command stamped at their state.
    assert m["samples"] >= 0.5 * (0.5 / REALTIME_TEST_TS_S), m
    assert _node_processes(procs) == []


def test_every_node_answers_parameter_requests(procs: Procs, tmp_path) -> None:
    """What `ros2 param get /NODE mode` does, for each of the five nodes."""
    domain_id = domain(9)
    suite = _start(procs, domain_id, "--duration", "0", "--quiet")
    suite.wait_line("nodes up", 90)
    # one probe per node, all at once
    probes = {
        name: procs.start(
            [sys.executable, PARAM_PROBE, tmp_path / f"{name}.json", f"/{name}", "--get-only"], env=ros_env(domain_id)
        )
        for name in topo.NODES
    }
    for name, probe in probes.items():
        assert probe.wait(timeout=90) == 0, (name, probe.stderr)
        values = json.loads((tmp_path / f"{name}.json").read_text())["values"]
        assert values["mode"] == "lockstep", (name, values)
        assert values["use_sim_time"] is True, (name, values)
        assert values["robot_config"].endswith("robot.yaml")
    assert suite.interrupt(timeout=30) == 0


def test_a_node_in_realtime_runs_every_thread_of_its_own_and_of_dds_on_its_cpus(procs: Procs) -> None:
    """The start script gives the plant a CPU of its own (pnmpc start --plant-cpu): the node sets
    it for all its threads, DDS's included, which exist by then."""
    cpu = max(os.sched_getaffinity(0))
    args = ["mode:=realtime", f"cpus:='{cpu}'"]
    p = procs.start(
        [sys.executable, "-m", "pnmpc_ros.node", topo.PROCESS, "--ros-args", *(w for a in args for w in ("-p", a))],
        env=ros_env(domain(4)),
    )
    deadline = time.monotonic() + 60
    while f"on CPUs {cpu}" not in p.stderr and "refused" not in p.stderr:
        assert p.poll() is None, p.stderr
        assert time.monotonic() < deadline, p.stderr
        time.sleep(0.1)
    assert "refused" not in p.stderr, p.stderr
    tids = [int(t) for t in os.listdir(f"/proc/{p.popen.pid}/task")]
    assert len(tids) > 3  # rclpy's and Fast DDS's threads are there too
    assert {t: os.sched_getaffinity(t) for t in tids} == {t: {cpu} for t in tids}
    assert p.interrupt() == 0, p.stderr


@pytest.mark.parametrize(("split", "policy", "priority"), [(0, os.SCHED_OTHER, 0), (-1, os.SCHED_FIFO, 70)])
def test_in_split_mode_a_planner_node_takes_split_realtime_priority_over_realtime_priority(
    procs: Procs, split: int, policy: int, priority: int
) -> None:
    """config/suite.yaml runs the planner's nodes on the normal scheduler in split mode (0), off the
    servo's critical path; -1 keeps their full-rate SCHED_FIFO priority."""
    if split == -1 and os.sched_get_priority_max(os.SCHED_FIFO) < priority:
        pytest.skip("no SCHED_FIFO here")
    args = ["mode:=realtime", "servo:=true", "realtime_priority:=70", f"split_realtime_priority:={split}"]
    p = procs.start(
        [sys.executable, "-m", "pnmpc_ros.node", topo.CONTROLLER, "--ros-args", *(w for a in args for w in ("-p", a))],
        env=ros_env(domain(4)),
    )
    said = "normal scheduler (split_realtime_priority 0)" if split == 0 else "SCHED_FIFO priority 70"
    deadline = time.monotonic() + 60
    while said not in p.stderr and "SCHED_FIFO refused" not in p.stderr:
        assert p.poll() is None, p.stderr
        assert time.monotonic() < deadline, p.stderr
        time.sleep(0.1)
    if "SCHED_FIFO refused" in p.stderr:
        pytest.skip(f"SCHED_FIFO refused here: {p.stderr.strip().splitlines()[-1]}")
    assert os.sched_getscheduler(p.popen.pid) == policy
    assert os.sched_getparam(p.popen.pid).sched_priority == priority
    assert p.interrupt() == 0, p.stderr
