"""Task-space reference trajectories: mu_r, mudot_r, mudd_r at any times.

Every reference holds all task coordinates at a hold pose (normally the initial mu) except
what it moves: one arm's end effector, in the world frame, starting from its initial pose.
Orientation entries of mu are rotation vectors (see pnmpc_core.model); their rates are the
world angular velocity and acceleration.

Kinds: ``eq23`` (the paper's circles, absolute), ``hold``, ``step``, ``circle`` (any plane,
through the initial position), ``line`` (to an offset) and ``spline`` (through timed
waypoints). Every rate is analytic: the line, the circle's start and the orientation
segments use the quintic smoothstep s(u) = 10u^3 - 15u^4 + 6u^5 (zero velocity and
acceleration at both ends); the spline is the interpolating quintic B-spline (scipy's
``make_interp_spline``, k = 5) with zero velocity and acceleration at its first and last
points, differentiated as a B-spline. test/test_references.py checks every rate against
central differences.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, cast

import numpy as np
import pinocchio as pin
from scipy.interpolate import make_interp_spline

from .errors import PnmpcError
from .model import TaskLayout
from .settings import DAY_S, SettingsValueError, check_each, check_range

Vec3 = tuple[float, float, float]
#: Offsets of a reference from the initial pose, per axis.
OFFSET_MAX_M = 10.0
ROTATION_MAX_RAD = 4.0 * math.pi
PERIOD_MIN_S, PERIOD_MAX_S = 1e-3, 1e4
WAYPOINTS_MAX = 1000


class Reference(Protocol):
    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(mu_r, mudot_r, mudd_r), each len(t) x n_task."""
        ...


@dataclass(frozen=True)
class Eq23Parameters:
    """The paper's eq 23: [x0, y0, z0, wn, wp, phi0, a] = [0.4, 0.25, 0.5, 2, 12, 1.6, 0.02].

    Centre within +-100 m, frequencies within +-1e3 rad/s, phase within +-4 pi rad, amplitude
    within +-10 m.
    """

    x0: float = 0.4
    y0: float = 0.25
    z0: float = 0.5
    wn: float = 2.0
    wp: float = 12.0
    phi0: float = 1.6
    a: float = 0.02

    def __post_init__(self) -> None:
        for name in ("x0", "y0", "z0"):
            check_range(name, getattr(self, name), -100.0, 100.0, unit="m")
        for name in ("wn", "wp"):
            check_range(name, getattr(self, name), -1e3, 1e3, unit="rad/s")
        check_range("phi0", self.phi0, -4.0 * np.pi, 4.0 * np.pi, unit="rad (4 pi)")
        check_range("a", self.a, -10.0, 10.0, unit="m")


@dataclass(frozen=True)
class CircleParameters:
    """A circle through the end effector's initial position, in the plane normal to ``normal``
    (world axes), about the centre ``initial position + centre_offset_m`` (an offset in that plane).

    ``period_s`` per turn, |period| in [1e-3, 1e4] s, negative turning the other way about
    ``normal``; the angular rate ramps up over ``ramp_s`` in [0, 1e4] s from ``start_time_s`` in
    [0, 86400] s. Offsets within +-10 m, the normal's components within +-1e3, not all zero.
    """

    centre_offset_m: Vec3 = (0.0, -0.05, 0.0)
    normal: Vec3 = (0.0, 0.0, 1.0)
    period_s: float = 2.0
    start_time_s: float = 0.0
    ramp_s: float = 0.5

    def __post_init__(self) -> None:
        check_each("centre_offset_m", self.centre_offset_m, OFFSET_MAX_M, unit="m")
        check_each("normal", self.normal, 1e3)
        n = np.asarray(self.normal, dtype=float)
        if np.linalg.norm(n) < 1e-9:
            raise SettingsValueError("normal", "must be a non-zero vector")
        c = np.asarray(self.centre_offset_m, dtype=float)
        if np.linalg.norm(c) < 1e-6:
            raise SettingsValueError("centre_offset_m", "the radius must be at least 1e-6 m")
        if abs(c @ n) > 1e-9 * np.linalg.norm(c) * np.linalg.norm(n):
            raise SettingsValueError("centre_offset_m", f"must lie in the plane normal to {list(self.normal)}")
        check_range("period_s", abs(self.period_s), PERIOD_MIN_S, PERIOD_MAX_S, unit="s (in absolute value)")
        check_range("start_time_s", self.start_time_s, 0.0, DAY_S, unit="s")
        check_range("ramp_s", self.ramp_s, 0.0, PERIOD_MAX_S, unit="s")


