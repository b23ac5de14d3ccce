"""Split mode (``pnmpc start --mode realtime --servo``): the plan over a standard message, the
plant's servo tick, the controller's plans, the start script's option; and one realtime run over
real DDS whose /diagnostics carry the plan's age."""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import CONFIG, Procs, as_message, domain, ros_env, suite_params
from plant_sim.plant import Plant, load_plant_settings
from pnmpc_core.controller import ControllerSettings, GainSettings, load_controller_settings
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel, initial_task_pose
from pnmpc_core.plan import Plan
from pnmpc_core.reference import make_reference
from pnmpc_core.servo import Servo
from pnmpc_ros.nodes.parameters import CONTROLLER, ParameterError
from pnmpc_ros.nodes.plant_simulator import PlantLogic, PlantLoopSettings
from pnmpc_ros.nodes.pnmpc_controller import ControllerLogic, check_split_mode, controller_settings
from pnmpc_ros.nodes.process_model import ProcessModelLogic
from pnmpc_ros.sched import cpu_list_text
from pnmpc_ros.start.script import _node_command, build_parser, node_overrides, recorded_topics
from pnmpc_ros.start.script import main as start_main
from pnmpc_ros.wiring import messages as m
from pnmpc_ros.wiring import topology as topo
from pnmpc_ros.wiring.authority import CommandAuthority, new_key

TS = 0.002
TS_NS = 2_000_000
PNMPC = shutil.which("pnmpc") or str(Path(sys.executable).with_name("pnmpc"))
LISTENER = Path(__file__).parent / "helpers" / "diag_listener.py"
#: Above the realtime nodes (SCHED_FIFO 50-80 in config/suite.yaml), which can fill both cores.
LISTENER_ARGS = ("--seconds", "120", "--priority", "85")


class Sent:
    """A PublisherFactory that keeps what each topic was sent."""

    def __init__(self) -> None:
        self.sent: dict[str, list[Any]] = {}

    def __call__(self, topic: topo.Topic) -> Any:
        box = self.sent.setdefault(topic.name, [])

        class _Pub:
            def publish(self, msg: Any) -> None:
                box.append(as_message(topic, msg))

        return _Pub()


class Clockwork:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture(scope="module")
def settings() -> ControllerSettings:
    return load_controller_settings(CONFIG / "controller.yaml")


def _servo(model: RobotModel, settings: ControllerSettings) -> Servo:
    return Servo(model, settings, make_reference(settings.reference, model.layout, initial_task_pose(model)))


def _plant_logic(model: RobotModel, settings: ControllerSettings, pub: Sent, clock: Clockwork) -> PlantLogic:
    plant = Plant(model.description, load_plant_settings(CONFIG / "plant.yaml"), joint_order=model.layout.joint_names)
    plant.reset(*model.initial_state())
    return PlantLogic(
        model.layout,
        plant,
        TS,
        "realtime",
        PlantLoopSettings(duration_s=1.0),
        pub,
        now=clock,
        servo=_servo(model, settings),
        servo_diagnostics_every=5,
    )


def test_plan_message_round_trips_and_states_its_blocks(model: RobotModel) -> None:
    rng = np.random.default_rng(1)
    n = model.layout.n_task
    plan = Plan(t=0.124, sample_time_s=TS, blocking=(1, 3, 6), du=rng.normal(size=(3, n)), a_b=rng.normal(size=n))
    msg = m.plan_msg(model.layout, plan)
    assert [m.from_stamp(msg.header.stamp)] == [124_000_000]
    assert [p.time_from_start.nanosec for p in msg.points] == [0, 2_000_000, 8_000_000, 20_000_000]
    back = m.parse_plan(model.layout, msg, TS_NS)
    assert back.blocking == (1, 3, 6)
    assert back.t == pytest.approx(0.124, abs=1e-12)
    np.testing.assert_array_equal(back.du, plan.du)
    np.testing.assert_array_equal(back.a_b, plan.a_b)


@pytest.mark.parametrize(
    ("spoil", "message"),
    [
        (lambda msg: msg.joint_names.pop(), "plan coordinates do not match"),
        (lambda msg: msg.points.pop(), "plan blocks must carry"),
        (lambda msg: setattr(msg.points[1].time_from_start, "nanosec", 3_000_000), "whole samples"),
        (lambda msg: msg.points[0].effort.__setitem__(0, float("nan")), "plan is not finite"),
        (lambda msg: msg.points[2].accelerations.__setitem__(0, 9.0), "bias a_b differs"),
        (lambda msg: msg.points.clear(), "plan has 0 points"),
    ],
)
def test_a_malformed_plan_is_refused_saying_why(model: RobotModel, spoil, message) -> None:
    n = model.layout.n_task
    msg = m.plan_msg(
        model.layout, Plan(t=0.0, sample_time_s=TS, blocking=(1, 3, 6), du=np.zeros((3, n)), a_b=np.zeros(n))
    )
    spoil(msg)
    with pytest.raises(m.MessageError, match=message):
        m.parse_plan(model.layout, msg, TS_NS)


