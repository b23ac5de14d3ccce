"""Faults around the start script (issue 10): hung and dead nodes, a killed start script, SIGINT
ignored, a busy domain, malformed messages at its monitor, a node that refuses to start.

Each DDS test prints one ``reliability:`` line (``pytest -rA`` shows it): what was injected and
what happened, for docs/reliability.md. The timing bounds below are bounded waits (a deadline
that fails the test), each the documented figure plus :data:`SLACK_S` for this loaded 2-core
machine; the measured times are printed, not asserted.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import yaml

from conftest import CONFIG, REALTIME_TEST_TS_S, Proc, Procs, ros_env, suite_params, wait_until
from pnmpc_core.model import RobotModel
from pnmpc_ros.start.monitor import HUNG_AFTER_S, Liveness, plausible_stamp
from pnmpc_ros.start.script import main
from pnmpc_ros.wiring import messages as m
from pnmpc_ros.wiring import topology as topo
from pnmpc_ros.wiring.run_arrays import missing_samples, run_arrays, run_topics

pytestmark = pytest.mark.faults

PNMPC = shutil.which("pnmpc") or str(Path(sys.executable).with_name("pnmpc"))
BAD_PUB = Path(__file__).parent / "helpers" / "bad_pub.py"
STALLED_START = Path(__file__).parent / "helpers" / "stalled_start.py"
#: What a bounded wait allows beyond the figure it checks: a loaded 2-core machine (other test
#: runs, five Python nodes of the suite) may delay any process by a second or more.
SLACK_S = 3.0
#: A node silent for 2 s is reported hung (the issue's 1 s gave false reports at 500 Hz, see
#: monitor.HUNG_AFTER_S): a SIGSTOP lands anywhere in a status period, so the report comes at most
#: the period and HUNG_AFTER_S after it.
HUNG_BOUND_S = topo.NODE_STATUS_PERIOD_S + HUNG_AFTER_S
#: "a dead node is reported within about a second"
DEATH_BOUND_S = 1.0
#: "after a SIGKILL of the start script, its nodes are gone within 2 s"
ORPHAN_BOUND_S = 2.0
#: The suite, up until stopped, for the ten runs that each fault one node. --force (here and
#: wherever a test is not about it) skips the look for a busy domain: 3.5 s a start, this file's
#: domains are its own, and the look is tested by itself below (and, not refusing a start script
#: whose nodes have other names, by the test of two start scripts).
PER_NODE_RUN = ("--duration", "0", "--quiet", "--force")


# ---- ROS domains 220-229: this file's own block, outside conftest's 100-219 -------------------

_lock: list[int] = []


def my_domain(i: int) -> int:
    """ROS domain 220 + ``i`` (0-9). The block is held by a lock file for the session, so that two
    pytest processes running this file never share a domain: the second waits for the first."""
    if not 0 <= i < 10:
        raise ValueError(f"my_domain({i}): 0..9")
    if not _lock:
        folder = Path(tempfile.gettempdir()) / "pnmpc-test-domains"
        folder.mkdir(exist_ok=True)
        fd = os.open(folder / "block-220.lock", os.O_RDWR | os.O_CREAT, 0o666)
        deadline = time.monotonic() + 900
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError:
                if time.monotonic() > deadline:
                    pytest.fail("ROS domains 220-229 stayed held by another test session for 15 minutes")
                time.sleep(1.0)
        _lock.append(fd)
    return 220 + i


# ---- helpers ------------------------------------------------------------------------------------


def _start(procs: Procs, domain_id: int, *args: str) -> Proc:
    return procs.start([PNMPC, "start", "--domain-id", str(domain_id), "--localhost-only", *args])


def _nodes(procs: Procs) -> dict[str, int]:
    """Suite node processes still running (name -> pid), started through ``procs``."""
    out = {}
    for pid, cmd in procs.tagged():
        words = cmd.split()
        if "pnmpc_ros.node" in words:
            out[words[words.index("pnmpc_ros.node") + 1]] = pid
    return out


def _wait_stderr(proc: Proc, text: str, timeout: float) -> float | None:
    """Seconds until ``text`` is in the process's stderr (polled), or None after ``timeout``."""
    t0 = time.monotonic()
    if wait_until(lambda: text in proc.stderr, timeout, poll_s=0.02):
        return time.monotonic() - t0
    return None


def _wait_stdout(proc: Proc, text: str, times: int, timeout: float) -> bool:
    """Whether ``text`` is in the process's stdout ``times`` times within ``timeout`` s (polled)."""
    return wait_until(lambda: proc.stdout.count(text) >= times, timeout)


def _sim_time(proc: Proc) -> float:
    """The newest sim time on the start script's status lines (0 before the first)."""
    times = re.findall(r"t = +([0-9.]+) s", proc.stdout)
    return float(times[-1]) if times else 0.0


def _line(proc: Proc, text: str) -> str:
    return next((ln for ln in proc.stderr.splitlines() if text in ln), "")


def _report(what: str) -> None:
    print(f"reliability: {what}")


def _params(tmp_path: Path, edit: dict[str, dict[str, object]]) -> Path:
    """config/suite.yaml with ``edit`` (section -> parameters) merged in, written to tmp_path."""
    params = yaml.safe_load((CONFIG / "suite.yaml").read_text())
    for section, values in edit.items():
        params.setdefault(section, {"ros__parameters": {}})["ros__parameters"].update(values)
    path = tmp_path / "suite.yaml"
    path.write_text(yaml.safe_dump(params))
    return path


# ---- the liveness watch, the stamp rule, the recording: plain Python ----------------------------


def _watch(live: Liveness, t0: float, t1: float) -> None:
    """The watcher's spin loop running from t0 to t1, a round every 50 ms."""
    for t in np.arange(t0, t1 + 1e-9, 0.05):
        live.beat(float(t))


