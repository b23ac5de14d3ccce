"""Serialised messages written straight from numpy: what a sample publishes on the hot path.

rclpy builds a Python message field by field (~30 us here) and then converts it to C to serialise
it (~40-60 us more), where DDS itself needs ~20 us to send the bytes (docs/performance.md). These
writers produce the CDR of the few standard types a sample sends, and a publisher sends the bytes
as they are (rclpy's ``publish`` of ``bytes``). Subscribers see the standard types:
``test/test_cdr.py`` decodes every writer's bytes with rclpy and with rosbags and compares them
with the message that ``pnmpc_ros.wiring.messages`` builds from the same values.

The encoding is what rmw_fastrtps writes: the 4-byte encapsulation header of little-endian plain
CDR (XCDR1), then each field aligned to its own size (at most 8) from the end of that header;
strings as a uint32 length that counts the terminating NUL, then the bytes and the NUL;
sequences as a uint32 count, then the elements.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

HEADER = b"\x00\x01\x00\x00"  # CDR_LE, no options
_ZEROS = bytes(8)
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_ZERO_COVARIANCE = bytes(36 * 8)


def stamp_fields(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a stamp in integer nanoseconds."""
    return ns // 1_000_000_000, ns % 1_000_000_000


class Writer:
    """One message's CDR, appended field by field; ``bytes()`` at the end."""

    __slots__ = ("parts", "pos")

    def __init__(self) -> None:
        self.parts: list[bytes] = [HEADER]
        self.pos = 0  # offset from the end of the encapsulation header: what alignment counts from

    def _align(self, size: int) -> None:
        pad = -self.pos % size
        if pad:
            self.parts.append(_ZEROS[:pad])
            self.pos += pad

    def raw(self, data: bytes) -> None:
        """Bytes already aligned where they land (the caller's business)."""
        self.parts.append(data)
        self.pos += len(data)

    def u32(self, x: int) -> None:
        self._align(4)
        self.parts.append(_U32.pack(x))
        self.pos += 4

    def octet(self, x: int) -> None:
        self.parts.append(bytes((x,)))
        self.pos += 1

    def stamp(self, ns: int) -> None:
        """builtin_interfaces/Time (int32 sec, uint32 nanosec)."""
        self._align(4)
        self.parts.append(_STAMP.pack(*stamp_fields(ns)))
        self.pos += 8

    def header(self, ns: int, frame_id: str) -> None:
        """std_msgs/Header."""
        self.stamp(ns)
        self.string(frame_id)

    def string(self, s: str) -> None:
        """A string; cut at its first NUL, as rclpy's conversion to a C string cuts it."""
        b = s.encode()
        if b"\0" in b:
            b = b[: b.index(b"\0")]
        self._align(4)
        self.parts.append(_U32.pack(len(b) + 1))
        self.parts.append(b + b"\0")
        self.pos += 5 + len(b)

    def strings(self, names: Sequence[str]) -> None:
        self.u32(len(names))
        for s in names:
            self.string(s)

    def f64_fixed(self, x: np.ndarray | bytes) -> None:
        """A float64[N] array (or N consecutive float64 fields): no count."""
        data = x if isinstance(x, bytes) else np.ascontiguousarray(x, dtype="<f8").tobytes()
        if data:
            self._align(8)
            self.parts.append(data)
            self.pos += len(data)

    def f64_seq(self, x: np.ndarray | None) -> None:
        """A float64[] sequence (None: empty); rmw_fastrtps aligns only a non-empty one's data."""
        if x is None:
            self.u32(0)
            return
        a = np.ascontiguousarray(x, dtype="<f8")
        self.u32(a.size)
        self.f64_fixed(a.tobytes())

    def f64_slot(self, n: int, *, counted: bool = True) -> int:
        """n zero float64 (a sequence's count first, if ``counted``); the offset of their data in
        the message (the encapsulation header included), for a :class:`FixedLayout`."""
        if counted:
            self.u32(n)
        if n:
            self._align(8)
        at = len(HEADER) + self.pos
        self.raw(bytes(8 * n))
        return at

    def bytes(self) -> bytes:
        return b"".join(self.parts)


class FixedLayout:
    """A message whose every byte but a few regions is known: its frames, names and sizes fixed,
    its stamp and values free. ``matches`` tells whether a message is of this shape; then its
    values can be read at their offsets without decoding the rest."""

    def __init__(self, template: bytes, free: list[tuple[int, int]]) -> None:
        self.template = template
        self.size = len(template)
        cuts = [0] + [x for a, b in sorted(free) for x in (a, b)] + [self.size]
        self._fixed = [(a, b) for a, b in zip(cuts[::2], cuts[1::2], strict=True) if b > a]

    def matches(self, raw: bytes) -> bool:
        if len(raw) != self.size:
            return False
        mv, t = memoryview(raw), memoryview(self.template)
        return all(mv[a:b] == t[a:b] for a, b in self._fixed)


