"""Run one node of the suite: ``python -m pnmpc_ros.node NAME [--ros-args ...]``.

Exit status: 0 on Ctrl-C or external shutdown, 2 when the node refuses to start (a bad
parameter or config, named in the message).
"""

from __future__ import annotations

import os
import signal
import sys
import threading

# One BLAS thread per node: the suite's matrices are small, and idle BLAS threads that spin on
# two cores steal the time of the node that is computing. (Set before numpy is imported.)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

# Importing pnmpc_ros points the ament index at the PyPI ROS wheels, before rclpy loads.
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions

from plant_sim.errors import PlantError
from pnmpc_core.errors import PnmpcError

from .errors import SuiteError
from .nodes import NODE_CLASSES


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in NODE_CLASSES:
        print(f"usage: python -m pnmpc_ros.node {{{','.join(NODE_CLASSES)}}} [--ros-args ...]", file=sys.stderr)
        return 2
    name, ros_args = argv[0], argv[1:]
    # Our own SIGINT/SIGTERM handling: the events executor is not woken by rclpy's, and a node
    # must leave within a fraction of a second when the start script stops the suite.
    rclpy.init(args=[sys.argv[0], *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = None
    try:
        try:
            node = NODE_CLASSES[name]()
        except (PnmpcError, PlantError, SuiteError, ValueError) as exc:
            print(f"{name}: refusing to start: {exc}", file=sys.stderr)
            return 2
        # The events executor dispatches a ready message in ~20 us; the single-threaded one
        # rebuilds its wait set for every callback (~100-300 us with a suite node's entities).
        # spin_once in a loop: its spin() did not fire steady timers here.
        node.apply_realtime_priority()
        executor = EventsExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=node.spin_timeout())
            node.poll()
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
    code = main()
    # Everything is released (node destroyed, rclpy shut down): skip the interpreter's teardown
    # of numpy, Pinocchio and MuJoCo, which takes a quarter of a second per node on two cores and
    # would push the start script past its one second to stop the suite after a death.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
