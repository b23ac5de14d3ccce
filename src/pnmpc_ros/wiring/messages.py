"""Conversions between the core's numpy arrays and standard ROS 2 messages.

Pure functions; every parser validates and raises :class:`MessageError` naming what is wrong,
so that a node can count and reject a malformed message instead of integrating it. What a
sample publishes on the hot path has a second builder, ``*_cdr``, that gives the same message
serialised (:mod:`pnmpc_ros.wiring.cdr`), for a publisher to send as it is.
"""

from __future__ import annotations

import functools
import math
from array import array
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pnmpc_core.model import TaskLayout
from pnmpc_core.plan import Plan

from ..errors import SuiteError
from . import cdr
from .topology import BASE_COMMAND_NAMES, BASE_FRAME, WORLD_FRAME

#: Between the frame and the code in a signed command's ``header.frame_id``
#: (:mod:`pnmpc_ros.wiring.authority` signs and checks it).
TAG_SEP = "#mac="
#: The code's length in hex digits (HMAC-SHA256 truncated to 128 bits, as RFC 4868 allows).
TAG_HEX = 32
#: A reference window longer than this is refused (the generator sends a few dozen points).
MAX_REFERENCE_POINTS = 10_000
#: How far from 1 the norm of a measured orientation quaternion may be.
QUATERNION_NORM_TOL = 1e-3


def _f64(x: np.ndarray | Sequence[float]) -> array:
    """A float64 sequence as rclpy serialises it fastest (no per-element Python floats)."""
    return array("d", np.asarray(x, dtype=float).tobytes())


class MessageError(SuiteError, ValueError):
    """A message that cannot be used; the text says why."""


def stamp_ns(t: float) -> int:
    """Simulation time in integer nanoseconds: the key the lockstep loop matches on."""
    return round(t * 1e9)


