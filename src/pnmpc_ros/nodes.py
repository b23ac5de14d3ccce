"""The suite's rclpy nodes: thin adapters around plant_sim and pnmpc_core.

Every node follows the same pattern (ros2_controllers, cFS): subscription callbacks only
store the latest messages; a fixed-rate step reads them, calls the core and publishes.
Samples are matched by their header stamps (integer nanoseconds of simulation time), so the
lockstep loop is deterministic: the plant advances only when the command answering its
current sample has arrived.

Run one node: ``python -m pnmpc_ros.node NAME --ros-args --params-file config/suite.yaml``.
"""

from __future__ import annotations

import dataclasses
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from plant_sim.errors import PlantError
from plant_sim.plant import Plant, load_plant_settings
from pnmpc_core.controller import (
    VARIANTS,
    GainSettings,
    PnmpcController,
    WeightSettings,
    even_blocking,
    load_controller_settings,
)
from pnmpc_core.description import default_config_dir
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel, task_kinematics
from pnmpc_core.process_model import ProcessModel, bias
from pnmpc_core.reference import make_reference
from pnmpc_core.settings import SettingsValueError
from pnmpc_core.urdf import PAYLOAD_LINK

from . import messages as m
from . import topology as topo
from .graph import subscribed_by
from .offline import initial_task_pose
from .sched import set_fifo_priority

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