@dataclass(frozen=True)
class LineParameters:
    """A straight line from the initial position to ``initial + offset_m`` (world axes, within
    +-10 m), from ``start_time_s`` in [0, 86400] s over ``duration_s`` in (0, 86400] s, then a hold."""

    offset_m: Vec3 = (0.05, 0.0, 0.0)
    start_time_s: float = 0.0
    duration_s: float = 1.0

    def __post_init__(self) -> None:
        check_each("offset_m", self.offset_m, OFFSET_MAX_M, unit="m")
        check_range("start_time_s", self.start_time_s, 0.0, DAY_S, unit="s")
        check_range("duration_s", self.duration_s, 0.0, DAY_S, lo_open=True, unit="s")


@dataclass(frozen=True)
class Waypoint:
    """Where the end effector is at ``time_s`` (in (0, 86400] s): ``offset_m`` from its initial
    position (world axes, within +-10 m) and, with orientation ``slerp``, ``rotation_rpy_rad``
    applied to its initial orientation in world axes (roll-pitch-yaw, within +-4 pi rad)."""

    time_s: float
    offset_m: Vec3
    rotation_rpy_rad: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        check_range("time_s", self.time_s, 0.0, DAY_S, lo_open=True, unit="s")
        check_each("offset_m", self.offset_m, OFFSET_MAX_M, unit="m")
        check_each("rotation_rpy_rad", self.rotation_rpy_rad, ROTATION_MAX_RAD, unit="rad (4 pi)")


@dataclass(frozen=True)
class SplineParameters:
    """A smooth path from the initial pose through 1-1000 timed waypoints (times increasing), then a hold.

    Position: the interpolating quintic spline (zero velocity and acceleration at the start and
    at the last waypoint). Orientation: ``hold`` the initial one, or ``slerp`` between the
    waypoints' (each segment along the geodesic with the quintic smoothstep in time).
    """

    waypoints: tuple[Waypoint, ...] = (Waypoint(1.0, (0.05, 0.0, 0.0)),)
    orientation: Literal["hold", "slerp"] = "hold"

    def __post_init__(self) -> None:
        if not 1 <= len(self.waypoints) <= WAYPOINTS_MAX:
            raise SettingsValueError("waypoints", f"give 1 to {WAYPOINTS_MAX} waypoints, got {len(self.waypoints)}")
        for i in range(1, len(self.waypoints)):
            if self.waypoints[i].time_s <= self.waypoints[i - 1].time_s:
                raise SettingsValueError(
                    f"waypoints[{i}].time_s",
                    f"must be later than waypoints[{i - 1}].time_s = {self.waypoints[i - 1].time_s}",
                )
        if self.orientation == "hold":
            for i, w in enumerate(self.waypoints):
                if any(w.rotation_rpy_rad):
                    raise SettingsValueError(
                        f"waypoints[{i}].rotation_rpy_rad", "is not zero, but orientation is hold: use slerp"
                    )


@dataclass(frozen=True)
class ReferenceSettings:
    """Which reference the tracked arm follows; everything else holds its initial pose.

    The step's offset within +-10 m per axis, its time in [0, 86400] s (a day); each other
    kind's parameters state their own bounds.
    """

    kind: Literal["eq23", "hold", "step", "circle", "line", "spline"] = "eq23"
    arm: str = "left"
    eq23: Eq23Parameters = Eq23Parameters()
    step_offset_m: tuple[float, float, float] = (0.0, -0.05, 0.0)
    step_time_s: float = 0.5
    circle: CircleParameters = field(default_factory=CircleParameters)
    line: LineParameters = field(default_factory=LineParameters)
    spline: SplineParameters = field(default_factory=SplineParameters)

    def __post_init__(self) -> None:
        check_each("step_offset_m", self.step_offset_m, 10.0, unit="m")
        check_range("step_time_s", self.step_time_s, 0.0, DAY_S, unit="s")


