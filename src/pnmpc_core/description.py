"""The robot description: the paper's Tables 1-2, the arm geometry and the actuator limits.

One YAML file (``config/robot.yaml``) holds all of it; :func:`load_robot_description`
validates it and :mod:`pnmpc_core.urdf` turns it into the one URDF that Pinocchio,
MuJoCo and ``/robot_description`` all use. Nothing here assumes two arms or seven
joints: the arms are a list, each with its own joints, mount and end-effector offset.

Every number has physically sane bounds (each dataclass states its own), so a typo such
as a mass of 1e30 kg is refused with the file and key rather than simulated:

- masses in (0, 1e4] kg; prism sides in (0, 100] m; inertia entries within +-1e9 g m^2;
- lengths (offsets, centres of mass, placements) within +-100 m; angles (roll-pitch-yaw,
  Euler 1-3-2) within +-4 pi rad; joint axes' components within +-1e3 (and not all zero);
- force and torque limits in (0, 1e5] N or N m; joint position limits in (0, 4 pi] rad;
- 1-16 arms, each of 1-32 joints.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .settings import SettingsValueError, check_each, check_range, load_settings

Vec3 = tuple[float, float, float]

#: The paper's Table 2 gives inertias in g m^2; the model works in kg m^2.
G_M2 = 1e-3

_NAME = re.compile(r"^[a-z][a-z0-9_]*$")

MASS_MAX_KG = 1e4
SIDE_MAX_M = 100.0
INERTIA_MAX_G_M2 = 1e9
LENGTH_MAX_M = 100.0
ANGLE_MAX_RAD = 4.0 * math.pi
AXIS_MAX = 1e3
FORCE_MAX_N = 1e5
TORQUE_MAX_NM = 1e5
POSITION_LIMIT_MAX_RAD = 4.0 * math.pi
ARMS_MAX = 16
JOINTS_MAX = 32


def _check_positive(key: str, values: tuple[float, ...], hi: float, unit: str) -> None:
    for i, x in enumerate(values):
        check_range(f"{key}[{i}]" if len(values) > 1 else key, x, 0.0, hi, lo_open=True, unit=unit)


@dataclass(frozen=True)
class Body:
    """One rigid body: a uniform prism in the paper (Table 1), with Table 2's inertia.

    Mass in (0, 1e4] kg, sides in (0, 100] m, inertia entries within +-1e9 g m^2 (and positive
    definite, meeting the triangle inequality), centre of mass within +-100 m.
    """

    mass_kg: float
    box_m: Vec3
    inertia_g_m2: tuple[float, ...]
    com_m: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        _check_positive("mass_kg", (self.mass_kg,), MASS_MAX_KG, "kg")
        _check_positive("box_m", self.box_m, SIDE_MAX_M, "m")
        check_each("com_m", self.com_m, LENGTH_MAX_M, unit="m")
        if len(self.inertia_g_m2) not in (3, 6):
            raise SettingsValueError(
                "inertia_g_m2",
                f"expected 3 values [Ixx, Iyy, Izz] or 6 [Ixx, Iyy, Izz, Ixy, Ixz, Iyz], got {len(self.inertia_g_m2)}",
            )
        check_each("inertia_g_m2", self.inertia_g_m2, INERTIA_MAX_G_M2, unit="g m^2")
        eig = np.linalg.eigvalsh(self.inertia_kg_m2)
        if eig[0] <= 0.0:
            raise SettingsValueError(
                "inertia_g_m2", f"not positive definite (principal moments {np.round(eig / G_M2, 6).tolist()} g m^2)"
            )
        a, b, c = eig
        tol = 1e-12 * c
        if a + b < c - tol:
            raise SettingsValueError(
                "inertia_g_m2",
                "fails the triangle inequality I1 + I2 >= I3 "
                f"(principal moments {np.round(eig / G_M2, 6).tolist()} g m^2): no rigid body has it",
            )

    @property
    def inertia_kg_m2(self) -> np.ndarray:
        """The 3x3 rotational inertia about the centre of mass, in kg m^2."""
        i = [x * G_M2 for x in self.inertia_g_m2]
        if len(i) == 3:
            return np.diag(i)
        ixx, iyy, izz, ixy, ixz, iyz = i
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


@dataclass(frozen=True)
class Joint:
    """A revolute joint and the link it carries.

    Origin within +-100 m; axis components within +-1e3, not all zero; torque limit in
    (0, 1e5] N m; position limit in (0, 4 pi] rad.
    """

    origin_m: Vec3
    axis: Vec3
    link: Body
    torque_limit_nm: float = 50.0
    position_limit_rad: float = 2.0 * math.pi

    def __post_init__(self) -> None:
        check_each("origin_m", self.origin_m, LENGTH_MAX_M, unit="m")
        check_each("axis", self.axis, AXIS_MAX)
        if math.hypot(*self.axis) < 1e-9:
            raise SettingsValueError("axis", "must be a non-zero vector")
        _check_positive("torque_limit_nm", (self.torque_limit_nm,), TORQUE_MAX_NM, "N m")
        _check_positive("position_limit_rad", (self.position_limit_rad,), POSITION_LIMIT_MAX_RAD, "rad (4 pi)")


@dataclass(frozen=True)
class Placement:
    """A rigid placement in a parent frame: translation, then roll-pitch-yaw (URDF convention).

    Translation within +-100 m, angles within +-4 pi rad.
    """

    xyz_m: Vec3
    rpy_rad: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        check_each("xyz_m", self.xyz_m, LENGTH_MAX_M, unit="m")
        check_each("rpy_rad", self.rpy_rad, ANGLE_MAX_RAD, unit="rad (4 pi)")


@dataclass(frozen=True)
class Arm:
    """One serial arm: mounted on the spacecraft, ending in the frame ``<name>_ee``.

    1-32 joints; end-effector offset within +-100 m; initial angles within the joints' limits.
    """

    name: str
    mount: Placement
    joints: tuple[Joint, ...]
    ee_offset_m: Vec3
    initial_q_rad: tuple[float, ...]

    def __post_init__(self) -> None:
        if not _NAME.match(self.name):
            raise SettingsValueError("name", f"must match {_NAME.pattern}, got {self.name!r}")
        if not self.joints:
            raise SettingsValueError("joints", "an arm needs at least one joint")
        if len(self.joints) > JOINTS_MAX:
            raise SettingsValueError("joints", f"at most {JOINTS_MAX} joints per arm, got {len(self.joints)}")
        check_each("ee_offset_m", self.ee_offset_m, LENGTH_MAX_M, unit="m")
        if len(self.initial_q_rad) != len(self.joints):
            raise SettingsValueError(
                "initial_q_rad", f"has {len(self.initial_q_rad)} values for {len(self.joints)} joints"
            )
        for k, (q, j) in enumerate(zip(self.initial_q_rad, self.joints, strict=True)):
            if abs(q) > j.position_limit_rad:
                raise SettingsValueError(f"initial_q_rad[{k}]", f"{q} is outside +-{j.position_limit_rad}")

    @property
    def dof(self) -> int:
        return len(self.joints)

    @property
    def ee_frame(self) -> str:
        return f"{self.name}_ee"

    def joint_name(self, k: int) -> str:
        """URDF name of joint ``k`` (0-based); the paper numbers joints from 1."""
        return f"{self.name}_joint_{k + 1}"

    def link_name(self, k: int) -> str:
        return f"{self.name}_link_{k + 1}"


@dataclass(frozen=True)
class Spacecraft:
    """The chaser: a free-flying prism actuated by body-fixed force and torque.

    Force limit in (0, 1e5] N and torque limit in (0, 1e5] N m per axis; initial position
    within +-100 m and Euler 1-3-2 angles within +-4 pi rad.
    """

    body: Body
    force_limit_n: float = 100.0
    torque_limit_nm: float = 50.0
    initial_position_m: Vec3 = (0.0, 0.0, 0.0)
    initial_euler132_rad: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        _check_positive("force_limit_n", (self.force_limit_n,), FORCE_MAX_N, "N")
        _check_positive("torque_limit_nm", (self.torque_limit_nm,), TORQUE_MAX_NM, "N m")
        check_each("initial_position_m", self.initial_position_m, LENGTH_MAX_M, unit="m")
        check_each("initial_euler132_rad", self.initial_euler132_rad, ANGLE_MAX_RAD, unit="rad (4 pi)")
        if any(c != 0.0 for c in self.body.com_m):
            raise SettingsValueError("body.com_m", "the spacecraft frame is its centre of mass: use [0, 0, 0]")


@dataclass(frozen=True)
class Payload:
    """The common payload, rigidly attached to a frame (``base_link`` or ``<arm>_ee``)."""

    attached_to: str
    placement: Placement
    body: Body


BASE_LINK = "base_link"


@dataclass(frozen=True)
class RobotDescription:
    """Everything physical about the robot. Frozen; validated when built. 1-16 arms."""

    spacecraft: Spacecraft
    arms: tuple[Arm, ...]
    payload: Payload | None = None

    def __post_init__(self) -> None:
        if not self.arms:
            raise SettingsValueError("arms", "at least one arm is needed")
        if len(self.arms) > ARMS_MAX:
            raise SettingsValueError("arms", f"at most {ARMS_MAX} arms, got {len(self.arms)}")
        names = [a.name for a in self.arms]
        for i, n in enumerate(names):
            if n in names[:i]:
                raise SettingsValueError(f"arms[{i}].name", f"duplicate arm name {n!r}")
        if self.payload is not None:
            allowed = [BASE_LINK] + [a.ee_frame for a in self.arms]
            if self.payload.attached_to not in allowed:
                raise SettingsValueError(
                    "payload.attached_to", f"must be one of {allowed}, got {self.payload.attached_to!r}"
                )

    @property
    def n_joints(self) -> int:
        return sum(a.dof for a in self.arms)

    @property
    def n_v(self) -> int:
        """Size of the generalised velocity nu: base twist (6) plus every joint rate."""
        return 6 + self.n_joints

    @property
    def n_task(self) -> int:
        """Size of mu: base position and attitude (6) plus one 6-D pose per arm."""
        return 6 + 6 * len(self.arms)

    def arm(self, name: str) -> Arm:
        for a in self.arms:
            if a.name == name:
                return a
        raise KeyError(name)

    def joint_names(self) -> list[str]:
        """Every arm joint, in the config's order."""
        return [a.joint_name(k) for a in self.arms for k in range(a.dof)]

    def torque_limits(self, joint_order: Sequence[str] | None = None) -> np.ndarray:
        """Limits on tau: base force (3), base torque (3), then the joints in ``joint_order``."""
        sc = self.spacecraft
        by_name = {a.joint_name(k): j.torque_limit_nm for a in self.arms for k, j in enumerate(a.joints)}
        order = self.joint_names() if joint_order is None else joint_order
        return np.array([sc.force_limit_n] * 3 + [sc.torque_limit_nm] * 3 + [by_name[n] for n in order])


def load_robot_description(path: str | Path) -> RobotDescription:
    """Load and validate ``config/robot.yaml`` (or a variant)."""
    return load_settings(RobotDescription, path)


def default_config_dir() -> Path:
    """The ``config/`` folder shipped with the package (source tree or installed)."""
    here = Path(__file__).resolve()
    for cand in (here.parents[2] / "config", Path(sys.prefix) / "share" / "pnmpc" / "config"):
        if (cand / "robot.yaml").is_file():
            return cand
    raise FileNotFoundError("config/robot.yaml not found beside the package")
