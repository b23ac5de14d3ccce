"""The nodes' logic without DDS: each logic class driven with fake publishers and a fake clock,
and the five of them closed into the lockstep loop over an in-memory bus.

These tests pin down what the DDS tests can only see through timing: lockstep order, re-sent
samples, late joiners, realtime holding and the choice of reference window.
"""

from __future__ import annotations

from collections import defaultdict, deque
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from rosgraph_msgs.msg import Clock

from conftest import CONFIG, as_message
from plant_sim.plant import Plant, load_plant_settings
from pnmpc_core.controller import ControllerSettings, load_controller_settings
from pnmpc_core.model import RobotModel, initial_task_pose
from pnmpc_core.reference import make_reference
from pnmpc_core.servo import Servo
from pnmpc_ros.nodes.base import RESEND_S
from pnmpc_ros.nodes.kinematics import KinematicsLogic
from pnmpc_ros.nodes.parameters import CONTROLLER, ParameterError, weights_and_gains
from pnmpc_ros.nodes.plant_simulator import READY_CHECK_S, PlantLogic, PlantLoopSettings
from pnmpc_ros.nodes.pnmpc_controller import ControllerLogic, controller_settings
from pnmpc_ros.nodes.process_model import ProcessModelLogic
from pnmpc_ros.nodes.reference_generator import ReferenceLogic
from pnmpc_ros.wiring import messages as m
from pnmpc_ros.wiring import topology as topo

TS = 0.002
TS_NS = 2_000_000


class FakePublisher:
    def __init__(self, sent: list[Any], topic: topo.Topic) -> None:
        self.sent = sent
        self.topic = topic
        self._seen: dict[int, tuple[Any, Any]] = {}  # a re-sent object decodes to the same message

    def publish(self, msg: Any) -> None:
        _, decoded = self._seen.setdefault(id(msg), (msg, as_message(self.topic, msg)))
        self.sent.append(decoded)


class FakePublishers:
    """A PublisherFactory that keeps what each topic was sent."""

    def __init__(self) -> None:
        self.sent: dict[str, list[Any]] = defaultdict(list)

    def __call__(self, topic: topo.Topic) -> FakePublisher:
        return FakePublisher(self.sent[topic.name], topic)

    def stamps(self, topic: topo.Topic) -> list[int]:
        return [m.from_stamp(msg.header.stamp) for msg in self.sent[topic.name]]


class FakeClock:
    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


class Bus:
    """Topics in memory: a publication is delivered, in order, to every handler of its topic."""

    def __init__(self) -> None:
        self.handlers: dict[str, list[Callable[[Any], None]]] = defaultdict(list)
        self.queue: deque[tuple[str, Any]] = deque()
        self.log: dict[str, list[Any]] = defaultdict(list)

    def __call__(self, topic: topo.Topic) -> Any:
        bus = self

        class _Pub:
            def publish(self, msg: Any) -> None:
                msg = as_message(topic, msg)
                bus.queue.append((topic.name, msg))
                bus.log[topic.name].append(msg)

        return _Pub()

    def attach(self, logic: Any) -> None:
        for topic, handler in logic.handlers():
            self.handlers[topic.name].append(handler)

    def deliver(self) -> int:
        n = 0
        while self.queue:
            name, msg = self.queue.popleft()
            for handler in self.handlers[name]:
                handler(msg)
            n += 1
        return n


@pytest.fixture(scope="module")
def settings() -> ControllerSettings:
    return load_controller_settings(CONFIG / "controller.yaml")


def _plant(model: RobotModel) -> Plant:
    plant = Plant(model.description, load_plant_settings(CONFIG / "plant.yaml"), joint_order=model.layout.joint_names)
    plant.reset(*model.initial_state())
    return plant


def _controller(model: RobotModel, settings: ControllerSettings, mode: str, pub: Any) -> ControllerLogic:
    ctx: dict[str, Any] = {"controller_settings": settings}
    params = {p.name: p.default_value(ctx) for p in CONTROLLER}
    run_settings, _, _ = controller_settings(settings, params, mode)
    return ControllerLogic(model, run_settings, mode, pub)


