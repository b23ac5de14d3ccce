"""Listen to /diagnostics (reliable: the servo's status, not the controller's best-effort one) and
/plant/diagnostics for a while; write every status's newest values, by status name, and every
plan age the servo reported, to a JSON file.

Usage: python diag_listener.py OUT.json --seconds S [--priority P]

With --priority, the listener (its DDS threads included) runs under SCHED_FIFO at P, above the
realtime nodes: on a slow 2-core machine they can fill both cores, and a listener on the normal
scheduler then missed every /plant/diagnostics message of a 3 s run (CI, 2026-12-21).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions

import pnmpc_ros  # noqa: F401  (the ROS environment, before rclpy)
from pnmpc_ros.sched import set_fifo_priority
from pnmpc_ros.wiring import topology as topo


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--priority", type=int, default=0, help="SCHED_FIFO priority (0: the normal scheduler)")
    args = ap.parse_args()
    if args.priority:  # before rclpy starts DDS's threads, so that they inherit it
        refused = set_fifo_priority(args.priority)
        if refused:
            print(f"listener: SCHED_FIFO refused ({refused}); on the normal scheduler", flush=True)
    # Python's own SIGINT handling (KeyboardInterrupt), not rclpy's, which would shut the context
    # down before the drain below.
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("test_diag_listener")
    last: dict[str, dict[str, str]] = {}
    ages: list[float] = []

    taken = [0]

    def cb(msg: DiagnosticArray) -> None:
        taken[0] += 1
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
    # What DDS has already received but this loop has not yet taken (it may have been starved
    # until the suite stopped): take it, until 0.2 s pass with nothing new (5 s at most).
    drain_end = time.monotonic() + 5.0
    while time.monotonic() < drain_end:
        before = taken[0]
        rclpy.spin_once(node, timeout_sec=0.2)
        if taken[0] == before:
            break
    Path(args.out).write_text(json.dumps({"last": last, "plan_ages_ms": ages}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
