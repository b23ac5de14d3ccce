#!/usr/bin/env python3
"""The node suite on DDS: realtime latency and misses at 500 Hz and 1 kHz; lockstep speed.

Usage: python scripts/bench_suite.py [--seconds 20] [--domain-id 77]

Realtime: the plant steps on the wall clock at the sample rate, whatever arrives; the latency
is from a sample's publication by the plant to the arrival of the command stamped with it,
and a miss is a sample whose command had not arrived when the plant stepped. Lockstep: sim
seconds per wall second. Every run on its own ROS_DOMAIN_ID, discovery limited to localhost.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

import pnmpc_ros  # noqa: F401
from pnmpc_core.description import default_config_dir


def plant_diagnostics(domain: int, seconds: float) -> dict[str, str]:
    """Listen to /plant/diagnostics for a while in a separate process; the last report."""
    code = f"""
import json, time, pnmpc_ros, rclpy
from diagnostic_msgs.msg import DiagnosticArray
from pnmpc_ros import topology as topo
rclpy.init(); n = rclpy.create_node('bench_listener'); last = {{}}
def cb(msg):
    last.update({{kv.key: kv.value for kv in msg.status[0].values}})
n.create_subscription(DiagnosticArray, topo.PLANT_DIAGNOSTICS.name, cb, topo.PLANT_DIAGNOSTICS.qos)
t0 = time.monotonic()
while time.monotonic() - t0 < {seconds}:
    rclpy.spin_once(n, timeout_sec=0.1)
print(json.dumps(last))
"""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=seconds + 60)
    import json

    return json.loads(r.stdout.strip().splitlines()[-1]) if r.stdout.strip() else {}


def run(mode: str, sample_time: float, seconds: float, domain: int, tmp: Path) -> dict[str, str]:
    cfg = default_config_dir()
    ctl = yaml.safe_load((cfg / "controller.yaml").read_text())
    ctl["sample_time_s"] = sample_time
    ctl["deadline_s"] = sample_time
    ctl_path = tmp / f"controller_{int(1 / sample_time)}.yaml"
    ctl_path.write_text(yaml.safe_dump(ctl))
    params = yaml.safe_load((cfg / "suite.yaml").read_text())
    params["/**"]["ros__parameters"]["controller_config"] = str(ctl_path)
    params_path = tmp / f"suite_{mode}_{int(1 / sample_time)}.yaml"
    params_path.write_text(yaml.safe_dump(params))
    start = [sys.executable, "-m", "pnmpc_ros.start", "--mode", mode, "--duration", "0", "--domain-id", str(domain),
             "--localhost-only", "--quiet", "--params-file", str(params_path)]  # fmt: skip
    suite = subprocess.Popen(start, stdout=subprocess.PIPE, text=True)
    assert suite.stdout is not None
    t0 = time.monotonic()
    while "nodes up" not in suite.stdout.readline():
        if suite.poll() is not None or time.monotonic() - t0 > 90:
            raise SystemExit("the suite did not come up")
    wall0 = time.monotonic()
    diag = plant_diagnostics(domain, seconds)
    diag["wall_s"] = f"{time.monotonic() - wall0:.1f}"
    suite.send_signal(2)
    suite.wait(timeout=30)
    return diag


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--domain-id", type=int, default=77)
    ap.add_argument("--runs", default="realtime:500,realtime:1000,lockstep:500",
                    help="comma-separated mode:rate_hz pairs")
    args = ap.parse_args()
    print("| mode | rate | samples | latency median (ms) | latency p99 (ms) | missed samples | miss rate | sim s per wall s |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        runs = [(r.split(":")[0], 1.0 / float(r.split(":")[1])) for r in args.runs.split(",")]
        for i, (mode, Ts) in enumerate(runs):
            d = run(mode, Ts, args.seconds, args.domain_id + i, tmp)
            steps = int(d.get("steps", 0))
            late = int(d.get("late", 0))
            rate = f"{1 / Ts:.0f} Hz"
            sim_per_wall = float(d.get("t", 0)) / max(float(d.get("wall_s", 1)), 1e-9)
            miss = f"{100 * late / steps:.2f} %" if steps else "-"
            print(f"| {mode} | {rate} | {steps} | {float(d.get('latency_median_ms', 0)):.3f} "
                  f"| {float(d.get('latency_p99_ms', 0)):.3f} | {late if mode == 'realtime' else '-'} "
                  f"| {miss if mode == 'realtime' else '-'} | {sim_per_wall:.3f} |", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