def _reference(model: RobotModel, settings: ControllerSettings, pub: Any, every: int = 10) -> ReferenceLogic:
    ref = make_reference(settings.reference, model.layout, initial_task_pose(model))
    return ReferenceLogic(model.layout, ref, TS_NS, every, 2 * every + settings.horizon + 1, pub)


def _state_msgs(model: RobotModel, ns: int, q: np.ndarray, v: np.ndarray) -> tuple[Any, Any]:
    lay = model.layout
    return m.joint_state_msg(lay, ns, q[7:], v[6:], np.zeros(lay.n_v - 6)), m.odom_msg(ns, q[:7], v[:6])


def _command(model: RobotModel, ns: int, tau: np.ndarray | None = None) -> Any:
    return m.command_msg(model.layout, ns, np.zeros(model.layout.n_v) if tau is None else tau)


# ---- the plant ----------------------------------------------------------------------------------


def test_plant_publishes_its_first_sample_only_once_its_readers_are_there(model: RobotModel) -> None:
    pubs, ready = FakePublishers(), [False]
    plant = PlantLogic(model.layout, _plant(model), TS, "lockstep", PlantLoopSettings(), pubs, ready=lambda: ready[0])
    plant.step()
    assert pubs.sent[topo.JOINT_STATES.name] == []
    ready[0] = True
    plant.step()
    assert pubs.stamps(topo.JOINT_STATES) == [0]
    assert [m.from_stamp(c.clock) for c in pubs.sent[topo.CLOCK_TOPIC.name]] == [0]


def test_plant_in_lockstep_advances_only_on_the_command_for_its_current_sample(model: RobotModel) -> None:
    pubs, clock = FakePublishers(), FakeClock()
    plant = PlantLogic(model.layout, _plant(model), TS, "lockstep", PlantLoopSettings(), pubs, now=clock)
    plant.step()
    plant.on_command(_command(model, TS_NS))  # answers a sample that has not come yet: refused
    assert plant.k == 0
    assert pubs.stamps(topo.JOINT_STATES) == [0]
    bad = _command(model, 0)
    bad.effort[0] = float("nan")
    plant.on_command(bad)
    assert plant.k == 0
    assert plant.rejections.counts == {(topo.COMMAND.name, "future"): 1, (topo.COMMAND.name, "malformed"): 1}
    plant.on_command(_command(model, 0))
    assert plant.k == 1
    assert pubs.stamps(topo.JOINT_STATES) == [0, TS_NS]
    assert plant.counts == {
        "received": 3,
        "rejected": 2,
        "late": 0,
        "steps": 1,
        "overruns": 0,
        "overrun_events": 0,
        "safe_entries": 0,
    }


def test_plant_in_lockstep_resends_its_sample_when_nobody_answers(model: RobotModel) -> None:
    pubs, clock = FakePublishers(), FakeClock()
    plant = PlantLogic(model.layout, _plant(model), TS, "lockstep", PlantLoopSettings(), pubs, now=clock)
    plant.step()
    clock.t += 0.5 * RESEND_S
    plant.step()
    assert pubs.stamps(topo.JOINT_STATES) == [0]
    clock.t += RESEND_S
    plant.step()  # a late joiner may have missed it
    assert pubs.stamps(topo.JOINT_STATES) == [0, 0]
    assert plant.k == 0


