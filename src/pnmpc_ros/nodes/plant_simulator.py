"""The plant simulator node: the MuJoCo truth plant behind the actuator command and the sensors."""

from __future__ import annotations

import time
from collections import OrderedDict, deque
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from plant_sim.errors import PlantError
from plant_sim.plant import Plant, load_plant_settings
from pnmpc_core.errors import PnmpcError

from ..wiring import messages as m
from ..wiring import topology as topo
from ..wiring.graph import subscribed_by
from .base import HISTORY, RESEND_S, TICK_S, WALL, SuiteNode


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
