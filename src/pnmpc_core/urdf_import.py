"""A user's URDF as a part of the one robot URDF: an arm (a chain below a root link) or a base.

This module only reads and copies XML: the kinematics and dynamics of the merged URDF are
Pinocchio's (``pin.buildModelFromXML``) and MuJoCo's own URDF parsers. What it checks, each
refusal naming the URDF file and the element:

- the root and end-effector links exist (``no link 'x'``);
- the end effector lies below the root (``no path from ... to ...``);
- the joints on that path are of a type the model takes: revolute, continuous, prismatic;
- every ``<inertial>`` it copies is a rigid body's: mass >= 0, inertia positive definite and
  meeting the triangle inequality (what MuJoCo would otherwise refuse with less context).

Everything below the root comes along. A movable joint off the path (a gripper's fingers) is
locked at zero: its links keep their mass, it adds no degree of freedom, and a warning names
it. A ``continuous`` joint becomes ``revolute`` with +-4 pi stops (so that Pinocchio gives it
one coordinate, not cos/sin); the plant never enforces stops anyway. Mesh file names are
resolved (``package://``, relative, ``file://``) to absolute ``file://`` URIs, so that the
merged URDF stands on its own; a mesh that cannot be found is left out with a warning (it is
looks only).
"""

from __future__ import annotations

import logging
import math
import os
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .settings import SettingsValueError

_log = logging.getLogger("pnmpc_core")

#: Joint types that may carry an arm's motion (Pinocchio and MuJoCo both model them, one coordinate each).
PATH_JOINT_TYPES = ("revolute", "continuous", "prismatic")
CONTINUOUS_LIMIT_RAD = 4.0 * math.pi
#: URDF elements that are not kinematics or dynamics: not copied into the merged URDF.
_DROPPED = ("transmission", "gazebo", "mujoco")


@dataclass(frozen=True)
class ChainJoint:
    """One movable joint on the path from the root link to the end-effector link."""

    name: str
    type: str
    lower: float
    upper: float
    effort: float | None  # None where the URDF gives no positive <limit effort>


@dataclass(frozen=True)
class UrdfTree:
    """The part of one URDF file below ``root``: parsed, checked, not yet renamed."""

    file: Path
    root: str
    ee: str | None
    chain: tuple[ChainJoint, ...]
    links: tuple[ET.Element, ...]  # copies, in file order, root included
    joints: tuple[ET.Element, ...]  # copies: every joint below root, off-path ones locked
    locked: tuple[str, ...]


def _package_roots(name: str, near: Path) -> Iterable[Path]:
    """Where ``package://name/`` may live: above the referring file, then install prefixes."""
    for parent in near.parents:
        if parent.name == name:
            yield parent
    prefixes = [Path(sys.prefix)] + [Path(p) / "cmeel.prefix" for p in sys.path if p]
    for var in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH"):
        prefixes += [Path(p) for p in os.environ.get(var, "").split(os.pathsep) if p]
    for prefix in prefixes:
        yield prefix / "share" / name
    for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if p:
            yield Path(p) / name


def resolve_uri(uri: str, relative_to: Path) -> Path:
    """An absolute path for a URDF file name: ``package://pkg/rest``, ``file://``, absolute or
    relative to the folder ``relative_to``. FileNotFoundError names what was tried."""
    if uri.startswith("package://"):
        pkg, _, rest = uri[len("package://") :].partition("/")
        tried = []
        for root in _package_roots(pkg, relative_to / "x"):
            cand = root / rest
            if cand.exists():
                return cand.resolve()
            tried.append(str(root))
        raise FileNotFoundError(f"{uri}: package {pkg!r} not found (looked in {', '.join(dict.fromkeys(tried))})")
    path = Path(uri.removeprefix("file://"))
    path = path if path.is_absolute() else relative_to / path
    if not path.exists():
        raise FileNotFoundError(f"{uri}: no such file ({path})")
    return path.resolve()


def _err(file: Path, key: str, message: str) -> SettingsValueError:
    return SettingsValueError(key, f"{file}: {message}")


def _floats(text: str | None, n: int, default: float = 0.0) -> list[float]:
    if not text:
        return [default] * n
    vals = [float(x) for x in text.split()]
    return vals if len(vals) == n else [default] * n