def test_a_silent_node_is_hung_after_its_period_and_one_second_and_back_when_it_answers() -> None:
    live = Liveness({topo.CONTROLLER})
    live.beat(0.0)
    live.status(topo.CONTROLLER, 0.0)
    limit = topo.NODE_STATUS_PERIOD_S + HUNG_AFTER_S
    for t in np.arange(0.05, limit, 0.05):  # the watcher runs; no status comes
        live.beat(float(t))
        assert live.check(float(t)) == []
    live.beat(limit + 0.05)
    (r,) = live.check(limit + 0.05)
    assert (r.node, r.kind, r.fault) == (topo.CONTROLLER, "hung", True)
    assert r.text == f"node hung: {topo.CONTROLLER} (no status for {limit + 0.05:.1f} s)"
    assert live.check(limit + 0.1) == []  # said once
    live.status(topo.CONTROLLER, limit + 0.1)
    (back,) = live.check(limit + 0.1)
    assert (back.kind, back.fault) == ("back", False)


def test_a_stall_of_the_watcher_itself_does_not_count_in_a_silence() -> None:
    live = Liveness({topo.PLANT})
    _watch(live, 0.0, 0.5)
    live.status(topo.PLANT, 0.5)
    _watch(live, 0.5, 1.0)
    # The start script is not scheduled from 1.0 to 4.0 s (its status may wait in its queue).
    assert live.check(3.9) == []  # asked during the stall
    _watch(live, 4.0, 5.4)
    assert live.check(5.4) == []  # 4.9 s since the status, 1.9 s of them watched
    _watch(live, 5.4, 5.6)
    (r,) = live.check(5.6)
    assert r.text == f"node hung: {topo.PLANT} (no status for 5.1 s)"


def test_a_silent_node_waiting_for_a_cpu_is_starved_not_hung_and_hung_once_it_stops_waiting() -> None:
    """The scheduler figures decide: runnable and waiting for a CPU is starved (a warning); not
    runnable (SIGSTOP, a deadlock) or on a CPU all along (a loop) is hung."""
    figures = {topo.PLANT: (0, 0), topo.CONTROLLER: (0, 0)}
    live = Liveness({topo.PLANT, topo.CONTROLLER}, sched=figures.get)
    live.beat(0.0)
    live.status(topo.PLANT, 0.0)
    live.status(topo.CONTROLLER, 0.0)
    _watch(live, 0.0, 2.05)
    figures[topo.PLANT] = (10**8, 18 * 10**8)  # 1.8 s of the 2.05 s silence in the run queue
    figures[topo.CONTROLLER] = (2 * 10**9, 0)  # on a CPU all along: a loop
    reports = {r.node: r for r in live.check(2.05)}
    assert (reports[topo.PLANT].kind, reports[topo.PLANT].fault) == ("starved", False)
    assert (
        reports[topo.PLANT].text == f"node starved: {topo.PLANT} (no status for 2.0 s, 1.8 s of it waiting for a CPU)"
    )
    assert (reports[topo.CONTROLLER].kind, reports[topo.CONTROLLER].fault) == ("hung", True)
    _watch(live, 2.05, 3.5)
    assert live.check(3.5) == []  # starved, said once: 1.8 s of 3.5 s is still over half
    _watch(live, 3.5, 4.0)
    (r,) = live.check(4.0)  # waiting no more (1.8 s of 4.0 s), and still silent: hung
    assert (r.node, r.kind) == (topo.PLANT, "hung")
    live.status(topo.PLANT, 4.05)
    assert [(r.node, r.kind) for r in live.check(4.05)] == [(topo.PLANT, "back")]


def test_a_node_started_elsewhere_is_lost_when_it_leaves_the_graph_unless_its_script_stopped_it() -> None:
    live = Liveness({topo.PLANT})  # the controller runs on another host
    live.beat(0.0)
    live.status(topo.CONTROLLER, 0.0)  # its status before the graph shows it: watched all the same
    assert [r.kind for r in live.check(0.0)] == ["watching"]
    live.graph([topo.PLANT, topo.CONTROLLER], 0.05)
    live.graph([topo.PLANT], 0.1)
    _watch(live, 0.0, 0.5)
    assert live.check(0.5) == []
    _watch(live, 0.5, 0.7)
    (lost,) = live.check(0.7)
    assert (lost.kind, lost.text) == ("lost", f"node lost: {topo.CONTROLLER} (left the graph; started elsewhere)")
    # Seen again, then stopped by its start script: said, and no fault.
    live.graph([topo.PLANT, topo.CONTROLLER], 1.0)
    live.status(topo.CONTROLLER, 1.0)
    _watch(live, 0.7, 1.0)
    assert [r.kind for r in live.check(1.0)] == ["back"]
    live.stopped([topo.CONTROLLER, topo.PLANT], 1.0)  # the plant is this script's own: not affected
    live.status(topo.CONTROLLER, 1.05)  # one more while it stops: not taken
    live.graph([topo.PLANT], 1.1)
    _watch(live, 1.0, 5.0)
    assert [(r.kind, r.fault) for r in live.check(5.0)] == [("stopped", False)]
    _watch(live, 5.0, 9.0)
    assert live.check(9.0) == []
    # Started again over there: its status comes before the graph shows it, and that is no fault.
    live.status(topo.CONTROLLER, 9.0)
    _watch(live, 9.0, 10.0)
    assert [r.kind for r in live.check(10.0)] == ["watching"]


def test_stamps_negative_or_more_than_1000_s_ahead_are_not_believed() -> None:
    assert plausible_stamp(0, 0)
    assert plausible_stamp(1000 * 10**9, 0)
    assert not plausible_stamp(1000 * 10**9 + 1, 0)
    assert not plausible_stamp(-1, 10**9)
    assert plausible_stamp(5 * 10**9, 10**12)  # behind the newest: believed (max() keeps the newest)


