"""Fault injection into the five nodes' logic, without DDS: hypothesis-generated bad messages on
every subscribed topic while the lockstep loop runs over an in-memory bus, and a controller and a
plant that fail.

The loop is gated at the plant's command input, so that between two samples every node has
handled the current one and the bad messages can be aimed at it: stale, future, negative and
duplicate stamps, NaN and Inf, wrong sizes, names, frames and spacing. Every one must be refused
by every node that takes its topic, none may end a node, and the run must equal a clean one to
1e-9. (A message with a valid content and a stamp no node has yet, from another publisher, is not
a bad message but an impostor: DDS gives rclpy no way to tell who sent it, see docs/reliability.md.)
"""

from __future__ import annotations

import copy
import math
from collections import Counter, defaultdict, deque
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from rosgraph_msgs.msg import Clock

from conftest import CONFIG, as_message
from plant_sim.plant import Plant, load_plant_settings
from pnmpc_core.controller import ControllerSettings, load_controller_settings
from pnmpc_core.model import RobotModel, initial_task_pose, kinetic_energy, mass_matrix
from pnmpc_core.reference import make_reference
from pnmpc_core.safety import safe_damping_torque
from pnmpc_ros.nodes.base import MAX_AHEAD_SAMPLES
from pnmpc_ros.nodes.kinematics import KinematicsLogic
from pnmpc_ros.nodes.parameters import CONTROLLER
from pnmpc_ros.nodes.plant_simulator import PlantLogic, PlantLoopSettings
from pnmpc_ros.nodes.pnmpc_controller import ControllerLogic, controller_settings
from pnmpc_ros.nodes.process_model import ProcessModelLogic
from pnmpc_ros.nodes.reference_generator import ReferenceLogic
from pnmpc_ros.wiring import messages as m
from pnmpc_ros.wiring import topology as topo

pytestmark = pytest.mark.faults

TS = 0.002
TS_NS = 2_000_000
MESSAGES_PER_TOPIC = 10_000
FUZZED = (topo.COMMAND, topo.JOINT_STATES, topo.BASE_ODOM, topo.MODEL_OUTPUT, topo.REFERENCE_TOPIC, topo.CLOCK_TOPIC)


class GatedLoop:
    """The five logics over an in-memory bus, the plant's commands held at a gate: ``sample()``
    lets the plant take its command and runs the loop until the next sample is handled by all."""

    def __init__(self, model: RobotModel, settings: ControllerSettings) -> None:
        self.queue: deque[tuple[str, Any]] = deque()
        self.gate: deque[Any] = deque()
        self.log: dict[str, list[Any]] = defaultdict(list)
        self.handlers: dict[str, list[tuple[Any, Any]]] = defaultdict(list)
        plant_model = Plant(
            model.description, load_plant_settings(CONFIG / "plant.yaml"), joint_order=model.layout.joint_names
        )
        plant_model.reset(*model.initial_state())
        # A clock that stands still: the plant never re-sends a sample or reports a stall, which
        # would depend on how fast this machine runs the loop.
        self.plant = PlantLogic(
            model.layout, plant_model, TS, "lockstep", PlantLoopSettings(), self.pub, now=lambda: 0.0
        )
        ctx: dict[str, Any] = {"controller_settings": settings}
        run, _, _ = controller_settings(settings, {p.name: p.default_value(ctx) for p in CONTROLLER}, "lockstep")
        ref = make_reference(settings.reference, model.layout, initial_task_pose(model))
        self.logics = [
            self.plant,
            ProcessModelLogic(model, TS, "lockstep", self.pub),
            KinematicsLogic(model, TS_NS, "lockstep", self.pub),
            ControllerLogic(model, run, "lockstep", self.pub),
            ReferenceLogic(model.layout, ref, TS_NS, 10, 2 * 10 + settings.horizon + 1, self.pub),
        ]
        for logic in self.logics:
            for topic, handler in logic.handlers():
                self.handlers[topic.name].append((logic, handler))
        self.plant.step()
        self._deliver()

    def pub(self, topic: topo.Topic) -> Any:
        loop = self

        class _Pub:
            def publish(self, msg: Any) -> None:
                msg = as_message(topic, msg)
                loop.queue.append((topic.name, msg))
                loop.log[topic.name].append(msg)

        return _Pub()

    def _deliver(self) -> None:
        while self.queue:
            name, msg = self.queue.popleft()
            for logic, handler in self.handlers[name]:
                if logic is self.plant:
                    self.gate.append((handler, msg))
                else:
                    handler(msg)

    def sample(self) -> None:
        while self.gate:
            handler, msg = self.gate.popleft()
            handler(msg)
        self._deliver()

    def inject(self, topic: topo.Topic, msg: Any) -> int:
        """Hand a message to every node that takes ``topic``, at once; how many took it."""
        for _logic, handler in self.handlers[topic.name]:
            handler(msg)
        return len(self.handlers[topic.name])

    def refused(self) -> int:
        return sum(logic.rejections.total for logic in self.logics)

    def latest(self, topic: topo.Topic) -> Any:
        return self.log[topic.name][-1]

    def ee_positions(self) -> dict[int, tuple[float, float, float]]:
        return {
            m.from_stamp(p.header.stamp): (p.pose.position.x, p.pose.position.y, p.pose.position.z)
            for p in self.log["/left/ee_pose"]
        }


