"""The kinematics/Jacobian node: mu, J and Jdot v of the measured state; the URDF and markers.

The paper's kinematics CSCI. The controller evaluates the same quantities itself (it needs q and
nu for Lambda and Gamma), so this node is off the loop's critical path: it serves tools, rviz2
and Foxglove.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from pnmpc_core.model import RobotModel, task_kinematics
from pnmpc_core.urdf import PAYLOAD_LINK

from ..wiring import messages as m
from ..wiring import topology as topo
from .base import Publisher, PublisherFactory, StateLogic, SuiteNode

#: Markers go out every this many samples (25 Hz at 2 ms).
MARKER_EVERY = 20


class KinematicsLogic(StateLogic):
    """Forward kinematics, J and Jdot v per sample; the prisms as markers every 20th sample."""

    def __init__(self, model: RobotModel, Ts_ns: int, mode: str, pub: PublisherFactory) -> None:
        super().__init__(model.layout, mode, Ts_ns)
        self.model = model
        self.p_state = pub(topo.TASK_STATE)
        self.p_jac = pub(topo.JACOBIAN)
        self.p_jdv = pub(topo.JDOT_V)
        self.p_markers = pub(topo.MARKERS)
        self.ws = model.create_workspace()

    def step(self) -> None:
        state = self.next_state()
        if state is None:
            return
        ns, q, v = state
        task_kinematics(self.model, self.ws, q, v)
        outputs: list[tuple[Publisher, Any]] = [
            (self.p_state, m.task_vector_cdr(self.layout, ns, self.ws.mu, self.ws.mudot)),
            (self.p_jac, m.matrix_msg(self.ws.J, "task", "nu")),
            (self.p_jdv, m.vector_msg(self.ws.Jdot @ v, "task")),
        ]
        if (ns // self.Ts_ns) % MARKER_EVERY == 0:
            outputs.append((self.p_markers, self.markers(ns, q)))
        self.publish_outputs(ns, outputs)

    def markers(self, ns: int, q: np.ndarray) -> MarkerArray:
        """The paper's prisms, posed at q, in the world frame (a URDF's links are in /robot_description)."""
        pm, data = self.model.pin_model, self.ws.data
        pin.framesForwardKinematics(pm, data, q)
        out = MarkerArray()
        base = self.model.description.spacecraft.body
        bodies = [] if base is None else [(base, topo.BASE_FRAME)]
        for arm in self.model.description.arms:
            bodies += [(j.link, arm.link_name(k)) for k, j in enumerate(arm.joints)]
        if self.model.description.payload is not None:
            bodies.append((self.model.description.payload.body, PAYLOAD_LINK))
        for i, (body, frame) in enumerate(bodies):
            oMf = data.oMf[pm.getFrameId(frame)]
            centre = oMf.act(np.asarray(body.com_m, dtype=float))
            quat = pin.Quaternion(oMf.rotation).coeffs()
            mk = Marker()
            mk.header.stamp = m.to_stamp(ns)
            mk.header.frame_id = topo.WORLD_FRAME
            mk.ns, mk.id, mk.type, mk.action = "robot", i, Marker.CUBE, Marker.ADD
            mk.pose = m.pose_msg(ns, topo.WORLD_FRAME, centre, quat).pose
            mk.scale.x, mk.scale.y, mk.scale.z = (float(x) for x in body.box_m)
            mk.color.r, mk.color.g, mk.color.b, mk.color.a = 0.6, 0.65, 0.75, 0.9
            out.markers.append(mk)
        return out


class KinematicsNode(SuiteNode):
    """The rclpy adapter of :class:`KinematicsLogic`; it also latches the URDF."""

    def __init__(self) -> None:
        super().__init__(topo.KINEMATICS)
        self.pub(topo.ROBOT_DESCRIPTION).publish(String(data=self.model.urdf))
        self.wire(KinematicsLogic(self.model, self.Ts_ns, self.mode, self.pub))
        self.start_stepping()
