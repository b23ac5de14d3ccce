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
from pnmpc_core.controller import VARIANTS, PnmpcController, WeightSettings, even_blocking, load_controller_settings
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
        self.mode = self.get_parameter("mode").value
        if self.mode not in ("lockstep", "realtime"):
            raise PnmpcError(f"parameter mode: must be lockstep or realtime, got {self.mode!r}")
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
        self.wait_for = int(self.get_parameter("wait_for_subscribers").value)
        self.wait_for_node = str(self.get_parameter("wait_for_node").value)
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
        self.counts = {"received": 0, "rejected": 0, "late": 0, "steps": 0}
        self.last_reject = ""
        self.tau = np.zeros(self.layout.n_v)
        self._sent_at = -1.0
        self.done = False
        if self.mode == "realtime":
            self.create_timer(self.Ts, self._step, clock=WALL)
        else:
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

    def _publish_sample(self) -> None:
        ns = self.ns
        meas = self.plant.measure()
        q, v = meas.q(), meas.v()
        self.p_clock.publish(Clock(clock=m.to_stamp(ns)))
        self.p_js.publish(m.joint_state_msg(self.layout, ns, q[7:], v[6:], self.plant.applied_tau[6:]))
        self.p_odom.publish(m.odom_msg(ns, q[:7], v[:6]))
        for i, p in enumerate(self.p_ee):
            p.publish(m.pose_msg(ns, topo.WORLD_FRAME, meas.ee_position[i], meas.ee_quaternion[i]))
        self.p_contact.publish(m.wrench_msg(ns, meas.contact_force))
        self._sent_at = time.monotonic()
        self._sent_wall.setdefault(ns, self._sent_at)
        while len(self._sent_wall) > HISTORY:
            self._sent_wall.popitem(last=False)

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

    def _advance(self) -> None:
        self.plant.set_command(self.tau)
        try:
            self.plant.step(self.n_sub)
        except PlantError as exc:
            self.done = True
            self.counts["diverged"] = 1
            self.get_logger().error(f"{exc}; the plant stops")
            self._housekeeping()
            return
        self.k += 1
        self.counts["steps"] += 1
        self._publish_sample()
        if self.duration and self.ns >= m.stamp_ns(self.duration):
            self.done = True
            self.get_logger().info(f"reached t = {self.duration} s after {self.k} samples")

    def _step(self) -> None:
        if self.done:
            # Keep showing the final sample, so that a late joiner (the start script's monitor)
            # still learns that the run reached its end.
            if not self.counts.get("diverged") and time.monotonic() - self._sent_at > RESEND_S:
                self._publish_sample()
            return
        if self._sent_at < 0:
            if self.p_js.get_subscription_count() >= self.wait_for and (
                    not self.wait_for_node or subscribed_by(self, self.wait_for_node, self._counted)):
                self._publish_sample()
            return
        stamp = self._take_command()
        if self.mode == "realtime":
            if stamp != self.ns:
                self.counts["late"] += 1
            self._advance()
            return
        if stamp == self.ns:
            self._advance()
        elif time.monotonic() - self._sent_at > RESEND_S:
            self._publish_sample()  # nobody answered: a subscriber may have joined late

    def _housekeeping(self) -> None:
        level = 1 if self.counts["rejected"] else 0
        lat = np.asarray(self.latencies_ms) if self.latencies_ms else np.zeros(1)
        vals = list(self.counts.items()) + [
            ("last_rejection", self.last_reject), ("t", self.ns * 1e-9),
            ("latency_median_ms", float(np.median(lat))), ("latency_p99_ms", float(np.percentile(lat, 99))),
            ("latency_samples", len(self.latencies_ms)), ("mode", self.mode),
        ]  # fmt: skip
        self.p_diag.publish(m.diagnostics_msg(self.ns, "plant_simulator", level, "commands", vals))


