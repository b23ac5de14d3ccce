#!/usr/bin/env python3
"""The node suite on DDS: realtime latency and misses at 500 Hz and 1 kHz; lockstep speed; split mode.

Usage: python scripts/bench_suite.py [--seconds 20] [--domain-id 77] [--plant-cpu auto|none|N] [--record]
       [--runs realtime:500,split:500,split:1000]

Realtime: the plant ticks on the wall clock at the sample rate, whatever arrives; the latency
is from a sample's tick (the instant its state stands for) to the plant's receipt of the command
stamped with it, and a miss is a sample whose command had not arrived by the next tick.
Overruns: ticks the plant itself could not keep. Bias held, no reference, fallbacks: the
controller's counts of samples without a model output, skipped for want of a reference window,
and answered by F_s alone. Lockstep: sim
seconds per wall second. Every run on its own ROS_DOMAIN_ID, discovery limited to localhost.

Every run also reports the plant's truth: the tracked end effector's RMS error over t >= 2 s and
its settling time to 1 mm (plant_simulator measures them as it runs). Split mode (``split:RATE``,
``pnmpc start --mode realtime --servo``): a miss is a tick the plant's loop (servo included) could
not keep; the plan rate, the plan age's median and p99 (at the servo's ticks), the servo's
projections onto eq 15, its fallbacks to F_s and the applied inputs that violate eq 15 come from
its status on /diagnostics. Split runs use a 20 ms horizon in blocks of 4, 4 and 12 ms at any
rate (SPLIT_BLOCKS_S).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from bench_machine import describe
from pnmpc_core.description import default_config_dir
from pnmpc_ros.argtypes import domain_block_error
from pnmpc_ros.bag.completeness import completeness
from pnmpc_ros.errors import SuiteError
from pnmpc_ros.ros_env import ensure_ros_environment
from pnmpc_ros.start.script import pinning
from pnmpc_ros.start.script import plant_cpu as plant_cpu_arg
from pnmpc_ros.wiring import topology as topo


def plant_diagnostics(domain: int, seconds: float, mode: str, cpus: frozenset[int] | None) -> subprocess.Popen[str]:
    """Listen in a separate process for ``seconds`` from the plant's first report: its last
    report, and the controller's counters (fallbacks, bias_held, reference_short) from its newest
    diagnostics, prefixed ctl_. Returned once it listens, to be started before the suite: a participant
    that joins during the run stalls the plant's publish for ~333 ms on the first sample it
    sends there (Fast DDS's shared-memory port check, eProsima/Fast-DDS#6535), which is then in
    every figure; scripts/bench_joiners.py measures that on its own. On ``cpus`` (the suite's
    rest, off the plant's CPU), if given."""
    pin = f"os.sched_setaffinity(0, {sorted(cpus)!r})" if cpus else "pass"
    code = f"""
import collections, json, os, time
{pin}  # before rclpy starts its threads
import pnmpc_ros, rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from pnmpc_ros.wiring import topology as topo
rclpy.init(); n = rclpy.create_node('bench_listener'); last = {{}}
def cb(msg):
    last.update({{kv.key: kv.value for kv in msg.status[0].values}})
n.create_subscription(DiagnosticArray, topo.PLANT_DIAGNOSTICS.name, cb, topo.PLANT_DIAGNOSTICS.qos)
# The controller's and (split mode) the servo's statuses share /diagnostics, at one QoS: kept
# serialized and decoded at the end, newest first, as this listener must not load the machine it measures.
diag = collections.deque(maxlen=5000)
q = topo.DIAGNOSTICS.qos_for({mode!r})
n.create_subscription(DiagnosticArray, topo.DIAGNOSTICS.name, lambda raw: diag.append(raw),
                      QoSProfile(depth=1000, reliability=q.reliability, durability=q.durability), raw=True)
print("listening", flush=True)
while not last:
    rclpy.spin_once(n, timeout_sec=0.1)
t0 = time.monotonic()
while time.monotonic() - t0 < {seconds}:
    rclpy.spin_once(n, timeout_sec=0.1)
prefixes = {{topo.CONTROLLER: "ctl_", topo.PLANT + "/servo": "servo_"}}
for raw in reversed(diag):
    st = deserialize_message(raw, DiagnosticArray).status[0]
    prefix = prefixes.pop(st.name, None)
    if prefix is not None:
        last.update({{prefix + kv.key: kv.value for kv in st.values}})
    if not prefixes:
        break
print(json.dumps(last))
"""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    listener = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
    assert listener.stdout is not None
    if "listening" not in listener.stdout.readline():
        listener.kill()
        raise SystemExit("the diagnostics listener did not start")
    return listener


def wait_until_up(suite: subprocess.Popen[str], listener: subprocess.Popen[str]) -> None:
    """Until the start script says "nodes up" (SystemExit, the listener killed, if it ends or 90 s pass)."""
    assert suite.stdout is not None
    t0 = time.monotonic()
    while "nodes up" not in suite.stdout.readline():
        if suite.poll() is not None or time.monotonic() - t0 > 90:
            listener.kill()
            raise SystemExit("the suite did not come up")


def node_cpu_seconds(start_pid: int) -> dict[str, float]:
    """User + system CPU time of each node process the start script runs (from /proc)."""
    out: dict[str, float] = {}
    children = Path(f"/proc/{start_pid}/task/{start_pid}/children").read_text().split()
    for pid in children:
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_text().split("\0")
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if "pnmpc_ros.node" in cmd:
            name = cmd[3]
        elif len(cmd) > 2 and cmd[1] == "-m":  # the recorder: pnmpc_ros.bag.recorder
            name = cmd[2].rsplit(".", 1)[-1]
        else:
            name = Path(cmd[1]).name if len(cmd) > 1 else pid
        out[name] = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return out


MAX_AHEAD_S = 0.1
#: Split mode's input blocks (s): a 20 ms horizon whose first block lasts 4 ms, so that a plan a
#: tick or two old still applies its first, finest block (with config/controller.yaml's 1, 3, 6
#: samples a one-tick-old plan applies block 1: offline, 0.0089 mm RMS against 0.0051 mm).
SPLIT_BLOCKS_S = (0.004, 0.004, 0.012)
#: Split mode's solve deadline: the first block. At one tick (1 ms at 1 kHz) the planner, on the
#: normal scheduler beside the plant, fell back to F_s on 147-171 solves in 20 s and tracked to
#: 0.033-1.07 mm RMS; at 4 ms on 0-2, and to 0.0037-0.026 mm (docs/performance.md, 2026-12-24).
SPLIT_DEADLINE_S = SPLIT_BLOCKS_S[0]


#: Split mode's planner side: off the critical path, which is the plant's servo.
PLANNER_NODES = (topo.CONTROLLER, topo.PROCESS, topo.REFERENCE)


def run(
    mode: str,
    sample_time: float,
    seconds: float,
    domain: int,
    tmp: Path,
    priorities: bool,
    servo: bool = False,
    planner_fifo: bool = False,
    plant_cpu: str = "auto",
    record: bool = False,
) -> dict[str, str]:
    cfg = default_config_dir()
    ctl = yaml.safe_load((cfg / "controller.yaml").read_text())
    ctl["sample_time_s"] = sample_time
    ctl["deadline_s"] = sample_time
    if servo:
        ctl["blocking"] = [round(b / sample_time) for b in SPLIT_BLOCKS_S]
        ctl["horizon"] = sum(ctl["blocking"])
        # The servo plays a late plan from the tick it takes it: a solve past one tick is still
        # worth more than F_s alone, up to its first block (SPLIT_DEADLINE_S).
        ctl["deadline_s"] = SPLIT_DEADLINE_S
    ctl_path = tmp / f"controller_{'split_' if servo else ''}{int(1 / sample_time)}.yaml"
    ctl_path.write_text(yaml.safe_dump(ctl))
    params = yaml.safe_load((cfg / "suite.yaml").read_text())
    params["/**"]["ros__parameters"]["controller_config"] = str(ctl_path)
    # The same 0.1 s of tolerance for messages ahead at every rate (the default 50 samples is 0.1 s
    # at 500 Hz): a node starved for longer in realtime refuses every later sample as "future".
    params["/**"]["ros__parameters"]["max_ahead_samples"] = round(MAX_AHEAD_S / sample_time)
    if not priorities:
        for section in params.values():
            section["ros__parameters"].pop("realtime_priority", None)
        params["/**"]["ros__parameters"]["realtime_priority"] = 0
    if servo and planner_fifo:  # the planner under SCHED_FIFO too, as in full-rate mode
        for node in PLANNER_NODES:
            params[node]["ros__parameters"]["split_realtime_priority"] = -1
    params_path = tmp / f"suite_{mode}_{'split_' if servo else ''}{int(1 / sample_time)}.yaml"
    params_path.write_text(yaml.safe_dump(params))
    bag = tmp / f"bag_{domain}"
    start = [
        sys.executable,
        "-m",
        "pnmpc_ros.start",
        "--mode",
        mode,
        "--duration",
        "0",
        "--domain-id",
        str(domain),
        "--localhost-only",
        "--quiet",
        "--params-file",
        str(params_path),
        *(["--servo"] if servo else []),
        "--plant-cpu",
        plant_cpu,
        *(["--record", str(bag)] if record else []),
    ]
    pinned = pinning(plant_cpu, os.sched_getaffinity(0), split=servo) if mode == "realtime" else None
    listener = plant_diagnostics(domain, seconds, mode, None if pinned is None else pinned[1])
    suite = subprocess.Popen(start, stdout=subprocess.PIPE, text=True)
    wait_until_up(suite, listener)
    wall0 = time.monotonic()
    time.sleep(min(2.0, seconds / 4))  # CPU over the middle of the run, once the loop is going
    cpu0, c0 = node_cpu_seconds(suite.pid), time.monotonic()
    time.sleep(seconds / 2)
    cpu1, c1 = node_cpu_seconds(suite.pid), time.monotonic()
    out, _ = listener.communicate(timeout=seconds + 60)
    if listener.returncode != 0 or not out.strip():  # a row of zeros would pass for a measurement
        suite.send_signal(2)
        suite.wait(timeout=60)
        rate = f"{mode} at {1 / sample_time:g} Hz"
        raise SystemExit(f"the diagnostics listener failed (exit {listener.returncode}) in {rate}")
    diag = json.loads(out.strip().splitlines()[-1])
    diag["wall_s"] = f"{time.monotonic() - wall0:.1f}"
    # CPU per sample period, in ms: what each process costs the two cores per sample
    diag["cpu_ms_per_sample"] = {k: 1e3 * (cpu1[k] - cpu0.get(k, 0.0)) / ((c1 - c0) / sample_time) for k in cpu1}
    suite.send_signal(2)
    try:
        suite.wait(timeout=60)
        if record:  # from the nodes' last reports in the bag, as `pnmpc start --record` checks it
            rows = completeness(bag)
            diag["bag"] = f"{sum(r.recorded for r in rows):,} of {sum(r.published for r in rows):,}"
    except subprocess.TimeoutExpired:  # a starved start script: it and its nodes are killed
        print(f"the start script did not stop within 60 s ({mode}); killed with its nodes", file=sys.stderr)
        children = Path(f"/proc/{suite.pid}/task/{suite.pid}/children").read_text().split()
        suite.kill()
        suite.wait(timeout=30)
        for pid in children:
            with contextlib.suppress(ProcessLookupError):
                os.kill(int(pid), 9)
    return diag


def parse_runs(text: str) -> list[tuple[str, float]] | str:
    """``mode:rate_hz,...`` as (mode, sample time); what is wrong with it, if anything."""
    runs = []
    for item in text.split(","):
        kind, _, rate = item.strip().partition(":")
        if kind not in ("lockstep", "realtime", "split"):
            return f"{item!r}: the mode is lockstep, realtime or split"
        try:
            hz = float(rate)
        except ValueError:
            return f"{item!r}: no rate in Hz after the colon (e.g. {kind}:500)"
        if not 0 < hz <= 10_000:
            return f"{item!r}: the rate must be in (0, 10000] Hz"
        runs.append((kind, 1.0 / hz))
    return runs


def main() -> int:
    ensure_ros_environment()  # for the child processes, which inherit it
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--domain-id", type=int, default=77)
    ap.add_argument(
        "--no-priorities",
        action="store_true",
        help="every node on the normal scheduler (realtime_priority 0), as with realtime_priority unset",
    )
    ap.add_argument(
        "--planner-fifo",
        action="store_true",
        help="split runs: the controller, process model and reference generator under SCHED_FIFO at their "
        "realtime_priority, as in full-rate mode, instead of on the normal scheduler (config/suite.yaml's "
        "split_realtime_priority; docs/performance.md, RT throttling)",
    )
    ap.add_argument(
        "--plant-cpu",
        type=plant_cpu_arg,
        default="auto",
        metavar="auto|none|N",
        help="realtime runs: pnmpc start's --plant-cpu (the plant on a CPU of its own; this script's listener "
        "then runs on the rest)",
    )
    ap.add_argument(
        "--record",
        action="store_true",
        help="record every run (pnmpc start --record, into a temporary folder) and report how many of the "
        "messages the nodes published the bag holds",
    )
    ap.add_argument(
        "--runs",
        default="realtime:500,realtime:1000,lockstep:500,split:500,split:1000",
        help="comma-separated mode:rate_hz pairs; mode lockstep, realtime or split (realtime with --servo)",
    )
    args = ap.parse_args()
    runs = parse_runs(args.runs)
    if isinstance(runs, str):
        ap.error(f"--runs: {runs}")
    if args.seconds <= 0:
        ap.error(f"--seconds must be > 0, not {args.seconds:g}")
    if wrong := domain_block_error(args.domain_id, len(runs), "the runs"):
        ap.error(wrong)
    try:
        pinning(args.plant_cpu, os.sched_getaffinity(0), split=True)
    except SuiteError as exc:
        ap.error(str(exc))
    print(f"machine: {describe()}; load average {os.getloadavg()[0]:.2f}", flush=True)
    print(
        "| mode | rate | samples | latency median (ms) | p99 (ms) | p99.9 (ms) | max (ms) | missed samples | miss rate "
        "| overruns | overrun events | longest overrun (ms, at sim time) | bias held | no reference | fallbacks "
        "| sim s per wall s | tracking RMS (mm, t >= 2 s) "
        "| settling (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    split_rows: list[str] = []
    bag_rows: list[str] = []
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        cpu_tables: list[tuple[str, dict[str, float]]] = []
        for i, (kind, Ts) in enumerate(runs):
            servo = kind == "split"
            mode = "realtime" if servo else kind
            d = run(
                mode,
                Ts,
                args.seconds,
                args.domain_id + i,
                tmp,
                not args.no_priorities,
                servo,
                args.planner_fifo,
                str(args.plant_cpu),
                args.record,
            )
            cpu = d.pop("cpu_ms_per_sample")
            if args.record:
                bag_rows.append(f"| {kind} {1 / Ts:.0f} Hz | {d.get('bag', '-')} |")
            if mode == "realtime":  # per sample period of wall time: a lockstep sample has no fixed period
                cpu_tables.append((f"{kind} {1 / Ts:.0f} Hz", cpu))
            steps = int(d.get("steps", 0))
            overruns = int(d.get("overruns", 0))
            # split mode: a miss is a tick the plant's own loop (the servo included) did not keep
            late = overruns if servo else int(d.get("late", 0))
            ticks = steps + overruns if servo else steps
            rate = f"{1 / Ts:.0f} Hz"
            sim_per_wall = float(d.get("t", 0)) / max(float(d.get("wall_s", 1)), 1e-9)
            miss = f"{100 * late / ticks:.3f} %" if ticks else "-"
            rt = mode == "realtime"
            rms = float(d.get("tracking_rms_m", -1))
            settle = float(d.get("settling_time_s", -1))
            print(
                f"| {kind} | {rate} | {steps} | {float(d.get('latency_median_ms', 0)):.3f} "
                f"| {float(d.get('latency_p99_ms', 0)):.3f} | {float(d.get('latency_p999_ms', 0)):.3f} "
                f"| {float(d.get('latency_max_ms', 0)):.3f} | {late if rt else '-'} | {miss if rt else '-'} "
                f"| {d.get('overruns', '-') if rt else '-'} | {d.get('overrun_events', '-') if rt else '-'} "
                f"| {float(d.get('longest_overrun_ms', 0)):.1f} at {float(d.get('longest_overrun_at_s', -1)):.2f} s "
                f"| {d.get('ctl_bias_held', '-')} "
                f"| {d.get('ctl_reference_short', '-')} | {d.get('ctl_fallbacks', '-')} | {sim_per_wall:.3f} "
                f"| {f'{1e3 * rms:.4f}' if rms >= 0 else '-'} | {f'{settle:.3f}' if settle >= 0 else 'not settled'} |",
                flush=True,
            )
            if servo:
                split_rows.append(
                    f"| {rate} | {d.get('servo_plans', '-')} | {float(d.get('servo_plan_rate_hz', 0)):.0f} "
                    f"| {float(d.get('servo_plan_age_median_ms', float('nan'))):.1f} "
                    f"| {float(d.get('servo_plan_age_p99_ms', float('nan'))):.1f} "
                    f"| {float(d.get('servo_plan_age_max_ms', float('nan'))):.1f} "
                    f"| {d.get('servo_servo_projections', '-')} | {d.get('servo_servo_fallbacks', '-')} "
                    f"| {d.get('servo_servo_infeasible', '-')} | {d.get('servo_passivity_violations', '-')} "
                    f"| {float(d.get('servo_servo_step_median_ms', 0)):.3f} "
                    f"| {float(d.get('servo_servo_step_p99_ms', 0)):.3f} |"
                )
    if split_rows:
        print()
        print("Split mode: the plans and the servo (its status on /diagnostics at the end of the run):")
        print()
        print(
            "| servo rate | plans | plan rate (Hz) | plan age median (ms) | p99 (ms) | max (ms) | projections "
            "| fallbacks (F_s alone) | infeasible | passivity violations | servo step median (ms) | p99 (ms) |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for row in split_rows:
            print(row)
    if bag_rows:
        print()
        print("Recorded (pnmpc start --record): messages in the bag, of those the nodes reported publishing:")
        print()
        print("| run | in the bag |")
        print("|---|---|")
        for row in bag_rows:
            print(row)
    print()
    print("CPU per sample (ms), user + system, over the middle of each run; two cores give 2 x the sample time:")
    print()
    names = sorted({k for c in cpu_tables for k in c[1]})
    print("| run | " + " | ".join(names) + " | total |")
    print("|---|" + "---|" * (len(names) + 1))
    for label, c in cpu_tables:
        print(f"| {label} | " + " | ".join(f"{c.get(k, 0.0):.2f}" for k in names) + f" | {sum(c.values()):.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
