"""A recorder in this process and a backlog of messages queued for it: executor rounds until the
bag holds them all (at most ROUNDS). Prints how many it holds, the rounds it took, and the
messages' positions in the bag's order. Usage: recorder_backlog.py BAG N ROUNDS"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

import pnmpc_ros  # noqa: F401  (the ROS environment, before rclpy)
from pnmpc_ros.bag import BagReader, BagWriter
from pnmpc_ros.bag.recorder import Recorder

bag, n, rounds = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
rclpy.init()
pub_node = rclpy.create_node("backlog_pub")
pub = pub_node.create_publisher(JointState, "/backlog", 1000)  # reliable, as the recorder then is
rec = Recorder(BagWriter(bag), ["/backlog"])
executor = SingleThreadedExecutor()
executor.add_node(rec)
t0 = time.monotonic()
while (rec.missing or pub.get_subscription_count() < 1) and time.monotonic() - t0 < 30:
    executor.spin_once(timeout_sec=0.05)
time.sleep(0.5)  # matched both ways
for i in range(n):
    pub.publish(JointState(position=[float(i)]))
time.sleep(1.0)  # every message in the recorder's reader queue, none taken yet
taken = 0
while taken < rounds and rec.writer.counts.get("/backlog", 0) < n:  # until the bag has them all
    executor.spin_once(timeout_sec=0.05)
    taken += 1
    time.sleep(0.02)  # the writer thread adds what was queued every 5 ms
counts = rec.stop()
positions = [deserialize_message(m.data, JointState).position[0] for m in BagReader(bag).messages()]
print(json.dumps({"count": counts.get("/backlog", 0), "rounds": taken, "positions": positions}))
rclpy.shutdown()