def test_plant_servo_tick_publishes_the_sample_then_applies_the_servo_without_waiting(model, settings) -> None:
    """Each tick: the sample out, the servo's torque at its state (F_s while no plan came, then
    the plan, played from the tick it is taken); the next sample integrated; a plan from the
    future or older than the one held is refused; the status on /diagnostics carries the plan age."""
    pub, clock = Sent(), Clockwork()
    plant = _plant_logic(model, settings, pub, clock)
    assert [t.name for t, _ in plant.handlers()] == [topo.PLAN.name]
    handler = {t.name: h for t, h in plant.handlers()}[topo.PLAN.name]
    for _ in range(3):  # no plan yet: F_s
        plant.poll()
        clock.t += TS
    assert plant.k == 3
    assert len(pub.sent[topo.JOINT_STATES.name]) == 3
    assert pub.sent.get(topo.COMMAND.name) is None
    assert [m.from_stamp(c.header.stamp) for c in pub.sent[topo.SERVO_COMMAND.name]] == [0, TS_NS, 2 * TS_NS]
    assert plant.servo is not None
    assert plant.servo.ws.stale_ticks == 3
    n = model.layout.n_task
    plan = Plan(t=2 * TS, sample_time_s=TS, blocking=(1, 3, 6), du=np.full((3, n), 0.01), a_b=np.zeros(n))
    handler(m.plan_msg(model.layout, plan))
    future = Plan(t=9 * TS, sample_time_s=TS, blocking=(1, 3, 6), du=np.zeros((3, n)), a_b=np.zeros(n))
    handler(m.plan_msg(model.layout, future))
    handler(m.plan_msg(model.layout, Plan(t=TS, sample_time_s=TS, blocking=(1, 3, 6), du=plan.du, a_b=plan.a_b)))
    assert plant.servo.plans == 1
    assert plant.rejections.counts == {(topo.PLAN.name, "future"): 1, (topo.PLAN.name, "stale"): 1}
    blocks = []
    for _ in range(3):
        plant.poll()
        blocks.append(plant.servo.last.block)
        clock.t += TS
    assert plant.servo.ws.stale_ticks == 3  # the plan applied at the three ticks after it
    # taken at tick 3, a tick after its stamp: played from there, block 0 first (by its stamp: 1, 1, 1)
    assert blocks == [0, 1, 1]
    assert plant.servo.taken_at == pytest.approx(3 * TS)
    status = [s for s in pub.sent[topo.SERVO_DIAGNOSTICS.name] if s.status[0].name == "plant_simulator/servo"]
    assert status
    values = {kv.key: kv.value for kv in status[-1].status[0].values}
    assert float(values["plan_age_ms"]) == pytest.approx(2.0 * (plant.k - 1 - 2))
    assert int(values["servo_fallbacks"]) == 3


def test_with_the_runs_key_the_servo_takes_only_the_controllers_signed_plans_and_signs_what_it_applies(
    model, settings
) -> None:
    """Split mode's authority: a plan unsigned, signed with another key or as another topic's
    message is refused as unauthorised (it would steer the robot as a command would); the servo's
    commands go out signed for /servo/command, and the process model takes no other."""
    pub, clock = Sent(), Clockwork()
    plant = _plant_logic(model, settings, pub, clock)
    key = bytes.fromhex(new_key())
    plant.authority = CommandAuthority(key)
    handler = {t.name: h for t, h in plant.handlers()}[topo.PLAN.name]
    n = model.layout.n_task

    def plan_at(k: int) -> Any:
        return m.plan_msg(
            model.layout,
            Plan(t=k * TS, sample_time_s=TS, blocking=(1, 3, 6), du=np.full((3, n), 0.01), a_b=np.zeros(n)),
        )

    for _ in range(2):
        plant.poll()
        clock.t += TS
    handler(plan_at(0))  # unsigned
    handler(CommandAuthority(bytes.fromhex(new_key())).sign(plan_at(0), topo.PLAN.name))  # another key
    handler(plant.authority.sign(plan_at(0), topo.COMMAND.name))  # this key, as a command's code
    altered = plant.authority.sign(plan_at(0), topo.PLAN.name)
    altered.points[1].effort = [*altered.points[1].effort[:-1], 0.02]
    handler(altered)
    assert plant.servo is not None
    assert plant.servo.plans == 0
    assert plant.rejections.counts == {(topo.PLAN.name, "unauthorised"): 4}
    handler(plant.authority.sign(plan_at(1), topo.PLAN.name))
    assert plant.servo.plans == 1
    plant.poll()
    applied = pub.sent[topo.SERVO_COMMAND.name]
    assert all(plant.authority.verify(c, topo.SERVO_COMMAND.name) == "" for c in applied)
    assert all(plant.authority.verify(c, topo.COMMAND.name) != "" for c in applied)

    process = ProcessModelLogic(model, TS, "realtime", Sent(), servo=True)
    process.authority = CommandAuthority(key)
    take = {t.name: h for t, h in process.handlers()}[topo.SERVO_COMMAND.name]
    take(m.command_msg(model.layout, 0, np.ones(model.layout.n_v)))  # unsigned: an intruder's
    take(applied[0])
    assert process.rejections.counts == {(topo.SERVO_COMMAND.name, "unauthorised"): 1}
    assert process.cmd.get(0) is applied[0]


