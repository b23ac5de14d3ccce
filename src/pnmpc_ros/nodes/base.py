"""The suite's rclpy nodes: thin adapters around plant_sim and pnmpc_core.

Every node follows the same pattern (ros2_controllers, cFS): subscription callbacks only
store the latest messages; a fixed-rate step reads them, calls the core and publishes.
Samples are matched by their header stamps (integer nanoseconds of simulation time), so the
lockstep loop is deterministic: the plant advances only when the command answering its
current sample has arrived.

Run one node: ``python -m pnmpc_ros.node NAME --ros-args --params-file config/suite.yaml``.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState

from pnmpc_core.controller import (
    load_controller_settings,
)
from pnmpc_core.description import default_config_dir
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel

from ..sched import set_fifo_priority
from ..wiring import messages as m
from ..wiring import topology as topo

TICK_S = 0.05  # a step also runs this often (wall clock) when nothing arrives
WALL = RosClock(clock_type=ClockType.STEADY_TIME)  # timers must not wait for /clock: the plant makes it
RESEND_S = 0.2  # lockstep: re-send the current sample if no answer came (a late joiner)
HISTORY = 64  # stamped messages kept per topic


class StampedStore:
    """The latest messages of one topic by stamp; callbacks only put, steps only get."""

    def __init__(self) -> None:
        self._d: OrderedDict[int, Any] = OrderedDict()
        self.puts = 0  # every arrival, repeats included

    def put(self, msg: Any) -> None:
        self.puts += 1
        self._d[m.from_stamp(msg.header.stamp)] = msg
        while len(self._d) > HISTORY:
            self._d.popitem(last=False)

    def get(self, ns: int) -> Any | None:
        return self._d.get(ns)

    def newest(self) -> int | None:
        return next(reversed(self._d)) if self._d else None

    def stamps_newest_first(self) -> list[int]:
        return list(reversed(self._d))

    def at_or_before(self, ns: int) -> Any | None:
        """The newest message stamped ns or earlier."""
        for k in reversed(self._d):
            if k <= ns:
                return self._d[k]
        return None


class CountingPublisher:
    """A publisher that counts what it sends, for the node's status report."""

    def __init__(self, publisher: Any) -> None:
        self.publisher = publisher
        self.count = 0

    def publish(self, msg: Any) -> None:
        self.publisher.publish(msg)
        self.count += 1

    def __getattr__(self, name: str) -> Any:
        return getattr(self.publisher, name)


