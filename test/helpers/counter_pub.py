"""A publisher for the recorder tests: JointState at a fixed rate, position[0] = its index."""

import sys
import time

import rclpy
from sensor_msgs.msg import JointState

import pnmpc_ros  # noqa: F401  (the ROS environment, before rclpy)

rate, seconds = float(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("counter_pub")
pub = node.create_publisher(JointState, "/counter", 100)
while pub.get_subscription_count() < 1:
    rclpy.spin_once(node, timeout_sec=0.02)
t0 = time.monotonic()
k = 0
while time.monotonic() - t0 < seconds:
    msg = JointState(name=["j"], position=[float(k)])
    msg.header.stamp = node.get_clock().now().to_msg()
    pub.publish(msg)
    k += 1
    time.sleep(max(0.0, t0 + k / rate - time.monotonic()))
print(k, flush=True)
node.destroy_node()
rclpy.shutdown()