@pytest.mark.parametrize("servo", [False, True])
def test_in_split_mode_the_process_model_waits_for_the_servos_command_instead_of_holding_the_one_before(
    model: RobotModel, servo: bool
) -> None:
    """At full rate a command not in by the next sample was late, and the plant held the one before,
    so y_m is predicted under that one. The servo applies a command at every tick: there one not in
    yet is only late on the wire, and a y_m under the one before would hand the controller a false
    bias. So in split mode y_m(k) waits for the servo's command of sample k - 1."""
    lay = model.layout
    pubs = Sent()
    process = ProcessModelLogic(model, TS, "realtime", pubs, servo=servo)
    take = {t.name: h for t, h in process.handlers()}
    command = take[(topo.SERVO_COMMAND if servo else topo.COMMAND).name]
    q, v = model.initial_state()
    tau_a = 0.5 * model.torque_limits
    tau_b = -0.5 * model.torque_limits
    ns = [k * m.stamp_ns(TS) for k in range(3)]

    def state(k: int) -> None:
        take[topo.JOINT_STATES.name](m.joint_state_msg(lay, ns[k], q[7:], v[6:], np.zeros(lay.n_v - 6)))
        take[topo.BASE_ODOM.name](m.odom_msg(ns[k], q[:7], v[:6]))

    def y_m(k: int) -> np.ndarray | None:
        out = [msg for msg in pubs.sent.get(topo.MODEL_OUTPUT.name, []) if m.from_stamp(msg.header.stamp) == ns[k]]
        return m.parse_task_vector(lay, out[-1]) if out else None

    def predicted(tau: np.ndarray) -> np.ndarray:
        return process.process.output(*process.process.predict(q, v, tau))

    state(0)
    command(m.command_msg(lay, ns[0], tau_a))
    np.testing.assert_array_equal(y_m(1), predicted(tau_a))
    state(1)
    state(2)  # sample 1's command is not in
    if not servo:
        np.testing.assert_array_equal(y_m(2), predicted(tau_a))  # the plant held tau_a over sample 1
        return
    assert y_m(2) is None
    assert [m.from_stamp(b.header.stamp) for b in pubs.sent[topo.BIAS.name]] == ns[:2]  # no d(2) either
    command(m.command_msg(lay, ns[1], tau_b))
    np.testing.assert_array_equal(y_m(2), predicted(tau_b))
    assert not np.allclose(predicted(tau_a), predicted(tau_b))


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_every_writer_of_a_topic_has_the_same_qos_in_each_mode(mode: str) -> None:
    """Split mode's servo writes /diagnostics beside the controller: one reliability, durability
    and history for both, or a reader matches one of them only (reliable) or loses one's messages."""
    by_name: dict[str, set[tuple[object, object, object, int]]] = {}
    for split in (False, True):
        for t in topo.all_topics(split=split):
            q = t.qos_for(mode)
            by_name.setdefault(t.name, set()).add((q.reliability, q.durability, q.history, q.depth))
    mixed = {name: qos for name, qos in by_name.items() if len(qos) > 1}
    assert mixed == {}
    assert topo.SERVO_DIAGNOSTICS.name == topo.DIAGNOSTICS.name  # the case this is about


