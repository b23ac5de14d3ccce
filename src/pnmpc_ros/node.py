"""Run one node of the suite: ``python -m pnmpc_ros.node NAME [--ros-args ...]``.

Exit status: 0 on Ctrl-C or external shutdown, 2 when the node refuses to start (a bad
parameter or config, named in the message).
"""

from __future__ import annotations

import sys

from . import ensure_ros_environment

ensure_ros_environment()

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from plant_sim.errors import PlantError
from pnmpc_core.errors import PnmpcError

from .nodes import NODE_CLASSES


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in NODE_CLASSES:
        print(f"usage: python -m pnmpc_ros.node {{{','.join(NODE_CLASSES)}}} [--ros-args ...]", file=sys.stderr)
        return 2
    name, ros_args = argv[0], argv[1:]
    rclpy.init(args=[sys.argv[0], *ros_args])
    node = None
    try:
        try:
            node = NODE_CLASSES[name]()
        except (PnmpcError, PlantError, ValueError) as exc:
            print(f"{name}: refusing to start: {exc}", file=sys.stderr)
            return 2
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():  # a real failure; a callback cut short by Ctrl-C is not one
            raise
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