def to_stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def from_stamp(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def task_names(layout: TaskLayout) -> list[str]:
    return list(_task_names(layout.arm_names))


@functools.lru_cache(maxsize=8)
def _task_names(arm_names: tuple[str, ...]) -> tuple[str, ...]:
    """By the arms alone (a TaskLayout holds slices, which Python 3.11 cannot hash): built once,
    not at every serialised message."""
    names = ["base_x", "base_y", "base_z", "base_euler_1", "base_euler_2", "base_euler_3"]
    for arm in arm_names:
        names += [f"{arm}_ee_{c}" for c in ("x", "y", "z", "rx", "ry", "rz")]
    return tuple(names)


def command_names(layout: TaskLayout) -> list[str]:
    return list(BASE_COMMAND_NAMES) + list(layout.joint_names)


@functools.lru_cache(maxsize=32)
def names_block(names: tuple[str, ...]) -> cdr.StringsBlock:
    """A constant name list, encoded once (per alignment) for the ``*_cdr`` builders."""
    return cdr.StringsBlock(names)


def command_names_block(layout: TaskLayout) -> cdr.StringsBlock:
    return names_block(tuple(BASE_COMMAND_NAMES) + tuple(layout.joint_names))


def task_names_block(layout: TaskLayout) -> cdr.StringsBlock:
    return names_block(_task_names(layout.arm_names))


# ---- actuator command ---------------------------------------------------------------------------


def command_msg(layout: TaskLayout, ns: int, tau: np.ndarray) -> JointState:
    msg = JointState()
    msg.header.stamp = to_stamp(ns)
    msg.header.frame_id = BASE_FRAME
    msg.name = command_names(layout)
    msg.effort = _f64(tau)
    return msg


def command_cdr(layout: TaskLayout, ns: int, tau: np.ndarray, frame_id: str = BASE_FRAME) -> bytes:
    """:func:`command_msg`, serialised; ``frame_id`` carries a signature where there is one."""
    return cdr.joint_state(ns, frame_id, command_names_block(layout), None, None, tau)


@dataclass(frozen=True)
class SentCommand:
    """A command's fields as they were sent (names and efforts in the sender's order), whether
    read from its bytes or from a message: what its signature covers and its parser reads."""

    stamp: tuple[int, int]  # (sec, nanosec)
    frame_id: str
    names: Sequence[str]
    effort: np.ndarray

    @property
    def ns(self) -> int:
        return self.stamp[0] * 1_000_000_000 + self.stamp[1]


@functools.lru_cache(maxsize=8)
def _command_layout(names: tuple[str, ...], frame_len: int) -> tuple[cdr.FixedLayout, int, int]:
    """A command as :func:`command_cdr` writes it with a frame of ``frame_len`` characters (signed
    or not): (layout, frame offset, effort offset). The frame's characters are free; the parser
    and the signature check judge them."""
    w = cdr.Writer()
    w.stamp(0)
    w.u32(frame_len + 1)
    at_frame = len(cdr.HEADER) + w.pos
    w.raw(b"?" * frame_len + b"\0")
    names_block(names).write(w)
    w.u32(0)
    w.u32(0)
    at_effort = w.f64_slot(len(names))
    free = [cdr.STAMP_REGION, (at_frame, at_frame + frame_len), (at_effort, at_effort + 8 * len(names))]
    return cdr.FixedLayout(w.bytes(), free), at_frame, at_effort


#: The frames a command may carry here: the controller's, unsigned and signed.
_COMMAND_FRAME_LENGTHS = (len(BASE_FRAME), len(BASE_FRAME) + len(TAG_SEP) + TAG_HEX)


def sent_command(layout: TaskLayout, msg: JointState | bytes) -> SentCommand:
    """The fields of a command, from the message or its bytes (MessageError for bytes that are no
    JointState). The controller's own commands are read in place."""
    if not isinstance(msg, bytes):
        st = msg.header.stamp
        return SentCommand((int(st.sec), int(st.nanosec)), msg.header.frame_id, msg.name, np.asarray(msg.effort))
    names = tuple(command_names(layout))
    for frame_len in _COMMAND_FRAME_LENGTHS:
        fixed, at_frame, at_effort = _command_layout(names, frame_len)
        if fixed.matches(msg):
            try:
                frame = msg[at_frame : at_frame + frame_len].decode()
            except UnicodeDecodeError:
                break
            if "\0" in frame:
                break
            sec, nsec = cdr.read_stamp_fields(msg)
            return SentCommand((sec, nsec), frame, names, cdr.read_f64(msg, at_effort, len(names)))
    decoded = deserialize(msg, JointState)
    return sent_command(layout, decoded)


def parse_sent_command(layout: TaskLayout, c: SentCommand) -> np.ndarray:
    """tau in Pinocchio's order, whatever the order of the names."""
    expected = command_names(layout)
    if len(c.names) != len(c.effort):
        raise MessageError(f"{len(c.names)} names but {len(c.effort)} efforts")
    if len(c.names) != len(expected):
        raise MessageError(f"{len(c.names)} actuators, expected {len(expected)}")
    if isinstance(c.names, tuple) and c.names == tuple(expected) and np.isfinite(c.effort).all():
        return np.array(c.effort, dtype=float)  # in order and finite: what the loop below gives
    index = {n: i for i, n in enumerate(expected)}
    tau = np.full(len(expected), np.nan)
    for name, value in zip(c.names, c.effort, strict=True):
        if name not in index:
            raise MessageError(f"unknown actuator {name!r}")
        if not math.isfinite(value):
            raise MessageError(f"effort of {name} is not finite ({value})")
        tau[index[name]] = value
    if np.isnan(tau).any():
        raise MessageError("an actuator is named twice")
    return tau


def parse_command(layout: TaskLayout, msg: JointState | bytes) -> np.ndarray:
    """tau in Pinocchio's order from a command (or its bytes), whatever the order of its names."""
    return parse_sent_command(layout, sent_command(layout, msg))


# ---- measured state ------------------------------------------------------------------------------


def joint_state_msg(layout: TaskLayout, ns: int, q_j: np.ndarray, v_j: np.ndarray, tau_j: np.ndarray) -> JointState:
    msg = JointState()
    msg.header.stamp = to_stamp(ns)
    msg.header.frame_id = BASE_FRAME
    msg.name = list(layout.joint_names)
    msg.position = _f64(q_j)
    msg.velocity = _f64(v_j)
    msg.effort = _f64(tau_j)
    return msg


def joint_state_cdr(layout: TaskLayout, ns: int, q_j: np.ndarray, v_j: np.ndarray, tau_j: np.ndarray) -> bytes:
    """:func:`joint_state_msg`, serialised."""
    return cdr.joint_state(ns, BASE_FRAME, names_block(tuple(layout.joint_names)), q_j, v_j, tau_j)


def odom_msg(ns: int, q_base: np.ndarray, v_base: np.ndarray) -> Odometry:
    msg = Odometry()
    msg.header.stamp = to_stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = BASE_FRAME  # the twist is in the base frame, as Pinocchio's v
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    p.x, p.y, p.z = (float(x) for x in q_base[0:3])
    o.x, o.y, o.z, o.w = (float(x) for x in q_base[3:7])
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    lin.x, lin.y, lin.z = (float(x) for x in v_base[0:3])
    ang.x, ang.y, ang.z = (float(x) for x in v_base[3:6])
    return msg


def odom_cdr(ns: int, q_base: np.ndarray, v_base: np.ndarray) -> bytes:
    """:func:`odom_msg`, serialised."""
    return cdr.odometry(ns, WORLD_FRAME, BASE_FRAME, q_base[0:7], v_base[0:6])


def parse_joint_state(layout: TaskLayout, js: JointState) -> tuple[np.ndarray, np.ndarray]:
    """(q, v) of the joints in Pinocchio's order, whatever the order of the names; MessageError
    for a frame, a name or a size that does not match the robot, or a value that is not finite."""
    if js.header.frame_id != BASE_FRAME:
        raise MessageError(f"joint states: frame {js.header.frame_id!r}, expected {BASE_FRAME!r}")
    names = list(js.name)
    if names != list(layout.joint_names):
        if len(set(names)) != len(names):
            raise MessageError("joint states: a joint is named twice")
        unknown = sorted(set(names) - set(layout.joint_names))
        if unknown:
            raise MessageError(f"joint states: unknown joints {unknown[:3]}")
        missing = [n for n in layout.joint_names if n not in set(names)]
        if missing:
            raise MessageError(f"joint states lack {missing[:3]}")
        index = {n: i for i, n in enumerate(names)}
        order = [index[n] for n in layout.joint_names]
    else:
        order = list(range(len(names)))
    if len(js.position) != len(names) or len(js.velocity) != len(names):
        raise MessageError("joint states: position and velocity must have one value per name")
    pos, vel = np.asarray(js.position, dtype=float), np.asarray(js.velocity, dtype=float)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
        raise MessageError("joint states: not finite")
    return pos[order], vel[order]


def parse_odom(odom: Odometry) -> tuple[np.ndarray, np.ndarray]:
    """The base's pose [x y z qx qy qz qw] (world) and twist (base frame); MessageError for the
    wrong frames, a value that is not finite, or an orientation that is not a unit quaternion."""
    if odom.header.frame_id != WORLD_FRAME or odom.child_frame_id != BASE_FRAME:
        raise MessageError(
            f"odometry: frames {odom.header.frame_id!r} -> {odom.child_frame_id!r}, expected "
            f"{WORLD_FRAME!r} -> {BASE_FRAME!r}"
        )
    p, o = odom.pose.pose.position, odom.pose.pose.orientation
    lin, ang = odom.twist.twist.linear, odom.twist.twist.angular
    q = np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w])
    v = np.array([lin.x, lin.y, lin.z, ang.x, ang.y, ang.z])
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
        raise MessageError("odometry: not finite")
    norm = math.hypot(*q[3:7].tolist())  # no overflow warning for huge values
    if not abs(norm - 1.0) <= QUATERNION_NORM_TOL:
        raise MessageError(f"odometry: orientation is not a unit quaternion (norm {norm:.6g})")
    return q, v


