"""The free-flying multi-arm robot on Pinocchio: joint space (eq 1) and kinematics (eq 3).

The Pinocchio way: an immutable :class:`RobotModel` and a preallocated :class:`Workspace`,
with free functions ``algo(model, ws, q, v)``. Arrays returned by those functions are
views into the workspace, valid until the next call with the same workspace.

Conventions (Pinocchio's free flyer):
- q = [base position (world), base quaternion x y z w, joint angles], size 7 + n_joints;
- v = nu = [base linear velocity (base frame), base angular velocity omega (base frame),
  joint rates], size 6 + n_joints;
- tau = [base force (base frame), base torque (base frame), joint torques].

The task vector mu (size 6 + 6 n_arms) is [R_c, 1-3-2 Euler angles of the base, then per
arm the end-effector position (world) and orientation]. The orientation entries of mu are
the rotation vector log(R_ee) (for display); their rates in mudot, and the rows of J, are
the world angular velocity of the end effector. Errors use :func:`task_error`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from . import euler
from .description import BASE_LINK, RobotDescription, load_robot_description
from .errors import PnmpcError
from .ik import solve_arm_ik
from .urdf import build_urdf

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class TaskLayout:
    """Index map of q, v and mu; every size comes from the description."""

    arm_names: tuple[str, ...]  # in the config's order, which is mu's order
    joint_names: tuple[str, ...]  # in q's order (after the free flyer)
    n_q: int
    n_v: int
    n_task: int
    arm_q: tuple[slice, ...]  # each arm's joint angles in q
    arm_v: tuple[slice, ...]  # each arm's joint rates in v (and torques in tau)
    arm_task: tuple[slice, ...]  # each arm's 6-D pose in mu

    def arm_index(self, name: str) -> int:
        try:
            return self.arm_names.index(name)
        except ValueError:
            raise PnmpcError(f"no arm named {name!r} (arms: {', '.join(self.arm_names)})") from None

    def ee_position_slice(self, arm: int) -> slice:
        start = self.arm_task[arm].start
        return slice(start, start + 3)


class RobotModel:
    """Immutable: the Pinocchio model of the description's URDF, its frames and its layout."""

    def __init__(self, description: RobotDescription) -> None:
        self.description = description
        self.urdf = build_urdf(description)
        try:
            self.pin_model: pin.Model = pin.buildModelFromXML(self.urdf, pin.JointModelFreeFlyer())
        except (RuntimeError, ValueError) as exc:  # urdfdom's or Pinocchio's refusal of the merged URDF
            raise PnmpcError(f"Pinocchio refused the robot's URDF: {exc}") from None
        self.pin_model.gravity = pin.Motion.Zero()  # free flight: orbital dynamics neglected, as in the paper
        m = self.pin_model
        arm_q, arm_v, arm_task = [], [], []
        for i, arm in enumerate(description.arms):
            ids = [m.getJointId(arm.joint_name(k)) for k in range(arm.dof)]
            iq = [m.idx_qs[j] for j in ids]
            iv = [m.idx_vs[j] for j in ids]
            # Pinocchio orders the arms as urdfdom lists the base's children (by name, not
            # by config order); each arm's joints are one contiguous block either way.
            if iq != list(range(iq[0], iq[0] + arm.dof)) or iv != list(range(iv[0], iv[0] + arm.dof)):
                raise PnmpcError(f"arm {arm.name!r}: joints are not contiguous in Pinocchio's model")
            arm_q.append(slice(iq[0], iq[0] + arm.dof))
            arm_v.append(slice(iv[0], iv[0] + arm.dof))
            arm_task.append(slice(6 + 6 * i, 12 + 6 * i))
        self.layout = TaskLayout(
            arm_names=tuple(a.name for a in description.arms),
            joint_names=tuple(m.names[j] for j in range(2, m.njoints)),
            n_q=m.nq,
            n_v=m.nv,
            n_task=description.n_task,
            arm_q=tuple(arm_q),
            arm_v=tuple(arm_v),
            arm_task=tuple(arm_task),
        )
        self.base_frame = m.getFrameId(BASE_LINK)
        self.ee_frames = tuple(m.getFrameId(a.ee_frame) for a in description.arms)
        self.torque_limits = description.torque_limits(self.layout.joint_names)
        self.total_mass = float(pin.computeTotalMass(m))
        self._q0 = self._initial_configuration()

    @classmethod
    def from_yaml(cls, path: str | Path) -> RobotModel:
        description = load_robot_description(path)
        try:
            return cls(description)
        except PnmpcError as exc:  # built from a valid description, yet refused: say which file
            raise PnmpcError(f"{path}: {exc}") from None

    def _initial_configuration(self) -> np.ndarray:
        sc = self.description.spacecraft
        q = pin.neutral(self.pin_model)
        q[0:3] = sc.initial_position_m
        R = euler.rotation_from_euler132(np.asarray(sc.initial_euler132_rad))
        q[3:7] = pin.Quaternion(R).coeffs()
        base = pin.SE3(R, np.asarray(sc.initial_position_m, dtype=float))
        for i, (arm, sl) in enumerate(zip(self.description.arms, self.layout.arm_q, strict=True)):
            if arm.initial_q_rad is not None:
                q[sl] = arm.initial_q_rad
            pose = arm.initial_ee_pose
            if pose is None:
                continue
            target = base * pin.SE3(pin.rpy.rpyToMatrix(np.asarray(pose.rpy_rad)), np.asarray(pose.xyz_m, dtype=float))
            q = solve_arm_ik(
                self.pin_model,
                q,
                self.ee_frames[i],
                sl,
                self.layout.arm_v[i],
                target,
                arm.position_limits(),
                start_given=arm.initial_q_rad is not None,
                what=f"arms[{i}].initial_ee_pose (arm {arm.name!r})",
            )
        return q

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) of the description: initial base pose and arm angles (given or by IK), at rest."""
        return self._q0.copy(), np.zeros(self.layout.n_v)

    @property
    def has_null_space(self) -> bool:
        """Whether J (n_task x n_v) leaves joint motion that the task does not see (n_v > n_task)."""
        return self.layout.n_v > self.layout.n_task

    def create_workspace(self) -> Workspace:
        return Workspace(self)


@dataclass
class Workspace:
    """Preallocated buffers for one thread of evaluation."""

    model: RobotModel
    data: pin.Data = field(init=False)
    J: np.ndarray = field(init=False)
    Jdot: np.ndarray = field(init=False)
    mu: np.ndarray = field(init=False)
    mudot: np.ndarray = field(init=False)
    ee_rotations: np.ndarray = field(init=False)
    eye_v: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        lay = self.model.layout
        self.data = self.model.pin_model.createData()
        self.J = np.zeros((lay.n_task, lay.n_v))
        self.Jdot = np.zeros((lay.n_task, lay.n_v))
        self.mu = np.zeros(lay.n_task)
        self.mudot = np.zeros(lay.n_task)
        self.ee_rotations = np.zeros((len(lay.arm_names), 3, 3))
        self.eye_v = np.eye(lay.n_v)
        self.eye_v.flags.writeable = False


def _check_state(model: RobotModel, q: np.ndarray, v: np.ndarray | None = None) -> None:
    lay = model.layout
    if q.shape != (lay.n_q,):
        raise PnmpcError(f"q has shape {q.shape}, expected ({lay.n_q},)")
    if v is not None and v.shape != (lay.n_v,):
        raise PnmpcError(f"v has shape {v.shape}, expected ({lay.n_v},)")


def mass_matrix(model: RobotModel, ws: Workspace, q: np.ndarray) -> np.ndarray:
    """M(q) of eq 1 (the paper's G), symmetric."""
    return pin.crba(model.pin_model, ws.data, q)


def coriolis_matrix(model: RobotModel, ws: Workspace, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """C(q, v) of eq 1 (the paper's D), by the Christoffel rule, so Mdot - 2C is skew."""
    return pin.computeCoriolisMatrix(model.pin_model, ws.data, q, v)


def base_rotation(q: np.ndarray) -> np.ndarray:
    """Body-to-world rotation of the base from Pinocchio's quaternion (x y z w)."""
    return pin.Quaternion(q[6], q[3], q[4], q[5]).normalized().toRotationMatrix()


def task_kinematics(model: RobotModel, ws: Workspace, q: np.ndarray, v: np.ndarray, *, jdot: bool = True) -> None:
    """Fill ws.mu, ws.mudot, ws.J, ws.Jdot and ws.ee_rotations at (q, v).

    Base rows: Rdot_c = R v_lin; Euler rates adot = B(a)^-1 omega. Arm rows: the end
    effector's linear and angular velocity in world axes (LOCAL_WORLD_ALIGNED). With
    ``jdot=False``, ws.Jdot is left as it was: the process model's output needs the pose and
    the rate only, and the time variation is a third of the cost.
    """
    _check_state(model, q, v)
    m, d, lay = model.pin_model, ws.data, model.layout
    if jdot:
        pin.computeJointJacobiansTimeVariation(m, d, q, v)
    else:
        pin.computeJointJacobians(m, d, q)
    for fid in model.ee_frames:
        pin.updateFramePlacement(m, d, fid)
    J, Jdot = ws.J, ws.Jdot
    R = d.oMi[1].rotation  # the free flyer's placement: base to world
    r = R.tolist()
    w0, w1, w2 = omega = v[3:6].tolist()
    a, Binv, Binv_dot = euler.base_rows(r, omega)
    # Only the base's diagonal blocks of rows 0-5 are non-zero; they were zeroed at creation.
    J[0:3, 0:3] = R
    J[3:6, 3:6] = Binv
    if jdot:
        # R skew(omega): row i is the cross product of R's row i with omega.
        Jdot[0:3, 0:3] = [[x1 * w2 - x2 * w1, x2 * w0 - x0 * w2, x0 * w1 - x1 * w0] for x0, x1, x2 in r]
        Jdot[3:6, 3:6] = Binv_dot
    ws.mu[0:3] = q[0:3]
    ws.mu[3:6] = a
    for i, fid in enumerate(model.ee_frames):
        rows = lay.arm_task[i]
        J[rows] = pin.getFrameJacobian(m, d, fid, LWA)
        if jdot:
            Jdot[rows] = pin.getFrameJacobianTimeVariation(m, d, fid, LWA)
        oMf = d.oMf[fid]
        ws.ee_rotations[i] = oMf.rotation
        ws.mu[rows.start : rows.start + 3] = oMf.translation
        ws.mu[rows.start + 3 : rows.stop] = pin.log3(oMf.rotation)
    np.matmul(J, v, out=ws.mudot)


def task_jacobian(model: RobotModel, ws: Workspace, q: np.ndarray) -> np.ndarray:
    """J(q) of eq 3 (mudot = J nu); n_task x n_v."""
    task_kinematics(model, ws, q, np.zeros(model.layout.n_v))
    return ws.J


def jdot_v(model: RobotModel, ws: Workspace, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Jdot(q, v) v: the task acceleration at zero joint acceleration."""
    task_kinematics(model, ws, q, v)
    return ws.Jdot @ v


def ee_positions(model: RobotModel, ws: Workspace, q: np.ndarray) -> np.ndarray:
    """World positions of every end effector, n_arms x 3."""
    _check_state(model, q)
    pin.framesForwardKinematics(model.pin_model, ws.data, q)
    return np.array([ws.data.oMf[f].translation for f in model.ee_frames])


def task_error(layout: TaskLayout, mu: np.ndarray, mu_ref: np.ndarray) -> np.ndarray:
    """e = mu - mu_r (eq 16), with angles wrapped and end-effector orientations on SO(3).

    The orientation error is log(R R_r^T), a world-axes rotation vector, consistent with
    the angular-velocity rows of J.
    """
    e = mu - mu_ref
    e[3:6] = (e[3:6] + np.pi) % (2.0 * np.pi) - np.pi
    for rows in layout.arm_task:
        o = slice(rows.start + 3, rows.stop)
        e[o] = pin.log3(pin.exp3(mu[o]) @ pin.exp3(mu_ref[o]).T)
    return e


def kinetic_energy(model: RobotModel, ws: Workspace, q: np.ndarray, v: np.ndarray) -> float:
    return float(pin.computeKineticEnergy(model.pin_model, ws.data, q, v))


def momentum_world(model: RobotModel, ws: Workspace, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(linear momentum, angular momentum about the world origin), world axes."""
    h = pin.computeCentroidalMomentum(model.pin_model, ws.data, q, v)  # at the CoM, world axes
    com = ws.data.com[0]
    return h.linear.copy(), h.angular + np.cross(com, h.linear)


def initial_task_pose(model: RobotModel) -> np.ndarray:
    """mu at the initial configuration: where the references start and hold."""
    q0, v0 = model.initial_state()
    ws = model.create_workspace()
    task_kinematics(model, ws, q0, v0)
    return ws.mu.copy()
