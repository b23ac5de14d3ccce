"""The ``pnmpc`` command. Each subcommand validates its arguments before doing any work."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pnmpc_core.description import default_config_dir
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel, kinetic_energy, momentum_world
from plant_sim.errors import PlantError
from plant_sim.plant import Plant, load_plant_settings
from plant_sim.runner import random_initial_velocity, run, zero_controller

from .figures import overview_figure
from .progress import ProgressBar

CONTROLLERS = ("zero",)


class CliError(Exception):
    """A bad argument or an output that cannot be written: exit status 2."""


def _positive_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return x


def _seed(text: str) -> int:
    try:
        x = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if x < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {x}")
    return x


def _prepare_out(path: Path, overwrite: bool) -> Path:
    if path.exists() and not path.is_dir():
        raise CliError(f"--out {path}: exists and is not a folder")
    if path.is_dir() and any(path.iterdir()) and not overwrite:
        raise CliError(f"--out {path}: folder is not empty (pass --overwrite to replace its outputs)")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".pnmpc-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise CliError(f"--out {path}: cannot write there: {exc.strerror}") from None
    return path


def _conservation(model: RobotModel, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
    ws = model.create_workspace()
    E = np.array([kinetic_energy(model, ws, qk, vk) for qk, vk in zip(q, v)])
    P = [momentum_world(model, ws, qk, vk) for qk, vk in zip(q, v)]
    L = np.array([p[0] for p in P])
    H = np.array([p[1] for p in P])

    def rel(x: np.ndarray) -> np.ndarray:
        x0 = x[0]
        scale = np.linalg.norm(x0) if np.ndim(x0) else abs(x0)
        diff = np.linalg.norm(x - x0, axis=1) if x.ndim == 2 else np.abs(x - x0)
        return diff / scale if scale > 0 else diff

    return {"kinetic energy": rel(E), "linear momentum": rel(L), "angular momentum": rel(H)}


def cmd_simulate(args: argparse.Namespace) -> int:
    out = _prepare_out(Path(args.out), args.overwrite)
    model = RobotModel.from_yaml(args.config)
    plant_settings = load_plant_settings(args.plant_config)
    plant = Plant(model.description, plant_settings, joint_order=model.layout.joint_names)
    q0, v0 = model.initial_state()
    if args.initial_velocity_seed is not None:
        v0 = random_initial_velocity(model.layout.n_v, args.initial_velocity_seed)
    plant.reset(q0, v0)
    controller = zero_controller(model.layout.n_v)
    wall0 = time.perf_counter()
    with ProgressBar(f"simulate {args.controller}") as bar:
        traj = run(plant, controller, duration_s=args.duration, control_period_s=args.control_period,
                   on_progress=bar.update)  # fmt: skip
    wall = time.perf_counter() - wall0
    arrays = traj.arrays()

    (out / "robot.urdf").write_text(model.urdf)
    np.savez_compressed(out / "trajectory.npz", **arrays)
    drift = _conservation(model, arrays["q"], arrays["v"])
    fmag = np.linalg.norm(arrays["contact_force"], axis=1)
    metrics = {
        "controller": args.controller,
        "duration_s": float(arrays["t"][-1]),
        "samples": int(len(arrays["t"])),
        "control_period_s": args.control_period,
        "plant_timestep_s": plant.timestep,
        "integrator": plant_settings.integrator,
        "initial_velocity_seed": args.initial_velocity_seed,
        "contact_enabled": plant_settings.contact.enabled,
        "kinetic_energy_max_relative_drift": float(drift["kinetic energy"].max()),
        "linear_momentum_max_relative_drift": float(drift["linear momentum"].max()),
        "angular_momentum_max_relative_drift": float(drift["angular momentum"].max()),
        "peak_contact_force_n": float(fmag.max()),
        "contact_fraction": float(np.mean(fmag > 0)),
        "peak_joint_torque_nm": float(np.abs(arrays["tau"][:, 6:]).max()),
        "peak_base_force_n": float(np.abs(arrays["tau"][:, 0:3]).max()),
        "peak_base_torque_nm": float(np.abs(arrays["tau"][:, 3:6]).max()),
        "wall_time_s": wall,
        "realtime_factor": float(arrays["t"][-1] / wall) if wall > 0 else None,
    }
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    overview_figure(arrays, model.layout, out / "overview.png",
                    title=f"pnmpc simulate --controller {args.controller}", conservation=drift)  # fmt: skip
    print(f"wrote {out}/robot.urdf, trajectory.npz, metrics.json, overview.png "
          f"({metrics['samples']} samples, {wall:.1f} s wall)")  # fmt: skip
    return 0


def build_parser() -> argparse.ArgumentParser:
    cfg = default_config_dir()
    parser = argparse.ArgumentParser(prog="pnmpc", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser("simulate", help="run the MuJoCo plant offline (no DDS) and write its outputs")
    sim.add_argument("--controller", choices=CONTROLLERS, default="zero")
    sim.add_argument("--duration", type=_positive_float, default=10.0, help="simulated seconds (default 10)")
    sim.add_argument("--initial-velocity-seed", type=_seed, default=None,
                     help="start from a seeded random velocity instead of rest")  # fmt: skip
    sim.add_argument("--control-period", type=_positive_float, default=0.002, help="controller sample time, s")
    sim.add_argument("--out", required=True, help="output folder (created; must be empty unless --overwrite)")
    sim.add_argument("--overwrite", action="store_true", help="allow writing into a non-empty --out")
    sim.add_argument("--config", default=str(cfg / "robot.yaml"), help="robot description YAML")
    sim.add_argument("--plant-config", default=str(cfg / "plant.yaml"), help="plant settings YAML")
    sim.set_defaults(func=cmd_simulate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (CliError, PnmpcError, PlantError) as exc:
        print(f"pnmpc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pnmpc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
