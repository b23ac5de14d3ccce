#!/usr/bin/env python3
"""The recorder: throughput, and message loss while recording the suite.

Usage: python scripts/bench_recorder.py [--seconds 5] [--domain-id 60]

1. The bag writer alone (no DDS): JointState-sized messages, zstd and lz4 chunks.
2. ``pnmpc record`` over DDS: one publisher process at a fixed rate; loss is the gap between
   the publisher's own count and the bag's, throughput what the bag holds per second.
3. ``pnmpc start --mode realtime --record``: the whole suite at 500 Hz; every node reports
   how many messages it published per topic, and the loss is what the bag lacks of that.
Every DDS run has its own ROS_DOMAIN_ID, discovery limited to localhost.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from bench_machine import describe
from pnmpc_core.description import default_config_dir
from pnmpc_ros.bag import BagReader, BagWriter  # importing pnmpc_ros sets up the ROS environment

PUBLISHER = """
import sys, time, pnmpc_ros, rclpy
from sensor_msgs.msg import JointState
rate, seconds = float(sys.argv[1]), float(sys.argv[2])
rclpy.init(); node = rclpy.create_node('bench_pub')
pub = node.create_publisher(JointState, '/bench', 1000)
while pub.get_subscription_count() < 1:
    rclpy.spin_once(node, timeout_sec=0.02)
time.sleep(0.5)
msg = JointState(name=[f'joint_{i}' for i in range(14)], position=[0.0] * 14, velocity=[0.0] * 14, effort=[0.0] * 14)
t0 = time.monotonic(); k = 0
while time.monotonic() - t0 < seconds:
    msg.position[0] = float(k)
    pub.publish(msg); k += 1
    delay = t0 + k / rate - time.monotonic()
    if delay > 0:
        time.sleep(delay)
pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
print(k, time.monotonic() - t0, flush=True)
"""


def env(domain: int) -> dict[str, str]:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def writer_throughput(tmp: Path, n: int = 100_000) -> None:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    data = serialize_message(
        JointState(name=[f"joint_{i}" for i in range(14)], position=[0.1] * 14, velocity=[0.2] * 14, effort=[0.3] * 14)
    )
    print("| writer | messages | bytes each | messages/s | MB/s (payload) | bag size / payload |")
    print("|---|---|---|---|---|---|")
    for comp in ("zstd", "lz4", "none"):
        w = BagWriter(tmp / f"writer_{comp}", compression=comp)
        w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        t0 = time.perf_counter()
        for k in range(n):
            w.add_message("/joint_states", data, k * 1000, k * 1000)
        w.close()
        dt = time.perf_counter() - t0
        size = w.bytes_written
        print(
            f"| {comp} | {n} | {len(data)} | {n / dt:,.0f} | {n * len(data) / dt / 1e6:.1f} "
            f"| {size / (n * len(data)):.3f} |",
            flush=True,
        )


def dds_throughput(tmp: Path, domain: int, seconds: float) -> None:
    print("\n| `pnmpc record` over DDS | published | in the bag | lost | messages/s | MB/s |")
    print("|---|---|---|---|---|---|")
    for i, rate in enumerate((500, 2000, 5000, 10000, 20000)):
        bag = tmp / f"dds_{rate}"
        d = domain + i
        rec = subprocess.Popen(
            [sys.executable, "-m", "pnmpc_ros.bag.recorder", str(bag), "--topics", "/bench", "--quiet"],
            env=env(d),
            stdout=subprocess.PIPE,
            text=True,
        )
        pub = subprocess.run(
            [sys.executable, "-c", PUBLISHER, str(rate), str(seconds)],
            env=env(d),
            capture_output=True,
            text=True,
            timeout=seconds + 60,
        )
        time.sleep(0.5)
        rec.send_signal(signal.SIGINT)
        rec.communicate(timeout=60)
        sent, _took = pub.stdout.split()
        s = BagReader(bag).summary
        got = s.topics["/bench"].count if "/bench" in s.topics else 0
        size = sum(len(m.data) for m in BagReader(bag).messages())
        span = max(s.duration_s, 1e-9)
        print(
            f"| {rate} Hz | {sent} | {got} | {int(sent) - got} | {got / span:,.0f} | {size / span / 1e6:.2f} |",
            flush=True,
        )


def suite_loss(tmp: Path, domain: int, seconds: float, rate_hz: float) -> None:
    from pnmpc_ros.bag.completeness import completeness

    bag = tmp / f"suite_realtime_{rate_hz:g}"
    cfg = default_config_dir()
    ctl = yaml.safe_load((cfg / "controller.yaml").read_text())
    ctl["sample_time_s"] = ctl["deadline_s"] = 1.0 / rate_hz
    (tmp / "controller.yaml").write_text(yaml.safe_dump(ctl))
    params = yaml.safe_load((cfg / "suite.yaml").read_text())
    params["/**"]["ros__parameters"]["controller_config"] = str(tmp / "controller.yaml")
    (tmp / "suite.yaml").write_text(yaml.safe_dump(params))
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pnmpc_ros.start",
            "--mode",
            "realtime",
            "--duration",
            str(seconds),
            "--domain-id",
            str(domain),
            "--localhost-only",
            "--quiet",
            "--record",
            str(bag),
            "--params-file",
            str(tmp / "suite.yaml"),
        ],
        capture_output=True,
        text=True,
        timeout=seconds * 10 + 120,
    )
    rows = completeness(bag)  # from the nodes' last reports in the bag, as `pnmpc start --record` checks it
    print(
        f"\n| suite, realtime {rate_hz:g} Hz, {seconds:g} s sim, recorded "
        "| published (node reports) | in the bag | lost |"
    )
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r.topic} ({r.node}) | {r.published} | {r.recorded} | {r.lost} |")
    total_pub, total_lost = sum(r.published for r in rows), sum(r.lost for r in rows)
    print(f"| **all** | {total_pub} | {total_pub - total_lost} | {total_lost} |", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--domain-id", type=int, default=60)
    ap.add_argument("--suite-rates", default="500,250", help="comma-separated sample rates (Hz) of the recorded suite")
    ap.add_argument("--suite-only", action="store_true", help="only the recorded-suite part")
    args = ap.parse_args()
    print(f"machine: {describe()}; load average {os.getloadavg()[0]:.2f}", flush=True)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if not args.suite_only:
            writer_throughput(tmp)
            dds_throughput(tmp, args.domain_id, args.seconds)
        for i, rate in enumerate(float(r) for r in args.suite_rates.split(",")):
            (tmp / f"suite_{i}").mkdir()
            suite_loss(tmp / f"suite_{i}", args.domain_id + 10 + i, args.seconds, rate)
    return 0


if __name__ == "__main__":
    sys.exit(main())
