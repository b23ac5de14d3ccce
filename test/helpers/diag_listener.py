"""Listen to /diagnostics (reliable: the servo's status, not the controller's best-effort one) and
/plant/diagnostics for a while; write every status's newest values, by status name, and every
plan age the servo reported, to a JSON file.

Usage: python diag_listener.py OUT.json --seconds S
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile

import pnmpc_ros  # noqa: F401  (the ROS environment, before rclpy)
from pnmpc_ros.wiring import topology as topo


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--seconds", type=float, default=30.0)
    args = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node("test_diag_listener")
    last: dict[str, dict[str, str]] = {}
    ages: list[float] = []

    def cb(msg: DiagnosticArray) -> None:
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            last.setdefault(st.name, {}).update(values)
            if st.name == f"{topo.PLANT}/servo":
                ages.append(float(values["plan_age_ms"]))

    node.create_subscription(DiagnosticArray, topo.PLANT_DIAGNOSTICS.name, cb, topo.PLANT_DIAGNOSTICS.qos)
    # The servo's status shares /diagnostics with the controller's, best effort in realtime: a
    # deep history keeps the servo's few among the controller's many while this reader is busy.
    q = topo.SERVO_DIAGNOSTICS.qos_for("realtime")
    qos = QoSProfile(depth=1000, reliability=q.reliability, durability=q.durability)
    node.create_subscription(DiagnosticArray, topo.SERVO_DIAGNOSTICS.name, cb, qos)
    print("listener up", flush=True)
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < args.seconds:
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    Path(args.out).write_text(json.dumps({"last": last, "plan_ages_ms": ages}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