class _HoldBase:
    def __init__(self, layout: TaskLayout, mu_hold: np.ndarray) -> None:
        if mu_hold.shape != (layout.n_task,):
            raise PnmpcError(f"hold pose has shape {mu_hold.shape}, expected ({layout.n_task},)")
        self.layout = layout
        self.mu_hold = mu_hold.copy()

    def _hold(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = len(t)
        zeros = np.zeros((3, n, self.layout.n_task))
        zeros[0] = self.mu_hold
        return zeros[0], zeros[1], zeros[2]


class HoldReference(_HoldBase):
    """Hold every task coordinate at ``mu_hold``."""

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._hold(np.atleast_1d(t))


class Eq23Reference(_HoldBase):
    """The paper's concentric circles (eq 23) for one arm's end-effector position."""

    def __init__(self, layout: TaskLayout, mu_hold: np.ndarray, arm: str, p: Eq23Parameters) -> None:
        super().__init__(layout, mu_hold)
        self.pos = layout.ee_position_slice(layout.arm_index(arm))
        self.p = p
        self._xy = slice(self.pos.start, self.pos.start + 2)
        self._c0 = np.array([p.x0, p.y0])
        self._phase = np.array([0.0, p.phi0])  # x, y

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        mu, mud, mudd = self._hold(t)
        p = self.p
        # x and y at once, (len(t), 2): the controller samples this at every step.
        an = p.wn * t[:, None] + self._phase
        ap = p.wp * t[:, None] + self._phase
        sn, sp = np.sin(an), np.sin(ap)
        mu[:, self._xy] = self._c0 + p.a * (sn + sp)
        mud[:, self._xy] = p.a * (p.wn * np.cos(an) + p.wp * np.cos(ap))
        mudd[:, self._xy] = -p.a * (p.wn**2 * sn + p.wp**2 * sp)
        mu[:, self.pos.start + 2] = p.z0
        return mu, mud, mudd


class StepReference(_HoldBase):
    """A position step of one end effector at ``t_step`` (zero rates: a test of transients)."""

    def __init__(self, layout: TaskLayout, mu_hold: np.ndarray, arm: str, offset: np.ndarray, t_step: float) -> None:
        super().__init__(layout, mu_hold)
        self.pos = layout.ee_position_slice(layout.arm_index(arm))
        self.offset = np.asarray(offset, dtype=float)
        self.t_step = t_step

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        mu, mud, mudd = self._hold(t)
        mu[t >= self.t_step, self.pos] += self.offset
        return mu, mud, mudd


def smoothstep(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The quintic s(u) = 10u^3 - 15u^4 + 6u^5 and its first two derivatives, u clipped to [0, 1]."""
    u = np.clip(u, 0.0, 1.0)
    s = u**3 * (10.0 - 15.0 * u + 6.0 * u**2)
    ds = 30.0 * u**2 * (1.0 - u) ** 2
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
    return s, ds, dds


class _ArmReference(_HoldBase):
    """A reference that moves one arm's end-effector pose from its initial one."""

    def __init__(self, layout: TaskLayout, mu_hold: np.ndarray, arm: str) -> None:
        super().__init__(layout, mu_hold)
        rows = layout.arm_task[layout.arm_index(arm)]
        self.pos = slice(rows.start, rows.start + 3)
        self.rot = slice(rows.start + 3, rows.stop)
        self.p0 = self.mu_hold[self.pos].copy()
        self.R0 = pin.exp3(self.mu_hold[self.rot])


class CircleReference(_ArmReference):
    """A circle in any plane through the initial position; the phase ramps up with the smoothstep."""

    def __init__(self, layout: TaskLayout, mu_hold: np.ndarray, arm: str, p: CircleParameters) -> None:
        super().__init__(layout, mu_hold, arm)
        n = np.asarray(p.normal, dtype=float)
        self.n = n / np.linalg.norm(n)
        self.centre = self.p0 + np.asarray(p.centre_offset_m, dtype=float)
        self.r0 = self.p0 - self.centre  # from the centre to the start, in the plane
        self.omega = 2.0 * np.pi / p.period_s
        self.p = p

    def phase(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """theta, theta', theta'': the rate ramps from 0 to omega over ramp_s (smoothstep)."""
        p, w = self.p, self.omega
        tau = np.maximum(t - p.start_time_s, 0.0)
        if p.ramp_s == 0.0:
            return w * tau, np.where(t >= p.start_time_s, w, 0.0), np.zeros_like(t)
        T = p.ramp_s
        u = np.clip(tau / T, 0.0, 1.0)
        s, ds, _ = smoothstep(u)
        # Integral of s over [0, u] times T: T (2.5u^4 - 3u^5 + u^6); past the ramp, linear.
        integral = T * (2.5 * u**4 - 3.0 * u**5 + u**6) + np.maximum(tau - T, 0.0)
        return w * integral, w * s, w * ds / T

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        mu, mud, mudd = self._hold(t)
        th, dth, ddth = self.phase(t)
        c, s = np.cos(th)[:, None], np.sin(th)[:, None]
        r0, b = self.r0, np.cross(self.n, self.r0)  # r(theta) = r0 cos + (n x r0) sin
        r = c * r0 + s * b
        dr = -s * r0 + c * b  # d r / d theta
        mu[:, self.pos] = self.centre + r
        mud[:, self.pos] = dth[:, None] * dr
        mudd[:, self.pos] = ddth[:, None] * dr - (dth**2)[:, None] * r
        return mu, mud, mudd


class LineReference(_ArmReference):
    """A straight line to an offset, with the smoothstep's zero end velocities and accelerations."""

    def __init__(self, layout: TaskLayout, mu_hold: np.ndarray, arm: str, p: LineParameters) -> None:
        super().__init__(layout, mu_hold, arm)
        self.offset = np.asarray(p.offset_m, dtype=float)
        self.p = p

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        mu, mud, mudd = self._hold(t)
        T = self.p.duration_s
        s, ds, dds = smoothstep((t - self.p.start_time_s) / T)
        mu[:, self.pos] = self.p0 + s[:, None] * self.offset
        mud[:, self.pos] = (ds / T)[:, None] * self.offset
        mudd[:, self.pos] = (dds / T**2)[:, None] * self.offset
        return mu, mud, mudd


class SplineReference(_ArmReference):
    """Through timed waypoints: a quintic spline in position, slerp (or hold) in orientation."""

    def __init__(self, layout: TaskLayout, mu_hold: np.ndarray, arm: str, p: SplineParameters) -> None:
        super().__init__(layout, mu_hold, arm)
        self.times = np.array([0.0] + [w.time_s for w in p.waypoints])
        points = np.array([self.p0] + [self.p0 + np.asarray(w.offset_m, dtype=float) for w in p.waypoints])
        zero = [(1, np.zeros(3)), (2, np.zeros(3))]
        # scipy takes a list of (order, value) per end; its stubs know only the named kinds.
        self.spline = make_interp_spline(self.times, points, k=5, bc_type=cast("Any", (zero, zero)))
        self.d1 = self.spline.derivative(1)
        self.d2 = self.spline.derivative(2)
        self.slerp = p.orientation == "slerp"
        self.R = [self.R0] + [pin.rpy.rpyToMatrix(np.asarray(w.rotation_rpy_rad)) @ self.R0 for w in p.waypoints]
        # Segment k turns R[k] into R[k+1] about the world axis of w_world[k], through its angle.
        self.w_world = [self.R[k] @ pin.log3(self.R[k].T @ self.R[k + 1]) for k in range(len(p.waypoints))]
        self.w_world_array = np.array(self.w_world)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        mu, mud, mudd = self._hold(t)
        tc = np.clip(t, 0.0, self.times[-1])
        moving = (t > 0.0) & (t < self.times[-1])
        mu[:, self.pos] = self.spline(tc)
        mud[:, self.pos] = np.where(moving[:, None], self.d1(tc), 0.0)
        mudd[:, self.pos] = np.where(moving[:, None], self.d2(tc), 0.0)
        if self.slerp:
            seg = np.clip(np.searchsorted(self.times, tc, side="right") - 1, 0, len(self.w_world) - 1)
            T = self.times[seg + 1] - self.times[seg]
            s, ds, dds = smoothstep((tc - self.times[seg]) / T)
            w = self.w_world_array[seg]
            mud[:, self.rot] = w * (ds / T)[:, None]
            mudd[:, self.rot] = w * (dds / T**2)[:, None]
            for i, k in enumerate(seg):
                mu[i, self.rot] = pin.log3(pin.exp3(s[i] * w[i]) @ self.R[k])
        return mu, mud, mudd


def make_reference(settings: ReferenceSettings, layout: TaskLayout, mu_hold: np.ndarray) -> Reference:
    if settings.kind == "hold":
        return HoldReference(layout, mu_hold)
    if settings.kind == "step":
        return StepReference(layout, mu_hold, settings.arm, np.asarray(settings.step_offset_m), settings.step_time_s)
    if settings.kind == "circle":
        return CircleReference(layout, mu_hold, settings.arm, settings.circle)
    if settings.kind == "line":
        return LineReference(layout, mu_hold, settings.arm, settings.line)
    if settings.kind == "spline":
        return SplineReference(layout, mu_hold, settings.arm, settings.spline)
    return Eq23Reference(layout, mu_hold, settings.arm, settings.eq23)
