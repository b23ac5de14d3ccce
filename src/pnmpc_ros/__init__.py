"""pnmpc_ros: the ROS 2 Jazzy node suite, the recorder, the player and the `pnmpc` command.

Importing this package sets up the environment the PyPI ROS wheels need (no setup file
to source); it does not import rclpy itself, so offline commands stay light.
"""

from .ros_env import ensure_ros_environment

ensure_ros_environment()
