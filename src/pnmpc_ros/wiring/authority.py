"""Command authority: only the controller's commands (split mode: its plans, and the servo's
commands the process model takes) move the robot.

The issue asked for the publisher's GID, checked against the graph. rclpy 7.1.6 does not pass the
GID up to a subscription (ros2/rclpy#1465; added in rolling by #1466), so no subscriber here can
tell which publisher sent a message. What flight software does instead is authenticate the
command itself (CCSDS SDLS, for one): the controller puts a message authentication code
(HMAC-SHA256 over the stamp, the actuator names and the efforts, keyed by a secret the start
script hands to its nodes) into each command's ``header.frame_id`` after the frame (``base_link``
then :data:`TAG_SEP` then the code); the plant and the process model refuse a command whose code
is missing or wrong. That holds against any other process on the domain, including one that takes
the controller's node name, which a GID check would not; it does not hold against a process that
can read the nodes' environment (the same user or root on their host).

The key is 32 random bytes per run, or :data:`KEY_VAR` (hex) when set, which is how the start
scripts of a suite split over two hosts (``--nodes``) share it. Nodes started without a key
(by hand, or a split suite without :data:`KEY_VAR`) neither sign nor check: commands are then open,
as ROS topics are.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import struct
from collections.abc import Callable, Mapping, Sequence
from typing import TypeAlias, TypeVar

import numpy as np
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from pnmpc_core.model import TaskLayout
from pnmpc_core.plan import Plan

from ..errors import SuiteError
from . import messages as m
from . import topology as topo
from .cdr import TrajectoryPoint, stamp_fields
from .messages import TAG_HEX, TAG_SEP, MessageError, duration_ns

#: What is signed: commands (/pnmpc/command, /servo/command) and split mode's plans (/pnmpc/plan).
Signed: TypeAlias = JointState | JointTrajectory | m.SentCommand
S = TypeVar("S", JointState, JointTrajectory)

#: The node name the graph gives an endpoint whose node it has not discovered yet.
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"

#: The environment variable that holds the key, as hex.
KEY_VAR = "PNMPC_COMMAND_KEY"
#: A key shorter than this is refused: it could be guessed.
MIN_KEY_BYTES = 16


class Unauthorised(MessageError):
    """A command that is not the controller's: refused under ``reason``, not as malformed."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason


def new_key() -> str:
    """A fresh key, as hex (for :data:`KEY_VAR`)."""
    return secrets.token_hex(32)


