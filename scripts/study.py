#!/usr/bin/env python3
"""The studies of docs/results.md beyond the three-way comparison, as markdown tables.

Usage: python scripts/study.py [--duration 6] [--out docs/results/study.md]

1. Robustness: the plant's payload mass and inertia off by +20 % and -20 %, and the tracked
   arm's links 5-7 20 % heavier (the prototype's case), for PNMPC and for F_s alone, with the
   bias correction on and off.
2. NMPC against PNMPC across horizons and input weights: does NMPC turn "catastrophic"?

Every run is the paper's scenario on the MuJoCo plant with the default actuator limits; the
solver deadline is off, so that no figure depends on the load of the machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from plant_sim.plant import PerturbationSettings, PlantSettings
from plant_sim.scenario.closed_loop import run_scenario
from pnmpc_core.controller import even_blocking, load_controller_settings
from pnmpc_core.description import default_config_dir
from pnmpc_core.model import RobotModel


def mm(x: float | None) -> str:
    return "n/a" if x is None else f"{1e3 * x:.4f}"


def sec(x: float | None) -> str:
    return "never" if x is None else f"{x:.3f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--out", type=Path, default=None, help="also write the tables to this file")
    args = ap.parse_args()
    cfg = default_config_dir()
    model = RobotModel.from_yaml(cfg / "robot.yaml")
    base = dataclasses.replace(load_controller_settings(cfg / "controller.yaml"), deadline_s=0.0)
    lines: list[str] = []

    def emit(s: str = "") -> None:
        print(s, flush=True)
        lines.append(s)

    emit(f"Runs of {args.duration:g} s; RMS and settling as in `metrics.json`.")
    emit()
    emit("### Robustness: plant differs from the model")
    emit()
    emit("| plant perturbation | controller | bias correction | RMS error (mm) | settling to 1 mm (s) |")
    emit("|---|---|---|---|---|")
    cases = {
        "none": PerturbationSettings(),
        "payload mass and inertia +20 %": PerturbationSettings(payload_mass=1.2, payload_inertia=1.2),
        "payload mass and inertia -20 %": PerturbationSettings(payload_mass=0.8, payload_inertia=0.8),
        "left links 5-7 +20 %": PerturbationSettings(link_mass={f"left_link_{k}": 1.2 for k in (5, 6, 7)}),
    }
    for label, pert in cases.items():
        plant = PlantSettings(perturbation=pert)
        for ctl in ("pnmpc", "passivity"):
            for bias in (True, False):
                s = dataclasses.replace(base, bias=dataclasses.replace(base.bias, enabled=bias))
                m = run_scenario(model, plant, s, controller=ctl, duration_s=args.duration).metrics
                emit(f"| {label} | {ctl} | {'on' if bias else 'off'} | {mm(m['rms_position_error_m'])} "
                     f"| {sec(m['settling_time_s'])} |")  # fmt: skip
    emit()
    emit("### PNMPC, PNMPC1 and NMPC across horizons and weights (nominal plant)")
    emit()
    emit("| horizon Np (blocking) | velocity weight | input weight | controller | RMS error (mm) | max error (mm) "
         "| settling (s) | peak joint rate (rad/s) | peak contact force (N) | fallbacks |")
    emit("|---|---|---|---|---|---|---|---|---|---|")
    w0 = base.weights
    grid = [(Np, w0.velocity, w0.input) for Np in (5, 10, 20, 40)]
    grid += [(10, w0.velocity, w_in) for w_in in (1e-7, 1e-2)]
    grid += [(Np, 1.0, w0.input) for Np in (5, 10, 20, 40)]
    for Np, w_v, w_in in grid:
        s = dataclasses.replace(base, horizon=Np, blocking=even_blocking(Np),
                                weights=dataclasses.replace(w0, input=w_in, velocity=w_v))  # fmt: skip
        for ctl in ("pnmpc", "pnmpc1", "nmpc"):
            r = run_scenario(model, PlantSettings(), s, controller=ctl, duration_s=args.duration)
            m, a = r.metrics, r.arrays
            qd = float(np.abs(a["v"][:, 6:]).max())
            emit(f"| {Np} ({list(s.blocking)}) | {w_v:g} | {w_in:g} | {ctl} | {mm(m['rms_position_error_m'])} "
                 f"| {mm(m['max_position_error_m'])} | {sec(m['settling_time_s'])} | {qd:.1f} "
                 f"| {m['peak_contact_force_n']:.0f} | {m['fallback_samples']} |")  # fmt: skip
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