@functools.lru_cache(maxsize=8)
def _joint_state_layout(joint_names: tuple[str, ...]) -> tuple[cdr.FixedLayout, int, int]:
    """The plant's /joint_states as :func:`joint_state_cdr` writes it: (layout, position offset,
    velocity offset)."""
    w = cdr.Writer()
    w.header(0, BASE_FRAME)
    names_block(joint_names).write(w)
    n = len(joint_names)
    offsets = [w.f64_slot(n) for _ in range(3)]
    free = [cdr.STAMP_REGION] + [(o, o + 8 * n) for o in offsets]
    return cdr.FixedLayout(w.bytes(), free), offsets[0], offsets[1]


def decode_joint_state(layout: TaskLayout, raw: bytes) -> tuple[int, tuple[np.ndarray, np.ndarray]]:
    """(stamp, :func:`parse_joint_state`) of a serialised JointState. The plant's own messages are
    read in place (their frame, names and sizes are known); any other goes through rclpy and
    the parser, which give the same values or the same MessageError."""
    names = tuple(layout.joint_names)
    fixed, at_q, at_v = _joint_state_layout(names)
    if fixed.matches(raw):
        n = len(names)
        q, v = cdr.read_f64(raw, at_q, n), cdr.read_f64(raw, at_v, n)
        if np.isfinite(q).all() and np.isfinite(v).all():
            return cdr.read_stamp(raw), (q, v)
    msg = deserialize(raw, JointState)
    return from_stamp(msg.header.stamp), parse_joint_state(layout, msg)


