"""The restructured QP build (pnmpc_core.condensing) against the stacked matrices, built plainly.

One algorithm against another (the Pinocchio way): the reference below stacks the prediction
over the horizon by brute force in physical coordinates (unit inputs through the recursion,
np.kron for the weights), forms the QP in U, then scales it by blockdiag(T) and 1/max|H| as
docs/paper-deviations.md describes. The controller builds the same QP with hat coordinates,
augmented products and one Gram matrix; the two must agree to rounding at random states.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import random_state
from pnmpc_core.condensing import CondensedQp, sqrtm_psd
from pnmpc_core.controller import ControllerSettings, PnmpcController, WeightSettings
from pnmpc_core.model import RobotModel, initial_task_pose
from pnmpc_core.qp import INF
from pnmpc_core.reference import make_reference
from pnmpc_core.task_space import _spd_inverse, task_dynamics

TOL = 1e-12  # relative to each array's largest entry; observed ~3e-14


def _stacked_qp(
    Ad: np.ndarray,
    Bd: np.ndarray,
    x0: np.ndarray,
    *,
    Ts: float,
    blocks: tuple[int, ...],
    K_e: np.ndarray,
    K_v: np.ndarray,
    P: np.ndarray | None,
    W_blocks: np.ndarray,
    T: np.ndarray,
    Kfb: np.ndarray,
    J: np.ndarray,
    NT_tau0: np.ndarray,
    F_ff: np.ndarray,
    limit_nodes: np.ndarray,
    lim: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(Hs, gs, A_limits, lo, hi) of the scaled QP from the stacked X = A_bar x0 + B_bar U."""
    nx, n = Bd.shape
    Np, nu = sum(blocks), n * len(blocks)
    node_block = np.repeat(np.arange(len(blocks)), blocks)
    # Nodes 0..Np: x_j = A_bar_j x0 + B_bar_j U, by the recursion itself.
    A_bar = np.zeros(((Np + 1) * nx, nx))
    B_bar = np.zeros(((Np + 1) * nx, nu))
    x = np.eye(nx)
    A_bar[:nx] = x
    for j in range(Np):
        x = Ad @ x
        A_bar[(j + 1) * nx : (j + 2) * nx] = x
    for col in range(nu):
        U = np.zeros(nu)
        U[col] = 1.0
        xj = np.zeros(nx)
        for j in range(Np):
            b = node_block[j]
            xj = Ad @ xj + Bd @ U[b * n : (b + 1) * n]
            B_bar[(j + 1) * nx : (j + 2) * nx, col] = xj
    K = np.zeros((nx, nx))
    K[:n, :n], K[n:, n:] = K_e, K_v
    K_bar = np.kron(np.diag(np.r_[0.0, np.ones(Np)]), Ts * K)  # nodes 1..Np
    if P is not None:
        K_bar[-nx:, -nx:] += P
    H = B_bar.T @ K_bar @ B_bar + W_blocks
    g = B_bar.T @ K_bar @ A_bar @ x0
    T_full = np.kron(np.eye(len(blocks)), T)
    Hs, gs = T_full @ H @ T_full, T_full @ g
    scale = 1.0 / np.abs(Hs).max()
    # Limits at the limit nodes: tau_j = J^T (F_ff_j - Kfb x_j + du_b(j)) + N^T tau_0.
    rows, lo, hi = [], [], []
    for j in limit_nodes:
        E = np.zeros((n, nu))
        E[:, node_block[j] * n : (node_block[j] + 1) * n] = np.eye(n)
        xs = slice(j * nx, (j + 1) * nx)
        D = J.T @ (E - Kfb @ B_bar[xs])
        c = J.T @ (F_ff[j] - Kfb @ (A_bar[xs] @ x0)) + NT_tau0
        rows.append(D @ T_full)
        lo.append(-lim - c)
        hi.append(lim - c)
    return Hs * scale, gs * scale, np.vstack(rows), np.concatenate(lo), np.concatenate(hi)


