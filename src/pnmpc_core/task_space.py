"""Cartesian (task-space) dynamics, eqs 2-8 as mended (docs/paper-deviations.md, D3-D5).

With the dynamically consistent inverse (Khatib 1987):

    Lambda = (J M^-1 J^T)^-1            (the paper's G*)
    Jbar   = M^-1 J^T Lambda             (replaces the singular J* of eq 4)
    N      = I - Jbar J                  (null-space projector: J N = 0)
    Gamma  = Jbar^T C Jbar - Lambda Jdot Jbar          (the paper's D*)
    eta_N  = Lambda (J M^-1 C - Jdot) N nu             (null-space coupling)

and, for tau = J^T F + N^T tau_0,

    Lambda mudd + Gamma mudot + eta_N = F,     Lambdadot - 2 Gamma skew-symmetric.

The null-space torque is tau_0 = -k_N M nu: since N^T M Jbar = 0 it damps only the
self-motion (measured on the prototype: a diagonal damping D_N destabilised the arms).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from .model import RobotModel, Workspace, coriolis_matrix, mass_matrix, task_kinematics


@dataclass
class TaskDynamics:
    """Every quantity of one evaluation at (q, nu). Arrays are fresh (safe to keep)."""

    M: np.ndarray
    C: np.ndarray
    J: np.ndarray
    Jdot: np.ndarray
    Minv: np.ndarray
    Lambda: np.ndarray
    Lambda_inv: np.ndarray
    Jbar: np.ndarray
    N: np.ndarray
    Gamma: np.ndarray
    eta_N: np.ndarray
    mu: np.ndarray
    mudot: np.ndarray
    v: np.ndarray
    Lambda_factor: np.ndarray | None = None  # W with Lambda = W W^T (W = U^-1, Lambda^-1 = U^T U), if found

    @property
    def jdot_v(self) -> np.ndarray:
        return self.Jdot @ self.v


def task_dynamics(model: RobotModel, ws: Workspace, q: np.ndarray, v: np.ndarray) -> TaskDynamics:
    """Evaluate M, C, J, Jdot, Lambda, Jbar, N, Gamma and eta_N at (q, v)."""
    task_kinematics(model, ws, q, v)
    J = ws.J.copy()
    Jdot = ws.Jdot.copy()
    M = mass_matrix(model, ws, q).copy()
    C = coriolis_matrix(model, ws, q, v).copy()
    Minv = pin.computeMinverse(model.pin_model, ws.data, q).copy()
    JMinv = J @ Minv
    Lambda_inv = JMinv @ J.T
    Lambda, W = _spd_inverse(Lambda_inv)
    Jbar = JMinv.T @ Lambda
    # With as many task coordinates as joints (a 6-DoF arm alone) there is no self-motion: N = 0.
    N = ws.eye_v - Jbar @ J if model.has_null_space else np.zeros_like(ws.eye_v)
    CJbar = C @ Jbar
    Gamma = Jbar.T @ CJbar - Lambda @ (Jdot @ Jbar)
    Nv = N @ v
    eta_N = Lambda @ (JMinv @ (C @ Nv) - Jdot @ Nv)
    return TaskDynamics(
        M=M,
        C=C,
        J=J,
        Jdot=Jdot,
        Minv=Minv,
        Lambda=Lambda,
        Lambda_inv=Lambda_inv,
        Jbar=Jbar,
        N=N,
        Gamma=Gamma,
        eta_N=eta_N,
        mu=ws.mu.copy(),
        mudot=ws.mudot.copy(),
        v=v.copy(),
        Lambda_factor=W,
    )


def _spd_inverse(A: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(A^-1, W) with A^-1 = W W^T exactly symmetric, by Cholesky (a fifth of np.linalg.inv's
    cost at 18 x 18); where A is not numerically positive definite, (inv(A) symmetrised, None)."""
    U, info = lapack.dpotrf(A, lower=0, clean=1)
    if info == 0:
        W, info = lapack.dtrtri(U, lower=0)
        if info == 0:
            return W @ W.T, W  # numpy computes a @ a.T as a symmetric rank-k update
    Ai = np.linalg.inv(A)
    return 0.5 * (Ai + Ai.T), None


def joint_torque(td: TaskDynamics, F: np.ndarray, null_space_damping: float) -> np.ndarray:
    """tau = J^T F + N^T tau_0 with tau_0 = -k_N M nu (the task-force-to-torque map)."""
    tau0 = -null_space_damping * (td.M @ td.v)
    return td.J.T @ F + td.N.T @ tau0


def task_acceleration(td: TaskDynamics, F: np.ndarray) -> np.ndarray:
    """mudd from Lambda mudd + Gamma mudot + eta_N = F; any N^T tau_0 leaves it unchanged."""
    return np.linalg.solve(td.Lambda, F - td.Gamma @ td.mudot - td.eta_N)
