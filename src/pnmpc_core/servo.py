"""The servo: the PNMPC's input at the loop rate, from the latest plan and the measured state.

PNMPC's input is F = F_s(x) + du (eq 22a). The QP decides du; F_s, the terminal law, only needs
the task dynamics at the state. So the MPC may solve at its own rate and publish its plan
(:class:`pnmpc_core.plan.Plan`), while the servo, next to the actuators, gives at every tick

    tau = J^T (F_s(x(t)) + du_plan(t)) + N^T tau_0,     tau_0 = -k_N M nu,

clipped to the actuator limits and then, when the controller's variant imposes it, projected
onto the passivity constraint (eq 15 on the applied input, the constraint the controller
imposes on its first move):

    w^T z <= -rho z^T z - nu_p w^T w,   z = edot,   w = F - F_s - K_d z,   F = Jbar^T tau.

With nu_p = 0 this is one half-space a^T tau <= b in the torque (a = Jbar z), and the servo takes
the point of {|tau| <= limits} and that half-space nearest the unclipped command (distances
measured in fractions of each actuator's limit): the constraint then holds at every tick, not
only at the MPC's samples. If the clipped command already meets it, it is applied as it is.
With nu_p > 0 the ball is cut by supporting planes, as the controller does, and what a cut
leaves outside is pulled back along the segment to the clipped F_s.

Where no torque within the limits meets the constraint (F_s itself far beyond them), the servo
applies the safe command (pnmpc_core.safety: rate damping within the limits), flagged.

A plan older than its horizon (or none, or one from the future) gives F_s alone, flagged; F_s
keeps the last plan's bias estimate a_b, as the controller's own fallback does.

A late plan is played from the tick the servo takes it, not from its stamp: block 0, the move
the MPC wants applied first, comes first. Counted from the stamp, a plan that arrives k ticks
late skips its first k moves, and its later blocks, planned for the state those moves lead
to, act on a state that never had them. In the offline split loop (500 Hz, blocks of 2, 2 and
6 ticks) plans 1-4 ticks late then track 57x worse than lockstep, and a steady 2 ticks of delay
loses the track; played from when it is taken, the same plans track as lockstep does
(``test_servo``, docs/performance.md). Staleness is still told by the stamp.

The pieces are kept the Pinocchio way: :class:`Servo` holds the constants (gains, limits,
reference), :class:`ServoWorkspace` the buffers and counters of one loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .controller import ControllerSettings, GainSettings
from .errors import PnmpcError
from .model import RobotModel, Workspace, task_error
from .plan import Plan
from .reference import Reference
from .safety import safe_damping_torque
from .settings import check_range
from .task_space import task_dynamics

#: How far inside the half-space a projection aims, relative to its terms' size: roundoff of
#: Jbar^T tau must not carry the projected point back out.
PROJECTION_INSET = 1e-12
#: A violation up to this fraction of the constraint's terms' size is roundoff (the QP's own
#: answer, mended to 1e-12 by the controller, carried through Jbar^T J^T): left as it is, ten
#: times inside what counts as a violation (plant_sim.scenario.metrics, 1e-9).
ROUNDOFF_REL = 1e-10
#: An applied input violates eq 15 when its margin is below this fraction of its terms' size (the
#: project's one definition: plant_sim.scenario.metrics.passivity_violations).
VIOLATION_REL = 1e-9
#: The oldest plan a servo may be told to use, whatever the horizon (s).
MAX_PLAN_AGE_MAX_S = 10.0


@dataclass(frozen=True)
class ServoSettings:
    """max_plan_age_s in [0, 10] s (0: the plan's own horizon, Np Ts); in the suite, plant_simulator's
    ``servo_max_plan_age_s``."""

    max_plan_age_s: float = 0.0

    def __post_init__(self) -> None:
        check_range("max_plan_age_s", self.max_plan_age_s, 0.0, MAX_PLAN_AGE_MAX_S, unit="s")


@dataclass
class ServoDiagnostics:
    """One tick's housekeeping."""

    t: float = 0.0
    plan_age_s: float = math.nan  # t minus the plan's stamp (nan: no plan)
    stale: bool = False  # no usable plan: F_s alone
    stale_reason: str = ""
    block: int = -1  # the plan block applied (-1: none)
    saturated: bool = False  # the command was clipped to the actuator limits
    projected: bool = False  # moved onto the passivity constraint
    infeasible: bool = False  # no torque within the limits meets the constraint (the safe command is applied)
    constraint_imposed: bool = False
    supply_rate: float = 0.0  # w^T z of the applied input
    passivity_margin: float = 0.0  # (-rho z^T z - nu_p w^T w) - w^T z: >= 0 when it holds
    passivity_scale: float = 0.0


@dataclass
class ServoOutput:
    tau: np.ndarray  # what the plant is asked to apply: within the limits
    F: np.ndarray  # the task force it applies (Jbar^T tau)
    F_s: np.ndarray
    du: np.ndarray  # the plan's du at this tick (zero when stale)
    e: np.ndarray
    edot: np.ndarray
    diagnostics: ServoDiagnostics


@dataclass
class ServoWorkspace:
    """The buffers and counters of one servo loop (one per thread)."""

    model_ws: Workspace
    du_zero: np.ndarray
    ticks: int = 0
    stale_ticks: int = 0  # fallbacks to F_s alone
    projections: int = 0
    infeasible_ticks: int = 0
    saturated_ticks: int = 0
    violations: int = 0  # applied inputs with eq 15 violated beyond VIOLATION_REL (only when infeasible)
    counts_by_reason: dict[str, int] = field(default_factory=dict)


def _sqrt_eigs_min(A: np.ndarray) -> float:
    return float(np.linalg.eigvalsh(A)[0])


class Servo:
    """The constants of the servo: the controller's gains, passivity indices and limits, and the reference.

    Built from the same :class:`ControllerSettings` as the controller that makes the plans, so
    that its F_s is the controller's F_s.
    """

    def __init__(
        self,
        model: RobotModel,
        controller_settings: ControllerSettings,
        reference: Reference,
        settings: ServoSettings | None = None,
    ) -> None:
        self.model = model
        self.controller_settings = controller_settings
        self.settings = settings if settings is not None else ServoSettings()
        self.reference = reference
        self.n = model.layout.n_task
        ws = model.create_workspace()
        q0, v0 = model.initial_state()
        self.Lambda0 = task_dynamics(model, ws, q0, v0).Lambda
        self.imposes_passivity = controller_settings.variant in ("pnmpc", "pnmpc1")
        self.passivity = controller_settings.passivity
        self.limits = model.torque_limits
        self.set_gains(controller_settings.gains)

    def set_gains(self, gains: GainSettings) -> None:
        """F_s's gains (R = omega^2 Lambda0, K_d = 2 zeta omega Lambda0) and k_N, from the next tick on."""
        R = gains.omega**2 * self.Lambda0
        K_d = 2.0 * gains.zeta * gains.omega * self.Lambda0
        p = self.passivity
        if _sqrt_eigs_min(K_d - p.nu_p * K_d @ K_d - p.rho * np.eye(self.n)) < 0:
            raise PnmpcError(
                f"servo: rho = {p.rho} and nu_p = {p.nu_p} exclude the terminal law F_s itself "
                "(need K_d - nu_p K_d^2 >= rho I)"
            )
        self.gains, self.R, self.K_d = gains, R, K_d

    def create_workspace(self) -> ServoWorkspace:
        return ServoWorkspace(model_ws=self.model.create_workspace(), du_zero=np.zeros(self.n))

    def max_age_s(self, plan: Plan) -> float:
        return self.settings.max_plan_age_s if self.settings.max_plan_age_s > 0 else plan.horizon_s

    def step(
        self,
        ws: ServoWorkspace,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        plan: Plan | None,
        *,
        taken_at: float | None = None,
    ) -> ServoOutput:
        """The input at time ``t`` and state (q, v) under ``plan`` (None: F_s alone).

        ``taken_at``: the first tick the plan was applied at (None: its stamp). The blocks are
        counted from there, so that a plan that comes late is played from its first move on
        instead of from the block its stamp points to (see the module's note on late plans);
        whether it is stale is still told by its age, t minus its stamp.
        """
        lay = self.model.layout
        td = task_dynamics(self.model, ws.model_ws, q, v)
        diag = ServoDiagnostics(t=t, constraint_imposed=self.imposes_passivity)
        du = ws.du_zero
        a_b = ws.du_zero
        reason = ""
        if plan is None:
            reason = "no plan"
        else:
            if plan.du.shape[1] != self.n:
                raise PnmpcError(f"servo: the plan has {plan.du.shape[1]} task coordinates, the robot {self.n}")
            age = t - plan.t
            diag.plan_age_s = age
            a_b = plan.a_b  # the bias estimate holds even when the plan's du no longer does
            block = plan.block_at(t if taken_at is None else plan.t + max(0.0, t - taken_at))
            if age < -1e-9 * plan.sample_time_s:
                reason = "plan from the future"
            elif block is None or age >= self.max_age_s(plan) - 1e-9 * plan.sample_time_s:
                reason = "plan older than its horizon"
            else:
                diag.block = block
                du = plan.du[block]
        if reason:
            diag.stale, diag.stale_reason = True, reason
            ws.stale_ticks += 1
            ws.counts_by_reason[reason] = ws.counts_by_reason.get(reason, 0) + 1
        mu_r, mud_r, mudd_r = self.reference.sample(np.array([t]))
        e = task_error(lay, td.mu, mu_r[0])
        edot = td.mudot - mud_r[0]
        # term for term as the controller forms it, so that the two agree to roundoff
        F_ff = (mudd_r[:1] - a_b) @ td.Lambda + mud_r[:1] @ td.Gamma.T + td.eta_N
        F_s = F_ff[0] - self.R @ e - self.K_d @ edot
        tau0 = -self.gains.null_space_damping * (td.M @ td.v)
        tau_cmd = td.J.T @ (F_s + du) + td.N.T @ tau0
        lim = self.limits
        tau = np.clip(tau_cmd, -lim, lim)
        diag.saturated = bool(np.any(np.abs(tau_cmd) > lim * (1.0 + 1e-6)))
        JbT = td.Jbar.T
        z = edot
        c = F_s + self.K_d @ z  # w = Jbar^T tau - c
        p = self.passivity
        zz = float(z @ z)
        if self.imposes_passivity and zz > 1e-24:
            tau, diag.projected, diag.infeasible = self._impose(
                tau, tau_cmd, td.Jbar, JbT, z, c, F_s, td.J.T, td.N.T @ tau0
            )
            if diag.infeasible:  # no torque within the limits meets eq 15: the safe command, which removes energy
                tau = np.clip(safe_damping_torque(td.M, td.v, lim), -lim, lim)  # to the ulp
        F = JbT @ tau
        w = F - c
        wz, ww = float(w @ z), float(w @ w)
        diag.supply_rate = wz
        diag.passivity_margin = (-p.rho * zz - p.nu_p * ww) - wz
        diag.passivity_scale = math.sqrt(zz * ww) + p.rho * zz + p.nu_p * ww
        ws.ticks += 1
        ws.projections += diag.projected
        ws.infeasible_ticks += diag.infeasible
        ws.saturated_ticks += diag.saturated
        ws.violations += diag.constraint_imposed and diag.passivity_margin < -VIOLATION_REL * diag.passivity_scale
        return ServoOutput(tau=tau, F=F, F_s=F_s, du=np.array(du), e=e, edot=edot, diagnostics=diag)

    # ---- the projection ----------------------------------------------------------------------

    def _g(self, JbT: np.ndarray, tau: np.ndarray, z: np.ndarray, c: np.ndarray) -> tuple[float, float]:
        """(g, scale): g = nu_p w^T w + z^T w + rho z^T z <= 0 is the constraint, at torque tau."""
        p = self.passivity
        w = JbT @ tau - c
        ww, zz = float(w @ w), float(z @ z)
        return p.nu_p * ww + float(z @ w) + p.rho * zz, math.sqrt(zz * ww) + p.rho * zz + p.nu_p * ww

    def _impose(
        self,
        tau: np.ndarray,
        tau_cmd: np.ndarray,
        Jbar: np.ndarray,
        JbT: np.ndarray,
        z: np.ndarray,
        c: np.ndarray,
        F_s: np.ndarray,
        JT: np.ndarray,
        tau_null: np.ndarray,
    ) -> tuple[np.ndarray, bool, bool]:
        """(tau, projected, infeasible): if the clipped command ``tau`` is outside the constraint,
        the point of the limits and the constraint nearest the unclipped ``tau_cmd``."""
        p = self.passivity
        g, scale = self._g(JbT, tau, z, c)
        if g <= ROUNDOFF_REL * scale:
            return tau, False, False
        lim = self.limits
        start = tau_cmd
        current = tau
        cuts = 1 if p.nu_p == 0.0 else p.cuts
        for _ in range(cuts):
            w_at = JbT @ current - c
            grad = z + 2.0 * p.nu_p * w_at  # gradient of g in w
            # g(w_at) + grad^T (w - w_at) <= 0 with w = Jbar^T tau - c: a^T tau <= b
            a = Jbar @ grad
            b = float(grad @ (w_at + c)) - g
            b -= PROJECTION_INSET * (scale + abs(b))
            current, feasible = project_box_halfspace(start, lim, a, b)
            if not feasible:
                return current, True, True
            g, scale = self._g(JbT, current, z, c)
            if g <= 0.0:
                return current, True, False
        # nu_p > 0 and the cuts left it outside the ball: back along the segment to F_s clipped.
        tau_s = np.clip(JT @ F_s + tau_null, -lim, lim)
        g_s, _ = self._g(JbT, tau_s, z, c)
        if g_s > 0.0:
            return current, True, True
        # g is quadratic along tau_s + s (current - tau_s): g(s) = A s^2 + B s + g_s
        dF = JbT @ (current - tau_s)
        w_s = JbT @ tau_s - c
        A = p.nu_p * float(dF @ dF)
        B = float(dF @ (2.0 * p.nu_p * w_s + z))
        disc = B * B - 4.0 * A * g_s
        s = (-B + math.sqrt(max(disc, 0.0))) / (2.0 * A) if A > 0 else 0.0
        s = min(1.0, max(0.0, s)) * (1.0 - 1e-9)
        return tau_s + s * (current - tau_s), True, False


def project_box_halfspace(x: np.ndarray, lim: np.ndarray, a: np.ndarray, b: float) -> tuple[np.ndarray, bool]:
    """The point of {|y| <= lim} and {a^T y <= b} nearest x, distances in fractions of lim.

    In s = y / lim the KKT point is s(lam) = clip(s_x - lam a_s, -1, 1) with a_s = a lim, and
    phi(lam) = a_s^T s(lam) is non-increasing and linear between the lam at which components
    saturate: the smallest lam with phi(lam) <= b is found exactly among those breakpoints.
    Returns (y, feasible); when the intersection is empty, y is the box's point nearest the
    half-space (as lam grows without bound).
    """
    s_x = x / lim
    a_s = a * lim
    s0 = np.clip(s_x, -1.0, 1.0)
    phi0 = float(a_s @ s0)
    if phi0 <= b:
        return lim * s0, True
    nz = a_s != 0.0
    s_inf = s0.copy()
    s_inf[nz] = -np.sign(a_s[nz])
    if float(a_s @ s_inf) > b:
        return lim * s_inf, False
    an = a_s[nz]
    bps = np.concatenate([(s_x[nz] - 1.0) / an, (s_x[nz] + 1.0) / an])
    bps = np.unique(bps[bps > 0.0])
    S = np.clip(s_x[None, :] - bps[:, None] * a_s[None, :], -1.0, 1.0)
    phi = S @ a_s
    k = int(np.argmax(phi <= b))  # the first breakpoint at or past the half-space (one exists)
    lam_lo, phi_lo = (0.0, phi0) if k == 0 else (float(bps[k - 1]), float(phi[k - 1]))
    lam_hi, phi_hi = float(bps[k]), float(phi[k])
    lam = lam_hi if phi_lo == phi_hi else lam_lo + (phi_lo - b) * (lam_hi - lam_lo) / (phi_lo - phi_hi)
    s = np.clip(s_x - lam * a_s, -1.0, 1.0)
    return lim * s, True
