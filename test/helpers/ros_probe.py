"""A separate rclpy process that looks at a running suite, for the tests.

python ros_probe.py OUT.json [--seconds S] [--graph-at-sim-time T] [--publish-bad-commands]

Records the graph (node names, topics and types), message counts per topic, and the left
end effector's poses by stamp; optionally publishes malformed commands. Runs until Ctrl-C
(SIGINT), or, with --publish-bad-commands, until the plant's count of rejected commands has
settled (two reports in a row agree, and it is not 0), or for S wall seconds at most; then
takes what has already arrived and writes JSON. Prints "probe up" once subscribed.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import String

import pnmpc_ros  # noqa: F401  (sets up the ROS environment)
from pnmpc_ros.wiring import topology as topo
from pnmpc_ros.wiring.messages import from_stamp

TYPES = {
    "sensor_msgs/msg/JointState": JointState,
    "geometry_msgs/msg/PoseStamped": PoseStamped,
    "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray,
    "std_msgs/msg/String": String,
}


def bad_commands() -> list[JointState]:
    """Four malformed commands for sample 0: a NaN, an infinity, one actuator short, an unknown joint."""
    from pnmpc_core.description import default_config_dir
    from pnmpc_core.model import RobotModel
    from pnmpc_ros.wiring.messages import command_msg

    layout = RobotModel.from_yaml(default_config_dir() / "robot.yaml").layout
    bad = [command_msg(layout, 0, [0.0] * layout.n_v) for _ in range(4)]
    bad[0].effort[7] = float("nan")
    bad[1].effort[0] = float("inf")
    bad[2].name = bad[2].name[:-1]
    bad[2].effort = bad[2].effort[:-1]
    bad[3].name[8] = "elbow_of_nobody"
    return bad


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--seconds", type=float, default=120.0, help="stop after this many wall seconds at most")
    ap.add_argument("--publish-bad-commands", action="store_true")
    ap.add_argument(
        "--graph-at-sim-time",
        type=float,
        default=0.0,
        help="the graph snapshot once the plant's time reaches this (default: at the end)",
    )
    args = ap.parse_args()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    node = Node("test_probe")
    arrived = [0]  # messages taken by any callback
    counts: dict[str, int] = {}
    ee: dict[int, list[float]] = {}
    plant_diag: list[dict[str, str]] = []
    joint_finite = [True]
    sim_time = [0.0]

    def counter(name: str) -> Callable[[Any], None]:
        def cb(msg: Any) -> None:
            arrived[0] += 1
            counts[name] = counts.get(name, 0) + 1
            if name == "/left/ee_pose":
                p = msg.pose.position
                ee[from_stamp(msg.header.stamp)] = [p.x, p.y, p.z]
            if name == topo.PLANT_DIAGNOSTICS.name:
                plant_diag.append({kv.key: kv.value for kv in msg.status[0].values})
            if name == topo.JOINT_STATES.name:
                values = list(msg.position) + list(msg.velocity)
                joint_finite[0] &= all(math.isfinite(x) and abs(x) < 1e30 for x in values)
                sim_time[0] = max(sim_time[0], from_stamp(msg.header.stamp) * 1e-9)

        return cb

    watched = [
        topo.JOINT_STATES,
        topo.ee_pose_topic("left"),
        topo.COMMAND,
        topo.DIAGNOSTICS,
        topo.PLANT_DIAGNOSTICS,
        topo.BIAS,
        topo.TASK_STATE,
        topo.ROBOT_DESCRIPTION,
    ]
    for t in watched:
        node.create_subscription(TYPES[t.type], t.name, counter(t.name), t.qos)
    # every documented topic, subscribed serialized (no decoding), its type resolved by name
    raw_counts: dict[str, int] = {}

    def raw_counter(name: str) -> Callable[[bytes], None]:
        def cb(_msg: bytes) -> None:
            arrived[0] += 1
            raw_counts[name] = raw_counts.get(name, 0) + 1

        return cb

    for t in topo.all_topics():
        pkg, _, type_name = t.type.split("/")
        msg_type = getattr(importlib.import_module(f"{pkg}.msg"), type_name)
        node.create_subscription(msg_type, t.name, raw_counter(t.name), t.qos, raw=True)
    bad_pub = node.create_publisher(JointState, topo.COMMAND.name, topo.COMMAND.qos)
    # The events executor (~20 us a message): with the single-threaded one (~300 us a message
    # with these 26 subscriptions) this probe was the busiest reader and lost samples under load.
    executor = EventsExecutor()
    executor.add_node(node)

    def snapshot() -> dict:
        return {"nodes": sorted(node.get_node_names()), "topics": dict(node.get_topic_names_and_types())}

    graph = None
    t0 = time.monotonic()
    sent_bad = False
    last_batch = 0.0
    print("probe up", flush=True)
    while not stop and time.monotonic() - t0 < args.seconds:
        executor.spin_once(timeout_sec=0.05)
        if graph is None and args.graph_at_sim_time and sim_time[0] >= args.graph_at_sim_time:
            graph = snapshot()  # mid-run, while every node is surely up
        rejected = [int(d.get("rejected", 0)) for d in plant_diag[-2:]]
        if args.publish_bad_commands and len(rejected) == 2 and rejected[0] == rejected[1] > 0:
            break  # no batch goes out once one is counted, and the count has stayed: all are in
        # Send the batch of four bad commands; again every 1.5 s until the plant has seen one
        # (its side of discovery may lag ours), then no more.
        due = time.monotonic() - last_batch > 1.5 and not (rejected and rejected[-1])
        if args.publish_bad_commands and due and bad_pub.get_subscription_count() > 0 and time.monotonic() - t0 > 2.0:
            last_batch = time.monotonic()
            for b in bad_commands():
                bad_pub.publish(b)
            sent_bad = True
    # What has arrived and not been taken yet (after Ctrl-C: the suite has exited) is taken now,
    # until a spin finds nothing more.
    while True:
        before = arrived[0]
        executor.spin_once(timeout_sec=0.1)
        if arrived[0] == before:
            break
    if graph is None:
        graph = snapshot()
    result = {
        "graph": graph,
        "counts": counts,
        "raw_counts": raw_counts,
        "ee": ee,
        "plant_diag": plant_diag[-1] if plant_diag else {},
        "joint_finite": joint_finite[0],
        "sim_time": sim_time[0],
        "sent_bad": sent_bad,
    }
    Path(args.out).write_text(json.dumps(result))
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