def _recorded_run(model: RobotModel, n: int) -> dict[str, list]:
    """``n`` samples of a run, as the start script's recording holds them."""
    lay = model.layout
    q = pin.neutral(model.pin_model)
    nv = lay.n_v
    dt = 2_000_000
    msgs: dict[str, list] = {k: [] for k in run_topics("left")}
    for k in range(n):
        ns = k * dt
        msgs["js"].append(m.joint_state_msg(lay, ns, q[7:], np.zeros(nv - 6), np.zeros(nv - 6)))
        msgs["odom"].append(m.odom_msg(ns, q[:7], np.zeros(6)))
        msgs["ee"].append(m.pose_msg(ns, topo.WORLD_FRAME, np.array([0.6, 0.3, 0.5]), np.array([0.0, 0.0, 0.0, 1.0])))
        msgs["contact"].append(m.wrench_msg(ns, np.zeros(3)))
        msgs["cmd"].append(m.command_msg(lay, ns, np.zeros(nv)))
        vals = [("solve_time_ms", 0.1), ("step_time_ms", 0.2), ("fallback", False)]
        msgs["diag"].append(m.diagnostics_msg(ns, topo.CONTROLLER, 0, "ok", vals))
    z = np.zeros((n + 5, lay.n_task))
    msgs["ref"].append(m.reference_msg(lay, 0, dt, z, z, z))
    return msgs


def test_run_arrays_skip_messages_they_cannot_use_and_count_the_samples_left_incomplete(model) -> None:
    msgs = _recorded_run(model, 4)
    bad_cmd = m.command_msg(model.layout, 2_000_000, np.zeros(model.layout.n_v))
    bad_cmd.effort[0] = float("nan")  # refused by the plant, recorded all the same
    msgs["cmd"].insert(1, bad_cmd)  # sample 1: the bad one first, then the good one
    empty = m.diagnostics_msg(2_000_000, topo.CONTROLLER, 0, "ok", [])
    empty.status = []
    msgs["diag"].insert(1, empty)  # sample 1: an empty status list first
    unknown = m.command_msg(model.layout, 4_000_000, np.zeros(model.layout.n_v))
    unknown.name[3] = "elbow_of_nobody"
    msgs["cmd"][3] = unknown  # sample 2: only a bad command -> incomplete
    not_a_number = m.diagnostics_msg(6_000_000, topo.CONTROLLER, 0, "ok", [("solve_time_ms", "fast")])
    msgs["diag"][-1] = not_a_number  # sample 3: its only diagnostics unusable -> incomplete
    arrays, incomplete = run_arrays(model, msgs, "left")
    np.testing.assert_allclose(arrays["t"], [0.0, 0.002])
    assert incomplete == 2
    np.testing.assert_allclose(arrays["tau"], 0.0)
    assert arrays["solve_time_s"][1] == pytest.approx(1e-4)


def test_samples_a_recording_lost_whole_are_counted_from_the_gaps_in_its_grid() -> None:
    t = np.arange(2001) * 2_000_000 * 1e-9  # 4 s at 500 Hz, stamps as the recording makes them
    assert missing_samples(t) == 0
    gappy = np.delete(t, [*range(700, 727), 1500])  # a stretch of 27 lost, and one more
    assert missing_samples(gappy) == 28
    assert missing_samples(t[:2]) == 0  # too short to have a grid


def test_a_safe_entry_is_found_when_a_housekeeping_report_shares_its_sample_time() -> None:
    """The node's housekeeping timer can report (not safe) at the very stamp at which the
    watchdog's tick then enters SAFE: the entry is at that stamp, not at the next report."""
    ns0, step = 10_000_000_000, 10_000_000

    def report(ns: int, safe: bool) -> tuple[int, int, Any]:
        return ns, ns, m.diagnostics_msg(ns, topo.PLANT, 2 if safe else 0, "", [("safe", safe)])

    recorded = [report(ns0, False), report(ns0 + step, False), report(ns0 + step, True)]
    recorded += [report(ns0 + 101 * step, True), report(ns0 + 102 * step, False), report(ns0 + 103 * step, True)]
    assert _safe_entries(recorded) == [ns0 + step, ns0 + 103 * step]


# ---- liveness over DDS: hung and dead nodes -----------------------------------------------------


#: The nodes without whose output the controller sends no command in realtime: the controller
#: itself, and the reference generator once the last window it sent runs out (the controller
#: skips a sample no window covers). Without the process model (the bias is held) or the
#: kinematics (the controller evaluates the task state itself) the commands go on.
COMMAND_CHAIN = (topo.CONTROLLER, topo.REFERENCE)
#: How long a suite with ``--on-fault stay`` is left up after the fault.
STAY_S = 1.5
#: The realtime runs' rate (conftest): one the machine keeps, so that the late commands of an
#: overloaded loop are not taken for lost ones, nor the starved start script for a slow watch.
RATE = f"{1 / REALTIME_TEST_TS_S:.0f} Hz"


def _bag_messages(bag: Path) -> dict[str, list[tuple[int, int, Any]]]:
    """Per topic, every recorded message with a header, in the bag's order: (header stamp, log
    time (the recorder's wall clock, ns), message). The bag read by rosbags, each message decoded
    by rclpy."""
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader

    from pnmpc_ros.bag.types import message_class

    out: dict[str, list[tuple[int, int, Any]]] = {}
    with Reader(bag) as reader:
        for conn, log_ns, raw in reader.messages():
            msg = deserialize_message(bytes(raw), message_class(conn.msgtype))
            if hasattr(msg, "header"):
                out.setdefault(conn.topic, []).append((m.from_stamp(msg.header.stamp), log_ns, msg))
    return out