class StallingPublishers(FakePublishers):
    """The plant's first message on ``topic`` (None: whatever its topic) takes ``stall_s`` of the
    (fake) wall clock to send, as Fast DDS opening a reader's shared-memory port does
    (eProsima/Fast-DDS#6535): the first message to a reader process, on any of its topics."""

    def __init__(self, clock: FakeClock, stall_s: float, topic: str | None = None) -> None:
        super().__init__()
        self.clock, self.stall_s, self.topic = clock, stall_s, topic
        self.opened = False

    def __call__(self, topic: topo.Topic) -> FakePublisher:
        inner = super().__call__(topic)
        outer = self

        class Stalling:
            def publish(self, msg: Any) -> None:
                if not outer.opened and outer.topic in (None, topic.name):
                    outer.opened = True
                    outer.clock.t += outer.stall_s
                inner.publish(msg)

        return Stalling()  # type: ignore[return-value]


def _realtime_plant(
    model: RobotModel,
    pubs: FakePublishers,
    clock: FakeClock,
    *,
    servo: bool,
    ready: Callable[[], bool] = lambda: True,
) -> PlantLogic:
    """A realtime plant on the fake clock; in split mode (``servo``) with the shipped controller's servo."""
    split = None
    if servo:
        settings = load_controller_settings(CONFIG / "controller.yaml")
        reference = make_reference(settings.reference, model.layout, initial_task_pose(model))
        split = Servo(model, settings, reference)
    return PlantLogic(
        model.layout, _plant(model), TS, "realtime", PlantLoopSettings(), pubs, ready=ready, now=clock, servo=split
    )


@pytest.mark.parametrize("servo", [False, True])
@pytest.mark.parametrize("stalls", [None, topo.JOINT_STATES.name], ids=["first send", "sample 0 /joint_states"])
def test_in_realtime_a_stall_in_the_first_sends_up_to_sample_0_is_off_the_tick_grid(
    model: RobotModel, servo: bool, stalls: str | None
) -> None:
    """The plant's first message to the readers goes out before sample 0, on /clock (every node
    reads it), and the tick grid starts once sample 0 is out: a first send that stalls 0.33 s,
    the warm-up's or sample 0's own (a reader whose /clock reader was not matched yet), is no
    overrun."""
    clock = FakeClock()
    pubs = StallingPublishers(clock, 0.33, stalls)
    plant = _realtime_plant(model, pubs, clock, servo=servo)
    plant.poll()
    assert len(pubs.sent[topo.CLOCK_TOPIC.name]) == 2  # the warm-up, then sample 0's
    assert pubs.stamps(topo.JOINT_STATES) == [0]
    for _ in range(5):
        clock.t += TS
        plant.poll()
    assert plant.counts["overruns"] == 0, plant.longest_overrun_ms
    assert plant.k == 5 + servo  # split mode integrates the next sample at the tick


@pytest.mark.parametrize("servo", [False, True])
def test_in_realtime_the_plant_waiting_for_its_readers_sleeps_between_checks_and_counts_no_overrun(
    model: RobotModel, servo: bool
) -> None:
    """Before sample 0 a tick only checks for the readers. A check that takes ticks (graph queries
    at 1 kHz) is no missed tick, and the next comes READY_CHECK_S later, not at once: a spin loop
    that never sleeps, under SCHED_FIFO on a CPU of its own, starves the DDS threads that would
    discover the readers."""
    clock = FakeClock()
    pubs = FakePublishers()
    checks = []
    there = {"readers": False}

    def ready() -> bool:
        checks.append(clock.t)
        clock.t += 3.5 * TS  # each check takes three and a half ticks
        return there["readers"]

    plant = _realtime_plant(model, pubs, clock, servo=servo, ready=ready)
    t0 = clock.t
    while clock.t - t0 < 0.1:
        plant.poll()
        clock.t += min(plant.spin_timeout(), TS / 10)  # the spin loop's wait, woken early too
    assert pubs.stamps(topo.JOINT_STATES) == []
    assert 0.1 / (READY_CHECK_S + 3.5 * TS) - 1 <= len(checks) <= 0.1 / READY_CHECK_S + 1
    assert min(np.diff(checks)) >= READY_CHECK_S - 1e-9
    there["readers"] = True
    clock.t += READY_CHECK_S  # the next check is due
    plant.poll()
    assert pubs.stamps(topo.JOINT_STATES) == [0]
    assert (plant.counts["overruns"], plant.counts["overrun_events"]) == (0, 0)
    clock.t += 3.5 * TS  # from sample 0 on, a late tick counts
    plant.poll()
    assert (plant.counts["overruns"], plant.counts["overrun_events"]) == (2, 1)