def _check_inertial(file: Path, link: ET.Element, key: str) -> None:
    name = link.get("name")
    inertial = link.find("inertial")
    if inertial is None:
        return
    where = f"link {name!r}: <inertial>"
    mass_el = inertial.find("mass")
    try:
        mass = float(mass_el.get("value", "nan")) if mass_el is not None else 0.0
        ine = inertial.find("inertia")
        g = {k: float(ine.get(k, "0")) if ine is not None else 0.0 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    except ValueError as exc:
        raise _err(file, key, f"{where}: not a number ({exc})") from None
    if not (math.isfinite(mass) and mass >= 0.0):
        raise _err(file, key, f"{where}: <mass value> must be a finite number >= 0, got {mass}")
    if mass == 0.0 and not any(g.values()):
        return  # a massless frame
    inertia = np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]], [g["ixz"], g["iyz"], g["izz"]]])
    if not np.all(np.isfinite(inertia)):
        raise _err(file, key, f"{where}: <inertia> is not finite")
    eig = np.linalg.eigvalsh(inertia)
    moments = np.round(eig, 9).tolist()
    if eig[0] <= 0.0:
        raise _err(file, key, f"{where}: <inertia> is not positive definite (principal moments {moments} kg m^2)")
    if eig[0] + eig[1] < eig[2] * (1.0 - 1e-9):
        raise _err(
            file, key, f"{where}: <inertia> fails the triangle inequality I1 + I2 >= I3 (principal moments {moments})"
        )


@lru_cache(maxsize=64)
def _parse(key: tuple[Path, int]) -> ET.Element:
    """The <robot> element of a file; ``key`` is (path, modification time), so an edit re-reads."""
    file = key[0]
    try:
        root = ET.parse(file).getroot()
    except ET.ParseError as exc:
        raise _err(file, "file", f"not valid XML: {exc}") from None
    except OSError as exc:
        raise _err(file, "file", f"cannot read: {exc.strerror}") from None
    if root.tag != "robot":
        raise _err(file, "file", f"not a URDF: the top element is <{root.tag}>, not <robot>")
    return root


def read_tree(file: str, *, root_link: str, ee_link: str | None, relative_to: Path) -> UrdfTree:
    """Parse ``file`` and take the part below ``root_link`` ('' for the URDF's root).

    With ``ee_link`` (an arm) the path root -> ee must exist and be made of supported
    joints; without it (a base) every movable joint is locked.
    """
    try:
        path = resolve_uri(file, relative_to)
    except FileNotFoundError as exc:
        raise SettingsValueError("file", str(exc)) from None
    if not path.is_file():
        raise SettingsValueError("file", f"{path}: not a regular file")
    robot = _parse((path, path.stat().st_mtime_ns))
    links = {el.get("name", ""): el for el in robot.findall("link")}
    joints = robot.findall("joint")
    parent_joint: dict[str, ET.Element] = {}
    children: dict[str, list[ET.Element]] = {}
    for j in joints:
        p, c = j.find("parent"), j.find("child")
        if p is None or c is None:
            raise _err(path, "file", f"joint {j.get('name')!r}: needs <parent link> and <child link>")
        pl, cl = p.get("link", ""), c.get("link", "")
        for end, ln in (("parent", pl), ("child", cl)):
            if ln not in links:
                raise _err(path, "file", f"joint {j.get('name')!r}: <{end} link={ln!r}>: no such link")
        parent_joint[cl] = j
        children.setdefault(pl, []).append(j)
    if root_link:
        if root_link not in links:
            raise _err(path, "root_link", f"no link {root_link!r} (links: {', '.join(links)})")
        root = root_link
    else:
        roots = [n for n in links if n not in parent_joint]
        if len(roots) != 1:
            raise _err(path, "root_link", f"the URDF has {len(roots)} root links {roots}: name one")
        root = roots[0]
    chain_names: list[str] = []
    if ee_link is not None:
        if ee_link not in links:
            raise _err(path, "ee_link", f"no link {ee_link!r} (links: {', '.join(links)})")
        link, up = ee_link, []
        while link != root:
            pj = parent_joint.get(link)
            if pj is None:
                raise _err(
                    path,
                    "ee_link",
                    f"no path from root_link {root!r} to ee_link {ee_link!r}: {ee_link!r} is not below {root!r} "
                    f"(its chain goes up to {link!r})",
                )
            up.append(pj)
            link = pj.findall("parent")[0].get("link", "")
        for pj in reversed(up):
            jtype = pj.get("type", "")
            if jtype == "fixed":
                continue
            if jtype not in PATH_JOINT_TYPES:
                raise _err(
                    path,
                    "ee_link",
                    f"joint {pj.get('name')!r} on the path from {root!r} to {ee_link!r}: unsupported joint type "
                    f"{jtype!r} (supported: {', '.join(PATH_JOINT_TYPES)}, and fixed)",
                )
            chain_names.append(pj.get("name", ""))
    # Everything below root, depth first in file order.
    keep_links, keep_joints, stack = [root], [], [root]
    while stack:
        for j in children.get(stack.pop(), []):
            keep_joints.append(j)
            child = j.findall("child")[0].get("link", "")
            keep_links.append(child)
            stack.append(child)
    for name in keep_links:
        _check_inertial(path, links[name], "file")
    chain: list[ChainJoint] = []
    out_joints: list[ET.Element] = []
    locked: list[str] = []
    for original in keep_joints:
        j = _copy(original)
        name, jtype = j.get("name", ""), j.get("type", "")
        if name in chain_names:
            lim = j.find("limit")
            effort = float(lim.get("effort", "0")) if lim is not None else 0.0
            if jtype == "continuous":
                j.set("type", "revolute")
                if lim is None:
                    lim = ET.SubElement(j, "limit", effort="0", velocity="0")
                lim.set("lower", repr(-CONTINUOUS_LIMIT_RAD))
                lim.set("upper", repr(CONTINUOUS_LIMIT_RAD))
            elif lim is None:
                raise _err(path, "ee_link", f"joint {name!r} ({jtype}): a {jtype} joint needs <limit>")
            lo, hi = float(lim.get("lower", "0")), float(lim.get("upper", "0"))
            chain.append(ChainJoint(name, j.get("type", ""), lo, hi, effort if effort > 0 else None))
        elif jtype != "fixed":
            j.set("type", "fixed")
            for tag in ("axis", "limit", "mimic", "dynamics", "calibration", "safety_controller"):
                for el in j.findall(tag):
                    j.remove(el)
            locked.append(name)
        out_joints.append(j)
    if locked:
        where = "off the arm's path" if ee_link is not None else "in the base"
        _log.warning("%s: joints %s are %s: locked at zero (their links keep their mass)", path, locked, where)
    link_copies, missing = [], []
    for name in keep_links:
        el = _copy(links[name])
        for tag in ("visual", "collision"):
            for geom in el.findall(tag):
                mesh = geom.find("geometry/mesh")
                if mesh is None:
                    continue
                try:
                    mesh.set("filename", resolve_uri(mesh.get("filename", ""), path.parent).as_uri())
                except FileNotFoundError as exc:
                    missing.append(f"link {name!r} <{tag}>: {exc}")
                    el.remove(geom)  # looks only: the dynamics are the <inertial>
        link_copies.append(el)
    if missing:
        _log.warning("%s: meshes not found, their <visual>/<collision> left out: %s", path, "; ".join(missing))
    return UrdfTree(path, root, ee_link, tuple(chain), tuple(link_copies), tuple(out_joints), tuple(locked))


