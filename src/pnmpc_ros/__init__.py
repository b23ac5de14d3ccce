"""pnmpc_ros: the ROS 2 Jazzy node suite, the recorder, the player and the `pnmpc` command.

Importing this package sets up the environment the PyPI ROS wheels need (no setup file
to source); it does not import rclpy itself, so offline commands stay light.
"""

import os

# One BLAS thread for the offline commands too (set before numpy is imported, as
# pnmpc_ros.node does for the nodes): their matrices are small, and OpenBLAS threads that spin
# on a shared two-core machine made `pnmpc simulate` up to 9x slower (docs/performance.md).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

from .ros_env import ensure_ros_environment

ensure_ros_environment()
