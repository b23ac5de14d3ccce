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
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from conftest import CONFIG, Proc, Procs, ros_env, wait_until
from pnmpc_core.model import RobotModel
from pnmpc_ros.start.monitor import HUNG_AFTER_S, Liveness, plausible_stamp
from pnmpc_ros.start.script import main
from pnmpc_ros.wiring import messages as m
from pnmpc_ros.wiring import topology as topo
from pnmpc_ros.wiring.run_arrays import run_arrays, run_topics

pytestmark = pytest.mark.faults

PNMPC = shutil.which("pnmpc") or str(Path(sys.executable).with_name("pnmpc"))
BAD_PUB = Path(__file__).parent / "helpers" / "bad_pub.py"
#: What a bounded wait allows beyond the figure it checks: a loaded 2-core machine (other test
#: runs, five Python nodes of the suite) may delay any process by a second or more.
SLACK_S = 3.0
#: "reported hung within 1 s" beyond the status period: a SIGSTOP lands anywhere in a period, so
#: the report comes at most period + 1 s after it.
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
    assert r.text == f"node hung: {topo.CONTROLLER} (no status for 2.0 s)"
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


# ---- liveness over DDS: hung and dead nodes -----------------------------------------------------


@pytest.mark.dds
@pytest.mark.parametrize("node", topo.NODES)
def test_a_stopped_node_is_reported_hung_and_the_suite_stops_leaving_no_process(procs: Procs, node: str) -> None:
    """SIGSTOP: the process exists but is silent, and its DDS participant is frozen too."""
    suite = _start(procs, my_domain(0), *PER_NODE_RUN)
    suite.wait_line("nodes up", 90)
    pid = _nodes(procs)[node]
    t0 = time.monotonic()
    os.kill(pid, signal.SIGSTOP)
    # Bounded wait: the report is due at most period + 1 s after the SIGSTOP, plus SLACK_S.
    after = _wait_stderr(suite, f"node hung: {node}", HUNG_BOUND_S + SLACK_S)
    assert after is not None, suite.stderr
    code = suite.wait(timeout=30)
    exited = time.monotonic() - t0
    assert code == 1, suite.stderr
    left = _nodes(procs)
    assert left == {}, left  # the hung one too (SIGCONT + SIGINT, else SIGKILL)
    assert "Traceback" not in suite.stderr
    _report(
        f"SIGSTOP {node}: {_line(suite, 'node hung')!r} {after:.2f} s after the signal; "
        f"exit {code} {exited:.2f} s after it; processes left: {len(left)}"
    )


@pytest.mark.dds
@pytest.mark.parametrize("node", topo.NODES)
def test_a_killed_node_is_reported_dead_and_the_suite_stops_leaving_no_process(procs: Procs, node: str) -> None:
    suite = _start(procs, my_domain(1), *PER_NODE_RUN)
    suite.wait_line("nodes up", 90)
    pid = _nodes(procs)[node]
    t0 = time.monotonic()
    os.kill(pid, signal.SIGKILL)
    after = _wait_stderr(suite, f"node died: {node} (exit -9)", DEATH_BOUND_S + SLACK_S)  # bounded wait
    assert after is not None, suite.stderr
    code = suite.wait(timeout=30)
    exited = time.monotonic() - t0
    assert code == 1, suite.stderr
    left = _nodes(procs)
    assert left == {}, left
    _report(
        f"SIGKILL {node}: {_line(suite, 'node died')!r} {after:.2f} s after the signal; "
        f"exit {code} {exited:.2f} s after it; processes left: {len(left)}"
    )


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


@pytest.mark.dds
def test_the_recorder_ends_when_its_start_script_is_killed(procs: Procs, tmp_path) -> None:
    recorder = Path(__file__).parents[1] / "src" / "pnmpc_ros" / "bag" / "recorder.py"
    if "die_with_parent" not in recorder.read_text():
        pytest.skip("src/pnmpc_ros/bag/recorder.py does not call pnmpc_ros.lifeline.die_with_parent yet")
    suite = _start(procs, my_domain(5), "--nodes", topo.REFERENCE, *PER_NODE_RUN, "--record", str(tmp_path / "b"))
    suite.wait_line("nodes up", 90)
    t0 = time.monotonic()
    suite.send_signal(signal.SIGKILL)
    # Bounded wait: gone within 2 s, as the nodes.
    assert wait_until(lambda: procs.tagged() == [], ORPHAN_BOUND_S + SLACK_S, poll_s=0.02), procs.tagged()
    _report(
        f"SIGKILL of a start script with --record: its node and recorder gone {time.monotonic() - t0:.2f} s after it"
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
    assert line.startswith("t =   0.000 s"), line  # the bad clock was not believed
    code = suite.interrupt(timeout=30)
    assert code == 0, suite.stderr
    assert "Traceback" not in suite.stderr
    final = suite.stdout.strip().splitlines()[-1]
    assert final.startswith("t =   0.000 s"), final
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
    lines = [ln for ln in run.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, run.stderr  # no traceback, no KeyboardInterrupt, nothing killed
    assert lines[0].startswith(f"{topo.CONTROLLER}: refusing to start: {ctl_file}: horizon"), lines
    assert _nodes(procs) == {}
    _report(f"a node refusing to start: exit 2, stderr exactly {lines[0]!r}, no process left")
