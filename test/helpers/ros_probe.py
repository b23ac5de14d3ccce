"""A separate rclpy process that looks at a running suite, for the tests.

python ros_probe.py OUT.json --seconds S [--publish-bad-commands]

Records the graph (node names, topics and types), message counts per topic, and the left
end effector's poses by stamp; optionally publishes malformed commands. Writes JSON.
"""

from __future__ import annotations

import argparse
import json
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--publish-bad-commands", action="store_true")
    ap.add_argument("--until-sim-time", type=float, default=0.0)
    args = ap.parse_args()
    rclpy.init()
    node = Node("test_probe")
    counts: dict[str, int] = {}
    first_last: dict[str, list[float]] = {}
    ee: dict[int, list[float]] = {}
    plant_diag: list[dict[str, str]] = []
    joint_finite = [True]
    sim_time = [0.0]

    def counter(name: str):
        def cb(msg) -> None:  # noqa: ANN001
            counts[name] = counts.get(name, 0) + 1
            now = time.monotonic()
            first_last.setdefault(name, [now, now])[1] = now
            if name == "/left/ee_pose":
                p = msg.pose.position
                ee[from_stamp(msg.header.stamp)] = [p.x, p.y, p.z]
            if name == topo.PLANT_DIAGNOSTICS.name:
                plant_diag.append({kv.key: kv.value for kv in msg.status[0].values})
            if name == topo.JOINT_STATES.name:
                joint_finite[0] &= all(x == x and abs(x) < 1e30 for x in list(msg.position) + list(msg.velocity))
                sim_time[0] = max(sim_time[0], from_stamp(msg.header.stamp) * 1e-9)

        return cb

    watched = [topo.JOINT_STATES, topo.ee_pose_topic("left"), topo.COMMAND, topo.DIAGNOSTICS,
               topo.PLANT_DIAGNOSTICS, topo.BIAS, topo.TASK_STATE, topo.ROBOT_DESCRIPTION]  # fmt: skip
    for t in watched:
        node.create_subscription(TYPES[t.type], t.name, counter(t.name), t.qos)
    # every documented topic, subscribed serialized (no decoding), its type resolved by name
    import importlib

    raw_counts: dict[str, int] = {}

    def raw_counter(name: str):
        def cb(_msg: bytes) -> None:
            raw_counts[name] = raw_counts.get(name, 0) + 1

        return cb

    for t in topo.all_topics():
        pkg, _, type_name = t.type.split("/")
        msg_type = getattr(importlib.import_module(f"{pkg}.msg"), type_name)
        node.create_subscription(msg_type, t.name, raw_counter(t.name), t.qos, raw=True)
    bad_pub = node.create_publisher(JointState, topo.COMMAND.name, topo.COMMAND.qos)
    # The events executor (~20 us a message): with the single-threaded one (~300 us a message
    # with these 26 subscriptions) this probe was the busiest reader and lost samples under load.
    from rclpy.experimental import EventsExecutor

    executor = EventsExecutor()
    executor.add_node(node)
    def snapshot() -> dict:
        return {"nodes": sorted(node.get_node_names()),
                "topics": {n: t for n, t in node.get_topic_names_and_types()}}

    graph = None
    t0 = time.monotonic()
    sent_bad = False
    last_batch = [0.0]
    while time.monotonic() - t0 < args.seconds:
        executor.spin_once(timeout_sec=0.05)
        if graph is None and args.until_sim_time and sim_time[0] >= 0.5 * args.until_sim_time:
            graph = snapshot()  # mid-run, while every node is surely up
        if args.until_sim_time and sim_time[0] >= args.until_sim_time - 1e-9:
            t_end = time.monotonic() + 1.0  # the last sample's other topics are still on their way
            while time.monotonic() < t_end:
                executor.spin_once(timeout_sec=0.05)
            break
        # Send the batch of four bad commands; again every 1.5 s until the plant has seen one
        # (its side of discovery may lag ours), then no more.
        rejected = int(plant_diag[-1].get("rejected", 0)) if plant_diag else 0
        due = time.monotonic() - last_batch[0] > 1.5 and rejected == 0
        if args.publish_bad_commands and due and bad_pub.get_subscription_count() > 0 and time.monotonic() - t0 > 2.0:
            last_batch[0] = time.monotonic()
            from pnmpc_core.description import default_config_dir
            from pnmpc_core.model import RobotModel
            from pnmpc_ros.wiring.messages import command_msg

            layout = RobotModel.from_yaml(default_config_dir() / "robot.yaml").layout
            good = command_msg(layout, 0, [0.0] * layout.n_v)
            bad = []
            m1 = command_msg(layout, 0, [0.0] * layout.n_v); m1.effort[7] = float("nan"); bad.append(m1)
            m2 = command_msg(layout, 0, [0.0] * layout.n_v); m2.effort[0] = float("inf"); bad.append(m2)
            m3 = command_msg(layout, 0, [0.0] * layout.n_v); m3.name = m3.name[:-1]; m3.effort = m3.effort[:-1]; bad.append(m3)
            m4 = command_msg(layout, 0, [0.0] * layout.n_v); m4.name[8] = "elbow_of_nobody"; bad.append(m4)
            for b in bad:
                bad_pub.publish(b)
            sent_bad = True
            del good
    if graph is None:
        graph = snapshot()
    rates = {k: (counts[k] - 1) / (v[1] - v[0]) if v[1] > v[0] else 0.0 for k, v in first_last.items()}
    json.dump({"graph": graph, "counts": counts, "raw_counts": raw_counts, "rates_per_wall_s": rates, "ee": ee,
               "plant_diag": plant_diag[-1] if plant_diag else {}, "joint_finite": joint_finite[0],
               "sim_time": sim_time[0], "sent_bad": sent_bad}, open(args.out, "w"))
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