def _physical_prediction(
    Li: np.ndarray, R: np.ndarray, K_d: np.ndarray, Gamma: np.ndarray, Ts: float
) -> tuple[np.ndarray, np.ndarray]:
    n = len(R)
    Ac = np.block([[np.zeros((n, n)), np.eye(n)], [-Li @ R, -Li @ (K_d + Gamma)]])
    Bc = np.vstack([np.zeros((n, n)), Li])
    return np.eye(2 * n) + Ts * Ac + 0.5 * Ts**2 * Ac @ Ac, Ts * Bc + 0.5 * Ts**2 * Ac @ Bc


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.abs(a - b).max() <= TOL * max(np.abs(b).max(), 1e-300))


@pytest.mark.parametrize(
    ("variant", "horizon", "blocking", "limit_nodes"),
    [
        ("pnmpc", 10, (1, 3, 6), "block_starts"),
        ("pnmpc", 10, (1, 3, 6), "all"),
        ("nmpc", 10, (1, 3, 6), "block_starts"),
        ("pnmpc", 5, (1, 1, 3), "block_starts"),
        ("pnmpc", 7, (7,), "all"),
    ],
)
def test_the_controllers_qp_equals_the_stacked_matrices_at_random_states(
    model: RobotModel, variant: str, horizon: int, blocking: tuple[int, ...], limit_nodes: str
) -> None:
    s = ControllerSettings(
        variant=variant,
        horizon=horizon,
        blocking=blocking,
        limit_nodes=limit_nodes,
        deadline_s=0.0,
        weights=WeightSettings(position=2.0, velocity=5.0, input=1e-3),
    )
    ctl = PnmpcController(model, s, make_reference(s.reference, model.layout, initial_task_pose(model)))
    rng = np.random.default_rng(13)
    n = ctl.n
    for _ in range(4):
        q, v = random_state(model, rng)
        td = task_dynamics(model, ctl.ws, q, v)
        x0 = rng.normal(0.0, 0.1, 2 * n)
        F_ff = rng.normal(0.0, 10.0, (ctl.Np, n))
        tau0 = rng.normal(0.0, 1.0, model.layout.n_v)
        Hs, gs, As, lo, hi, scale = ctl.build_qp(td, x0, F_ff, tau0)
        Ad, Bd = _physical_prediction(td.Lambda_inv, ctl.R, ctl.K_d, td.Gamma, ctl.Ts)
        w = s.weights
        ref = _stacked_qp(
            Ad,
            Bd,
            x0,
            Ts=ctl.Ts,
            blocks=blocking,
            K_e=w.position * ctl.R,
            K_v=w.velocity * ctl.Lambda0,
            P=np.block([[ctl.R, np.zeros((n, n))], [np.zeros((n, n)), td.Lambda]]) if variant == "pnmpc" else None,
            W_blocks=np.kron(np.diag([ctl.Ts * c for c in blocking]), w.input * np.linalg.inv(ctl.Lambda0)),
            T=ctl.T_blk,
            Kfb=np.concatenate([ctl.R, ctl.K_d], axis=1),
            J=td.J,
            NT_tau0=td.N.T @ tau0,
            F_ff=F_ff,
            limit_nodes=ctl.limit_nodes,
            lim=model.torque_limits,
        )
        cut = ctl.n_cut_rows
        assert _close(Hs, ref[0])
        # The build relies on both: no symmetrisation per sample, the scale from the diagonal.
        assert np.array_equal(Hs, Hs.T)
        assert np.abs(Hs).max() == Hs.diagonal().max()
        assert _close(gs, ref[1])
        assert _close(As[cut:], ref[2])
        assert _close(lo[cut:], ref[3])
        assert _close(hi[cut:], ref[4])
        assert np.all(As[:cut] == 0.0)  # the passivity rows are the caller's
        assert np.all(lo[:cut] == -INF)
        assert np.all(hi[:cut] == INF)
        assert scale > 0


def _random_spd(rng: np.random.Generator, n: int, cond: float = 1e3) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return (Q * np.geomspace(1.0, cond, n)) @ Q.T