@functools.lru_cache(maxsize=1)
def _odom_layout() -> tuple[cdr.FixedLayout, int, int]:
    """/base/odom as :func:`odom_cdr` writes it (any covariances): (layout, pose offset, twist offset)."""
    w = cdr.Writer()
    w.header(0, WORLD_FRAME)
    w.string(BASE_FRAME)
    at_pose = w.f64_slot(7, counted=False)
    w.f64_slot(36, counted=False)  # the covariances: free, and contiguous with the values
    at_twist = w.f64_slot(6, counted=False)
    at_end = w.f64_slot(36, counted=False) + 36 * 8
    free = [cdr.STAMP_REGION, (at_pose, at_end)]
    return cdr.FixedLayout(w.bytes(), free), at_pose, at_twist


def decode_odom(raw: bytes) -> tuple[int, tuple[np.ndarray, np.ndarray]]:
    """(stamp, :func:`parse_odom`) of a serialised Odometry, read in place when its frames are the
    plant's (else through rclpy and the parser: the same values or the same MessageError)."""
    fixed, at_pose, at_twist = _odom_layout()
    if fixed.matches(raw):
        q, v = cdr.read_f64(raw, at_pose, 7), cdr.read_f64(raw, at_twist, 6)
        if (
            np.isfinite(q).all()
            and np.isfinite(v).all()
            and abs(math.hypot(*q[3:7].tolist()) - 1.0) <= QUATERNION_NORM_TOL  # as parse_odom
        ):
            return cdr.read_stamp(raw), (q, v)
    msg = deserialize(raw, Odometry)
    return from_stamp(msg.header.stamp), parse_odom(msg)


def deserialize(raw: bytes, cls: Any) -> Any:
    """rclpy's decoding of ``raw`` as ``cls``; MessageError when the bytes are not one."""
    from rclpy.serialization import deserialize_message

    try:
        return deserialize_message(raw, cls)
    except Exception as exc:  # rclpy raises RMWError (a RuntimeError) and others on bad bytes
        raise MessageError(f"not a {cls.__name__}: {' '.join(str(exc).split(',')[0].split())}") from None