@pytest.fixture(scope="module")
def ctl_settings() -> ControllerSettings:
    return load_controller_settings(CONFIG / "controller.yaml")


def _bad_stamp(draw: st.DrawFn, ns: int, span: int = 0) -> int:
    """A stamp every node refuses: stale, too far ahead, or negative. (What is drawn does not
    depend on the loop's state, as hypothesis requires; the stamp is then placed from it.)"""
    kind = draw(st.sampled_from(["stale", "future", "negative"]))
    k = draw(st.integers(3, 10**6))
    if kind == "stale":
        return ns - span - TS_NS * k
    if kind == "future":
        return ns + TS_NS * (MAX_AHEAD_SAMPLES + k)
    return -k * 1_000_003


BAD_FLOATS = st.sampled_from([math.nan, math.inf, -math.inf])


@st.composite
def bad_message(draw: st.DrawFn, loop: GatedLoop, topic: topo.Topic) -> Any:
    """A copy of the newest real message of ``topic``, spoilt in one way every node detects."""
    ns = loop.plant.ns
    if topic is topo.CLOCK_TOPIC:
        last = m.from_stamp(loop.latest(topic).clock)
        kind = draw(st.sampled_from(["negative", "stale", "future"]))
        k = draw(st.integers(1, 10**9))
        stamp = {
            "negative": -k,
            "stale": last - 1 - k % max(last, 1),
            "future": last + (MAX_AHEAD_SAMPLES + 1) * TS_NS + k,
        }
        return Clock(clock=m.to_stamp(stamp[kind]))
    msg = copy.deepcopy(loop.latest(topic))
    kinds = ["stamp", "value"]
    if topic in (topo.JOINT_STATES, topo.COMMAND, topo.MODEL_OUTPUT):
        kinds += ["names", "size", "unknown", "duplicate"]
    if topic is topo.BASE_ODOM:
        kinds += ["frame", "quaternion", "duplicate"]
    if topic is topo.JOINT_STATES:
        kinds += ["frame"]
    if topic is topo.REFERENCE_TOPIC:
        kinds += ["empty", "ragged", "names", "spacing", "duplicate"]
    kind = draw(st.sampled_from(kinds))
    if kind == "stamp":
        span = (len(msg.points) - 1) * TS_NS if topic is topo.REFERENCE_TOPIC else 0
        msg.header.stamp = m.to_stamp(_bad_stamp(draw, ns, span))
        return msg
    if kind == "duplicate":  # a second, different message for a stamp every taker already holds
        if topic is topo.COMMAND:
            msg.header.stamp = m.to_stamp(ns - TS_NS)  # the plant used it; the process model holds it
        msg = _perturbed(msg, topic, draw(st.floats(1e-6, 1.0)))
        return msg
    if kind == "value":
        return _with_value(msg, topic, draw(BAD_FLOATS), draw(st.integers(0, 10**6)))
    if kind == "frame":
        if topic is topo.BASE_ODOM:
            msg.child_frame_id = draw(st.sampled_from(["", "world", "left_ee", "base"]))
        else:
            msg.header.frame_id = draw(st.sampled_from(["", "world", "map"]))
        return msg
    if kind == "quaternion":
        o = msg.pose.pose.orientation
        o.w += draw(st.floats(0.01, 1e6))
        return msg
    if kind in ("names", "unknown"):
        names = list(msg.joint_names if topic is topo.REFERENCE_TOPIC else msg.name)
        i = draw(st.integers(0, len(names) - 1))
        if kind == "unknown":
            names[i] = draw(st.sampled_from(["", "elbow", "left_joint_99", "base_x "]))
        else:
            names[i] = names[(i + 1) % len(names)]  # one named twice, one missing
        if topic is topo.REFERENCE_TOPIC:
            msg.joint_names = names
        else:
            msg.name = names
        return msg
    if kind == "size":
        n = draw(st.sampled_from([0, 1, 5000]))
        field = "effort" if topic is topo.COMMAND else "position"
        setattr(msg, field, [0.0] * n)
        return msg
    if kind == "empty":
        msg.points = []
        return msg
    if kind == "ragged":
        p = msg.points[draw(st.integers(0, len(msg.points) - 1))]
        p.positions = list(p.positions)[:-1]
        return msg
    if kind == "spacing":
        p = msg.points[draw(st.integers(1, len(msg.points) - 1))]
        p.time_from_start.nanosec += draw(st.integers(1, 999))
        return msg
    raise AssertionError(kind)


