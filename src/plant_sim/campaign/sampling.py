"""From a spec to rows, and from a row back to the settings of its run.

A row holds every sampled number of its run (and the base configs' paths), so a run is
reproducible from its row alone: :func:`plant_settings` and :func:`controller_settings` rebuild
what the run used, :func:`replay` writes the plant config and prints the ``pnmpc simulate``
command that replays it.
"""

from __future__ import annotations

import dataclasses
import os
import shlex
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from pnmpc_core.controller import ControllerSettings, load_controller_settings
from pnmpc_core.description import RobotDescription, default_config_dir, load_robot_description
from pnmpc_core.errors import PnmpcError

from ..faults import BASE_AXES, ActuatorFault, BodyError, is_nominal
from ..plant import ContactSettings, PlantSettings, build_spec, load_plant_settings
from .spec import CONFIG_KINDS, CampaignSpec, clipped

#: The sampled numbers of every plant, besides the bodies' (``mass.<body>`` and so on).
SENSOR_COLUMNS = (
    "star_tracker_rad",
    "gyro_noise_rad_s",
    "gyro_bias_x_rad_s",
    "gyro_bias_y_rad_s",
    "gyro_bias_z_rad_s",
    "gyro_bias_drift_rad_s_sqrt_s",
    "encoder_noise_rad",
    "encoder_resolution_rad",
    "joint_rate_noise_rad_s",
)
BODY_FIELDS = ("mass", "inertia", "com_x_m", "com_y_m", "com_z_m")
OFFSET_COLUMNS = ("offset_x_m", "offset_y_m", "offset_z_m")


def massive_bodies(description: RobotDescription) -> list[str]:
    """The bodies with mass, as the plant names them: those a model error can touch."""
    spec = build_spec(description, PlantSettings(contact=ContactSettings(enabled=False)), description.joint_names())
    return [b.name for b in spec.bodies if b.name != "world" and b.explicitinertial and b.mass > 0]


def parameter_columns(bodies: Sequence[str]) -> list[str]:
    """Every sampled number of a row, in a fixed order (the rank correlations are taken of these)."""
    return [
        *OFFSET_COLUMNS,
        *SENSOR_COLUMNS,
        "command_delay_samples",
        "fault_from_s",
        "fault_scale",
        *(f"{f}.{b}" for b in bodies for f in BODY_FIELDS),
    ]