def state_from_msgs(layout: TaskLayout, js: JointState, odom: Odometry) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio's (q, v) from the plant's joint states and base odometry."""
    q_j, v_j = parse_joint_state(layout, js)
    q_b, v_b = parse_odom(odom)
    return np.concatenate([q_b, q_j]), np.concatenate([v_b, v_j])


def pose_msg(ns: int, frame: str, position: np.ndarray, quat_xyzw: np.ndarray) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = to_stamp(ns)
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(x) for x in position)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(x) for x in quat_xyzw)
    return msg


def wrench_msg(ns: int, force: np.ndarray) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = to_stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = (float(x) for x in force)
    return msg


def pose_cdr(ns: int, frame: str, position: np.ndarray, quat_xyzw: np.ndarray) -> bytes:
    """:func:`pose_msg`, serialised."""
    return cdr.pose_stamped(ns, frame, position, quat_xyzw)


def wrench_cdr(ns: int, force: np.ndarray) -> bytes:
    """:func:`wrench_msg`, serialised."""
    return cdr.wrench_stamped(ns, WORLD_FRAME, force, np.zeros(3))


def clock_cdr(ns: int) -> bytes:
    """rosgraph_msgs/Clock at ``ns``, serialised."""
    return cdr.clock(ns)


# ---- task-space vectors ----------------------------------------------------------------------------


def task_vector_msg(
    layout: TaskLayout, ns: int, position: np.ndarray | None, velocity: np.ndarray | None
) -> JointState:
    """A stamped pair of task vectors (mu, mudot) named by task coordinate; empty when None."""
    msg = JointState()
    msg.header.stamp = to_stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    if position is not None and velocity is not None:
        msg.name = task_names(layout)
        msg.position = _f64(position)
        msg.velocity = _f64(velocity)
    return msg


def task_vector_cdr(layout: TaskLayout, ns: int, position: np.ndarray | None, velocity: np.ndarray | None) -> bytes:
    """:func:`task_vector_msg`, serialised."""
    if position is None or velocity is None:
        return cdr.joint_state(ns, WORLD_FRAME, names_block(()), None, None, None)
    return cdr.joint_state(ns, WORLD_FRAME, task_names_block(layout), position, velocity, None)


def parse_task_vector(layout: TaskLayout, msg: JointState) -> np.ndarray | None:
    """[position; velocity] (2 n_task), or None for an empty message."""
    if not msg.name:
        return None
    if list(msg.name) != task_names(layout):
        raise MessageError("task coordinates do not match this robot")
    y = np.concatenate([msg.position, msg.velocity])
    if y.shape != (2 * layout.n_task,) or not np.all(np.isfinite(y)):
        raise MessageError("task vector has the wrong size or is not finite")
    return y


@functools.lru_cache(maxsize=8)
def _task_vector_layout(names: tuple[str, ...]) -> tuple[cdr.FixedLayout, int, int]:
    """A task vector as :func:`task_vector_cdr` writes it: (layout, position offset, velocity
    offset)."""
    w = cdr.Writer()
    w.header(0, WORLD_FRAME)
    names_block(names).write(w)
    n = len(names)
    at_pos = w.f64_slot(n)
    at_vel = w.f64_slot(n)
    w.u32(0)
    free = [cdr.STAMP_REGION, (at_pos, at_pos + 8 * n), (at_vel, at_vel + 8 * n)]
    return cdr.FixedLayout(w.bytes(), free), at_pos, at_vel


def decode_task_vector(layout: TaskLayout, raw: bytes) -> tuple[int, np.ndarray | None]:
    """(stamp, :func:`parse_task_vector`) of a serialised task vector, read in place when it is
    as the process model writes it (else through rclpy and the parser)."""
    names = _task_names(layout.arm_names)
    fixed, at_pos, at_vel = _task_vector_layout(names)
    if fixed.matches(raw):
        n = len(names)
        y = np.concatenate([cdr.read_f64(raw, at_pos, n), cdr.read_f64(raw, at_vel, n)])
        if np.isfinite(y).all():
            return cdr.read_stamp(raw), y
    msg = deserialize(raw, JointState)
    return from_stamp(msg.header.stamp), parse_task_vector(layout, msg)


def matrix_msg(A: np.ndarray, row_label: str, col_label: str) -> Float64MultiArray:
    msg = Float64MultiArray()
    rows, cols = A.shape
    msg.layout.dim = [
        MultiArrayDimension(label=row_label, size=rows, stride=rows * cols),
        MultiArrayDimension(label=col_label, size=cols, stride=cols),
    ]
    msg.data = _f64(A.ravel())
    return msg


def vector_msg(x: np.ndarray, label: str) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=len(x), stride=len(x))]
    msg.data = _f64(x)
    return msg


# ---- reference ------------------------------------------------------------------------------------


def reference_msg(
    layout: TaskLayout, ns: int, dt_ns: int, mu: np.ndarray, mud: np.ndarray, mudd: np.ndarray
) -> JointTrajectory:
    msg = JointTrajectory()
    msg.header.stamp = to_stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.joint_names = task_names(layout)
    for k in range(len(mu)):
        pt = JointTrajectoryPoint()
        pt.positions = _f64(mu[k])
        pt.velocities = _f64(mud[k])
        pt.accelerations = _f64(mudd[k])
        d = k * dt_ns
        pt.time_from_start.sec, pt.time_from_start.nanosec = d // 1_000_000_000, d % 1_000_000_000
        msg.points.append(pt)
    return msg


def reference_stamps(msg: JointTrajectory) -> list[int]:
    """The sample each point of a reference window stands for: its stamp plus the point's time_from_start."""
    t0 = from_stamp(msg.header.stamp)
    return [t0 + p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec for p in msg.points]


