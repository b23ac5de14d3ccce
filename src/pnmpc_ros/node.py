"""Run one node of the suite: ``python -m pnmpc_ros.node NAME [--ros-args ...]``.

Exit status: 0 on Ctrl-C, SIGTERM or external shutdown, also when the stop comes while the node
is still starting (it leaves quietly, without a traceback); 2 when the node refuses to start (a
bad parameter, config or ROS argument, named in the message).

SIGINT and SIGTERM are handled from the first statement on: only the standard library is
imported at the top, rclpy, numpy and the node classes in :func:`main`, after the handlers are
installed. The start script starts a node with both signals blocked, so that even one sent
while the interpreter itself starts up waits for these handlers. Started by the start script, a
node also ends when the script dies (:mod:`pnmpc_ros.lifeline`).
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import signal
import sys
import threading
from types import FrameType

from .lifeline import ERROR_FD_VAR, STOP_SIGNALS, die_with_parent, orphaned

# One BLAS thread per node: the suite's matrices are small, and idle BLAS threads that spin on
# two cores steal the time of the node that is computing. (Set before numpy is imported.)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
# No rendering in a node: without this, importing mujoco probes GLFW in a child Python process,
# whose broken-pipe traceback lands on the suite's stderr when the node is stopped meanwhile.
os.environ.setdefault("MUJOCO_GL", "disable")


#: A node's teardown (destroying it, rclpy's shutdown) takes a fraction of a second; past this,
#: under the start script's 5 s grace, it dumps every thread's stack on stderr and exits 1.
TEARDOWN_S = 4.0


class StopRequest:
    """The SIGINT and SIGTERM handler. Until the node has something to clean up (before
    rclpy.init) a stop exits at once, with status 0; from then on it sets :attr:`event`, which
    the start-up checks and the spin loop watches. The SIGTERM the kernel sends when the start
    script has died exits at once too: the whole suite is going, nobody waits for a clean end,
    and a clean one was seen to take seconds (rcl's shutdown, the executor's teardown) when the
    script's participant vanished outright; the nodes must be gone within 2 s."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.immediate = True

    def __call__(self, _signum: int, _frame: FrameType | None) -> None:
        if self.immediate or orphaned():
            os._exit(0)  # nothing made yet, or nobody left to do it for: the exit releases it all
        self.event.set()

    def install(self) -> None:
        for sig in STOP_SIGNALS:
            signal.signal(sig, self)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)  # a stop sent meanwhile arrives now


def refuse(text: str) -> None:
    """Say why the node does not start: to the start script's descriptor if it gave one, else stderr."""
    fd = os.environ.get(ERROR_FD_VAR)
    if fd:
        try:
            os.write(int(fd), (text + "\n").encode())
            return
        except (OSError, ValueError):
            pass
    print(text, file=sys.stderr, flush=True)


def main(argv: list[str] | None = None, stop: StopRequest | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    stop = StopRequest() if stop is None else stop
    with contextlib.suppress(ValueError, OSError):  # a stderr with no file (a test's capture)
        faulthandler.enable()  # a crash in rclpy's C++ side leaves the Python stacks on stderr
    # Importing pnmpc_ros (this package) has pointed the ament index at the PyPI ROS wheels.
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from plant_sim.errors import PlantError
    from pnmpc_core.errors import PnmpcError

    from .errors import SuiteError
    from .nodes import NODE_CLASSES

    if not argv or argv[0] not in NODE_CLASSES:
        refuse(f"usage: python -m pnmpc_ros.node {{{','.join(NODE_CLASSES)}}} [--ros-args ...]")
        return 2
    name, ros_args = argv[0], argv[1:]
    # From here on a stop is a request (the event) that the node honours once it can clean up.
    stop.immediate = False
    # Our own SIGINT/SIGTERM handling: the events executor is not woken by rclpy's, and a node
    # must leave within a fraction of a second when the start script stops the suite.
    try:
        rclpy.init(args=[sys.argv[0], *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as exc:  # rcl's RCLError: a ROS argument or params file it cannot parse
        refuse(f"{name}: refusing to start: {str(exc).split(', at /')[0]}")
        return 2
    node = None
    try:
        if stop.event.is_set():  # stopped while rclpy started: nothing more to do
            return 0
        try:
            node = NODE_CLASSES[name]()
        except (PnmpcError, PlantError, SuiteError, ValueError) as exc:
            refuse(f"{name}: refusing to start: {exc}")
            return 2
        # The events executor dispatches a ready message in ~20 us; the single-threaded one
        # rebuilds its wait set for every callback (~100-300 us with a suite node's entities).
        # spin_once in a loop: its spin() did not fire steady timers here.
        node.apply_cpu_affinity()
        node.apply_realtime_priority()
        executor = EventsExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop.event.is_set():
            executor.spin_once(timeout_sec=node.spin_timeout())
            node.poll()
            node.heartbeat()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():  # a real failure; a callback cut short by Ctrl-C is not one
            raise
    finally:
        # Bounded, with the stacks to show where: a node that hangs here is killed by the start
        # script after its 5 s grace, with nothing on stderr to say in what.
        with contextlib.suppress(ValueError, OSError):
            faulthandler.dump_traceback_later(TEARDOWN_S, exit=True)
        if node is not None:
            node.destroy_node()
        # Orphaned meanwhile (the start script died while the node was stopping): leave at once.
        if rclpy.ok() and not orphaned():
            rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
    return 0


if __name__ == "__main__":
    _stop = StopRequest()
    _stop.install()
    die_with_parent(sys.argv[1] if len(sys.argv) > 1 else "pnmpc_ros.node")
    code = main(stop=_stop)
    # Everything is released (node destroyed, rclpy shut down): skip the interpreter's teardown
    # of numpy, Pinocchio and MuJoCo, which takes a quarter of a second per node on two cores and
    # would push the start script past its one second to stop the suite after a death.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