def _first_per_stamp(messages: dict[str, list[tuple[int, int, Any]]]) -> dict[str, dict[int, tuple[int, Any]]]:
    """Per topic, the recorded messages by header stamp (the first of each) with their log time."""
    out: dict[str, dict[int, tuple[int, Any]]] = {}
    for topic, msgs in messages.items():
        for ns, log_ns, msg in msgs:
            out.setdefault(topic, {}).setdefault(ns, (log_ns, msg))
    return out


def _safe_entries(diagnostics: list[tuple[int, int, Any]]) -> list[int]:
    """The stamps at which /plant/diagnostics turns to safe, over every message in stamp order.

    Not one message per stamp: the node's 1 s housekeeping timer and the watchdog's entry into
    SAFE can publish at the same sample time, the first still saying not safe. Keeping only that
    one lost the entry, which was then seen at the next housekeeping, 1 s late (a CI run's 103
    periods after the last command).
    """
    entries, was_safe = [], False
    for ns, _, msg in sorted(diagnostics, key=lambda x: x[0]):  # stable: publish order within a stamp
        safe = {kv.key: kv.value for kv in msg.status[0].values}.get("safe") == "True"
        if safe and not was_safe:
            entries.append(ns)
        was_safe = safe
    return entries


@dataclass
class SafeRecord:
    """What a recorded run says of the commands and of SAFE."""

    last_command_ns: int  # the newest command's stamp (sim time)
    last_command_log_ns: int  # ... and when the recorder had it (wall clock)
    safe_entries_ns: list[int]  # every entry into SAFE (sim time), from /plant/diagnostics
    energy: list[float]  # the kinetic energy of every recorded sample from the first entry after the last command


def _safe_record(model: RobotModel, bag: Path) -> SafeRecord:
    from pnmpc_core.model import kinetic_energy

    messages = _bag_messages(bag)
    samples = _first_per_stamp(messages)
    commands = samples[topo.COMMAND.name]
    last = max(commands)
    entries = _safe_entries(messages.get(topo.PLANT_DIAGNOSTICS.name, []))
    js, odom = samples.get(topo.JOINT_STATES.name, {}), samples.get(topo.BASE_ODOM.name, {})
    after = [ns for ns in entries if ns > last]
    ws = model.create_workspace()
    energy = []
    if after:
        for ns in sorted(set(js) & set(odom)):
            if ns >= after[0]:
                q, v = m.state_from_msgs(model.layout, js[ns][1], odom[ns][1])
                energy.append(kinetic_energy(model, ws, q, v))
    return SafeRecord(last, commands[last][0], entries, energy)


def _check_fault_run(procs: Procs, tmp_path: Path, node: str, sig: signal.Signals, report: str, bound_s: float) -> None:
    """A realtime run with ``--record``; ``sig`` to ``node`` once the loop runs. The start script
    reports ``report`` within ``bound_s`` (plus SLACK_S). A SIGSTOP is met with the default
    policy (every node stopped at once, exit 1); after a SIGKILL the suite stays up
    (``--on-fault stay``) for STAY_S, then a Ctrl-C ends it with exit 1. Either way no process is
    left. Where the commands stop (:data:`COMMAND_CHAIN`), the plant is in SAFE within
    command_timeout_samples + 1 periods of the last one, and its kinetic energy does not rise from
    then on; elsewhere the commands go on after the fault."""
    bag = tmp_path / "bag"
    params = str(suite_params(tmp_path, REALTIME_TEST_TS_S))
    policy = ("--on-fault", "stay") if sig == signal.SIGKILL else ()
    run = ("--duration", "0", "--force")  # not --quiet: the status lines say when the loop runs
    args = (*run, "--mode", "realtime", "--params-file", params, "--record", str(bag), *policy)
    suite = _start(procs, my_domain(0), *args)
    suite.wait_line("nodes up", 90)
    # The loop runs, commands flow: a status line at t >= 1 s.
    assert wait_until(lambda: _sim_time(suite) >= 1.0, 60), suite.stdout[-2000:]
    pid = _nodes(procs)[node]
    t0, t0_ns = time.monotonic(), time.time_ns()
    os.kill(pid, sig)
    after = _wait_stderr(suite, report, bound_s + SLACK_S)  # bounded wait
    assert after is not None, suite.stderr
    if policy:
        time.sleep(STAY_S)
        assert suite.poll() is None, suite.stderr  # stayed up
        code = suite.interrupt(timeout=30)
    else:
        code = suite.wait(timeout=30)
    exited = time.monotonic() - t0
    assert code == 1, suite.stderr
    left = _nodes(procs)
    assert left == {}, left  # a stopped one too (SIGCONT + SIGINT, else SIGKILL)
    assert wait_until(lambda: procs.tagged() == [], 30), procs.tagged()  # the recorder too
    assert "Traceback" not in suite.stderr
    what = (
        f"{sig.name} {node} (realtime, {RATE}{', --on-fault stay' if policy else ''}): "
        f"{_line(suite, report)!r} {after:.2f} s after the signal; exit {code} {exited:.2f} s after it; "
        "processes left: 0"
    )
    if node == topo.PLANT:
        _report(what)
        return
    rec = _safe_record(RobotModel.from_yaml(CONFIG / "robot.yaml"), bag)
    before = [ns for ns in rec.safe_entries_ns if ns <= rec.last_command_ns]
    if node in COMMAND_CHAIN:
        entry = next((ns for ns in rec.safe_entries_ns if ns > rec.last_command_ns), None)
        assert entry is not None, f"no SAFE after the last command; {suite.stderr[-2000:]}"
        periods = (entry - rec.last_command_ns) / (REALTIME_TEST_TS_S * 1e9)
        timeout = 3  # the plant's command_timeout_samples default (nodes/parameters.py)
        assert 0 < periods <= timeout + 1, periods
        if sig == signal.SIGSTOP:  # a second of SAFE before the report: the start script said so
            assert f"{topo.PLANT} in SAFE" in suite.stderr
        e = np.array(rec.energy)
        assert len(e) >= 5, len(e)  # samples recorded in SAFE, before the plant stopped
        rises = np.diff(e) > 1e-9 * max(float(e[0]), 1e-12)
        assert not rises.any(), (e[:20], np.flatnonzero(rises))
        what += (
            f"; SAFE {periods:.0f} periods after the last command; kinetic energy over {len(e)} recorded "
            f"samples in SAFE {e[0]:.3g} J -> {e[-1]:.3g} J, never rising"
        )
    else:
        # The controller goes on commanding without this node: up to the stop.
        went_on_s = (rec.last_command_log_ns - t0_ns) * 1e-9
        assert went_on_s >= (0.5 if sig == signal.SIGSTOP else STAY_S - 0.5), went_on_s
        what += f"; commands went on for {went_on_s:.2f} s after the signal"
    if before:
        what += f"; {len(before)} SAFE entries before the fault (late commands)"
    _report(what)


