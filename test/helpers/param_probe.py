"""Get and set a running node's parameters as `ros2 param get/set` would, through its services."""

from __future__ import annotations

import json
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

import pnmpc_ros  # noqa: F401


def main() -> None:
    out, target = sys.argv[1], sys.argv[2]
    rclpy.init()
    node = Node("param_probe")
    client = AsyncParameterClient(node, target)
    if not client.wait_for_services(timeout_sec=30.0):
        raise SystemExit("parameter services not found")

    def run(fut):  # noqa: ANN001, ANN202
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
        return fut.result()

    get_only = len(sys.argv) > 3 and sys.argv[3] == "--get-only"
    names = ["mode", "use_sim_time", "robot_config"] if get_only else [
        "variant", "horizon", "weights.velocity", "mode", "use_sim_time"]  # fmt: skip
    got = run(client.get_parameters(names))
    values = {n: Parameter.from_parameter_msg(type("P", (), {"name": n, "value": v})()).value
              for n, v in zip(names, got.values)}  # fmt: skip
    if get_only:
        json.dump({"values": values}, open(out, "w"))
        node.destroy_node()
        rclpy.shutdown()
        return
    results = {}
    for name, value in (("weights.velocity", 5.0), ("weights.velocity", -1.0), ("horizon", 20),
                        ("gains.omega", 25.0), ("gains.zeta", 0.0)):  # fmt: skip
        r = run(client.set_parameters([Parameter(name, value=value)]))
        results[f"{name}={value}"] = {"ok": r.results[0].successful, "reason": r.results[0].reason}
    time.sleep(0.2)
    after = run(client.get_parameters(["weights.velocity", "gains.omega", "gains.zeta"]))
    for name, v in zip(("weights.velocity", "gains.omega", "gains.zeta"), after.values):
        values[f"{name}_after"] = v.double_value
    json.dump({"values": values, "set": results}, open(out, "w"))
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
