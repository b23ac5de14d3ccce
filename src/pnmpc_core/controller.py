"""The passivity-based NMPC of the paper's section 3, as mended (docs/paper-deviations.md).

Per sample k, at the measured (q, nu):

1. Task dynamics Lambda, Gamma, eta_N, J, N (pnmpc_core.task_space) and the error
   x0 = [e; edot] = [mu - mu_r; mudot - mudot_r] (eq 16).
2. The terminal input is the passivity-based tracking law (eq 21a, mended sign)

       F_s = Lambda (mudd_r - a_b) + Gamma mudot_r + eta_N - R e - K_d edot,

   with R = omega^2 Lambda0 and K_d = 2 zeta omega Lambda0 (Lambda0: Lambda at the start),
   and a_b the acceleration bias from the process model (eqs 12, 22c).
3. Decision variables du_j = F_j - F_s(x_j) (eq 22a), input-blocked. The prediction is the task
   dynamics linearised at the current state, under F_s plus du:

       Lambda edd = -R e - (K_d + Gamma) edot + du       (the bias cancels in F_s)

   discretised to second order in Ts and condensed: X = Phi x0 + S U.
4. Cost (eq 13): V(x_Np) + Ts/2 sum (x^T K x + du^T W du), V = 1/2 edot^T Lambda edot + 1/2 e^T R e.
5. Constraints: joint and base limits at every node through tau = J^T F + N^T tau_0; the
   passivity constraint (eq 15) w^T z <= -rho z^T z - nu_p w^T w on the first move, where
   z = edot and w = F - Lambda (mudd_r - a_b) - Gamma mudot_r - eta_N + R e = du_0 - K_d z.
   F_s (du = 0) satisfies it whenever K_d - nu_p K_d^2 >= rho I, which is checked at start.
6. One QP (pnmpc_core.qp). Anything but a checked, solved QP falls back to F_s.

Variants (paper section 4): ``pnmpc`` (V and the constraint), ``pnmpc1`` (constraint only),
``nmpc`` (neither), and ``passivity`` (F_s alone, no QP).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, TypeGuard

import numpy as np
from scipy.linalg import lapack

from .condensing import CondensedQp
from .errors import PnmpcError
from .model import RobotModel, task_error
from .plan import Plan
from .process_model import bias
from .qp import QpResult, SolverSettings, make_solver
from .reference import Reference, ReferenceSettings
from .settings import SettingsValueError, check_range, load_settings
from .task_space import TaskDynamics, task_dynamics

Variant = Literal["pnmpc", "pnmpc1", "nmpc", "passivity"]
VARIANTS: tuple[str, ...] = ("pnmpc", "pnmpc1", "nmpc", "passivity")

#: The bounds of the settings below, shared with the command line and the node parameters.
HORIZON_MAX = 200  # samples: 0.4 s at 500 Hz, a 200 x 200 block of QP per input block
SAMPLE_TIME_MIN_S = 1e-4
SAMPLE_TIME_MAX_S = 0.1
DEADLINE_MAX_S = 1.0
OMEGA_MAX_RAD_S = 1e4
ZETA_MAX = 100.0
NULL_SPACE_DAMPING_MAX = 1e4
WEIGHT_MAX = 1e6
PASSIVITY_INDEX_MAX = 1e6
CUTS_MAX = 64
FILTER_TIME_CONSTANT_MAX_S = 10.0


def is_variant(name: str) -> TypeGuard[Variant]:
    """Is ``name`` one of the controller variants (for the type checker too)?"""
    return name in VARIANTS


@dataclass(frozen=True)
class GainSettings:
    """The terminal law F_s: R = omega^2 Lambda0, K_d = 2 zeta omega Lambda0; tau_0 = -k_N M nu.

    omega in (0, 1e4] rad/s, zeta in (0, 100], null_space_damping k_N in (0, 1e4] 1/s.
    """

    omega: float = 20.0
    zeta: float = 1.0
    null_space_damping: float = 20.0

    def __post_init__(self) -> None:
        check_range("omega", self.omega, 0.0, OMEGA_MAX_RAD_S, lo_open=True, unit="rad/s")
        check_range("zeta", self.zeta, 0.0, ZETA_MAX, lo_open=True)
        check_range(
            "null_space_damping", self.null_space_damping, 0.0, NULL_SPACE_DAMPING_MAX, lo_open=True, unit="1/s"
        )


@dataclass(frozen=True)
class WeightSettings:
    """Cost weights, as multiples of the storage function's own metric.

    K = blockdiag(position * R, velocity * Lambda0) on [e; edot]; W = input * Lambda0^-1 on du.
    Expressed so, every term is an energy and no axis needs its own unit conversion.
    position and velocity in [0, 1e6]; input in (0, 1e6] (W > 0 keeps the QP strictly convex).
    """

    position: float = 1.0
    velocity: float = 10.0
    input: float = 1e-4

    def __post_init__(self) -> None:
        check_range("position", self.position, 0.0, WEIGHT_MAX)
        check_range("velocity", self.velocity, 0.0, WEIGHT_MAX)
        check_range("input", self.input, 0.0, WEIGHT_MAX, lo_open=True, why="W > 0 keeps the QP strictly convex")


@dataclass(frozen=True)
class PassivitySettings:
    """Eq 15 on the first move: w^T z <= -rho z^T z - nu_p w^T w.

    rho and nu_p in [0, 1e6] with 4 rho nu_p <= 1; 1-64 cuts.
    """

    rho: float = 0.0
    nu_p: float = 0.0
    cuts: int = 4  # supporting-plane cuts for nu_p > 0 (the ball is approximated from outside)

    def __post_init__(self) -> None:
        check_range("rho", self.rho, 0.0, PASSIVITY_INDEX_MAX, what="a passivity index")
        check_range("nu_p", self.nu_p, 0.0, PASSIVITY_INDEX_MAX, what="a passivity index")
        if 4.0 * self.rho * self.nu_p > 1.0:
            raise SettingsValueError(
                "nu_p", f"4 rho nu_p = {4 * self.rho * self.nu_p:.3g} > 1: the constraint is empty"
            )
        check_range("cuts", self.cuts, 1, CUTS_MAX)


@dataclass(frozen=True)
class BiasSettings:
    """Bias correction: a_b = low-pass of d_mudot / Ts (d = y - y_m, eq 12); the filter's time
    constant in [0, 10] s (0: no filter)."""

    enabled: bool = True
    filter_time_constant_s: float = 0.01

    def __post_init__(self) -> None:
        check_range("filter_time_constant_s", self.filter_time_constant_s, 0.0, FILTER_TIME_CONSTANT_MAX_S, unit="s")


@dataclass(frozen=True)
class ControllerSettings:
    """``config/controller.yaml``.

    sample_time_s in [1e-4, 0.1] s; horizon 1-200 samples, in blocks of >= 1 that sum to it;
    deadline_s in [0, 1] s (0: no check). The nested settings state their own bounds.
    """

    variant: Variant = "pnmpc"
    sample_time_s: float = 0.002
    horizon: int = 10
    blocking: tuple[int, ...] = (1, 3, 6)
    deadline_s: float = 0.002  # a solve past it falls back to F_s; 0 disables the check
    limit_nodes: Literal["all", "block_starts"] = "block_starts"  # nodes where the limits are imposed
    gains: GainSettings = field(default_factory=GainSettings)
    weights: WeightSettings = field(default_factory=WeightSettings)
    passivity: PassivitySettings = field(default_factory=PassivitySettings)
    bias: BiasSettings = field(default_factory=BiasSettings)
    solver: SolverSettings = field(default_factory=SolverSettings)
    reference: ReferenceSettings = field(default_factory=ReferenceSettings)

    def __post_init__(self) -> None:
        check_range("sample_time_s", self.sample_time_s, SAMPLE_TIME_MIN_S, SAMPLE_TIME_MAX_S, unit="s")
        check_range("horizon", self.horizon, 1, HORIZON_MAX, unit="samples")
        if any(b < 1 for b in self.blocking) or sum(self.blocking) != self.horizon:
            raise SettingsValueError(
                "blocking", f"block lengths {list(self.blocking)} must be >= 1 and sum to horizon = {self.horizon}"
            )
        check_range("deadline_s", self.deadline_s, 0.0, DEADLINE_MAX_S, unit="s")


def load_controller_settings(path: str | Path) -> ControllerSettings:
    return load_settings(ControllerSettings, path)


def even_blocking(horizon: int, blocks: int = 3) -> tuple[int, ...]:
    """Blocks growing geometrically (1, 3, 6 for 10): fine early, coarse late."""
    if horizon <= blocks:
        return (1,) * horizon
    w = np.geomspace(1.0, 2.0 ** (blocks - 1), blocks)
    n = np.maximum(1, np.round(w / w.sum() * horizon).astype(int))
    n[-1] += horizon - n.sum()
    return tuple(int(x) for x in n)


@dataclass
class Diagnostics:
    """Per-sample housekeeping of the controller."""

    t: float = 0.0
    V: float = 0.0  # storage function at the measured state
    supply_rate: float = 0.0  # w^T z of the applied input
    passivity_margin: float = 0.0  # (-rho z^T z - nu_p w^T w) - w^T z: >= 0 when it holds
    passivity_scale: float = 0.0  # the size of the terms above, for relative checks
    constraint_imposed: bool = False
    status: str = ""
    iterations: int = 0
    solve_time_s: float = 0.0
    step_time_s: float = 0.0
    fallback: bool = False
    fallback_reason: str = ""
    saturated: bool = False  # the applied torque was clipped to the actuator limits


@dataclass
class ControlOutput:
    tau: np.ndarray  # clipped to the actuator limits: what the plant is asked to apply
    F: np.ndarray  # the task force that tau applies (Jbar^T tau)
    F_s: np.ndarray
    e: np.ndarray
    edot: np.ndarray
    diagnostics: Diagnostics
    plan: Plan | None = None  # this sample's du over the horizon's blocks, for a servo (pnmpc_core.servo)


def _sqrtm_spd(A: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh(A)
    return (V * np.sqrt(w)) @ V.T


class PnmpcController:
    """One controller instance per robot; ``step`` once per sample."""

    def __init__(self, model: RobotModel, settings: ControllerSettings, reference: Reference) -> None:
        self.model = model
        self.settings = settings
        self.reference = reference
        self.ws = model.create_workspace()
        lay = model.layout
        n = lay.n_task
        self.n = n
        q0, v0 = model.initial_state()
        td0 = task_dynamics(model, self.ws, q0, v0)
        self.Lambda0 = td0.Lambda
        p = settings.passivity
        self.R, self.K_d = self.gain_matrices(settings.gains)
        self.variant = settings.variant
        self.imposes_passivity = self.variant in ("pnmpc", "pnmpc1")
        self.uses_terminal = self.variant == "pnmpc"
        self.Ts = settings.sample_time_s
        self.Np = settings.horizon
        self.blocks = settings.blocking
        self.node_block = np.repeat(np.arange(len(self.blocks)), self.blocks)  # block used at node j
        self._node_offsets = self.Ts * np.arange(self.Np + 1)  # node j at t + j Ts
        self._saturation_level = model.torque_limits * (1.0 + 1e-6)  # beyond the solver's tolerance
        self.nu = n * len(self.blocks)
        # Variables scaled by Lambda0^1/2 (du = T s): the Hessian's condition drops by orders.
        self.T_blk = _sqrtm_spd(self.Lambda0)
        self.Winv_metric = np.linalg.inv(self.Lambda0)
        self.a_b = np.zeros(n)
        self._bias_t: float | None = None  # the time of the last bias sample folded in
        starts = np.concatenate([[0], np.cumsum(self.blocks)[:-1]])
        self.limit_nodes = np.arange(self.Np) if settings.limit_nodes == "all" else starts
        self.n_limit_rows = len(self.limit_nodes) * lay.n_v
        self.n_cut_rows = p.cuts if p.nu_p > 0 else 1
        # Constant pieces of the prediction and the QP, built once.
        self._Ac = np.zeros((2 * n, 2 * n))
        self._Ac[:n, n:] = np.eye(n)
        self._Bc = np.zeros((2 * n, n))
        self._I2n = np.eye(2 * n)
        self._cqp = CondensedQp(
            n,
            self.Ts,
            self.blocks,
            self.limit_nodes,
            self.n_cut_rows,
            self.T_blk,
            model.torque_limits,
            self.uses_terminal,
        )
        self._cqp.set_gains(self.R, self.K_d)
        self._W_blocks = np.zeros((self.nu, self.nu))
        self.set_weights(settings.weights)
        self._qp = None
        if self.variant != "passivity":
            H_mask = np.ones((self.nu, self.nu), dtype=bool)
            A_mask = np.zeros((self.n_cut_rows + self.n_limit_rows, self.nu), dtype=bool)
            A_mask[: self.n_cut_rows, :n] = True
            for r, j in enumerate(self.limit_nodes):
                b = self.node_block[j]
                A_mask[self.n_cut_rows + r * lay.n_v : self.n_cut_rows + (r + 1) * lay.n_v, : (b + 1) * n] = True
            self.A_mask = A_mask
            self._qp = make_solver(H_mask, A_mask, settings.solver)
        self.last: ControlOutput | None = None
        self.plan_du = np.zeros((len(self.blocks), n))  # du per block of the last solved QP
        self.last_bias_sample: np.ndarray | None = None  # the d of the last step (formed or given)
        self.last_qp: tuple[np.ndarray, ...] | None = None

    def gain_matrices(self, g: GainSettings) -> tuple[np.ndarray, np.ndarray]:
        """(R, K_d) of F_s for these gains; PnmpcError if the passivity settings exclude F_s itself."""
        R = g.omega**2 * self.Lambda0
        K_d = 2.0 * g.zeta * g.omega * self.Lambda0
        p = self.settings.passivity
        # F_s gives w = -K_d z, so it satisfies eq 15 iff K_d - nu_p K_d^2 - rho I >= 0.
        slack = np.linalg.eigvalsh(K_d - p.nu_p * K_d @ K_d - p.rho * np.eye(self.n))[0]
        if slack < 0:
            lam = np.linalg.eigvalsh(K_d)[0]
            raise PnmpcError(
                f"passivity: rho = {p.rho} and nu_p = {p.nu_p} exclude the terminal law F_s itself "
                f"(need K_d - nu_p K_d^2 >= rho I; smallest eigenvalue of K_d is {lam:.4g})"
            )
        return R, K_d

    def set_gains(self, gains: GainSettings) -> None:
        """New gains of F_s (omega, zeta) and of the null-space damping, from the next sample on.

        V's metric R changes with omega, so V jumps at a change while the state does not.
        """
        self.R, self.K_d = self.gain_matrices(gains)
        self._cqp.set_gains(self.R, self.K_d)
        self.set_weights(self.settings.weights)  # K_e = position R moves with R
        self.settings = dataclasses.replace(self.settings, gains=gains)

    def set_weights(self, weights: WeightSettings) -> None:
        """New cost weights, from the next sample on (the QP's structure does not change)."""
        self.settings = dataclasses.replace(self.settings, weights=weights)
        Wm = weights.input * self.Winv_metric
        for b, count in enumerate(self.blocks):
            sl = slice(b * self.n, (b + 1) * self.n)
            self._W_blocks[sl, sl] = self.Ts * count * Wm
        self._cqp.set_weights(weights.position * self.R, weights.velocity * self.Lambda0, self._W_blocks)

    # ---- pieces, public for tests and benchmarks ---------------------------------------------

    def prediction_matrices(self, td: TaskDynamics) -> tuple[np.ndarray, np.ndarray]:
        """(Ad, Bd): x_{j+1} = Ad x_j + Bd du_j, the error dynamics under F_s + du."""
        n, Ts = self.n, self.Ts
        Li = td.Lambda_inv
        Ac = self._Ac
        Ac[n:, :n] = -Li @ self.R
        Ac[n:, n:] = -Li @ (self.K_d + td.Gamma)
        Bc = self._Bc
        Bc[n:] = Li
        Ad = self._I2n + Ts * Ac + (0.5 * Ts * Ts) * (Ac @ Ac)
        Bd = Ts * Bc + (0.5 * Ts * Ts) * (Ac @ Bc)
        return Ad, Bd

    def build_qp(
        self, td: TaskDynamics, x0: np.ndarray, F_ff: np.ndarray, tau0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """The QP in the scaled variables s (U = T_full s), before the passivity rows are set:
        (Hs, gs, As, lo, hi, scale), the objective multiplied by ``scale`` = 1 / max|Hs|
        (pnmpc_core.condensing; test_condensing checks it against the stacked matrices)."""
        W = td.Lambda_factor
        if W is None:
            W, info = lapack.dpotrf(td.Lambda, lower=1, clean=1)
            if info != 0:
                raise PnmpcError(f"Lambda is not positive definite (Cholesky: LAPACK info {info})")
        return self._cqp.build(td.Lambda_inv, td.Gamma, W, td.J, td.N.T @ tau0, x0, F_ff)

    # ---- the sample -------------------------------------------------------------------------

    @property
    def bias_time_s(self) -> float | None:
        """The time of the newest bias sample folded in (None: none yet, or none stamped)."""
        return self._bias_t

    def update_bias(self, d: np.ndarray | None, t: float | None = None) -> None:
        """Fold one bias sample d = y - y_m (2 n_task), of the sample at time ``t``, into the
        acceleration-bias estimate.

        The low-pass weighs a sample by the time it stands for: the samples since the last one
        folded (one, when every sample brings its d). A loop that answers only some samples (the
        suite in realtime, on a held bias) would otherwise filter over a longer time constant than
        the one set, as many samples longer as it skips.
        """
        b = self.settings.bias
        if d is None or not b.enabled:
            return
        d = np.asarray(d, dtype=float)
        if d.shape != (2 * self.n,) or not np.isfinite(d).all():
            raise PnmpcError(f"bias d must be {2 * self.n} finite values, got shape {d.shape}")
        samples = 1
        if t is not None:
            if self._bias_t is not None:
                samples = max(1, round((t - self._bias_t) / self.Ts))
            self._bias_t = t
        sample = d[self.n :] / self.Ts
        dt = samples * self.Ts
        alpha = dt / (b.filter_time_constant_s + dt)
        self.a_b += alpha * (sample - self.a_b)

    def step(
        self, t: float, q: np.ndarray, v: np.ndarray, d: np.ndarray | None = None, *, y_m: np.ndarray | None = None
    ) -> ControlOutput:
        """One sample. The bias comes as d = y - y_m, or as the model output y_m alone.

        Given y_m, d is formed here from the task state this step evaluates anyway, so that a
        distributed loop need not wait for a separate comparison after each measurement.
        """
        t_start = time.perf_counter()
        n, lay = self.n, self.model.layout
        td = task_dynamics(self.model, self.ws, q, v)
        if y_m is not None:
            if d is not None:
                raise PnmpcError("give the bias d or the model output y_m, not both")
            y_m = np.asarray(y_m, dtype=float)
            if y_m.shape != (2 * n,) or not np.isfinite(y_m).all():
                raise PnmpcError(f"model output y_m must be {2 * n} finite values, got shape {y_m.shape}")
            d = bias(self.model, np.concatenate([td.mu, td.mudot]), y_m)
        self.last_bias_sample = d
        self.update_bias(d, t)
        times = t + self._node_offsets
        mu_r, mud_r, mudd_r = self.reference.sample(times)
        e = task_error(lay, td.mu, mu_r[0])
        edot = td.mudot - mud_r[0]
        x0 = np.concatenate([e, edot])
        # Feed-forward of F_s along the horizon (Gamma, eta_N frozen at the current state).
        F_ff = (mudd_r[: self.Np] - self.a_b) @ td.Lambda + mud_r[: self.Np] @ td.Gamma.T + td.eta_N
        F_s = F_ff[0] - self.R @ e - self.K_d @ edot
        tau0 = -self.settings.gains.null_space_damping * (td.M @ td.v)
        diag = Diagnostics(t=t, constraint_imposed=self.imposes_passivity)
        diag.V = float(0.5 * edot @ td.Lambda @ edot + 0.5 * e @ self.R @ e)
        du0 = np.zeros(n)
        du_plan = np.zeros((len(self.blocks), n))
        if self._qp is not None:
            try:
                du0, res, reason = self._solve(td, x0, edot, F_ff, tau0)
            except (ArithmeticError, ValueError, RuntimeError, PnmpcError) as exc:  # the solver, not the state
                res = QpResult(x=None, status="error", solved=False, iterations=0, solve_time_s=0.0)
                reason = f"QP raised {type(exc).__name__}: {exc}"
            diag.status, diag.iterations, diag.solve_time_s = res.status, res.iterations, res.solve_time_s
            if reason:
                diag.fallback, diag.fallback_reason = True, reason
                du0 = np.zeros(n)
            else:
                du_plan[1:] = self.plan_du[1:]
            du_plan[0] = du0
        else:
            diag.status = "passivity law"
        F_cmd = F_s + du0
        tau = td.J.T @ F_cmd + td.N.T @ tau0
        lim = self.model.torque_limits
        tau_applied = np.minimum(np.maximum(tau, -lim), lim)  # np.clip, without its wrapper's cost
        diag.saturated = bool((np.abs(tau) > self._saturation_level).any())
        F_applied = td.Jbar.T @ tau_applied  # Jbar^T N^T = 0: the task force that reaches the task
        w_vec = F_applied - F_s + (-self.K_d @ edot)  # w = du - K_d z, du = F - F_s
        p = self.settings.passivity
        zz = float(edot @ edot)
        wz = float(w_vec @ edot)
        ww = float(w_vec @ w_vec)
        diag.supply_rate = wz
        diag.passivity_margin = (-p.rho * zz - p.nu_p * ww) - wz
        diag.passivity_scale = math.sqrt(zz * ww) + p.rho * zz + p.nu_p * ww  # |w||z| bounds |w^T z|
        diag.step_time_s = time.perf_counter() - t_start
        plan = Plan(t=t, sample_time_s=self.Ts, blocking=self.blocks, du=du_plan, a_b=self.a_b.copy())
        out = ControlOutput(tau=tau_applied, F=F_applied, F_s=F_s, e=e, edot=edot, diagnostics=diag, plan=plan)
        self.last = out
        return out

    def _solve(
        self, td: TaskDynamics, x0: np.ndarray, z: np.ndarray, F_ff: np.ndarray, tau0: np.ndarray
    ) -> tuple[np.ndarray, QpResult, str]:
        """Solve the QP; return (du_0, result, fallback reason or '')."""
        qp = self._qp
        if qp is None:
            raise PnmpcError(f"variant {self.settings.variant}: solves no QP")
        n = self.n
        p = self.settings.passivity
        # Scaled: U = T s with T = blockdiag(Lambda0^1/2), objective by 1/max|H|.
        Hs, gs, As, lo, hi, _ = self.build_qp(td, x0, F_ff, tau0)
        T = self.T_blk
        zz = float(z @ z)
        KDz = self.K_d @ z
        impose = self.imposes_passivity and zz > 1e-24
        if impose and p.nu_p == 0.0:
            # z^T du_0 <= z^T K_d z - rho z^T z  (w = du_0 - K_d z)
            row = z @ T
            norm = math.sqrt(float(row @ row))  # unit row: solver tolerances then mean the same at any |z|
            As[0, :n] = row / norm
            hi[0] = (float(z @ KDz) - p.rho * zz) / norm
        deadline = self.settings.deadline_s
        t0 = time.perf_counter()
        res = None
        du0 = np.zeros(n)
        for cut in range(self.n_cut_rows if (impose and p.nu_p > 0) else 1):
            if impose and p.nu_p > 0:
                w_at = -KDz if cut == 0 else du0 - KDz  # linearise at F_s first, then at the last answer
                grad = 2.0 * p.nu_p * w_at + z
                gval = p.nu_p * float(w_at @ w_at) + float(z @ w_at) + p.rho * zz
                # gval + grad^T (w - w_at) <= 0 with w = du_0 - K_d z
                row = grad @ T
                norm = math.sqrt(float(row @ row))
                As[cut, :n] = row / norm
                hi[cut] = (float(grad @ (w_at + KDz)) - gval) / norm
            remaining = deadline - (time.perf_counter() - t0) if deadline > 0 else 0.0
            if deadline > 0 and remaining <= 0:
                break
            res = qp.solve(Hs, gs, As, lo, hi, time_limit_s=remaining)
            self.last_qp = (Hs, gs, As, lo, hi)  # the scaled QP just solved (du_0 = T s[:n]), for benchmarks
            if not res.solved or res.x is None:
                return du0, res, f"QP not solved ({res.status})"
            du0 = T @ res.x[:n]
            self.plan_du = res.x.reshape(len(self.blocks), n) @ T.T  # every block: du_b = T s_b
            if not (impose and p.nu_p > 0):
                break
            w_now = du0 - KDz
            if p.nu_p * float(w_now @ w_now) + float(z @ w_now) + p.rho * zz <= 0.0:
                break
        elapsed = time.perf_counter() - t0
        if res is None:
            res = QpResult(x=None, status="deadline", solved=False, iterations=0, solve_time_s=elapsed)
            return du0, res, "deadline"
        res.solve_time_s = elapsed
        if deadline > 0 and elapsed > deadline:
            return du0, res, f"deadline ({1e3 * elapsed:.2f} ms > {1e3 * deadline:.2f} ms)"
        if not np.isfinite(du0).all():
            return du0, res, "non-finite solution"
        if impose:
            du0, ok = self._enforce_passivity(du0, z, KDz)
            if not ok:
                return du0, res, "passivity constraint not met by the QP solution"
        return du0, res, ""

    def _enforce_passivity(self, du0: np.ndarray, z: np.ndarray, KDz: np.ndarray) -> tuple[np.ndarray, bool]:
        """Remove the solver's tolerance-sized violation exactly; refuse anything larger."""
        p = self.settings.passivity
        zz = float(z @ z)

        def g_of(du: np.ndarray) -> float:
            w = du - KDz
            return p.nu_p * float(w @ w) + float(z @ w) + p.rho * zz

        w0 = du0 - KDz
        scale = math.sqrt(zz * float(w0 @ w0)) + p.rho * zz + p.nu_p * float(w0 @ w0) + 1e-300
        viol = g_of(du0)
        if viol <= 0.0:
            return du0, True
        if viol > 1e-3 * scale and p.nu_p == 0.0:
            return du0, False
        if p.nu_p == 0.0:
            return du0 - (viol / zz) * z * (1.0 + 1e-12), True
        # nu_p > 0: du = 0 (F_s) is strictly feasible; move along the segment to the boundary.
        a = p.nu_p * float(du0 @ du0)
        b = float(du0 @ (2.0 * p.nu_p * (-KDz) + z))
        c = g_of(np.zeros_like(du0))
        disc = b * b - 4.0 * a * c
        if a <= 0 or disc < 0:
            return du0, False
        s = (-b + math.sqrt(disc)) / (2.0 * a)
        s = min(1.0, max(0.0, s)) * (1.0 - 1e-12)
        return s * du0, True
