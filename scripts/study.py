#!/usr/bin/env python3
"""The studies of docs/results.md beyond the three-way comparison, as markdown tables.

Usage: python scripts/study.py [--duration 6] [--out docs/results/study.md]

1. Robustness: the plant's payload mass and inertia off by +20 % and -20 %, and the tracked
   arm's links 5-7 20 % heavier (the prototype's case), for PNMPC and for F_s alone, with the
   bias correction on and off.
2. NMPC against PNMPC across horizons and weights: does NMPC turn "catastrophic"?
3. The actuator limits at the first node of each block (the default) or at every node.

Every run is the paper's scenario on the MuJoCo plant with the default actuator limits; the
solver deadline is off, so that no figure but the solve times depends on the load of the
machine (and a fallback is a QP that was not solved, or whose answer failed the passivity check).

With --out, the tables go to that file and the runs' metrics (as in metrics.json, with what
each run was) to the same name with .json; :func:`render` turns that JSON back into exactly the
markdown, which is how the test of docs/results.md checks the tables it quotes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

#: The tables, in order; docs/results.md quotes each by its title.
TABLES = ("robustness", "sweep summary", "sweep", "limit nodes")

CONTROLLER_NAMES = {"pnmpc": "PNMPC", "pnmpc1": "PNMPC1", "nmpc": "NMPC", "passivity": "F_s"}


def mm(x: float | None) -> str:
    return "n/a" if x is None else f"{1e3 * x:.3g}"


def sec(x: float | None) -> str:
    return "never" if x is None else f"{x:.3f}"


def _rms_settling(m: dict[str, Any]) -> str:
    rms, settle = m["rms_position_error_m"], m["settling_time_s"]
    s = ("n/a" if rms is None else f"{mm(rms)} mm") + ", " + ("never" if settle is None else f"{sec(settle)} s")
    n = m["fallback_samples"]
    if n:
        s += f" ({n} fallback{'s' if n > 1 else ''})"
    return s


def _binds(m: dict[str, Any]) -> str:
    if m.get("passivity_imposed_samples", 1) == 0:
        return "-"
    b = m.get("passivity_binding_samples")
    return "n/a" if b is None else str(b)


def _setting(r: dict[str, Any]) -> str:
    return f"| {r['horizon']} ({r['blocking']}) | {r['velocity_weight']:g} | {r['input_weight']:g} "


def render(data: dict[str, Any]) -> dict[str, str]:
    """Each table of study.md, by title (:data:`TABLES`), from the JSON this script writes."""
    tables: dict[str, str] = {}
    # 1. Robustness, one row per perturbation.
    rows = data["robustness"]
    cols = [(c, b) for c in ("pnmpc", "passivity") for b in (True, False)]
    lines = [
        "| plant perturbation | "
        + " | ".join(f"{CONTROLLER_NAMES[c]}, bias {'on' if b else 'off'}" for c, b in cols)
        + " |",
        "|" + "---|" * (1 + len(cols)),
    ]
    for label in dict.fromkeys(r["perturbation"] for r in rows):
        by = {(r["controller"], r["bias"]): r["metrics"] for r in rows if r["perturbation"] == label}
        lines.append(f"| {label} | " + " | ".join(_rms_settling(by[c]) for c in cols) + " |")
    tables["robustness"] = "\n".join(lines) + "\n"
    # 2. The sweep, one row per setting: RMS and settling of each variant.
    rows = data["sweep"]
    ctls = list(dict.fromkeys(r["controller"] for r in rows))
    head = "| Np (blocking) | velocity weight | input weight | " + " | ".join(CONTROLLER_NAMES[c] for c in ctls)
    lines = [head + " |", "|" + "---|" * (3 + len(ctls))]
    settings = list(
        dict.fromkeys((r["horizon"], str(r["blocking"]), r["velocity_weight"], r["input_weight"]) for r in rows)
    )
    for key in settings:
        by = {
            r["controller"]: r
            for r in rows
            if (r["horizon"], str(r["blocking"]), r["velocity_weight"], r["input_weight"]) == key
        }
        lines.append(_setting(by[ctls[0]]) + "| " + " | ".join(_rms_settling(by[c]["metrics"]) for c in ctls) + " |")
    tables["sweep summary"] = "\n".join(lines) + "\n"
    # 3. The sweep, one row per run, with every figure.
    lines = [
        (
            "| Np (blocking) | velocity weight | input weight | controller | RMS error (mm) | max error (mm) "
            "| settling to 1 mm (s) | passivity binds (samples) | fallbacks | peak joint rate (rad/s) "
            "| peak contact force (N) |"
        ),
        "|" + "---|" * 11,
    ]
    for r in rows:
        m = r["metrics"]
        lines.append(
            _setting(r) + f"| {r['controller']} | {mm(m['rms_position_error_m'])} "
            f"| {mm(m['max_position_error_m'])} | {sec(m['settling_time_s'])} | {_binds(m)} "
            f"| {m['fallback_samples']} | {m['peak_joint_rate_rad_s']:.1f} "
            f"| {m['peak_contact_force_n']:.0f} |"
        )
    tables["sweep"] = "\n".join(lines) + "\n"
    # 4. Where the actuator limits are imposed.
    lines = [
        (
            "| limit nodes | velocity weight | controller | RMS error (mm) | settling to 1 mm (s) "
            "| solve median / p99 (ms) | fallbacks |"
        ),
        "|" + "---|" * 7,
    ]
    for r in data["limit_nodes"]:
        m = r["metrics"]
        st = m["solve_time_ms"]
        lines.append(
            f"| {r['limit_nodes']} | {r['velocity_weight']:g} | {r['controller']} "
            f"| {mm(m['rms_position_error_m'])} | {sec(m['settling_time_s'])} "
            f"| {st['median']:.3f} / {st['p99']:.3f} | {m['fallback_samples']} |"
        )
    tables["limit nodes"] = "\n".join(lines) + "\n"
    return tables


TITLES = {
    "robustness": "Robustness: plant differs from the model (RMS error over t >= 2 s, settling to 1 mm)",
    "sweep summary": "PNMPC, PNMPC1 and NMPC across horizons and weights, nominal plant (RMS error, settling)",
    "sweep": "The same runs, every figure",
    "limit nodes": "Actuator limits at the first node of each block, or at every node",
}


def markdown(data: dict[str, Any]) -> str:
    """study.md: every table of :func:`render` under its title."""
    tables = render(data)
    head = f"Runs of {data['duration_s']:g} s, solver deadline off; RMS and settling as in `metrics.json`.\n"
    return "\n".join([head, *(f"### {TITLES[key]}\n\n{tables[key]}" for key in TABLES)])


def main() -> int:
    from plant_sim.plant import PerturbationSettings, PlantSettings
    from plant_sim.scenario.closed_loop import run_scenario
    from pnmpc_core.controller import even_blocking, load_controller_settings
    from pnmpc_core.description import default_config_dir
    from pnmpc_core.model import RobotModel

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--out", type=Path, default=None, help="also write the tables to this file (and .json)")
    args = ap.parse_args()
    cfg = default_config_dir()
    model = RobotModel.from_yaml(cfg / "robot.yaml")
    base = dataclasses.replace(load_controller_settings(cfg / "controller.yaml"), deadline_s=0.0)
    data: dict[str, Any] = {"duration_s": args.duration, "robustness": [], "sweep": [], "limit_nodes": []}

    def run(plant: PlantSettings, s: Any, ctl: str) -> dict[str, Any]:
        m = run_scenario(model, plant, s, controller=ctl, duration_s=args.duration).metrics
        print(f"  {ctl}: RMS {mm(m['rms_position_error_m'])} mm, settling {sec(m['settling_time_s'])}", flush=True)
        return m

    cases = {
        "none": PerturbationSettings(),
        "payload mass and inertia +20 %": PerturbationSettings(payload_mass=1.2, payload_inertia=1.2),
        "payload mass and inertia -20 %": PerturbationSettings(payload_mass=0.8, payload_inertia=0.8),
        "left links 5-7 +20 %": PerturbationSettings(link_mass={f"left_link_{k}": 1.2 for k in (5, 6, 7)}),
    }
    for label, pert in cases.items():
        print(f"robustness: {label}", flush=True)
        plant = PlantSettings(perturbation=pert)
        for ctl in ("pnmpc", "passivity"):
            for bias in (True, False):
                s = dataclasses.replace(base, bias=dataclasses.replace(base.bias, enabled=bias))
                data["robustness"].append(
                    {"perturbation": label, "controller": ctl, "bias": bias, "metrics": run(plant, s, ctl)}
                )
    w0 = base.weights
    grid = [(Np, w0.velocity, w0.input) for Np in (5, 10, 20, 40)]
    grid += [(10, w0.velocity, w_in) for w_in in (1e-7, 1e-2)]
    grid += [(10, 20.0, w0.input)]
    grid += [(Np, 1.0, w0.input) for Np in (5, 10, 20, 40)]
    for Np, w_v, w_in in grid:
        print(f"sweep: Np {Np}, velocity weight {w_v:g}, input weight {w_in:g}", flush=True)
        s = dataclasses.replace(
            base, horizon=Np, blocking=even_blocking(Np), weights=dataclasses.replace(w0, input=w_in, velocity=w_v)
        )
        for ctl in ("pnmpc", "pnmpc1", "nmpc"):
            m = run(PlantSettings(), s, ctl)
            data["sweep"].append(
                {
                    "horizon": Np,
                    "blocking": list(s.blocking),
                    "velocity_weight": w_v,
                    "input_weight": w_in,
                    "controller": ctl,
                    "metrics": m,
                }
            )
    for w_v in (w0.velocity, 1.0):
        for nodes in ("block_starts", "all"):
            print(f"limit nodes: {nodes}, velocity weight {w_v:g}", flush=True)
            s = dataclasses.replace(base, limit_nodes=nodes, weights=dataclasses.replace(w0, velocity=w_v))
            data["limit_nodes"].append(
                {
                    "limit_nodes": nodes,
                    "velocity_weight": w_v,
                    "controller": "pnmpc",
                    "metrics": run(PlantSettings(), s, "pnmpc"),
                }
            )
    text = markdown(data)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        args.out.with_suffix(".json").write_text(json.dumps(data, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
