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

#: The suite's Fast DDS participant profile: a shorter discovery announcement period (see the file).
FASTDDS_PROFILE = Path(__file__).with_name("fastdds_profile.xml")
#: Where Fast DDS 2.x (Jazzy) looks for a default profile file, and the name Fast DDS 3 reads.
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def ros_prefix() -> Path:
    return Path(sys.prefix)


def ensure_ros_environment() -> None:
    """Add the environment's prefix to AMENT_PREFIX_PATH, default the RMW to Fast DDS, and give
    Fast DDS the suite's participant profile (every process of ours, and every child it starts,
    discovers the others within about half a second: see the profile)."""
    prefix = str(ros_prefix())
    if (Path(prefix) / "share" / "ament_index").is_dir():
        current = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
        if prefix not in current:
            os.environ["AMENT_PREFIX_PATH"] = os.pathsep.join([prefix, *current])
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if os.environ["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp" and not any(
        os.environ.get(v) for v in PROFILE_VARIABLES
    ):  # a profile file of the user's own is theirs to tune
        os.environ[PROFILE_VARIABLES[0]] = str(FASTDDS_PROFILE)
