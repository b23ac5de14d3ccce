#!/usr/bin/env python3
"""What a ROS 2 tool that joins a running suite costs the plant's loop.

Usage: python scripts/bench_joiners.py [--runs 3] [--joins 4] [--mode split] [--domain-id 200] [--stock-tools]

Each run starts ``pnmpc start --mode realtime [--servo]`` with the shipped configs (500 Hz), then, one
after the other, ``--joins`` tool processes that subscribe to /joint_states and /diagnostics for
2 s each (what ``ros2 topic echo`` does), then reads the plant's own figures from
/plant/diagnostics: ticks it skipped (overruns), the late ticks that skipped them (events) and
the longest (the listener that reads them joins before the suite).

The tools import pnmpc_ros, so they get the suite's Fast DDS profile, user data over UDP. With
``--stock-tools`` they get Fast DDS's defaults instead, as a stock ROS 2 tool does: shared memory.
The plant's first message to such a reader opens its shared-memory port, and Fast DDS's port
check can sleep 333 ms there holding the participant's send lock (eProsima/Fast-DDS#6535): when
it does, the plant's tick waits (docs/performance.md, "User data over UDP").
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_discovery import DEFAULTS
from bench_machine import describe
from bench_suite import plant_diagnostics, wait_until_up
from pnmpc_ros.argtypes import domain_block_error
from pnmpc_ros.ros_env import PROFILE_VARIABLES, ensure_ros_environment

TOOL = """
import time, pnmpc_ros, rclpy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
rclpy.init(); n = rclpy.create_node("joiner_{i}")
n.create_subscription(JointState, "/joint_states", lambda m: None, 10)
n.create_subscription(DiagnosticArray, "/diagnostics", lambda m: None, 10)
t0 = time.monotonic()
while time.monotonic() - t0 < 2.0:
    rclpy.spin_once(n, timeout_sec=0.1)
"""
FIGURES = ("steps", "overruns", "overrun_events", "longest_overrun_ms", "longest_overrun_at_s")


def one_run(domain: int, mode: str, joins: int, tool_profile: Path | None) -> dict[str, float]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    tool_env = env if tool_profile is None else {**env, PROFILE_VARIABLES[0]: str(tool_profile)}
    cmd = [sys.executable, "-m", "pnmpc_ros.start", "--mode", "realtime", "--duration", "0"]
    cmd += ["--domain-id", str(domain), "--localhost-only", "--quiet", *(["--servo"] if mode == "split" else [])]
    # The listener joins first, so that only the tools join during the run.
    listener = plant_diagnostics(domain, 3.0 + joins * 2.5, "realtime")
    suite = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True)
    try:
        wait_until_up(suite, listener)
        time.sleep(1.0)
        for i in range(joins):
            subprocess.run([sys.executable, "-c", TOOL.format(i=i)], env=tool_env, timeout=60, check=True)
            time.sleep(0.5)
        out, _ = listener.communicate(timeout=60)
        d = json.loads(out.strip().splitlines()[-1])
        return {k: float(d.get(k, "nan")) for k in FIGURES}
    finally:
        listener.kill()
        suite.send_signal(2)
        suite.wait(timeout=60)


def main() -> int:
    ensure_ros_environment()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--joins", type=int, default=4, help="tool processes that join each run, one after the other")
    ap.add_argument("--mode", choices=("split", "realtime"), default="split")
    ap.add_argument("--domain-id", type=int, default=200, help="the first run's; each run takes the next")
    ap.add_argument(
        "--stock-tools",
        action="store_true",
        help="the tools on Fast DDS's defaults (shared memory), as a stock ROS 2 tool, not the suite's profile",
    )
    args = ap.parse_args()
    if args.runs < 1 or args.joins < 0:
        ap.error("--runs must be >= 1 and --joins >= 0")
    if wrong := domain_block_error(args.domain_id, args.runs, "the runs"):
        ap.error(wrong)
    print(f"machine: {describe()}; load average {os.getloadavg()[0]:.2f}", flush=True)
    kind = "stock (Fast DDS defaults, shared memory)" if args.stock_tools else "ours (the suite's profile, UDP)"
    print(f"{args.mode} at 500 Hz, {args.joins} tools join each run; the tools' Fast DDS profile: {kind}")
    print("| run | ticks | overruns | overrun events | longest overrun (ms) | at sim time (s) |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        stock = Path(tmp) / "stock.xml"
        stock.write_text(DEFAULTS)  # Fast DDS's own defaults, as a stock tool has them
        for r in range(args.runs):
            f = one_run(args.domain_id + r, args.mode, args.joins, stock if args.stock_tools else None)
            print(
                f"| {r + 1} | {f['steps']:.0f} | {f['overruns']:.0f} | {f['overrun_events']:.0f} "
                f"| {f['longest_overrun_ms']:.1f} | {f['longest_overrun_at_s']:.2f} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
