"""The serialised messages of the hot path (pnmpc_ros.wiring.cdr) are the messages that
pnmpc_ros.wiring.messages builds, as rclpy and as rosbags (an independent CDR decoder) read them."""

from __future__ import annotations

import contextlib
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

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
    """rclpy decodes ``raw`` to ``msg`` as rclpy itself sends it (a string cut at a NUL), and
    rosbags decodes it to the same fields."""
    back = deserialize_message(raw, type(msg))
    sent = deserialize_message(serialize_message(msg), type(msg))  # what rclpy puts on the wire
    assert back == sent
    theirs = _rosbags_decode(raw, type_name)
    assert theirs.header.stamp.sec == sent.header.stamp.sec
    assert theirs.header.stamp.nanosec == sent.header.stamp.nanosec
    assert theirs.header.frame_id == sent.header.frame_id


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
@example(ns=0, position=np.zeros(3), quat=np.zeros(4), force=np.zeros(3), frame="\0")  # once drawn in CI
@example(ns=1, position=np.ones(3), quat=np.ones(4), force=np.ones(3), frame="map\0x")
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

    def cut(text: str) -> str:  # what a ROS string carries of one with a NUL
        return text.split("\0", 1)[0]

    texts = [(cut(k), cut(m.diagnostic_value_text(v))) for k, v in values]
    assert [(kv.key, kv.value) for kv in theirs.status[0].values] == texts
    assert theirs.status[0].level == level
    assert theirs.status[0].name == cut(name)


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


# ---- reading the state in place ----------------------------------------------------------------


def _outcome(f: Any, *args: Any) -> Any:
    """f's answer, or the MessageError it raises (by its text): what must agree."""
    try:
        ns, (a, b) = f(*args)
        return ns, a.tolist(), b.tolist()
    except m.MessageError as exc:
        return "MessageError", str(exc)


def _rclpy_way_js(raw: bytes) -> tuple[int, tuple[np.ndarray, np.ndarray]]:
    msg = m.deserialize(raw, JointState)
    return m.from_stamp(msg.header.stamp), m.parse_joint_state(LAYOUT, msg)


def _rclpy_way_odom(raw: bytes) -> tuple[int, tuple[np.ndarray, np.ndarray]]:
    msg = m.deserialize(raw, Odometry)
    return m.from_stamp(msg.header.stamp), m.parse_odom(msg)


anything = st.floats(width=64)  # NaN and infinities too


@settings(max_examples=150, deadline=None)
@given(
    ns=stamps,
    values=st.lists(anything, min_size=3 * N_J, max_size=3 * N_J),
    frame=st.sampled_from([topo.BASE_FRAME, topo.WORLD_FRAME, "", "base_linkx"]),
    shuffle=st.booleans(),
    short=st.booleans(),
    ours=st.booleans(),
)
def test_joint_states_read_in_place_give_what_rclpy_and_the_parser_give(
    ns: int, values: list[float], frame: str, shuffle: bool, short: bool, ours: bool
) -> None:
    a = np.array(values).reshape(3, N_J)
    names = list(LAYOUT.joint_names)
    if shuffle:
        names = names[1:] + names[:1]
    if short:
        names = names[:-1]
        a = a[:, :-1]
    if ours:
        raw = cdr.joint_state(ns, frame, cdr.StringsBlock(names), a[0], a[1], a[2])
    else:
        msg = JointState(name=names, position=a[0].tolist(), velocity=a[1].tolist(), effort=a[2].tolist())
        msg.header.stamp, msg.header.frame_id = m.to_stamp(ns), frame
        raw = serialize_message(msg)
    assert _outcome(m.decode_joint_state, LAYOUT, raw) == _outcome(_rclpy_way_js, raw)


@settings(max_examples=150, deadline=None)
@given(
    ns=stamps,
    pose=st.lists(anything, min_size=7, max_size=7),
    twist=st.lists(anything, min_size=6, max_size=6),
    unit=st.booleans(),
    frames=st.sampled_from([(topo.WORLD_FRAME, topo.BASE_FRAME), (topo.BASE_FRAME, topo.BASE_FRAME), ("world", "")]),
    covariance=st.floats(allow_nan=False, allow_infinity=False),
)
def test_odometry_read_in_place_gives_what_rclpy_and_the_parser_give(
    ns: int, pose: list[float], twist: list[float], unit: bool, frames: tuple[str, str], covariance: float
) -> None:
    p = np.array(pose)
    norm = math.hypot(*p[3:7].tolist())
    if unit and math.isfinite(norm) and norm > 1e-3:
        p[3:7] /= norm
    msg = m.odom_msg(ns, p, np.array(twist))
    msg.header.frame_id, msg.child_frame_id = frames
    msg.pose.covariance[0] = covariance
    raw = serialize_message(msg)
    assert _outcome(m.decode_odom, raw) == _outcome(_rclpy_way_odom, raw)
    if frames == (topo.WORLD_FRAME, topo.BASE_FRAME):
        assert _outcome(m.decode_odom, m.odom_cdr(ns, p, np.array(twist))) == _outcome(_rclpy_way_odom, raw)


