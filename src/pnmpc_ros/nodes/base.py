"""What the five nodes share: the plain sample bookkeeping their logic is built on, and the rclpy
adapter that declares a node's parameters from its schema, loads its configs and wires its logic
to topics and timers.

Every node is two classes. Its logic is plain Python (no rclpy): it takes messages, keeps them by
stamp, and publishes through the publishers it is given, so tests drive it with fake publishers
and clocks. Its node is a thin rclpy adapter around the logic. A subscription callback stores the
message in the logic and then runs the logic's step at once; the step acts only once a sample's
inputs are complete. (Running the step from the callback rather than from a timer saves one
executor round per message, which on two cores is most of the loop's time: docs/performance.md.)

Samples are matched by their header stamps (integer nanoseconds of simulation time), so the
lockstep loop is deterministic: the plant advances only when the command answering its current
sample has arrived.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.subscription import Subscription

from pnmpc_core.controller import ControllerSettings, load_controller_settings
from pnmpc_core.model import RobotModel, TaskLayout

from ..bag.types import message_class
from ..sched import set_fifo_priority
from ..wiring import messages as m
from ..wiring import topology as topo
from .parameters import COMMON, SCHEMAS, Param, ParameterError

TICK_S = 0.05  # a step also runs this often (wall clock) when nothing arrives
RESEND_S = 0.2  # lockstep: re-send the current sample if no answer came (a late joiner)
HISTORY = 64  # stamped messages kept per topic


class Publisher(Protocol):
    def publish(self, msg: Any) -> None: ...


#: How a node's logic gets the publisher of a topic: an rclpy one in a node, a fake in a test.
PublisherFactory = Callable[[topo.Topic], Publisher]
#: Where the logic logs: rclpy's logger in a node, anything with these methods in a test.
Logger = Any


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


class SampleLogic:
    """The sample a node has handled, and what it re-sends when that sample comes again.

    Subclasses name their inputs in :meth:`handlers` and do their work in :meth:`step`.
    """

    def __init__(self, layout: TaskLayout, mode: str, Ts_ns: int) -> None:
        self.layout = layout
        self.mode = mode
        self.Ts_ns = Ts_ns
        self.done_ns = -1
        self._seen_puts = 0
        self._outputs: list[tuple[Publisher, Any]] = []

    def handlers(self) -> list[tuple[topo.Topic, Callable[[Any], None]]]:
        """The topics this logic takes, each with the function that takes a message of it."""
        return []

    def stored(self, store: StampedStore) -> Callable[[Any], None]:
        """A handler that stores the message, then runs the step."""

        def take(msg: Any) -> None:
            store.put(msg)
            self.step()

        return take

    def step(self) -> None:
        """Act on whatever sample is complete; does nothing when none is."""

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

    def publish_outputs(self, ns: int, outputs: list[tuple[Publisher, Any]]) -> None:
        """Publish a sample's outputs and keep them, for when the sample comes again."""
        for publisher, msg in outputs:
            publisher.publish(msg)
        self._outputs = outputs
        self.done_ns = ns


class StateLogic(SampleLogic):
    """A node logic that takes the measured state, /joint_states and /base/odom."""

    def __init__(self, layout: TaskLayout, mode: str, Ts_ns: int) -> None:
        super().__init__(layout, mode, Ts_ns)
        self.js, self.odom = StampedStore(), StampedStore()

    def handlers(self) -> list[tuple[topo.Topic, Callable[[Any], None]]]:
        return [(topo.JOINT_STATES, self.stored(self.js)), (topo.BASE_ODOM, self.stored(self.odom))]

    def next_state(self, *others: StampedStore) -> tuple[int, np.ndarray, np.ndarray] | None:
        """(stamp, q, v) of the newest unhandled sample whose inputs (and ``others``) are all in."""
        ns = self.newest_complete(self.js, self.odom, *others)
        if ns is None:
            return None
        q, v = m.state_from_msgs(self.layout, self.js.get(ns), self.odom.get(ns))
        return ns, q, v


class CountingPublisher:
    """A publisher that counts what it sends, for the node's status report."""

    def __init__(self, publisher: Any) -> None:
        self.publisher = publisher
        self.count = 0

    def publish(self, msg: Any) -> None:
        self.publisher.publish(msg)
        self.count += 1

    def get_subscription_count(self) -> int:
        return int(self.publisher.get_subscription_count())


