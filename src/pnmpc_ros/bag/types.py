"""Message classes by their ROS names (``sensor_msgs/msg/JointState``), for the recorder and
player, and the decoder that ``plot`` and ``replay`` run every message through."""

from __future__ import annotations

import importlib
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .reader import BagMessage

from .definitions import split_type
from .errors import BagError


def message_class(type_name: str) -> Any:
    pkg, kind, name = split_type(type_name)
    if kind != "msg":
        raise BagError(f"type {type_name}: only messages can be recorded or played")
    try:
        module = importlib.import_module(f"{pkg}.msg")
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise BagError(f"type {type_name}: its Python package {pkg} is not installed here") from None


class Decoder:
    """Deserializes a bag's messages with their types; one whose CDR does not decode is counted
    (per topic) and named on stderr (the first few of each topic), never passed on."""

    SHOWN_PER_TOPIC = 3

    def __init__(self, command: str) -> None:
        from rclpy.serialization import deserialize_message

        self.command = command
        self.skipped: dict[str, int] = {}
        self._deserialize = deserialize_message

    def __call__(self, msg: BagMessage, cls: Any) -> Any | None:
        """The message, or None if it does not decode as ``cls``."""
        try:
            return self._deserialize(msg.data, cls)
        except Exception as exc:  # rclpy raises RuntimeError (RMWError); other bad bytes, others
            n = self.skipped[msg.topic] = self.skipped.get(msg.topic, 0) + 1
            if n <= self.SHOWN_PER_TOPIC:
                why = " ".join(str(exc).split(",")[0].split())
                self.warn(
                    f"{msg.topic}: the message at log time {msg.log_time_ns} ns ({len(msg.data)} bytes) "
                    f"does not decode as {msg.type} ({why}); skipped"
                )
            return None

    def warn(self, line: str) -> None:
        print(f"pnmpc {self.command}: warning: {line}", file=sys.stderr)

    def summary(self) -> str:
        per = ", ".join(f"{topic} {n}" for topic, n in sorted(self.skipped.items()))
        return f"{sum(self.skipped.values())} messages did not decode and were skipped ({per})"
