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

import logging
import math
import time
from collections import OrderedDict
from collections.abc import Callable
from functools import partial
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
from ..sched import cpu_list_text, parse_cpu_list, set_cpu_affinity, set_fifo_priority
from ..wiring import messages as m
from ..wiring import topology as topo
from ..wiring.authority import CommandAuthority, Unauthorised, other_publishers
from .parameters import COMMON, SCHEMAS, Param, ParameterError

TICK_S = 0.05  # a step also runs this often (wall clock) when nothing arrives
REJECTION_LOG_PERIOD_S = 1.0  # a rejection reason is logged at most this often, per topic
GRAPH_ASK_S = 1.0  # a refusal asks the graph who else publishes at most this often, per topic
RESEND_S = 0.2  # lockstep: re-send the current sample if no answer came (a late joiner)
HISTORY = 64  # stamped messages kept per topic
MAX_AHEAD_SAMPLES = 50  # a message stamped further ahead of the newest handled sample is refused


class Publisher(Protocol):
    def publish(self, msg: Any) -> None: ...


#: How a node's logic gets the publisher of a topic: an rclpy one in a node, a fake in a test.
PublisherFactory = Callable[[topo.Topic], Publisher]
#: Where the logic logs: rclpy's logger in a node, anything with these methods in a test.
Logger = Any


class Rejections:
    """Messages refused at a node's boundary, counted per topic and reason (cFS's rejected-command
    counters), and logged at most once a second per topic and reason, so that a flood of bad
    messages cannot flood the log too."""

    def __init__(self, log: Logger | None = None, now: Callable[[], float] = time.monotonic) -> None:
        self.counts: dict[tuple[str, str], int] = {}
        self._logged_at: dict[tuple[str, str], float] = {}
        self.log = log if log is not None else logging.getLogger("pnmpc")
        self.now = now

    def refuse(self, topic: str, reason: str, detail: str) -> None:
        key = (topic, reason)
        self.counts[key] = self.counts.get(key, 0) + 1
        t = self.now()
        if t - self._logged_at.get(key, -math.inf) >= REJECTION_LOG_PERIOD_S:
            self._logged_at[key] = t
            message = f"refused a message on {topic} ({reason}, {self.counts[key]} so far): {detail}"
            self.log.warning(message)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def values(self) -> list[tuple[str, object]]:
        """The counts as diagnostics values: ``rejected /topic reason``."""
        return [(f"rejected {t} {r}", n) for (t, r), n in sorted(self.counts.items())]


class StampedStore:
    """The latest messages of one topic by stamp, each with what its parser made of it;
    callbacks only put, steps only get."""

    def __init__(self) -> None:
        self._d: OrderedDict[int, Any] = OrderedDict()
        self._parsed: dict[int, Any] = {}
        self.puts = 0  # every arrival, repeats included
        self.max_ns = -1  # the newest stamp ever put

    def put(self, msg: Any, parsed: Any = None, ns: int | None = None) -> None:
        self.puts += 1
        ns = m.from_stamp(msg.header.stamp) if ns is None else ns
        self.max_ns = max(self.max_ns, ns)
        self._d[ns] = msg
        self._parsed[ns] = parsed
        while len(self._d) > HISTORY:
            old, _ = self._d.popitem(last=False)
            self._parsed.pop(old, None)

    def get(self, ns: int) -> Any | None:
        return self._d.get(ns)

    def parsed(self, ns: int) -> Any:
        return self._parsed.get(ns)

    def newest(self) -> int | None:
        return next(reversed(self._d)) if self._d else None

    def stamps_newest_first(self) -> list[int]:
        return list(reversed(self._d))

    def newest_at_or_before(self, ns: int) -> int | None:
        """The stamp of the newest message stamped ns or earlier."""
        return max((k for k in self._d if k <= ns), default=None)


def takes_cdr(handler: Callable[[Any], None]) -> Callable[[Any], None]:
    """``handler``, marked as taking its message serialised too: :meth:`SuiteNode.wire` then
    subscribes it to the bytes (rclpy's decoding costs more than the rest of a delivery)."""

    def take(msg: Any) -> None:
        handler(msg)

    take.takes_cdr = True  # type: ignore[attr-defined]
    return take


def _same_values(a: Any, b: Any) -> bool:
    """Whether two parsed messages say the same: equal arrays (NaN-free) in equal tuples."""
    if a is None or b is None:
        return False
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same_values(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray) and isinstance(b, np.ndarray):
        return a.shape == b.shape and bool(np.array_equal(a, b))
    return False


