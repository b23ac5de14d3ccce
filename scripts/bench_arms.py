#!/usr/bin/env python3
"""PNMPC step time and model evaluation time against the number of arms (issue 14).

Usage: python scripts/bench_arms.py [--arms 1 2 3 4] [--steps 200] [--rounds 5] [--samples 2000]

The robots: the paper's spacecraft with 1-4 Franka Panda arms (7 DoF each, from
example-robot-data, mounted as in test/test_urdf_robots.py), the first arm following the
worked example's waypoint spline (config/examples/panda2_controller.yaml), deadline off.

1. Model evaluation (M, C, J, Jdot v, Minv, Lambda, Jbar, N, Gamma, eta_N: ``task_dynamics``)
   at random states.
2. The PNMPC step: the states of a short closed-loop run (the MuJoCo plant) are replayed through
   a fresh controller; the whole ``step`` is timed.

Pinned to one core and one BLAS thread; the robots are interleaved round by round (A/B in the
same run), and medians and p99s are quoted with the load average before and after. Also fitted:
the exponent p of step time ~ n_task^p from 1 to the most arms (the target: p <= 2).
A figure, not a test: these machines are noisy.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np
import pinocchio as pin
import yaml

from bench_machine import describe
from plant_sim.plant import load_plant_settings
from plant_sim.scenario.closed_loop import run_scenario
from pnmpc_core.controller import PnmpcController, load_controller_settings
from pnmpc_core.description import default_config_dir
from pnmpc_core.model import RobotModel, initial_task_pose
from pnmpc_core.reference import make_reference
from pnmpc_core.task_space import task_dynamics

PANDA = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"
NAMES = ["left", "right", "fore", "aft"]
MOUNTS = [
    {"xyz_m": [0.1, 0.15, 0.15], "rpy_rad": [0.0, 0.0, 0.5]},
    {"xyz_m": [0.1, -0.15, 0.15], "rpy_rad": [0.0, 0.0, -0.5]},
    {"xyz_m": [-0.1, 0.15, 0.15], "rpy_rad": [0.0, 0.0, 2.6]},
    {"xyz_m": [-0.1, -0.15, 0.15], "rpy_rad": [0.0, 0.0, -2.6]},
]
PANDA_Q = [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785]


def robot(n: int, folder: Path) -> RobotModel:
    data = yaml.safe_load((default_config_dir() / "examples" / "panda2_robot.yaml").read_text())
    del data["payload"]
    data["arms"] = [
        {
            "name": NAMES[i],
            "mount": MOUNTS[i],
            "urdf": {"file": PANDA, "ee_link": "panda_hand_tcp"},
            "initial_q_rad": PANDA_Q,
        }
        for i in range(n)
    ]
    path = folder / f"robot_{n}.yaml"
    path.write_text(yaml.safe_dump(data))
    return RobotModel.from_yaml(path)


def load_average() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", type=int, nargs="+", default=[1, 2, 3, 4], choices=[1, 2, 3, 4])
    ap.add_argument("--steps", type=int, default=200, help="closed-loop samples replayed per robot (default 200)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (default 5)")
    ap.add_argument("--samples", type=int, default=2000, help="model evaluations per robot and round")
    args = ap.parse_args()
    logging.disable(logging.WARNING)  # the Panda's locked fingers and DAE meshes, once per robot
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    before = load_average()
    cfg = default_config_dir() / "examples"
    ctl = dataclasses.replace(load_controller_settings(cfg / "panda2_controller.yaml"), deadline_s=0.0)
    plant = load_plant_settings(cfg / "panda2_plant.yaml")
    setups = {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.arms:
            model = robot(n, Path(tmp))
            print(f"{n} arm(s): recording {args.steps} closed-loop states ...", file=sys.stderr)
            run = run_scenario(model, plant, ctl, controller="pnmpc", duration_s=args.steps * ctl.sample_time_s)
            a = run.arrays
            rng = np.random.default_rng(0)
            states = []
            for _ in range(256):
                q = pin.neutral(model.pin_model)
                q[3:7] = pin.Quaternion(*rng.normal(size=4)).normalized().coeffs()
                q[7:] = rng.uniform(-np.pi, np.pi, model.layout.n_q - 7)
                states.append((q, rng.normal(size=model.layout.n_v)))
            replay = list(zip(a["t"], a["q"], a["v"], a["bias"], strict=True))
            setups[n] = (model, states, replay, {"model": [], "step": []})
    for r in range(args.rounds):
        print(f"round {r + 1} of {args.rounds}", file=sys.stderr)
        for model, states, replay, times in setups.values():
            ws = model.create_workspace()
            for k in range(args.samples):
                q, v = states[k % len(states)]
                t0 = time.perf_counter_ns()
                td = task_dynamics(model, ws, q, v)
                _ = td.jdot_v
                times["model"].append((time.perf_counter_ns() - t0) * 1e-3)
            ref = make_reference(ctl.reference, model.layout, initial_task_pose(model))
            c = PnmpcController(model, ctl, ref)
            for k, (t, q, v, d) in enumerate(replay):
                t0 = time.perf_counter_ns()
                c.step(float(t), q, v, d if k else None)  # the bias samples of the recorded run
                times["step"].append((time.perf_counter_ns() - t0) * 1e-6)
    after = load_average()
    print(f"machine: {describe()}, numpy {np.__version__}, pinocchio {pin.__version__}; one core, one BLAS thread")
    print(f"load average (1, 5, 15 min): before {before}, after {after}")
    print(f"horizon {ctl.horizon}, blocking {list(ctl.blocking)}, solver {ctl.solver.backend}, {args.rounds} rounds\n")
    print("| arms | n_task | n_v | model eval median / p99 (us) | PNMPC step median / p99 (ms) | step / 1 arm |")
    print("|---|---|---|---|---|---|")
    base = None
    rows = []
    for n, (model, _s, _r, times) in setups.items():
        m50, m99 = np.percentile(times["model"], [50, 99])
        s50, s99 = np.percentile(times["step"], [50, 99])
        base = base or s50
        rows.append((model.layout.n_task, s50))
        print(
            f"| {n} | {model.layout.n_task} | {model.layout.n_v} | {m50:.0f} / {m99:.0f} | {s50:.3f} / {s99:.3f} "
            f"| {s50 / base:.2f} |"
        )
    if len(rows) > 1:
        (n0, s0), (n1, s1) = rows[0], rows[-1]
        p = math.log(s1 / s0) / math.log(n1 / n0)
        print(
            f"\nstep time ~ n_task^{p:.2f} from n_task {n0} to {n1} "
            f"(target: exponent <= 2: {'met' if p <= 2 else 'NOT met'})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
