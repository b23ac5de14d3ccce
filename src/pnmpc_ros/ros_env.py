"""Make the PyPI ROS 2 Jazzy wheels usable without sourcing a setup file.

The wheels install their ament index under the environment's prefix; rclpy finds its
type support there, and ``ament_index_python`` (used by tools and by us for
``get_package_share_directory``) needs AMENT_PREFIX_PATH to point at it. Call
:func:`ensure_ros_environment` before importing rclpy.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def ros_prefix() -> Path:
    return Path(sys.prefix)


def ensure_ros_environment() -> None:
    """Add the environment's prefix to AMENT_PREFIX_PATH and default the RMW to Fast DDS."""
    prefix = str(ros_prefix())
    if (Path(prefix) / "share" / "ament_index").is_dir():
        current = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
        if prefix not in current:
            os.environ["AMENT_PREFIX_PATH"] = os.pathsep.join([prefix, *current])
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