def plant_draws(spec: CampaignSpec, index: int, bodies: Sequence[str], joints: Sequence[str]) -> dict[str, Any]:
    """The sampled numbers of plant ``index``, from the stream (spec.seed, index) alone.

    The draws are taken in a fixed order and each takes the same count whatever it yields (a
    fault's fields are drawn whether or not the plant has one), so plant i's numbers do not
    depend on any other plant's.
    """
    rng = np.random.default_rng([spec.seed, index])
    row: dict[str, Any] = {"plant": index}
    row["noise_seed"] = int(rng.integers(0, 2**62))
    velocity_seed = int(rng.integers(0, 2**31))
    row["initial_velocity_seed"] = velocity_seed if spec.initial.random_velocity else None
    for col in OFFSET_COLUMNS:
        row[col] = clipped("offset_m", spec.initial.offset_m.draw(rng))
    s = spec.sensors

    def sensor(name: str) -> float:
        return clipped(name, getattr(s, name).draw(rng))

    row["star_tracker_rad"] = sensor("star_tracker_rad")
    row["gyro_noise_rad_s"] = sensor("gyro_noise_rad_s")
    for axis in "xyz":
        row[f"gyro_bias_{axis}_rad_s"] = sensor("gyro_bias_rad_s")
    row["gyro_bias_drift_rad_s_sqrt_s"] = sensor("gyro_bias_drift_rad_s_sqrt_s")
    row["encoder_noise_rad"] = sensor("encoder_noise_rad")
    row["encoder_resolution_rad"] = sensor("encoder_resolution_rad")
    row["joint_rate_noise_rad_s"] = sensor("joint_rate_noise_rad_s")
    delays = spec.command_delay_samples
    row["command_delay_samples"] = int(delays[int(rng.integers(0, len(delays)))])
    f = spec.faults
    has_fault = float(rng.random()) < f.probability
    kind = f.kinds[int(rng.integers(0, len(f.kinds)))]
    pool = list(f.joints) or list(joints)
    joint = pool[int(rng.integers(0, len(pool)))]
    axis_name = BASE_AXES[int(rng.integers(0, len(BASE_AXES)))]
    from_s = clipped("from_s", f.from_s.draw(rng))
    torque_scale = clipped("torque_scale", f.torque_scale.draw(rng))
    saturation_scale = clipped("saturation_scale", f.saturation_scale.draw(rng))
    if has_fault:
        row["fault_kind"] = kind
        row["fault_target"] = {"base_axis_lost": axis_name, "saturation": "all"}.get(kind, joint)
        row["fault_from_s"] = from_s
        row["fault_scale"] = {"joint_scaled": torque_scale, "saturation": saturation_scale}.get(kind, 1.0)
    else:
        row["fault_kind"], row["fault_target"], row["fault_from_s"], row["fault_scale"] = "", "", None, None
    m = spec.model_error
    for b in bodies:
        row[f"mass.{b}"] = clipped("mass", m.mass.draw(rng))
        row[f"inertia.{b}"] = clipped("inertia", m.inertia.draw(rng))
        for axis in "xyz":
            row[f"com_{axis}_m.{b}"] = clipped("com_offset_m", m.com_offset_m.draw(rng))
    return row


def run_id(plant: int, controller: str) -> str:
    return f"p{plant:06d}-{controller}"


def campaign_rows(spec: CampaignSpec) -> list[dict[str, Any]]:
    """Every run of the campaign (plant-major: each plant by every controller), unrun."""
    description = load_robot_description(spec.config_path("robot"))
    bodies = massive_bodies(description)
    joints = description.joint_names()
    common = {
        "duration_s": spec.duration_s,
        "deadline_s": spec.deadline_s,
        # "" for a shipped config, so that a table does not depend on where the package lives
        **{f"{k}_config": str(spec.config_path(k)) if getattr(spec.configs, k) else "" for k in CONFIG_KINDS},
    }
    rows: list[dict[str, Any]] = []
    for i in range(spec.runs):
        draws = plant_draws(spec, i, bodies, joints)
        rows.extend({"run_id": run_id(i, c), "controller": c, **common, **draws} for c in spec.controllers)
    return rows


def row_config(row: dict[str, Any], which: str) -> Path:
    """A base config a row names: its path, or the shipped one for ""."""
    given = row[f"{which}_config"]
    return Path(given) if given else default_config_dir() / f"{which}.yaml"


def _bodies_of(row: dict[str, Any]) -> list[str]:
    return [k.split(".", 1)[1] for k in row if k.startswith("mass.")]


