"""A subscriber that exists before the player: raw subscriptions, bytes saved at Ctrl-C.

Usage: sub_probe.py OUT.json TOPIC=pkg/msg/Type=reliable|best_effort ...
Prints "subscribed" once its subscriptions exist. At Ctrl-C it first takes what has arrived
and not been taken yet (until a spin finds nothing more), then writes OUT.json.
"""

import json
import signal
import sys

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

import pnmpc_ros  # noqa: F401  (the ROS environment)
from pnmpc_ros.bag.types import message_class

rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
stop = []
signal.signal(signal.SIGINT, lambda *_: stop.append(1))
node = rclpy.create_node("sub_probe")
got: dict[str, list[str]] = {}
for spec in sys.argv[2:]:
    topic, type_name, rel = spec.split("=")
    reliability = ReliabilityPolicy.RELIABLE if rel == "reliable" else ReliabilityPolicy.BEST_EFFORT
    qos = QoSProfile(depth=1000, reliability=reliability)
    got[topic] = []
    node.create_subscription(message_class(type_name), topic, lambda d, t=topic: got[t].append(d.hex()), qos, raw=True)
print("subscribed", flush=True)
while not stop:
    rclpy.spin_once(node, timeout_sec=0.05)
# Reliable messages a player saw acknowledged before it left are here, maybe not all taken yet.
while True:
    before = sum(len(v) for v in got.values())
    rclpy.spin_once(node, timeout_sec=0.1)
    if sum(len(v) for v in got.values()) == before:
        break
with open(sys.argv[1], "w") as f:
    json.dump(got, f)
node.destroy_node()
rclpy.try_shutdown()