class ProcessModelNode(SuiteNode):
    """Fig. 2B: the nominal model driven by the plant's input; publishes y_m and d = y - y_m."""

    def __init__(self) -> None:
        super().__init__(topo.PROCESS)
        self.subscribe_state()
        self.cmd = StampedStore()
        self.sub(topo.COMMAND, JointState, self.cmd)
        self.p_out = self.pub(topo.MODEL_OUTPUT, JointState)
        self.p_bias = self.pub(topo.BIAS, JointState)
        self.process = ProcessModel(self.model, self.Ts)
        self.prev: tuple[int, np.ndarray, np.ndarray] | None = None
        self.start_stepping()

    def _step(self) -> None:
        state = self.next_state()
        if state is None:
            return
        ns, q, v = state
        d = y_m = None
        if self.prev is not None and self.prev[0] == ns - self.Ts_ns:
            if self.mode == "lockstep":
                cmd = self.cmd.get(self.prev[0])
                if cmd is None:
                    return  # the command that drove the plant here has not arrived yet
            else:  # realtime: the plant applied the newest command it had, possibly an older one
                cmd = self.cmd.at_or_before(self.prev[0])
                if cmd is None:
                    cmd = m.command_msg(self.layout, 0, np.zeros(self.layout.n_v))
            tau = m.parse_command(self.layout, cmd)
            q_m, v_m = self.process.predict(self.prev[1], self.prev[2], tau)
            y_m = self.process.output(q_m, v_m)
            d = bias(self.model, self.process.output(q, v), y_m)
        n = self.layout.n_task
        out = m.task_vector_msg(self.layout, ns, None if y_m is None else y_m[:n], None if y_m is None else y_m[n:])
        b = m.task_vector_msg(self.layout, ns, None if d is None else d[:n], None if d is None else d[n:])
        self.publish_outputs(ns, [(self.p_out, out), (self.p_bias, b)])
        self.prev = (ns, q, v)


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
    """The reference as received: the points of the newest reference message."""

    def __init__(self, mu: np.ndarray, mud: np.ndarray, mudd: np.ndarray) -> None:
        self.arrays = (mu, mud, mudd)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = len(np.atleast_1d(t))
        mu, mud, mudd = self.arrays
        if n > len(mu):
            raise PnmpcError(f"reference has {len(mu)} points, the horizon needs {n}")
        return mu[:n], mud[:n], mudd[:n]