class SampleLogic:
    """The sample a node has handled, and what it re-sends when that sample comes again.

    Subclasses name their inputs in :meth:`handlers` and do their work in :meth:`step`.
    """

    def __init__(self, layout: TaskLayout, mode: str, Ts_ns: int, max_ahead_samples: int = MAX_AHEAD_SAMPLES) -> None:
        self.layout = layout
        self.mode = mode
        self.Ts_ns = Ts_ns
        self.max_ahead_ns = max_ahead_samples * Ts_ns
        self.done_ns = -1
        self._seen_puts = 0
        self._outputs: list[tuple[Publisher, Any]] = []
        self.rejections = Rejections()
        #: Realtime: sim time runs with the wall clock (``wall``, s), from the first sample taken.
        self.follows_wall = mode == "realtime"
        self.wall: Callable[[], float] = time.monotonic
        self._wall_origin: tuple[int, float] | None = None
        #: Signs or checks the signed topics (open unless the node was given a key).
        self.authority = CommandAuthority()
        #: Who publishes a signed topic besides its rightful publisher, as the graph says (for refusals).
        self.other_publishers: Callable[[topo.Topic], str] = lambda _topic: ""

    def wall_anchor_ns(self) -> int:
        """Realtime: where sim time has got by the wall clock since the first sample this node
        took (-1 before it, and in lockstep). A node that was starved, or lost samples, for longer
        than ``max_ahead_samples`` must take the samples that come after its gap: measured from
        what it took last, every one would be "future", for the rest of the run."""
        if self._wall_origin is None:
            return -1
        ns0, t0 = self._wall_origin
        return ns0 + round((self.wall() - t0) * 1e9)

    def note_taken(self, ns: int) -> None:
        """A sample stamped ``ns`` was taken: the first one sets the wall anchor's origin."""
        if self.follows_wall and self._wall_origin is None:
            self._wall_origin = (ns, self.wall())

    def unauthorised(self, msg: Any, topic: topo.Topic = topo.COMMAND) -> tuple[str, str] | None:
        """(reason, detail) when a message of a signed ``topic`` is not its rightful publisher's,
        else None. The reason names the other publishers that the graph shows, so that refusals
        are counted under their names."""
        why = self.authority.verify(msg, topic.name)
        if not why:
            return None
        others = self.other_publishers(topic)
        reason = f"unauthorised ({others})" if others else "unauthorised"
        return reason, f"{why}; other publishers of {topic.name}: {others or 'none seen'}"

    def handlers(self) -> list[tuple[topo.Topic, Callable[[Any], None]]]:
        """The topics this logic takes, each with the function that takes a message of it."""
        return []

    def guarded(self, topic: topo.Topic, take: Callable[[Any], None]) -> Callable[[Any], None]:
        """``take``, made unable to end the node: a malformed message is refused and counted, and
        an error in the node's own code is counted and logged, never raised into rclpy."""

        def handler(msg: Any) -> None:
            try:
                take(msg)
            except Unauthorised as exc:
                self.rejections.refuse(topic.name, exc.reason, str(exc))
            except m.MessageError as exc:
                self.rejections.refuse(topic.name, "malformed", str(exc))
            except Exception as exc:  # the boundary: nothing a message holds may end the node
                self.rejections.refuse(topic.name, "internal error", f"{type(exc).__name__}: {exc}")

        return handler

    def admit(
        self,
        topic: topo.Topic,
        store: StampedStore,
        msg: Any,
        ns: int,
        *,
        span_ns: int = 0,
        parsed: Any = None,
        late_ns: int = 0,
    ) -> bool:
        """The stamp rules every sample topic follows: not before the newest handled sample (a
        message covering ``span_ns`` after its stamp may start before it, and one of a topic whose
        late messages are still of use up to ``late_ns`` before it), not further ahead of it
        than ``max_ahead_samples``, and no second, different message for a stamp already held (a
        repeat of the same message is a re-send, and is let through; a message held serialised
        repeats one whose bytes differ, in padding, say, when what was ``parsed`` of the two is equal)."""
        if ns < 0:
            self.rejections.refuse(topic.name, "malformed", f"negative stamp {ns} ns")
            return False
        if self.done_ns >= 0 and ns + span_ns + late_ns < self.done_ns:
            detail = f"stamp {ns * 1e-9:.4f} s, handled up to {self.done_ns * 1e-9:.4f} s"
            self.rejections.refuse(topic.name, "stale", detail)
            return False
        # Ahead of what: in lockstep, of the newest handled sample (the loop never runs ahead); in
        # realtime, of the newest sample taken on this topic too, and of where the wall clock says
        # sim time is, since a node that fell behind must still take the samples that come now.
        anchor = self.done_ns
        if self.mode != "lockstep":
            anchor = max(anchor, store.max_ns, self.wall_anchor_ns())
        if anchor >= 0 and ns > anchor + self.max_ahead_ns:
            self.rejections.refuse(
                topic.name, "future", f"stamp {ns * 1e-9:.4f} s, more than {self.max_ahead_ns * 1e-9:g} s ahead"
            )
            return False
        held = store.get(ns)
        if held is not None and held is not msg and held != msg and not _same_values(store.parsed(ns), parsed):
            self.rejections.refuse(topic.name, "duplicate", f"a different message for stamp {ns * 1e-9:.4f} s")
            return False
        self.note_taken(ns)
        return True

    def stored(
        self,
        topic: topo.Topic,
        store: StampedStore,
        parse: Callable[[Any], Any] | None = None,
        span_ns: int = 0,
        decode: Callable[[bytes], tuple[int, Any]] | None = None,
        late_ns: int = 0,
    ) -> Callable[[Any], None]:
        """A guarded handler that checks the stamp and the content (``parse`` raises MessageError,
        or returns what the step will use), stores the message, then runs the step.

        With ``decode`` (serialised bytes to (stamp, what ``parse`` gives), or MessageError) the
        handler also takes the message serialised, and :meth:`SuiteNode.wire` subscribes it so:
        rclpy's decoding of a message costs more than the rest of its delivery
        (docs/performance.md)."""

        def take(msg: Any) -> None:
            if decode is not None and isinstance(msg, bytes):
                ns, parsed = decode(msg)
            else:
                ns = m.from_stamp(msg.header.stamp)
                parsed = parse(msg) if parse is not None else None
            if self.admit(topic, store, msg, ns, span_ns=span_ns, parsed=parsed, late_ns=late_ns):
                store.put(msg, parsed, ns)
                self.step()

        handler = self.guarded(topic, take)
        return takes_cdr(handler) if decode is not None else handler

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
        stamps = sorted(trigger.stamps_newest_first(), reverse=True)  # by stamp, whatever the arrival order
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

    def __init__(self, layout: TaskLayout, mode: str, Ts_ns: int, max_ahead_samples: int = MAX_AHEAD_SAMPLES) -> None:
        super().__init__(layout, mode, Ts_ns, max_ahead_samples)
        self.js, self.odom = StampedStore(), StampedStore()

    def handlers(self) -> list[tuple[topo.Topic, Callable[[Any], None]]]:
        return [
            (
                topo.JOINT_STATES,
                self.stored(
                    topo.JOINT_STATES,
                    self.js,
                    partial(m.parse_joint_state, self.layout),
                    decode=partial(m.decode_joint_state, self.layout),
                ),
            ),
            (topo.BASE_ODOM, self.stored(topo.BASE_ODOM, self.odom, m.parse_odom, decode=m.decode_odom)),
        ]

    def state(self, ns: int) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio's (q, v) of a stored sample, from what the parsers made of its messages."""
        (q_j, v_j), (q_b, v_b) = self.js.parsed(ns), self.odom.parsed(ns)
        return np.concatenate([q_b, q_j]), np.concatenate([v_b, v_j])

    def next_state(self, *others: StampedStore) -> tuple[int, np.ndarray, np.ndarray] | None:
        """(stamp, q, v) of the newest unhandled sample whose inputs (and ``others``) are all in."""
        ns = self.newest_complete(self.js, self.odom, *others)
        if ns is None:
            return None
        q, v = self.state(ns)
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
        split = self.params["servo"] and self.params["split_realtime_priority"] >= 0
        #: The parameter that gives this run's priority, and its value.
        self.priority_param = "split_realtime_priority" if split else "realtime_priority"
        self.priority: int = self.params[self.priority_param]
        self.model = RobotModel.from_yaml(Path(self.params["robot_config"]))
        self.layout = self.model.layout
        self.ctl_settings: ControllerSettings = load_controller_settings(Path(self.params["controller_config"]))
        ctx["controller_settings"] = self.ctl_settings
        self.params.update(declare_parameters(self, SCHEMAS[name], ctx))
        self.Ts = self.ctl_settings.sample_time_s
        self.Ts_ns = m.stamp_ns(self.Ts)
        self._counted: dict[str, CountingPublisher] = {}
        self._p_status = self.create_publisher(
            DiagnosticArray, topo.NODE_STATUS.name, topo.NODE_STATUS.qos_for(self.mode)
        )
        self.authority = CommandAuthority.from_env()  # the start script's key, if it gave one
        self._publishers_seen: dict[str, tuple[float, str]] = {}  # topic -> (when asked, names)
        self._status_due = -math.inf  # monotonic time of the next status (see heartbeat)

    def pub(self, topic: topo.Topic) -> CountingPublisher:
        """The publisher of ``topic``, with its type and QoS from the topology (a PublisherFactory)."""
        p = CountingPublisher(self.create_publisher(message_class(topic.type), topic.name, topic.qos_for(self.mode)))
        self._counted[topic.name] = p
        return p

    def wire(self, logic: SampleLogic) -> None:
        """Subscribe the logic's handlers, each to its topic with the topology's QoS."""
        self.logic = logic
        logic.rejections.log = self.get_logger()
        logic.authority = self.authority
        logic.other_publishers = self._other_publishers
        logic.max_ahead_ns = self.params["max_ahead_samples"] * self.Ts_ns
        self._subscriptions: list[Subscription] = [
            self.create_subscription(
                message_class(t.type), t.name, handler, t.qos_for(self.mode), raw=getattr(handler, "takes_cdr", False)
            )
            for t, handler in logic.handlers()
        ]

    def _other_publishers(self, topic: topo.Topic) -> str:
        """:func:`~pnmpc_ros.wiring.authority.other_publishers` of ``topic`` from the graph, asked
        again at most once a second (a flood of refusals must not become a flood of graph queries).
        An answer that names nobody is asked again after a tenth of that: a refused message came
        from someone, so the graph has not caught up yet (the endpoint's node name comes later
        than its samples, by a second and more on a loaded machine)."""
        at, names = self._publishers_seen.get(topic.name, (-math.inf, ""))
        now = time.monotonic()
        if now - at >= (GRAPH_ASK_S if names else 0.1 * GRAPH_ASK_S):
            infos = self.get_publishers_info_by_topic(topic.name)
            names = other_publishers([i.node_name for i in infos], topic.publisher)
            self._publishers_seen[topic.name] = (now, names)
        return names

    def start_stepping(self) -> None:
        """Besides after every arrival, run the logic's step at least every TICK_S."""
        self.create_timer(TICK_S, self.logic.step, clock=self.wall)

    def apply_realtime_priority(self) -> None:
        """Realtime mode: SCHED_FIFO for the whole node, or a warning and the normal scheduler."""
        if self.mode != "realtime":
            return
        if self.priority == 0:
            self.get_logger().info(f"normal scheduler ({self.priority_param} 0)")
            return
        refused = set_fifo_priority(self.priority)
        if refused:
            self.get_logger().warning(
                f"{self.priority_param} {self.priority}: SCHED_FIFO refused ({refused}); "
                "running on the normal scheduler"
            )
        else:
            self.get_logger().info(f"SCHED_FIFO priority {self.priority}")

    def apply_cpu_affinity(self) -> None:
        """Realtime mode: the node's threads on the CPUs of its ``cpus`` parameter, or a warning
        and the CPUs it was started with."""
        if self.mode != "realtime" or not self.params["cpus"]:
            return
        cpus = parse_cpu_list(self.params["cpus"])
        refused = set_cpu_affinity(cpus)
        if refused:
            self.get_logger().warning(f"cpus {self.params['cpus']}: refused ({refused}); running on the CPUs it had")
        else:
            self.get_logger().info(f"on CPUs {cpu_list_text(cpus)}")

    def publish_status(self) -> None:
        """How many messages this node has published on each topic, as of ``sent_at_ns`` (the
        wall clock that DDS stamps the messages with: a bag's messages compare against it)."""
        vals: list[tuple[str, object]] = [(topo.NODE_STATUS_SENT_AT, time.time_ns())]
        vals += [(f"published {name}", p.count) for name, p in self._counted.items()]
        done, level = 0, 0
        if hasattr(self, "logic"):
            done = max(self.logic.done_ns, 0)
            vals += [("rejected", self.logic.rejections.total), *self.logic.rejections.values()]
            level = 1 if self.logic.rejections.total else 0
        self._p_status.publish(m.diagnostics_msg(done, self.get_name(), level, "publication counts", vals))

    def heartbeat(self) -> None:
        """The status, every NODE_STATUS_PERIOD_S, sent by the spin loop itself: the start script
        takes it as proof that the loop turns. An executor timer fires on a thread of its own,
        which a loop busy at SCHED_FIFO on both cores starved for seconds (the start script then
        said hung of a node that was working)."""
        now = time.monotonic()
        if now >= self._status_due:
            self._status_due = now + topo.NODE_STATUS_PERIOD_S
            self.publish_status()

    def spin_timeout(self) -> float:
        """How long the spin loop may wait for work before calling :meth:`poll`."""
        return TICK_S

    def poll(self) -> None:
        """Work due on the wall clock, run by the spin loop between waits (the plant's ticks)."""
