"""Get and set a running node's parameters as `ros2 param get/set` would, through its services."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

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

    def run(fut: Any) -> Any:
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
        return fut.result()

    get_only = len(sys.argv) > 3 and sys.argv[3] == "--get-only"
    names = (
        ["mode", "use_sim_time", "robot_config"]
        if get_only
        else ["variant", "horizon", "weights.velocity", "mode", "use_sim_time"]
    )
    got = run(client.get_parameters(names))
    values = {
        n: Parameter.from_parameter_msg(type("P", (), {"name": n, "value": v})()).value
        for n, v in zip(names, got.values, strict=True)
    }
    if get_only:
        Path(out).write_text(json.dumps({"values": values}))
        node.destroy_node()
        rclpy.shutdown()
        return
    results = {}
    for name, value in (
        ("weights.velocity", 5.0),
        ("weights.velocity", -1.0),
        ("horizon", 20),
        ("gains.omega", 25.0),
        ("gains.zeta", 0.0),
    ):
        r = run(client.set_parameters([Parameter(name, value=value)]))
        results[f"{name}={value}"] = {"ok": r.results[0].successful, "reason": r.results[0].reason}
    # Each reply comes after the node's callback has accepted or refused the value: read them back now.
    after = run(client.get_parameters(["weights.velocity", "gains.omega", "gains.zeta"]))
    for name, v in zip(("weights.velocity", "gains.omega", "gains.zeta"), after.values, strict=True):
        values[f"{name}_after"] = v.double_value
    Path(out).write_text(json.dumps({"values": values, "set": results}))
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