class ControllerNode(SuiteNode):
    """The PNMPC: state, bias and reference in; actuator command and diagnostics out."""

    WEIGHTS = ("weights.position", "weights.velocity", "weights.input")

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
        variant = self.get_parameter("variant").value
        horizon = int(self.get_parameter("horizon").value)
        if variant not in VARIANTS:
            raise PnmpcError(f"parameter variant: must be one of {list(VARIANTS)}, got {variant!r}")
        if horizon < 1:
            raise PnmpcError(f"parameter horizon: must be >= 1, got {horizon}")
        blocking = s.blocking if horizon == s.horizon else even_blocking(horizon)
        weights = WeightSettings(**{n.split(".")[1]: float(self.get_parameter(n).value) for n in self.WEIGHTS})
        # Lockstep runs in simulation time: a wall-clock deadline would make it non-deterministic.
        deadline = s.deadline_s if self.mode == "realtime" else 0.0
        self.settings = dataclasses.replace(s, variant=variant, horizon=horizon, blocking=blocking, weights=weights,
                                            deadline_s=deadline)  # fmt: skip
        self.controller = PnmpcController(self.model, self.settings, make_reference(
            self.settings.reference, self.layout, initial_task_pose(self.model)))  # fmt: skip
        self.add_on_set_parameters_callback(self._on_parameters)
        self.subscribe_state()
        self.bias_store, self.ref_store = StampedStore(), StampedStore()
        self.sub(topo.BIAS, JointState, self.bias_store)
        self.sub(topo.REFERENCE_TOPIC, JointTrajectory, self.ref_store)
        self.p_cmd = self.pub(topo.COMMAND, JointState)
        self.p_diag = self.pub(topo.DIAGNOSTICS, DiagnosticArray)
        self._new_weights: WeightSettings | None = None
        self.start_stepping()

    def _on_parameters(self, params: list[Parameter]) -> SetParametersResult:
        values = {n.split(".")[1]: float(self.get_parameter(n).value) for n in self.WEIGHTS}
        for p in params:
            if p.name in self.WEIGHTS:
                values[p.name.split(".")[1]] = float(p.value)
        try:
            w = WeightSettings(**values)
        except SettingsValueError as exc:
            return SetParametersResult(successful=False, reason=f"weights.{exc.key}: {exc.message}")
        self._new_weights = w
        return SetParametersResult(successful=True)

    def _step(self) -> None:
        if self.mode == "lockstep":  # exact: this sample's bias and reference
            state = self.next_state(self.bias_store, self.ref_store)
            if state is None:
                return
            ns, q, v = state
            b, ref = self.bias_store.get(ns), self.ref_store.get(ns)
        else:  # realtime: answer the newest state at once, with the newest bias and reference in
            state = self.next_state()
            if state is None:
                return
            ns, q, v = state
            b, ref = self.bias_store.at_or_before(ns), self.ref_store.at_or_before(ns)
            if b is None or ref is None:
                return
        if self._new_weights is not None:
            self.controller.set_weights(self._new_weights)
            self._new_weights = None
        d = m.parse_task_vector(self.layout, b)
        self.controller.reference = SampledReference(*m.parse_reference(self.layout, ref))
        out = self.controller.step(ns * 1e-9, q, v, d)
        dg = out.diagnostics
        pos = self.layout.ee_position_slice(self.layout.arm_index(self.settings.reference.arm))
        vals = [("V", dg.V), ("supply_rate", dg.supply_rate), ("passivity_margin", dg.passivity_margin),
                ("passivity_scale", dg.passivity_scale), ("constraint_imposed", dg.constraint_imposed),
                ("status", dg.status), ("iterations", dg.iterations), ("solve_time_ms", 1e3 * dg.solve_time_s),
                ("step_time_ms", 1e3 * dg.step_time_s), ("fallback", dg.fallback),
                ("fallback_reason", dg.fallback_reason), ("position_error_m", float(np.linalg.norm(out.e[pos])))]  # fmt: skip
        diag = m.diagnostics_msg(ns, "pnmpc_controller", 1 if dg.fallback else 0, dg.status, vals)
        self.publish_outputs(ns, [(self.p_cmd, m.command_msg(self.layout, ns, out.tau)), (self.p_diag, diag)])


class ReferenceGenerator(SuiteNode):
    """Eq 23 (or hold, step), published at each sample for the horizon ahead."""

    def __init__(self) -> None:
        super().__init__(topo.REFERENCE)
        self.declare_parameter("lookahead", self.ctl_settings.horizon + 1, ParameterDescriptor(
            description="points per reference message (at least the controller's horizon + 1)", read_only=True))  # fmt: skip
        self.lookahead = int(self.get_parameter("lookahead").value)
        if self.lookahead < 2:
            raise PnmpcError(f"parameter lookahead: must be >= 2, got {self.lookahead}")
        self.reference = make_reference(self.ctl_settings.reference, self.layout, initial_task_pose(self.model))
        self.js = StampedStore()
        self.sub(topo.JOINT_STATES, JointState, self.js)
        self.p_ref = self.pub(topo.REFERENCE_TOPIC, JointTrajectory)
        self.start_stepping()

    def _window(self, ns: int) -> Any:
        t = ns * 1e-9 + self.Ts * np.arange(self.lookahead)
        mu, mud, mudd = self.reference.sample(t)
        return m.reference_msg(self.layout, ns, self.Ts_ns, mu, mud, mudd)

    def _step(self) -> None:
        """Publish one sample ahead: the window for k + 1 when sample k is measured.

        The controller then finds its reference waiting; at the first sample both windows go out.
        """
        ns = self.next_sample(self.js)
        if ns is None:
            return
        outputs = [(self.p_ref, self._window(ns))] if self.done_ns < 0 or ns == 0 else []
        outputs.append((self.p_ref, self._window(ns + self.Ts_ns)))
        self.publish_outputs(ns, outputs)


NODE_CLASSES: dict[str, type[SuiteNode]] = {
    topo.PLANT: PlantSimulator,
    topo.PROCESS: ProcessModelNode,
    topo.KINEMATICS: KinematicsNode,
    topo.CONTROLLER: ControllerNode,
    topo.REFERENCE: ReferenceGenerator,
}
