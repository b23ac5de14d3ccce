"""A test helper (test/helpers, for test_start_faults.py): a separate rclpy process that
publishes malformed messages at a running start script's monitor.

python bad_pub.py clock-diag [--rounds N]
    N rounds (20 a second) once the monitor has matched its publishers: a /clock stamped -5 s
    and one stamped 1e6 s; on /diagnostics an empty status list, a pnmpc_controller status whose
    fallbacks is not a number, one stamped 1e6 s and one stamped -5 s; on /pnmpc/node_status an
    empty status list. Then exits.
python bad_pub.py answer-samples [--every K] [--seconds S]
    For every K-th new /joint_states stamp (1 by default): a malformed command (an unknown
    actuator, a NaN effort) and a /diagnostics with an empty status list, both with that stamp,
    beside the sample's real ones. Until Ctrl-C (SIGINT) or S wall seconds.
python bad_pub.py intrude [--name NODE] [--seconds S]
    An intruder, as node NODE ("intruder" by default; it may take the controller's name): for
    every new /joint_states stamp, a well-formed command with that stamp, every actuator at its
    limit (config/robot.yaml), sent at once, racing the controller. Until Ctrl-C or S seconds.
python bad_pub.py intrude-plans [--name NODE] [--seconds S] [--sample-time TS]
    Split mode's intruder: for every new /joint_states stamp, a well-formed plan stamped at it
    (newer than the controller's), du = 50 on every task coordinate. Until Ctrl-C or S seconds.

Prints "bad_pub up" once its publishers are matched (clock-diag) or subscribed (answer-samples);
at the end, one JSON line: what it sent, and the newest /plant/diagnostics values it saw.
"""

from __future__ import annotations

import argparse
import json
import signal
import time

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.duration import Duration
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

import pnmpc_ros  # noqa: F401  (the ROS environment, before rclpy loads its types)
from pnmpc_ros.wiring import topology as topo
from pnmpc_ros.wiring.messages import from_stamp

FAR_S = 1_000_000


def _diag(sec: int, status: list[DiagnosticStatus]) -> DiagnosticArray:
    msg = DiagnosticArray(status=status)
    msg.header.stamp = Time(sec=sec)
    return msg


def _controller_status(fallbacks: str) -> DiagnosticStatus:
    return DiagnosticStatus(name=topo.CONTROLLER, values=[KeyValue(key="fallbacks", value=fallbacks)])


def clock_diag(node: Node, rounds: int, stop: list[int]) -> dict[str, int]:
    clock = node.create_publisher(Clock, topo.CLOCK_TOPIC.name, topo.CLOCK_TOPIC.qos)
    diag = node.create_publisher(DiagnosticArray, topo.DIAGNOSTICS.name, topo.DIAGNOSTICS.qos)
    status = node.create_publisher(DiagnosticArray, topo.NODE_STATUS.name, topo.NODE_STATUS.qos)
    pubs = (clock, diag, status)
    while not stop and min(p.get_subscription_count() for p in pubs) < 1:
        rclpy.spin_once(node, timeout_sec=0.05)
    print("bad_pub up", flush=True)
    sent = {"clock": 0, "diagnostics": 0, "node_status": 0}
    for _ in range(rounds):
        if stop:
            break
        for sec in (-5, FAR_S):
            clock.publish(Clock(clock=Time(sec=sec)))
            sent["clock"] += 1
        for msg in (
            _diag(1, []),
            _diag(1, [_controller_status("many")]),
            _diag(FAR_S, [_controller_status("0")]),
            _diag(-5, [_controller_status("0")]),
        ):
            diag.publish(msg)
            sent["diagnostics"] += 1
        status.publish(_diag(1, []))
        sent["node_status"] += 1
        rclpy.spin_once(node, timeout_sec=0.05)
    # Reliable topics: wait until the monitor has taken them before leaving (its acknowledgements).
    for p in (diag, status):
        p.wait_for_all_acked(Duration(seconds=10))
    return sent


