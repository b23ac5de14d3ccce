#!/usr/bin/env python3
"""Time one full model evaluation: M, C, J, Jdot v, Lambda, Gamma (and Jbar, N, eta_N).

Usage: python scripts/bench_model.py [--samples 5000] [--config config/robot.yaml]

Pins itself to one core and one BLAS thread, evaluates at random states, and prints the
median and p99 in microseconds. A figure, not a test: these machines are noisy.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

# One BLAS thread: set before numpy loads its BLAS.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np
import pinocchio as pin

from bench_machine import describe
from pnmpc_core.description import default_config_dir
from pnmpc_core.model import RobotModel
from pnmpc_core.task_space import task_dynamics


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=5000)
    ap.add_argument("--config", default=str(default_config_dir() / "robot.yaml"))
    args = ap.parse_args()
    if args.samples < 100:
        ap.error("--samples must be at least 100")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

    model = RobotModel.from_yaml(args.config)
    ws = model.create_workspace()
    rng = np.random.default_rng(0)
    states = []
    for _ in range(256):
        q = pin.neutral(model.pin_model)
        q[3:7] = pin.Quaternion(*rng.normal(size=4)).normalized().coeffs()
        q[7:] = rng.uniform(-np.pi, np.pi, model.layout.n_q - 7)
        states.append((q, rng.normal(size=model.layout.n_v)))
    for q, v in states[:50]:  # warm up
        task_dynamics(model, ws, q, v)
    times = np.empty(args.samples)
    for k in range(args.samples):
        q, v = states[k % len(states)]
        t0 = time.perf_counter_ns()
        td = task_dynamics(model, ws, q, v)
        _ = td.jdot_v
        times[k] = (time.perf_counter_ns() - t0) * 1e-3
    med, p99 = np.percentile(times, [50, 99])
    print(f"machine: {describe()}, numpy {np.__version__}, pinocchio {pin.__version__}")
    print(f"model: {model.layout.n_task} x {model.layout.n_v} task Jacobian, {args.samples} random states, one core")
    print(
        f"full evaluation (M, C, J, Jdot v, Minv, Lambda, Jbar, N, Gamma, eta_N): median {med:.1f} us, p99 {p99:.1f} us"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
