"""The campaign spec (``config/campaign.yaml``): what is sampled, how, and what counts as success.

Loaded strictly like every config (:func:`pnmpc_core.settings.load_settings`): an unknown key, a
wrong type or a value out of range is refused with the file and the dotted key.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy.special import ndtri

from pnmpc_core.description import default_config_dir, load_robot_description
from pnmpc_core.errors import PnmpcError
from pnmpc_core.settings import DAY_S, SettingsValueError, check_range, load_settings

from ..faults import BASE_AXES, DELAY_MAX_SAMPLES, FaultKind
from ..scenario.closed_loop import CONTROLLERS

RUNS_MAX = 1_000_000
ConfigKind = Literal["robot", "plant", "controller"]
CONFIG_KINDS: tuple[ConfigKind, ...] = ("robot", "plant", "controller")


@dataclass(frozen=True)
class Dist:
    """One sampled number: ``fixed`` (``value``), ``uniform`` on [``low``, ``high``], or
    ``normal`` (``mean``, ``sigma``). Every draw takes exactly one uniform number from the
    plant's stream (a normal one by its inverse CDF), so changing one distribution leaves the
    draws of every other parameter as they were."""

    kind: Literal["fixed", "uniform", "normal"] = "fixed"
    value: float = 0.0
    low: float = 0.0
    high: float = 0.0
    mean: float = 0.0
    sigma: float = 0.0

    def __post_init__(self) -> None:
        if self.kind == "uniform" and not self.low <= self.high:
            raise SettingsValueError("high", f"must be >= low ({self.low}), got {self.high}")
        check_range("sigma", self.sigma, 0.0, 1e6)

    def draw(self, rng: np.random.Generator) -> float:
        u = float(rng.random())
        if self.kind == "uniform":
            return self.low + (self.high - self.low) * u
        if self.kind == "normal":
            return self.mean + self.sigma * float(ndtri(min(max(u, 1e-16), 1 - 1e-16)))
        return self.value


#: The values a sampled parameter may take; a normal draw beyond them is clipped to them.
DOMAINS: dict[str, tuple[float, float]] = {
    "mass": (0.01, 100.0),
    "inertia": (0.01, 100.0),
    "com_offset_m": (-1.0, 1.0),
    "star_tracker_rad": (0.0, 0.1),
    "gyro_noise_rad_s": (0.0, 1.0),
    "gyro_bias_rad_s": (-1.0, 1.0),
    "gyro_bias_drift_rad_s_sqrt_s": (0.0, 1.0),
    "encoder_noise_rad": (0.0, 0.1),
    "encoder_resolution_rad": (0.0, 0.1),
    "joint_rate_noise_rad_s": (0.0, 10.0),
    "from_s": (0.0, DAY_S),
    "torque_scale": (0.0, 2.0),
    "saturation_scale": (0.01, 1.0),
    "offset_m": (-1.0, 1.0),
}


def clipped(name: str, x: float) -> float:
    lo, hi = DOMAINS[name]
    return min(max(x, lo), hi)


def _check_dist(key: str, d: Dist) -> None:
    """A distribution of the parameter ``key``: its fixed value, its uniform bounds or its normal
    mean must lie in the parameter's domain (:data:`DOMAINS`)."""
    lo, hi = DOMAINS[key]
    fields = {"fixed": ("value",), "uniform": ("low", "high"), "normal": ("mean",)}[d.kind]
    for name in fields:
        x = getattr(d, name)
        if not lo <= x <= hi:
            raise SettingsValueError(f"{key}.{name}", f"must be in [{lo:g}, {hi:g}], got {x:g}")


@dataclass(frozen=True)
class ConfigFiles:
    """The base configs every run starts from (default: the shipped ones). Relative paths are
    relative to the spec file."""

    robot: str = ""
    plant: str = ""
    controller: str = ""