def test_plant_in_realtime_holds_the_last_command_when_the_next_is_late(model: RobotModel) -> None:
    pubs, clock = FakePublishers(), FakeClock()
    plant = PlantLogic(model.layout, _plant(model), TS, "realtime", PlantLoopSettings(), pubs, now=clock)
    plant.poll()  # the first tick: sample 0
    assert pubs.stamps(topo.JOINT_STATES) == [0]
    tau = np.zeros(model.layout.n_v)
    tau[6:] = 0.5
    plant.on_command(_command(model, 0, tau))  # integrated at once, published at the next tick
    assert plant.k == 1
    assert pubs.stamps(topo.JOINT_STATES) == [0]
    clock.t += TS
    plant.poll()
    assert pubs.stamps(topo.JOINT_STATES) == [0, TS_NS]
    clock.t += TS  # no command for sample 1: the plant holds 0.5 N m
    plant.poll()
    assert plant.counts["late"] == 1
    assert pubs.stamps(topo.JOINT_STATES) == [0, TS_NS, 2 * TS_NS]
    np.testing.assert_array_equal(pubs.sent[topo.JOINT_STATES.name][-1].effort, tau[6:])
    clock.t += 3.5 * TS  # the plant fell behind: two whole ticks missed, skipped and counted
    plant.poll()
    assert plant.counts["overruns"] == 2
    assert plant.counts["overrun_events"] == 1  # one late tick skipped both
    assert plant.longest_overrun_ms == pytest.approx(2.5 * TS * 1e3)
    assert plant.k == 3
    clock.t += 1.2 * TS  # 0.7 of a tick late: none skipped, no event
    plant.poll()
    assert (plant.counts["overruns"], plant.counts["overrun_events"]) == (2, 1)


# ---- process model, kinematics, controller ----------------------------------------------------------


def test_process_model_in_lockstep_predicts_every_sample_in_order(model: RobotModel) -> None:
    pubs = FakePublishers()
    pm = ProcessModelLogic(model, TS, "lockstep", pubs)
    handlers = {t.name: h for t, h in pm.handlers()}
    q, v = model.initial_state()
    for ns in (0, TS_NS):  # a replay ran ahead: two samples' state in before any command
        js, odom = _state_msgs(model, ns, q, v)
        handlers[topo.JOINT_STATES.name](js)
        handlers[topo.BASE_ODOM.name](odom)
    handlers[topo.COMMAND.name](_command(model, TS_NS))
    # y_m(k + 1) needs the command of k: nothing for sample 1's successor before sample 0's
    assert [s for s in pubs.stamps(topo.MODEL_OUTPUT) if s > 0] == []
    handlers[topo.COMMAND.name](_command(model, 0))
    assert pubs.stamps(topo.MODEL_OUTPUT) == [0, TS_NS, 2 * TS_NS]  # empty y_m(0), then in order
    assert pubs.stamps(topo.BIAS) == [0, TS_NS]
    assert not pubs.sent[topo.MODEL_OUTPUT.name][0].name  # nothing predicted the first sample


def test_kinematics_re_sends_a_repeated_sample_without_recomputing_it(model: RobotModel) -> None:
    pubs = FakePublishers()
    kin = KinematicsLogic(model, TS_NS, "lockstep", pubs)
    handlers = {t.name: h for t, h in kin.handlers()}
    q, v = model.initial_state()
    js, odom = _state_msgs(model, 0, q, v)
    handlers[topo.JOINT_STATES.name](js)
    handlers[topo.BASE_ODOM.name](odom)
    first = list(pubs.sent[topo.TASK_STATE.name])
    assert len(first) == 1
    assert len(pubs.sent[topo.MARKERS.name]) == 1
    handlers[topo.JOINT_STATES.name](js)  # the plant re-sent sample 0 for a late joiner
    again = pubs.sent[topo.TASK_STATE.name]
    assert len(again) == 2
    assert again[1] is first[0]
    np.testing.assert_allclose(np.asarray(first[0].position)[6:9], [0.6, 0.3, 0.5], atol=1e-9)


