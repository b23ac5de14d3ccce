#!/usr/bin/env python3
"""How long a ROS 2 process that joins takes to find one already running, with the suite's Fast
DDS participant profile (src/pnmpc_ros/fastdds_profile.xml) and with Fast DDS's defaults.

Usage: python scripts/bench_discovery.py [--trials 12] [--domain-id 120]

Each trial starts a process with a node and a publisher, waits a second (it is then between
two of its periodic announcements), and starts a second process that times how long it takes
to see that publisher (endpoint discovery) and that node's name (the ROS graph). When the
first handshake between the two is missed, the newcomer finds the other at the other's next
periodic announcement: 3 s apart by default, 0.5 s in the suite's profile. Trials alternate
between the two profiles, each in a domain of its own, LOCALHOST discovery.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_machine import describe
from pnmpc_ros.argtypes import domain_block_error
from pnmpc_ros.ros_env import FASTDDS_PROFILE, PROFILE_VARIABLES, ensure_ros_environment

RUNNING = """
import time, pnmpc_ros, rclpy
from std_msgs.msg import String
rclpy.init(); n = rclpy.create_node("discovery_running"); n.create_publisher(String, "/discovery_probe", 10)
print("up", flush=True)
t0 = time.monotonic()
while time.monotonic() - t0 < 30.0:
    rclpy.spin_once(n, timeout_sec=0.1)
"""
JOINER = """
import time, pnmpc_ros, rclpy
rclpy.init(); n = rclpy.create_node("discovery_joiner"); t0 = time.monotonic()
endpoint = name = None
while (endpoint is None or name is None) and time.monotonic() - t0 < 20.0:
    rclpy.spin_once(n, timeout_sec=0.01)
    if endpoint is None and n.count_publishers("/discovery_probe") > 0:
        endpoint = time.monotonic() - t0
    if name is None and "discovery_running" in n.get_node_names():
        name = time.monotonic() - t0
print(endpoint if endpoint is not None else "nan", name if name is not None else "nan", flush=True)
"""
#: A participant profile that changes nothing: Fast DDS's own defaults.
DEFAULTS = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"><profiles>
<participant profile_name="defaults" is_default_profile="true"><rtps/></participant>
</profiles></dds>
"""


def one_trial(domain: int, profile: Path) -> tuple[float, float]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    for v in PROFILE_VARIABLES:
        env.pop(v, None)
    env[PROFILE_VARIABLES[0]] = str(profile)
    running = subprocess.Popen([sys.executable, "-c", RUNNING], env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert running.stdout is not None
        if running.stdout.readline().strip() != "up":
            raise SystemExit(f"bench_discovery: the running process did not start (exit {running.wait()})")
        time.sleep(1.0)
        out = subprocess.run([sys.executable, "-c", JOINER], env=env, capture_output=True, text=True, timeout=60)
        endpoint, name = (float(x) for x in out.stdout.split()[:2])
        return endpoint, name
    finally:
        running.kill()
        running.wait(timeout=30)


def main() -> int:
    ensure_ros_environment()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=12, help="per profile")
    ap.add_argument("--domain-id", type=int, default=120, help="the first trial's; each trial takes the next")
    args = ap.parse_args()
    if args.trials < 1:
        ap.error("--trials must be >= 1")
    if wrong := domain_block_error(args.domain_id, 2 * args.trials, "the trials"):
        ap.error(wrong)
    print(f"machine: {describe()}; load average {os.getloadavg()[0]:.2f}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        defaults = Path(tmp) / "defaults.xml"
        defaults.write_text(DEFAULTS)
        profiles = {"the suite's profile (0.5 s)": FASTDDS_PROFILE, "Fast DDS defaults (3 s)": defaults}
        got: dict[str, list[tuple[float, float]]] = {k: [] for k in profiles}
        domain = args.domain_id
        for i in range(args.trials):
            for label, path in profiles.items():
                got[label].append(one_trial(domain, path))
                domain += 1
            print(f"trial {i + 1} of {args.trials} done", file=sys.stderr, flush=True)
    print("| profile | trials | endpoint found, median / max (s) | name found, median / max (s) | name after > 1 s |")
    print("|---|---|---|---|---|")
    for label, rows in got.items():
        ends, names = [r[0] for r in rows], [r[1] for r in rows]
        print(
            f"| {label} | {len(rows)} | {statistics.median(ends):.2f} / {max(ends):.2f} | "
            f"{statistics.median(names):.2f} / {max(names):.2f} | {sum(n > 1.0 for n in names)} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
