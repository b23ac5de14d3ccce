"""The robot description: the paper's Tables 1-2, the arm geometry and the actuator limits.

One YAML file (``config/robot.yaml``) holds all of it; :func:`load_robot_description`
validates it and :mod:`pnmpc_core.urdf` turns it into the one URDF that Pinocchio,
MuJoCo and ``/robot_description`` all use. Nothing here assumes two arms or seven
joints: the arms are a list, each with its own joints, mount and end-effector offset.
An arm (and the base) may instead come from a user's URDF (:class:`UrdfArm`,
:class:`UrdfBase`; what is read and checked: :mod:`pnmpc_core.urdf_import`; docs/robots.md).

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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import PnmpcError
from .settings import SettingsValueError, check_each, check_range, from_mapping, load_settings, load_yaml
from .urdf_import import UrdfTree, read_tree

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
class UrdfArm:
    """An arm from a URDF file: the chain from ``root_link`` (default the file's root) to ``ee_link``.

    ``file`` is a path (relative to the robot YAML's folder), a ``file://`` or a ``package://``
    URI. Torque limits come from each joint's ``<limit effort>``; ``torque_limits_nm`` overrides
    them by the URDF's joint name, each in (0, 1e5] N m. See :mod:`pnmpc_core.urdf_import` for
    what is checked and what is copied.
    """

    file: str
    ee_link: str
    root_link: str = ""
    torque_limits_nm: dict[str, float] = field(default_factory=dict)
    tree: UrdfTree = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        tree = read_tree(self.file, root_link=self.root_link, ee_link=self.ee_link, relative_to=Path.cwd())
        object.__setattr__(self, "tree", tree)
        names = [j.name for j in tree.chain]
        if not names:
            raise SettingsValueError(
                "ee_link", f"{tree.file}: the path from {tree.root!r} to {self.ee_link!r} has no movable joint"
            )
        if len(names) > JOINTS_MAX:
            raise SettingsValueError("ee_link", f"{tree.file}: at most {JOINTS_MAX} joints per arm, got {len(names)}")
        for name, limit in self.torque_limits_nm.items():
            if name not in names:
                raise SettingsValueError(
                    f"torque_limits_nm.{name}", f"no joint {name!r} on the arm's path in {tree.file} (joints: {names})"
                )
            _check_positive(f"torque_limits_nm.{name}", (limit,), TORQUE_MAX_NM, "N m")
        for j in tree.chain:
            if j.name not in self.torque_limits_nm:
                if j.effort is None:
                    raise SettingsValueError(
                        "torque_limits_nm",
                        f"{tree.file}: joint {j.name!r} has no positive <limit effort>: give torque_limits_nm.{j.name}",
                    )
                _check_positive(f"<limit effort> of {j.name!r} in {tree.file}", (j.effort,), TORQUE_MAX_NM, "N m")

    def torque_limits(self) -> list[float]:
        out = []
        for j in self.tree.chain:
            limit = self.torque_limits_nm.get(j.name, j.effort)
            assert limit is not None  # checked in __post_init__
            out.append(limit)
        return out


@dataclass(frozen=True)
class Arm:
    """One serial arm: mounted on the spacecraft, ending in the frame ``<name>_ee``.

    Either the paper's prisms (``joints``, 1-32 of them) or a URDF (``urdf``; its links and
    joints are named ``<name>_<urdf name>``). The end effector is the last link (or the URDF's
    ``ee_link``) plus ``ee_offset_m``, within +-100 m. The initial angles are given
    (``initial_q_rad``, within the joints' limits) or solved for by inverse kinematics from
    ``initial_ee_pose``, the end effector's pose in the spacecraft's frame (with both, the
    given angles are where the solver starts).
    """

    name: str
    mount: Placement
    joints: tuple[Joint, ...] = ()
    ee_offset_m: Vec3 = (0.0, 0.0, 0.0)
    initial_q_rad: tuple[float, ...] | None = None
    urdf: UrdfArm | None = None
    initial_ee_pose: Placement | None = None

    def __post_init__(self) -> None:
        if not _NAME.match(self.name):
            raise SettingsValueError("name", f"must match {_NAME.pattern}, got {self.name!r}")
        if self.urdf is not None and self.joints:
            raise SettingsValueError("joints", "give joints (the paper's prisms) or urdf, not both")
        if self.urdf is None and not self.joints:
            raise SettingsValueError("joints", "an arm needs at least one joint (or a urdf)")
        if len(self.joints) > JOINTS_MAX:
            raise SettingsValueError("joints", f"at most {JOINTS_MAX} joints per arm, got {len(self.joints)}")
        check_each("ee_offset_m", self.ee_offset_m, LENGTH_MAX_M, unit="m")
        if self.initial_q_rad is None:
            if self.initial_ee_pose is None:
                raise SettingsValueError(
                    "initial_q_rad", "missing value (or give initial_ee_pose to solve for it by inverse kinematics)"
                )
            return
        if len(self.initial_q_rad) != self.dof:
            raise SettingsValueError("initial_q_rad", f"has {len(self.initial_q_rad)} values for {self.dof} joints")
        for k, (q, (lo, hi)) in enumerate(zip(self.initial_q_rad, self.position_limits(), strict=True)):
            if not lo <= q <= hi:
                raise SettingsValueError(f"initial_q_rad[{k}]", f"{q} is outside [{lo}, {hi}]")

    @property
    def dof(self) -> int:
        return len(self.urdf.tree.chain) if self.urdf is not None else len(self.joints)

    @property
    def ee_frame(self) -> str:
        return f"{self.name}_ee"

    def joint_name(self, k: int) -> str:
        """URDF name of joint ``k`` (0-based); the paper numbers joints from 1."""
        if self.urdf is not None:
            return f"{self.name}_{self.urdf.tree.chain[k].name}"
        return f"{self.name}_joint_{k + 1}"

    def link_name(self, k: int) -> str:
        return f"{self.name}_link_{k + 1}"

    def position_limits(self) -> list[tuple[float, float]]:
        """(lower, upper) of every joint, rad (or m for a prismatic URDF joint)."""
        if self.urdf is not None:
            return [(j.lower, j.upper) for j in self.urdf.tree.chain]
        return [(-j.position_limit_rad, j.position_limit_rad) for j in self.joints]

    def torque_limits(self) -> list[float]:
        if self.urdf is not None:
            return self.urdf.torque_limits()
        return [j.torque_limit_nm for j in self.joints]

    def link_names(self) -> list[str]:
        """Every link this arm adds to the merged URDF, end-effector frame included."""
        if self.urdf is not None:
            own = [f"{self.name}_{el.get('name')}" for el in self.urdf.tree.links]
        else:
            own = [self.link_name(k) for k in range(self.dof)]
        return [*own, self.ee_frame]


@dataclass(frozen=True)
class UrdfBase:
    """The spacecraft from a URDF: ``root_link`` (default the file's root) becomes ``base_link``,
    the free flyer; every link below it comes along rigidly (movable joints are locked), named
    ``base_<urdf name>``."""

    file: str
    root_link: str = ""
    tree: UrdfTree = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "tree", read_tree(self.file, root_link=self.root_link, ee_link=None, relative_to=Path.cwd())
        )


@dataclass(frozen=True)
class Spacecraft:
    """The chaser: a free-flying prism (or a URDF's root link) actuated by body-fixed force and torque.

    Force limit in (0, 1e5] N and torque limit in (0, 1e5] N m per axis; initial position
    within +-100 m and Euler 1-3-2 angles within +-4 pi rad.
    """

    body: Body | None = None
    force_limit_n: float = 100.0
    torque_limit_nm: float = 50.0
    initial_position_m: Vec3 = (0.0, 0.0, 0.0)
    initial_euler132_rad: Vec3 = (0.0, 0.0, 0.0)
    urdf: UrdfBase | None = None

    def __post_init__(self) -> None:
        _check_positive("force_limit_n", (self.force_limit_n,), FORCE_MAX_N, "N")
        _check_positive("torque_limit_nm", (self.torque_limit_nm,), TORQUE_MAX_NM, "N m")
        check_each("initial_position_m", self.initial_position_m, LENGTH_MAX_M, unit="m")
        check_each("initial_euler132_rad", self.initial_euler132_rad, ANGLE_MAX_RAD, unit="rad (4 pi)")
        if (self.body is None) == (self.urdf is None):
            raise SettingsValueError("body", "give body (the paper's prism) or urdf (a base from a URDF), one of them")
        if self.body is not None and any(c != 0.0 for c in self.body.com_m):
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
        seen: dict[str, str] = {}
        for i, a in enumerate(self.arms):
            for link in a.link_names():
                if link in seen or link == BASE_LINK:
                    raise SettingsValueError(
                        f"arms[{i}].name", f"link {link!r} of arm {a.name!r} is also {seen.get(link, 'the base')}'s"
                    )
                seen[link] = f"arm {a.name!r}"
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
        by_name = {a.joint_name(k): lim for a in self.arms for k, lim in enumerate(a.torque_limits())}
        order = self.joint_names() if joint_order is None else joint_order
        return np.array([sc.force_limit_n] * 3 + [sc.torque_limit_nm] * 3 + [by_name[n] for n in order])


def load_robot_description(path: str | Path) -> RobotDescription:
    """Load and validate ``config/robot.yaml`` (or a variant).

    A URDF's relative ``file`` is taken relative to the YAML file's folder.
    """
    data = load_yaml(path)
    if not isinstance(data, dict):
        return load_settings(RobotDescription, path)  # its own message for an empty or odd file
    here = Path(path).resolve().parent
    parts = [data.get("spacecraft")] + (data["arms"] if isinstance(data.get("arms"), list) else [])
    for part in parts:
        urdf = part.get("urdf") if isinstance(part, dict) else None
        if isinstance(urdf, dict) and isinstance(urdf.get("file"), str):
            f = urdf["file"]
            if not f.startswith(("package://", "file://")) and not Path(f).is_absolute():
                urdf["file"] = str(here / f)
    try:
        return from_mapping(RobotDescription, data, source=str(path))
    except SettingsValueError as exc:  # raised outside a dataclass's checks: not expected
        raise PnmpcError(f"{path}: {exc.key}: {exc.message}") from None


def default_config_dir() -> Path:
    """The ``config/`` folder shipped with the package (source tree or installed)."""
    here = Path(__file__).resolve()
    for cand in (here.parents[2] / "config", Path(sys.prefix) / "share" / "pnmpc" / "config"):
        if (cand / "robot.yaml").is_file():
            return cand
    raise FileNotFoundError("config/robot.yaml not found beside the package")