def test_controller_picks_the_newest_reference_window_that_covers_its_horizon(model, settings) -> None:
    pubs = FakePublishers()
    ctl = _controller(model, settings, "lockstep", pubs)
    ref_pubs = FakePublishers()
    ref = _reference(model, settings, ref_pubs)  # windows of 31 points, one every 10 samples
    win = {start: ref.window(start) for start in (0, 20 * TS_NS, 40 * TS_NS)}
    Np = settings.horizon
    take_window = {t.name: h for t, h in ctl.handlers()}[topo.REFERENCE_TOPIC.name]
    take_window(win[0])
    assert ctl.reference_for(12 * TS_NS).start_ns == 0
    assert ctl.reference_for((31 - Np - 1) * TS_NS).start_ns == 0  # the last sample window 0 covers
    assert ctl.reference_for((31 - Np) * TS_NS) is None  # its horizon runs past the window
    take_window(win[40 * TS_NS])  # stamped after the samples below: not theirs
    take_window(win[20 * TS_NS])
    assert ctl.reference_for(24 * TS_NS).start_ns == 20 * TS_NS
    assert ctl.reference_for(12 * TS_NS).start_ns == 0
    assert ctl.reference_for(44 * TS_NS).start_ns == 40 * TS_NS


def _controller_inputs(model, settings, ns_list) -> tuple[dict[int, tuple[Any, Any]], Any]:
    q, v = model.initial_state()
    states = {ns: _state_msgs(model, ns, q, v) for ns in ns_list}
    ref = _reference(model, settings, FakePublishers())
    return states, ref.window(0)


def test_controller_in_lockstep_answers_every_sample_in_order_once_its_inputs_are_in(model, settings) -> None:
    pubs = FakePublishers()
    ctl = _controller(model, settings, "lockstep", pubs)
    h = {t.name: hh for t, hh in ctl.handlers()}
    states, window = _controller_inputs(model, settings, (0, TS_NS))
    for ns in (0, TS_NS):
        h[topo.JOINT_STATES.name](states[ns][0])
        h[topo.BASE_ODOM.name](states[ns][1])
    h[topo.MODEL_OUTPUT.name](m.task_vector_msg(model.layout, 0, None, None))
    assert pubs.sent[topo.COMMAND.name] == []  # no reference yet: its window is on the way
    h[topo.REFERENCE_TOPIC.name](window)
    assert pubs.stamps(topo.COMMAND) == [0]  # the oldest first; sample 1 waits for its y_m
    h[topo.MODEL_OUTPUT.name](m.task_vector_msg(model.layout, TS_NS, None, None))
    assert pubs.stamps(topo.COMMAND) == [0, TS_NS]
    tau = np.asarray(pubs.sent[topo.COMMAND.name][0].effort)
    assert np.all(np.isfinite(tau))
    assert np.abs(tau).max() > 0


def test_controller_re_sends_its_command_for_a_repeated_sample(model, settings, monkeypatch) -> None:
    pubs = FakePublishers()
    ctl = _controller(model, settings, "lockstep", pubs)
    h = {t.name: hh for t, hh in ctl.handlers()}
    states, window = _controller_inputs(model, settings, (0,))
    h[topo.REFERENCE_TOPIC.name](window)
    h[topo.MODEL_OUTPUT.name](m.task_vector_msg(model.layout, 0, None, None))
    h[topo.JOINT_STATES.name](states[0][0])
    h[topo.BASE_ODOM.name](states[0][1])
    steps = []
    real_step = ctl.controller.step
    monkeypatch.setattr(ctl.controller, "step", lambda *a, **k: steps.append(1) or real_step(*a, **k))
    h[topo.JOINT_STATES.name](states[0][0])  # a late joiner made the plant send sample 0 again
    cmds = pubs.sent[topo.COMMAND.name]
    assert len(cmds) == 2
    assert cmds[1] is cmds[0]
    assert steps == []
    assert len(pubs.sent[topo.DIAGNOSTICS.name]) == 2