def _copy(el: ET.Element) -> ET.Element:
    """A deep copy without what is not kinematics or dynamics, and with inline colours only."""
    out = ET.fromstring(ET.tostring(el))
    for parent in list(out.iter()):
        for sub in list(parent):
            if sub.tag in _DROPPED:
                parent.remove(sub)
            elif sub.tag == "material" and parent.tag == "visual":
                _inline_material(sub)
    return out


def _inline_material(mat: ET.Element) -> None:
    """Keep a visual's colour but not its name (names of top-level materials are not copied)."""
    mat.set("name", "")
    if mat.find("color") is None and mat.find("texture") is None:
        ET.SubElement(mat, "color", rgba="0.7 0.7 0.7 1")


def append_tree(robot: ET.Element, tree: UrdfTree, rename: dict[str, str], prefix: str) -> None:
    """Append ``tree``'s links and joints to ``robot``, names prefixed (or mapped by ``rename``)."""

    def new(name: str) -> str:
        return rename.get(name, f"{prefix}{name}")

    for link in tree.links:
        el = _copy(link)
        el.set("name", new(el.get("name", "")))
        for i, mat in enumerate(el.iter("material")):
            mat.set("name", f"{el.get('name')}_material_{i}")
        robot.append(el)
    for joint in tree.joints:
        el = _copy(joint)
        el.set("name", f"{prefix}{el.get('name', '')}")
        for end in ("parent", "child"):
            sub = el.find(end)
            if sub is not None:
                sub.set("link", new(sub.get("link", "")))
        robot.append(el)


def plant_urdf(urdf: str) -> tuple[str, list[str]]:
    """The URDF for MuJoCo: meshes it cannot load (not STL, OBJ or MSH) left out, mesh paths
    plain. Returns the text and the skipped mesh files. A URDF without meshes is returned as is."""
    if "<mesh" not in urdf:
        return urdf, []
    robot = ET.fromstring(urdf)
    skipped: list[str] = []
    for link in robot.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                mesh = el.find("geometry/mesh")
                if mesh is None:
                    continue
                fname = mesh.get("filename", "")
                fname = fname.removeprefix("file://")
                mesh.set("filename", fname)
                if Path(fname).suffix.lower() not in (".stl", ".obj", ".msh"):
                    skipped.append(fname)
                    link.remove(el)
    compiler = robot.find("mujoco/compiler")
    if compiler is not None:
        compiler.set("strippath", "false")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n", skipped
