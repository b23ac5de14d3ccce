"""Fault injection over real DDS: 10,000 hypothesis-generated bad messages on each topic the nodes
subscribe to, published by another process while the suite runs, in lockstep and in realtime.

The messages are malformed (NaN, Inf, wrong sizes, names, frames, spacing, non-unit quaternions,
empty or ragged windows) or stamped where no sample can be (negative, or 10^6 s ahead), so that
each is bad whenever it arrives; the aimed ones (stale, duplicate, just too far ahead) are in
test_node_faults.py, where the loop can be stopped between samples. The topics the nodes take
serialised also get byte strings that are no message of their type (cut short, or random).
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock

from conftest import HELPERS, domain
from pnmpc_core.model import RobotModel, initial_task_pose
from pnmpc_ros.wiring import messages as m
from pnmpc_ros.wiring import topology as topo

pytestmark = [pytest.mark.dds, pytest.mark.faults]

PNMPC = shutil.which("pnmpc") or str(Path(sys.executable).with_name("pnmpc"))
PER_TOPIC = 10_000
TOPICS = (topo.COMMAND, topo.JOINT_STATES, topo.BASE_ODOM, topo.MODEL_OUTPUT, topo.REFERENCE_TOPIC, topo.CLOCK_TOPIC)
FAR = 10**15  # ns: 10^6 s, past any run
#: The topics the nodes subscribe to serialised, and how many undecodable byte strings each gets.
RAW_TOPICS = (topo.COMMAND, topo.JOINT_STATES, topo.BASE_ODOM, topo.MODEL_OUTPUT)
JUNK_PER_TOPIC = 200


def _templates(model: RobotModel) -> dict[str, Any]:
    lay = model.layout
    q, v = model.initial_state()
    mu = initial_task_pose(model)
    n = lay.n_task
    window = m.reference_msg(lay, 0, 2_000_000, np.tile(mu, (31, 1)), np.zeros((31, n)), np.zeros((31, n)))
    return {
        topo.COMMAND.name: m.command_msg(lay, 0, np.zeros(lay.n_v)),
        topo.JOINT_STATES.name: m.joint_state_msg(lay, 0, q[7:], v[6:], np.zeros(lay.n_v - 6)),
        topo.BASE_ODOM.name: m.odom_msg(0, q[:7], v[:6]),
        topo.MODEL_OUTPUT.name: m.task_vector_msg(lay, 0, mu, np.zeros(n)),
        topo.REFERENCE_TOPIC.name: window,
    }


@st.composite
def bad_message(draw: st.DrawFn, templates: dict[str, Any], topic: topo.Topic) -> Any:
    if topic is topo.CLOCK_TOPIC:
        stamp = draw(st.one_of(st.integers(-FAR, -1), st.integers(FAR, 2 * FAR)))
        return Clock(clock=m.to_stamp(stamp))
    msg = deserialize_message(serialize_message(templates[topic.name]), type(templates[topic.name]))  # a copy
    msg.header.stamp = m.to_stamp(draw(st.integers(0, 2_000_000_000)))
    kind = draw(st.sampled_from(["far", "negative", "nan", "size", "name", "frame"]))
    bad = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    if kind == "far":
        msg.header.stamp = m.to_stamp(draw(st.integers(FAR, 2 * FAR)))
    elif kind == "negative":
        msg.header.stamp = m.to_stamp(-draw(st.integers(1, FAR)))
    elif kind == "frame":
        msg.header.frame_id = "map"
        if topic is topo.MODEL_OUTPUT or topic is topo.COMMAND or topic is topo.REFERENCE_TOPIC:
            msg.header.stamp = m.to_stamp(-1)  # these carry no frame rule: the stamp spoils them
    elif topic is topo.BASE_ODOM:
        if kind == "nan":
            msg.twist.twist.angular.y = bad
        else:
            msg.pose.pose.orientation.w = 2.0  # not a unit quaternion
    elif topic is topo.REFERENCE_TOPIC:
        if kind == "nan":
            p = msg.points[draw(st.integers(0, 30))]
            values = list(p.accelerations)
            values[draw(st.integers(0, len(values) - 1))] = bad
            p.accelerations = values
        elif kind == "size":
            msg.points = [] if draw(st.booleans()) else [*msg.points[:-1], type(msg.points[0])()]
        else:
            msg.joint_names = list(reversed(msg.joint_names))
    else:
        field = "effort" if topic is topo.COMMAND else "position"
        values = list(getattr(msg, field))
        if kind == "nan":
            values[draw(st.integers(0, len(values) - 1))] = bad
            setattr(msg, field, values)
        elif kind == "size":
            setattr(msg, field, values * draw(st.sampled_from([0, 2, 100])))
        else:
            names = list(msg.name)
            names[draw(st.integers(0, len(names) - 1))] = draw(st.sampled_from(["", "elbow", "base_x "]))
            msg.name = names
    return msg


@pytest.fixture(scope="module")
def fuzz_file(tmp_path_factory: pytest.TempPathFactory, model: RobotModel) -> Path:
    """PER_TOPIC bad messages for each topic, drawn by hypothesis, serialized as JSON lines."""
    templates = _templates(model)
    lines: list[str] = []
    count: Counter[str] = Counter()
    per_example = 20

    @settings(
        max_examples=PER_TOPIC // per_example,
        phases=[Phase.generate],
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(st.data())
    def draw(data: st.DataObject) -> None:
        for topic in TOPICS:
            for _ in range(per_example):
                msg = data.draw(bad_message(templates, topic))
                lines.append(json.dumps({"topic": topic.name, "type": topic.type, "cdr": serialize_message(msg).hex()}))
                count[topic.name] += 1

    draw()
    for topic in TOPICS:
        assert count[topic.name] >= PER_TOPIC
    # Bytes that are no message of the type, on the topics the nodes take serialised (and
    # decode themselves, pnmpc_ros.wiring.messages): cut short, or random.
    junk_rng = np.random.default_rng(1)
    for topic in RAW_TOPICS:
        good = serialize_message(templates[topic.name])
        for k in range(JUNK_PER_TOPIC):
            cut = (
                good[: int(junk_rng.integers(0, len(good) - 8))]
                if k % 2
                else junk_rng.bytes(int(junk_rng.integers(0, 900)))
            )
            lines.append(json.dumps({"topic": topic.name, "type": topic.type, "cdr": cut.hex()}))
    path = tmp_path_factory.mktemp("fuzz") / "messages.jsonl"
    rng = np.random.default_rng(0)  # interleave the topics
    order = rng.permutation(len(lines))
    path.write_text("\n".join(lines[i] for i in order) + "\n")
    return path


def _run(procs: Any, out: Path, *args: str, fuzz: Path | None) -> tuple[int, str, str]:
    """A run of the suite; with ``fuzz``, the bad messages are published once the loop runs, and
    the suite is stopped (Ctrl-C) once they are all out."""
    cmd = [PNMPC, "start", "--domain-id", str(domain(19)), "--localhost-only", "--out", str(out), *args]
    suite = procs.start(cmd)
    if fuzz is None:
        return suite.wait(300), suite.stderr, ""
    # The loop runs: every node has handled a sample, time has begun. (The status line is printed
    # before that too, "fallbacks 0 of 0": a node that has handled nothing takes its first sample
    # from whoever sends one, docs/reliability.md.)
    while not re.search(r"fallbacks \d+ of [1-9]", suite.wait_line("fallbacks", 90)):
        pass
    fuzzer = procs.start([sys.executable, str(HELPERS / "fuzz_pub.py"), str(fuzz)], env=_env())
    fuzzer.wait_line("published", 300)
    return suite.interrupt(60), suite.stderr, fuzzer.stdout


def _env() -> dict[str, str]:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain(19)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def _refused(stderr: str) -> dict[str, int]:
    """The highest refusal count each node logged per topic (nodes log at most once a second)."""
    out: dict[str, int] = {}
    for node, topic, n in re.findall(r"\[(\w+)\]: refused a message on (\S+) \(\w[\w ]*?, (\d+) so far\)", stderr):
        out[f"{node} {topic}"] = max(out.get(f"{node} {topic}", 0), int(n))
    return out


def test_bad_messages_over_dds_change_nothing_in_lockstep(tmp_path, procs, fuzz_file) -> None:
    clean, fuzzed = tmp_path / "clean", tmp_path / "fuzzed"
    code, _, _ = _run(procs, clean, "--duration", "4", "--quiet", fuzz=None)
    assert code == 0
    code, stderr, published = _run(procs, fuzzed, "--duration", "0", fuzz=fuzz_file)
    assert code == 0, stderr[-3000:]
    assert "Traceback" not in stderr
    refused = _refused(stderr)
    print(f"fuzz publisher: {published.strip()}; refusals logged: {refused}")
    assert any(k.startswith(topo.CONTROLLER) for k in refused), refused
    # The recording is the start script's own reader, which the flood can leave whole samples
    # behind: the writers keep 100, and a starved reader, or one waiting for a lost packet to be
    # sent again, falls that far behind (CI: 27 samples of 2028). The loop loses none. So the runs
    # are compared at every sample both recordings hold, and the recording says what it lost.
    missing = json.loads((fuzzed / "metrics.json").read_text())["missing_samples"]
    print(f"fuzzed run: {missing} samples missing from its recording")
    with np.load(clean / "trajectory.npz") as a, np.load(fuzzed / "trajectory.npz") as b:
        assert len(a["t"]) == 2001, len(a["t"])  # the clean run, 4 s, whole
        common, ia, ib = np.intersect1d(a["t"], b["t"], assume_unique=True, return_indices=True)
        assert len(common) >= 500, len(common)  # a second of the run, at least, to compare
        err = float(np.max(np.abs(a["ee_position"][ia] - b["ee_position"][ib])))
        assert np.array_equal(a["tau"][ia], b["tau"][ib])  # every applied torque the controller's
        assert np.all(np.isfinite(b["q"]))
        assert np.all(np.isfinite(b["tau"]))
    assert err <= 1e-9, err


def test_bad_messages_over_dds_leave_the_realtime_loop_running(tmp_path, procs, fuzz_file) -> None:
    """The default 500 Hz, beyond this machine's two cores, under a flood of 2,000 bad messages a
    second: a node may then miss its 1 s heartbeat (the start script says hung or starved). With
    --on-fault stay the suite stays up; what must hold is that no node dies and nothing bad is used."""
    out = tmp_path / "rt"
    args = ("--mode", "realtime", "--duration", "0", "--on-fault", "stay")
    code, stderr, published = _run(procs, out, *args, fuzz=fuzz_file)
    faults = re.findall(r"pnmpc start: (node \w+): (\w+)", stderr)
    assert all(kind in ("node hung", "node starved") for kind, _ in faults), faults
    assert code == (1 if any(kind == "node hung" for kind, _ in faults) else 0), stderr[-3000:]
    assert "Traceback" not in stderr
    assert "node died" not in stderr
    refused = _refused(stderr)
    print(f"fuzz publisher: {published.strip()}; refusals logged: {refused}; start script's reports: {faults}")
    assert refused
    with np.load(out / "trajectory.npz") as z:
        assert len(z["t"]) > 0
        assert np.all(np.isfinite(z["q"]))
        assert np.all(np.isfinite(z["tau"]))