def declare_parameters(node: Node, params: tuple[Param, ...], ctx: dict[str, Any]) -> dict[str, Any]:
    """Declare ``params`` on ``node`` in order and return their values, each validated against
    its schema entry; ParameterError naming the first one that is wrong. ``ctx`` is what a
    computed default or a check may read; each value joins it as it is read."""
    values: dict[str, Any] = {}
    for p in params:
        descriptor = ParameterDescriptor(description=p.description, read_only=p.read_only)
        try:
            value = node.declare_parameter(p.name, p.default_value(ctx), descriptor).value
        except ParameterException as exc:  # an override of the wrong type, e.g. a string for an integer
            raise ParameterError(f"parameter {p.name}: must be of type {p.type.__name__} ({exc})") from None
        values[p.name] = ctx[p.name] = p.validate(value, ctx)
    return values


class SuiteNode(Node):
    """The rclpy side of a node: parameters from the schema, configs, publishers, subscriptions,
    timers and the status report. A bad value refuses to start, naming the parameter or the file."""

    logic: SampleLogic

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.wall = RosClock(clock_type=ClockType.STEADY_TIME)  # timers must not wait for /clock: the plant makes it
        ctx: dict[str, Any] = {}
        self.params = declare_parameters(self, COMMON, ctx)
        self.mode: str = self.params["mode"]
        self.priority: int = self.params["realtime_priority"]
        self.model = RobotModel.from_yaml(Path(self.params["robot_config"]))
        self.layout = self.model.layout
        self.ctl_settings: ControllerSettings = load_controller_settings(Path(self.params["controller_config"]))
        ctx["controller_settings"] = self.ctl_settings
        self.params.update(declare_parameters(self, SCHEMAS[name], ctx))
        self.Ts = self.ctl_settings.sample_time_s
        self.Ts_ns = m.stamp_ns(self.Ts)
        self._counted: dict[str, CountingPublisher] = {}
        self._p_status = self.create_publisher(DiagnosticArray, topo.NODE_STATUS.name, topo.NODE_STATUS.qos)
        self.create_timer(topo.NODE_STATUS_PERIOD_S, self.publish_status, clock=self.wall)

    def pub(self, topic: topo.Topic) -> CountingPublisher:
        """The publisher of ``topic``, with its type and QoS from the topology (a PublisherFactory)."""
        p = CountingPublisher(self.create_publisher(message_class(topic.type), topic.name, topic.qos_for(self.mode)))
        self._counted[topic.name] = p
        return p

    def wire(self, logic: SampleLogic) -> None:
        """Subscribe the logic's handlers, each to its topic with the topology's QoS."""
        self.logic = logic
        self._subscriptions: list[Subscription] = [
            self.create_subscription(message_class(t.type), t.name, handler, t.qos_for(self.mode))
            for t, handler in logic.handlers()
        ]

    def start_stepping(self) -> None:
        """Besides after every arrival, run the logic's step at least every TICK_S."""
        self.create_timer(TICK_S, self.logic.step, clock=self.wall)

    def apply_realtime_priority(self) -> None:
        """Realtime mode: SCHED_FIFO for the whole node, or a warning and the normal scheduler."""
        if self.mode != "realtime" or self.priority == 0:
            return
        refused = set_fifo_priority(self.priority)
        if refused:
            self.get_logger().warning(
                f"realtime_priority {self.priority}: SCHED_FIFO refused ({refused}); running on the normal scheduler"
            )
        else:
            self.get_logger().info(f"SCHED_FIFO priority {self.priority}")

    def publish_status(self) -> None:
        """How many messages this node has published on each topic (so far, as of this message)."""
        vals = [(f"published {name}", p.count) for name, p in self._counted.items()]
        done = max(self.logic.done_ns, 0) if hasattr(self, "logic") else 0
        self._p_status.publish(m.diagnostics_msg(done, self.get_name(), 0, "publication counts", vals))

    def spin_timeout(self) -> float:
        """How long the spin loop may wait for work before calling :meth:`poll`."""
        return TICK_S

    def poll(self) -> None:
        """Work due on the wall clock, run by the spin loop between waits (the plant's ticks)."""