def parse_reference(
    layout: TaskLayout, msg: JointTrajectory, dt_ns: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mu, mudot, mudd) of a reference window, one row per point; MessageError for the wrong
    coordinates, sizes, spacing (one point every ``dt_ns``, when given) or non-finite values."""
    if list(msg.joint_names) != task_names(layout):
        raise MessageError("reference coordinates do not match this robot")
    n = len(msg.points)
    if not 0 < n <= MAX_REFERENCE_POINTS:
        raise MessageError(f"reference has {n} points (1 to {MAX_REFERENCE_POINTS})")
    if any(len(p.positions) != layout.n_task or len(p.velocities) != layout.n_task for p in msg.points) or any(
        len(p.accelerations) != layout.n_task for p in msg.points
    ):
        raise MessageError("reference points have the wrong size")
    mu = np.array([p.positions for p in msg.points], dtype=float)
    mud = np.array([p.velocities for p in msg.points], dtype=float)
    mudd = np.array([p.accelerations for p in msg.points], dtype=float)
    if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(mud)) and np.all(np.isfinite(mudd))):
        raise MessageError("reference is not finite")
    if dt_ns is not None:
        t0 = from_stamp(msg.header.stamp)
        if reference_stamps(msg) != [t0 + k * dt_ns for k in range(n)]:
            raise MessageError(f"reference points are not one every {dt_ns * 1e-6:g} ms from the stamp")
    return mu, mud, mudd


# ---- plans (split mode) ---------------------------------------------------------------------------

#: A plan with more input blocks than this is refused (the controller uses a few).
MAX_PLAN_BLOCKS = 200


def duration_ns(d: Any) -> int:
    return int(d.sec) * 1_000_000_000 + int(d.nanosec)


def plan_msg(layout: TaskLayout, plan: Plan) -> JointTrajectory:
    """A plan as a trajectory: one point per block at its first node (effort du, accelerations a_b),
    and an empty last point at the horizon's end, so that the message states its own blocks."""
    msg = JointTrajectory()
    msg.header.stamp = to_stamp(stamp_ns(plan.t))
    msg.header.frame_id = WORLD_FRAME
    msg.joint_names = task_names(layout)
    Ts_ns = stamp_ns(plan.sample_time_s)
    starts = np.concatenate([[0], np.cumsum(plan.blocking)])
    for b, j in enumerate(starts):
        pt = JointTrajectoryPoint()
        if b < len(plan.blocking):
            pt.effort = _f64(plan.du[b])
            pt.accelerations = _f64(plan.a_b)
        d = int(j) * Ts_ns
        pt.time_from_start.sec, pt.time_from_start.nanosec = d // 1_000_000_000, d % 1_000_000_000
        msg.points.append(pt)
    return msg