@pytest.mark.dds
@pytest.mark.parametrize("node", topo.NODES)
def test_in_realtime_a_stopped_node_is_reported_hung_the_plant_holds_safe_and_the_suite_stops(
    procs: Procs, tmp_path, node: str
) -> None:
    """SIGSTOP: the process exists but is silent, and its DDS participant is frozen too. The
    report is due at most the status period and HUNG_AFTER_S (2 s) after the signal."""
    _check_fault_run(procs, tmp_path, node, signal.SIGSTOP, f"node hung: {node}", HUNG_BOUND_S)


@pytest.mark.dds
@pytest.mark.parametrize("node", topo.NODES)
def test_in_realtime_a_killed_node_is_reported_dead_the_plant_holds_safe_and_the_suite_stops(
    procs: Procs, tmp_path, node: str
) -> None:
    _check_fault_run(procs, tmp_path, node, signal.SIGKILL, f"node died: {node} (exit -9)", DEATH_BOUND_S)


@pytest.mark.dds
def test_with_on_fault_stay_a_hung_or_dead_node_is_reported_and_the_rest_stay_up(procs: Procs) -> None:
    args = ["--nodes", topo.KINEMATICS, topo.REFERENCE, "--duration", "0", "--quiet", "--force", "--on-fault", "stay"]
    suite = _start(procs, my_domain(2), *args)
    suite.wait_line("nodes up", 90)
    pids = _nodes(procs)
    os.kill(pids[topo.KINEMATICS], signal.SIGSTOP)
    assert _wait_stderr(suite, f"node hung: {topo.KINEMATICS}", HUNG_BOUND_S + SLACK_S) is not None, suite.stderr
    assert "staying up" in _line(suite, "node hung")
    os.kill(pids[topo.KINEMATICS], signal.SIGCONT)
    suite.wait_line(f"node back: {topo.KINEMATICS}", HUNG_BOUND_S + SLACK_S)
    os.kill(pids[topo.REFERENCE], signal.SIGKILL)
    assert _wait_stderr(suite, f"node died: {topo.REFERENCE}", DEATH_BOUND_S + SLACK_S) is not None
    assert suite.poll() is None  # still up
    assert set(_nodes(procs)) == {topo.KINEMATICS}
    code = suite.interrupt(timeout=30)
    assert code == 1, suite.stderr  # up to the end, but faults were seen
    assert _nodes(procs) == {}
    _report(f"--on-fault stay: SIGSTOP, SIGCONT, SIGKILL: reported hung, back, died; stayed up; Ctrl-C exit {code}")


@pytest.mark.dds
def test_a_start_script_watches_the_nodes_another_one_started(procs: Procs) -> None:
    """Two start scripts share a domain (``--nodes``, as on two hosts): each watches the other's
    nodes, is told when they are stopped on purpose, and reports them lost when they hang."""
    domain_id = my_domain(3)
    here = _start(procs, domain_id, "--nodes", topo.KINEMATICS, "--duration", "0", "--quiet")
    there = _start(procs, domain_id, "--nodes", topo.REFERENCE, "--duration", "0", "--quiet")
    watching = f"watching {topo.REFERENCE} (started elsewhere)"
    here.wait_line("nodes up", 90)
    there.wait_line("nodes up", 90)
    assert _wait_stdout(here, watching, 1, 30), here.stdout
    assert there.interrupt(timeout=30) == 0, there.stderr
    here.wait_line(f"{topo.REFERENCE} stopped by its start script elsewhere", 30)
    assert here.poll() is None  # a node stopped on purpose is no fault
    there = _start(procs, domain_id, "--nodes", topo.REFERENCE, "--duration", "0", "--quiet")
    there.wait_line("nodes up", 90)
    assert _wait_stdout(here, watching, 2, 30), here.stdout
    t0 = time.monotonic()
    os.kill(_nodes(procs)[topo.REFERENCE], signal.SIGSTOP)
    after = _wait_stderr(here, f"node lost: {topo.REFERENCE}", HUNG_BOUND_S + SLACK_S)  # bounded wait
    assert after is not None, here.stderr
    assert here.wait(timeout=30) == 1
    assert there.wait(timeout=30) == 1
    assert f"node hung: {topo.REFERENCE}" in there.stderr
    assert _nodes(procs) == {}
    _report(
        f"SIGSTOP of a node another start script started: {_line(here, 'node lost')!r} {after:.2f} s after "
        f"the signal (exit 1); {time.monotonic() - t0:.2f} s to both exits"
    )