def test_record_in_split_mode_records_the_plan_and_the_servos_topics() -> None:
    """--record waits for the recorder to subscribe to every recorded topic: in split mode the
    controller publishes no /pnmpc/command, and waiting for it held the start for a minute."""
    topics = recorded_topics(list(topo.NODES), split=True)
    assert {topo.PLAN.name, topo.SERVO_COMMAND.name, topo.SERVO_DIAGNOSTICS.name} <= set(topics)
    assert topo.COMMAND.name not in topics
    assert topo.COMMAND.name in recorded_topics(list(topo.NODES))


def test_plant_refuses_split_mode_in_lockstep(model, settings) -> None:
    plant = Plant(model.description, load_plant_settings(CONFIG / "plant.yaml"), joint_order=model.layout.joint_names)
    with pytest.raises(PnmpcError, match="realtime mode only"):
        PlantLogic(model.layout, plant, TS, "lockstep", PlantLoopSettings(), Sent(), servo=_servo(model, settings))


def test_controller_in_split_mode_publishes_a_plan_for_the_newest_state(model, settings) -> None:
    pub = Sent()
    ctx: dict[str, Any] = {"controller_settings": settings}
    params = {p.name: p.default_value(ctx) for p in CONTROLLER}
    run_settings, _, _ = controller_settings(settings, params, "realtime")
    ctl = ControllerLogic(model, run_settings, "realtime", pub, servo=True)
    names = [t.name for t, _ in ctl.handlers()]
    assert topo.REFERENCE_TOPIC.name not in names  # mu_r from controller_config, as the servo's
    h = {t.name: hh for t, hh in ctl.handlers()}
    q, v = model.initial_state()
    h[topo.JOINT_STATES.name](m.joint_state_msg(model.layout, 6 * TS_NS, q[7:], v[6:], np.zeros(len(q) - 7)))
    h[topo.BASE_ODOM.name](m.odom_msg(6 * TS_NS, q[:7], v[:6]))
    plans = pub.sent[topo.PLAN.name]
    assert len(plans) == 1
    assert topo.COMMAND.name not in pub.sent
    plan = m.parse_plan(model.layout, plans[0], TS_NS)
    assert plan.t == pytest.approx(6 * TS)
    assert plan.blocking == run_settings.blocking
    diag = {kv.key: kv.value for kv in pub.sent[topo.DIAGNOSTICS.name][-1].status[0].values}
    assert diag["plans"] == "1"


def test_split_mode_needs_realtime_and_the_servos_gains(settings) -> None:
    with pytest.raises(ParameterError, match="realtime mode only"):
        check_split_mode("lockstep", settings.gains, settings.gains)
    with pytest.raises(ParameterError, match="gains"):
        check_split_mode("realtime", GainSettings(omega=25.0), settings.gains)
    check_split_mode("realtime", settings.gains, settings.gains)


def test_start_script_passes_servo_to_every_node_and_refuses_it_in_lockstep(capsys) -> None:
    args = build_parser().parse_args(["--mode", "realtime", "--servo", "--controller", "pnmpc1"])
    for name in topo.NODES:
        assert node_overrides(name, args)["servo"] is True
        assert f"{name}:servo:=True" in _node_command(name, args)
    assert node_overrides(topo.PLANT, args)["servo_variant"] == "pnmpc1"
    plain = build_parser().parse_args(["--mode", "realtime"])
    assert not any("servo" in a for a in _node_command(topo.PLANT, plain))
    assert start_main(["--servo", "--params-file", str(CONFIG / "suite.yaml")]) == 2
    assert "--servo: split mode runs with --mode realtime" in capsys.readouterr().err


def _params_250_hz(tmp_path: Path) -> Path:
    """config/suite.yaml with the controller at 250 Hz. At 500 Hz the realtime nodes take both
    cores, and a listener on the normal scheduler saw a few samples, or none of the servo's
    reliable statuses (one lost holds back the rest until the writer's next heartbeat), in 3 of 7 runs."""
    return suite_params(tmp_path, 0.004, max_ahead_samples=25)