def read_stamp_fields(raw: bytes) -> tuple[int, int]:
    """(sec, nanosec) of the stamp a message begins with (a Header's, or a Clock's); the
    message's length must have been checked."""
    sec, nsec = _STAMP.unpack_from(raw, len(HEADER))
    return int(sec), int(nsec)


def read_stamp(raw: bytes) -> int:
    """:func:`read_stamp_fields` in ns."""
    sec, nsec = read_stamp_fields(raw)
    return sec * 1_000_000_000 + nsec


def read_f64(raw: bytes, offset: int, n: int) -> np.ndarray:
    """n float64 at ``offset``, as a fresh (writable) array."""
    return np.frombuffer(raw, dtype="<f8", count=n, offset=offset).astype(float)


class StringsBlock:
    """A constant string sequence (a robot's joint names), encoded once per alignment."""

    def __init__(self, names: Sequence[str]) -> None:
        self.names = tuple(names)
        self._by_offset: dict[int, bytes] = {}

    def write(self, w: Writer) -> None:
        w._align(4)
        key = w.pos % 8  # every string is 4-aligned; what follows may need 8
        block = self._by_offset.get(key)
        if block is None:
            scratch = Writer()
            scratch.pos = w.pos
            scratch.parts = []
            scratch.strings(self.names)
            block = self._by_offset[key] = b"".join(scratch.parts)
        w.raw(block)


STAMP_REGION = (len(HEADER), len(HEADER) + 8)


# ---- the messages ---------------------------------------------------------------------------------


def joint_state(
    ns: int,
    frame_id: str,
    names: StringsBlock,
    position: np.ndarray | None,
    velocity: np.ndarray | None,
    effort: np.ndarray | None,
) -> bytes:
    """sensor_msgs/JointState."""
    w = Writer()
    w.header(ns, frame_id)
    names.write(w)
    w.f64_seq(position)
    w.f64_seq(velocity)
    w.f64_seq(effort)
    return w.bytes()


def odometry(ns: int, frame_id: str, child_frame_id: str, pose7: np.ndarray, twist6: np.ndarray) -> bytes:
    """nav_msgs/Odometry: position and quaternion (x y z w), linear and angular velocity; the
    covariances zero, as ``messages.odom_msg`` leaves them."""
    w = Writer()
    w.header(ns, frame_id)
    w.string(child_frame_id)
    w.f64_fixed(pose7)
    w.f64_fixed(_ZERO_COVARIANCE)
    w.f64_fixed(twist6)
    w.f64_fixed(_ZERO_COVARIANCE)
    return w.bytes()


def pose_stamped(ns: int, frame_id: str, position: np.ndarray, quat_xyzw: np.ndarray) -> bytes:
    """geometry_msgs/PoseStamped."""
    w = Writer()
    w.header(ns, frame_id)
    w.f64_fixed(np.concatenate([position, quat_xyzw]))
    return w.bytes()


def wrench_stamped(ns: int, frame_id: str, force: np.ndarray, torque: np.ndarray) -> bytes:
    """geometry_msgs/WrenchStamped."""
    w = Writer()
    w.header(ns, frame_id)
    w.f64_fixed(np.concatenate([force, torque]))
    return w.bytes()


def clock(ns: int) -> bytes:
    """rosgraph_msgs/Clock."""
    w = Writer()
    w.stamp(ns)
    return w.bytes()


#: One trajectory point: time_from_start (ns), positions, velocities, accelerations, effort.
TrajectoryPoint = tuple[int, "np.ndarray | None", "np.ndarray | None", "np.ndarray | None", "np.ndarray | None"]


def joint_trajectory(ns: int, frame_id: str, names: StringsBlock, points: Sequence[TrajectoryPoint]) -> bytes:
    """trajectory_msgs/JointTrajectory."""
    w = Writer()
    w.header(ns, frame_id)
    names.write(w)
    w.u32(len(points))
    for t_ns, *values in points:
        for x in values:
            w.f64_seq(x)
        w.stamp(t_ns)  # builtin_interfaces/Duration has Time's layout (int32 sec, uint32 nanosec)
    return w.bytes()


def diagnostic_array(
    ns: int, frame_id: str, level: int, name: str, message: str, hardware_id: str, values: Sequence[tuple[str, str]]
) -> bytes:
    """diagnostic_msgs/DiagnosticArray with one status."""
    w = Writer()
    w.header(ns, frame_id)
    w.u32(1)
    w.octet(level)
    w.string(name)
    w.string(message)
    w.string(hardware_id)
    w.u32(len(values))
    for k, v in values:
        w.string(k)
        w.string(v)
    return w.bytes()
