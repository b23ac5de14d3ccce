"""The ``pnmpc`` command. Each subcommand validates its arguments before doing any work."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from plant_sim.campaign.sampling import with_initial_offset
from plant_sim.errors import PlantError
from plant_sim.plant import SCALE_MAX, SEED_MAX, PlantSettings, load_plant_settings
from plant_sim.scenario.closed_loop import CONTROLLERS, run_scenario
from plant_sim.scenario.figures import comparison_figure
from plant_sim.scenario.metrics import describe_settling
from plant_sim.scenario.outputs import write_run
from pnmpc_core.controller import (
    DEADLINE_MAX_S,
    HORIZON_MAX,
    ControllerSettings,
    even_blocking,
    load_controller_settings,
)
from pnmpc_core.description import default_config_dir
from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import RobotModel
from pnmpc_core.settings import DAY_S, SettingsValueError, bound_text

from .argtypes import number, prepare_out
from .bag.commands import add_parsers
from .errors import SuiteError
from .progress import ProgressBar

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

S = TypeVar("S", bound="DataclassInstance")

# The options' bounds are the configs' own (the controller's horizon and deadline, the plant's
# scale factors and seeds); a duration is at most a day of simulated time, and at least one
# sample (checked once the controller config is read).
duration_s = number(
    float, 0.0, strict=True, maximum=DAY_S, message=f"must be a positive finite number, at most {bound_text(DAY_S)} s"
)
horizon = number(int, 1, strict=False, maximum=HORIZON_MAX, message=f"must be >= 1 and <= {HORIZON_MAX}")
payload_scale = number(
    float,
    0.0,
    strict=True,
    maximum=SCALE_MAX,
    message=f"must be a positive finite number, at most {bound_text(SCALE_MAX)}",
)
deadline_s = number(
    float,
    0.0,
    strict=False,
    maximum=DEADLINE_MAX_S,
    message=f"must be a finite number >= 0 and <= {bound_text(DEADLINE_MAX_S)} s",
)
seed = number(int, 0, strict=False, maximum=SEED_MAX, message="must be >= 0 and < 2^63")
offset_m = number(float, -1.0, strict=False, maximum=1.0, message="must be a finite number within +-1 m")
runs_n = number(int, 1, strict=False, maximum=1_000_000, message="must be 1..1000000")
workers_n = number(int, 1, strict=False, maximum=1024, message="must be 1..1024")


def _replace(option: str, settings: S, **changes: Any) -> S:
    """``dataclasses.replace`` for a command-line override: a refusal names the option."""
    try:
        return dataclasses.replace(settings, **changes)
    except SettingsValueError as exc:  # the options' bounds are the settings', so not expected
        raise SuiteError(f"{option}: {exc.key}: {exc.message}") from None


def _settings(args: argparse.Namespace) -> tuple[RobotModel, PlantSettings, ControllerSettings]:
    model = RobotModel.from_yaml(args.config)
    plant_settings = load_plant_settings(args.plant_config)
    if args.payload_scale is not None:
        option = f"--payload-scale {args.payload_scale:g}"
        scale = args.payload_scale
        pert = _replace(option, plant_settings.perturbation, payload_mass=scale, payload_inertia=scale)
        plant_settings = dataclasses.replace(plant_settings, perturbation=pert)
    ctl = load_controller_settings(args.controller_config)
    if args.horizon is not None:
        ctl = _replace(f"--horizon {args.horizon}", ctl, horizon=args.horizon, blocking=even_blocking(args.horizon))
    if args.deadline is not None:
        ctl = _replace(f"--deadline {args.deadline:g}", ctl, deadline_s=args.deadline)
    if args.no_bias:
        ctl = dataclasses.replace(ctl, bias=dataclasses.replace(ctl.bias, enabled=False))
    if getattr(args, "initial_offset", None) is not None:
        ctl = with_initial_offset(ctl, args.initial_offset, args.controller_config)
    if args.duration < ctl.sample_time_s:
        raise SuiteError(
            f"--duration {args.duration:g}: must be at least one sample, sample_time_s = {ctl.sample_time_s:g} s "
            f"in {args.controller_config}"
        )
    return model, plant_settings, ctl


def cmd_simulate(args: argparse.Namespace) -> int:
    out = prepare_out(Path(args.out), args.overwrite)
    model, plant_settings, ctl = _settings(args)
    with ProgressBar(f"simulate {args.controller}") as bar:
        result = run_scenario(
            model,
            plant_settings,
            ctl,
            controller=args.controller,
            duration_s=args.duration,
            initial_velocity_seed=args.initial_velocity_seed,
            on_progress=bar.update,
        )
    m = write_run(out, model, result.arrays, result.metrics, f"pnmpc simulate --controller {args.controller}")
    print(
        f"wrote {out}: robot.urdf, trajectory.npz, metrics.json and figures "
        f"({m['samples']} samples, {result.wall_time_s:.1f} s wall)"
    )
    if m["rms_position_error_m"] is not None:
        print(
            f"{args.controller}: RMS error {1e3 * m['rms_position_error_m']:.4f} mm over t >= 2 s, "
            f"{describe_settling(m['settling_time_s'])}, fallbacks {m['fallback_samples']}"
        )
    return 0


def _fmt(x: float | None, scale: float = 1.0, digits: int = 4) -> str:
    if x is None:
        return "n/a"
    return f"{float(x) * scale:.{digits}g}"


#: What each variant of ``pnmpc compare`` is, for its table's first column.
VARIANT_LABELS = {
    "pnmpc": "pnmpc (V + constraint)",
    "pnmpc1": "pnmpc1 (constraint only)",
    "nmpc": "nmpc (neither)",
    "passivity": "passivity (F_s alone, clipped)",
}

COMPARISON_COLUMNS = (
    "controller",
    "RMS error (mm, t >= 2 s)",
    "max error (mm)",
    "settling to 1 mm (s)",
    "passivity violations",
    "passivity binds (samples)",
    "fallbacks",
    "solve median / p99 (ms)",
    "peak joint rate (rad/s)",
    "peak joint torque / base force / base torque (N m, N, N m)",
    "peak contact force (N)",
)


def comparison_table(rows: dict[str, dict]) -> str:
    """The markdown table of ``pnmpc compare`` (and of docs/results.md), from metrics alone.

    "-" where a figure does not apply: the passivity columns of a variant that does not impose
    the constraint, the solve times of one that solves no QP; "n/a" where metrics lack it.
    """
    lines = ["| " + " | ".join(COMPARISON_COLUMNS) + " |", "|" + "---|" * len(COMPARISON_COLUMNS)]
    for name, m in rows.items():
        st = m.get("solve_time_ms")
        solve = f"{st['median']:.3f} / {st['p99']:.3f}" if st and st["max"] > 0 else "-"
        imposes = m.get("passivity_imposed_samples", 1) > 0
        viol = str(m["passivity_violations"]) if imposes else "-"
        binds = m.get("passivity_binding_samples")
        binds_s = ("n/a" if binds is None else str(binds)) if imposes else "-"
        settle = "never" if m["settling_time_s"] is None else f"{m['settling_time_s']:.3f}"
        rate = m.get("peak_joint_rate_rad_s")
        peaks = f"{m['peak_joint_torque_nm']:.0f} / {m['peak_base_force_n']:.0f} / {m['peak_base_torque_nm']:.0f}"
        cells = [
            VARIANT_LABELS.get(name, name),
            _fmt(m["rms_position_error_m"], 1e3, 3),
            _fmt(m["max_position_error_m"], 1e3, 3),
            settle,
            viol,
            binds_s,
            str(m["fallback_samples"]),
            solve,
            "n/a" if rate is None else f"{rate:.1f}",
            peaks,
            f"{m['peak_contact_force_n']:.0f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def comparison_markdown(setup: str, rows: dict[str, dict]) -> str:
    """comparison.md after its title: what comparison.json holds (its setup and metrics), rendered."""
    return f"{setup}\n\n{comparison_table(rows)}"


def cmd_compare(args: argparse.Namespace) -> int:
    out = prepare_out(Path(args.out), args.overwrite)
    model, plant_settings, ctl = _settings(args)
    variants = args.variants
    rows: dict[str, dict] = {}
    runs: dict[str, dict[str, np.ndarray]] = {}
    with ProgressBar("compare") as bar:
        for i, name in enumerate(variants):

            def progress(f: float, i: int = i) -> None:
                bar.update((i + f) / len(variants))

            result = run_scenario(
                model, plant_settings, ctl, controller=name, duration_s=args.duration, on_progress=progress
            )
            sub = out / name
            sub.mkdir(exist_ok=True)
            rows[name] = write_run(sub, model, result.arrays, result.metrics, f"{name} (pnmpc compare)")
            runs[name] = result.arrays
    deadline = f"{1e3 * ctl.deadline_s:g} ms" if ctl.deadline_s > 0 else "off"
    task = "eq 23" if ctl.reference.kind == "eq23" else f"{ctl.reference.kind} reference ({ctl.reference.arm} arm)"
    setup = (
        f"Scenario: {task}, {args.duration:g} s, horizon {ctl.horizon} (blocking {list(ctl.blocking)}), "
        f"Ts {1e3 * ctl.sample_time_s:g} ms, omega {ctl.gains.omega:g} rad/s, solver {ctl.solver.backend}, "
        f"deadline {deadline}, payload scale {plant_settings.perturbation.payload_mass:g}, bias correction "
        f"{'on' if ctl.bias.enabled else 'off'}."
    )
    table = comparison_markdown(setup, rows)
    (out / "comparison.md").write_text(f"# pnmpc compare\n\n{table}")
    (out / "comparison.json").write_text(json.dumps({"setup": setup, "metrics": rows}, indent=2) + "\n")
    comparison_figure(
        runs, out / "comparison.png", title=f"tracking errors of every controller, {task}, Np = {ctl.horizon}"
    )
    print(table, end="")
    print(f"wrote {out}: comparison.md, comparison.json, comparison.png and one folder per controller")
    return 0


def cmd_campaign(args: argparse.Namespace) -> int:
    from plant_sim.campaign.commands import campaign

    with ProgressBar("campaign") as bar:
        drawn = [False]

        def progress(done: int, total: int) -> None:
            bar.update(done / total)
            drawn[0] = bar.enabled

        def log(text: str) -> None:  # a line after the bar starts on a line of its own
            print(("\n" if drawn[0] else "") + text, file=sys.stderr, flush=True)
            drawn[0] = False

        return campaign(
            args.spec,
            Path(args.out),
            workers=args.workers,
            scheduler=args.scheduler,
            replay_id=args.replay,
            runs=args.runs,
            on_progress=progress,
            log=log,
        )


def build_parser() -> argparse.ArgumentParser:
    cfg = default_config_dir()
    parser = argparse.ArgumentParser(
        prog="pnmpc",
        description=(
            "Passivity-based NMPC of a free-flying two-arm space robot (Kalaycioglu & De Ruiter 2023): "
            "offline simulation and comparison, and the ROS 2 node suite."
        ),
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--duration", type=duration_s, default=10.0, help="simulated seconds (default 10; one sample to one day)"
        )
        p.add_argument("--out", required=True, help="output folder (created; must be empty unless --overwrite)")
        p.add_argument("--overwrite", action="store_true", help="allow writing into a non-empty --out")
        p.add_argument("--config", default=str(cfg / "robot.yaml"), help="robot description YAML")
        p.add_argument("--plant-config", default=str(cfg / "plant.yaml"), help="plant settings YAML")
        p.add_argument("--controller-config", default=str(cfg / "controller.yaml"), help="controller settings YAML")
        p.add_argument(
            "--horizon", type=horizon, default=None, help=f"override the horizon Np (1-{HORIZON_MAX} samples)"
        )
        p.add_argument(
            "--payload-scale",
            type=payload_scale,
            default=None,
            help="scale the plant's payload mass and inertia (the model keeps the nominal)",
        )
        p.add_argument("--no-bias", action="store_true", help="switch the bias correction off")
        p.add_argument(
            "--deadline",
            type=deadline_s,
            default=None,
            help="solver deadline in s, at most 1 (0: no check, so results do not depend on machine load)",
        )

    sim = sub.add_parser("simulate", help="run the MuJoCo plant offline (no DDS) and write its outputs")
    sim.add_argument("--controller", choices=CONTROLLERS, default="pnmpc")
    sim.add_argument(
        "--initial-velocity-seed", type=seed, default=None, help="start from a seeded random velocity instead of rest"
    )
    sim.add_argument(
        "--initial-offset",
        type=offset_m,
        nargs=3,
        metavar=("DX", "DY", "DZ"),
        default=None,
        help="move eq 23's centre by this (m, each within +-1): the end effector starts that much further off",
    )
    common(sim)
    sim.set_defaults(func=cmd_simulate)

    cmp_ = sub.add_parser("compare", help="run every controller on the same scenario; table and figures")
    cmp_.add_argument(
        "--variants",
        nargs="+",
        choices=[c for c in CONTROLLERS if c != "zero"],
        default=["pnmpc", "pnmpc1", "nmpc", "passivity"],
    )
    common(cmp_)
    cmp_.set_defaults(func=cmd_compare)

    camp = sub.add_parser(
        "campaign", help="Monte-Carlo robustness campaign on Dask: every controller on sampled faulty plants"
    )
    camp.add_argument("spec", help="campaign spec YAML (config/campaign.yaml is the shipped one)")
    camp.add_argument("--out", required=True, help="campaign folder: the table runs/, report.md; rerun to resume")
    camp.add_argument("--workers", type=workers_n, default=None, help="LocalCluster workers (default: one per core)")
    camp.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing Dask scheduler instead")
    camp.add_argument(
        "--runs", type=runs_n, default=None, help="sampled plants, instead of the spec's (more extends a campaign)"
    )
    camp.add_argument("--replay", default=None, metavar="RUN_ID", help="print the pnmpc simulate command of a row")
    camp.set_defaults(func=cmd_campaign)

    sub.add_parser("start", help="start the ROS 2 node suite (pnmpc start --help)", add_help=False)
    sub.add_parser("record", help="record a running suite to a rosbag2 MCAP bag (pnmpc record --help)", add_help=False)
    sub.add_parser("replay", help="publish a bag's messages again (pnmpc replay --help)", add_help=False)
    add_parsers(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # The ROS commands have their own parsers (and import rclpy; the offline ones do not).
    if argv[:1] == ["start"]:
        from .start import main as start_main

        return start_main(argv[1:])
    if argv[:1] == ["record"]:
        from .bag.recorder import main as record_main

        return record_main(argv[1:])
    if argv[:1] == ["replay"]:
        from .bag.player import main as replay_main

        return replay_main(argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (SuiteError, PnmpcError, PlantError) as exc:
        print(f"pnmpc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pnmpc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