def plant_settings(row: dict[str, Any], base: PlantSettings | None = None) -> PlantSettings:
    """The plant a row's run used: its base plant config with the row's draws on top."""
    if base is None:
        base = load_plant_settings(row_config(row, "plant"))
    noise = dataclasses.replace(
        base.noise,
        seed=int(row["noise_seed"]),
        base_attitude_rad=row["star_tracker_rad"],
        base_angular_velocity_rad_s=row["gyro_noise_rad_s"],
        gyro_bias_rad_s=(row["gyro_bias_x_rad_s"], row["gyro_bias_y_rad_s"], row["gyro_bias_z_rad_s"]),
        gyro_bias_drift_rad_s_sqrt_s=row["gyro_bias_drift_rad_s_sqrt_s"],
        joint_position_rad=row["encoder_noise_rad"],
        encoder_resolution_rad=row["encoder_resolution_rad"],
        joint_velocity_rad_s=row["joint_rate_noise_rad_s"],
    )
    bodies = dict(base.perturbation.bodies)
    for b in _bodies_of(row):
        err = BodyError(
            mass=row[f"mass.{b}"],
            inertia=row[f"inertia.{b}"],
            com_offset_m=(row[f"com_x_m.{b}"], row[f"com_y_m.{b}"], row[f"com_z_m.{b}"]),
        )
        if not is_nominal(err):
            if b in bodies:
                raise PnmpcError(f"{row_config(row, 'plant')}: perturbation.bodies.{b}: also sampled by the campaign")
            bodies[b] = err
    faults = base.faults
    if row["fault_kind"]:
        faults = (
            *faults,
            ActuatorFault(row["fault_kind"], row["fault_target"], row["fault_from_s"], row["fault_scale"]),
        )
    return dataclasses.replace(
        base,
        noise=noise,
        perturbation=dataclasses.replace(base.perturbation, bodies=bodies),
        faults=faults,
        command_delay_samples=int(row["command_delay_samples"]) + base.command_delay_samples,
    )


def with_initial_offset(ctl: ControllerSettings, offset: Sequence[float], source: str = "") -> ControllerSettings:
    """The controller settings with eq 23's centre moved by ``offset`` (m): the end effector
    starts that much further from its reference (``pnmpc simulate --initial-offset``)."""
    if not any(offset):
        return ctl
    ref = ctl.reference
    if ref.kind != "eq23":
        raise PnmpcError(
            f"{source}: reference.kind: an initial offset moves eq 23's centre, but the reference is {ref.kind}"
        )
    p = ref.eq23
    eq23 = dataclasses.replace(p, x0=p.x0 + offset[0], y0=p.y0 + offset[1], z0=p.z0 + offset[2])
    return dataclasses.replace(ctl, reference=dataclasses.replace(ref, eq23=eq23))


def controller_settings(row: dict[str, Any]) -> ControllerSettings:
    """The controller a row's run used: its base config, the row's deadline and initial offset."""
    ctl = load_controller_settings(row_config(row, "controller"))
    ctl = dataclasses.replace(ctl, deadline_s=row["deadline_s"])
    return with_initial_offset(ctl, [row[c] for c in OFFSET_COLUMNS], str(row_config(row, "controller")))


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def plant_yaml(settings: PlantSettings) -> str:
    """A complete config/plant.yaml for these settings (floats written to round-trip exactly)."""
    return "# written by pnmpc campaign: the plant of one run\n" + yaml.safe_dump(
        _plain(dataclasses.asdict(settings)), sort_keys=False
    )


def _shown(path: str | Path) -> str:
    """A path as a command shows it: relative to the working directory when it lies below it."""
    rel = os.path.relpath(path)
    return rel if not rel.startswith("..") else str(path)


def replay(row: dict[str, Any], folder: Path) -> str:
    """Write ``folder/<plant>.plant.yaml`` for the row and return the ``pnmpc simulate`` command
    that replays its run (into ``folder/<run_id>``)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"p{int(row['plant']):06d}.plant.yaml"
    path.write_text(plant_yaml(plant_settings(row)))
    args = [
        "pnmpc",
        "simulate",
        "--controller",
        row["controller"],
        "--duration",
        repr(float(row["duration_s"])),
        "--deadline",
        repr(float(row["deadline_s"])),
    ]
    for which, option in (("robot", "--config"), ("controller", "--controller-config")):
        if row[f"{which}_config"]:
            args += [option, _shown(row[f"{which}_config"])]
    args += ["--plant-config", _shown(path)]
    if row.get("initial_velocity_seed") is not None:
        args += ["--initial-velocity-seed", str(int(row["initial_velocity_seed"]))]
    offset = [float(row[c]) for c in OFFSET_COLUMNS]
    if any(offset):
        args += ["--initial-offset", *(repr(x) for x in offset)]
    args += ["--out", _shown(folder / row["run_id"]), "--overwrite"]
    return shlex.join(args)
