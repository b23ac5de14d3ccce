"""The truth plant: the description's URDF in MuJoCo, floating in zero gravity.

The URDF from :func:`pnmpc_core.urdf.build_urdf` is loaded through ``MjSpec``, which
then adds what a URDF cannot say: a free joint on ``base_link``, the actuators (a 6-D
body-fixed wrench at the spacecraft's centre of mass and one motor per joint, each
clamped to its limit), the sensors, and the contact sphere of the sliding end effector.

The plant speaks Pinocchio's conventions at its boundary (q with quaternion x y z w, base
twist in the base frame, tau = [F_c, tau_c, joint torques]); MuJoCo's own (world-frame
free-joint linear velocity, w x y z quaternion) stay inside.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

from pnmpc_core.description import BASE_LINK, RobotDescription
from pnmpc_core.settings import check_each, check_range, load_settings
from pnmpc_core.urdf import PAYLOAD_LINK, build_urdf
from pnmpc_core.urdf_import import plant_urdf

from .errors import PlantError
from .faults import ActuatorFault, ActuatorFaults, BodyError, check_delay, is_nominal

_log = logging.getLogger("plant_sim")

_CONTACT_BIT = 2  # geoms with this contype/conaffinity bit are the only ones that touch

#: The bounds of the settings below (the command line's --payload-scale shares SCALE_MAX).
TIMESTEP_MIN_S, TIMESTEP_MAX_S = 1e-6, 0.01
SCALE_MAX = 100.0
SEED_MAX = 2**63 - 1
#: A locked joint's brake: the time constant of its joint equality.
LOCK_TIMECONST_S = 0.005
#: Sensor noise: the largest standard deviation of each unit.
_NOISE_MAX = {"rad": math.pi, "m": 10.0, "rad/s": 100.0, "m/s": 100.0, "N": 1e4}
_NOISE_UNITS = (("_rad_s", "rad/s"), ("_m_s", "m/s"), ("_rad", "rad"), ("_m", "m"), ("_n", "N"))


@dataclass(frozen=True)
class ContactSettings:
    """The payload face the end effector of ``arm`` slides on (the paper's scenario).

    Sphere radius in (0, 1] m, friction coefficient in [0, 10], time constant in [1e-5, 1] s,
    damping ratio in (0, 100].
    """

    enabled: bool = True
    arm: str = "left"
    sphere_radius_m: float = 0.01
    friction: float = 0.0  # Coulomb coefficient; 0 is frictionless sliding
    timeconst_s: float = 0.004  # MuJoCo solref: contact stiffness as a time constant
    dampratio: float = 1.0

    def __post_init__(self) -> None:
        check_range("sphere_radius_m", self.sphere_radius_m, 0.0, 1.0, lo_open=True, unit="m")
        check_range("friction", self.friction, 0.0, 10.0)
        check_range("timeconst_s", self.timeconst_s, 1e-5, 1.0, unit="s")
        check_range("dampratio", self.dampratio, 0.0, 100.0, lo_open=True)


@dataclass(frozen=True)
class NoiseSettings:
    """Standard deviations of white Gaussian sensor noise (0 switches a sensor's noise off), and
    the sensors' systematic errors.

    The seed in 0..2^63-1; standard deviations >= 0 and at most pi rad, 10 m, 100 rad/s or
    m/s, 1e4 N. ``base_attitude_rad`` is the star tracker's noise, ``base_angular_velocity_rad_s``
    the gyros', ``joint_position_rad`` the encoders', ``joint_velocity_rad_s`` the joint rates'.
    The gyros also carry a bias, ``gyro_bias_rad_s`` at t = 0 (base axes, each within +-1
    rad/s), that drifts as a random walk of ``gyro_bias_drift_rad_s_sqrt_s`` rad/s per sqrt(s)
    (at most 1). The encoders read in steps of ``encoder_resolution_rad`` (in [0, 1] rad; 0
    reads continuously), quantising the angle after its noise.
    """

    seed: int = 0
    joint_position_rad: float = 0.0
    joint_velocity_rad_s: float = 0.0
    base_position_m: float = 0.0
    base_attitude_rad: float = 0.0
    base_linear_velocity_m_s: float = 0.0
    base_angular_velocity_rad_s: float = 0.0
    ee_position_m: float = 0.0
    ee_attitude_rad: float = 0.0
    contact_force_n: float = 0.0
    gyro_bias_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_bias_drift_rad_s_sqrt_s: float = 0.0
    encoder_resolution_rad: float = 0.0

    def __post_init__(self) -> None:
        check_range("seed", self.seed, 0, SEED_MAX)
        check_each("gyro_bias_rad_s", self.gyro_bias_rad_s, 1.0, unit="rad/s")
        check_range("gyro_bias_drift_rad_s_sqrt_s", self.gyro_bias_drift_rad_s_sqrt_s, 0.0, 1.0, unit="rad/s/sqrt(s)")
        check_range("encoder_resolution_rad", self.encoder_resolution_rad, 0.0, 1.0, unit="rad")
        for name in self.__dataclass_fields__:
            if name not in ("seed", "gyro_bias_rad_s", "gyro_bias_drift_rad_s_sqrt_s", "encoder_resolution_rad"):
                unit = next(u for suffix, u in _NOISE_UNITS if name.endswith(suffix))
                check_range(name, getattr(self, name), 0.0, _NOISE_MAX[unit], unit=unit, what="a standard deviation")


@dataclass(frozen=True)
class PerturbationSettings:
    """Scale factors that make the plant differ from the nominal model.

    ``link_mass`` scales a link's mass and its inertia together (same shape, denser). Every
    factor in (0, 100]. ``bodies`` sets any body's mass, inertia and centre of mass apart
    (:class:`plant_sim.faults.BodyError`), on top of the factors above.
    """

    payload_mass: float = 1.0
    payload_inertia: float = 1.0
    link_mass: dict[str, float] = field(default_factory=dict)
    bodies: dict[str, BodyError] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("payload_mass", "payload_inertia"):
            check_range(name, getattr(self, name), 0.0, SCALE_MAX, lo_open=True, what="a scale factor")
        for link, f in self.link_mass.items():
            check_range(f"link_mass.{link}", f, 0.0, SCALE_MAX, lo_open=True, what="a scale factor")

    @property
    def is_nominal(self) -> bool:
        return (
            self.payload_mass == 1.0
            and self.payload_inertia == 1.0
            and all(f == 1.0 for f in self.link_mass.values())
            and all(is_nominal(b) for b in self.bodies.values())
        )


@dataclass(frozen=True)
class PlantSettings:
    """``config/plant.yaml``: the simulator's step, integrator, contact, noise, perturbation,
    actuator faults and command delay.

    The step in [1e-6, 0.01] s; the command delay in 0..1000 control samples; the nested
    settings state their own bounds.
    """

    timestep_s: float = 0.0005
    integrator: Literal["RK4", "implicitfast", "Euler"] = "RK4"
    contact: ContactSettings = field(default_factory=ContactSettings)
    noise: NoiseSettings = field(default_factory=NoiseSettings)
    perturbation: PerturbationSettings = field(default_factory=PerturbationSettings)
    faults: tuple[ActuatorFault, ...] = ()
    command_delay_samples: int = 0

    def __post_init__(self) -> None:
        check_range("timestep_s", self.timestep_s, TIMESTEP_MIN_S, TIMESTEP_MAX_S, unit="s")
        check_delay(self.command_delay_samples)


def load_plant_settings(path: str | Path) -> PlantSettings:
    return load_settings(PlantSettings, path)


@dataclass
class Measurement:
    """What the plant's sensors report at time t (Pinocchio conventions, world = orbital frame)."""

    t: float
    joint_position: np.ndarray  # encoders, rad
    joint_velocity: np.ndarray  # rad/s
    base_position: np.ndarray  # m, world
    base_quaternion: np.ndarray  # x y z w, body to world (star tracker)
    base_linear_velocity: np.ndarray  # m/s, base frame
    base_angular_velocity: np.ndarray  # rad/s, base frame (gyros)
    ee_position: np.ndarray  # n_arms x 3, world
    ee_quaternion: np.ndarray  # n_arms x 4, x y z w
    contact_force: np.ndarray  # force of the payload on the end effector, world, N
    in_contact: bool

    def q(self) -> np.ndarray:
        """Pinocchio's q from the measurement."""
        return np.concatenate([self.base_position, self.base_quaternion, self.joint_position])

    def v(self) -> np.ndarray:
        """Pinocchio's v from the measurement."""
        return np.concatenate([self.base_linear_velocity, self.base_angular_velocity, self.joint_velocity])


def _quat_xyzw_to_wxyz(qx: np.ndarray) -> np.ndarray:
    return np.array([qx[3], qx[0], qx[1], qx[2]])


def _quat_wxyz_to_xyzw(qw: np.ndarray) -> np.ndarray:
    return np.array([qw[1], qw[2], qw[3], qw[0]])


def _rotation_wxyz(qw: np.ndarray) -> np.ndarray:
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, qw)
    return R.reshape(3, 3)


def build_spec(description: RobotDescription, settings: PlantSettings, joint_order: Sequence[str]) -> mujoco.MjSpec:
    """The MuJoCo model of the description, ready to compile; actuators in tau's order.

    Meshes MuJoCo cannot load (DAE) are left out, with a warning: they are looks only, the
    dynamics come from the URDF's ``<inertial>``, and only the declared contact collides.
    """
    urdf, skipped = plant_urdf(build_urdf(description))
    if skipped:
        _log.warning(
            "the plant leaves out %d mesh(es) MuJoCo cannot load (dynamics come from <inertial>): %s",
            len(skipped),
            ", ".join(sorted(set(skipped))),
        )
    spec = mujoco.MjSpec.from_string(urdf)
    spec.modelname = "pnmpc_plant"
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.timestep = settings.timestep_s
    spec.option.integrator = {
        "RK4": mujoco.mjtIntegrator.mjINT_RK4,
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
        "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    }[settings.integrator]
    base = spec.body(BASE_LINK)
    base.add_freejoint(name="base_free")
    base_site = base.add_site(name="base_site")
    for geom in spec.geoms:  # the prisms are for looking at; only the contact pair collides
        geom.contype = 0
        geom.conaffinity = 0

    pert = settings.perturbation
    for link, f in pert.link_mass.items():
        body = spec.body(link)
        if body is None:
            raise PlantError(f"perturbation.link_mass: no link named {link!r}")
        body.mass *= f
        body.fullinertia = np.asarray(body.fullinertia) * f
    if description.payload is not None:
        pl = spec.body(PAYLOAD_LINK)
        pl.mass *= pert.payload_mass
        pl.fullinertia = np.asarray(pl.fullinertia) * pert.payload_inertia
    elif not (pert.payload_mass == 1.0 and pert.payload_inertia == 1.0):
        raise PlantError("perturbation: the description has no payload to perturb")
    for name, err in pert.bodies.items():
        body = spec.body(name)
        if body is None or name == "world" or not body.explicitinertial:
            massive = [b.name for b in spec.bodies if b.name != "world" and b.explicitinertial]
            raise PlantError(f"perturbation.bodies: no body with mass named {name!r} (bodies: {', '.join(massive)})")
        body.mass *= err.mass
        body.fullinertia = np.asarray(body.fullinertia) * err.inertia
        body.ipos = np.asarray(body.ipos) + np.asarray(err.com_offset_m)

    c = settings.contact
    if c.enabled:
        if description.payload is None:
            raise PlantError("contact.enabled: the description has no payload to slide on")
        names = [a.name for a in description.arms]
        if c.arm not in names:
            raise PlantError(f"contact.arm: no arm named {c.arm!r} (arms: {', '.join(names)})")
        # MuJoCo mixes the two geoms' contact parameters (max condim, max friction): set both.
        contact_params = {
            "condim": 1 if c.friction == 0.0 else 3,
            "friction": [c.friction, 0.0, 0.0],
            "solref": [c.timeconst_s, c.dampratio],
        }
        for g in spec.geoms:
            if g.parent.name == PAYLOAD_LINK:
                g.conaffinity = _CONTACT_BIT
                for attr, val in contact_params.items():
                    setattr(g, attr, val)
        ee = spec.body(f"{c.arm}_ee")
        ee.add_geom(
            name="contact_sphere",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[c.sphere_radius_m, 0, 0],
            pos=[0.0, 0.0, -c.sphere_radius_m],  # its tip is the end-effector point
            contype=_CONTACT_BIT,
            conaffinity=0,
            mass=0.0,
            **contact_params,
        )

    limits = description.torque_limits(joint_order).copy()
    for i, fault in enumerate(settings.faults):  # a motor that gives more than commanded
        if fault.kind == "joint_scaled" and fault.scale > 1.0 and fault.target in joint_order:
            limits[6 + list(joint_order).index(fault.target)] *= fault.scale
        if fault.kind == "joint_locked":  # the brake: a joint equality, switched on at from_s
            if spec.joint(fault.target) is None:
                raise PlantError(f"faults[{i}].target: joint_locked needs a joint, got {fault.target!r}")
            spec.add_equality(
                name=f"lock_{fault.target}",
                type=mujoco.mjtEq.mjEQ_JOINT,
                name1=fault.target,
                active=False,
                solref=[LOCK_TIMECONST_S, 1.0],
            )
    labels = ["fx", "fy", "fz", "tx", "ty", "tz"]
    for k in range(6):
        spec.add_actuator(
            name=f"base_{labels[k]}",
            trntype=mujoco.mjtTrn.mjTRN_SITE,
            target=base_site.name,
            gear=np.eye(6)[k],
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            ctrlrange=[-limits[k], limits[k]],
        )
    for k, joint in enumerate(joint_order):
        spec.add_actuator(
            name=f"{joint}_motor",
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            target=joint,
            gear=[1, 0, 0, 0, 0, 0],
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            ctrlrange=[-limits[6 + k], limits[6 + k]],
        )
    for j in spec.joints:  # the URDF's stops never bind in free flight; keep the dynamics pure
        if j.type in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
            # A URDF's <dynamics damping friction> is not in Pinocchio's model: the plant is the same rigid bodies.
            j.damping = np.zeros_like(j.damping)
            j.frictionloss = 0.0
    return spec


def _mujoco_warning(text: str) -> None:
    _log.warning("MuJoCo: %s", text)


class Plant:
    """A fixed-step MuJoCo simulation of the robot. Deterministic for a given noise seed."""

    def __init__(
        self,
        description: RobotDescription,
        settings: PlantSettings | None = None,
        *,
        joint_order: Sequence[str] | None = None,
    ) -> None:
        """``joint_order`` is the order of the joints in q, v and tau (``RobotModel.layout``)."""
        self.description = description
        self.settings = settings or PlantSettings()
        known = description.joint_names()
        joint_names = list(known if joint_order is None else joint_order)
        if sorted(joint_names) != sorted(known):
            raise PlantError(f"joint_order {joint_names} is not a permutation of the description's joints")
        self.joint_names = tuple(joint_names)
        try:
            self.model = build_spec(description, self.settings, joint_names).compile()
        except ValueError as exc:  # MuJoCo's compiler errors
            raise PlantError(f"MuJoCo rejected the model: {exc}") from None
        self.data = mujoco.MjData(self.model)
        # MuJoCo's default handler appends every warning to MUJOCO_LOG.TXT in the working
        # directory; divergence is reported by step() anyway, so its text goes to logging.
        mujoco.set_mju_user_warning(_mujoco_warning)
        m = self.model
        self.n_joints = description.n_joints
        jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in joint_names]
        self._qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self._dadr = np.array([m.jnt_dofadr[j] for j in jids])
        self._base_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, BASE_LINK)
        self._ee_bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, a.ee_frame) for a in description.arms]
        self._sphere = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "contact_sphere")
        self.tau_limits = description.torque_limits(joint_names)
        self._rng = np.random.default_rng(self.settings.noise.seed)
        self.applied_tau = np.zeros(6 + self.n_joints)
        self._forward_done = False
        s = self.settings
        self._actuators: ActuatorFaults | None = None
        if s.faults or s.command_delay_samples:
            self._actuators = ActuatorFaults(s.faults, joint_names, self.tau_limits, s.command_delay_samples)
        self._locks = [
            (
                f,
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"lock_{f.target}"),
                self._qadr[joint_names.index(f.target)],
            )
            for f in s.faults
            if f.kind == "joint_locked"
        ]
        self._gyro_bias = np.array(s.noise.gyro_bias_rad_s, dtype=float)
        self._bias_t: float | None = None

    # ---- state, in Pinocchio's conventions -------------------------------------------------

    @property
    def t(self) -> float:
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def reset(self, q: np.ndarray, v: np.ndarray, t: float = 0.0) -> None:
        """Set the state from Pinocchio's (q, v); the noise generator restarts from its seed."""
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        if q.shape != (7 + self.n_joints,) or v.shape != (6 + self.n_joints,):
            raise PlantError(f"reset: q {q.shape} and v {v.shape} do not fit {self.n_joints} joints")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise PlantError("reset: q and v must be finite")
        mujoco.mj_resetData(self.model, self.data)
        d = self.data
        d.time = t
        quat = _quat_xyzw_to_wxyz(q[3:7])
        quat /= np.linalg.norm(quat)
        d.qpos[0:3] = q[0:3]
        d.qpos[3:7] = quat
        d.qpos[self._qadr] = q[7:]
        R = _rotation_wxyz(quat)
        d.qvel[0:3] = R @ v[0:3]  # MuJoCo's free joint: linear velocity in world axes
        d.qvel[3:6] = v[3:6]  # angular velocity in the body frame, as Pinocchio
        d.qvel[self._dadr] = v[6:]
        self.applied_tau[:] = 0.0
        self._rng = np.random.default_rng(self.settings.noise.seed)
        self._forward_done = False
        if self._actuators is not None:
            self._actuators.reset()
        self._gyro_bias = np.array(self.settings.noise.gyro_bias_rad_s, dtype=float)
        self._bias_t = None

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The true (q, v) in Pinocchio's conventions."""
        d = self.data
        quat = d.qpos[3:7]
        R = _rotation_wxyz(quat)
        q = np.concatenate([d.qpos[0:3], _quat_wxyz_to_xyzw(quat), d.qpos[self._qadr]])
        v = np.concatenate([R.T @ d.qvel[0:3], d.qvel[3:6], d.qvel[self._dadr]])
        return q, v

    # ---- stepping ---------------------------------------------------------------------------

    def set_command(self, tau: np.ndarray) -> np.ndarray:
        """Hold tau (Pinocchio order) until changed; returns what the actuators apply (clamped)."""
        tau = np.asarray(tau, dtype=float)
        if tau.shape != self.applied_tau.shape:
            raise PlantError(f"command has shape {tau.shape}, expected {self.applied_tau.shape}")
        if not np.all(np.isfinite(tau)):
            raise PlantError("command is not finite")
        if self._actuators is None:
            self.applied_tau[:] = np.clip(tau, -self.tau_limits, self.tau_limits)
        else:  # delay, faults and lowered saturation (plant_sim.faults)
            half = 0.5 * self.timestep
            self.applied_tau[:] = self._actuators.apply(tau, self.t, half)
            for f, eq, adr in self._locks:
                if not self.data.eq_active[eq] and self.t + half >= f.from_s:
                    self.model.eq_data[eq, 0] = self.data.qpos[adr] - self.model.qpos0[adr]
                    self.data.eq_active[eq] = 1
        self.data.ctrl[:] = self.applied_tau
        return self.applied_tau

    def step(self, n: int = 1) -> None:
        """Advance n fixed steps under the held command.

        MuJoCo answers a diverging simulation by resetting the state and warning; that would
        silently put the robot back at its start, so it is an error here instead.
        """
        before = self._instability_warnings()
        for _ in range(n):
            mujoco.mj_step(self.model, self.data)
        self._forward_done = False
        if self._instability_warnings() != before or not np.all(np.isfinite(self.data.qvel)):
            raise PlantError(f"the simulation diverged at t = {self.t:.4f} s (non-finite or huge state)")

    def _instability_warnings(self) -> int:
        w = self.data.warning
        return sum(
            w[k].number
            for k in (
                mujoco.mjtWarning.mjWARN_BADQPOS,
                mujoco.mjtWarning.mjWARN_BADQVEL,
                mujoco.mjtWarning.mjWARN_BADQACC,
            )
        )

    def forward_acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Pinocchio's a = dv/dt at (q, v, tau), computed by MuJoCo (for cross-checks)."""
        self.reset(q, v, self.t)
        self.set_command(tau)
        mujoco.mj_forward(self.model, self.data)
        d = self.data
        R = _rotation_wxyz(d.qpos[3:7])
        v_lin = R.T @ d.qvel[0:3]
        omega = d.qvel[3:6]
        # v_lin = R^T v_world, so dv_lin/dt = R^T a_world - omega x v_lin.
        a_lin = R.T @ d.qacc[0:3] - np.cross(omega, v_lin)
        return np.concatenate([a_lin, d.qacc[3:6], d.qacc[self._dadr]])

    # ---- sensors ----------------------------------------------------------------------------

    def _forward(self) -> None:
        if not self._forward_done:
            mujoco.mj_forward(self.model, self.data)
            self._forward_done = True

    def contact_force(self) -> np.ndarray:
        """Force of the payload on the sliding end effector, world axes (0 without contact)."""
        self._forward()
        total = np.zeros(3)
        if self._sphere < 0:
            return total
        d, m = self.data, self.model
        f6 = np.zeros(6)
        for i in range(d.ncon):
            con = d.contact[i]
            if self._sphere not in (con.geom1, con.geom2):
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            # f6 is in the contact frame (rows of con.frame), acting on geom2 from geom1.
            fw = con.frame.reshape(3, 3).T @ f6[:3]
            total += fw if con.geom2 == self._sphere else -fw
        return total

    def measure(self) -> Measurement:
        """Read every sensor at the current state, with the configured noise."""
        self._forward()
        q, v = self.state()
        d, n = self.data, self.settings.noise
        rng = self._rng
        ee_pos = np.array([d.xpos[b] for b in self._ee_bodies])
        ee_quat = np.array([_quat_wxyz_to_xyzw(d.xquat[b]) for b in self._ee_bodies])
        force = self.contact_force()
        in_contact = bool(np.any(force != 0.0))

        def noisy(x: np.ndarray, sigma: float) -> np.ndarray:
            return x + rng.normal(0.0, sigma, x.shape) if sigma > 0 else x.copy()

        def noisy_quat(qx: np.ndarray, sigma: float) -> np.ndarray:
            if sigma <= 0:
                return qx.copy()
            dq = np.zeros(4)
            mujoco.mju_axisAngle2Quat(dq, *_axis_angle(rng.normal(0.0, sigma, 3)))
            out = np.zeros(4)
            mujoco.mju_mulQuat(out, _quat_xyzw_to_wxyz(qx), dq)
            return _quat_wxyz_to_xyzw(out)

        meas = Measurement(  # the draws in this order, so that a seed gives what it always gave
            t=self.t,
            joint_position=noisy(q[7:], n.joint_position_rad),
            joint_velocity=noisy(v[6:], n.joint_velocity_rad_s),
            base_position=noisy(q[0:3], n.base_position_m),
            base_quaternion=noisy_quat(q[3:7], n.base_attitude_rad),
            base_linear_velocity=noisy(v[0:3], n.base_linear_velocity_m_s),
            base_angular_velocity=noisy(v[3:6], n.base_angular_velocity_rad_s),
            ee_position=noisy(ee_pos, n.ee_position_m),
            ee_quaternion=np.array([noisy_quat(x, n.ee_attitude_rad) for x in ee_quat]),
            contact_force=noisy(force, n.contact_force_n),
            in_contact=in_contact,
        )
        if n.encoder_resolution_rad > 0:
            res = n.encoder_resolution_rad
            meas.joint_position = np.round(meas.joint_position / res) * res
        if n.gyro_bias_drift_rad_s_sqrt_s > 0:  # the bias walks between two readings
            if self._bias_t is not None and self.t > self._bias_t:
                sigma = n.gyro_bias_drift_rad_s_sqrt_s * math.sqrt(self.t - self._bias_t)
                self._gyro_bias += rng.normal(0.0, sigma, 3)
            self._bias_t = self.t
        if n.gyro_bias_drift_rad_s_sqrt_s > 0 or any(n.gyro_bias_rad_s):
            meas.base_angular_velocity = meas.base_angular_velocity + self._gyro_bias
        return meas

    @property
    def gyro_bias(self) -> np.ndarray:
        """The gyros' bias now (base axes, rad/s): the truth, for tests and logs."""
        return self._gyro_bias.copy()


def _axis_angle(rotvec: np.ndarray) -> tuple[np.ndarray, float]:
    angle = float(np.linalg.norm(rotvec))
    if angle == 0.0:
        return np.array([1.0, 0.0, 0.0]), 0.0
    return rotvec / angle, angle