def _with_value(msg: Any, topic: topo.Topic, bad: float, where: int) -> Any:
    if topic is topo.BASE_ODOM:
        fields = [msg.pose.pose.position, msg.twist.twist.linear, msg.twist.twist.angular]
        setattr(fields[where % 3], "xyz"[(where // 3) % 3], bad)
        return msg
    if topic is topo.REFERENCE_TOPIC:
        p = msg.points[where % len(msg.points)]
        values = list(p.positions)
        values[where % len(values)] = bad
        p.positions = values
        return msg
    field = "effort" if topic is topo.COMMAND else ("position" if where % 2 else "velocity")
    values = list(getattr(msg, field))
    values[where % len(values)] = bad
    setattr(msg, field, values)
    return msg


def _perturbed(msg: Any, topic: topo.Topic, delta: float) -> Any:
    if topic is topo.BASE_ODOM:
        msg.twist.twist.linear.x += delta
    elif topic is topo.REFERENCE_TOPIC:
        values = list(msg.points[0].positions)
        values[0] += delta
        msg.points[0].positions = values
    else:
        field = "effort" if topic is topo.COMMAND else "position"
        values = list(getattr(msg, field))
        values[0] += delta
        setattr(msg, field, values)
    return msg


def test_bad_messages_on_every_topic_are_refused_by_every_node_and_change_nothing(model, ctl_settings) -> None:
    """10,000 bad messages per subscribed topic (hypothesis), injected between the samples of a
    lockstep run: each is refused by every node that takes the topic, no node raises, every
    command stays finite and within the limits, and the run equals a clean one to 1e-9."""
    clean = GatedLoop(model, ctl_settings)
    loop = GatedLoop(model, ctl_settings)
    for _ in range(20):  # past the start, so that every node has handled samples
        clean.sample()
        loop.sample()
    sent: Counter[str] = Counter()
    deliveries = 0
    per_example = 10
    examples = MESSAGES_PER_TOPIC // per_example

    @settings(
        max_examples=examples,
        phases=[Phase.generate],
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
    )
    @given(st.data())
    def fuzz(data: st.DataObject) -> None:
        nonlocal deliveries
        for topic in FUZZED:
            for _ in range(per_example):
                msg = data.draw(bad_message(loop, topic))
                before = loop.refused()
                takers = loop.inject(topic, msg)
                deliveries += takers
                sent[topic.name] += 1
                assert loop.refused() - before == takers, (topic.name, msg)
        loop.sample()
        clean.sample()

    fuzz()
    for topic in FUZZED:
        assert sent[topic.name] >= MESSAGES_PER_TOPIC, (topic.name, sent[topic.name])
    assert loop.refused() == deliveries
    reasons = Counter(r for logic in loop.logics for (_t, r), n in logic.rejections.counts.items() for _ in range(n))
    print(f"bad messages: {dict(sent)}; refusals by reason: {dict(reasons)}")
    assert reasons["internal error"] == 0
    for msg in loop.log[topo.COMMAND.name]:
        tau = np.asarray(msg.effort)
        assert np.all(np.isfinite(tau))
        assert np.all(np.abs(tau) <= model.torque_limits)
    a, b = loop.ee_positions(), clean.ee_positions()
    assert sorted(a) == sorted(b)
    assert len(a) > examples
    err = max(float(np.max(np.abs(np.subtract(a[k], b[k])))) for k in a)
    assert err <= 1e-9, err


def test_a_controller_that_fails_sends_the_safe_command_flagged_at_error(model, ctl_settings, monkeypatch) -> None:
    loop = GatedLoop(model, ctl_settings)
    ctl = loop.logics[3]
    assert isinstance(ctl, ControllerLogic)
    for _ in range(5):
        loop.sample()

    def broken(*_a: object, **_k: object) -> None:
        raise ZeroDivisionError("injected")

    monkeypatch.setattr(ctl.controller, "step", broken)
    loop.sample()
    cmd, diag = loop.latest(topo.COMMAND), loop.latest(topo.DIAGNOSTICS)
    state = loop.log[topo.JOINT_STATES.name][-1], loop.log[topo.BASE_ODOM.name][-1]
    q, v = m.state_from_msgs(model.layout, *state)
    expected = safe_damping_torque(mass_matrix(model, model.create_workspace(), q), v, model.torque_limits)
    np.testing.assert_array_equal(m.parse_command(model.layout, cmd), expected)
    assert diag.status[0].level == bytes([2])
    assert "ZeroDivisionError: injected" in {kv.key: kv.value for kv in diag.status[0].values}["fallback_reason"]
    assert float(np.dot(expected, v)) <= 0.0  # the safe command takes energy out

    monkeypatch.setattr(
        ctl.controller, "step", lambda *_a, **_k: type("Out", (), {"tau": np.full(model.layout.n_v, np.nan)})()
    )
    loop.sample()  # a non-finite torque never reaches /pnmpc/command either
    assert np.all(np.isfinite(m.parse_command(model.layout, loop.latest(topo.COMMAND))))
    assert ctl.safe_commands == 2


def test_in_realtime_the_plant_enters_safe_without_commands_and_energy_does_not_rise(model) -> None:
    from test_node_logic import FakeClock, FakePublishers

    plant_model = Plant(
        model.description, load_plant_settings(CONFIG / "plant.yaml"), joint_order=model.layout.joint_names
    )
    q0, v0 = model.initial_state()
    v0 = v0.copy()
    v0[6:] = 0.5  # moving joints: there is energy to take out
    plant_model.reset(q0, v0)
    pubs, clock = FakePublishers(), FakeClock()
    settings = PlantLoopSettings(command_timeout_samples=3, command_resume_samples=2)
    ws = model.create_workspace()
    plant = PlantLogic(
        model.layout,
        plant_model,
        TS,
        "realtime",
        settings,
        pubs,
        now=clock,
        inertia=lambda q: mass_matrix(model, ws, q),
    )
    plant.poll()
    energies = []

    for k in range(1, 40):
        clock.t += TS
        plant.poll()
        meas = plant_model.measure()
        energies.append(kinetic_energy(model, ws, meas.q(), meas.v()))
        if k == 3:
            assert plant.safe  # three ticks without a command: SAFE at once
            diag = pubs.sent[topo.PLANT_DIAGNOSTICS.name][-1]
            assert diag.status[0].level == bytes([2])
            assert diag.status[0].message == "SAFE"
        if k < 3:
            assert not plant.safe
    assert plant.safe
    drops = np.diff(energies[2:])
    assert np.all(drops <= 1e-9 * energies[2]), drops.max()
    assert energies[-1] < energies[2]
    for _ in range(2):  # on-time commands: out of SAFE after command_resume_samples
        plant.on_command(m.command_msg(model.layout, plant.ns, np.zeros(model.layout.n_v)))
        clock.t += TS
        plant.poll()
    assert not plant.safe
    assert plant.counts["safe_entries"] == 1


def test_in_realtime_late_commands_are_held_and_keep_the_plant_out_of_safe(model) -> None:
    """A controller that answers every sample a tick late is slow, not lost: its commands are
    held, counted late, and the watchdog does not fire; once they stop, SAFE follows."""
    from test_node_logic import FakeClock, FakePublishers

    plant_model = Plant(
        model.description, load_plant_settings(CONFIG / "plant.yaml"), joint_order=model.layout.joint_names
    )
    plant_model.reset(*model.initial_state())
    pubs, clock = FakePublishers(), FakeClock()
    settings = PlantLoopSettings(command_timeout_samples=3, command_resume_samples=3)
    plant = PlantLogic(model.layout, plant_model, TS, "realtime", settings, pubs, now=clock)
    plant.poll()
    tau = np.full(model.layout.n_v, 0.1)
    for _ in range(20):
        previous = plant.ns
        clock.t += TS
        plant.poll()  # the tick: the sample goes out with no command for it yet
        plant.on_command(m.command_msg(model.layout, previous, tau))  # the answer to the sample before
    assert not plant.safe
    assert plant.counts["safe_entries"] == 0
    assert plant.counts["late"] >= 19
    np.testing.assert_array_equal(plant.tau, tau)  # held, not refused
    clock.t += TS
    plant.poll()  # takes the last answer
    for _ in range(3):  # no more commands: SAFE at the third tick without one
        assert not plant.safe
        clock.t += TS
        plant.poll()
    assert plant.safe


def test_in_realtime_a_node_that_fell_behind_takes_the_samples_after_its_gap(model, ctl_settings) -> None:
    """Measured from the newest sample taken, a gap longer than max_ahead_samples (a starved node,
    lost best-effort samples) would make every later sample "future" for the rest of the run; in
    realtime the wall clock says where sim time is, so the node goes on. Far-future stamps are
    still refused, and in lockstep nothing changes."""
    from test_node_logic import FakeClock, FakePublishers, _reference, _state_msgs

    q, v = model.initial_state()
    gap_ns = 4 * MAX_AHEAD_SAMPLES * TS_NS  # 0.4 s, four times the bound
    for mode in ("realtime", "lockstep"):
        kin = KinematicsLogic(model, TS_NS, mode, FakePublishers())
        clock = FakeClock()
        kin.wall = clock
        (js_topic, take_js), (_odom_topic, take_odom) = kin.handlers()[:2]
        for ns in (0, TS_NS):
            js, odom = _state_msgs(model, ns, q, v)
            take_js(js)
            take_odom(odom)
        clock.t += gap_ns * 1e-9  # starved, nothing taken
        before = kin.rejections.total
        js, odom = _state_msgs(model, TS_NS + gap_ns, q, v)
        take_js(js)
        take_odom(odom)
        taken = kin.rejections.total == before
        assert taken == (mode == "realtime"), (mode, kin.rejections.counts)
        far, _ = _state_msgs(model, 10**6 * 10**9, q, v)
        take_js(far)
        assert kin.rejections.counts.get((js_topic.name, "future"), 0) >= 1  # far ahead: refused either way
    # The reference generator's /clock, the same way: after a gap it goes on, a block's windows at most.
    pubs = FakePublishers()
    ref = _reference(model, ctl_settings, pubs)
    ref.follows_wall = True
    clock = FakeClock()
    ref.wall = clock
    ref.on_clock(Clock(clock=m.to_stamp(0)))
    clock.t += 1.0
    sent = len(pubs.sent[topo.REFERENCE_TOPIC.name])
    ref.on_clock(Clock(clock=m.to_stamp(1_000_000_000)))
    assert ref.last_clock == 1_000_000_000
    # No burst of the windows gone by: those within a block and max_ahead_samples of now, as after
    # any jump the bound allows.
    block_ns = 10 * TS_NS
    assert len(pubs.sent[topo.REFERENCE_TOPIC.name]) - sent <= 1 + (block_ns + MAX_AHEAD_SAMPLES * TS_NS) // block_ns
    ref.on_clock(Clock(clock=m.to_stamp(10**6 * 10**9)))
    assert ref.last_clock == 1_000_000_000
