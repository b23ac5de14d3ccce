"""The serialised messages of the hot path (pnmpc_ros.wiring.cdr) are the messages that
pnmpc_ros.wiring.messages builds, as rclpy and as rosbags (an independent CDR decoder) read them."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message

from pnmpc_core.description import default_config_dir
from pnmpc_core.model import RobotModel
from pnmpc_core.plan import Plan
from pnmpc_ros.wiring import cdr
from pnmpc_ros.wiring import messages as m
from pnmpc_ros.wiring import topology as topo
from pnmpc_ros.wiring.authority import CommandAuthority, new_key

LAYOUT = RobotModel.from_yaml(default_config_dir() / "robot.yaml").layout
N_J = len(LAYOUT.joint_names)
N_TASK = LAYOUT.n_task

stamps = st.integers(min_value=0, max_value=2**31 * 1_000_000_000 - 1)
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


def vectors(n: int) -> st.SearchStrategy[np.ndarray]:
    return st.lists(finite, min_size=n, max_size=n).map(lambda x: np.array(x, dtype=float))


def _rosbags_decode(raw: bytes, type_name: str) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(raw, type_name)


def _same(raw: bytes, msg: Any, type_name: str) -> None:
    """rclpy decodes ``raw`` to ``msg``, and rosbags decodes it to the same fields."""
    back = deserialize_message(raw, type(msg))
    assert back == msg
    theirs = _rosbags_decode(raw, type_name)
    assert theirs.header.stamp.sec == msg.header.stamp.sec
    assert theirs.header.stamp.nanosec == msg.header.stamp.nanosec
    assert theirs.header.frame_id == msg.header.frame_id


@settings(max_examples=60, deadline=None)
@given(ns=stamps, q=vectors(N_J), v=vectors(N_J), tau=vectors(N_J))
def test_the_serialised_joint_state_is_the_message(ns: int, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> None:
    raw = m.joint_state_cdr(LAYOUT, ns, q, v, tau)
    _same(raw, m.joint_state_msg(LAYOUT, ns, q, v, tau), "sensor_msgs/msg/JointState")
    theirs = _rosbags_decode(raw, "sensor_msgs/msg/JointState")
    assert list(theirs.name) == list(LAYOUT.joint_names)
    assert np.array_equal(theirs.position, q)
    assert np.array_equal(theirs.velocity, v)
    assert np.array_equal(theirs.effort, tau)


@settings(max_examples=60, deadline=None)
@given(ns=stamps, pose=vectors(7), twist=vectors(6))
def test_the_serialised_odometry_is_the_message(ns: int, pose: np.ndarray, twist: np.ndarray) -> None:
    raw = m.odom_cdr(ns, pose, twist)
    _same(raw, m.odom_msg(ns, pose, twist), "nav_msgs/msg/Odometry")
    theirs = _rosbags_decode(raw, "nav_msgs/msg/Odometry")
    assert theirs.child_frame_id == topo.BASE_FRAME
    p, o = theirs.pose.pose.position, theirs.pose.pose.orientation
    assert np.array_equal([p.x, p.y, p.z, o.x, o.y, o.z, o.w], pose)
    t = theirs.twist.twist
    assert np.array_equal([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z], twist)
    assert not theirs.pose.covariance.any()
    assert not theirs.twist.covariance.any()


@settings(max_examples=40, deadline=None)
@given(ns=stamps, position=vectors(3), quat=vectors(4), force=vectors(3), frame=st.text(max_size=12))
def test_the_serialised_pose_wrench_and_clock_are_the_messages(
    ns: int, position: np.ndarray, quat: np.ndarray, force: np.ndarray, frame: str
) -> None:
    _same(m.pose_cdr(ns, frame, position, quat), m.pose_msg(ns, frame, position, quat), "geometry_msgs/msg/PoseStamped")
    _same(m.wrench_cdr(ns, force), m.wrench_msg(ns, force), "geometry_msgs/msg/WrenchStamped")
    from rosgraph_msgs.msg import Clock

    assert deserialize_message(m.clock_cdr(ns), Clock) == Clock(clock=m.to_stamp(ns))
    theirs = _rosbags_decode(m.clock_cdr(ns), "rosgraph_msgs/msg/Clock")
    assert (theirs.clock.sec, theirs.clock.nanosec) == divmod(ns, 1_000_000_000)


@settings(max_examples=40, deadline=None)
@given(ns=stamps, mu=vectors(N_TASK), mud=vectors(N_TASK), empty=st.booleans())
def test_the_serialised_task_vector_is_the_message(ns: int, mu: np.ndarray, mud: np.ndarray, empty: bool) -> None:
    pos, vel = (None, None) if empty else (mu, mud)
    _same(
        m.task_vector_cdr(LAYOUT, ns, pos, vel), m.task_vector_msg(LAYOUT, ns, pos, vel), "sensor_msgs/msg/JointState"
    )


@pytest.mark.parametrize("keyed", [False, True])
@settings(max_examples=30, deadline=None)
@given(ns=stamps, tau=vectors(N_J + 6))
def test_the_serialised_command_is_the_signed_message_and_verifies(keyed: bool, ns: int, tau: np.ndarray) -> None:
    authority = CommandAuthority(bytes.fromhex(new_key()) if keyed else None)
    for topic in (topo.COMMAND.name, topo.SERVO_COMMAND.name):
        raw = authority.command_cdr(LAYOUT, ns, tau, topic)
        msg = authority.sign(m.command_msg(LAYOUT, ns, tau), topic)
        _same(raw, msg, "sensor_msgs/msg/JointState")
        back = deserialize_message(raw, type(msg))
        assert authority.verify(back, topic) == ""
        other = topo.SERVO_COMMAND.name if topic == topo.COMMAND.name else topo.COMMAND.name
        assert authority.verify(back, other) == ("signed with another key, or altered" if keyed else "")


@pytest.mark.parametrize("keyed", [False, True])
@settings(max_examples=30, deadline=None)
@given(
    t=st.integers(min_value=0, max_value=10**6).map(lambda k: k * 0.002),
    blocking=st.lists(st.integers(min_value=1, max_value=6), min_size=1, max_size=4).map(tuple),
    data=st.data(),
)
def test_the_serialised_plan_is_the_signed_message_and_parses_back(
    keyed: bool, t: float, blocking: tuple[int, ...], data: st.DataObject
) -> None:
    du = np.array([data.draw(vectors(N_TASK)) for _ in blocking])
    plan = Plan(t=t, sample_time_s=0.002, blocking=blocking, du=du, a_b=data.draw(vectors(N_TASK)))
    authority = CommandAuthority(bytes.fromhex(new_key()) if keyed else None)
    raw = authority.plan_cdr(LAYOUT, plan)
    msg = authority.sign(m.plan_msg(LAYOUT, plan), topo.PLAN.name)
    _same(raw, msg, "trajectory_msgs/msg/JointTrajectory")
    back = deserialize_message(raw, type(msg))
    assert authority.verify(back, topo.PLAN.name) == ""
    parsed = m.parse_plan(LAYOUT, back, 2_000_000)
    assert m.stamp_ns(parsed.t) == m.stamp_ns(plan.t)
    assert parsed.blocking == plan.blocking
    assert np.array_equal(parsed.du, plan.du)
    assert np.array_equal(parsed.a_b, plan.a_b)
    theirs = _rosbags_decode(raw, "trajectory_msgs/msg/JointTrajectory")
    assert len(theirs.points) == len(blocking) + 1
    assert np.array_equal(theirs.points[0].effort, plan.du[0])


@settings(max_examples=60, deadline=None)
@given(
    ns=stamps,
    level=st.integers(min_value=0, max_value=3),
    name=st.text(max_size=20),
    message=st.text(max_size=40),
    values=st.lists(st.tuples(st.text(max_size=15), st.one_of(finite, st.integers(), st.text(), st.booleans()))),
)
def test_the_serialised_diagnostics_are_the_message(
    ns: int, level: int, name: str, message: str, values: list[tuple[str, object]]
) -> None:
    raw = m.diagnostics_cdr(ns, name, level, message, values)
    _same(raw, m.diagnostics_msg(ns, name, level, message, values), "diagnostic_msgs/msg/DiagnosticArray")
    theirs = _rosbags_decode(raw, "diagnostic_msgs/msg/DiagnosticArray")
    texts = [(k, m.diagnostic_value_text(v)) for k, v in values]
    assert [(kv.key, kv.value) for kv in theirs.status[0].values] == texts
    assert theirs.status[0].level == level
    assert theirs.status[0].name == name


def test_a_constant_name_list_encodes_alike_at_every_alignment() -> None:
    """The cached block of names is the one the writer would write where it lands."""
    block = cdr.StringsBlock(["a", "bcd", "efgh", ""])
    for frame in ("", "x", "xy", "xyz", "wxyz", "vwxyz", "uvwxyz", "tuvwxyz"):
        cached = cdr.joint_state(1, frame, block, np.ones(2), None, None)
        w = cdr.Writer()
        w.header(1, frame)
        w.strings(block.names)
        w.f64_seq(np.ones(2))
        w.f64_seq(None)
        w.f64_seq(None)
        assert cached == w.bytes()
