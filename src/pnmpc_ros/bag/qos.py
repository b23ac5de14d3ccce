"""QoS profiles to and from rosbag2's ``offered_qos_profiles`` entries, and rosbag2's rule for
choosing a subscription's QoS from what the publishers offer."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from .errors import BagError
from .metadata import INFINITE

_ENUMS = {
    "history": HistoryPolicy,
    "reliability": ReliabilityPolicy,
    "durability": DurabilityPolicy,
    "liveliness": LivelinessPolicy,
}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")
_INFINITE_NS = INFINITE["sec"] * 1_000_000_000 + INFINITE["nsec"]


def _duration_dict(d: Duration) -> dict[str, int]:
    ns = d.nanoseconds
    if ns >= _INFINITE_NS:
        return dict(INFINITE)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_to_dict(q: QoSProfile) -> dict[str, Any]:
    """A profile as rosbag2 (Jazzy, metadata version 9) writes it: enums by lower-case name."""
    return {
        "history": q.history.name.lower(),
        "depth": int(q.depth),
        "reliability": q.reliability.name.lower(),
        "durability": q.durability.name.lower(),
        "deadline": _duration_dict(q.deadline),
        "lifespan": _duration_dict(q.lifespan),
        "liveliness": q.liveliness.name.lower(),
        "liveliness_lease_duration": _duration_dict(q.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions),
    }


def _enum(key: str, value: Any, where: str) -> Any:
    enum = _ENUMS[key]
    try:
        if isinstance(value, str):
            return enum[value.upper()]
        return enum(int(value))
    except (KeyError, ValueError, TypeError):
        raise BagError(f"{where}: QoS {key} {value!r} is not one of {[e.name.lower() for e in enum]}") from None


def _duration(key: str, value: Any, where: str) -> Duration:
    try:
        sec, nsec = int(value["sec"]), int(value["nsec"])
    except (KeyError, TypeError, ValueError):
        raise BagError(f"{where}: QoS {key} {value!r} is not {{sec, nsec}}") from None
    if sec * 1_000_000_000 + nsec >= _INFINITE_NS:
        return Duration(nanoseconds=_INFINITE_NS)
    return Duration(seconds=sec, nanoseconds=nsec)


def qos_from_dict(d: dict[str, Any], where: str) -> QoSProfile:
    """A recorded profile as one a publisher can use (an UNKNOWN or system-default history,
    as discovery reports it, becomes keep-last with the recorded depth or 10)."""
    history = _enum("history", d.get("history", 1), where)
    depth = int(d.get("depth", 10) or 10)
    if history not in (HistoryPolicy.KEEP_LAST, HistoryPolicy.KEEP_ALL):
        history = HistoryPolicy.KEEP_LAST
    kwargs: dict[str, Any] = {"history": history, "depth": depth}
    for key in ("reliability", "durability", "liveliness"):
        if key in d:
            kwargs[key] = _enum(key, d[key], where)
    for key in _DURATIONS:
        if key in d:
            dur = _duration(key, d[key], where)
            if dur.nanoseconds < _INFINITE_NS:
                kwargs[key] = dur
    kwargs["avoid_ros_namespace_conventions"] = bool(d.get("avoid_ros_namespace_conventions", False))
    return QoSProfile(**kwargs)


def qos_from_endpoints(offered: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """rosbag2's adaptation: reliable only if every publisher is, transient local only if every
    publisher is; so the subscription matches them all."""
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )
