"""Message classes by their ROS names (``sensor_msgs/msg/JointState``), for the recorder and player."""

from __future__ import annotations

import importlib
from typing import Any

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