@pytest.mark.dds
def test_realtime_split_mode_run_completes_and_its_diagnostics_carry_the_plan_age(procs: Procs, tmp_path) -> None:
    domain_id = domain(12)
    out = tmp_path / "diag.json"
    listener = procs.start([sys.executable, LISTENER, out, *LISTENER_ARGS], env=ros_env(domain_id))
    listener.wait_line("listener up", 60)
    cmd = [PNMPC, "start", "--domain-id", str(domain_id), "--localhost-only", "--mode", "realtime", "--servo"]
    suite = procs.start([*cmd, "--params-file", str(_params_250_hz(tmp_path)), "--duration", "3", "--quiet"])
    assert suite.wait(timeout=150) == 0, suite.stderr
    assert listener.interrupt(timeout=30) == 0, listener.stderr
    got = json.loads(out.read_text())
    assert {f"{topo.PLANT}/servo", topo.PLANT} <= set(got["last"]), (sorted(got["last"]), listener.stdout)
    servo = got["last"]["plant_simulator/servo"]
    plant = got["last"][topo.PLANT]
    assert int(servo["plans"]) >= 1  # the controller's plans reached the servo
    ages = got["plan_ages_ms"]
    assert ages
    assert all(a >= 0 for a in ages if np.isfinite(a))
    assert np.isfinite(ages[-1])
    for key in ("plan_age_median_ms", "plan_age_p99_ms", "plan_rate_hz", "servo_projections", "servo_fallbacks"):
        assert key in servo, key
    assert float(servo["t"]) == pytest.approx(3.0, abs=0.01)  # the status at the run's end
    assert float(plant["tracking_rms_m"]) > 0  # the plant measured its truth after t = 2 s
    allowed = os.sched_getaffinity(0)
    if len(allowed) >= 2:  # --plant-cpu auto: the servo's CPU to itself, the planner's nodes on the rest
        rest = cpu_list_text(allowed - {max(allowed)})
        assert f"[{topo.PLANT}]: on CPUs {max(allowed)}" in suite.stderr, suite.stderr
        for name in set(topo.NODES) - {topo.PLANT}:
            assert f"[{name}]: on CPUs {rest}" in suite.stderr, (name, suite.stderr)


@pytest.mark.dds
def test_an_intruders_plans_are_refused_in_split_mode_and_the_servo_tracks_as_without_them(
    procs: Procs, tmp_path
) -> None:
    """Split mode's plan steers the robot as a command does: an intruder that answers every
    sample with a plan newer than the controller's, pushing hard, has every plan refused (not
    signed with the run's key), and the servo's tracking is that of a run without it. At 250 Hz
    (the intruder, on the normal scheduler, saw 9 samples in 3 s at 500 Hz)."""
    params = _params_250_hz(tmp_path)
    helper = Path(__file__).parent / "helpers" / "bad_pub.py"
    rms = {}
    for case in ("clean", "intruded"):
        domain_id = domain(13)
        out = tmp_path / f"{case}.json"
        listener = procs.start([sys.executable, LISTENER, out, *LISTENER_ARGS], env=ros_env(domain_id))
        listener.wait_line("listener up", 60)
        intruder = None
        if case == "intruded":
            bad = [sys.executable, str(helper), "intrude-plans", "--sample-time", "0.004"]
            intruder = procs.start(bad, env=ros_env(domain_id))
            intruder.wait_line("bad_pub up", 60)
        cmd = [PNMPC, "start", "--domain-id", str(domain_id), "--localhost-only", "--mode", "realtime", "--servo"]
        suite = procs.start([*cmd, "--params-file", str(params), "--duration", "3", "--quiet"])
        assert suite.wait(timeout=150) == 0, suite.stderr
        assert listener.interrupt(timeout=30) == 0, listener.stderr
        got = json.loads(out.read_text())["last"]
        assert topo.PLANT in got, (case, sorted(got), listener.stdout)
        plant = got[topo.PLANT]
        rms[case] = float(plant["tracking_rms_m"])
        if intruder is not None:
            assert intruder.interrupt(timeout=30) == 0, intruder.stderr
            sent = json.loads(intruder.stdout.splitlines()[-1])["plans_sent"]
            refused = {k: int(v) for k, v in plant.items() if k.startswith(f"rejected {topo.PLAN.name} unauthorised")}
            print(f"intruder: {sent} plans sent; the plant refused {refused}; tracking RMS {rms}")
            assert sent >= 10, sent  # 24-582 seen: on the normal scheduler it matches, and runs, when it can
            # Best effort, keep last 1: of those sent, the share that reaches the plant is the
            # machine's (over half on the Xeon, 28 of 64 on a slower EPYC). What the test needs is
            # that enough arrived to wreck the tracking had they been taken (one plan steers
            # the ticks until the next plan; taken, they made the RMS 5.5 mm), and that each was refused.
            assert sum(refused.values()) >= 10, refused
            assert refused.get(f"rejected {topo.PLAN.name} unauthorised (intruder)", 0) >= 1, refused
    # Taken (the check switched off by hand), its plans (du 50 at every sample) made the RMS 5.5 mm
    # against 0.038 mm. Refused: a clean run's tracking, within its run-to-run spread.
    assert 0 < rms["intruded"] <= 3 * rms["clean"] + 1e-4, rms