@dataclass(frozen=True)
class SuccessCriteria:
    """A run succeeds when it has settled to ``settled_m`` (its error stays below from some time
    on), its RMS error over t >= ``steady_from_s`` is below ``rms_below_m``, it did not diverge,
    its state stayed finite, no joint left its position limit and no joint rate exceeded
    ``max_joint_rate_rad_s``."""

    settled_m: float = 1e-3
    rms_below_m: float = 5e-4
    steady_from_s: float = 2.0
    max_joint_rate_rad_s: float = 20.0

    def __post_init__(self) -> None:
        check_range("settled_m", self.settled_m, 0.0, 10.0, lo_open=True, unit="m")
        check_range("rms_below_m", self.rms_below_m, 0.0, 10.0, lo_open=True, unit="m")
        check_range("steady_from_s", self.steady_from_s, 0.0, DAY_S, unit="s")
        check_range("max_joint_rate_rad_s", self.max_joint_rate_rad_s, 0.0, 1e4, lo_open=True, unit="rad/s")


@dataclass(frozen=True)
class ModelErrorSpec:
    """Every body with mass, drawn independently: factors on its mass and on its inertia, and
    its centre of mass shifted on each axis of its frame."""

    mass: Dist = Dist(value=1.0)
    inertia: Dist = Dist(value=1.0)
    com_offset_m: Dist = Dist()

    def __post_init__(self) -> None:
        for name in ("mass", "inertia", "com_offset_m"):
            _check_dist(name, getattr(self, name))


@dataclass(frozen=True)
class SensorSpec:
    """Standard deviations and biases of the sensors (config/plant.yaml ``noise``); a normal draw
    below zero for a standard deviation counts as zero. ``gyro_bias_rad_s`` is drawn for each
    axis."""

    star_tracker_rad: Dist = Dist()
    gyro_noise_rad_s: Dist = Dist()
    gyro_bias_rad_s: Dist = Dist()
    gyro_bias_drift_rad_s_sqrt_s: Dist = Dist()
    encoder_noise_rad: Dist = Dist()
    encoder_resolution_rad: Dist = Dist()
    joint_rate_noise_rad_s: Dist = Dist()

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            _check_dist(f.name, getattr(self, f.name))


@dataclass(frozen=True)
class FaultSpec:
    """At most one actuator fault per plant, with ``probability``: its kind drawn from ``kinds``,
    its joint from ``joints`` (empty: every joint), its base axis from fx..tz, its start from
    ``from_s``; a joint_scaled motor gives ``torque_scale`` of its command, a saturation fault
    lowers every actuator's limit to ``saturation_scale`` of it."""

    probability: float = 0.0
    kinds: tuple[FaultKind, ...] = ("joint_free", "joint_locked", "joint_scaled", "base_axis_lost", "saturation")
    joints: tuple[str, ...] = ()
    from_s: Dist = Dist(value=1.0)
    torque_scale: Dist = Dist(value=0.5)
    saturation_scale: Dist = Dist(value=0.8)

    def __post_init__(self) -> None:
        check_range("probability", self.probability, 0.0, 1.0)
        if not self.kinds:
            raise SettingsValueError("kinds", "must name at least one fault kind")
        for name in ("from_s", "torque_scale", "saturation_scale"):
            _check_dist(name, getattr(self, name))


@dataclass(frozen=True)
class InitialSpec:
    """How each run starts: from rest, or (``random_velocity``) from a velocity drawn with a seed
    of its own (``pnmpc simulate --initial-velocity-seed``); the reference's centre moved by
    ``offset_m`` on each axis (``--initial-offset``), so the end effector starts that much
    further off than the paper's 0.2 m."""

    random_velocity: bool = False
    offset_m: Dist = Dist()

    def __post_init__(self) -> None:
        _check_dist("offset_m", self.offset_m)