def plan_points(plan: Plan) -> list[cdr.TrajectoryPoint]:
    """The points of :func:`plan_msg` (time_from_start in ns, positions, velocities,
    accelerations, effort), for :func:`plan_cdr` and the plan's signature."""
    Ts_ns = stamp_ns(plan.sample_time_s)
    starts = np.concatenate([[0], np.cumsum(plan.blocking)])
    nb = len(plan.blocking)
    return [
        (int(j) * Ts_ns, None, None, plan.a_b, plan.du[b]) if b < nb else (int(j) * Ts_ns, None, None, None, None)
        for b, j in enumerate(starts)
    ]


def plan_cdr(
    layout: TaskLayout, plan: Plan, points: Sequence[cdr.TrajectoryPoint], frame_id: str = WORLD_FRAME
) -> bytes:
    """:func:`plan_msg`, serialised, from its :func:`plan_points`; ``frame_id`` carries a signature
    where there is one."""
    return cdr.joint_trajectory(stamp_ns(plan.t), frame_id, task_names_block(layout), points)


def parse_plan(layout: TaskLayout, msg: JointTrajectory, Ts_ns: int) -> Plan:
    """The plan a message carries; MessageError for the wrong coordinates, block times that are
    not increasing whole samples from 0, wrong sizes, a bias that changes between blocks, or
    values that are not finite."""
    if list(msg.joint_names) != task_names(layout):
        raise MessageError("plan coordinates do not match this robot")
    n = len(msg.points)
    if not 2 <= n <= MAX_PLAN_BLOCKS + 1:
        raise MessageError(f"plan has {n} points (2 to {MAX_PLAN_BLOCKS + 1}: the blocks and the horizon's end)")
    times = [duration_ns(p.time_from_start) for p in msg.points]
    if times[0] != 0 or any(t % Ts_ns for t in times) or any(b <= a for a, b in pairwise(times)):
        raise MessageError(f"plan points must start at 0 and increase by whole samples of {Ts_ns * 1e-6:g} ms")
    blocks, last = msg.points[:-1], msg.points[-1]
    nt = layout.n_task
    if any(len(p.effort) != nt or len(p.accelerations) != nt for p in blocks) or len(last.effort):
        raise MessageError(f"plan blocks must carry {nt} efforts and {nt} accelerations, the last point none")
    du = np.array([p.effort for p in blocks], dtype=float)
    a_b = np.array([p.accelerations for p in blocks], dtype=float)
    if not (np.all(np.isfinite(du)) and np.all(np.isfinite(a_b))):
        raise MessageError("plan is not finite")
    if np.any(a_b != a_b[0]):
        raise MessageError("plan bias a_b differs between blocks")
    blocking = tuple((b - a) // Ts_ns for a, b in pairwise(times))
    return Plan(t=from_stamp(msg.header.stamp) * 1e-9, sample_time_s=Ts_ns * 1e-9, blocking=blocking, du=du, a_b=a_b[0])


# ---- diagnostics ----------------------------------------------------------------------------------


def diagnostics_msg(
    ns: int, name: str, level: int, message: str, values: Sequence[tuple[str, object]]
) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = to_stamp(ns)
    msg.header.frame_id = BASE_FRAME
    st = DiagnosticStatus(level=bytes([level]), name=name, message=message, hardware_id="pnmpc")
    st.values = [KeyValue(key=k, value=diagnostic_value_text(v)) for k, v in values]
    msg.status = [st]
    return msg


def diagnostic_value_text(v: object) -> str:
    return repr(v) if isinstance(v, float) else str(v)


def diagnostics_cdr(ns: int, name: str, level: int, message: str, values: Sequence[tuple[str, object]]) -> bytes:
    """:func:`diagnostics_msg`, serialised."""
    texts = [(k, diagnostic_value_text(v)) for k, v in values]
    return cdr.diagnostic_array(ns, BASE_FRAME, level, name, message, "pnmpc", texts)