class CommandAuthority:
    """Signs commands (the controller) and checks them (the plant, the process model). Without a
    key it is open: nothing is signed and everything passes."""

    def __init__(self, key: bytes | None = None) -> None:
        if key is not None and len(key) < MIN_KEY_BYTES:
            raise SuiteError(f"{KEY_VAR}: a key of {len(key)} bytes; at least {MIN_KEY_BYTES} are needed")
        self._key = key

    @classmethod
    def from_env(cls, env: Mapping[str, str] = os.environ) -> CommandAuthority:
        """The key of :data:`KEY_VAR`, or an open authority when it is unset or empty."""
        text = env.get(KEY_VAR, "").strip()
        if not text:
            return cls(None)
        try:
            key = bytes.fromhex(text)
        except ValueError:
            raise SuiteError(f"{KEY_VAR}: not a hexadecimal key ({len(text)} characters)") from None
        return cls(key)

    @property
    def enabled(self) -> bool:
        return self._key is not None

    def _mac(self, topic: str, stamp: tuple[int, int], names: Sequence[str]) -> hmac.HMAC:
        if self._key is None:
            raise SuiteError("an open CommandAuthority has no code to compute")
        mac = hmac.new(self._key, digestmod=hashlib.sha256)
        mac.update(topic.encode() + b"\0")
        mac.update(struct.pack("<iI", *stamp))
        mac.update("\0".join(names).encode() + b"\1")
        return mac

    def command_code(
        self, topic: str, stamp: tuple[int, int], names: Sequence[str], effort: Sequence[float] | np.ndarray
    ) -> str:
        """The code of a command over the topic's name (a command's code is no good as a servo
        command's), its stamp (sec, nanosec), names and efforts."""
        mac = self._mac(topic, stamp, names)
        mac.update(np.asarray(effort, dtype="<f8").tobytes())
        return mac.hexdigest()[:TAG_HEX]

    def plan_code(
        self, topic: str, stamp: tuple[int, int], names: Sequence[str], points: Sequence[TrajectoryPoint]
    ) -> str:
        """The code of a plan over the topic's name, its stamp (sec, nanosec), coordinates and,
        per point, its time and every value."""
        mac = self._mac(topic, stamp, names)
        for t_ns, *arrays in points:
            mac.update(struct.pack("<iI", *stamp_fields(t_ns)))
            for values in arrays:
                a = np.zeros(0) if values is None else np.asarray(values, dtype="<f8")
                mac.update(struct.pack("<I", a.size) + a.tobytes())
        return mac.hexdigest()[:TAG_HEX]

    def _code(self, msg: Signed, topic: str) -> str:
        if isinstance(msg, m.SentCommand):
            return self.command_code(topic, msg.stamp, msg.names, msg.effort)
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if isinstance(msg, JointTrajectory):
            points = [
                (duration_ns(p.time_from_start), p.positions, p.velocities, p.accelerations, p.effort)
                for p in msg.points
            ]
            return self.plan_code(topic, stamp, msg.joint_names, points)
        return self.command_code(topic, stamp, msg.name, msg.effort)

    def signed_frame(self, frame: str, code: Callable[[], str]) -> str:
        """``frame`` with the code ``code()`` gives after it (unchanged when open): the
        ``header.frame_id`` of a message serialised without a message object."""
        return frame if self._key is None else f"{frame}{TAG_SEP}{code()}"

    def command_cdr(self, layout: TaskLayout, ns: int, tau: np.ndarray, topic: str = topo.COMMAND.name) -> bytes:
        """:func:`messages.command_msg`, signed for ``topic``, serialised."""
        names = m.command_names_block(layout).names
        stamp = stamp_fields(ns)
        frame = self.signed_frame(topo.BASE_FRAME, lambda: self.command_code(topic, stamp, names, tau))
        return m.command_cdr(layout, ns, tau, frame)

    def plan_cdr(self, layout: TaskLayout, plan: Plan, topic: str = topo.PLAN.name) -> bytes:
        """:func:`messages.plan_msg`, signed for ``topic``, serialised."""
        points = m.plan_points(plan)
        names = m.task_names_block(layout).names
        stamp = stamp_fields(m.stamp_ns(plan.t))
        frame = self.signed_frame(topo.WORLD_FRAME, lambda: self.plan_code(topic, stamp, names, points))
        return m.plan_cdr(layout, plan, points, frame)

    def sign(self, msg: S, topic: str = topo.COMMAND.name) -> S:
        """``msg``, for ``topic``, with its code after the frame (unchanged when open)."""
        if self._key is not None:
            frame = msg.header.frame_id.split(TAG_SEP, 1)[0]
            msg.header.frame_id = f"{frame}{TAG_SEP}{self._code(msg, topic)}"
        return msg

    def verify(self, msg: Signed, topic: str = topo.COMMAND.name) -> str:
        """Why ``msg`` on ``topic`` is not its rightful publisher's ('' when it is, or when open)."""
        if self._key is None:
            return ""
        frame = msg.frame_id if isinstance(msg, m.SentCommand) else msg.header.frame_id
        _, sep, code = frame.partition(TAG_SEP)
        if not sep:
            return "not signed"
        if len(code) != TAG_HEX or not hmac.compare_digest(code, self._code(msg, topic)):
            return "signed with another key, or altered"
        return ""


def other_publishers(publishers: list[str], rightful: str = topo.CONTROLLER) -> str:
    """Who else publishes on a signed topic, for a refusal's log line: the node names on it that
    are not the ``rightful`` publisher's ('' if none is seen). A publisher whose node the graph
    does not know yet (rmw's ``_NODE_NAME_UNKNOWN_``) is not named."""
    others = sorted({n for n in publishers if n not in (rightful, UNKNOWN_NODE)})
    return ", ".join(others)