@settings(max_examples=200, deadline=None)
@given(junk=st.binary(max_size=900), keep=st.integers(min_value=0, max_value=900))
def test_bytes_that_are_no_state_message_are_refused_as_malformed(junk: bytes, keep: int) -> None:
    good = m.joint_state_cdr(LAYOUT, 10**9, np.zeros(N_J), np.zeros(N_J), np.zeros(N_J))
    for raw in (junk, good[:keep] + junk[: max(0, len(good) - keep)], good[:keep]):
        for decode in (
            lambda r: m.decode_joint_state(LAYOUT, r),
            m.decode_odom,
            lambda r: m.decode_task_vector(LAYOUT, r),
            lambda r: m.parse_command(LAYOUT, r),
        ):
            with contextlib.suppress(m.MessageError):
                decode(raw)


def test_a_node_takes_the_state_serialised_or_decoded_alike(model: RobotModel) -> None:
    """The same sample as bytes (ours, or rclpy's with other padding) or as a message is one
    sample: a repeat, not a different duplicate; the step gets the same state."""
    from pnmpc_ros.nodes.base import StateLogic

    logic = StateLogic(LAYOUT, "lockstep", 2_000_000)
    js_h, odom_h = (h for _, h in logic.handlers())
    assert getattr(js_h, "takes_cdr", False)
    assert getattr(odom_h, "takes_cdr", False)
    q, v = model.initial_state()
    ns = 4_000_000
    js_b = m.joint_state_cdr(LAYOUT, ns, q[7:], v[6:], np.zeros(N_J))
    odom_b = m.odom_cdr(ns, q[:7], v[:6])
    js_h(js_b)
    odom_h(odom_b)
    assert logic.rejections.total == 0
    q1, v1 = logic.state(ns)
    np.testing.assert_array_equal(q1, q)
    np.testing.assert_array_equal(v1, v)
    padded = bytearray(js_b)
    pad_at = 4 + 8 + 4 + len(topo.BASE_FRAME) + 1  # the padding after the frame's NUL
    padded[pad_at : pad_at + 2] = b"\xab\xcd"
    js_h(bytes(padded))  # other padding bytes: rclpy's writer leaves them unset
    js_h(m.joint_state_msg(LAYOUT, ns, q[7:], v[6:], np.zeros(N_J)))  # the message itself
    assert logic.rejections.total == 0
    js_h(m.joint_state_cdr(LAYOUT, ns, q[7:] + 1e-3, v[6:], np.zeros(N_J)))
    assert logic.rejections.total == 1  # a different state for the same stamp is refused


def _verdict(f: Any, *args: Any) -> Any:
    try:
        return "ok", np.asarray(f(*args)).tolist()
    except m.MessageError as exc:
        return "MessageError", str(exc)


@pytest.mark.parametrize("keyed", [False, True])
@settings(max_examples=80, deadline=None)
@given(
    ns=stamps,
    effort=st.lists(anything, min_size=N_J + 6, max_size=N_J + 6),
    shuffle=st.booleans(),
    how=st.sampled_from(["ours", "rclpy", "tampered", "other frame"]),
)
def test_commands_read_in_place_give_what_rclpy_the_parser_and_the_signature_check_give(
    keyed: bool, ns: int, effort: list[float], shuffle: bool, how: str
) -> None:
    authority = CommandAuthority(bytes.fromhex(new_key()) if keyed else None)
    tau = np.array(effort)
    msg = authority.sign(m.command_msg(LAYOUT, ns, tau))
    if shuffle:
        msg.name, msg.effort = msg.name[::-1], msg.effort[::-1]
        msg = authority.sign(msg)
    ours = how in ("ours", "tampered") and not shuffle
    raw = authority.command_cdr(LAYOUT, ns, tau) if ours else serialize_message(msg)
    if how == "tampered" and ours:  # the last effort's last byte: the signature no longer holds
        raw = raw[:-1] + bytes([raw[-1] ^ 1])
    if how == "other frame":
        msg.header.frame_id = "base_linky" + msg.header.frame_id[9:]
        raw = serialize_message(msg)
    back = m.deserialize(raw, JointState)
    assert _verdict(m.parse_command, LAYOUT, raw) == _verdict(m.parse_command, LAYOUT, back)
    sent = m.sent_command(LAYOUT, raw)
    assert authority.verify(sent) == authority.verify(back)
    assert sent.ns == m.from_stamp(back.header.stamp)
    if keyed and how in ("ours", "rclpy"):
        assert authority.verify(sent) == ""
    if keyed and how == "tampered" and ours:
        assert authority.verify(sent) == "signed with another key, or altered"


@settings(max_examples=80, deadline=None)
@given(ns=stamps, y=st.lists(anything, min_size=2 * N_TASK, max_size=2 * N_TASK), ours=st.booleans())
def test_task_vectors_read_in_place_give_what_rclpy_and_the_parser_give(ns: int, y: list[float], ours: bool) -> None:
    a = np.array(y)
    msg = m.task_vector_msg(LAYOUT, ns, a[:N_TASK], a[N_TASK:])
    raw = m.task_vector_cdr(LAYOUT, ns, a[:N_TASK], a[N_TASK:]) if ours else serialize_message(msg)
    back = m.deserialize(raw, JointState)
    assert _verdict(lambda r: m.decode_task_vector(LAYOUT, r)[1], raw) == _verdict(m.parse_task_vector, LAYOUT, back)
    assert m.decode_task_vector(LAYOUT, m.task_vector_cdr(LAYOUT, ns, None, None)) == (ns, None)
