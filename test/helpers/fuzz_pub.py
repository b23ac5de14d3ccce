"""A test helper: publish serialized messages from a file onto the suite's topics while it runs.
Usage: fuzz_pub.py FILE [RATE]; RATE is messages per second (default 2000); FILE holds JSON lines
{"topic": ..., "type": ..., "cdr": hex}. Prints "subscribed" once every topic has a subscriber,
and "published N" at the end."""

import json
import sys
import time

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy

from pnmpc_ros.bag.types import message_class  # the ROS environment comes from the test's

with open(sys.argv[1]) as f:
    lines = [json.loads(line) for line in f]
rclpy.init()
node = rclpy.create_node("fuzz_pub")
qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
pubs = {}
for line in lines:
    if line["topic"] not in pubs:
        best_effort = line["topic"] == "/clock"
        profile = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT) if best_effort else qos
        pubs[line["topic"]] = node.create_publisher(message_class(line["type"]), line["topic"], profile)
while any(p.get_subscription_count() < 1 for p in pubs.values()):
    rclpy.spin_once(node, timeout_sec=0.05)
print("subscribed", flush=True)
rate = float(sys.argv[2]) if len(sys.argv) > 2 else 2000.0
t0 = time.monotonic()
for k, line in enumerate(lines):
    pubs[line["topic"]].publish(bytes.fromhex(line["cdr"]))
    if k % 100 == 0:
        time.sleep(max(0.0, t0 + k / rate - time.monotonic()))
print(f"published {len(lines)}", flush=True)
node.destroy_node()
rclpy.shutdown()