def answer_samples(node: Node, every: int, seconds: float, stop: list[int]) -> dict[str, object]:
    cmd = node.create_publisher(JointState, topo.COMMAND.name, topo.COMMAND.qos)
    diag = node.create_publisher(DiagnosticArray, topo.DIAGNOSTICS.name, topo.DIAGNOSTICS.qos)
    seen: set[int] = set()
    answered = [0]
    plant: dict[str, str] = {}

    def on_sample(msg: JointState) -> None:
        ns = from_stamp(msg.header.stamp)
        if ns in seen:
            return
        seen.add(ns)
        if len(seen) % every:
            return
        answered[0] += 1
        bad = JointState(name=["elbow_of_nobody"], effort=[float("nan")])
        bad.header = msg.header
        cmd.publish(bad)
        empty = DiagnosticArray()
        empty.header = msg.header
        diag.publish(empty)

    def on_plant(msg: DiagnosticArray) -> None:
        if msg.status:
            plant.update({kv.key: kv.value for kv in msg.status[0].values})

    node.create_subscription(JointState, topo.JOINT_STATES.name, on_sample, topo.JOINT_STATES.qos)
    node.create_subscription(DiagnosticArray, topo.PLANT_DIAGNOSTICS.name, on_plant, topo.PLANT_DIAGNOSTICS.qos)
    print("bad_pub up", flush=True)
    t0 = time.monotonic()
    while not stop and time.monotonic() - t0 < seconds:
        rclpy.spin_once(node, timeout_sec=0.05)
    return {"samples_seen": len(seen), "answered_samples": answered[0], "plant_diagnostics": plant}


def _spin_events(node: Node, seconds: float, stop: list[int]) -> None:
    """Say "bad_pub up", then spin ``node`` until Ctrl-C or ``seconds``. The events executor, as the
    nodes have: the single-threaded one (~0.2 ms a message) fell more than the writers' 100
    samples behind the lockstep loop on a loaded machine."""
    executor = EventsExecutor()
    executor.add_node(node)
    print("bad_pub up", flush=True)
    t0 = time.monotonic()
    while not stop and time.monotonic() - t0 < seconds:
        executor.spin_once(timeout_sec=0.05)


def intrude(node: Node, seconds: float, stop: list[int]) -> dict[str, object]:
    from pathlib import Path

    from pnmpc_core.model import RobotModel
    from pnmpc_ros.wiring.messages import command_msg

    model = RobotModel.from_yaml(Path(__file__).parents[2] / "config" / "robot.yaml")
    cmd = node.create_publisher(JointState, topo.COMMAND.name, topo.COMMAND.qos)
    seen: set[int] = set()

    def on_sample(msg: JointState) -> None:
        ns = from_stamp(msg.header.stamp)
        if ns not in seen:
            seen.add(ns)
            cmd.publish(command_msg(model.layout, ns, model.torque_limits))

    node.create_subscription(JointState, topo.JOINT_STATES.name, on_sample, topo.JOINT_STATES.qos)
    _spin_events(node, seconds, stop)
    return {"commands_sent": len(seen), "first_ns": min(seen, default=-1), "last_ns": max(seen, default=-1)}


def intrude_plans(node: Node, seconds: float, stop: list[int], sample_time: float) -> dict[str, object]:
    """Split mode's intruder: for every sample seen, a well-formed plan stamped at it (newer than
    any the controller can have solved by then), pushing every task coordinate hard."""
    from pathlib import Path

    import numpy as np

    from pnmpc_core.model import RobotModel
    from pnmpc_core.plan import Plan
    from pnmpc_ros.wiring.messages import plan_msg

    model = RobotModel.from_yaml(Path(__file__).parents[2] / "config" / "robot.yaml")
    n = model.layout.n_task
    plans = node.create_publisher(JointTrajectory, topo.PLAN.name, topo.PLAN.qos_for("realtime"))
    seen: set[int] = set()

    def on_sample(msg: JointState) -> None:
        ns = from_stamp(msg.header.stamp)
        if ns not in seen:
            seen.add(ns)
            du = np.full((3, n), 50.0)
            plans.publish(
                plan_msg(
                    model.layout,
                    Plan(t=ns * 1e-9, sample_time_s=sample_time, blocking=(1, 3, 6), du=du, a_b=np.zeros(n)),
                )
            )

    node.create_subscription(JointState, topo.JOINT_STATES.name, on_sample, topo.JOINT_STATES.qos_for("realtime"))
    _spin_events(node, seconds, stop)
    return {"plans_sent": len(seen)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=("clock-diag", "answer-samples", "intrude", "intrude-plans"))
    ap.add_argument("--name", default="intruder")
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--sample-time", type=float, default=0.002, help="intrude-plans: the suite's, s")
    args = ap.parse_args()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    node = Node(args.name if args.mode.startswith("intrude") else "test_bad_pub")
    if args.mode == "clock-diag":
        result: dict[str, object] = dict(clock_diag(node, args.rounds, stop))
    elif args.mode == "intrude":
        result = intrude(node, args.seconds, stop)
    elif args.mode == "intrude-plans":
        result = intrude_plans(node, args.seconds, stop, args.sample_time)
    else:
        result = answer_samples(node, args.every, args.seconds, stop)
    print(json.dumps(result), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
