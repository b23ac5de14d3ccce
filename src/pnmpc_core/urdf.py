"""The one URDF: generated from the :class:`RobotDescription`, used by Pinocchio, MuJoCo
and ``/robot_description``. No geometry is written anywhere else.

Frames: ``base_link`` is the spacecraft's centre of mass (or a base URDF's root link); arm
``a`` has joints ``a_joint_1..n``, links ``a_link_1..n`` (or a URDF's, each named
``a_<name>``, its root fixed to the base at the mount) and the end-effector frame ``a_ee``;
the payload is the link ``payload``. Every prism of the paper is a box visual and collision.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
from numpy.typing import ArrayLike

from .description import BASE_LINK, Body, RobotDescription
from .urdf_import import append_tree

PAYLOAD_LINK = "payload"


def _fmt(values: ArrayLike) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(values))


def _origin(parent: ET.Element, xyz: ArrayLike, rpy: ArrayLike = (0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))


def _link(robot: ET.Element, name: str, body: Body | None, rgba: str) -> None:
    link = ET.SubElement(robot, "link", name=name)
    if body is None:
        return
    inertial = ET.SubElement(link, "inertial")
    _origin(inertial, body.com_m)
    ET.SubElement(inertial, "mass", value=repr(float(body.mass_kg)))
    i = body.inertia_kg_m2
    ET.SubElement(
        inertial,
        "inertia",
        ixx=repr(float(i[0, 0])),
        ixy=repr(float(i[0, 1])),
        ixz=repr(float(i[0, 2])),
        iyy=repr(float(i[1, 1])),
        iyz=repr(float(i[1, 2])),
        izz=repr(float(i[2, 2])),
    )
    for tag in ("visual", "collision"):
        el = ET.SubElement(link, tag)
        _origin(el, body.com_m)
        geom = ET.SubElement(el, "geometry")
        ET.SubElement(geom, "box", size=_fmt(body.box_m))
        if tag == "visual":
            mat = ET.SubElement(el, "material", name=f"{name}_material")
            ET.SubElement(mat, "color", rgba=rgba)


def _fixed(robot: ET.Element, name: str, parent: str, child: str, xyz: ArrayLike, rpy: ArrayLike = (0, 0, 0)) -> None:
    j = ET.SubElement(robot, "joint", name=name, type="fixed")
    _origin(j, xyz, rpy)
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)


def build_urdf(desc: RobotDescription, *, name: str = "pnmpc_space_robot") -> str:
    """The URDF text of ``desc``. Deterministic: the same description gives the same bytes."""
    robot = ET.Element("robot", name=name)
    # MuJoCo's URDF importer reads this element (urdfdom ignores it): keep every link a body
    # and the inertias exactly as written, so that MuJoCo and Pinocchio see the same robot.
    mj = ET.SubElement(robot, "mujoco")
    ET.SubElement(
        mj,
        "compiler",
        fusestatic="false",
        discardvisual="true",
        balanceinertia="false",
        inertiafromgeom="false",
        autolimits="true",
    )
    sc = desc.spacecraft
    if sc.urdf is not None:
        append_tree(robot, sc.urdf.tree, {sc.urdf.tree.root: BASE_LINK}, "base_")
    else:
        _link(robot, BASE_LINK, sc.body, "0.75 0.75 0.78 1")
    colours = ["0.20 0.45 0.85 1", "0.85 0.35 0.20 1", "0.25 0.70 0.35 1", "0.60 0.30 0.75 1"]
    for a_idx, arm in enumerate(desc.arms):
        if arm.urdf is not None:
            # The mount places the URDF's root link on the base; the chain's names get the arm's prefix.
            tree, prefix = arm.urdf.tree, f"{arm.name}_"
            _fixed(robot, f"{arm.name}_mount", BASE_LINK, prefix + tree.root, arm.mount.xyz_m, arm.mount.rpy_rad)
            append_tree(robot, tree, {}, prefix)
            _link(robot, arm.ee_frame, None, "")
            _fixed(robot, f"{arm.ee_frame}_joint", prefix + str(tree.ee), arm.ee_frame, arm.ee_offset_m)
            continue
        parent = BASE_LINK
        for k, joint in enumerate(arm.joints):
            child = arm.link_name(k)
            _link(robot, child, joint.link, colours[a_idx % len(colours)])
            j = ET.SubElement(robot, "joint", name=arm.joint_name(k), type="revolute")
            if k == 0:
                # The mount is the first joint's frame on the base; joint 1's own origin adds to it.
                xyz = np.asarray(arm.mount.xyz_m) + np.asarray(joint.origin_m)
                _origin(j, xyz, arm.mount.rpy_rad)
            else:
                _origin(j, joint.origin_m)
            ET.SubElement(j, "parent", link=parent)
            ET.SubElement(j, "child", link=child)
            axis = np.asarray(joint.axis, dtype=float)
            ET.SubElement(j, "axis", xyz=_fmt(axis / np.linalg.norm(axis)))
            ET.SubElement(
                j,
                "limit",
                lower=repr(-joint.position_limit_rad),
                upper=repr(joint.position_limit_rad),
                effort=repr(joint.torque_limit_nm),
                velocity="100.0",
            )
            parent = child
        _link(robot, arm.ee_frame, None, "")
        _fixed(robot, f"{arm.ee_frame}_joint", parent, arm.ee_frame, arm.ee_offset_m)
    if desc.payload is not None:
        p = desc.payload
        _link(robot, PAYLOAD_LINK, p.body, "0.85 0.75 0.30 1")
        _fixed(robot, f"{PAYLOAD_LINK}_joint", p.attached_to, PAYLOAD_LINK, p.placement.xyz_m, p.placement.rpy_rad)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