def test_controller_in_realtime_holds_the_bias_or_skips_a_sample_it_cannot_answer(model, settings) -> None:
    pubs = FakePublishers()
    ctl = _controller(model, settings, "realtime", pubs)
    h = {t.name: hh for t, hh in ctl.handlers()}
    late = 40 * TS_NS  # past what window 0 covers
    states, window = _controller_inputs(model, settings, (0, late))
    h[topo.REFERENCE_TOPIC.name](window)
    h[topo.JOINT_STATES.name](states[0][0])
    h[topo.BASE_ODOM.name](states[0][1])  # no y_m for sample 0: answered at once, bias held
    assert pubs.stamps(topo.COMMAND) == [0]
    assert ctl.bias_held == 1
    h[topo.JOINT_STATES.name](states[late][0])
    h[topo.BASE_ODOM.name](states[late][1])  # no window covers it: skipped, the plant holds
    assert pubs.stamps(topo.COMMAND) == [0]
    assert ctl.reference_short == 1


def test_controller_in_realtime_takes_a_model_output_that_came_after_its_sample_as_the_bias_sample(
    model, settings
) -> None:
    """In split mode at 1 kHz y_m(k) mostly comes after the controller took state k; refused as
    stale, it left the bias held for up to 0.7 s and the track was lost (docs/performance.md)."""
    from pnmpc_core.process_model import ProcessModel

    pubs = FakePublishers()
    ctl = _controller(model, settings, "realtime", pubs)
    h = {t.name: hh for t, hh in ctl.handlers()}
    stamps = [k * TS_NS for k in range(5)]
    states, window = _controller_inputs(model, settings, stamps)
    h[topo.REFERENCE_TOPIC.name](window)

    def answer(k: int) -> None:
        h[topo.JOINT_STATES.name](states[stamps[k]][0])
        h[topo.BASE_ODOM.name](states[stamps[k]][1])

    for k in (0, 1, 2):
        answer(k)
    assert ctl.bias_held == 3
    assert ctl.bias_late == 0
    n = model.layout.n_task
    y = ProcessModel(model, TS).output(*model.initial_state())
    delta = np.linspace(0.001, 0.002, n)  # the model's velocity error over the sample
    late = m.task_vector_msg(model.layout, stamps[1], y[:n], y[n:] - delta)
    h[topo.MODEL_OUTPUT.name](late)  # y_m(1), after sample 2 was answered
    assert ctl.rejections.total == 0
    answer(3)
    assert ctl.bias_late == 1
    assert ctl.bias_held == 3
    assert ctl.controller.bias_time_s == pytest.approx(stamps[1] * 1e-9)
    tau_f = settings.bias.filter_time_constant_s
    np.testing.assert_allclose(ctl.controller.a_b, TS / (tau_f + TS) * delta / TS, rtol=1e-9, atol=1e-12)
    a_b = ctl.controller.a_b.copy()
    h[topo.MODEL_OUTPUT.name](m.task_vector_msg(model.layout, stamps[0], y[:n], y[n:] + delta))
    answer(4)  # y_m(0) is older than the bias sample already taken: the bias is held
    assert ctl.bias_late == 1
    assert ctl.bias_held == 4
    np.testing.assert_array_equal(ctl.controller.a_b, a_b)


# ---- the reference generator --------------------------------------------------------------------