@pytest.mark.parametrize("diagonal_weights", [True, False])
def test_the_build_holds_for_any_gains_and_weights_not_only_multiples_of_lambda0(diagonal_weights: bool) -> None:
    """Random SPD gains, inertias and Jacobian: the hat coordinates are a change of variables,
    not an assumption about R and K (where the weight is not diagonal there, it is a product)."""
    rng = np.random.default_rng(14)
    n, n_v, Ts, blocks = 6, 8, 0.01, (1, 2, 3)
    T = sqrtm_psd(_random_spd(rng, n))
    R, K_d = _random_spd(rng, n, 50.0), _random_spd(rng, n, 20.0)
    if diagonal_weights:  # multiples of T^2, as the controller's are of Lambda0
        K_e, K_v = 3.0 * T @ T, 0.5 * T @ T
    else:
        K_e, K_v = _random_spd(rng, n), _random_spd(rng, n, 10.0)
    W_blocks = np.kron(np.diag([Ts * c for c in blocks]), 1e-3 * _random_spd(rng, n))
    lim = rng.uniform(1.0, 5.0, n_v)
    limit_nodes = np.array([0, 1, 3])
    cq = CondensedQp(n, Ts, blocks, limit_nodes, 2, T, lim, True)
    cq.set_gains(R, K_d)
    cq.set_weights(K_e, K_v, W_blocks)
    assert (cq.K_h_diag is not None) == diagonal_weights
    for _ in range(3):
        Lam = _random_spd(rng, n, 100.0)
        Li, W = np.linalg.inv(Lam), np.linalg.cholesky(Lam)
        Gamma = rng.normal(size=(n, n))
        J = rng.normal(size=(n, n_v))
        NT_tau0 = rng.normal(size=n_v)
        x0 = rng.normal(size=2 * n)
        F_ff = rng.normal(size=(sum(blocks), n))
        Hs, gs, As, lo, hi, _ = cq.build(Li, Gamma, W, J, NT_tau0, x0, F_ff)
        Ad, Bd = _physical_prediction(Li, R, K_d, Gamma, Ts)
        ref = _stacked_qp(
            Ad,
            Bd,
            x0,
            Ts=Ts,
            blocks=blocks,
            K_e=K_e,
            K_v=K_v,
            P=np.block([[R, np.zeros((n, n))], [np.zeros((n, n)), W @ W.T]]),
            W_blocks=W_blocks,
            T=T,
            Kfb=np.concatenate([R, K_d], axis=1),
            J=J,
            NT_tau0=NT_tau0,
            F_ff=F_ff,
            limit_nodes=limit_nodes,
            lim=lim,
        )
        assert _close(Hs, ref[0])
        assert np.array_equal(Hs, Hs.T)
        assert np.abs(Hs).max() == Hs.diagonal().max()
        assert _close(gs, ref[1])
        assert _close(As[2:], ref[2])
        assert _close(lo[2:], ref[3])
        assert _close(hi[2:], ref[4])