# ---- command authority --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def clean_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A clean lockstep run of 1 s (--out), to compare the intruded ones with."""
    import subprocess

    out = tmp_path_factory.mktemp("clean") / "out"
    cmd = [PNMPC, "start", "--domain-id", str(my_domain(9)), "--localhost-only", "--duration", "1", "--quiet"]
    r = subprocess.run([*cmd, "--force", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return out


def _last_status(bag: Path, node: str) -> tuple[int, dict[str, str]]:
    """The stamp (the newest sample the node had handled) and the values of ``node``'s last
    /pnmpc/node_status in the bag (rosbags reads it, rclpy decodes)."""
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader

    from pnmpc_ros.bag.types import message_class

    last: tuple[int, dict[str, str]] = (0, {})
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == topo.NODE_STATUS.name]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = deserialize_message(bytes(raw), message_class(conn.msgtype))
            st = msg.status[0]
            if st.name == node:
                last = (m.from_stamp(msg.header.stamp), {kv.key: kv.value for kv in st.values})
    return last


@pytest.mark.dds
@pytest.mark.parametrize("name", ["intruder", topo.CONTROLLER])
def test_an_intruders_valid_commands_are_refused_counted_under_its_name_and_change_nothing(
    procs: Procs, tmp_path, clean_run: Path, name: str
) -> None:
    """Another process answers every sample before the controller can, with a well-formed
    command at every actuator's limit, for the whole run. The plant and the process model refuse
    every one (not signed with the run's key), under the intruder's name where it has one of its
    own; one that takes the controller's name is refused all the same."""
    domain_id = my_domain(9)
    intruder = procs.start([sys.executable, BAD_PUB, "intrude", "--name", name], env=ros_env(domain_id))
    intruder.wait_line("bad_pub up", 60)
    out, bag = tmp_path / "out", tmp_path / "bag"
    suite = _start(procs, domain_id, "--duration", "1", "--quiet", "--force", "--out", str(out), "--record", str(bag))
    assert suite.wait(timeout=300) == 0, suite.stderr
    assert intruder.interrupt(timeout=30) == 0, intruder.stderr
    said = json.loads(intruder.stdout.splitlines()[-1])
    sent, first = said["commands_sent"], said["first_ns"] // 2_000_000
    # The plant waits for its own readers, not for the intruder, which may match its writer some
    # samples into the run (up to 0.33 s seen): from its first sample on, it answered every one.
    assert 0 <= first <= 300, said  # in the loop for 0.4 s of the run at least
    assert sent >= 0.95 * (said["last_ns"] // 2_000_000 - first + 1), said
    with np.load(clean_run / "trajectory.npz") as a, np.load(out / "trajectory.npz") as b:
        # Compared where both recordings hold the sample: the start script's own recording may
        # miss a few on a loaded machine (it says how many are incomplete); the plant misses none.
        common, ia, ib = np.intersect1d(np.round(a["t"] * 1e9), np.round(b["t"] * 1e9), return_indices=True)
        assert len(common) >= 400, len(common)
        err = float(np.max(np.abs(a["ee_position"][ia] - b["ee_position"][ib])))
        assert np.array_equal(a["tau"][ia], b["tau"][ib])  # every applied torque the controller's
    assert err <= 1e-9, err
    reason = "unauthorised" if name == topo.CONTROLLER else f"unauthorised ({name})"
    # Counted in each node's last status in the bag (4 Hz), against the samples it had handled by
    # then (the loop runs on past --duration until the script stops it, and so does the intruder).
    # Until a node's graph shows the intruder (asked every 0.1 s while it names nobody), its refusals are
    # counted as plain "unauthorised": both are the intruder's.
    refused, handled = {}, {}
    prefix = f"rejected {topo.COMMAND.name} unauthorised"
    for n in (topo.PLANT, topo.PROCESS):
        stamp, values = _last_status(bag, n)
        refused[n] = sum(int(v) for k, v in values.items() if k.startswith(prefix))
        handled[n] = stamp // 2_000_000 - first  # since the intruder's first command
        assert handled[n] >= 100, (n, stamp)
        assert refused[n] >= 0.9 * handled[n], (n, refused[n], handled[n])
        assert int(values.get(f"rejected {topo.COMMAND.name} {reason}", 0)) >= 1, values  # under its name
    _report(
        f"intruder {name!r}: {sent} valid max-torque commands over a 1 s lockstep run (from sample {first}); refused "
        f"(plant {refused[topo.PLANT]} of {handled[topo.PLANT]} samples, process model {refused[topo.PROCESS]} "
        f"of {handled[topo.PROCESS]}, as {reason!r}); "
        f"trajectory equal to a clean run's over {len(common)} samples (max ee difference {err:.1e} m, torques "
        "identical)"
    )


# ---- process hygiene -----------------------------------------------------------------------------


@pytest.mark.dds
def test_the_nodes_end_when_their_start_script_is_killed(procs: Procs) -> None:
    suite = _start(procs, my_domain(4), *PER_NODE_RUN)
    suite.wait_line("nodes up", 90)
    assert len(_nodes(procs)) == len(topo.NODES)
    t0 = time.monotonic()
    suite.send_signal(signal.SIGKILL)
    # Bounded wait: gone within 2 s (the kernel's death signal, then each node's SIGTERM handler).
    gone = wait_until(lambda: _nodes(procs) == {}, ORPHAN_BOUND_S + SLACK_S, poll_s=0.02)
    after = time.monotonic() - t0
    assert gone, _nodes(procs)
    _report(f"SIGKILL of the start script: its {len(topo.NODES)} nodes gone {after:.2f} s after it")


#: The stall limit the watchdog tests give the script (script.STALL_S is 20 s).
TEST_STALL_S = 4.0


def _stalled_start(procs: Procs, *own: str) -> Proc:
    """A start script (the kinematics node alone) with the stall limit TEST_STALL_S; ``own``:
    stalled_start.py's options."""
    args = ("--domain-id", str(my_domain(1)), "--localhost-only", "--nodes", topo.KINEMATICS, "--duration", "0")
    return procs.start([sys.executable, STALLED_START, str(TEST_STALL_S), *own, "--", *args, "--quiet"])


def _state(pid: int) -> str:
    """The process's state letter in /proc (R, S, T for stopped, ...)."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    return stat[stat.rindex(")") + 2]


@pytest.mark.dds
def test_a_start_script_whose_main_thread_hangs_ends_with_every_threads_stack_and_its_nodes_end(
    procs: Procs,
) -> None:
    """A call into rclpy that never returns holds the GIL, so no Python watchdog could run:
    faulthandler's can, and ends the script; the lifeline ends its nodes."""
    suite = _stalled_start(procs, "--hang")
    suite.wait_line("nodes up", 90)
    t0 = time.monotonic()
    code = suite.wait(timeout=TEST_STALL_S + 1.0 + SLACK_S)  # armed at most a second before the hang
    after = time.monotonic() - t0
    assert code == 1, suite.stderr
    assert f"Timeout (0:00:{TEST_STALL_S:02.0f})!" in suite.stderr, suite.stderr
    assert "hanging_poll" in suite.stderr, suite.stderr  # the stack names where it hung
    assert wait_until(lambda: procs.tagged() == [], ORPHAN_BOUND_S + SLACK_S), procs.tagged()
    _report(
        f"a start script hung in its watch: ended {after:.2f} s after the hang (limit {TEST_STALL_S:g} s), "
        "every thread's stack on stderr, its node gone"
    )


@pytest.mark.dds
def test_a_start_script_stopped_by_ctrl_z_beyond_its_stall_limit_is_not_taken_for_hung(procs: Procs) -> None:
    suite = _stalled_start(procs)
    suite.wait_line("nodes up", 90)
    suite.send_signal(signal.SIGTSTP)
    assert wait_until(lambda: _state(suite.pid) == "T", 10), _state(suite.pid)
    time.sleep(TEST_STALL_S + 2.0)
    assert suite.poll() is None, suite.stderr
    assert _state(suite.pid) == "T", suite.stderr  # still stopped
    suite.send_signal(signal.SIGCONT)
    time.sleep(2.0)
    assert suite.poll() is None, suite.stderr
    assert "Timeout" not in suite.stderr, suite.stderr
    assert suite.interrupt(timeout=30) == 0, suite.stderr


@pytest.mark.dds
def test_the_recorder_finishes_its_bag_and_ends_when_its_start_script_is_killed(procs: Procs, tmp_path) -> None:
    from rosbags.rosbag2 import Reader

    bag = tmp_path / "b"
    suite = _start(procs, my_domain(5), "--nodes", topo.REFERENCE, *PER_NODE_RUN, "--record", str(bag))
    suite.wait_line("nodes up", 90)
    time.sleep(1.0)  # a few node statuses in the bag
    t0 = time.monotonic()
    suite.send_signal(signal.SIGKILL)
    # Bounded wait: gone within 2 s, as the nodes.
    assert wait_until(lambda: procs.tagged() == [], ORPHAN_BOUND_S + SLACK_S, poll_s=0.02), procs.tagged()
    gone = time.monotonic() - t0
    # The death signal is SIGTERM, which the recorder takes as a stop: the summary is written,
    # so rosbags (which refuses a bag without one) opens it.
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts.get(topo.NODE_STATUS.name, 0) >= 1, counts
    _report(
        f"SIGKILL of a start script with --record: its node and recorder gone {gone:.2f} s after it; "
        f"the bag finished (rosbags opens it: {sum(counts.values())} messages)"
    )


@pytest.mark.dds
def test_ctrl_c_stops_a_start_script_started_with_sigint_ignored(procs: Procs) -> None:
    """A shell starts a background job (`pnmpc start ... &`) with SIGINT ignored."""
    cmd = f"trap '' INT; exec {PNMPC} start --domain-id {my_domain(6)} --localhost-only {' '.join(PER_NODE_RUN)}"
    suite = procs.start(["sh", "-c", cmd])
    suite.wait_line("nodes up", 90)
    code = suite.interrupt(timeout=30)
    assert code == 0, suite.stderr
    assert _nodes(procs) == {}
    assert "Traceback" not in suite.stderr
    _report(f"SIGINT to a start script started with SIGINT ignored: exit {code}, no process left")


@pytest.mark.dds
def test_a_second_start_on_a_busy_domain_is_refused_naming_the_nodes_and_force_overrides(procs: Procs) -> None:
    domain_id = my_domain(7)
    first = _start(procs, domain_id, "--nodes", topo.KINEMATICS, topo.REFERENCE, "--duration", "0", "--quiet")
    first.wait_line("nodes up", 90)
    second = procs.run([PNMPC, "start", "--domain-id", str(domain_id), "--localhost-only", "--quiet"], timeout=60)
    assert second.returncode == 2, second.stderr
    refusal = _line(second, "already running")
    named = refusal.split("pnmpc start: error: ")[1].split(" already running")[0].split(", ")
    assert set(named) <= {topo.KINEMATICS, topo.REFERENCE}, refusal  # those seen in the discovery time
    assert f"already running on ROS domain {domain_id}" in refusal
    assert "--force" in refusal
    assert set(_nodes(procs)) == {topo.KINEMATICS, topo.REFERENCE}  # none started by the second
    forced = _start(procs, domain_id, "--nodes", topo.KINEMATICS, "--duration", "0", "--quiet", "--force")
    forced.wait_line("nodes up", 90)
    assert forced.interrupt(timeout=30) == 0, forced.stderr
    assert first.interrupt(timeout=30) == 0, first.stderr
    assert _nodes(procs) == {}
    _report(f"second start on a busy domain: exit 2, {refusal!r}; with --force: up, Ctrl-C exit 0")


# ---- a robust monitor -----------------------------------------------------------------------------


@pytest.mark.dds
def test_the_start_script_survives_malformed_diagnostics_and_clock_and_counts_them(procs: Procs, tmp_path) -> None:
    """A plant alone (it waits at sample 0 for a command that never comes), not on sim time (the
    bad /clock is for the start script's monitor alone; what a node makes of one is the nodes'
    matter), and a helper publishing bad /clock, /diagnostics and /pnmpc/node_status. Were a
    /clock 1e6 s ahead believed, the run would end at once (sim time past --duration): it must not."""
    domain_id = my_domain(8)
    params = _params(tmp_path, {"/**": {"use_sim_time": False}})
    suite = _start(
        procs, domain_id, "--nodes", topo.PLANT, "--duration", "0.4", "--force", "--params-file", str(params)
    )
    suite.wait_line("nodes up", 90)
    bad = procs.start([sys.executable, BAD_PUB, "clock-diag", "--rounds", "20"], env=ros_env(domain_id))
    assert bad.wait(timeout=90) == 0, bad.stderr
    sent = json.loads(bad.stdout.splitlines()[-1])
    line = suite.wait_line("malformed", 30)  # the next status line counts them
    assert suite.poll() is None, suite.stderr  # still running: nothing ended it
    # The bad clock was not believed (the line may begin "plant stalled": it waits for a command).
    assert "t =   0.000 s" in line, line
    code = suite.interrupt(timeout=30)
    assert code == 0, suite.stderr
    assert "Traceback" not in suite.stderr
    final = suite.stdout.strip().splitlines()[-1]
    assert "t =   0.000 s" in final, final
    counted = int(final.rsplit("malformed", 1)[1])
    # Every bad node status is read (reliable, acknowledged before the helper left); of /clock
    # (best effort, keep last 1) and /diagnostics (the newest, once a second) some are.
    assert counted > sent["node_status"], (counted, sent)
    _report(f"malformed /clock, /diagnostics, /pnmpc/node_status {sent}: start script up, {final!r}, Ctrl-C exit 0")


@pytest.mark.dds
def test_start_out_survives_recorded_commands_the_plant_refuses(procs: Procs, tmp_path) -> None:
    """A helper answers every 5th sample with a malformed command and an empty /diagnostics of
    its stamp: the plant refuses the commands, the start script's recording holds them, and the
    outputs are written from the usable ones (before, either one ended the run)."""
    domain_id = my_domain(9)
    bad = procs.start([sys.executable, BAD_PUB, "answer-samples", "--every", "5"], env=ros_env(domain_id))
    bad.wait_line("bad_pub up", 60)
    out = tmp_path / "run"
    suite = _start(procs, domain_id, "--duration", "1.0", "--quiet", "--force", "--out", str(out))
    assert suite.wait(timeout=150) == 0, suite.stderr
    assert bad.interrupt(timeout=30) == 0, bad.stderr
    seen = json.loads(bad.stdout.splitlines()[-1])
    metrics = json.loads((out / "metrics.json").read_text())
    assert seen["answered_samples"] >= 20, seen
    plant = seen["plant_diagnostics"]
    rejected = sum(int(v) for k, v in plant.items() if k.startswith("rejected") and v.isdigit())
    assert rejected >= 1, seen  # the plant refused them
    # A run was recorded and written. (How many of its 501 samples the monitor took depends on
    # the machine's load: its reader falls behind the lockstep loop, whose writers keep 100; the
    # samples with a malformed message all had a usable one too, so none is incomplete for it.)
    assert metrics["samples"] >= 100, metrics["samples"]
    _report(
        f"a malformed command and an empty /diagnostics for {seen['answered_samples']} of "
        f"{seen['samples_seen']} samples, the plant rejected {rejected}: --out written, exit 0, "
        f"{metrics['samples']} samples, {metrics['incomplete_samples']} incomplete"
    )


# ---- a node that refuses to start ---------------------------------------------------------------


def test_a_bad_params_file_is_refused_before_any_node_starts(tmp_path, capsys) -> None:
    """check_params_file, with the script's own -p overrides: one line naming the file, the node
    and the parameter, exit 2, before DDS (so in-process, not marked dds)."""
    params = _params(tmp_path, {topo.CONTROLLER: {"horizon": 0}})
    assert main(["--params-file", str(params), "--localhost-only"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == (
        f"pnmpc start: error: {params}: node {topo.CONTROLLER}: parameter horizon: must be an integer >= 1, got 0"
    ), err


@pytest.mark.dds
def test_a_node_refusing_to_start_ends_the_run_with_its_one_error_and_exit_2(procs: Procs, tmp_path) -> None:
    """The controller's config passes the start script's check of the params file, and is broken
    before the node reads it (a node takes a second or more to import; the file is replaced as
    soon as the node's process exists): the controller refuses; the other four are stopped
    while they start (importing, or building their models), quietly."""
    good = (CONFIG / "controller.yaml").read_text()
    ctl_file = tmp_path / "controller.yaml"
    ctl_file.write_text(good)
    broken = tmp_path / "broken.yaml"
    broken.write_text(yaml.safe_dump({**yaml.safe_load(good), "horizon": -3}))
    params = _params(tmp_path, {topo.CONTROLLER: {"controller_config": str(ctl_file)}})
    cmd = [
        PNMPC,
        "start",
        "--domain-id",
        str(my_domain(0)),
        "--localhost-only",
        "--force",
        "--params-file",
        str(params),
    ]
    run = procs.start(cmd)
    assert wait_until(lambda: topo.CONTROLLER in _nodes(procs), 60, poll_s=0.01), run.stderr
    broken.replace(ctl_file)  # at once (a rename), so the node reads one file or the other
    assert run.wait(timeout=120) == 2, run.stderr
    # Besides the one error, at most the script's progress note when the start takes over 5 s (a
    # loaded machine): no traceback, no KeyboardInterrupt, nothing killed.
    lines = [ln for ln in run.stderr.splitlines() if ln.strip() and not ln.startswith("pnmpc start: waiting for ")]
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith(f"{topo.CONTROLLER}: refusing to start: {ctl_file}: horizon"), lines
    assert _nodes(procs) == {}
    _report(f"a node refusing to start: exit 2, stderr exactly {lines[0]!r}, no process left")