class PlantSimulator(SuiteNode):
    """The truth plant: holds the last valid command, steps, publishes the sensors and /clock."""

    def __init__(self) -> None:
        super().__init__(topo.PLANT)
        self.declare_parameter("duration_s", 0.0, ParameterDescriptor(
            description="stop stepping at this simulation time (0: never)", read_only=True))  # fmt: skip
        self.declare_parameter("on_bad_command", "hold", ParameterDescriptor(
            description="hold the last valid command, or safe (zero torque), when a command is rejected",
            read_only=True))  # fmt: skip
        self.declare_parameter("wait_for_subscribers", 0, ParameterDescriptor(
            description="publish the first sample only once /joint_states has this many subscriptions",
            read_only=True))  # fmt: skip
        self.declare_parameter("wait_for_node", "", ParameterDescriptor(
            description="publish the first sample only once this node (a recorder) subscribes to every plant topic",
            read_only=True))  # fmt: skip
        self.declare_parameter("clock_every", 10, ParameterDescriptor(
            description="publish /clock every this many samples (and at the first and the last); "
                        "every message wakes every node that uses sim time", read_only=True))  # fmt: skip
        self.clock_every = self.get_parameter("clock_every").value
        if not isinstance(self.clock_every, int) or self.clock_every < 1:
            raise PnmpcError(f"parameter clock_every: must be an integer >= 1, got {self.clock_every!r}")
        self.declare_parameter("wait_for_clock_node", "", ParameterDescriptor(
            description="publish the first sample only once this node (the reference generator) subscribes to /clock",
            read_only=True))  # fmt: skip
        self.wait_for = int(self.get_parameter("wait_for_subscribers").value)
        self.wait_for_node = str(self.get_parameter("wait_for_node").value)
        self.wait_for_clock_node = str(self.get_parameter("wait_for_clock_node").value)
        self.duration = float(self.get_parameter("duration_s").value)
        self.on_bad = self.get_parameter("on_bad_command").value
        if self.on_bad not in ("hold", "safe"):
            raise PnmpcError(f"parameter on_bad_command: must be hold or safe, got {self.on_bad!r}")
        if self.duration < 0 or self.wait_for < 0:
            raise PnmpcError("parameters duration_s and wait_for_subscribers: must be >= 0")
        settings = load_plant_settings(Path(self.get_parameter("plant_config").value))
        self.plant = Plant(self.model.description, settings, joint_order=self.layout.joint_names)
        ratio = self.Ts / self.plant.timestep
        self.n_sub = int(round(ratio))
        if abs(ratio - self.n_sub) > 1e-9 or self.n_sub < 1:
            raise PnmpcError(f"sample time {self.Ts} s is not a whole multiple of the plant step {self.plant.timestep} s")
        q0, v0 = self.model.initial_state()
        self.plant.reset(q0, v0)
        self.p_js = self.pub(topo.JOINT_STATES, JointState)
        self.p_odom = self.pub(topo.BASE_ODOM, Odometry)
        self.p_ee = [self.pub(topo.ee_pose_topic(a), PoseStamped) for a in self.layout.arm_names]
        self.p_contact = self.pub(topo.CONTACT, WrenchStamped)
        self.p_clock = self.pub(topo.CLOCK_TOPIC, Clock)
        self.p_diag = self.pub(topo.PLANT_DIAGNOSTICS, DiagnosticArray)
        self._pending: deque[JointState] = deque(maxlen=HISTORY)  # every arrival is validated and counted
        self._arrivals: deque[tuple[int, float]] = deque(maxlen=HISTORY)
        self._sent_wall: OrderedDict[int, float] = OrderedDict()  # sample stamp -> wall time it went out
        self.latencies_ms: deque[float] = deque(maxlen=100_000)
        self.create_subscription(JointState, topo.COMMAND.name, self._store_command, topo.COMMAND.qos_for(self.mode))
        self.k = 0  # sample index
        self.counts = {"received": 0, "rejected": 0, "late": 0, "steps": 0, "overruns": 0}
        self.last_reject = ""
        self.tau = np.zeros(self.layout.n_v)
        self._sent_at = -1.0
        self.done = False
        self._ahead = False  # realtime: the next sample is integrated, waiting for its tick
        self._ahead_msgs: list[tuple[Any, Any]] = []  # and its messages, built
        self._next_tick = 0.0  # realtime: monotonic time of the next tick, once started
        if self.mode == "lockstep":
            self.start_stepping()
        self.create_timer(1.0, self._housekeeping, clock=WALL)

    @property
    def ns(self) -> int:
        return self.k * self.Ts_ns

    def _store_command(self, msg: JointState) -> None:
        self._pending.append(msg)
        self._arrivals.append((m.from_stamp(msg.header.stamp), time.monotonic()))
        if self.mode == "lockstep":
            self._step()
        else:
            self._integrate_ahead()

    def _sample_msgs(self) -> list[tuple[Any, Any]]:
        """The sensors of the current sample, as (publisher, message); the state topics first."""
        ns = self.ns
        meas = self.plant.measure()
        q, v = meas.q(), meas.v()
        msgs = [(self.p_js, m.joint_state_msg(self.layout, ns, q[7:], v[6:], self.plant.applied_tau[6:])),
                (self.p_odom, m.odom_msg(ns, q[:7], v[:6]))]  # fmt: skip
        if self.k % self.clock_every == 0 or self._sent_at < 0 or self.done:
            msgs.append((self.p_clock, Clock(clock=m.to_stamp(ns))))
        for i, p in enumerate(self.p_ee):
            msgs.append((p, m.pose_msg(ns, topo.WORLD_FRAME, meas.ee_position[i], meas.ee_quaternion[i])))
        msgs.append((self.p_contact, m.wrench_msg(ns, meas.contact_force)))
        return msgs

    def _publish_sample(self, sampled_at: float | None = None, msgs: list[tuple[Any, Any]] | None = None) -> None:
        """Send the current sample (``msgs``, if built ahead); ``sampled_at`` is the wall time the
        sample stands for (realtime: its tick), and latency is counted from it.

        Everything is built before anything is sent, so /joint_states and /base/odom go out
        back to back: a reader still busy with the first finds the second waiting, instead of
        going to sleep between them (a wake-up is what costs here).
        """
        msgs = self._sample_msgs() if msgs is None else msgs
        now = time.monotonic()
        self._sent_wall.setdefault(self.ns, now if sampled_at is None else sampled_at)
        while len(self._sent_wall) > HISTORY:
            self._sent_wall.popitem(last=False)
        for publisher, msg in msgs:
            publisher.publish(msg)
        self._sent_at = now

    def _take_command(self) -> int | None:
        """Validate every pending command; the stamp of the last valid one, or None."""
        while self._arrivals:  # latency: from a sample's publication to its command's arrival
            ns, at = self._arrivals.popleft()
            sent = self._sent_wall.pop(ns, None)
            if sent is not None:
                self.latencies_ms.append(1e3 * (at - sent))
        stamp = None
        while self._pending:
            msg = self._pending.popleft()
            self.counts["received"] += 1
            try:
                tau = m.parse_command(self.layout, msg)
            except m.MessageError as exc:
                self.counts["rejected"] += 1
                self.last_reject = str(exc)
                if self.on_bad == "safe":
                    self.tau = np.zeros_like(self.tau)
                continue
            self.tau = tau
            stamp = m.from_stamp(msg.header.stamp)
        return stamp

    def _advance(self) -> bool:
        """Integrate one sample under the held command; False if the plant diverged."""
        self.plant.set_command(self.tau)
        try:
            self.plant.step(self.n_sub)
        except PlantError as exc:
            self.done = True
            self.counts["diverged"] = 1
            self.get_logger().error(f"{exc}; the plant stops")
            self._housekeeping()
            return False
        self.k += 1
        self.counts["steps"] += 1
        if self.duration and self.ns >= m.stamp_ns(self.duration):
            self.done = True
            self.get_logger().info(f"reached t = {self.duration} s after {self.k} samples")
        return True

    def _started(self) -> bool:
        """Publish the first sample once the readers asked for are there."""
        if self._sent_at < 0:
            if self.p_js.get_subscription_count() >= self.wait_for and (
                    not self.wait_for_node or subscribed_by(self, self.wait_for_node, self._counted)) and (
                    not self.wait_for_clock_node or subscribed_by(self, self.wait_for_clock_node, [topo.CLOCK_TOPIC.name])):
                self._publish_sample(time.monotonic())
            return False
        return True

    def _resend_final(self) -> None:
        """Keep showing the final sample, so that a late joiner (the start script's monitor)
        still learns that the run reached its end."""
        if not self.counts.get("diverged") and not self._ahead and time.monotonic() - self._sent_at > RESEND_S:
            self._publish_sample()

    def _step(self) -> None:
        """Lockstep: advance when the command answering the current sample has arrived."""
        if self.done:
            self._resend_final()
            return
        if not self._started():
            return
        if self._take_command() == self.ns:
            if self._advance():
                self._publish_sample()
        elif time.monotonic() - self._sent_at > RESEND_S:
            self._publish_sample()  # nobody answered: a subscriber may have joined late

    def _integrate_ahead(self) -> None:
        """Realtime: the command answering the current sample is in, so integrate to the next one now.

        The state at tick k + 1 depends only on the state at k and the command held over the
        sample, so it can be computed as soon as that command arrives; it is published at the
        tick itself, as a sensor would sample it. The plant's own computation then stays off
        the loop's critical path.
        """
        if self.done or self._ahead or self._sent_at < 0:
            return
        if self._take_command() == self.ns:
            self._ahead = self._advance()
            if self._ahead:
                self._ahead_msgs = self._sample_msgs()  # the tick then only sends

    def spin_timeout(self) -> float:
        """Realtime: the spin loop waits no longer than to the next tick.

        The ticks come from the loop's own wait, not from an executor timer: a timer is handled
        on a thread of its own and costs a second thread wake-up per tick.
        """
        if self.mode != "realtime":
            return super().spin_timeout()
        return min(TICK_S, max(0.0, self._next_tick - time.monotonic()))

    def poll(self) -> None:
        if self.mode != "realtime":
            return
        now = time.monotonic()
        if now < self._next_tick:
            return
        if self._next_tick == 0.0:
            self._next_tick = now
        missed = int((now - self._next_tick) // self.Ts)  # whole ticks gone by: the plant fell behind
        self.counts["overruns"] += missed
        self._next_tick += (missed + 1) * self.Ts  # on the grid; missed ticks are skipped, not caught up
        self._tick(now)

    def _tick(self, tick: float) -> None:
        """Realtime: at every tick of the wall clock, publish the next sample, whatever arrived."""
        if not self._started():
            return
        if self._ahead:
            self._ahead = False
            self._publish_sample(tick, self._ahead_msgs)
            return
        if self.done:
            self._resend_final()
            return
        if self._take_command() != self.ns:
            self.counts["late"] += 1  # the command for this sample is not in: hold the last one
        if self._advance():
            self._publish_sample(tick)

    def _housekeeping(self) -> None:
        level = 1 if self.counts["rejected"] else 0
        lat = np.asarray(self.latencies_ms) if self.latencies_ms else np.zeros(1)
        vals = list(self.counts.items()) + [
            ("last_rejection", self.last_reject), ("t", self.ns * 1e-9),
            ("latency_median_ms", float(np.median(lat))), ("latency_p99_ms", float(np.percentile(lat, 99))),
            ("latency_p999_ms", float(np.percentile(lat, 99.9))), ("latency_max_ms", float(lat.max())),
            ("latency_samples", len(self.latencies_ms)), ("mode", self.mode),
        ]  # fmt: skip
        self.p_diag.publish(m.diagnostics_msg(self.ns, "plant_simulator", level, "commands", vals))


class ProcessModelNode(SuiteNode):
    """Fig. 2B: the nominal model driven by the plant's input; publishes y_m and d = y - y_m.

    y_m(k+1) goes out as soon as the command of sample k is in, a sample ahead of the
    measurement it predicts: the controller forms d(k+1) itself from it and never waits on
    this node after a measurement. d(k) follows here once y(k) arrives, for everyone else.
    """

    def __init__(self) -> None:
        super().__init__(topo.PROCESS)
        self.subscribe_state()
        self.cmd = StampedStore()
        self.sub(topo.COMMAND, JointState, self.cmd)
        self.p_out = self.pub(topo.MODEL_OUTPUT, JointState)
        self.p_bias = self.pub(topo.BIAS, JointState)
        self.process = ProcessModel(self.model, self.Ts)
        self.y_m: OrderedDict[int, tuple[np.ndarray, JointState]] = OrderedDict()  # by the stamp predicted
        self.predicted_ns = -1  # the newest sample whose successor has been predicted
        self.tau = np.zeros(self.layout.n_v)  # the last valid command
        self.start_stepping()

    def _step(self) -> None:
        self._predict()
        self._compare()

    def _predict(self) -> None:
        """y_m(k+1) from the state and the command of sample k, as soon as both are in."""
        ready = [k for k in self.js.stamps_newest_first() if k > self.predicted_ns and self.odom.get(k) is not None]
        if not ready:
            return
        if self.mode == "lockstep":  # every sample, in order
            k = ready[-1]
            if self.cmd.get(k) is not None:
                self._publish_prediction(k, self.cmd.get(k))
            return
        k = next((k for k in ready if self.cmd.get(k) is not None), None)
        if k is not None:
            self._publish_prediction(k, self.cmd.get(k))

    def _publish_prediction(self, k: int, cmd: JointState | None) -> None:
        q, v = m.state_from_msgs(self.layout, self.js.get(k), self.odom.get(k))
        try:
            tau = self.tau if cmd is None else m.parse_command(self.layout, cmd)
        except m.MessageError:
            tau = self.tau  # the plant rejects it too, and holds the last valid command
        self.tau = tau
        y_m = self.process.output(*self.process.predict(q, v, tau))
        n, ns = self.layout.n_task, k + self.Ts_ns
        msg = m.task_vector_msg(self.layout, ns, y_m[:n], y_m[n:])
        self.y_m[ns] = (y_m, msg)
        while len(self.y_m) > HISTORY:
            self.y_m.popitem(last=False)
        self.predicted_ns = max(self.predicted_ns, k)
        self.p_out.publish(msg)

    def _compare(self) -> None:
        """d(k) = y(k) - y_m(k) once y(k) is in; empty when no sample came before it."""
        ns = self.newest_complete(self.js, self.odom)
        if ns is None:
            return
        prev = ns - self.Ts_ns
        has_prev = self.js.get(prev) is not None and self.odom.get(prev) is not None
        if ns not in self.y_m and has_prev:
            if self.mode == "lockstep":
                return  # y_m(k) waits for the command of sample k - 1
            # Realtime: that command missed its deadline, so the plant held the newest one before.
            self._publish_prediction(prev, self.cmd.at_or_before(prev - 1))
        q, v = m.state_from_msgs(self.layout, self.js.get(ns), self.odom.get(ns))
        n = self.layout.n_task
        if ns in self.y_m:
            y_m, out = self.y_m[ns]
            d = bias(self.model, self.process.output(q, v), y_m)
            b = m.task_vector_msg(self.layout, ns, d[:n], d[n:])
            self.p_bias.publish(b)
        else:  # the first sample: nothing predicted it
            out, b = m.task_vector_msg(self.layout, ns, None, None), m.task_vector_msg(self.layout, ns, None, None)
            self.p_out.publish(out)
            self.p_bias.publish(b)
        self._outputs = [(self.p_out, out), (self.p_bias, b)]  # what a re-sent sample re-sends
        self.done_ns = ns


class KinematicsNode(SuiteNode):
    """Forward kinematics, J and Jdot v from the measured state; the URDF and the markers."""

    def __init__(self) -> None:
        super().__init__(topo.KINEMATICS)
        self.subscribe_state()
        self.p_state = self.pub(topo.TASK_STATE, JointState)
        self.p_jac = self.pub(topo.JACOBIAN, Float64MultiArray)
        self.p_jdv = self.pub(topo.JDOT_V, Float64MultiArray)
        self.p_markers = self.pub(topo.MARKERS, MarkerArray)
        self.pub(topo.ROBOT_DESCRIPTION, String).publish(String(data=self.model.urdf))
        self.ws = self.model.create_workspace()
        self.start_stepping()

    def _step(self) -> None:
        state = self.next_state()
        if state is None:
            return
        ns, q, v = state
        task_kinematics(self.model, self.ws, q, v)
        outputs = [
            (self.p_state, m.task_vector_msg(self.layout, ns, self.ws.mu, self.ws.mudot)),
            (self.p_jac, m.matrix_msg(self.ws.J, "task", "nu")),
            (self.p_jdv, m.vector_msg(self.ws.Jdot @ v, "task")),
        ]
        if (ns // self.Ts_ns) % 20 == 0:
            outputs.append((self.p_markers, self._markers(ns, q)))
        self.publish_outputs(ns, outputs)

    def _markers(self, ns: int, q: np.ndarray) -> MarkerArray:
        pm, data = self.model.pin_model, self.ws.data
        pin.framesForwardKinematics(pm, data, q)
        out = MarkerArray()
        bodies = [(self.model.description.spacecraft.body, "base_link")]
        for arm in self.model.description.arms:
            bodies += [(j.link, arm.link_name(k)) for k, j in enumerate(arm.joints)]
        if self.model.description.payload is not None:
            bodies.append((self.model.description.payload.body, PAYLOAD_LINK))
        for i, (body, frame) in enumerate(bodies):
            oMf = data.oMf[pm.getFrameId(frame)]
            centre = oMf.act(np.asarray(body.com_m, dtype=float))
            quat = pin.Quaternion(oMf.rotation).coeffs()
            mk = Marker()
            mk.header.stamp = m.to_stamp(ns)
            mk.header.frame_id = topo.WORLD_FRAME
            mk.ns, mk.id, mk.type, mk.action = "robot", i, Marker.CUBE, Marker.ADD
            mk.pose = m.pose_msg(ns, topo.WORLD_FRAME, centre, quat).pose
            mk.scale.x, mk.scale.y, mk.scale.z = (float(x) for x in body.box_m)
            mk.color.r, mk.color.g, mk.color.b, mk.color.a = 0.6, 0.65, 0.75, 0.9
            out.markers.append(mk)
        return out


class SampledReference:
    """The reference as received: the points of one reference message, one per sample from its stamp.

    A window stamped before the current sample (realtime, when the newest has not arrived)
    is read from the right offset, not from its first point.
    """

    def __init__(self, start_ns: int, Ts_ns: int, mu: np.ndarray, mud: np.ndarray, mudd: np.ndarray) -> None:
        self.start_ns, self.Ts_ns = start_ns, Ts_ns
        self.arrays = (mu, mud, mudd)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(t)
        i0 = round((m.stamp_ns(float(t[0])) - self.start_ns) / self.Ts_ns)
        i1 = i0 + len(t)
        mu, mud, mudd = self.arrays
        if i0 < 0 or i1 > len(mu):
            raise PnmpcError(f"reference has {len(mu)} points from t = {self.start_ns * 1e-9} s; "
                             f"the horizon needs points {i0} to {i1 - 1}")  # fmt: skip
        return mu[i0:i1], mud[i0:i1], mudd[i0:i1]

    def covers(self, ns: int, points: int) -> bool:
        i0 = (ns - self.start_ns) // self.Ts_ns
        return 0 <= i0 and i0 + points <= len(self.arrays[0])


class ControllerNode(SuiteNode):
    """The PNMPC: state, bias and reference in; actuator command and diagnostics out."""

    WEIGHTS = ("weights.position", "weights.velocity", "weights.input")
    GAINS = ("gains.omega", "gains.zeta", "gains.null_space_damping")

    def __init__(self) -> None:
        super().__init__(topo.CONTROLLER)
        s = self.ctl_settings
        self.declare_parameter("variant", s.variant, ParameterDescriptor(
            description="pnmpc | pnmpc1 | nmpc | passivity", read_only=True))  # fmt: skip
        self.declare_parameter("horizon", s.horizon, ParameterDescriptor(
            description="prediction horizon Np, in samples", read_only=True))  # fmt: skip
        for name in self.WEIGHTS:
            self.declare_parameter(name, float(getattr(s.weights, name.split(".")[1])),
                                   ParameterDescriptor(description=f"cost weight ({name}), takes effect next sample"))  # fmt: skip
        for name, text in zip(self.GAINS, ("omega of F_s (rad/s)", "damping ratio zeta of F_s",
                                           "null-space damping k_N (1/s)")):  # fmt: skip
            self.declare_parameter(name, float(getattr(s.gains, name.split(".")[1])),
                                   ParameterDescriptor(description=f"{text}, takes effect next sample"))  # fmt: skip
        variant = self.get_parameter("variant").value
        horizon = int(self.get_parameter("horizon").value)
        if variant not in VARIANTS:
            raise PnmpcError(f"parameter variant: must be one of {list(VARIANTS)}, got {variant!r}")
        if horizon < 1:
            raise PnmpcError(f"parameter horizon: must be >= 1, got {horizon}")
        blocking = s.blocking if horizon == s.horizon else even_blocking(horizon)
        try:
            weights, gains = self._weights_and_gains(lambda name: self.get_parameter(name).value)
        except PnmpcError as exc:
            raise PnmpcError(f"parameter {exc}") from None
        # Lockstep runs in simulation time: a wall-clock deadline would make it non-deterministic.
        deadline = s.deadline_s if self.mode == "realtime" else 0.0
        self.settings = dataclasses.replace(s, variant=variant, horizon=horizon, blocking=blocking, weights=weights,
                                            gains=gains, deadline_s=deadline)  # fmt: skip
        self.controller = PnmpcController(self.model, self.settings, make_reference(
            self.settings.reference, self.layout, initial_task_pose(self.model)))  # fmt: skip
        self.add_on_set_parameters_callback(self._on_parameters)
        self.subscribe_state()
        self.ym_store, self.ref_store = StampedStore(), StampedStore()
        self.sub(topo.MODEL_OUTPUT, JointState, self.ym_store)
        self.sub(topo.REFERENCE_TOPIC, JointTrajectory, self.ref_store)
        self._windows: OrderedDict[int, SampledReference] = OrderedDict()  # parsed once, by start stamp
        self.fallbacks = 0
        self.bias_held = 0  # realtime: samples whose y_m was not in, so the bias estimate was held
        self.reference_short = 0  # realtime: samples skipped because no reference window covered them
        self.p_cmd = self.pub(topo.COMMAND, JointState)
        self.p_diag = self.pub(topo.DIAGNOSTICS, DiagnosticArray)
        self._new_weights: WeightSettings | None = None
        self._new_gains: GainSettings | None = None
        self.start_stepping()

    def _reference_for(self, ns: int) -> SampledReference | None:
        """The newest window that holds this sample's whole horizon."""
        for start in self.ref_store.stamps_newest_first():
            if start > ns:
                continue
            if start not in self._windows:
                self._windows[start] = SampledReference(start, self.Ts_ns,
                                                        *m.parse_reference(self.layout, self.ref_store.get(start)))  # fmt: skip
                while len(self._windows) > 4:
                    self._windows.popitem(last=False)
            window = self._windows[start]
            return window if window.covers(ns, self.settings.horizon + 1) else None
        return None

    def _weights_and_gains(self, value: Callable[[str], Any]) -> tuple[WeightSettings, GainSettings]:
        """The settings from the parameters' values; PnmpcError naming the one that is wrong."""

        def build(cls: type, names: tuple[str, ...]) -> Any:
            values = {}
            for name in names:
                v = value(name)
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise PnmpcError(f"{name}: must be a number, got {v!r}")
                values[name.split(".")[1]] = float(v)
            try:
                return cls(**values)
            except SettingsValueError as exc:
                raise PnmpcError(f"{names[0].split('.')[0]}.{exc.key}: {exc.message}") from None

        return build(WeightSettings, self.WEIGHTS), build(GainSettings, self.GAINS)

    def _on_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate weights and gains as a whole; the step applies them at the next sample."""
        new = {p.name: p.value for p in params}
        if not any(n in new for n in self.WEIGHTS + self.GAINS):
            return SetParametersResult(successful=True)
        try:
            w, g = self._weights_and_gains(lambda name: new[name] if name in new else self.get_parameter(name).value)
        except PnmpcError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        try:
            self.controller.gain_matrices(g)  # the passivity settings must still admit F_s
        except PnmpcError as exc:
            return SetParametersResult(successful=False, reason=f"gains: {exc}")
        self._new_weights, self._new_gains = w, g
        return SetParametersResult(successful=True)

    def _step(self) -> None:
        if self.mode == "lockstep":  # exact: this sample's model output and reference
            state = self.next_state(self.ym_store)
            if state is None:
                return
            ns, q, v = state
            reference = self._reference_for(ns)
            if reference is None:
                return  # its window is on the way
            ym_msg = self.ym_store.get(ns)
        else:  # realtime: answer the newest state at once, with what is in
            state = self.next_state()
            if state is None:
                return
            ns, q, v = state
            reference = self._reference_for(ns)
            if reference is None:
                self.reference_short += 1  # no window covers this sample: the plant holds its command
                return
            ym_msg = self.ym_store.get(ns)
            if ym_msg is None:
                self.bias_held += 1
        if self._new_weights is not None:
            self.controller.set_weights(self._new_weights)
            self._new_weights = None
        if self._new_gains is not None:
            self.controller.set_gains(self._new_gains)
            self._new_gains = None
        y_m = None if ym_msg is None else m.parse_task_vector(self.layout, ym_msg)
        self.controller.reference = reference
        out = self.controller.step(ns * 1e-9, q, v, y_m=y_m)
        # The command first, on its own: the plant is waiting for it, nobody is for the diagnostics.
        cmd = m.command_msg(self.layout, ns, out.tau)
        self.p_cmd.publish(cmd)
        dg = out.diagnostics
        self.fallbacks += bool(dg.fallback)
        pos = self.layout.ee_position_slice(self.layout.arm_index(self.settings.reference.arm))
        vals = [("V", dg.V), ("supply_rate", dg.supply_rate), ("passivity_margin", dg.passivity_margin),
                ("passivity_scale", dg.passivity_scale), ("constraint_imposed", dg.constraint_imposed),
                ("status", dg.status), ("iterations", dg.iterations), ("solve_time_ms", 1e3 * dg.solve_time_s),
                ("step_time_ms", 1e3 * dg.step_time_s), ("fallback", dg.fallback),
                ("fallback_reason", dg.fallback_reason), ("position_error_m", float(np.linalg.norm(out.e[pos]))),
                ("fallbacks", self.fallbacks), ("bias_held", self.bias_held),
                ("reference_short", self.reference_short)]  # fmt: skip
        diag = m.diagnostics_msg(ns, "pnmpc_controller", 1 if dg.fallback else 0, dg.status, vals)
        self.p_diag.publish(diag)
        self._outputs = [(self.p_cmd, cmd), (self.p_diag, diag)]
        self.done_ns = ns


class ReferenceGenerator(SuiteNode):
    """Eq 23 (or hold, step), sent ahead of time as windows of one point per sample.

    A window goes out every ``window_every`` samples, a block ahead of its first sample, and
    holds ``lookahead`` points: enough for the controller's horizon from any sample of its
    block, and (by default) for one more block in case the next window is late. The node
    follows /clock, so it costs the loop nothing per sample.
    """

    def __init__(self) -> None:
        super().__init__(topo.REFERENCE)
        Np = self.ctl_settings.horizon
        self.declare_parameter("window_every", 10, ParameterDescriptor(
            description="samples between two reference windows", read_only=True))  # fmt: skip
        self.every = self.get_parameter("window_every").value
        if not isinstance(self.every, int) or self.every < 1:
            raise PnmpcError(f"parameter window_every: must be an integer >= 1, got {self.every!r}")
        self.declare_parameter("lookahead", 2 * self.every + Np + 1, ParameterDescriptor(
            description="points per window: at least window_every + horizon + 1", read_only=True))  # fmt: skip
        self.lookahead = self.get_parameter("lookahead").value
        if not isinstance(self.lookahead, int) or self.lookahead < self.every + Np + 1:
            raise PnmpcError(f"parameter lookahead: must be an integer >= window_every + horizon + 1 = "
                             f"{self.every + Np + 1}, got {self.lookahead!r}")  # fmt: skip
        self.reference = make_reference(self.ctl_settings.reference, self.layout, initial_task_pose(self.model))
        self.create_subscription(Clock, topo.CLOCK_TOPIC.name, self._on_clock, topo.CLOCK_TOPIC.qos)
        self.p_ref = self.pub(topo.REFERENCE_TOPIC, JointTrajectory)
        self.next_start = 0  # stamp of the next window to send
        self.last_clock = -1
        self.gap = 0  # the interval between the last two /clock messages
        self._sent: OrderedDict[int, JointTrajectory] = OrderedDict()  # the last windows, by start

    def _on_clock(self, msg: Clock) -> None:
        ns = m.from_stamp(msg.clock)
        if ns == self.last_clock:
            # The plant re-sends a sample nobody answered (a late joiner): the window it needs
            # goes out again, as every node re-sends its outputs for a repeated sample.
            start = ns - ns % (self.every * self.Ts_ns)
            if start in self._sent:
                self.p_ref.publish(self._sent[start])
            return
        if ns < self.last_clock:  # time went back (a replay looped): start again from there
            self.next_start = ns - ns % (self.every * self.Ts_ns)
        elif self.last_clock >= 0:
            self.gap = max(self.gap, ns - self.last_clock)
        self.last_clock = ns
        self._step()

    def window(self, start_ns: int) -> JointTrajectory:
        # Times from integer stamps: a sample's point is the same float whichever window holds it.
        t = (start_ns + self.Ts_ns * np.arange(self.lookahead)) * 1e-9
        mu, mud, mudd = self.reference.sample(t)
        return m.reference_msg(self.layout, start_ns, self.Ts_ns, mu, mud, mudd)

    def _step(self) -> None:
        """Every window whose block starts within a block (and one /clock interval) of now."""
        block = self.every * self.Ts_ns
        if self.next_start == 0 and self.last_clock > 0:  # joined late: the block now under way first
            self.next_start = self.last_clock - self.last_clock % block
        while self.last_clock >= 0 and self.next_start <= self.last_clock + block + self.gap:
            msg = self.window(self.next_start)
            self.p_ref.publish(msg)
            self._sent[self.next_start] = msg
            while len(self._sent) > 4:
                self._sent.popitem(last=False)
            self.done_ns = self.next_start
            self.next_start += block


NODE_CLASSES: dict[str, type[SuiteNode]] = {
    topo.PLANT: PlantSimulator,
    topo.PROCESS: ProcessModelNode,
    topo.KINEMATICS: KinematicsNode,
    topo.CONTROLLER: ControllerNode,
    topo.REFERENCE: ReferenceGenerator,
}