def test_the_step_applies_the_solution_of_the_stacked_qp_with_the_limits_binding(model: RobotModel) -> None:
    """Random states near the start of the paper's scenario (the reference 0.2 m off, so the
    torque limits bind): the applied du_0 is the first block of the stacked QP's solution, with
    the passivity row as the controller sets it."""
    import daqp

    s = ControllerSettings(deadline_s=0.0)
    mu_hold = initial_task_pose(model)
    ctl = PnmpcController(model, s, make_reference(s.reference, model.layout, mu_hold))
    rng = np.random.default_rng(15)
    n = ctl.n
    binding = compared = 0
    for k in range(12):
        q, v = model.initial_state()
        q[7:] += rng.normal(0.0, 0.05, model.layout.n_q - 7)
        v = rng.normal(0.0, 0.05, model.layout.n_v)
        out = ctl.step(0.002 * k, q, v)
        assert not out.diagnostics.fallback
        td = task_dynamics(model, ctl.ws, q, v)
        _, _, As, lo, hi = (x.copy() for x in ctl.last_qp)
        times = 0.002 * k + ctl.Ts * np.arange(ctl.Np + 1)
        _, mud_r, mudd_r = ctl.reference.sample(times)
        F_ff = (mudd_r[: ctl.Np] - ctl.a_b) @ td.Lambda + mud_r[: ctl.Np] @ td.Gamma.T + td.eta_N
        Ad, Bd = _physical_prediction(td.Lambda_inv, ctl.R, ctl.K_d, td.Gamma, ctl.Ts)
        w = s.weights
        ref = _stacked_qp(
            Ad,
            Bd,
            np.concatenate([out.e, out.edot]),
            Ts=ctl.Ts,
            blocks=s.blocking,
            K_e=w.position * ctl.R,
            K_v=w.velocity * ctl.Lambda0,
            P=np.block([[ctl.R, np.zeros((n, n))], [np.zeros((n, n)), td.Lambda]]),
            W_blocks=np.kron(np.diag([ctl.Ts * c for c in s.blocking]), w.input * np.linalg.inv(ctl.Lambda0)),
            T=ctl.T_blk,
            Kfb=np.concatenate([ctl.R, ctl.K_d], axis=1),
            J=td.J,
            NT_tau0=td.N.T @ (-s.gains.null_space_damping * (td.M @ td.v)),
            F_ff=F_ff,
            limit_nodes=ctl.limit_nodes,
            lim=model.torque_limits,
        )
        A = np.vstack([As[:1], ref[2]])  # the controller's passivity row, the reference's limits
        x, _, flag, _ = daqp.solve(
            ref[0], ref[1], A, np.r_[hi[:1], ref[4]], np.r_[lo[:1], ref[3]], np.zeros(len(A), dtype=np.int32)
        )
        assert flag == 1
        du0_ref = ctl.T_blk @ x[:n]
        if out.diagnostics.saturated:
            continue  # the applied input was clipped after the QP: compare only unclipped samples
        compared += 1
        du0 = out.F - out.F_s  # F = Jbar^T tau = F_s + du_0 when nothing is clipped
        binding += int(np.any(A @ x >= np.r_[hi[:1], ref[4]] - 1e-9 * np.abs(np.r_[hi[:1], ref[4]]).max()))
        assert np.linalg.norm(du0 - du0_ref) <= 1e-9 * np.linalg.norm(out.F)
    assert compared >= 6
    assert binding > 0  # some limit or the passivity row was active: not only the unconstrained case


def test_the_cholesky_inverse_of_lambda_is_exact_and_symmetric(model: RobotModel) -> None:
    rng = np.random.default_rng(16)
    ws = model.create_workspace()
    for _ in range(5):
        q, v = random_state(model, rng)
        td = task_dynamics(model, ws, q, v)
        assert td.Lambda_factor is not None
        assert np.array_equal(td.Lambda, td.Lambda.T)
        Li = td.Lambda_inv
        ref = np.linalg.inv(Li)
        assert np.abs(td.Lambda - ref).max() <= 1e-12 * np.abs(ref).max() * np.linalg.cond(Li) ** 0.5
        assert np.allclose(td.Lambda_factor @ td.Lambda_factor.T, td.Lambda, rtol=0, atol=1e-13 * np.abs(ref).max())
    # Not positive definite: no factor, the plain inverse (the QP build then factors Lambda itself).
    A = np.diag([1.0, -2.0, 3.0])
    Ai, W = _spd_inverse(A)
    assert W is None
    assert np.allclose(Ai, np.linalg.inv(A))


def test_a_change_of_weights_and_gains_reaches_the_build(model: RobotModel) -> None:
    """set_weights / set_gains rebuild the constants: the QP then equals a fresh controller's."""
    from pnmpc_core.controller import GainSettings

    s = ControllerSettings(deadline_s=0.0)
    ref = make_reference(s.reference, model.layout, initial_task_pose(model))
    ctl = PnmpcController(model, s, ref)
    new_w, new_g = WeightSettings(position=3.0, velocity=1.0, input=1e-2), GainSettings(omega=15.0, zeta=0.8)
    ctl.set_weights(new_w)
    ctl.set_gains(new_g)
    fresh = PnmpcController(model, dataclasses.replace(s, weights=new_w, gains=new_g), ref)
    rng = np.random.default_rng(17)
    q, v = random_state(model, rng)
    td = task_dynamics(model, ctl.ws, q, v)
    args = (td, rng.normal(0.0, 0.1, 2 * ctl.n), rng.normal(0.0, 1.0, (ctl.Np, ctl.n)), np.zeros(model.layout.n_v))
    for a, b in zip(ctl.build_qp(*args)[:5], fresh.build_qp(*args)[:5], strict=True):
        assert np.array_equal(a, b)