@dataclass(frozen=True)
class CampaignSpec:
    """``pnmpc campaign SPEC.yaml``: ``runs`` sampled plants (1..1e6), each run by every one of
    ``controllers`` for ``duration_s`` simulated seconds; plant i's draws come from the stream
    (``seed``, i) alone. ``deadline_s`` is the controller's solver deadline (0, the default:
    no check, so that a run does not depend on the machine's load)."""

    runs: int
    controllers: tuple[str, ...] = ("pnmpc", "pnmpc1", "nmpc", "passivity")
    duration_s: float = 4.0
    seed: int = 0
    deadline_s: float = 0.0
    configs: ConfigFiles = ConfigFiles()
    success: SuccessCriteria = SuccessCriteria()
    model_error: ModelErrorSpec = ModelErrorSpec()
    sensors: SensorSpec = SensorSpec()
    faults: FaultSpec = FaultSpec()
    command_delay_samples: tuple[int, ...] = (0,)
    initial: InitialSpec = InitialSpec()
    source: str = field(default="", init=False, compare=False, repr=False)  # the file it came from; not a key

    def __post_init__(self) -> None:
        check_range("runs", self.runs, 1, RUNS_MAX)
        check_range("duration_s", self.duration_s, 0.0, DAY_S, lo_open=True, unit="s")
        check_range("seed", self.seed, 0, 2**63 - 1)
        check_range("deadline_s", self.deadline_s, 0.0, 1.0, unit="s")
        if not self.controllers:
            raise SettingsValueError("controllers", "must name at least one controller")
        for i, c in enumerate(self.controllers):
            if c not in CONTROLLERS:
                raise SettingsValueError(f"controllers[{i}]", f"must be one of {list(CONTROLLERS)}, got {c!r}")
        if len(set(self.controllers)) != len(self.controllers):
            raise SettingsValueError("controllers", "names a controller twice")
        if not self.command_delay_samples:
            raise SettingsValueError("command_delay_samples", "must list at least one delay")
        for i, d in enumerate(self.command_delay_samples):
            check_range(f"command_delay_samples[{i}]", d, 0, DELAY_MAX_SAMPLES)
        if self.success.steady_from_s >= self.duration_s:
            raise SettingsValueError(
                "success.steady_from_s",
                f"must be below duration_s ({self.duration_s:g} s), got {self.success.steady_from_s:g}",
            )

    def config_path(self, which: ConfigKind) -> Path:
        """A base config, absolute: the spec's (relative to its file) or the shipped one."""
        given = getattr(self.configs, which)
        if not given:
            return (default_config_dir() / f"{which}.yaml").resolve()
        p = Path(given)
        if not p.is_absolute() and self.source:
            p = Path(self.source).resolve().parent / p
        return p.resolve()

    def canonical(self) -> dict[str, Any]:
        """The spec as plain data, what a campaign's folder records: a base config the spec names
        by its resolved path, a shipped one as "" (so that the folder does not depend on where
        the package lives)."""
        d = dataclasses.asdict(self)
        d.pop("source")
        d["configs"] = {k: str(self.config_path(k)) if getattr(self.configs, k) else "" for k in CONFIG_KINDS}
        return d

    def digest(self) -> str:
        """What the runs depend on: everything but ``runs`` (plant i's draws do not depend on how
        many there are, so a campaign can be extended in its folder with more runs)."""
        d = self.canonical()
        d.pop("runs")
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def load_spec(path: str | Path, *, runs: int | None = None) -> CampaignSpec:
    """The spec at ``path``, validated; its base configs must exist and its joints be known.
    ``runs`` overrides the spec's (``pnmpc campaign --runs``)."""
    spec = load_settings(CampaignSpec, path)
    if runs is not None:
        spec = dataclasses.replace(spec, runs=runs)
    object.__setattr__(spec, "source", str(path))  # frozen; set once, before anyone reads it
    for which in CONFIG_KINDS:
        p = spec.config_path(which)
        if not p.is_file():
            raise PnmpcError(f"{path}: configs.{which}: no such file {p}")
    joints = load_robot_description(spec.config_path("robot")).joint_names()
    for i, j in enumerate(spec.faults.joints):
        if j not in joints:
            raise PnmpcError(f"{path}: faults.joints[{i}]: no joint named {j!r} in {spec.config_path('robot')}")
    return spec


__all__ = ["BASE_AXES", "CONFIG_KINDS", "CampaignSpec", "Dist", "load_spec"]