def test_reference_generator_joining_late_starts_with_the_block_under_way(model, settings) -> None:
    pubs = FakePublishers()
    ref = _reference(model, settings, pubs)
    block = 10 * TS_NS
    ref.on_clock(Clock(clock=m.to_stamp(253 * TS_NS)))
    assert pubs.stamps(topo.REFERENCE_TOPIC) == [250 * TS_NS, 260 * TS_NS]  # the block now, and the next
    ref.on_clock(Clock(clock=m.to_stamp(260 * TS_NS)))
    assert pubs.stamps(topo.REFERENCE_TOPIC)[-1] == 260 * TS_NS + block
    n = len(pubs.sent[topo.REFERENCE_TOPIC.name])
    ref.on_clock(Clock(clock=m.to_stamp(260 * TS_NS)))  # the plant re-sent its sample
    assert len(pubs.sent[topo.REFERENCE_TOPIC.name]) == n + 1
    assert pubs.sent[topo.REFERENCE_TOPIC.name][-1] is pubs.sent[topo.REFERENCE_TOPIC.name][1]


def test_a_sample_is_the_same_point_in_every_window_that_holds_it(model, settings) -> None:
    ref = _reference(model, settings, FakePublishers())
    a, b = ref.window(0), ref.window(20 * TS_NS)
    for j in range(11):
        assert list(a.points[20 + j].positions) == list(b.points[j].positions)


# ---- parameters -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("weights.velocity", -1.0, "parameter weights.velocity: must be >= 0"),
        ("weights.input", 0.0, "parameter weights.input: must be positive"),
        ("gains.omega", float("nan"), "parameter gains.omega: must be finite"),
        ("gains.zeta", float("inf"), "parameter gains.zeta: must be finite"),
        ("gains.null_space_damping", "fast", "parameter gains.null_space_damping: must be of type float"),
    ],
)
def test_runtime_weights_and_gains_are_refused_naming_the_parameter(settings, name, value, message) -> None:
    ctx: dict[str, Any] = {"controller_settings": settings}
    values = {p.name: p.default_value(ctx) for p in CONTROLLER}
    values[name] = value
    with pytest.raises(ParameterError, match=message.replace(".", r"\.")):
        weights_and_gains(values.__getitem__)


# ---- the five logics closed into the loop -------------------------------------------------------


def test_the_five_logics_over_an_in_memory_bus_reproduce_the_offline_loop(model, settings) -> None:
    """The lockstep loop with no DDS at all: the nodes' logic alone reproduces `pnmpc simulate`."""
    import dataclasses

    from plant_sim.scenario.closed_loop import run_scenario

    bus = Bus()
    plant = PlantLogic(model.layout, _plant(model), TS, "lockstep", PlantLoopSettings(duration_s=0.1), bus)
    logics = [
        plant,
        ProcessModelLogic(model, TS, "lockstep", bus),
        KinematicsLogic(model, TS_NS, "lockstep", bus),
        _controller(model, settings, "lockstep", bus),
        _reference(model, settings, bus),
    ]
    for logic in logics:
        bus.attach(logic)
    plant.step()
    while bus.deliver():
        pass
    assert plant.done
    assert plant.k == 50
    ee = {m.from_stamp(p.header.stamp): p.pose.position for p in bus.log["/left/ee_pose"]}
    offline = run_scenario(
        model,
        load_plant_settings(CONFIG / "plant.yaml"),
        dataclasses.replace(settings, deadline_s=0.0),
        controller="pnmpc",
        duration_s=0.1,
    )
    err = max(
        np.abs(np.array([ee[round(t * 1e9)].x, ee[round(t * 1e9)].y, ee[round(t * 1e9)].z]) - pos).max()
        for t, pos in zip(offline.arrays["t"], offline.arrays["ee_position"], strict=True)
    )
    assert err <= 1e-9, err  # measured 7e-14: the same arithmetic in the same order
    assert np.linalg.norm(offline.arrays["ee_position"][-1] - offline.arrays["ee_position"][0]) > 1e-3