class SuiteNode(Node):
    """Common parameters and configuration loading; a bad value refuses to start."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        cfg = default_config_dir()
        for pname, default, text in (
            ("robot_config", str(cfg / "robot.yaml"), "robot description YAML (config/robot.yaml)"),
            ("plant_config", str(cfg / "plant.yaml"), "plant settings YAML (config/plant.yaml)"),
            ("controller_config", str(cfg / "controller.yaml"), "controller settings YAML"),
            ("mode", "lockstep", "lockstep (deterministic) or realtime"),
        ):
            self.declare_parameter(pname, default, ParameterDescriptor(description=text, read_only=True))
        self.declare_parameter("realtime_priority", 0, ParameterDescriptor(
            description="realtime mode: SCHED_FIFO priority of the node's threads, 1-99 (0: the normal scheduler)",
            read_only=True))  # fmt: skip
        self.mode = self.get_parameter("mode").value
        if self.mode not in ("lockstep", "realtime"):
            raise PnmpcError(f"parameter mode: must be lockstep or realtime, got {self.mode!r}")
        self.priority = self.get_parameter("realtime_priority").value
        if not isinstance(self.priority, int) or not 0 <= self.priority <= 99:
            raise PnmpcError(f"parameter realtime_priority: must be an integer 0-99, got {self.priority!r}")
        self.model = RobotModel.from_yaml(Path(self.get_parameter("robot_config").value))
        self.layout = self.model.layout
        self.ctl_settings = load_controller_settings(Path(self.get_parameter("controller_config").value))
        self.Ts = self.ctl_settings.sample_time_s
        self.Ts_ns = m.stamp_ns(self.Ts)

        self.done_ns = -1
        self._seen_puts = 0
        self._outputs: list[tuple[Any, Any]] = []
        self._counted: dict[str, CountingPublisher] = {}
        self._p_status = self.create_publisher(DiagnosticArray, topo.NODE_STATUS.name, topo.NODE_STATUS.qos)
        self.create_timer(topo.NODE_STATUS_PERIOD_S, self.publish_status, clock=WALL)

    def apply_realtime_priority(self) -> None:
        """Realtime mode: SCHED_FIFO for the whole node, or a warning and the normal scheduler."""
        if self.mode != "realtime" or self.priority == 0:
            return
        refused = set_fifo_priority(self.priority)
        if refused:
            self.get_logger().warning(f"realtime_priority {self.priority}: SCHED_FIFO refused ({refused}); "
                                      "running on the normal scheduler")  # fmt: skip
        else:
            self.get_logger().info(f"SCHED_FIFO priority {self.priority}")

    def next_sample(self, trigger: StampedStore) -> int | None:
        """The newest sample's stamp if it has not been handled yet.

        When the plant re-sends a sample (a late joiner missed it), the outputs already made
        for it are published again instead of recomputed.
        """
        ns = trigger.newest()
        if ns is None:
            return None
        if ns == self.done_ns:
            if trigger.puts > self._seen_puts:
                self._seen_puts = trigger.puts
                for publisher, msg in self._outputs:
                    publisher.publish(msg)
            return None
        self._seen_puts = trigger.puts  # arrivals up to now belong to this new sample
        return ns

    def newest_complete(self, trigger: StampedStore, *others: StampedStore) -> int | None:
        """The unhandled sample to answer now, once its inputs have all arrived.

        In lockstep that is the oldest unhandled sample. In realtime it is the newest complete
        one: a slower input must not starve the node while newer samples keep coming.
        """
        ns = self.next_sample(trigger)
        if ns is None:
            return None
        stamps = trigger.stamps_newest_first()
        if self.mode == "lockstep":
            # Every sample, in order: the oldest unhandled one, once all its inputs are in. (The
            # plant never runs ahead, but a bag replayed into a node may.)
            pending = [k for k in stamps if k > self.done_ns]
            if not pending:
                return None
            k = pending[-1]
            return k if all(o.get(k) is not None for o in others) else None
        for k in stamps:
            if k <= self.done_ns:
                return None
            if all(o.get(k) is not None for o in others):
                return k
        return None

    def subscribe_state(self) -> None:
        """The measured state, /joint_states and /base/odom, into self.js and self.odom."""
        self.js, self.odom = StampedStore(), StampedStore()
        self.sub(topo.JOINT_STATES, JointState, self.js)
        self.sub(topo.BASE_ODOM, Odometry, self.odom)

    def next_state(self, *others: StampedStore) -> tuple[int, np.ndarray, np.ndarray] | None:
        """(stamp, q, v) of the newest unhandled sample whose inputs (and ``others``) are all in."""
        ns = self.newest_complete(self.js, self.odom, *others)
        if ns is None:
            return None
        q, v = m.state_from_msgs(self.layout, self.js.get(ns), self.odom.get(ns))
        return ns, q, v

    def publish_outputs(self, ns: int, outputs: list[tuple[Any, Any]]) -> None:
        for publisher, msg in outputs:
            publisher.publish(msg)
        self._outputs = outputs
        self.done_ns = ns

    def pub(self, topic: topo.Topic, msg_type: type) -> CountingPublisher:
        p = CountingPublisher(self.create_publisher(msg_type, topic.name, topic.qos_for(self.mode)))
        self._counted[topic.name] = p
        return p

    def publish_status(self) -> None:
        """How many messages this node has published on each topic (so far, as of this message)."""
        vals = [(f"published {name}", p.count) for name, p in self._counted.items()]
        self._p_status.publish(m.diagnostics_msg(max(self.done_ns, 0), self.get_name(), 0, "publication counts", vals))

    def sub(self, topic: topo.Topic, msg_type: type, store: StampedStore) -> Any:
        """Subscribe: the callback stores, then runs the step, which acts once a sample is complete.

        (Running it here rather than from a guard condition saves one executor round per message,
        which on two cores is most of the loop's time.)"""

        def on_message(msg: Any) -> None:
            store.put(msg)
            self._step()  # reads the stores; does nothing until a sample's inputs are complete

        return self.create_subscription(msg_type, topic.name, on_message, topic.qos_for(self.mode))

    def spin_timeout(self) -> float:
        """How long the spin loop may wait for work before calling :meth:`poll`."""
        return TICK_S

    def poll(self) -> None:
        """Work due on the wall clock, run by the spin loop between waits (the plant's ticks)."""

    def start_stepping(self) -> None:
        """Besides after every arrival, run ``_step`` at least every TICK_S."""
        self.create_timer(TICK_S, self._step, clock=WALL)

    def _step(self) -> None:  # overridden
        raise NotImplementedError
