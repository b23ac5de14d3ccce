"""The kinematics/Jacobian node: mu, J and Jdot v of the measured state; the URDF and markers."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import Marker, MarkerArray

from pnmpc_core.model import task_kinematics
from pnmpc_core.urdf import PAYLOAD_LINK

from ..wiring import messages as m
from ..wiring import topology as topo
from .base import SuiteNode


class KinematicsNode(SuiteNode):
    """Forward kinematics, J and Jdot v from the measured state; the URDF and the markers."""

    def __init__(self) -> None:
        super().__init__(topo.KINEMATICS)
        self.subscribe_state()
        self.p_state = self.pub(topo.TASK_STATE, JointState)
        self.p_jac = self.pub(topo.JACOBIAN, Float64MultiArray)
        self.p_jdv = self.pub(topo.JDOT_V, Float64MultiArray)
        self.p_markers = self.pub(topo.MARKERS, MarkerArray)
        self.pub(topo.ROBOT_DESCRIPTION, String).publish(String(data=self.model.urdf))
        self.ws = self.model.create_workspace()
        self.start_stepping()

    def _step(self) -> None:
        state = self.next_state()
        if state is None:
            return
        ns, q, v = state
        task_kinematics(self.model, self.ws, q, v)
        outputs = [
            (self.p_state, m.task_vector_msg(self.layout, ns, self.ws.mu, self.ws.mudot)),
            (self.p_jac, m.matrix_msg(self.ws.J, "task", "nu")),
            (self.p_jdv, m.vector_msg(self.ws.Jdot @ v, "task")),
        ]
        if (ns // self.Ts_ns) % 20 == 0:
            outputs.append((self.p_markers, self._markers(ns, q)))
        self.publish_outputs(ns, outputs)

    def _markers(self, ns: int, q: np.ndarray) -> MarkerArray:
        pm, data = self.model.pin_model, self.ws.data
        pin.framesForwardKinematics(pm, data, q)
        out = MarkerArray()
        bodies = [(self.model.description.spacecraft.body, "base_link")]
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
