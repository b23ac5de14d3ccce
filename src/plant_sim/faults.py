"""Imperfections of the truth plant that the controller and the process model never see.

Three kinds, each a ``config/plant.yaml`` option and off by default:

- model error per body (:class:`BodyError`, ``perturbation.bodies``): the plant's mass, centre of
  mass and inertia differ from the description the controller's model is built from;
- actuator faults from a given time (:class:`ActuatorFault`, ``faults``): a joint's torque lost
  (the joint swings free), a joint locked (a brake holds its angle), a joint's torque scaled, a
  base axis lost, and torque saturation lower than the limits the controller believes;
- a command delay of whole control samples (``command_delay_samples``).

Sensor noise and bias are :class:`plant_sim.plant.NoiseSettings`. :class:`ActuatorFaults` is the
runtime part: given a command and the plant time it returns what the actuators apply.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from pnmpc_core.settings import DAY_S, SettingsValueError, check_each, check_range

from .errors import PlantError

#: The six base actuators, in tau's order: body-fixed force then torque at the centre of mass.
BASE_AXES = ("fx", "fy", "fz", "tx", "ty", "tz")
#: The largest centre-of-mass shift of a body, and the largest command delay.
COM_OFFSET_MAX_M = 1.0
DELAY_MAX_SAMPLES = 1000
#: joint_scaled: the torque a motor gives per unit commanded, at most this.
TORQUE_SCALE_MAX = 2.0

FaultKind = Literal["joint_free", "joint_locked", "joint_scaled", "base_axis_lost", "saturation"]


@dataclass(frozen=True)
class BodyError:
    """How one body of the plant differs from the description: its mass and its inertia about
    its centre of mass scaled (each factor in (0, 100]), its centre of mass shifted in the body's
    frame (each axis within +-1 m). Mass and inertia scale separately; both stay physical."""

    mass: float = 1.0
    inertia: float = 1.0
    com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("mass", "inertia"):
            check_range(name, getattr(self, name), 0.0, 100.0, lo_open=True, what="a scale factor")
        check_each("com_offset_m", self.com_offset_m, COM_OFFSET_MAX_M, unit="m")


@dataclass(frozen=True)
class ActuatorFault:
    """One actuator fault, active from ``from_s`` (in [0, 86400] s) on.

    - ``joint_free``: the joint ``target``'s motor gives no torque; the joint swings free.
    - ``joint_locked``: a brake holds the joint ``target`` at its angle at ``from_s`` (a stiff
      MuJoCo joint equality, time constant 5 ms); its motor gives no torque.
    - ``joint_scaled``: the joint ``target``'s motor gives ``scale`` (in [0, 2]) times its
      command, after the limits.
    - ``base_axis_lost``: the base actuator ``target`` (fx fy fz tx ty tz) gives nothing.
    - ``saturation``: the actuator ``target`` (a joint, a base axis, ``joints``, ``base`` or
      ``all``) saturates at ``scale`` (in (0, 1]) of the limit that the controller believes.

    A fault takes effect at the first command the plant receives at or after ``from_s``.
    """

    kind: FaultKind
    target: str
    from_s: float = 0.0
    scale: float = 1.0

    def __post_init__(self) -> None:
        check_range("from_s", self.from_s, 0.0, DAY_S, unit="s")
        if self.kind == "joint_scaled":
            check_range("scale", self.scale, 0.0, TORQUE_SCALE_MAX, what="a torque scale")
        elif self.kind == "saturation":
            check_range("scale", self.scale, 0.0, 1.0, lo_open=True, what="a saturation scale")
        elif self.scale != 1.0:
            raise SettingsValueError("scale", f"applies to joint_scaled and saturation only, not {self.kind}")


def check_delay(samples: int) -> None:
    check_range("command_delay_samples", samples, 0, DELAY_MAX_SAMPLES)


def fault_indices(
    faults: Sequence[ActuatorFault], joint_names: Sequence[str]
) -> list[tuple[ActuatorFault, np.ndarray]]:
    """Each fault with the indices in tau (base axes 0-5, joints from 6) it acts on.

    A target that names no actuator of its kind is a PlantError naming ``faults[i].target``.
    """
    joints = {name: 6 + k for k, name in enumerate(joint_names)}
    axes = {name: k for k, name in enumerate(BASE_AXES)}
    groups = {
        "all": np.arange(6 + len(joint_names)),
        "base": np.arange(6),
        "joints": np.arange(6, 6 + len(joint_names)),
    }
    out = []
    for i, f in enumerate(faults):
        if f.kind.startswith("joint_"):
            table, what = joints, "a joint"
        elif f.kind == "base_axis_lost":
            table, what = axes, f"a base axis ({' '.join(BASE_AXES)})"
        else:
            table, what = {**joints, **axes}, "a joint, a base axis, joints, base or all"
        if f.kind == "saturation" and f.target in groups:
            out.append((f, groups[f.target]))
            continue
        if f.target not in table:
            raise PlantError(f"faults[{i}].target: {f.kind} needs {what}, got {f.target!r}")
        out.append((f, np.array([table[f.target]])))
    locked = [f.target for f in faults if f.kind == "joint_locked"]
    if len(set(locked)) != len(locked):
        raise PlantError("faults: a joint is locked twice")
    return out


class ActuatorFaults:
    """The command path from what the controller sends to what the actuators apply.

    The command is delayed by ``delay`` calls of :meth:`apply` (one per control sample: the
    offline runner and the plant node each send one command per sample; before the first
    delayed command arrives the actuators apply zero), clamped at the limits (lowered by any
    active ``saturation``), then scaled or zeroed by the active joint and base faults.
    """

    def __init__(
        self, faults: Sequence[ActuatorFault], joint_names: Sequence[str], limits: np.ndarray, delay: int
    ) -> None:
        self.faults = fault_indices(faults, joint_names)
        self.limits = np.asarray(limits, dtype=float)
        self.delay = delay
        self._queue: deque[np.ndarray] = deque()
        self.reset()

    def reset(self) -> None:
        self._queue = deque(np.zeros_like(self.limits) for _ in range(self.delay))

    def active(self, t: float, half_step: float) -> list[tuple[ActuatorFault, np.ndarray]]:
        return [(f, idx) for f, idx in self.faults if t + half_step >= f.from_s]

    def apply(self, tau: np.ndarray, t: float, half_step: float) -> np.ndarray:
        """What the actuators apply at plant time t for the command tau (a new array)."""
        if self.delay:
            self._queue.append(tau.copy())
            tau = self._queue.popleft()
        active = self.active(t, half_step)
        limits = self.limits
        if any(f.kind == "saturation" for f, _ in active):
            limits = limits.copy()
            for f, idx in active:
                if f.kind == "saturation":
                    limits[idx] = np.minimum(limits[idx], f.scale * self.limits[idx])
        out = np.clip(tau, -limits, limits)
        for f, idx in active:
            if f.kind == "joint_scaled":
                out[idx] *= f.scale
            elif f.kind in ("joint_free", "joint_locked", "base_axis_lost"):
                out[idx] = 0.0
        return out


def is_nominal(b: BodyError) -> bool:
    return b.mass == 1.0 and b.inertia == 1.0 and all(x == 0.0 for x in b.com_offset_m)
